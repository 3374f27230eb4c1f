"""The dataset format: one directory per dataset, one compressed .npz per race.

    DIR/dataset.json      {"format": 1, "dt": 0.05, "track": "l_shape", "policy": "aggressive",
                           "races": [...per-race metadata...], ...}
    DIR/race_0000.npz     arrays of one race, all sampled every `dt` seconds:
        t          (T,)    s, time since the start of the race
        ev_state   (T, 6)  EV Cartesian state [x, y, psi, v_lon, v_lat, w_z] (m, rad, m/s, rad/s)
        ov_state   (T, 6)  OV Cartesian state
        ev_frenet  (T, 4)  EV Frenet state [s, e_lat, e_psi, v_lon] (m, m, rad, m/s), s in [0, lap)
        ov_frenet  (T, 4)  OV Frenet state
        ev_lap     (T,)    EV completed laps;  ov_lap (T,) OV completed laps

This module only stores and reads the arrays. Training windows (z_{k-M+1..k}, y_k) are built
from the Frenet arrays by `prediction.training_data.load_windows`, every model step (0.1 s)
apart, starting at every sample, so a 20 Hz log gives twice as many (overlapping) windows as
a 10 Hz one.
"""
import hashlib
import json
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Dict, Iterable, List, Sequence, Tuple

import numpy as np

from ..errors import InputError
from ..track import Track

FORMAT_VERSION = 1
METADATA_FILE = "dataset.json"
RACE_ARRAYS = ("t", "ev_state", "ov_state", "ev_frenet", "ov_frenet", "ev_lap", "ov_lap")
_SHAPES = {"t": (), "ev_state": (6,), "ov_state": (6,), "ev_frenet": (4,), "ov_frenet": (4,),
           "ev_lap": (), "ov_lap": ()}


class DatasetError(InputError):
    """A dataset directory or race file that cannot be read, with the reason."""


@dataclass
class RaceRecord:
    """The arrays of one race (see the module docstring) plus its metadata."""

    arrays: Dict[str, np.ndarray]
    meta: dict = field(default_factory=dict)

    def __post_init__(self):
        missing = [name for name in RACE_ARRAYS if name not in self.arrays]
        if missing:
            raise DatasetError("race record lacks array(s) %s" % missing)
        length = len(self.arrays["t"])
        for name in RACE_ARRAYS:
            array = np.asarray(self.arrays[name])
            if array.shape != (length,) + _SHAPES[name]:
                raise DatasetError("race array %s has shape %s, expected %s"
                                   % (name, array.shape, (length,) + _SHAPES[name]))
            if array.dtype.kind == "f" and not np.all(np.isfinite(array)):
                raise DatasetError("race array %s holds NaN or infinite values" % name)

    def __len__(self) -> int:
        return len(self.arrays["t"])


def write_dataset(directory, races: Sequence[RaceRecord], dt: float, track: Track, **meta) -> Path:
    """Write races and dataset.json into `directory` (created if needed); returns the path."""
    out = Path(directory)
    out.mkdir(parents=True, exist_ok=True)
    entries = []
    for index, race in enumerate(races):
        name = "race_%04d.npz" % index
        np.savez_compressed(out / name, **{key: np.asarray(race.arrays[key]) for key in RACE_ARRAYS})
        entries.append(dict(race.meta, file=name, samples=len(race)))
    metadata = dict(meta, format=FORMAT_VERSION, dt=float(dt), track=track.name,
                    track_length=track.length, races=entries)
    with open(out / METADATA_FILE, "w") as handle:
        json.dump(metadata, handle, indent=1, sort_keys=True)
    return out


def read_metadata(directory) -> dict:
    path = Path(directory) / METADATA_FILE
    try:
        with open(path) as handle:
            metadata = json.load(handle)
    except FileNotFoundError:
        raise DatasetError("%s is not a dataset directory: %s is missing" % (directory, METADATA_FILE)) from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as error:
        raise DatasetError("cannot read %s: %s" % (path, error)) from error
    if not isinstance(metadata, dict) or metadata.get("format") != FORMAT_VERSION:
        found = metadata.get("format") if isinstance(metadata, dict) else type(metadata).__name__
        raise DatasetError("%s has dataset format %r; this code reads format %d" % (path, found, FORMAT_VERSION))
    entries = metadata.get("races", [])
    if not isinstance(entries, list) or not all(isinstance(entry, dict) and isinstance(entry.get("file"), str)
                                                for entry in entries):
        raise DatasetError("%s: races must be a list of entries with a file name, got %r" % (path, entries))
    return metadata


def read_dataset(directory) -> Tuple[dict, List[RaceRecord]]:
    """Metadata and every race of one dataset directory."""
    metadata = read_metadata(directory)
    races = []
    for entry in metadata.get("races", []):
        path = Path(directory) / entry["file"]
        try:
            with np.load(path) as data:
                arrays = {name: data[name] for name in RACE_ARRAYS}
        except (OSError, KeyError, ValueError, EOFError, zipfile.BadZipFile) as error:  # missing, cut or garbage
            raise DatasetError("cannot read race file %s: %s" % (path, error)) from error
        races.append(RaceRecord(arrays, entry))
    return metadata, races


def dataset_hash(directories: Iterable) -> str:
    """SHA-256 over the bytes of every file of the given datasets (for a model's provenance)."""
    digest = hashlib.sha256()
    for directory in sorted(str(d) for d in directories):
        for path in sorted(Path(directory).iterdir()):
            if path.is_file():
                digest.update(path.name.encode())
                digest.update(path.read_bytes())
    return digest.hexdigest()
