"""The predicted trajectory distribution of the opponent: the one type prediction produces and
control, the nodes and the applications consume, and the re-timing of a planned trajectory.
"""
from dataclasses import dataclass
from typing import Optional

import numpy as np

from .track import Track, wrap_angle

#: the largest one_sigma_scale: the 1-sigma set (radius sqrt(r)) stays inside the 2-sigma one (radius 2)
MAX_ONE_SIGMA_SCALE = 4.0


@dataclass
class TrajectoryDistribution:
    """The OV's predicted distribution at steps 1..N after `stamp`.

    frenet_mean (N, 4) with s wrapped to the lap; frenet_cov (N, 4, 4); xy_mean (N, 2);
    psi (N,); xy_cov (N, 2, 2) in m^2 (variances, not standard deviations); samples
    (Q, N, 4) when the predictor is sample-based.

    Calibration (`prediction.calibration`): a recalibrated prediction's covariances are the
    predictor's own multiplied per step by covariance_scale (N,) (None: not recalibrated), which
    makes their 2-sigma ellipses the calibrated 86 % sets; the calibrated 39 % sets are their
    1-sigma ellipses with the variance multiplied by one_sigma_scale (N,) (None: 1; see
    `one_sigma_scales`); ood_score in [0, 1] and ood_flag say how far the recent outcomes are from the validation
    data (None / False when not scored); calibration names the mode ("online", "offline",
    "none"). The samples stay the predictor's own. model_id names the trained model that made it
    (`prediction.cards.model_id`; empty for a predictor without a model file and for a stand-in).
    """

    predictor: str
    stamp: float
    dt: float
    frenet_mean: np.ndarray
    frenet_cov: np.ndarray
    xy_mean: np.ndarray
    psi: np.ndarray
    xy_cov: np.ndarray
    computation_time: float = 0.0
    samples: Optional[np.ndarray] = None
    covariance_scale: Optional[np.ndarray] = None
    one_sigma_scale: Optional[np.ndarray] = None
    ood_score: Optional[float] = None
    ood_flag: bool = False
    calibration: str = "none"
    model_id: str = ""

    @property
    def horizon(self) -> int:
        return self.frenet_mean.shape[0]

    def one_sigma_scales(self) -> np.ndarray:
        """(N,) one_sigma_scale, ones when there is none."""
        if self.one_sigma_scale is None:
            return np.ones(self.horizon)
        return np.asarray(self.one_sigma_scale, dtype=float)


def align_plan(track: Track, plan_stamp: float, plan_dt: float, plan_frenet, stamp: float,
               horizon: int, dt: float) -> np.ndarray:
    """Re-time a planned Frenet trajectory to steps 1..horizon after `stamp`.

    plan_frenet (P, 4) holds the plan's states at plan_stamp + plan_dt * (0..P-1). The plan
    is linearly interpolated (s unwrapped), and continued at its last speed past its end.
    """
    plan = np.asarray(plan_frenet, dtype=float)
    s = track.unwrap(plan[:, 0])
    plan_times = plan_stamp + plan_dt * np.arange(plan.shape[0])
    times = stamp + dt * np.arange(1, horizon + 1)
    out = np.empty((horizon, 4))
    columns = [s, plan[:, 1], np.unwrap(plan[:, 2]), plan[:, 3]]
    for i, column in enumerate(columns):
        out[:, i] = np.interp(times, plan_times, column)
    beyond = times > plan_times[-1]
    out[beyond, 0] = s[-1] + (times[beyond] - plan_times[-1]) * max(plan[-1, 3], 0.0)
    out[:, 0] = track.wrap(out[:, 0])
    out[:, 2] = wrap_angle(out[:, 2])
    return out
