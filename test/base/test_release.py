"""One release number: package.xml's <version>, setup.py's (catkin_pkg reads package.xml),
release.VERSION and CHANGELOG.md's newest release agree; `kmdkl-racing --version` prints it."""
import re
import subprocess
import sys
import xml.etree.ElementTree as ElementTree
from pathlib import Path

import pytest

from kmdkl_racing import release

REPOSITORY = Path(__file__).resolve().parents[2]


def package_xml_version() -> str:
    return ElementTree.parse(str(REPOSITORY / "package.xml")).getroot().findtext("version")


def changelog_releases() -> list:
    """The release numbers of CHANGELOG.md's '## [X.Y.Z] - date' headings, newest first."""
    return re.findall(r"^## \[(\d+\.\d+\.\d+)\] - \d{4}-\d{2}-\d{2}$", (REPOSITORY / "CHANGELOG.md").read_text(), re.M)


def test_package_xml_and_the_constant_agree():
    assert re.fullmatch(r"\d+\.\d+\.\d+", release.VERSION)
    assert package_xml_version() == release.VERSION


def test_setup_py_takes_the_version_from_package_xml(monkeypatch):
    python_setup = pytest.importorskip("catkin_pkg.python_setup", reason="catkin_pkg (the ROS set-up) reads setup.py")
    captured = {}
    monkeypatch.chdir(REPOSITORY)  # generate_distutils_setup reads ./package.xml
    monkeypatch.setattr("setuptools.setup", lambda **arguments: captured.update(arguments))
    source = (REPOSITORY / "setup.py").read_text()
    exec(compile(source, "setup.py", "exec"), {"__name__": "__main__"})
    assert captured["version"] == release.VERSION
    assert python_setup  # the module setup.py imports


def test_the_changelog_has_the_release_on_top_and_each_release_once():
    releases = changelog_releases()
    assert releases and releases[0] == release.VERSION
    assert len(releases) == len(set(releases))
    assert [tuple(map(int, r.split("."))) for r in releases] == sorted(
        (tuple(map(int, r.split("."))) for r in releases), reverse=True)


def test_the_command_prints_the_release_and_the_commit():
    output = subprocess.run([sys.executable, str(REPOSITORY / "bin" / "kmdkl-racing"), "--version"],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, check=True, timeout=60,
                            env={"PYTHONPATH": str(REPOSITORY / "src"), "PATH": "/usr/bin:/bin"}).stdout.decode()
    assert re.fullmatch(r"kmdkl_racing %s \((commit [0-9a-f]{7}(, with local changes)?|no git checkout)\)\n"
                        % re.escape(release.VERSION), output), output


def test_without_a_checkout_the_commit_is_unknown(tmp_path):
    assert release.git_commit(tmp_path) == {"commit": None, "dirty": None}
    assert release.version_line(tmp_path) == "kmdkl_racing %s (no git checkout)" % release.VERSION
    assert release.release_info(tmp_path) == {"version": release.VERSION, "commit": None, "dirty": None}
