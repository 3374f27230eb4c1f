"""Compiled-solver cache: generated C code and shared libraries outside the source tree.

The directory is `$KMDKL_RACING_CACHE`, else `$XDG_CACHE_HOME/kmdkl_racing`, else
`~/.cache/kmdkl_racing`; each problem structure gets a sub-directory named by a hash of
everything that goes into the generated code. Several processes may need the same
library at once (parallel data generation, pytest-xdist): an exclusive lock on a file in
that directory lets the first compile while the others wait and then load its result, and
the library is compiled under a private temporary name and renamed into place (atomic on
POSIX), so nobody ever loads a half-written file, even after a crash mid-compile.
"""
import fcntl
import hashlib
import json
import logging
import os
import shutil
import subprocess
import tempfile
import time
from pathlib import Path
from typing import Callable, Dict, Sequence

from ..errors import InputError

LOG = logging.getLogger(__name__)


def cache_root() -> Path:
    """Where compiled solvers live (see the module docstring for the search order)."""
    explicit = os.environ.get("KMDKL_RACING_CACHE")
    if explicit:
        return Path(explicit)
    xdg = os.environ.get("XDG_CACHE_HOME")
    if xdg:
        return Path(xdg) / "kmdkl_racing"
    return Path.home() / ".cache" / "kmdkl_racing"


def structure_hash(key: Dict) -> str:
    """A short stable hash of a JSON-serialisable description of a problem structure."""
    text = json.dumps(key, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode("utf-8")).hexdigest()[:16]


def compiled_library(name: str, key: Dict, write_source: Callable[[Path], None], compiler: str,
                     flags: Sequence[str]) -> Path:
    """Path of the shared library `name`.so for `key`, generating and compiling it if needed.

    `write_source(directory)` must write `name`.c into `directory`. The key (with the
    compiler command) is stored next to the library for whoever inspects the cache.
    """
    directory = cache_root() / "mpcc" / ("%s-%s" % (name, structure_hash(key)))
    library = directory / ("%s.so" % name)
    if library.is_file():
        return library
    directory.mkdir(parents=True, exist_ok=True)
    with open(str(directory / ".lock"), "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        if not library.is_file():
            _compile(name, key, write_source, compiler, flags, directory, library)
    return library


def _compile(name: str, key: Dict, write_source: Callable[[Path], None], compiler: str, flags: Sequence[str],
             directory: Path, library: Path) -> None:
    if shutil.which(compiler) is None:
        raise InputError("C compiler %r not found: install it or set solver.compile: false in the MPCC config"
                         % compiler)
    LOG.warning("compiling %s for this problem structure (once; cached in %s)", name, directory)
    started = time.perf_counter()
    with tempfile.TemporaryDirectory(dir=str(directory), prefix="build-") as scratch:
        scratch_path = Path(scratch)
        write_source(scratch_path)
        source = scratch_path / ("%s.c" % name)
        output = scratch_path / ("%s.so" % name)
        command = [compiler, *flags, "-fPIC", "-shared", str(source), "-o", str(output), "-lm"]
        result = subprocess.run(command, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                universal_newlines=True)
        if result.returncode != 0:
            raise RuntimeError("compiling the MPCC solver failed (%s):\n%s" % (" ".join(command),
                                                                              result.stdout[-4000:]))
        description = dict(key, command=command)
        (scratch_path / "key.json").write_text(json.dumps(description, indent=1, sort_keys=True))
        os.replace(str(scratch_path / "key.json"), str(directory / "key.json"))
        os.replace(str(output), str(library))
    LOG.info("compiled %s in %.1f s into %s", name, time.perf_counter() - started, library)
