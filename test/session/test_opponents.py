"""Races with several OVs (issue 28): every car in the result and the log, per-opponent collisions,
overtakes and predictions, the prediction radius, the grid and driver draws, and `race --opponents`."""
import copy
import json
from dataclasses import replace

import numpy as np
import pytest
import yaml

from kmdkl_racing import cli
from kmdkl_racing.apps.race import Racer
from kmdkl_racing.apps.race_command import parse_opponents
from kmdkl_racing.control.degraded import STAND_IN, UNSEEN, ControlSupervisor, DegradedConfig
from kmdkl_racing.control.policies import load_policy
from kmdkl_racing.errors import InputError
from kmdkl_racing.paths import config_path
from kmdkl_racing.prediction.rollout import SampledRolloutPredictor
from kmdkl_racing.ros.params import node_settings
from kmdkl_racing.session.config import RaceConfig, starting_states
from kmdkl_racing.session.profiles import drawn_driver
from kmdkl_racing.session.result import RaceResult
from kmdkl_racing.sim.collision import footprint_contact
from kmdkl_racing.vehicle_state import CarState, opponent_names

CARS = ("ev", "ov", "ov2", "ov3")
POLICIES = ("aggressive", "passive", "cooperative")


@pytest.fixture(scope="module")
def racer():
    return Racer()


def grid_race(profile="realistic", **choices):
    settings = dict(opponents=POLICIES, predictor="cav", laps=1, max_duration=2.0, seed=3)
    settings.update(choices)
    return RaceConfig.from_yaml(profile=profile, **settings)


@pytest.fixture(scope="module")
def realistic(racer):
    session = racer.session(grid_race())
    session.reset()
    outcome = session.run()
    return session, outcome


def test_the_opponents_are_named_in_grid_order_the_first_as_in_a_head_to_head_race():
    assert opponent_names(1) == ("ov",)
    assert opponent_names(3) == ("ov", "ov2", "ov3")


def test_a_grid_of_three_ovs_puts_each_ahead_of_the_one_before_without_overlap(track, vehicle_params):
    config = grid_race()
    for seed in range(30):
        states, progress = starting_states(track, config.start, np.random.default_rng(seed), vehicle_params, 3)
        assert list(states) == list(CARS)
        gaps = np.diff([progress[name] for name in CARS])
        assert np.all(gaps >= config.start.gap[0]) and np.all(gaps <= config.start.gap[1])
        for i, a in enumerate(CARS):
            for b in CARS[i + 1:]:
                assert footprint_contact(states[a], states[b], vehicle_params.length, vehicle_params.width) is None


def test_the_first_ov_keeps_the_head_to_head_driver_draw_and_each_other_ov_draws_its_own():
    profile = grid_race().simulation
    policy = load_policy("aggressive")
    alone = drawn_driver(profile, policy, 3)[1]
    assert drawn_driver(profile, policy, 3, 0)[1] == alone
    others = [drawn_driver(profile, policy, 3, index)[1] for index in (1, 2)]
    assert alone not in others and others[0] != others[1]


def test_every_car_races_with_its_own_loop_senses_and_result(realistic):
    session, outcome = realistic
    result, log = outcome.result, outcome.log
    periods = len(log["t"])
    assert set(result.supervisor) == set(result.solver) == set(result.start) == set(CARS)
    for car in CARS:
        assert log["%s_state" % car].shape == (periods, 6) and log["%s_mode" % car].shape == (periods,)
        assert result.solver[car]["solves"] == int(np.sum(np.isfinite(log["%s_solve_time" % car])))
        assert session.cars[car].controller.obstacle_slots == 3  # every other car: the EV and two OVs
    for car in CARS[1:]:
        assert np.any(np.isfinite(log["%s_recv_state" % car][:, 0]))  # the EV received each OV's state
        assert "%s_to_ev" % car in result.exchange and "ev_to_%s" % car in result.exchange
    assert [entry.car for entry in result.opponents] == list(CARS[1:])
    assert [entry.policy for entry in result.opponents] == list(POLICIES)
    assert result.policy == "aggressive" and result.driver == result.opponents[0].driver
    assert len({json.dumps(entry.driver, sort_keys=True) for entry in result.opponents}) == 3
    assert RaceResult.from_dict(result.to_dict()).to_dict() == result.to_dict()


def test_per_opponent_collisions_overtakes_and_final_position_add_up(realistic):
    session, outcome = realistic
    result, world = outcome.result, session.world
    for entry in result.opponents:
        with_it = [e for e in result.collisions if set(e["cars"]) == {"ev", entry.car}]
        assert entry.collisions_major == sum(e["severity"] == "major" for e in with_it)
        assert entry.collisions_minor == sum(e["severity"] == "minor" for e in with_it)
        assert entry.overtaken == len(session.opponents[entry.car].overtakes.overtakes)
        assert entry.predictions == len(outcome.log["pred_t" if entry.car == "ov" else "%s_pred_t" % entry.car])
    assert result.overtakes == sum(entry.overtaken for entry in result.opponents)
    assert result.collisions_major >= sum(entry.collisions_major for entry in result.opponents)
    ahead = sum(world.progress(car) > world.progress("ev") for car in CARS[1:])
    assert result.ev_final_position == 1 + ahead


def test_the_ev_predicts_each_ov_in_its_radius_and_none_out_of_it(racer, track, vehicle_params):
    config = grid_race("ideal", prediction_radius=1.5, max_duration=2.0)
    seed = next(seed for seed in range(100) if np.diff([starting_states(
        track, config.start, np.random.default_rng(seed), vehicle_params, 3)[1][car] for car in CARS[:2]])[0] < 1.2)
    log = racer.run(replace(config, seed=seed)).log
    every = config.controls_per_prediction
    ranges = []
    for car in CARS[1:]:
        index = log["prediction_index" if car == "ov" else "%s_prediction_index" % car]
        in_range = log["%s_in_range" % car]
        predicted = np.diff(np.concatenate([[-1], index])) > 0
        ticks = np.arange(len(index)) % every == 0
        np.testing.assert_array_equal(predicted[ticks], in_range[ticks])
        assert not np.any(predicted[~ticks])
        ranges.append(in_range)
    assert ranges[0][0] and not ranges[2][0]  # the first OV starts in range, the third out of it
    with pytest.raises(InputError, match="prediction_radius must be a positive"):
        grid_race(prediction_radius=0.0)


def test_the_ovs_in_range_are_predicted_in_one_batch_each_as_alone(racer, track, monkeypatch):
    """KM-DKL against 3 OVs: every prediction period with several OVs in range predicts them in one
    batched pass, each OV's prediction what its own predictor gives alone for that history."""
    batches = []
    batched = SampledRolloutPredictor.predict_many

    def checked(self, predictors, histories):
        predictions = batched(self, predictors, histories)
        if len(predictors) > 1:
            batches.append(len(predictors))
            for predictor, history, prediction in zip(predictors, histories, predictions):
                twin = copy.deepcopy(predictor)  # its generator and adaptation as they were before this call
                twin.rng, twin.adapter, twin._last_window = states[id(predictor)]
                np.testing.assert_allclose(twin.predict(history).xy_mean, prediction.xy_mean, rtol=1e-9)
        for predictor in predictors:
            states[id(predictor)] = copy.deepcopy((predictor.rng, predictor.adapter, predictor._last_window))
        return predictions

    states = {}
    monkeypatch.setattr(SampledRolloutPredictor, "predict_many", checked)
    session = racer.session(grid_race("ideal", predictor="kmdkl", max_duration=1.5))
    session.reset()
    for predictor in session.predictors.values():
        inner = predictor.predictor.inner
        states[id(inner)] = copy.deepcopy((inner.rng, inner.adapter, inner._last_window))
    log = session.run().log
    in_range = sum(log["%s_in_range" % car][::session.config.controls_per_prediction].astype(int) for car in CARS[1:])
    assert len(batches) >= 5 and all(2 <= count <= max(in_range) for count in batches)


def test_a_supervisor_of_several_cars_plans_against_those_it_watches(track):
    degraded = DegradedConfig.from_dict(node_settings("mpcc_node", lambda _n, d: d).degraded, "mpcc_node")
    supervisor = ControlSupervisor(degraded, track, 20, 0.05, 0.05, 0.2, opponents=("ov", "ov2"))
    own = CarState("ev", 0.0, np.array([0.0, 0.0, 0.0, 1.0, 0.0, 0.0]), s=0.0)
    other = CarState("ov", 0.0, np.array([1.0, 0.0, 0.0, 1.0, 0.0, 0.0]), s=1.0)
    supervisor.watch("ov").add_state(other, 0.0)
    decision = supervisor.decide(0.0, own, 3.0, 2.0)
    assert len(decision.opponent) == 1 and supervisor.view.kind == UNSEEN  # ov2 unseen: the worst view
    supervisor.watch_only(["ov"])
    decision = supervisor.decide(0.0, own, 3.0, 2.0)
    assert len(decision.opponent) == 1 and supervisor.view.kind == STAND_IN
    with pytest.raises(InputError, match="no watch of car"):
        supervisor.watch("ov9")


def test_race_opponents_races_every_policy_given(tmp_path):
    policy = tmp_path / "stubborn.yaml"
    data = yaml.safe_load(config_path("mpcc_opponent_aggressive.yaml").read_text())
    data["blocking"]["weight"] = 900.0
    policy.write_text(yaml.safe_dump(data))
    out = tmp_path / "race"
    assert cli.main(["race", "--opponents", "aggressive,passive,%s" % policy, "--laps", "1", "--max-duration",
                     "1.0", "--seed", "2", "--prediction-radius", "4", "--out", str(out)]) == 0
    result = RaceResult.load(out / "result.json")
    assert [(entry.car, entry.policy) for entry in result.opponents] == [
        ("ov", "aggressive"), ("ov2", "passive"), ("ov3", "stubborn")]
    assert 1 <= result.ev_final_position <= 4


@pytest.mark.parametrize("arguments, message", [
    (["--policy", "aggressive", "--opponents", "aggressive,passive"], "--policy and --opponents both given"),
    (["--opponents", "aggressive,,passive"], "comma-separated list of policies"),
    (["--opponents", "aggressive,reckless"], "unknown OV policy"),
])
def test_race_refuses_bad_opponents_in_one_clear_line(tmp_path, capsys, arguments, message):
    with pytest.raises(SystemExit) as exit_info:
        cli.main(["race", "--out", str(tmp_path / "out")] + arguments)
    assert exit_info.value.code == 2
    assert message in capsys.readouterr().err
    assert not (tmp_path / "out").exists()


def test_parse_opponents_keeps_the_order_and_makes_files_absolute(tmp_path, monkeypatch):
    policy = tmp_path / "mine.yaml"
    policy.write_text(config_path("mpcc_opponent_passive.yaml").read_text())
    monkeypatch.chdir(tmp_path)
    assert parse_opponents(" fast , mine.yaml") == ("fast", str(policy))


def test_an_opponents_entry_with_an_unknown_or_missing_key_is_refused(realistic):
    data = realistic[1].result.to_dict()
    data["opponents"][1]["rank"] = 2
    with pytest.raises(ValueError, match="unknown key.*rank"):
        RaceResult.from_dict(data, "bad.json")
    del data["opponents"][1]["rank"], data["opponents"][1]["overtaken"]
    with pytest.raises(ValueError, match="missing: overtaken"):
        RaceResult.from_dict(data, "bad.json")
