"""rosdep, offline: every key of package.xml resolves, through rosdistro or the repository's sources file.

`rosdep check --from-paths . --ignore-src` needs the network (rosdep update); this test checks the same
keys against test/ros/rosdistro_keys.yaml (what rosdistro resolves them to, written by
tools/rosdistro_keys.py from a rosdistro checkout) and rosdep/kmdkl_racing.yaml (the pip-only ones).
"""
import re
from pathlib import Path

import pytest
import yaml

catkin_pkg = pytest.importorskip("catkin_pkg.package", reason="catkin_pkg comes with the ROS set-up")

ROOT = Path(__file__).resolve().parents[2]
SOURCES = ROOT / "rosdep" / "kmdkl_racing.yaml"
UPSTREAM = Path(__file__).resolve().parent / "rosdistro_keys.yaml"
CAR_PLATFORMS = ("ubuntu", "debian")  # the cars (Ubuntu 20.04) and the development machines (Debian 12)


def package_keys():
    package = catkin_pkg.parse_package(str(ROOT / "package.xml"))
    groups = (package.buildtool_depends, package.build_depends, package.build_export_depends,
              package.exec_depends, package.test_depends)
    return {dep.name for group in groups for dep in group}


def pinned(path):
    names = set()
    for line in path.read_text().splitlines():
        match = re.match(r"\s*([A-Za-z0-9_.\-]+)\s*==", line)
        if match:
            names.add(match.group(1).lower())
    return names


def test_every_key_of_package_xml_is_known_to_rosdistro_or_the_sources_file():
    upstream = yaml.safe_load(UPSTREAM.read_text())["keys"]
    ours = yaml.safe_load(SOURCES.read_text())
    unknown = sorted(package_keys() - set(upstream) - set(ours))
    assert unknown == [], ("rosdep keys that neither rosdistro (%s) nor %s defines: %s; run tools/rosdistro_keys.py "
                           "on a rosdistro checkout or add a rule" % (UPSTREAM.name, SOURCES.name, unknown))
    assert not set(ours) & set(upstream), "the sources file shadows rosdistro keys: %s" % sorted(set(ours) & set(upstream))
    assert set(ours) <= package_keys(), "rules nothing uses: %s" % sorted(set(ours) - package_keys())
    stale = sorted(set(upstream) - package_keys())
    assert stale == [], "%s lists keys package.xml no longer has: %s (rerun the tool)" % (UPSTREAM.name, stale)


def test_the_python_libraries_the_code_imports_are_declared():
    keys = package_keys()
    for key in ("python3-numpy", "python3-scipy", "python3-yaml", "python3-matplotlib", "python3-tqdm",
                "casadi-pip", "python3-torch-pip", "python3-gpytorch-pip", "python3-gtsam-pip", "python3-rosbags-pip",
                "ackermann_msgs", "tf2_ros", "robot_state_publisher"):
        assert key in keys, "package.xml does not declare %s" % key


def test_each_pip_rule_covers_the_platforms_and_installs_a_pinned_package():
    pins = pinned(ROOT / "requirements.txt") | pinned(ROOT / "requirements-car.txt")
    for key, rule in yaml.safe_load(SOURCES.read_text()).items():
        assert key.endswith("-pip"), "%s: a pip rule's key ends in -pip (rosdistro's convention)" % key
        for platform in CAR_PLATFORMS:
            packages = rule[platform]["pip"]["packages"]
            assert packages, "%s has no pip package for %s" % (key, platform)
            for name in packages:
                assert name.lower() in pins, "%s installs %s, which no requirements file pins" % (key, name)


def test_the_installation_page_installs_a_car_with_rosdep_and_the_sources_file():
    page = (ROOT / "docs" / "operations" / "installing.md").read_text()
    assert "rosdep install --from-paths . --ignore-src" in page
    assert "rosdep/kmdkl_racing.yaml" in page
