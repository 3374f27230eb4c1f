"""The car's control loop (session.control_loop): the supervisor's modes around a real MPCC, the safe
stop's command, the solver outcomes counted, and the CAV view of a car known only by its state."""
import dataclasses

import numpy as np
import pytest

from kmdkl_racing.control import SOLVER_OUTCOMES, MPCCConfig, MPCCController
from kmdkl_racing.control.degraded import DegradedConfig, cav_along_track
from kmdkl_racing.paths import config_path
from kmdkl_racing.prediction.registry import create_predictor
from kmdkl_racing.ros.params import node_settings
from kmdkl_racing.session.control_loop import MODES, CarControlLoop
from kmdkl_racing.vehicle_state import CarState

SETTINGS = node_settings("mpcc_node", lambda name, default: default)
DEGRADED = DegradedConfig.from_dict(SETTINGS.degraded, "nodes.yaml")
PERIOD = 0.05


@pytest.fixture(scope="module")
def controller(track, vehicle_params):
    return MPCCController(track, vehicle_params, MPCCConfig.from_yaml(config_path("mpcc_ego.yaml")))


def car(track, t, s, speed=1.2, e_lat=0.0, car_id="ego"):
    x, y, psi = (float(v) for v in track.to_cartesian(s, e_lat, 0.0))
    return CarState(car_id, t, np.array([x, y, psi, speed, 0.0, 0.0]), s, e_lat, 0.0)


def make_loop(controller, cav=None, **degraded):
    controller.config = MPCCConfig.from_yaml(config_path("mpcc_ego.yaml"))
    loop = CarControlLoop(controller, dataclasses.replace(DEGRADED, **degraded), PERIOD, SETTINGS.state_timeout,
                          SETTINGS.safe_stop_force, cav)
    loop.restart()
    return loop


def now_sent(now):
    return lambda _result: now


def opponent_prediction(track, t, s):
    return cav_along_track(track, s, 0.0, 0.0, 1.0, t, 0.1, 12, 0.1, 0.0, "kmdkl")


def test_without_an_own_state_the_loop_brakes_with_the_steering_held_and_solves_nothing(controller, track):
    loop = make_loop(controller)
    step = loop.tick(0.0, None, now_sent(0.0))
    assert step.mode == "safe_stop" and step.result is None and step.safe_stop
    assert step.command[1] == 0.0 and step.command[0] == 0.0  # nothing known of the speed: no braking force
    loop.tick(0.05, car(track, 0.05, 2.0), now_sent(0.05))
    steering = loop.last.command[1]
    stale = loop.tick(1.0, car(track, 0.05, 2.0), now_sent(1.0))  # the own state is 0.95 s old
    assert stale.mode == "safe_stop" and stale.command[0] == -SETTINGS.safe_stop_force and stale.command[1] == steering
    assert loop.solves == 1 and loop.mode_counts["safe_stop"] == 2


def test_a_fresh_prediction_is_solved_against_and_every_outcome_is_counted(controller, track):
    loop = make_loop(controller)
    first = loop.tick(0.0, car(track, 0.0, 2.0), now_sent(0.0))
    assert first.mode == "unseen" and first.decision.speed_limit == DEGRADED.near_speed
    for tick in range(1, 6):
        t = PERIOD * tick
        assert loop.add_prediction(opponent_prediction(track, t, 4.0 + 1.0 * t), t) is None
        step = loop.tick(t, car(track, t, 2.0 + 1.2 * t), now_sent(t))
        assert step.mode == "fresh" and step.safe_stop is None and step.result is not None
        assert step.decision.opponent is not None and step.decision.opponent.predictor == "kmdkl"
    assert sum(loop.solver_counts[outcome] for outcome in SOLVER_OUTCOMES) == loop.solves == 6
    summary = loop.summary()
    assert summary["solver"]["backend"] == "sqp" and summary["solver"]["solves"] == 6
    assert {mode: summary["supervisor"][mode] for mode in MODES} == dict(loop.mode_counts)
    assert summary["supervisor"]["fresh"] == 5 and summary["supervisor"]["unseen"] == 1


def test_a_prediction_that_stops_coming_is_a_stand_in_then_a_held_obstacle_then_a_stop(controller, track):
    loop = make_loop(controller)
    loop.add_prediction(opponent_prediction(track, 0.0, 5.0), 0.0)
    modes = []
    for tick in range(int(3.0 / PERIOD)):
        t = PERIOD * tick
        if t <= 0.3:  # the opponent's state keeps coming a little longer than its prediction
            loop.add_state(car(track, t, 5.0 + t, car_id="opp"), t)
        modes.append(loop.tick(t, car(track, t, 2.0 + 0.5 * t, speed=0.6), now_sent(t)).mode)
    first = {mode: modes.index(mode) for mode in set(modes)}
    assert first["fresh"] < first["stand_in"] < first["held"] < first["stopped"], modes
    assert loop.supervisor.planned_stops == 1


def test_a_run_of_failed_solves_becomes_a_safe_stop_counted_as_fallbacks(controller, track):
    loop = make_loop(controller)
    controller.config = dataclasses.replace(controller.config, solver=dataclasses.replace(
        controller.config.solver, force_failure=True))
    modes = [loop.tick(PERIOD * tick, car(track, PERIOD * tick, 2.0), now_sent(PERIOD * tick)).mode
             for tick in range(DEGRADED.failure_run + 2)]
    assert modes[DEGRADED.failure_run - 1:] == ["safe_stop"] * 3
    assert loop.solver_counts["fallback"] == DEGRADED.failure_run + 2 and loop.supervisor.failure_runs == 1
    assert loop.last.command[0] == -SETTINGS.safe_stop_force


def test_a_car_known_only_by_its_state_is_planned_against_as_cav_once_per_new_state(controller, track):
    loop = make_loop(controller, cav=create_predictor("cav", track, {}))
    state = car(track, 0.0, 5.0, car_id="ev")
    assert loop.view_state(state, 0.02) is None and loop.view_state(None, 0.03) is None
    watch = loop.supervisor.opponent
    assert watch.prediction is not None and watch.prediction.stamp == 0.0 and watch.state is state
    viewed = watch.prediction
    loop.view_state(state, 0.04)  # the same stamp again: nothing new
    assert watch.prediction is viewed
    loop.view_state(car(track, 0.02, 5.03, car_id="ev"), 0.05)
    assert watch.prediction.stamp == 0.02
