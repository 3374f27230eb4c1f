"""How well a race's predictions held the OV: `prediction_scores` (result.json), shared by the
headless race, the ROS race's bag and the replays."""
from typing import Dict, Optional

import numpy as np

from .. import metrics
from ..track import Track


def logged_one_sigma_scales(log: Dict[str, np.ndarray], rows):
    """The one-sigma scales of the logged predictions `rows` (`metrics.inside_sets`); a log written
    before the per-level scales has none: 1, its 1-sigma set is the plain ellipse."""
    if "pred_one_sigma_scale" not in log:
        return 1.0
    return np.asarray(log["pred_one_sigma_scale"], dtype=float)[rows]


def prediction_scores(track: Track, log: Dict[str, np.ndarray], dt: float, status: Optional[dict] = None) -> dict:
    """The calibration of the race's predictions against the OV's true position (result.json).

    Scored: the predictions the configured predictor made (not CAV's stand-ins) whose step
    matured before the race ended, against the OV's true (x, y) then (interpolated in the log).
    prediction_coverage_1sigma / _2sigma: the share of step-N true positions inside the
    predicted 1- and 2-sigma sets (`metrics.inside_sets`; nominal 0.393 / 0.865; None without a
    scored one);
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
             "ood_flag_fraction": None, "prediction_calibration": calibration}
    if t.size == 0 or len(log["t"]) < 2:
        return empty
    mean = np.asarray(log["pred_xy_mean"], dtype=float)[scored]
    cov = np.asarray(log["pred_xy_cov"], dtype=float)[scored]
    scale = np.asarray(log["pred_covariance_scale"], dtype=float)[scored]
    one_sigma = logged_one_sigma_scales(log, scored)
    horizon = mean.shape[1]
    times = t[:, None] + dt * np.arange(1, horizon + 1)[None, :]
    truth_t, truth = log["t"], log["ov_state"]
    actual = np.stack([np.interp(times, truth_t, truth[:, i]) for i in range(2)], axis=-1)
    actual[times > truth_t[-1] + 1e-9] = np.nan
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
    return {"prediction_coverage_1sigma": per_step["calibrated"]["coverage_1sigma"][-1],
            "prediction_coverage_2sigma": per_step["calibrated"]["coverage_2sigma"][-1],
            "prediction_nll_median": float(np.median(nll)),
            "ood_flag_fraction": float(flags.mean()) if status else None,
            "prediction_calibration": calibration}


