"""Per-feature standardisation of the model inputs and targets, fitted on the training split.

Saved in the model's JSON (not in the weights), so a model file states the units it expects.
"""
from dataclasses import dataclass

import numpy as np

MIN_STD = 1e-6  # a constant feature (e.g. a curvature never seen to change) keeps scale 1


def _std(values: np.ndarray, axis) -> np.ndarray:
    std = values.std(axis=axis)
    return np.where(std < MIN_STD, 1.0, std)


@dataclass
class Normalization:
    """z -> (z - z_mean) / z_std per feature; y likewise, per output (and per step for the DNN)."""

    z_mean: np.ndarray
    z_std: np.ndarray
    y_mean: np.ndarray
    y_std: np.ndarray

    @classmethod
    def fit(cls, windows: np.ndarray, targets: np.ndarray) -> "Normalization":
        """windows (K, M, F); targets (K, ...) normalised over the first axis."""
        windows = np.asarray(windows, dtype=float)
        targets = np.asarray(targets, dtype=float)
        flat = windows.reshape(-1, windows.shape[-1])
        return cls(flat.mean(axis=0), _std(flat, 0), targets.mean(axis=0), _std(targets, 0))

    def windows(self, windows) -> np.ndarray:
        return (np.asarray(windows, dtype=float) - self.z_mean) / self.z_std

    def targets(self, targets) -> np.ndarray:
        return (np.asarray(targets, dtype=float) - self.y_mean) / self.y_std

    def to_dict(self) -> dict:
        return {key: np.asarray(getattr(self, key)).tolist() for key in ("z_mean", "z_std", "y_mean", "y_std")}

    @classmethod
    def from_dict(cls, data: dict, feature_count: int, target_shape) -> "Normalization":
        """Rebuild from `to_dict` output, checking the shapes (ValueError names the field)."""
        expected = {"z_mean": (feature_count,), "z_std": (feature_count,),
                    "y_mean": tuple(target_shape), "y_std": tuple(target_shape)}
        values = {}
        for key, shape in expected.items():
            array = np.asarray(data[key], dtype=float)
            if array.shape != shape or not np.all(np.isfinite(array)):
                raise ValueError("normalization %s has shape %s (expected %s) or non-finite values"
                                 % (key, array.shape, shape))
            if key.endswith("std") and np.any(array <= 0.0):
                raise ValueError("normalization %s must be positive" % key)
            values[key] = array
        return cls(**values)
