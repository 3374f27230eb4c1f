"""How well a race's predictions held the OV: `prediction_scores` (result.json), shared by the
headless race, the ROS race's bag and the replays."""
from typing import Dict, Optional

import numpy as np

from .. import metrics
from ..track import Track
from .config import CLOSE_BEHIND


def logged_one_sigma_scales(log: Dict[str, np.ndarray], rows):
    """The one-sigma scales of the logged predictions `rows` (`metrics.inside_sets`); a log written
    before the per-level scales has none: 1, its 1-sigma set is the plain ellipse."""
    if "pred_one_sigma_scale" not in log:
        return 1.0
    return np.asarray(log["pred_one_sigma_scale"], dtype=float)[rows]


BAND = (0.0, 2.0)  # m, s_ov - s_ev: the EV close behind the OV, where it decides to pass (the experiment's proximity)


def gap_within(track: Track, log: Dict[str, np.ndarray], rows, window) -> np.ndarray:
    """Per log row of `rows`: whether the true gap s_ov - s_ev then was inside `window` [low, high]."""
    gap = track.gap(log["ov_frenet"][rows, 0], log["ev_frenet"][rows, 0])
    return (gap >= window[0]) & (gap <= window[1])


def band_of(track: Track, log: Dict[str, np.ndarray], pred_t: np.ndarray, band=BAND) -> np.ndarray:
    """Per prediction made at `pred_t`: whether the true gap s_ov - s_ev then was inside `band`."""
    return gap_within(track, log, np.clip(np.searchsorted(log["t"], pred_t - 1e-9), 0, len(log["t"]) - 1), band)


def matured_truth(log: Dict[str, np.ndarray], pred_t: np.ndarray, dt: float, horizon: int) -> np.ndarray:
    """(P, N, 2) the OV's true (x, y) at every step of the predictions made at `pred_t`
    (interpolated in the log; NaN for a step that matured after the race ended)."""
    times = pred_t[:, None] + dt * np.arange(1, horizon + 1)[None, :]
    truth_t, truth = log["t"], log["ov_state"]
    actual = np.stack([np.interp(times, truth_t, truth[:, i]) for i in range(2)], axis=-1)
    actual[times > truth_t[-1] + 1e-9] = np.nan
    return actual


def band_raw_scores(track: Track, log: Dict[str, np.ndarray], dt: float, band=BAND) -> np.ndarray:
    """(P, N) the raw scores d2 (`metrics.mahalanobis_squared` under the predictor's own covariance:
    the logged one over its calibration scale) of the race's own predictions made in `band` (the
    true gap), against the OV's true positions; NaN where a step did not mature."""
    scored = ~np.asarray(log["pred_fallback"], dtype=bool)
    t = np.asarray(log["pred_t"], dtype=float)[scored]
    if t.size == 0 or len(log["t"]) < 2:
        return np.zeros((0, np.asarray(log["pred_xy_mean"]).shape[1]))
    inside = band_of(track, log, t, band)
    mean = np.asarray(log["pred_xy_mean"], dtype=float)[scored][inside]
    cov = np.asarray(log["pred_xy_cov"], dtype=float)[scored][inside]
    scale = np.asarray(log["pred_covariance_scale"], dtype=float)[scored][inside]
    actual = matured_truth(log, t[inside], dt, mean.shape[1])
    return metrics.mahalanobis_squared(mean, cov / scale[:, :, None, None], actual)


def ood_flag_delays(log: Dict[str, np.ndarray], switches, recalibrated: bool, track: Optional[Track] = None) -> list:
    """Per policy switch (time, policy name): `{t, to, ood_flag_after_s, ev_close_after_s,
    ood_flag_after_close_s}`: the seconds from the switch to the first prediction at or after it made
    with the OOD flag up (None if none was, or the predictor has no flag: not recalibrated); with
    `track`, the seconds from the switch to the first moment the EV was `CLOSE_BEHIND` the OV (None if
    never: a switch between drivers that differ only in how they treat a car close behind cannot show
    before then), and from that moment to the flag."""
    scored = ~np.asarray(log["pred_fallback"], dtype=bool)
    t = np.asarray(log["pred_t"], dtype=float)[scored]
    flags = np.asarray(log["pred_ood_flag"], dtype=bool)[scored]
    close_t = np.zeros(0)
    if track is not None and len(log["t"]):
        close_t = np.asarray(log["t"], dtype=float)[gap_within(track, log, slice(None), CLOSE_BEHIND)]

    def after(since):
        raised = t[(t >= since - 1e-9) & flags] if recalibrated else t[:0]
        return round(float(raised[0] - since), 6) if raised.size else None

    entries = []
    for at, policy in switches:
        entry = {"t": round(float(at), 6), "to": policy, "ood_flag_after_s": after(at)}
        if track is not None:
            close = close_t[close_t >= at - 1e-9]
            entry["ev_close_after_s"] = round(max(float(close[0] - at), 0.0), 6) if close.size else None
            entry["ood_flag_after_close_s"] = after(close[0]) if close.size else None
        entries.append(entry)
    return entries


def prediction_scores(track: Track, log: Dict[str, np.ndarray], dt: float, status: Optional[dict] = None) -> dict:
    """The calibration of the race's predictions against the OV's true position (result.json).

    Scored: the predictions the configured predictor made (not CAV's stand-ins) whose step
    matured before the race ended, against the OV's true (x, y) then (interpolated in the log).
    prediction_coverage_1sigma / _2sigma: the share of step-N true positions inside the
    predicted 1- and 2-sigma sets (`metrics.inside_sets`; nominal 0.393 / 0.865; None without a
    scored one);
    prediction_coverage_band_1sigma / _2sigma: the same at step N over the predictions made with
    the EV close behind (`BAND`: 0 <= s_ov - s_ev <= 2 m, the true gap; None without one, or
    without both cars' Frenet states in the log, as from a bag with the OV only);
    prediction_nll_median: the median NLL of the step-N true position under the predicted 2-D
    Gaussian; ood_flag_fraction: the share of those predictions made with the OOD flag up
    (None when the predictor is not recalibrated). `prediction_calibration` adds every step's
    coverage and count, the same for the predictor's own covariances (the scaled ones divided
    by the scale: what the EV would have got uncalibrated, on this race's trajectories), and
    the recalibrator's mode, final scales and running coverage (`status`).
    """
    scored = ~np.asarray(log["pred_fallback"], dtype=bool)
    t = np.asarray(log["pred_t"], dtype=float)[scored]
    calibration = {"mode": status["mode"] if status else "none"}
    empty = {"prediction_coverage_1sigma": None, "prediction_coverage_2sigma": None, "prediction_nll_median": None,
             "prediction_coverage_band_1sigma": None, "prediction_coverage_band_2sigma": None,
             "ood_flag_fraction": None, "prediction_calibration": calibration}
    if t.size == 0 or len(log["t"]) < 2:
        return empty
    mean = np.asarray(log["pred_xy_mean"], dtype=float)[scored]
    cov = np.asarray(log["pred_xy_cov"], dtype=float)[scored]
    scale = np.asarray(log["pred_covariance_scale"], dtype=float)[scored]
    one_sigma = logged_one_sigma_scales(log, scored)
    actual = matured_truth(log, t, dt, mean.shape[1])
    raw = cov / scale[:, :, None, None]
    per_step = {}
    for name, covariance, one_sigma_scale in (("calibrated", cov, one_sigma), ("uncalibrated", raw, 1.0)):
        valid, inside = metrics.ellipse_counts(mean, covariance, actual, one_sigma_scale)
        per_step[name] = {"matured": valid.tolist(),
                          "coverage_1sigma": (inside[1] / np.maximum(valid, 1)).round(4).tolist(),
                          "coverage_2sigma": (inside[2] / np.maximum(valid, 1)).round(4).tolist()}
    last = np.isfinite(actual[:, -1, 0])
    if not last.any():
        return dict(empty, prediction_calibration=dict(calibration, **per_step))
    nll = metrics.gaussian_nll(mean[last, -1], cov[last, -1], actual[last, -1])
    flags = np.asarray(log["pred_ood_flag"], dtype=bool)[scored]
    calibration.update(per_step)
    if status and "scales" in status:  # the recalibrator's own state (not known from a bag)
        calibration.update(final_scale=[round(v, 4) for v in status["scales"]],
                           running_coverage_1sigma=[None if not np.isfinite(v) else round(v, 4)
                                                    for v in status["coverage"][1]],
                           running_coverage_2sigma=[None if not np.isfinite(v) else round(v, 4)
                                                    for v in status["coverage"][2]],
                           ood_score_max=float(np.max(log["pred_ood_score"][scored]))
                           if np.any(log["pred_ood_score"][scored] >= 0.0) else None,
                           restarts=status["restarts"])
    band = band_of(track, log, t) & last if "ev_frenet" in log and "ov_frenet" in log else last[:0]
    band_coverage = {}
    if band.any():
        distance = metrics.mahalanobis_squared(mean[band, -1], cov[band, -1], actual[band, -1])
        band_scales = one_sigma if np.ndim(one_sigma) == 0 else one_sigma[band][:, -1:]
        inside = metrics.inside_sets(distance[:, None], band_scales)
        band_coverage = {k: float(np.mean(inside[k][:, 0])) for k in (1, 2)}
    return {"prediction_coverage_band_1sigma": band_coverage.get(1),
            "prediction_coverage_band_2sigma": band_coverage.get(2),
            "prediction_coverage_1sigma": per_step["calibrated"]["coverage_1sigma"][-1],
            "prediction_coverage_2sigma": per_step["calibrated"]["coverage_2sigma"][-1],
            "prediction_nll_median": float(np.median(nll)),
            "ood_flag_fraction": float(flags.mean()) if status else None,
            "prediction_calibration": calibration}


