"""Runs every rostest launch file in test/rostest/ through `rostest`, one pytest case each.

The rostests need the catkin workspace and env.sh (as `make test` provides); each one is a
separate roslaunch with its own master (rostest starts it on a free port) and its own ROS_HOME and
logs, so two can run at once under pytest-xdist; those that launch the whole stack are in one
xdist_group (STACK, see test/conftest.py) and run one at a time.
"""
import os
import shutil
import subprocess
from pathlib import Path

import pytest

TEST_DIR = Path(__file__).resolve().parent
RUN_ELSEWHERE = {"sim_race.test": "test_sim_race_ros.py, which also extracts the race's bag",
                 "race_bad_start.test": "test_race_faults_ros.py, which corrupts a copy of the solver cache"}
ROSTESTS = sorted(path.name for path in TEST_DIR.glob("*.test") if path.name not in RUN_ELSEWHERE)
TIMEOUT_S = 300
# the rostests that launch the whole stack (sim_race.launch: both cars' estimators and MPCCs, the
# predictor, the simulator): each needs more than one of the two cores at real time, so one at a time
STACK = pytest.mark.xdist_group("ros_stack")


def whole_stack(launch_file) -> bool:
    return "sim_race.launch" in (TEST_DIR / launch_file).read_text()


# rostests that take longer (race_flood: a baseline and eight 10 s floods after the stack starts)
TIMEOUTS = {"race_flood.test": 600}


def run_rostest(launch_file, directory, *launch_args, timeout=TIMEOUT_S, env=None):
    """Run one rostest with its own ROS_HOME and logs in `directory` (and `env` on top of this
    process's environment); fail with its output's tail."""
    if shutil.which("rostest") is None or "ROS_PACKAGE_PATH" not in os.environ:
        pytest.fail("rostest is not available: run the tests through `make test` (it sources env.sh)")
    env = dict(os.environ, ROS_LOG_DIR=str(directory / "log"), ROS_HOME=str(directory), **(env or {}))
    result = subprocess.run(["rostest", "--text", "kmdkl_racing", launch_file] + list(launch_args), env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, timeout=timeout)
    output = result.stdout.decode(errors="replace")
    assert result.returncode == 0, "rostest %s failed:\n%s" % (launch_file, output[-6000:])
    # with --text rostest exits 0 even when its test node fails ("overall test result is not accurate
    # when --text is enabled"): the summary it prints is what counts
    if "* RESULT: SUCCESS" not in output or "* RESULT: FAIL" in output:
        start = min([i for i in (output.find("\nFAIL: "), output.find("\nERROR: ")) if i >= 0] or [len(output)])
        failures = output[start:output.find("\nRan ", start)] if start < len(output) else ""
        pytest.fail("rostest %s failed:\n%s\n...\n%s" % (launch_file, failures[:6000], output[-3000:]))
    return output


@pytest.mark.ros
@pytest.mark.parametrize("launch_file", [pytest.param(name, marks=STACK) if whole_stack(name) else name
                                         for name in ROSTESTS])
def test_rostest(launch_file, tmp_path):
    run_rostest(launch_file, tmp_path, timeout=TIMEOUTS.get(launch_file, TIMEOUT_S))
