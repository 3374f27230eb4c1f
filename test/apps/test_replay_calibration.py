"""tools/replay_calibration.py: a replay with the settings a log was made with gives the log back."""
import dataclasses
import importlib.util
from pathlib import Path

import numpy as np
import pytest

from kmdkl_racing.paths import default_track_path
from kmdkl_racing.prediction.calibration import CalibrationSettings, OnlineRecalibrator
from kmdkl_racing.track import Track
from kmdkl_racing.trajectory import TrajectoryDistribution

TOOL = Path(__file__).resolve().parents[2] / "tools" / "replay_calibration.py"
HORIZON = 12
SETTINGS = CalibrationSettings(mode="online", step_size=0.05, scale_bounds=(0.25, 25.0), ood_window=1.0,
                               ood_thresholds=(0.5, 0.25))


@pytest.fixture(scope="module")
def tool():
    spec = importlib.util.spec_from_file_location("replay_calibration", TOOL)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def race_log(settings: CalibrationSettings, ticks: int = 240, seed: int = 0) -> dict:
    """A race's log as the headless race writes it: per 20 Hz tick the OV state the EV was given
    (observed first), a prediction every second tick whose raw spread is half the true one,
    and the calibrated covariances a recalibrator with `settings` issued."""
    rng = np.random.default_rng(seed)
    t = 0.05 * np.arange(ticks)
    ov_state = np.zeros((ticks, 6))
    ov_state[:, 0], ov_state[:, 1] = 2.0 * t, 0.3 * np.sin(t)
    recalibrator = OnlineRecalibrator(settings, HORIZON)
    keys = ("pred_t", "pred_fallback", "pred_xy_mean", "pred_xy_cov", "pred_frenet_mean", "pred_frenet_cov",
            "pred_psi", "pred_covariance_scale", "pred_one_sigma_scale")
    predictions = {key: [] for key in keys}
    for row in range(ticks):
        recalibrator.observe(t[row], ov_state[row, :2])
        if row % 2:
            continue
        steps = t[row] + 0.1 * np.arange(1, HORIZON + 1)
        sigma = 0.02 * np.arange(1, HORIZON + 1)
        mean = np.stack([2.0 * steps, 0.3 * np.sin(steps)], axis=-1) + 2.0 * sigma[:, None] * rng.standard_normal(
            (HORIZON, 2))
        raw = TrajectoryDistribution("kmdkl", float(t[row]), 0.1, np.zeros((HORIZON, 4)),
                                     np.tile(np.eye(4), (HORIZON, 1, 1)) * sigma[:, None, None] ** 2, mean,
                                     np.zeros(HORIZON), np.eye(2) * sigma[:, None, None] ** 2)
        issued = recalibrator.calibrate(raw)
        for key, value in (("pred_t", issued.stamp), ("pred_fallback", False), ("pred_xy_mean", issued.xy_mean),
                           ("pred_xy_cov", issued.xy_cov), ("pred_frenet_mean", issued.frenet_mean),
                           ("pred_frenet_cov", issued.frenet_cov), ("pred_psi", issued.psi),
                           ("pred_covariance_scale", issued.covariance_scale),
                           ("pred_one_sigma_scale", issued.one_sigma_scale)):
            predictions[key].append(value)
    frenet = np.zeros((ticks, 4))
    frenet[:, 0] = 2.0 * t
    log = {"t": t, "ov_state": ov_state, "ov_recv_stamp": t.copy(), "ov_recv_state": ov_state.copy(),
           "ov_recv_frenet": frenet, "ev_est_frenet": frenet - np.array([1.0, 0.0, 0.0, 0.0])}
    log.update((key, np.array(values)) for key, values in predictions.items())
    return log


def test_the_settings_of_the_log_reproduce_it(tool):
    log = race_log(SETTINGS)
    assert np.ptp(log["pred_covariance_scale"][:, -1]) > 0.5  # the scales did move: there is something to replay
    again = tool.replayed(Track.from_yaml(default_track_path()), log, lambda: OnlineRecalibrator(SETTINGS, HORIZON),
                          (0.0, 2.0), by_band=False)
    for key in ("pred_xy_cov", "pred_covariance_scale", "pred_one_sigma_scale"):
        np.testing.assert_allclose(again[key], log[key], rtol=1e-9)


def test_other_settings_give_other_covariances(tool):
    log = race_log(SETTINGS)
    faster = dataclasses.replace(SETTINGS, step_size=0.2)
    again = tool.replayed(Track.from_yaml(default_track_path()), log, lambda: OnlineRecalibrator(faster, HORIZON),
                          (0.0, 2.0), by_band=False)
    np.testing.assert_allclose(again["pred_xy_cov"][0], log["pred_xy_cov"][0], rtol=1e-9)  # before any update
    assert np.max(np.abs(again["pred_covariance_scale"] - log["pred_covariance_scale"])) > 0.1
    # the same as a log made with those settings
    np.testing.assert_allclose(again["pred_xy_cov"], race_log(faster)["pred_xy_cov"], rtol=1e-9)


def test_by_band_with_every_prediction_in_the_band_is_one_recalibrator(tool):
    log = race_log(SETTINGS)  # the EV is 1 m behind throughout: inside proximity [0, 2]
    track = Track.from_yaml(default_track_path())
    make = lambda: OnlineRecalibrator(SETTINGS, HORIZON)
    np.testing.assert_allclose(tool.replayed(track, log, make, (0.0, 2.0), by_band=True)["pred_xy_cov"],
                               log["pred_xy_cov"], rtol=1e-9)
    # in the band for the first half only: the second half starts again from the other group's own start
    half = len(log["t"]) // 2
    log["ev_est_frenet"][half:, 0] -= 4.0
    split = tool.replayed(track, log, make, (0.0, 2.0), by_band=True)
    first = log["pred_t"] < log["t"][half] - 1e-9
    np.testing.assert_allclose(split["pred_xy_cov"][first], log["pred_xy_cov"][first], rtol=1e-9)
    np.testing.assert_allclose(split["pred_covariance_scale"][~first][0], 1.0)
    assert np.max(np.abs(split["pred_covariance_scale"][~first] - log["pred_covariance_scale"][~first])) > 0.1
