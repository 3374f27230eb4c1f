"""race.png: the whole race, and the moment of the pass with the predicted ellipses and the EV's plan."""
import numpy as np
import pytest

from kmdkl_racing.session.plot import MOMENT_LEAD, plot_race, race_moment
from kmdkl_racing.session.result import RaceResult
from test_result import minimal


def straight_race(passes=(5.0,)):
    """Two cars along x, the EV 0.5 m behind and 0.2 m/s faster (level at t = 2.5 s); a prediction every
    0.1 s, a plan every 0.05 s."""
    t = np.arange(0.0, 8.0, 0.05)
    ev = np.zeros((len(t), 6))
    ov = np.zeros((len(t), 6))
    ev[:, 0], ov[:, 0] = 1.5 + 0.3 * t, 2.0 + 0.1 * t
    pred_t = t[::2]
    mean = np.stack([np.column_stack([2.0 + 0.1 * (p + 0.1 * np.arange(1, 13)), np.zeros(12)]) for p in pred_t])
    cov = np.tile(np.eye(2) * 0.01, (len(pred_t), 12, 1, 1))
    return {"t": t, "ev_state": ev, "ov_state": ov, "pred_t": pred_t, "pred_xy_mean": mean, "pred_xy_cov": cov,
            "pred_one_sigma_scale": np.full((len(pred_t), 12), 0.7), "ev_plan_states": np.tile(ev[:, None, :], (1, 13, 1)),
            "overtake_t": np.array(passes, dtype=float), "overtake_xy": np.zeros((len(passes), 2)),
            "collision_xy": np.zeros((0, 2)), "collision_major": np.zeros(0, dtype=bool)}


def test_the_moment_is_the_last_prediction_before_the_pass():
    moment = race_moment(straight_race())
    assert moment["t"] == pytest.approx(5.0 - MOMENT_LEAD) and "before the EV passed" in moment["why"]
    assert moment["mean"].shape == (12, 2) and moment["one_sigma"][0] == 0.7
    assert moment["ov"][0] == pytest.approx(2.0 + 0.1 * moment["t"])
    assert 24 <= len(moment["future"]) <= 25  # the OV's next 1.2 s


def test_without_a_pass_the_moment_is_where_the_cars_were_closest():
    moment = race_moment(straight_race(passes=()))
    assert "closest" in moment["why"] and moment["t"] == pytest.approx(2.5, abs=0.11)
    assert abs(moment["ev"][0] - moment["ov"][0]) < 0.03


def test_a_log_without_predictions_has_no_moment_and_still_plots(tmp_path, track):
    log = dict(straight_race(), pred_t=np.zeros(0))
    assert race_moment(log) is None
    result = RaceResult.from_dict(minimal())
    assert plot_race(track, log, result, tmp_path / "alone.png").stat().st_size > 0
    path = plot_race(track, straight_race(), result, tmp_path / "both.png")
    import matplotlib.image

    height, width = matplotlib.image.imread(str(path)).shape[:2]
    assert width > 1.8 * height  # two panels side by side


def test_a_race_with_three_ovs_draws_every_cars_path(tmp_path, track):
    from kmdkl_racing.apps.race import Racer
    from kmdkl_racing.session.config import RaceConfig
    from kmdkl_racing.session.plot import car_paths

    session = Racer().session(RaceConfig.from_yaml(opponents=("aggressive", "passive", "cooperative"), predictor="cav",
                                                   laps=1, max_duration=1.0, seed=3, profile="ideal"))
    session.reset()
    outcome = session.run()
    paths = car_paths(outcome.result)
    assert [key for key, _, _ in paths] == ["ev_state", "ov_state", "ov2_state", "ov3_state"]
    assert [label for _, _, label in paths][1:] == ["OV (aggressive)", "OV2 (passive)", "OV3 (cooperative)"]
    assert len({colour for _, colour, _ in paths}) == 4
    assert all(len(outcome.log[key]) > 10 for key, _, _ in paths)
    assert plot_race(track, outcome.log, outcome.result, tmp_path / "grid.png").stat().st_size > 0
    head_to_head = RaceResult.from_dict(minimal())
    assert [key for key, _, _ in car_paths(head_to_head)] == ["ev_state", "ov_state"]
