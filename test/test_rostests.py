"""Runs every rostest launch file in test/ through `rostest`, one pytest case each.

The rostests need the catkin workspace and env.sh (as `make test` provides); each one is a
separate roslaunch with its own master, so they run one after the other.
"""
import os
import shutil
import subprocess
from pathlib import Path

import pytest

TEST_DIR = Path(__file__).resolve().parent
ROSTESTS = sorted(path.name for path in TEST_DIR.glob("*.test"))
TIMEOUT_S = 300


@pytest.mark.ros
@pytest.mark.parametrize("launch_file", ROSTESTS)
def test_rostest(launch_file, tmp_path):
    if shutil.which("rostest") is None or "ROS_PACKAGE_PATH" not in os.environ:
        pytest.fail("rostest is not available: run the tests through `make test` (it sources env.sh)")
    env = dict(os.environ, ROS_LOG_DIR=str(tmp_path / "log"), ROS_HOME=str(tmp_path))
    result = subprocess.run(["rostest", "--text", "kmdkl_racing", launch_file], env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, timeout=TIMEOUT_S)
    output = result.stdout.decode(errors="replace")
    assert result.returncode == 0, "rostest %s failed:\n%s" % (launch_file, output[-6000:])
