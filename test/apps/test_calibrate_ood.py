"""`kmdkl-racing calibrate-ood`: the scores it takes from a race log, the shares it checks, its errors."""
import json

import numpy as np
import pytest

from kmdkl_racing import cli
from kmdkl_racing.apps.calibrate_ood import checked_shares, race_scores


def _log(scores, fallback=None):
    scores = np.asarray(scores, dtype=float)
    return {"pred_ood_score": scores,
            "pred_fallback": np.zeros(len(scores), bool) if fallback is None else np.asarray(fallback, bool)}


def test_a_race_gives_the_scores_of_its_own_scored_predictions():
    log = _log([-1.0, 0.0, 0.2, 0.9, 0.5], fallback=[False, False, False, False, True])
    np.testing.assert_array_equal(race_scores(log), [0.0, 0.2, 0.9])  # not unscored (-1), not CAV's stand-in


def test_the_check_counts_the_predictions_above_the_threshold_per_policy(tmp_path):
    for name, scores in (("passive_00", [0.0, 0.0, 0.4]), ("passive_01", [0.1, 0.6]), ("late_blocker_00", [0.9, 0.8])):
        (tmp_path / name).mkdir()
        np.savez(tmp_path / name / "log.npz", **_log(scores))
    shares = checked_shares([str(tmp_path)], 0.3)[str(tmp_path)]
    assert shares["passive"] == {"races": 2, "predictions": 5, "above": 2, "share": 0.4}
    assert shares["late_blocker"]["share"] == 1.0
    from kmdkl_racing.errors import InputError

    with pytest.raises(InputError, match="holds no finished race"):
        checked_shares([str(tmp_path / "passive_00" / "nothing")], 0.3)


def test_a_model_without_an_offline_calibration_is_refused_with_the_reason(tmp_path, capsys):
    (tmp_path / "model.json").write_text(json.dumps({"format": 1, "kind": "kmdkl"}))
    with pytest.raises(SystemExit):
        cli.main(["calibrate-ood", "--model-dir", str(tmp_path), "--predictor", "kmdkl"])
    assert "has no offline calibration" in capsys.readouterr().err
