"""`kmdkl-racing calibrate-band`: the in-band scores it takes from a race log, what it writes, its errors."""
import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from kmdkl_racing import cli
from kmdkl_racing.apps import calibrate_band
from kmdkl_racing.paths import default_track_path
from kmdkl_racing.prediction.calibration import OfflineCalibration
from kmdkl_racing.session.scores import band_raw_scores
from kmdkl_racing.track import Track

N, DT = 12, 0.1
REPO = Path(__file__).resolve().parents[2]


def _log(gaps, offset=0.1, scale=4.0):
    """Predictions at 0, 0.1, ... s of an OV at 1 m/s along x (true positions at 20 Hz), each mean
    `offset` m off in y, with the raw covariance 0.01 I logged times `scale`; the EV `gaps` behind."""
    t = np.arange(0.0, 5.0, 0.05)
    ov_state = np.zeros((len(t), 6))
    ov_state[:, 0] = t
    ov_frenet = np.zeros((len(t), 4))
    ov_frenet[:, 0] = 5.0 + t
    pred_t = 0.1 * np.arange(len(gaps))
    ev_frenet = ov_frenet.copy()
    rows = np.searchsorted(t, pred_t - 1e-9)
    for row, gap in zip(rows, gaps):
        ev_frenet[row, 0] = ov_frenet[row, 0] - gap
    times = pred_t[:, None] + DT * np.arange(1, N + 1)[None, :]
    mean = np.stack([times, np.full_like(times, offset)], axis=-1)
    cov = np.tile(0.01 * scale * np.eye(2), (len(pred_t), N, 1, 1))
    return {"t": t, "ov_state": ov_state, "ov_frenet": ov_frenet, "ev_frenet": ev_frenet, "pred_t": pred_t,
            "pred_fallback": np.zeros(len(pred_t), bool), "pred_xy_mean": mean, "pred_xy_cov": cov,
            "pred_covariance_scale": np.full((len(pred_t), N), scale)}


def test_the_band_scores_are_those_of_the_in_band_predictions_under_the_raw_covariance():
    track = Track.from_yaml(default_track_path())
    log = _log([1.0, 3.0, 0.5, -0.5, 1.5])
    scores = band_raw_scores(track, log, DT)
    assert scores.shape == (3, N)  # gaps 1.0, 0.5 and 1.5 m
    # 0.1 m off under 0.01 I: d2 = 1 wherever the step matured, NaN after the log's end
    assert np.allclose(scores[np.isfinite(scores)], 1.0, rtol=1e-3)  # metrics regularises the covariance by 1e-6
    assert np.isfinite(scores[:, 0]).all()
    log["pred_fallback"][0] = True  # CAV's stand-in: not the predictor's
    assert band_raw_scores(track, log, DT).shape == (2, N)


def test_the_check_reports_the_in_band_coverage_the_scales_give(tmp_path):
    for name, offset in (("aggressive_00", 0.1), ("cooperative_00", 0.5)):
        (tmp_path / name).mkdir()
        np.savez(tmp_path / name / "log.npz", **_log([1.0] * 20, offset=offset))
    # 2-sigma scale 1: d2 1 inside (<= 4), d2 25 outside; scale 9: both inside
    for scale, cooperative in ((1.0, 0.0), (9.0, 1.0)):
        rows = calibrate_band.checked_coverage([str(tmp_path)], {1: np.full(N, scale), 2: np.full(N, scale)}, DT)
        assert rows[str(tmp_path)]["aggressive"]["coverage_2sigma"] == 1.0
        assert rows[str(tmp_path)]["cooperative"]["coverage_2sigma"] == cooperative
    from kmdkl_racing.errors import InputError

    with pytest.raises(InputError, match="holds no finished race"):
        calibrate_band.checked_coverage([str(tmp_path / "nothing")], {1: np.ones(N), 2: np.ones(N)}, DT)


def test_the_fitted_band_is_written_beside_the_offline_calibration_and_read_back(tmp_path, monkeypatch, capsys):
    model = tmp_path / "model"
    model.mkdir()
    metadata = json.loads((REPO / "config/models/kmdkl/model.json").read_text())
    metadata["calibration"].pop("band", None)
    (model / "model.json").write_text(json.dumps(metadata))
    rng = np.random.default_rng(0)
    scores = 9.0 * (rng.standard_normal((400, N, 2)) ** 2).sum(axis=-1)  # variance 9 times the raw covariance
    monkeypatch.setattr(calibrate_band, "band_scores", lambda configs, workers=None: [(1, scores[:200]),
                                                                                        (2, scores[200:])])
    assert cli.main(["calibrate-band", "--model-dir", str(model), "--predictor", "kmdkl", "--races", "1"]) == 0
    written = json.loads((model / "model.json").read_text())["calibration"]
    offline = OfflineCalibration.from_dict(written, N)
    assert offline.band_gap == (0.0, 2.0) and "400 in-band predictions of 2 races" in offline.band.source
    assert np.allclose(offline.band.scales, 9.0, rtol=0.15)
    assert np.allclose(offline.scales, metadata["calibration"]["covariance_scale"][:N])  # the rest as it was
    assert "written to" in capsys.readouterr().out


def test_too_few_in_band_predictions_and_a_model_without_calibration_are_refused(tmp_path, monkeypatch, capsys):
    model = tmp_path / "model"
    model.mkdir()
    shutil.copy(REPO / "config/models/kmdkl/model.json", model / "model.json")
    monkeypatch.setattr(calibrate_band, "band_scores", lambda configs, workers=None: [(1, np.ones((5, N)))])
    with pytest.raises(SystemExit):
        cli.main(["calibrate-band", "--model-dir", str(model), "--predictor", "kmdkl", "--races", "1"])
    assert "5 in-band predictions; at least 20" in capsys.readouterr().err
    (model / "model.json").write_text(json.dumps({"format": 1, "kind": "kmdkl"}))
    with pytest.raises(SystemExit):
        cli.main(["calibrate-band", "--model-dir", str(model), "--predictor", "kmdkl"])
    assert "has no offline calibration" in capsys.readouterr().err
