"""The race loop: starting grids, configuration errors, determinism, the predictor's history, the CLI."""
import dataclasses
import json

import numpy as np
import pytest
import yaml

from kmdkl_racing import cli
from kmdkl_racing.errors import InputError
from kmdkl_racing.prediction import registry
from kmdkl_racing.prediction.base import Predictor
from kmdkl_racing.trajectory import align_plan
from kmdkl_racing.prediction.cav import ConstantVelocityPredictor
from kmdkl_racing.sim.collision import footprint_contact
from kmdkl_racing.apps.race import Racer
from kmdkl_racing.session.config import RaceConfig, StartConfig, starting_states
from kmdkl_racing.session.result import RaceResult
from kmdkl_racing.paths import config_path
from kmdkl_racing.sim.world import WorldConfig

TIMING_KEYS = ("ev_solve_time", "ov_solve_time", "pred_time")


@pytest.fixture(scope="module")
def racer():
    return Racer()


def short_race(path=None, **overrides):
    settings = dict(policy="aggressive", predictor="cav", laps=1, max_duration=1.5, seed=7)
    settings.update(overrides)
    return RaceConfig.from_yaml(path, **settings)


def _policy_copy(directory, name, edit):
    """A copy of the shipped aggressive policy in `directory`, changed by `edit(data)`."""
    data = yaml.safe_load(config_path("mpcc_opponent_aggressive.yaml").read_text())
    edit(data)
    path = directory / name
    path.write_text(yaml.safe_dump(data))
    return path


# ---------------------------------------------------------------- starting grid
def test_grids_put_the_ev_behind_on_the_track_without_overlap(track, vehicle_params):
    start = StartConfig(gap=(0.45, 2.5), lateral=(-0.6, 0.6), speed=(0.8, 1.3))
    for seed in range(60):
        states, progress = starting_states(track, start, np.random.default_rng(seed), vehicle_params)
        gap = progress["ov"] - progress["ev"]
        assert 0.45 <= gap <= 2.5
        for name in ("ev", "ov"):
            s, e_lat, e_psi = track.to_frenet(*states[name][:3])
            assert abs(track.gap(s, progress[name])) < 1e-6
            assert abs(e_lat) <= 0.6 + 1e-9 and abs(e_psi) < 1e-9
            assert 0.8 <= states[name][3] <= 1.3
        assert footprint_contact(states["ev"], states["ov"], vehicle_params.length, vehicle_params.width) is None


def test_grid_depends_on_the_seed_only(track, vehicle_params):
    start = short_race().start
    first, _ = starting_states(track, start, np.random.default_rng(3), vehicle_params)
    again, _ = starting_states(track, start, np.random.default_rng(3), vehicle_params)
    other, _ = starting_states(track, start, np.random.default_rng(4), vehicle_params)
    np.testing.assert_array_equal(first["ov"], again["ov"])
    assert not np.allclose(first["ov"], other["ov"])


# ---------------------------------------------------------------- configuration
@pytest.mark.parametrize("overrides, message", [
    ({"policy": "reckless"}, "unknown OV policy"),
    ({"predictor": "oracle"}, "unknown predictor"),
    ({"laps": 0}, "laps must be at least 1"),
    ({"control_rate": 30.0}, "whole number"),
    ({"prediction_rate": 15.0}, "whole number"),
    ({"max_duration": -1.0}, "max_duration"),
])
def test_bad_race_settings_are_input_errors(overrides, message):
    with pytest.raises(InputError, match=message):
        short_race(**overrides)


@pytest.mark.parametrize("edit, message", [
    (lambda d: d["race"].update(lapz=3), "race: unknown key(s) ['lapz']"),
    (lambda d: d["world"].update(dt="fast"), "world: dt must be a finite number"),
    (lambda d: d["race"].pop("control_rate"), "race: missing key(s) ['control_rate']"),
    (lambda d: d.pop("start"), "missing key(s) ['start']"),
    (lambda d: d["start"].update(gap=[2.0, 1.0]), "start: gap must be [low, high] with low <= high"),
    (lambda d: d["world"].update(restitution=1.5), "world: restitution must lie in [0, 1]"),
])
def test_bad_sim_yaml_is_an_input_error_naming_the_file_and_the_key(tmp_path, edit, message):
    data = yaml.safe_load(config_path("sim.yaml").read_text())
    edit(data)
    bad = tmp_path / "sim.yaml"
    bad.write_text(yaml.safe_dump(data))
    with pytest.raises(InputError) as error:
        short_race(bad)
    assert str(bad) in str(error.value) and message in str(error.value)


def test_missing_sim_yaml_is_an_input_error(tmp_path):
    with pytest.raises(InputError, match="cannot read"):
        short_race(tmp_path / "missing.yaml")


def test_shipped_sim_yaml_loads():
    config = RaceConfig.from_yaml(policy="passive", predictor="cav", seed=0)
    assert config.physics_per_control == 5 and config.controls_per_prediction == 2
    assert config.world.dt == 0.01 and config.laps == 3


# ---------------------------------------------------------------- races
def test_same_seed_same_race(racer):
    first = racer.run(short_race())
    second = Racer().run(short_race())  # fresh controllers: nothing carried over from an earlier race
    assert set(first.log) == set(second.log)
    for key, value in first.log.items():
        if key not in TIMING_KEYS:
            np.testing.assert_array_equal(value, second.log[key], err_msg=key)
    different = racer.run(short_race(seed=8))
    assert not np.allclose(different.log["ov_state"][0], first.log["ov_state"][0])


def test_short_race_log_is_consistent(racer):
    outcome = racer.run(short_race(policy="passive"))
    log, result = outcome.log, outcome.result
    ticks = len(log["t"])
    assert ticks == 30 and result.end_reason == "time_limit"
    np.testing.assert_allclose(np.diff(log["t"]), 0.05)
    assert log["ev_plan_states"].shape == (ticks, 13, 6) and log["ov_plan_frenet"].shape == (ticks, 13, 4)
    assert len(log["pred_t"]) == 15 and log["pred_xy_cov"].shape == (15, 12, 2, 2)
    np.testing.assert_array_equal(log["prediction_index"], np.arange(ticks) // 2)
    assert np.all(np.diff(log["ev_progress"]) > 0.0)
    assert result.solve_time_ms["p50"] > 0.0 and result.predictions == 15
    assert result.duration_s == pytest.approx(1.5)
    missed = result.missed_periods["ev_mpcc"]
    assert missed["count"] == int(np.sum(log["ev_solve_time"] > 0.05)) and 0.0 <= missed["fraction"] <= 1.0


class RecordingPredictor(Predictor):
    """CAV that needs 4 steps of history and keeps every history it was given."""

    name = "recording"

    def __init__(self, track):
        super().__init__(track)
        self.histories = []

    @property
    def history_length(self):
        return 4

    def predict(self, history):
        self.histories.append(history)
        prediction = ConstantVelocityPredictor(self.track).predict(history)
        prediction.predictor = self.name
        return prediction


def test_predictor_gets_spaced_history_and_plans_and_cav_stands_in_until_ready(monkeypatch, track):
    made = []

    def factory(track, options):
        made.append(RecordingPredictor(track))
        return made[-1]

    monkeypatch.setitem(registry.FACTORIES, "recording", factory)
    outcome = Racer().run(short_race(predictor="recording", max_duration=1.0))
    log = outcome.log
    np.testing.assert_array_equal(log["pred_fallback"], [True, True, True] + [False] * 7)
    assert outcome.result.predictor_fallbacks == 3
    assert outcome.result.predictor_fallback_reasons == {"history 1/4 steps": 1, "history 2/4 steps": 1,
                                                            "history 3/4 steps": 1}
    history = made[0].histories[0]  # the first one the model itself saw, at t = 0.3 s
    assert history.stamp == pytest.approx(0.3)
    np.testing.assert_array_equal(history.ov_frenet, log["ov_frenet"][[0, 2, 4, 6]])
    np.testing.assert_array_equal(history.ev_frenet, log["ev_frenet"][[0, 2, 4, 6]])
    np.testing.assert_array_equal(history.ov_state, log["ov_state"][6])
    assert history.ev_plan.shape == (12, 4) and history.ov_plan.shape == (12, 4)
    # the plans of the previous tick (t = 0.25 s), re-timed to steps 1..12 after t = 0.3 s
    for plan, logged in ((history.ev_plan, log["ev_plan_frenet"][5]), (history.ov_plan, log["ov_plan_frenet"][5])):
        np.testing.assert_allclose(plan, align_plan(track, 0.25, 0.1, logged, 0.3, 12, 0.1))


def test_race_counts_collision_episodes_and_ends_at_a_major_one(racer, track, vehicle_params):
    # Two cars that ignore each other (the passive policy drives both), the EV starting 0.5 m
    # behind and faster: it runs into the OV.
    start = StartConfig(gap=(0.5, 0.5), lateral=(0.0, 0.0), speed=(0.6, 1.4))
    seed = next(seed for seed in range(100) if np.diff([state[3] for state in starting_states(
        track, start, np.random.default_rng(seed), vehicle_params)[0].values()])[0] < -0.4)
    crash = dict(policy="passive", ego_mpcc="mpcc_opponent_passive.yaml", max_duration=2.0, seed=seed, start=start)
    lenient = racer.run(short_race(**crash))
    assert lenient.result.end_reason == "time_limit"
    assert lenient.result.collisions_minor >= 1 and lenient.result.collisions_major == 0
    assert len(lenient.result.collisions) == len(lenient.log["collision_t"]) == lenient.result.collisions_minor
    assert all(c["end_time"] > c["time"] for c in lenient.result.collisions)  # an episode spans many steps
    strict = racer.run(short_race(world=dataclasses.replace(WorldConfig.from_yaml(), major_normal_speed=0.05),
                                  **crash))
    assert strict.result.end_reason == "major_collision" and strict.result.collisions_major == 1
    assert strict.result.duration_s < lenient.result.collisions[0]["time"] + 0.1
    np.testing.assert_array_equal(strict.log["collision_major"], [True])


def test_race_command_writes_result_log_and_plot(tmp_path):
    out = tmp_path / "race"
    code = cli.main(["race", "--policy", "aggressive", "--laps", "1", "--max-duration", "1.0", "--seed", "2",
                     "--out", str(out)])
    assert code == 0
    result = json.loads((out / "result.json").read_text())
    for key in ("laps_completed", "overtakes", "collisions_minor", "collisions_major", "ev_left_track",
                "solve_time_ms", "duration_s"):
        assert key in result
    assert set(result["solve_time_ms"]) >= {"p50", "p99", "max"}
    assert RaceResult.load(out / "result.json").to_dict() == result  # the file is the typed result, whole
    with np.load(out / "log.npz") as log:
        assert log["ev_state"].shape == (20, 6) and log["ov_state"].shape == (20, 6)
        assert log["ev_solve_time"].shape == (20,) and log["pred_xy_mean"].shape == (10, 12, 2)
    assert (out / "race.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_race_command_races_a_policy_file_the_package_has_never_seen(tmp_path):
    policy = _policy_copy(tmp_path, "stubborn.yaml", lambda d: d["blocking"].update(weight=900.0))
    out = tmp_path / "race"
    assert cli.main(["race", "--policy", str(policy), "--laps", "1", "--max-duration", "1.0", "--seed", "2",
                     "--out", str(out)]) == 0
    result = json.loads((out / "result.json").read_text())
    assert result["policy"] == "stubborn" and result["duration_s"] == pytest.approx(1.0)


@pytest.mark.parametrize("edit, message", [
    (lambda d: d["cost"].update(lag="lots"), "cost: lag must be a finite number"),
    (lambda d: d.update(aggression=1.0), "unknown key(s) ['aggression']"),
    (lambda d: d["blocking"].pop("range"), "blocking: missing key(s) ['range']"),
])
def test_race_command_refuses_a_bad_policy_file_before_racing(tmp_path, capsys, edit, message):
    policy = _policy_copy(tmp_path, "broken.yaml", edit)
    out = tmp_path / "race"
    with pytest.raises(SystemExit) as exit_info:
        cli.main(["race", "--policy", str(policy), "--out", str(out)])
    assert exit_info.value.code == 2
    error = capsys.readouterr().err
    assert str(policy) in error and message in error
    assert not out.exists()


@pytest.mark.parametrize("arguments, message", [
    (["--policy", "reckless"], "unknown OV policy"),
    (["--predictor", "oracle"], "unknown predictor"),
    (["--track", "/nonexistent/track.yaml"], "cannot read track file"),
])
def test_race_command_bad_input_is_one_clear_line(tmp_path, capsys, arguments, message):
    with pytest.raises(SystemExit) as exit_info:
        cli.main(["race", "--out", str(tmp_path / "out")] + arguments)
    assert exit_info.value.code == 2
    assert message in capsys.readouterr().err


def test_race_command_unwritable_out_is_an_input_error(tmp_path, capsys):
    blocker = tmp_path / "file"
    blocker.write_text("not a directory")
    with pytest.raises(SystemExit):
        cli.main(["race", "--max-duration", "0.5", "--out", str(blocker / "race")])
    assert "cannot write to output directory" in capsys.readouterr().err


def test_a_race_does_not_depend_on_the_races_a_worker_ran_before():
    """The evaluation reuses one Racer per worker: a sampling predictor must restart its draws."""
    first = RaceConfig.from_yaml(None, policy="passive", predictor="dnn", seed=3, laps=1, max_duration=2.0)
    second = RaceConfig.from_yaml(None, policy="aggressive", predictor="dnn", seed=4, laps=1, max_duration=2.0)
    reused = Racer()
    reused.run(first)
    after = reused.run(second).log
    alone = Racer().run(second).log
    assert len(after["pred_t"]) > 5
    np.testing.assert_array_equal(after["pred_xy_cov"], alone["pred_xy_cov"])
    np.testing.assert_array_equal(after["ev_state"], alone["ev_state"])


# ---------------------------------------------------------------- calibrated predictions
def test_a_recalibrated_predictor_learns_from_the_race_and_restarts_for_the_next(racer):
    """CAV's fixed 0.1 m circle is too large at step 1 and far too small at step 12: recalibrated,
    its scales shrink and grow during a race, the EV is given the scaled covariances, and the next
    race starts afresh."""
    config = short_race(policy="passive", max_duration=4.0, predictor_options={"calibration": "online"})
    outcome = racer.run(config)
    log, result = outcome.log, outcome.result
    scale = log["pred_covariance_scale"]
    assert scale.shape == (len(log["pred_t"]), 12)
    np.testing.assert_array_equal(scale[0], np.ones(12))              # CAV has no offline calibration
    # learnt during the race: the 2-sigma level's scale shrank at the short steps and grew at the
    # long ones (0.77 / 2.6 here: a hit lowers it by 0.7 %, the 1-sigma level's by 3 %)
    one_sigma = log["pred_one_sigma_scale"]
    assert np.all(scale[-1, :3] < 0.8) and np.all(scale[-1, -3:] > 2.0)
    assert np.all(scale[-1, :3] * one_sigma[-1, :3] < 0.5)
    np.testing.assert_allclose(log["pred_xy_cov"], 0.01 * np.eye(2) * scale[:, :, None, None])
    calibration = result.prediction_calibration
    assert calibration["mode"] == "online" and calibration["final_scale"][-1] > 2.0
    assert sum(calibration["calibrated"]["matured"]) > 0
    assert calibration["restarts"] == 0 and 0.0 <= result.ood_flag_fraction <= 1.0
    # the same race again on the same (cached) predictor: the same race, from scale 1
    again = racer.run(config)
    for key in ("pred_covariance_scale", "pred_xy_cov", "ev_state", "pred_ood_score"):
        np.testing.assert_array_equal(again.log[key], log[key], err_msg=key)
    # and uncalibrated, the EV is given CAV's own circle
    plain = racer.run(short_race(policy="passive", max_duration=4.0))
    np.testing.assert_array_equal(plain.log["pred_covariance_scale"], 1.0)
    assert plain.result.prediction_calibration == {
        "mode": "none", **{key: plain.result.prediction_calibration[key] for key in ("calibrated", "uncalibrated")}}
    assert plain.result.ood_flag_fraction is None


def test_prediction_scores_count_the_true_positions_inside_the_ellipses(track):
    """Predictions whose step h misses the truth by a known multiple of sigma."""
    from kmdkl_racing.session.scores import prediction_scores

    t = np.arange(0.0, 5.0, 0.05)
    ov_state = np.zeros((len(t), 6))
    ov_state[:, 0] = 1.5 * t
    pred_t = t[::2]
    horizon = 12
    truth_x = 1.5 * (pred_t[:, None] + 0.1 * np.arange(1, horizon + 1))
    offsets = np.where(np.arange(len(pred_t)) % 2 == 0, 0.5, 1.5)    # in sigma: inside 1 / inside 2 only
    mean = np.stack([truth_x + 0.1 * offsets[:, None], np.zeros_like(truth_x)], axis=-1)
    log = {"t": t, "ov_state": ov_state, "pred_t": pred_t, "pred_xy_mean": mean,
           "pred_xy_cov": np.tile(0.04 * np.eye(2), (len(pred_t), horizon, 1, 1)),   # 4 x the raw covariance
           "pred_covariance_scale": np.full((len(pred_t), horizon), 4.0),
           "pred_fallback": np.zeros(len(pred_t), bool), "pred_ood_flag": np.arange(len(pred_t)) < 10,
           "pred_ood_score": np.zeros(len(pred_t))}
    log["pred_fallback"][:3] = True       # CAV's stand-ins are not scored
    scores = prediction_scores(track, log, 0.1, {"mode": "online", "scales": [4.0] * 12, "restarts": 0,
                                                 "coverage": {1: [0.5] * 12, 2: [1.0] * 12}})
    scored = np.arange(3, len(pred_t))
    matured = scored[pred_t[scored] + 1.2 <= t[-1] + 1e-9]
    assert scores["prediction_calibration"]["calibrated"]["matured"][-1] == len(matured)
    # sigma = 0.2 m: offsets 0.05 m (inside 1 sigma) and 0.15 m (inside 1 sigma too); raw sigma 0.1 m
    assert scores["prediction_coverage_1sigma"] == 1.0 and scores["prediction_coverage_2sigma"] == 1.0
    raw = scores["prediction_calibration"]["uncalibrated"]
    expected_1 = np.mean(offsets[matured] <= 1.0)
    assert raw["coverage_1sigma"][-1] == pytest.approx(expected_1, abs=1e-4) and raw["coverage_2sigma"][-1] == 1.0
    assert scores["ood_flag_fraction"] == pytest.approx(np.mean(scored < 10))
    assert np.isfinite(scores["prediction_nll_median"])
    assert scores["prediction_coverage_band_2sigma"] is None  # no EV in this log: no band


def test_band_coverage_counts_only_the_predictions_made_with_the_ev_close_behind(track):
    """The same OV, now with an EV 1 m behind it for the first 2 s and 5 m behind after; the
    predictions made in the band miss by 3 sigma, the others by 0.5 sigma."""
    from kmdkl_racing.session.scores import prediction_scores

    t = np.arange(0.0, 5.0, 0.05)
    ov_frenet = np.zeros((len(t), 4))
    ov_frenet[:, 0] = 10.0 + 1.5 * t
    ov_state = np.zeros((len(t), 6))
    ov_state[:, 0] = 1.5 * t
    ev_frenet = ov_frenet.copy()
    ev_frenet[:, 0] -= np.where(t < 2.0, 1.0, 5.0)
    pred_t = t[::2]
    horizon = 12
    truth_x = 1.5 * (pred_t[:, None] + 0.1 * np.arange(1, horizon + 1))
    in_band = pred_t < 2.0 - 1e-9
    offsets = np.where(in_band, 3.0, 0.5)   # in sigma (0.1 m)
    mean = np.stack([truth_x + 0.1 * offsets[:, None], np.zeros_like(truth_x)], axis=-1)
    log = {"t": t, "ov_state": ov_state, "ov_frenet": ov_frenet, "ev_frenet": ev_frenet, "pred_t": pred_t,
           "pred_xy_mean": mean, "pred_xy_cov": np.tile(0.01 * np.eye(2), (len(pred_t), horizon, 1, 1)),
           "pred_covariance_scale": np.ones((len(pred_t), horizon)), "pred_fallback": np.zeros(len(pred_t), bool),
           "pred_ood_flag": np.zeros(len(pred_t), bool), "pred_ood_score": np.zeros(len(pred_t))}
    scores = prediction_scores(track, log, 0.1)
    assert scores["prediction_coverage_band_1sigma"] == 0.0 and scores["prediction_coverage_band_2sigma"] == 0.0
    matured = pred_t + 1.2 <= t[-1] + 1e-9
    assert scores["prediction_coverage_2sigma"] == pytest.approx(np.mean(~in_band[matured]), abs=1e-4)


def test_the_ov_switches_policy_mid_race_and_the_result_says_when_the_flag_rose(track):
    from kmdkl_racing.session.config import PolicySwitch

    racer = Racer()
    switch = PolicySwitch.parse("cooperative@1.5")
    config = short_race(policy="aggressive", predictor="cav", max_duration=3.0, switches=(switch,),
                        predictor_options={"calibration": "online"})
    session = racer.session(config)
    session.reset()
    blocking = []
    while session.step():
        blocking.append(session.cars["ov"].controller.config.blocking.weight)
    ticks = int(round(1.5 * config.control_rate))
    assert all(weight > 0 for weight in blocking[:ticks]) and all(weight < 0 for weight in blocking[ticks + 1:])
    (entry,) = session.outcome().result.policy_switches
    assert entry["to"] == "cooperative" and entry["t"] == pytest.approx(1.5)
    delay = entry["ood_flag_after_s"]
    flagged = session.outcome().log["pred_t"][session.outcome().log["pred_ood_flag"]]
    assert (delay is None) == (not np.any(flagged >= 1.5 - 1e-9))
    # when the EV was first close behind the OV after the switch, and the flag from then
    log = session.outcome().log
    gap = track.gap(log["ov_frenet"][:, 0], log["ev_frenet"][:, 0])
    close = log["t"][(log["t"] >= 1.5 - 1e-9) & (gap >= 0.0) & (gap <= 4.0)]
    if close.size:
        assert entry["ev_close_after_s"] == pytest.approx(max(close[0] - 1.5, 0.0), abs=1e-6)
        raised = flagged[flagged >= close[0] - 1e-9]
        assert entry["ood_flag_after_close_s"] == (pytest.approx(raised[0] - close[0]) if raised.size else None)
    else:
        assert entry["ev_close_after_s"] is None and entry["ood_flag_after_close_s"] is None
    # the next race starts on its own policy again
    session.reset()
    session.step()
    assert session.cars["ov"].controller.config.blocking.weight > 0
    # uncalibrated, the predictor has no flag: never raised
    plain = racer.run(short_race(policy="aggressive", predictor="cav", max_duration=2.0, switches=(switch,)))
    assert plain.result.policy_switches[0]["ood_flag_after_s"] is None


def test_a_close_switch_waits_for_a_car_close_behind_the_ov(track):
    """`POLICY@SECONDS+close` fires at the first tick from SECONDS on whose OV view puts the EV 0-4 m
    behind the OV, not before; the timed form at SECONDS whatever the gap."""
    from kmdkl_racing.session.config import CLOSE_BEHIND, PolicySwitch

    switch = PolicySwitch.parse("cooperative@0.5+close")
    assert switch.when_close and switch.at == 0.5 and str(switch) == "cooperative@0.5+close"
    assert PolicySwitch.parse(str(switch)) == switch
    assert not PolicySwitch.parse("cooperative@0.5").when_close
    assert not switch.due(0.4, True) and not switch.due(0.6, False) and not switch.due(0.6, None)
    assert switch.due(0.6, True) and PolicySwitch.parse("cooperative@0.5").due(0.6, None)
    for start_gap in (1.5, 6.0):  # the EV this far behind the OV on the grid (ideal: the OV sees the truth)
        config = short_race(policy="aggressive", predictor="cav", max_duration=2.0, switches=(switch,),
                            profile="ideal", start=dataclasses.replace(RaceConfig.from_yaml().start,
                                                                       gap=(start_gap, start_gap)))
        outcome = Racer().run(config)
        log, switched = outcome.log, outcome.result.policy_switches
        gap = track.gap(log["ov_frenet"][:, 0], log["ev_frenet"][:, 0])
        close = log["t"][(gap >= CLOSE_BEHIND[0]) & (gap <= CLOSE_BEHIND[1]) & (log["t"] >= 0.5 - 1e-9)]
        if start_gap > CLOSE_BEHIND[1]:
            assert close.size == 0 and switched == []
        else:
            assert close.size and [entry["t"] for entry in switched] == [pytest.approx(close[0])]
            assert switched[0]["ev_close_after_s"] == 0.0


def test_bad_policy_switches_are_clear_errors(tmp_path, capsys):
    from kmdkl_racing.session.config import PolicySwitch

    for text, message in (("cooperative", "POLICY@SECONDS"), ("cooperative@soon", "not a number"),
                          ("@3", "POLICY@SECONDS"), ("cooperative@3+far", "only trigger after '\\+' is 'close'"),
                          ("cooperative@close", "not a number")):
        with pytest.raises(InputError, match=message):
            PolicySwitch.parse(text)
    with pytest.raises(InputError, match="positive number of seconds"):
        short_race(switches=(PolicySwitch(-1.0, "passive"),))
    with pytest.raises(InputError, match="time order"):
        short_race(switches=(PolicySwitch(3.0, "passive"), PolicySwitch(2.0, "cooperative")))
    with pytest.raises(InputError, match="unknown OV policy"):
        short_race(switches=(PolicySwitch(3.0, "nobody"),))
    longer = yaml.safe_load(config_path("mpcc_opponent_passive.yaml").read_text())
    longer["horizon"] = 15
    path = tmp_path / "longer.yaml"
    path.write_text(yaml.safe_dump(longer))
    with pytest.raises(InputError, match="structure or solver settings differ"):
        Racer().session(short_race(switches=(PolicySwitch(3.0, str(path)),)))
    with pytest.raises(SystemExit):
        cli.main(["race", "--switch", "passive", "--out", str(tmp_path / "x")])
    assert "error: a policy switch is POLICY@SECONDS" in capsys.readouterr().err


class AlwaysOutOfDistribution(ConstantVelocityPredictor):
    """CAV whose every prediction carries a raised OOD flag."""

    name = "always_ood"

    def predict(self, history):
        prediction = super().predict(history)
        prediction.ood_flag, prediction.ood_score = True, 1.0
        return prediction


def test_the_ev_reacts_to_the_ood_flag_as_configured_and_only_then(monkeypatch, racer):
    from kmdkl_racing.session.config import OODReaction
    from kmdkl_racing.control import MPCCConfig

    monkeypatch.setitem(registry.FACTORIES, "always_ood", lambda track, options: AlwaysOutOfDistribution(track))
    reaction = OODReaction(k_sigma=3.5, speed_limit=1.2, near=2.0)
    outcome = racer.run(short_race(predictor="always_ood", ood_reaction=reaction))
    assert outcome.log["ev_ood_reaction"].all() and outcome.result.ood_reaction["fraction"] == 1.0
    assert outcome.result.ood_reaction["k_sigma"] == 3.5
    plain = racer.run(short_race(predictor="always_ood"))
    assert not plain.log["ev_ood_reaction"].any() and plain.result.ood_reaction["fraction"] == 0.0
    nominal = MPCCConfig.from_yaml(config_path("mpcc_ego.yaml"))
    near, far = reaction.applied(nominal, True), reaction.applied(nominal, False)
    assert near.obstacle.k_sigma == far.obstacle.k_sigma == 3.5
    assert near.speed_limit == 1.2 and far.speed_limit == nominal.speed_limit
    assert OODReaction().applied(nominal, True) is nominal and not OODReaction().active
    with pytest.raises(InputError, match="ood_reaction.k_sigma must be a positive number"):
        short_race(ood_reaction=OODReaction(k_sigma=-1.0))


def test_mpcc_nodes_switch_setting_reads_a_list_of_switches_in_time_order():
    from kmdkl_racing.session.config import PolicySwitch

    switches = PolicySwitch.parse_list(" passive@30, cooperative@15 ")
    assert [(s.policy, s.at) for s in switches] == [("cooperative", 15.0), ("passive", 30.0)]
    assert PolicySwitch.parse_list("") == ()
    with pytest.raises(InputError, match="unknown OV policy"):
        PolicySwitch.parse_list("cooperative@15,nobody@20")
