"""Where the package's shipped files (config/, default models) live, without fixed paths.

The source checkout is found relative to this file; an installed package (catkin install
space) is found through the KMDKL_RACING_ROOT environment variable or rospkg when present.
"""
import os
from pathlib import Path


def package_root() -> Path:
    """The directory that holds package.xml and config/."""
    override = os.environ.get("KMDKL_RACING_ROOT")
    if override and (Path(override) / "config").is_dir():
        return Path(override)
    source_root = Path(__file__).resolve().parents[2]
    if (source_root / "package.xml").is_file():
        return source_root
    try:
        import rospkg

        return Path(rospkg.RosPack().get_path("kmdkl_racing"))
    except Exception as error:  # rospkg missing or package not on ROS_PACKAGE_PATH
        raise FileNotFoundError(
            "cannot locate the kmdkl_racing package directory; set KMDKL_RACING_ROOT") from error


def config_path(*parts: str) -> Path:
    """Path of a file under config/, e.g. config_path('tracks', 'l_shape.yaml')."""
    return package_root().joinpath("config", *parts)


def default_track_path() -> Path:
    return config_path("tracks", "l_shape.yaml")
