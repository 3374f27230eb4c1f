"""The package's release: one version number, and the commit the running code comes from.

The number is package.xml's `<version>`; setup.py gets it from there (catkin_pkg's
`generate_distutils_setup` reads package.xml), and `VERSION` below is its copy for the code, so
that an installed package (a car's catkin install space, without package.xml beside the
modules) knows its release without reading a file. test/base/test_release.py fails when
package.xml, setup.py's arguments, `VERSION` and CHANGELOG.md's newest release disagree.

Who records it: `kmdkl-racing --version`, every node's diagnostics (the `release` key of each
status, ros/diagnostics.py), result.json (`package_version`, the headless race and
race_monitor), the experiment's protocol.json, and a trained model's model.json.
"""
import subprocess
from pathlib import Path
from typing import Dict, Optional

#: the release, as package.xml's <version> (semantic versioning; CHANGELOG.md says what each one holds)
VERSION = "0.7.0"


def git_commit(root: Optional[Path] = None) -> Dict[str, Optional[object]]:
    """{"commit": the git HEAD of `root` (default: this source tree), "dirty": whether tracked files
    differ from it}; both None where there is no git checkout (an installed package, no git)."""
    root = Path(root) if root is not None else Path(__file__).resolve().parents[2]
    commit, dirty = None, None
    try:
        head = subprocess.run(["git", "-C", str(root), "rev-parse", "HEAD"], stdout=subprocess.PIPE,
                              stderr=subprocess.DEVNULL, timeout=10)
        if head.returncode == 0:
            commit = head.stdout.decode().strip() or None
            status = subprocess.run(["git", "-C", str(root), "status", "--porcelain", "--untracked-files=no"],
                                    stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, timeout=30)
            dirty = bool(status.stdout.strip()) if status.returncode == 0 else None
    except (OSError, subprocess.SubprocessError):
        pass
    return {"commit": commit, "dirty": dirty}


def release_info(root: Optional[Path] = None) -> Dict[str, Optional[object]]:
    """{"version", "commit", "dirty"} of the code running now (commit and dirty: `git_commit`)."""
    return dict(version=VERSION, **git_commit(root))


def version_line(root: Optional[Path] = None) -> str:
    """What `kmdkl-racing --version` prints: 'kmdkl_racing 0.3.0 (commit 51ee30e)', '+ local changes'
    when the checkout differs from its commit, '(no git checkout)' without one."""
    info = git_commit(root)
    if info["commit"] is None:
        return "kmdkl_racing %s (no git checkout)" % VERSION
    return "kmdkl_racing %s (commit %s%s)" % (VERSION, str(info["commit"])[:7], ", with local changes" if info["dirty"] else "")
