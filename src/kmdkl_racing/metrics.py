"""Metrics of the paper's Table I and of the unseen-policy and calibration studies.

Prediction errors are measured in the Frenet frame: longitudinal error = the wrapped
difference of s, lateral error = the difference of e_lat, between the predicted mean at the
last step N and the OV's actual state N steps after the prediction, counted only for
predictions made while 0 <= s_ov - s_ev <= 2 m (the EV close behind). NLL and calibration use
the predicted Cartesian (x, y) Gaussian of a step against the actual (x, y).
"""
import math
from typing import Dict, Iterable, Sequence, Tuple

import numpy as np

from .track import Track

#: probability mass of a 2-D Gaussian inside its k-sigma ellipse: 1 - exp(-k^2 / 2)
NOMINAL_COVERAGE = {1: 1.0 - np.exp(-0.5), 2: 1.0 - np.exp(-2.0)}
#: smallest variance (m^2) added to a covariance before inverting it
COVARIANCE_FLOOR = 1e-6


def actual_frenet_at(track: Track, times, log_t, log_frenet) -> np.ndarray:
    """The OV's logged Frenet state interpolated at `times` (s unwrapped for interpolation).

    Times outside the log give NaN rows, so callers can drop predictions whose horizon runs
    past the end of the race.
    """
    log_t = np.asarray(log_t, dtype=float)
    frenet = np.asarray(log_frenet, dtype=float)
    unwrapped_s = track.unwrap(frenet[:, 0])
    times = np.asarray(times, dtype=float)
    columns = [unwrapped_s, frenet[:, 1], np.unwrap(frenet[:, 2]), frenet[:, 3]]
    out = np.column_stack([np.interp(times, log_t, column) for column in columns])
    out[:, 0] = track.wrap(out[:, 0])
    outside = (times < log_t[0]) | (times > log_t[-1])
    out[outside] = np.nan
    return out


def proximity_mask(track: Track, ov_s, ev_s, window: Tuple[float, float] = (0.0, 2.0)) -> np.ndarray:
    """True where the EV is close behind the OV: window[0] <= s_ov - s_ev <= window[1]."""
    gap = track.gap(ov_s, ev_s)
    return (gap >= window[0]) & (gap <= window[1])


def last_step_errors(track: Track, predicted_last, actual_last) -> Tuple[np.ndarray, np.ndarray]:
    """Longitudinal (wrapped s) and lateral (e_lat) errors of predicted vs actual Frenet states."""
    predicted = np.asarray(predicted_last, dtype=float)
    actual = np.asarray(actual_last, dtype=float)
    return track.gap(predicted[..., 0], actual[..., 0]), predicted[..., 1] - actual[..., 1]


def covariance_ellipse(cov, k: float) -> Tuple[float, float, float]:
    """Full axis lengths (diameters) and orientation (rad) of the k-sigma ellipse of a 2x2 covariance."""
    values, vectors = np.linalg.eigh(np.asarray(cov, dtype=float))
    values = np.clip(values, 0.0, None)
    major = 2.0 * k * math.sqrt(values[1])
    minor = 2.0 * k * math.sqrt(values[0])
    return major, minor, math.atan2(vectors[1, 1], vectors[0, 1])


def _regularised(cov, floor: float = COVARIANCE_FLOOR) -> np.ndarray:
    cov = np.asarray(cov, dtype=float)
    return cov + floor * np.eye(cov.shape[-1])


def _mahalanobis(residual: np.ndarray, cov: np.ndarray) -> np.ndarray:
    """residual^T cov^-1 residual per row; `cov` already regularised."""
    solved = np.linalg.solve(cov, residual[..., None])[..., 0]
    return np.einsum("...i,...i->...", residual, solved)


def gaussian_nll(mean, cov, actual, floor: float = COVARIANCE_FLOOR) -> np.ndarray:
    """Negative log-likelihood of `actual` under N(mean, cov + floor I), per row (any dimension d).

    The training's test metrics (`prediction.training`) pass smaller floors: the variances of
    one-step deltas lie far below the evaluation's 1e-6 m^2.
    """
    mean = np.asarray(mean, dtype=float)
    actual = np.asarray(actual, dtype=float)
    cov = _regularised(cov, floor)
    d = mean.shape[-1]
    _, logdet = np.linalg.slogdet(cov)
    return 0.5 * (_mahalanobis(actual - mean, cov) + logdet + d * np.log(2.0 * np.pi))


def mahalanobis_squared(mean, cov, actual) -> np.ndarray:
    residual = np.asarray(actual, dtype=float) - np.asarray(mean, dtype=float)
    return _mahalanobis(residual, _regularised(cov))


def inside_sets(d2, one_sigma_scale=1.0) -> Dict[int, np.ndarray]:
    """{k: bools} whether points of squared Mahalanobis distance d2 lie in the predicted k-sigma
    sets (k = 1, 2) of the uncertainty contract (`TrajectoryDistribution`): the 2-sigma ellipse,
    and the 1-sigma ellipse with the variance times `one_sigma_scale` (broadcast to d2). NaN: outside."""
    d2 = np.asarray(d2, dtype=float)
    return {1: d2 <= np.asarray(one_sigma_scale, dtype=float), 2: d2 <= 4.0}


def ellipse_counts(mean, cov, actual, one_sigma_scale=1.0) -> Tuple[np.ndarray, Dict[int, np.ndarray]]:
    """Per horizon step: how many actual points there are, and how many lie inside each k-sigma set
    (`inside_sets`).

    mean, actual: (K, N, 2); cov: (K, N, 2, 2); one_sigma_scale (K, N) or a number. Rows with NaN
    (horizon past the race's end) are not counted. Returns (valid (N,), {k: inside (N,)}).
    """
    d2 = mahalanobis_squared(mean, cov, actual)
    valid = np.isfinite(d2)
    return valid.sum(axis=0), {k: inside.sum(axis=0) for k, inside in inside_sets(d2, one_sigma_scale).items()}


def ellipse_coverage(mean, cov, actual, one_sigma_scale=1.0) -> Dict[int, np.ndarray]:
    """Fraction of actual points inside the predicted k-sigma sets, per horizon step.

    Compare with NOMINAL_COVERAGE[k]; see `ellipse_counts` for the shapes.
    """
    valid, inside = ellipse_counts(mean, cov, actual, one_sigma_scale)
    return {k: inside[k] / np.maximum(valid, 1) for k in inside}


def mean_std(values: Iterable[float]) -> Tuple[float, float]:
    """Mean and (population) standard deviation over races, ignoring NaN; NaN if empty."""
    array = np.asarray(list(values), dtype=float)
    array = array[np.isfinite(array)]
    if array.size == 0:
        return float("nan"), float("nan")
    return float(array.mean()), float(array.std())


def race_outcome_rates(results: Sequence[dict]) -> Dict[str, float]:
    """Table I's per-race rates from race results (result.json dicts).

    overtaking_rate: fraction of races in which the EV overtook at least once;
    minor_collision_rate: mean number of minor contacts per race;
    major_collision_rate: fraction of races with a major collision (a major one ends the race).
    """
    if not results:
        return {"overtaking_rate": float("nan"), "minor_collision_rate": float("nan"),
                "major_collision_rate": float("nan"), "races": 0}
    n = float(len(results))
    return {
        "overtaking_rate": sum(1 for r in results if r["overtakes"] > 0) / n,
        "minor_collision_rate": sum(r["collisions_minor"] for r in results) / n,
        "major_collision_rate": sum(1 for r in results if r["collisions_major"] > 0) / n,
        "races": len(results),
    }
