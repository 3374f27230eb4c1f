"""Faults that need a fresh start (race_bad_start.test): a model file that does not load and a
solver cache whose libraries are corrupt, prepared here on copies (the real ones stay intact)."""
import shutil

import pytest

from kmdkl_racing.control import cache
from kmdkl_racing.paths import config_path
from test_rostests import STACK, run_rostest


def corrupt_cache_copy(target):
    """A copy of this machine's solver cache with every library damaged; the number damaged."""
    source = cache.cache_root() / "mpcc"
    damaged = 0
    if source.is_dir():
        shutil.copytree(str(source), str(target / "mpcc"), ignore=shutil.ignore_patterns(".lock", "build-*"))
        for library in (target / "mpcc").glob("*/*.so"):
            data = library.read_bytes()
            library.write_bytes(data[: len(data) // 2])
            damaged += 1
    target.mkdir(exist_ok=True)
    target.chmod(0o700)
    return damaged


pytestmark = STACK  # the whole stack: one at a time (test_rostests.py)


@pytest.mark.ros
@pytest.mark.slow
def test_a_race_started_with_a_bad_model_and_a_corrupt_solver_cache(tmp_path):
    model = tmp_path / "kmdkl_model"
    shutil.copytree(str(config_path("models") / "kmdkl"), str(model))
    (model / "model.pt").write_bytes(b"these are not torch weights")
    damaged = corrupt_cache_copy(tmp_path / "cache")
    output = run_rostest("race_bad_start.test", tmp_path, "model_dir:=%s" % model, timeout=600,
                         env={"KMDKL_RACING_CACHE": str(tmp_path / "cache")})
    assert "BADSTART predictor label" in output
    for text in ("unknown predictor 'kmdlk'", "unknown private parameter(s) ~stale_afer of state_exchange",
                 "private parameter ~rate of mpcc_node must be a finite number, got 'fast'"):
        assert text in output, "no fatal line with %r" % text
    if damaged:
        rebuilt = [library for library in (tmp_path / "cache" / "mpcc").glob("*/*.so")
                   if cache.verified_library(library.parent, library.stem) is not None]
        assert rebuilt, "no corrupt library was rebuilt"
