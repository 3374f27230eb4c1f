"""Open-loop replay: a predictor predicts on a recorded race it did not drive, and each
prediction is scored against what the OV then did.

Closed-loop errors compare predictors on different trajectories (each on the races it
produced itself); replaying every predictor on the same logs compares them on identical
windows. At every prediction time of the log (`prediction_dt` apart, from the first time at
which every predictor has a full history, `history_length` steps) the predictor gets what
the EV had then: in a realistic log its own estimate and the OV's state as received
(`ev_est_frenet`, `ov_recv_*`), in an ideal log the true states; the EV's plan of the
previous control tick as `ev_plan`, the OV's own plan as `ov_plan` (both made `plan_dt`
apart). Predictions whose horizon runs past the end of the race are not made. The scores are against
the OV's true states: Frenet longitudinal/lateral errors of the mean at every step, the 2-D
NLL and whether the actual (x, y) lies inside the 1- and 2-sigma ellipses. As in the race, a
recalibrated predictor (`prediction.calibrated.CalibratedPredictor`) `observe`s the OV's state as
the EV had it at every log row up to the prediction, so it scores its matured predictions and
adapts its scales in the replay too.
"""
from dataclasses import dataclass
from typing import Dict

import numpy as np

from .. import metrics
from ..prediction.base import InteractionHistory
from ..prediction.calibrated import CalibratedPredictor
from ..track import Track
from ..trajectory import align_plan
from ..vehicle_state import EV, OV


@dataclass
class OpenLoopScores:
    """Per prediction k and step h: errors (K, N), nll (K, N), inside_1 / inside_2 (K, N) bools,
    plus the prediction time t (K,) and the true gap s_ov - s_ev then (K,)."""

    t: np.ndarray
    gap: np.ndarray
    lon_error: np.ndarray
    lat_error: np.ndarray
    nll: np.ndarray
    inside_1: np.ndarray
    inside_2: np.ndarray

    def __len__(self) -> int:
        return len(self.t)


def _views(log: Dict[str, np.ndarray]):
    """What the EV saw per tick: its own Frenet state, the OV's Frenet and Cartesian state."""
    if "ev_est_frenet" in log:
        return log["ev_est_frenet"], log["ov_recv_frenet"], log["ov_recv_state"]
    return log["ev_frenet"], log["ov_frenet"], log["ov_state"]


def prediction_ticks(log: Dict[str, np.ndarray], stride: int, history_length: int, horizon_s: float) -> np.ndarray:
    """Log rows at which every predictor can predict and be scored: every `stride`-th tick once a
    full history of finite views exists, while the whole horizon still lies inside the race."""
    ev_view, ov_view, _ = _views(log)
    finite = np.all(np.isfinite(ev_view), axis=1) & np.all(np.isfinite(ov_view), axis=1)
    first = int(np.argmax(finite)) if finite.any() else len(finite)
    rows = np.arange(first + stride * (history_length - 1), len(log["t"]), stride)
    keep = [row for row in rows if finite[row - stride * np.arange(history_length)].all()
            and log["t"][row] + horizon_s <= log["t"][-1] + 1e-9]
    return np.array(keep, dtype=int)


def replay(track: Track, log: Dict[str, np.ndarray], predictor, rows: np.ndarray, stride: int,
           plan_dt: float) -> OpenLoopScores:
    """Run `predictor` at the given log rows and score every prediction (see the module docstring)."""
    ev_view, ov_view, ov_state_view = _views(log)
    t = log["t"]
    horizon, dt = predictor.horizon, predictor.dt
    means, covs, xy_means, one_sigma = [], [], [], []
    seen_stamps = log["ov_recv_stamp"] if "ov_recv_stamp" in log else t
    stamps = seen_stamps[rows]
    observed, next_row = -np.inf, 0
    recalibrated = isinstance(predictor, CalibratedPredictor)  # only a recalibrated predictor takes positions
    for row, stamp in zip(rows, stamps):
        for seen in range(next_row, row + 1) if recalibrated else ():  # what the EV learnt of the OV up to
            if np.isfinite(seen_stamps[seen]) and seen_stamps[seen] > observed:  # this tick, as in the race
                predictor.observe(float(seen_stamps[seen]), ov_state_view[seen, :2])
                observed = float(seen_stamps[seen])
        next_row = row + 1
        window = row - stride * np.arange(predictor.history_length)[::-1]
        now = float(stamp)  # the time of the OV state the prediction starts from
        plans = {}
        for name in (EV, OV):
            previous = max(row - 1, 0)
            plans[name] = align_plan(track, float(t[previous]), plan_dt, log["%s_plan_frenet" % name][previous],
                                     now, horizon, dt)
        history = InteractionHistory(stamp=now, ev_frenet=ev_view[window], ov_frenet=ov_view[window],
                                     ov_state=ov_state_view[row], ev_plan=plans[EV], ov_plan=plans[OV])
        distribution = predictor.predict(history)
        means.append(distribution.frenet_mean)
        xy_means.append(distribution.xy_mean)
        covs.append(distribution.xy_cov)
        one_sigma.append(distribution.one_sigma_scales())
    if not len(rows):
        empty = np.zeros((0, horizon))
        return OpenLoopScores(np.zeros(0), np.zeros(0), empty, empty, empty, empty.astype(bool), empty.astype(bool))
    means, xy_means, covs = np.array(means), np.array(xy_means), np.array(covs)
    # clipped to the log's end: prediction_ticks admits a horizon up to 1e-9 s past it, as scoring does
    times = np.minimum(np.asarray(stamps, dtype=float)[:, None] + dt * np.arange(1, horizon + 1)[None, :], t[-1])
    actual = metrics.actual_frenet_at(track, times.ravel(), t, log["ov_frenet"]).reshape(len(rows), horizon, 4)
    actual_xy = np.stack([np.interp(times, t, log["ov_state"][:, i]) for i in range(2)], axis=-1)
    lon, lat = metrics.last_step_errors(track, means, actual)
    nll = metrics.gaussian_nll(xy_means.reshape(-1, 2), covs.reshape(-1, 2, 2), actual_xy.reshape(-1, 2))
    distance = metrics.mahalanobis_squared(xy_means.reshape(-1, 2), covs.reshape(-1, 2, 2), actual_xy.reshape(-1, 2))
    shape = (len(rows), horizon)
    inside = metrics.inside_sets(distance.reshape(shape), np.array(one_sigma))
    gap = track.gap(log["ov_frenet"][rows, 0], log["ev_frenet"][rows, 0])
    return OpenLoopScores(np.asarray(stamps, dtype=float), gap, lon, lat, nll.reshape(shape), inside[1], inside[2])

