"""One scoring rule for every predictor, in closed loop (a race's own predictions) and open loop.

A prediction is *scored* when it was made at t >= `start_s` (the same window of every race, for
every predictor: whatever history a predictor needs, it has it by then) and its whole horizon
lies inside the race. Predictions that a CAV stand-in made inside that window (a learned
predictor's input too old, or a failure) are scored too, since the EV drove on them, and counted
(`stand_ins`). The *band* is the scored predictions made while the EV was close behind:
proximity[0] <= s_ov - s_ev <= proximity[1] (true states); in the unseen-policy study also while
the OV's blocking (here: yielding) term was active, i.e. its weight is not zero and the EV is
within its range behind (the race's drawn driver, or the policy file's values).

Scores per prediction, against the OV's true states: the Frenet longitudinal/lateral errors of
the mean at the last step (1.2 s ahead), the 2-D NLL of the last-step (x, y) Gaussian, and per
step whether the actual (x, y) lies inside the 1- and 2-sigma ellipses.

A race's band MSE is a value only when every band prediction has a finite last-step error;
otherwise it is NaN (null in results.json) and the race says why: `band_unscored` counts those
predictions per reason (`UNSCORED`), and the tables count such races. The truth is looked up at
times clipped to the log's last row: the window admits a horizon ending up to 1e-9 s past it
(the times are sums of floats, 2e-13 s past it in the committed ideal run's NMPC(GT)
aggressive_02), which `metrics.actual_frenet_at` (strictly inside) would give as NaN, dropping
the whole race from the MSE cells (the null MSEs of races with band predictions and a finite NLL).
"""
from typing import Dict, Optional, Sequence, Tuple

import numpy as np

from .. import metrics
from ..control.policies import load_policy
from ..session.result import RaceResult
from ..session.scores import logged_one_sigma_scales
from ..track import Track

#: why a band prediction has no finite last-step error (results.json races' `band_unscored`)
UNSCORED = {"truth": "no finite true OV state at the horizon's end",
            "prediction": "a non-finite predicted mean at the last step"}


def prediction_rows(log: Dict[str, np.ndarray]) -> np.ndarray:
    """For each prediction, the index of the log row (control tick) it was made at."""
    return np.clip(np.searchsorted(log["t"], log["pred_t"] - 1e-9), 0, len(log["t"]) - 1)


def blocking_of(result: RaceResult, policy: str) -> Tuple[float, float]:
    """(weight, range m) of the OV's blocking term in a race: the drawn driver's, or the policy file's."""
    driver = result.driver or {}
    if "blocking_weight" in driver:
        return float(driver["blocking_weight"]), float(driver["blocking_range"])
    blocking = load_policy(policy).blocking
    return float(blocking.weight), float(blocking.range)


def band_mask(gap: np.ndarray, proximity: Sequence[float], blocking: Optional[Tuple[float, float]] = None):
    """proximity[0] <= gap <= proximity[1], and, given `blocking` (weight, range), the term active."""
    inside = (gap >= proximity[0]) & (gap <= proximity[1])
    if blocking is not None:
        weight, reach = blocking
        inside &= (weight != 0.0) & (gap >= 0.0) & (gap <= reach)
    return inside


def scored_mask(pred_t: np.ndarray, log_end: float, start_s: float, horizon_s: float) -> np.ndarray:
    return (pred_t >= start_s - 1e-9) & (pred_t + horizon_s <= log_end + 1e-9)


def close_behind(track: Track, log: Dict[str, np.ndarray], proximity: Sequence[float], start_s: float,
                 dt: float) -> np.ndarray:
    """For each prediction: scored and made while the EV was close behind the OV."""
    rows = prediction_rows(log)
    horizon = log["pred_xy_mean"].shape[1] if len(log["pred_t"]) else 0
    gap = track.gap(log["ov_frenet"][rows, 0], log["ev_frenet"][rows, 0])
    return scored_mask(log["pred_t"], log["t"][-1], start_s, horizon * dt) & band_mask(gap, proximity)


def analyse_race(track: Track, log: Dict[str, np.ndarray], dt: float, start_s: float,
                 proximity: Sequence[float], blocking: Optional[Tuple[float, float]] = None) -> dict:
    """Closed-loop scores of one race from its log (see the module docstring).

    Returns the counts (`predictions` made, `scored`, `stand_ins` among them, `band`), the band's
    `mse_lon` / `mse_lat` (NaN without band predictions), and arrays for the pooled statistics:
    `nll` (last step, every scored prediction), `band_nll`, `inside_1` / `inside_2` (K, N) and
    `band` (K,) flags of the scored predictions, `prediction_times_ms` of the scored predictions,
    and `band_unscored`: per reason of `UNSCORED`, the band predictions without a finite error
    (the MSEs are NaN when there is any).
    """
    count = len(log["pred_t"])
    horizon = log["pred_xy_mean"].shape[1] if count else 12
    result = {"predictions": int(count), "scored": 0, "stand_ins": 0, "band": 0,
              "mse_lon": float("nan"), "mse_lat": float("nan"), "nll": np.zeros(0), "in_band": np.zeros(0, bool),
              "inside_1": np.zeros((0, horizon), bool), "inside_2": np.zeros((0, horizon), bool),
              "prediction_times_ms": np.zeros(0), "band_unscored": {reason: 0 for reason in UNSCORED}}
    if count == 0:
        return result
    scored = scored_mask(log["pred_t"], log["t"][-1], start_s, horizon * dt)
    if not scored.any():
        return result
    pred_t = log["pred_t"][scored]
    rows = prediction_rows(log)[scored]
    gap = track.gap(log["ov_frenet"][rows, 0], log["ev_frenet"][rows, 0])
    in_band = band_mask(gap, proximity, blocking)
    mean_frenet = log["pred_frenet_mean"][scored]
    xy_mean, xy_cov = log["pred_xy_mean"][scored], log["pred_xy_cov"][scored]
    # clipped to the log's end: scored_mask admits a horizon up to 1e-9 s past it (see the module docstring)
    times = np.minimum(pred_t[:, None] + dt * np.arange(1, horizon + 1)[None, :], log["t"][-1])
    actual = metrics.actual_frenet_at(track, times.ravel(), log["t"], log["ov_frenet"]).reshape(len(pred_t),
                                                                                               horizon, 4)
    actual_xy = np.stack([np.interp(times, log["t"], log["ov_state"][:, i]) for i in range(2)], axis=-1)
    lon, lat = metrics.last_step_errors(track, mean_frenet[:, -1], actual[:, -1])
    nll = metrics.gaussian_nll(xy_mean[:, -1], xy_cov[:, -1], actual_xy[:, -1])
    distance = metrics.mahalanobis_squared(xy_mean, xy_cov, actual_xy)
    inside = metrics.inside_sets(distance, logged_one_sigma_scales(log, scored))
    no_truth = in_band & ~np.all(np.isfinite(actual[:, -1, :2]), axis=1)
    no_prediction = in_band & ~np.all(np.isfinite(mean_frenet[:, -1, :2]), axis=1)
    result.update(
        band_unscored={"truth": int(no_truth.sum()), "prediction": int(no_prediction.sum())},
        scored=int(scored.sum()), stand_ins=int(np.sum(log["pred_fallback"][scored])), band=int(in_band.sum()),
        mse_lon=float(np.mean(lon[in_band] ** 2)) if in_band.any() else float("nan"),
        mse_lat=float(np.mean(lat[in_band] ** 2)) if in_band.any() else float("nan"),
        nll=nll, in_band=in_band, inside_1=inside[1], inside_2=inside[2],
        prediction_times_ms=log["pred_time"][scored] * 1e3)
    return result


def race_scalars(analysis: dict) -> dict:
    """The per-race numbers of an analysis that go into results.json (no per-prediction arrays)."""
    nll, band = analysis["nll"], analysis["in_band"]

    def mean(values):
        return float(np.mean(values)) if len(values) else None

    last = lambda key, mask: int(analysis[key][mask, -1].sum()) if len(mask) else 0
    return {
        "predictions": analysis["predictions"], "scored": analysis["scored"], "stand_ins": analysis["stand_ins"],
        "band": analysis["band"], "mse_lon": analysis["mse_lon"], "mse_lat": analysis["mse_lat"],
        "nll_mean": mean(nll), "band_nll_mean": mean(nll[band]) if len(band) else None,
        "inside_1_last": last("inside_1", np.ones(len(band), bool)),
        "inside_2_last": last("inside_2", np.ones(len(band), bool)),
        "band_inside_1_last": last("inside_1", band), "band_inside_2_last": last("inside_2", band),
        "prediction_time_mean_ms": mean(analysis["prediction_times_ms"]),
        "band_unscored": dict(analysis["band_unscored"]),
    }
