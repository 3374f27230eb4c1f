"""Training windows plus the states around them, and the train/validation/test split.

The windows (z, y) come from `load_races_with_windows`, the one loader, which reads each
race file once (`data.dataset` stores and reads the arrays). Multi-step training (the DNN) and the full-horizon test metrics
also need each window's Frenet states: the history of both cars and the next N steps.
`load_training_data` takes them from the same races with the same window indices
(`features.window_indices`) as `features.training_windows`.
"""
from dataclasses import dataclass
from typing import Iterable, Sequence, Tuple

import numpy as np

from ..data.dataset import DatasetError, read_dataset
from ..errors import InputError
from ..track import Track
from .features import FeatureSpec, one_step_targets, training_windows, window_indices


@dataclass
class TrainingData:
    """K windows: z (K, M, 10), y (K, 4), race_ids (K,), and per window the Frenet states
    ov_history, ev_history (K, M, 4) (oldest first, the last row being now), ov_state (K, 6)
    (the OV's Cartesian state now), ov_future, ev_future (K, N, 4) (steps 1..N; NaN past the
    end of the race) and has_future (K,) (all N future steps exist)."""

    z: np.ndarray
    y: np.ndarray
    race_ids: np.ndarray
    ov_history: np.ndarray
    ev_history: np.ndarray
    ov_state: np.ndarray
    ov_future: np.ndarray
    ev_future: np.ndarray
    has_future: np.ndarray

    def __len__(self) -> int:
        return len(self.y)

    def future_displacement(self, track: Track) -> np.ndarray:
        """(K, N, 4) c_ov(k+n) - c_ov(k) (s wrapped, e_psi wrapped): the DNN's targets."""
        return one_step_targets(track, self.ov_history[:, -1:, :], self.ov_future)


def _race_states(race, spec: FeatureSpec, stride: int, horizon: int):
    ov, ev = race.arrays["ov_frenet"].astype(float), race.arrays["ev_frenet"].astype(float)
    length = len(ov)
    last, past = window_indices(length, spec.history, stride)
    future = last[:, None] + stride * np.arange(1, horizon + 1)[None, :]
    has_future = future[:, -1] < length
    clipped = np.minimum(future, length - 1)
    ov_future, ev_future = ov[clipped], ev[clipped]
    beyond = future >= length
    ov_future[beyond] = np.nan
    ev_future[beyond] = np.nan
    return ov[past], ev[past], race.arrays["ov_state"][last].astype(float), ov_future, ev_future, has_future


def load_races_with_windows(directories: Iterable, track: Track, spec: FeatureSpec):
    """Every race of the given datasets, read once, and all their training windows.

    Returns races, a list of (RaceRecord, stride) with stride the samples per model step
    spec.dt, and Z (K, M, 10) float32, Y (K, 4) float32 and race_ids (K,) int (the race's
    index in `races`, a running index over all races of all directories, for splits that
    keep a race together).
    """
    races = []
    for directory in directories:
        metadata, records = read_dataset(directory)
        if metadata.get("track") != track.name:
            raise DatasetError("dataset %s was recorded on track %r, not %r"
                               % (directory, metadata.get("track"), track.name))
        stride = int(round(spec.dt / metadata["dt"]))
        if stride < 1 or abs(stride * metadata["dt"] - spec.dt) > 1e-6:
            raise DatasetError("dataset %s has dt %.4f s, which does not divide the model step %.4f s"
                               % (directory, metadata["dt"], spec.dt))
        races.extend((race, stride) for race in records)
    windows = [training_windows(track, race.arrays["ev_frenet"], race.arrays["ov_frenet"], spec, stride)
               for race, stride in races]
    if sum(len(y) for _, y in windows) == 0:
        raise DatasetError("no training windows in %s" % list(directories))
    z, y = (np.concatenate(parts) for parts in zip(*windows))
    race_ids = np.concatenate([np.full(len(targets), index) for index, (_, targets) in enumerate(windows)])
    return races, z, y, race_ids


def load_windows(directories: Iterable, track: Track, spec: FeatureSpec):
    """Z (K, M, 10) float32, Y (K, 4) float32 and race_ids (K,) int of the given datasets
    (see `load_races_with_windows`)."""
    return load_races_with_windows(directories, track, spec)[1:]


def load_training_data(directories: Sequence, track: Track, spec: FeatureSpec, horizon: int) -> TrainingData:
    """All windows of the datasets with their states (see `TrainingData`)."""
    races, z, y, race_ids = load_races_with_windows(directories, track, spec)
    states = (np.concatenate(arrays) for arrays in zip(*(_race_states(race, spec, stride, horizon)
                                                          for race, stride in races)))
    return TrainingData(z, y, race_ids, *states)


def concatenate(first: TrainingData, second: TrainingData) -> TrainingData:
    """The windows of both, `second`'s after `first`'s, its races numbered after `first`'s."""
    offset = int(first.race_ids.max()) + 1 if len(first) else 0
    parts = {}
    for name in ("z", "y", "race_ids", "ov_history", "ev_history", "ov_state", "ov_future", "ev_future",
                 "has_future"):
        a, b = getattr(first, name), getattr(second, name)
        if name == "race_ids":
            b = b + offset
        if a.shape[1:] != b.shape[1:]:
            raise ValueError("cannot join windows with %s of shape %s and %s" % (name, a.shape[1:], b.shape[1:]))
        parts[name] = np.concatenate([a, b])
    return TrainingData(**parts)


def split_indices(race_ids: np.ndarray, fractions: Sequence[float], seed: int,
                  by: str = "race") -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Random train/validation/test index arrays, pooled over all datasets (no policy labels).

    by="race" assigns whole races to a split (each split gets at least one race), so that
    overlapping windows of one race never sit on both sides; by="window" draws windows.
    """
    fractions = np.asarray(fractions, dtype=float)
    if fractions.shape != (3,) or np.any(fractions <= 0.0):
        raise InputError("split must be three positive fractions (train, validation, test), got %s"
                         % (fractions.tolist(),))
    fractions = fractions / fractions.sum()
    rng = np.random.default_rng(seed)
    if by == "window":
        order = rng.permutation(len(race_ids))
        cut = np.round(np.cumsum(fractions)[:2] * len(order)).astype(int)
        return tuple(np.sort(part) for part in np.split(order, cut))
    if by != "race":
        raise InputError("split_by must be 'race' or 'window', got %r" % by)
    races = rng.permutation(np.unique(race_ids))
    if len(races) < 3:
        raise InputError("a race-level split needs at least 3 races, the data has %d (use split_by: window)"
                         % len(races))
    counts = np.maximum(1, np.round(fractions[1:] * len(races)).astype(int))
    test_races = races[:counts[1]]
    validation_races = races[counts[1]:counts[1] + counts[0]]
    train_races = races[counts[1] + counts[0]:]
    if len(train_races) == 0:
        raise InputError("too few races (%d) to leave any for training" % len(races))
    return tuple(np.flatnonzero(np.isin(race_ids, part)) for part in (train_races, validation_races, test_races))
