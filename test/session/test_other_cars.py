"""mpcc_node's other cars, ROS-free (session.other_cars, issue 28): inputs routed by car id to each car's
watch, the EV planning only against the cars in its prediction radius, one arrival buffer per car for
a car that knows the others only by their states, and the drawn driver of OV k as the headless race's."""
from dataclasses import replace

import numpy as np
import pytest

from kmdkl_racing.apps.race import Racer
from kmdkl_racing.control import MPCCConfig, MPCCController
from kmdkl_racing.control.degraded import DegradedConfig, cav_along_track
from kmdkl_racing.control.policies import policy_file
from kmdkl_racing.paths import config_path
from kmdkl_racing.prediction.registry import create_predictor
from kmdkl_racing.ros.params import node_settings
from kmdkl_racing.session.config import RaceConfig
from kmdkl_racing.session.control_loop import CarControlLoop
from kmdkl_racing.session.other_cars import OtherCarInputs, queue_size
from kmdkl_racing.session.profiles import drawn_driver, load_profile
from kmdkl_racing.vehicle_state import CarState

SETTINGS = node_settings("mpcc_node", lambda name, default: default)
DEGRADED = DegradedConfig.from_dict(SETTINGS.degraded, "nodes.yaml")
RADIUS = node_settings("predictor_node", lambda name, default: default).prediction_radius
OVS = ("opp", "opp2", "opp3")


@pytest.fixture(scope="module")
def controller(track, vehicle_params):
    return MPCCController(track, vehicle_params, MPCCConfig.from_yaml(config_path("mpcc_ego.yaml")))


def car(track, t, s, car_id, speed=1.2):
    x, y, psi = (float(v) for v in track.to_cartesian(s, 0.0, 0.0))
    return CarState(car_id, t, np.array([x, y, psi, speed, 0.0, 0.0]), s, 0.0, 0.0)


def prediction(track, t, s, name="kmdkl"):
    return cav_along_track(track, s, 0.0, 0.0, 1.0, t, 0.1, 12, 0.1, 0.0, name)


def inputs_of(controller, track, others, radius=None, cav=None):
    loop = CarControlLoop(controller, DEGRADED, 1.0 / SETTINGS.rate, SETTINGS.state_timeout, SETTINGS.safe_stop_force,
                          cav, others)
    loop.restart()
    return OtherCarInputs(loop, track, others, radius)


def test_each_input_reaches_the_watch_of_the_car_it_names_and_an_unknown_car_is_dropped(controller, track):
    cars = inputs_of(controller, track, OVS)
    watches = cars.loop.supervisor.watches
    assert cars.car("opp2") == "opp2" and cars.car("") == "opp"  # no car id: the first other car's
    assert cars.car("opp9") is None and cars.car("opp9") is None and cars.dropped_inputs() == {"opp9": 2}
    state = car(track, 0.0, 5.0, "opp3")
    assert cars.add_state(cars.car(state.car_id), state, 0.0) is None
    assert cars.loop.add_prediction(prediction(track, 0.0, 7.0), 0.0, cars.car("opp2")) is None
    assert watches["opp3"].state is state and watches["opp3"].prediction is None
    assert watches["opp2"].prediction.frenet_mean[0, 0] == pytest.approx(7.1)
    assert watches["opp"].state is None and watches["opp"].prediction is None
    assert cars.refused("opp2") == {"from the future": 0, "jump": 0}
    cars.loop.add_prediction(prediction(track, 1.0, 7.0), 0.0, "opp2")  # stamped 1 s ahead of the clock
    assert cars.refused("opp2")["from the future"] == 1 and cars.refused("opp")["from the future"] == 0


def test_with_one_other_car_every_input_is_that_cars_as_in_a_head_to_head_race(controller, track):
    cars = inputs_of(controller, track, ("opp",))  # mpcc_node gives no radius for one other car
    assert not cars.several and cars.car("") == cars.car("opp") == cars.car("someone") == "opp"
    assert cars.dropped_inputs() == {}
    other = car(track, 0.0, 5.0, "someone")
    cars.add_state("opp", other, 0.0)
    assert cars.loop.supervisor.opponent.state is other
    cars.update_ranges(car(track, 0.0, 5.0 + RADIUS + 2.0, "ego"))
    assert cars.loop.supervisor.watched is None and cars.planned_against() == ["opp"]


def test_the_ev_plans_only_against_the_cars_within_its_radius_decided_by_the_newest_states(controller, track):
    cars = inputs_of(controller, track, OVS, radius=RADIUS)
    near, far = 0.5 * RADIUS, RADIUS + 2.0
    assert far < track.length / 2.0  # out of the radius either way round the lap
    own = car(track, 0.0, 2.0, "ego")
    cars.add_state("opp", car(track, 0.0, 2.0 + near, "opp"), 0.0)
    cars.add_state("opp2", car(track, 0.0, 2.0 + far, "opp2"), 0.0)
    cars.update_ranges(own)  # opp3 never seen: of unknown position, in range (planned against as unseen)
    assert cars.planned_against() == ["opp", "opp3"] and cars.loop.supervisor.watched == {"opp", "opp3"}
    cars.loop.add_prediction(prediction(track, 0.0, 2.0 + far), 0.0, "opp2")
    step = cars.loop.tick(0.0, own, lambda _result: 0.0)
    assert len(step.decision.opponent) == 1  # opp's stand-in; opp2 is out of range, opp3 has no obstacle yet
    assert set(cars.loop.supervisor.views) == {"opp", "opp3"} and step.mode == "unseen"
    assert cars.view("opp").startswith("stand_in: ") and cars.view("opp3").startswith("unseen: ")
    assert cars.view("opp2") == "out of the prediction radius: not planned against"
    cars.add_state("opp2", car(track, 0.0, 2.0 - near, "opp2"), 0.0)  # a newer state, stamped the same
    cars.update_ranges(None)  # no own state: the last decision holds
    assert cars.planned_against() == ["opp", "opp3"]
    cars.add_state("opp2", car(track, -0.1, 2.0 + far, "opp2"), 0.0)  # older: not the newest
    cars.update_ranges(own)
    assert cars.planned_against() == list(OVS)  # opp2 behind, within the radius across the line
    cars.restart()  # a clock jump: every position unknown again, so every car in range
    cars.add_state("opp", car(track, 5.0, 2.0 + far, "opp"), 5.0)
    cars.update_ranges(car(track, 5.0, 2.0, "ego"))
    assert cars.planned_against() == ["opp2", "opp3"]


def test_a_car_that_knows_the_others_by_their_states_sees_each_a_reaction_delay_late(controller, track):
    cars = inputs_of(controller, track, ("ego", "opp2"), cav=create_predictor("cav", track, {}))
    watches = cars.loop.supervisor.watches
    cars.arrived("ego", car(track, 0.00, 3.0, "ego"), 0.02)
    cars.arrived("opp2", car(track, 0.05, 8.0, "opp2"), 0.07)
    cars.arrived("ego", car(track, 0.10, 3.1, "ego"), 0.12)
    assert cars.view_arrived(0.10, 0.05) == {}  # by 0.05 only ego's first state had arrived
    assert watches["ego"].state.stamp == 0.0 and watches["ego"].prediction.predictor == "cav"
    assert watches["opp2"].state is None and watches["opp2"].prediction is None
    cars.view_arrived(0.20, 0.05)
    assert watches["ego"].state.stamp == 0.10 and watches["opp2"].state.stamp == 0.05
    assert watches["opp2"].prediction.stamp == 0.05
    cars.arrived("opp2", car(track, 1.0, 8.0, "opp2"), 0.21)  # stamped ahead of the clock: refused
    assert cars.view_arrived(0.30, 0.05) == {"opp2": "from the future"}
    cars.restart()
    viewed = watches["ego"].prediction
    assert cars.view_arrived(1.0, 0.05) == {} and watches["ego"].prediction is viewed  # nothing arrived since


def test_a_close_switch_of_the_node_sees_the_cars_its_loop_was_given(controller, track):
    """`any_close_behind`, what mpcc_node's `+close` policy switches wait for: another car 0-4 m behind
    the own state, in the newest view the loop took (exchanged states: a reaction delay late; refused
    ones not)."""
    own = car(track, 0.5, 10.0, "opp")
    cars = inputs_of(controller, track, ("ego", "opp2"), cav=create_predictor("cav", track, {}))
    assert not cars.any_close_behind(own)  # nothing seen yet
    cars.arrived("ego", car(track, 0.0, 7.0, "ego"), 0.02)   # 3 m behind
    cars.arrived("opp2", car(track, 0.0, 16.0, "opp2"), 0.02)  # ahead
    assert not cars.any_close_behind(own) and cars.view_arrived(0.04, 0.05) == {}
    assert not cars.any_close_behind(own)  # not arrived a reaction delay ago
    cars.view_arrived(0.10, 0.05)
    assert cars.any_close_behind(own) and not cars.any_close_behind(None)
    ahead = car(track, 0.5, 12.5, "opp")  # the own car 5.5 m ahead of the EV's view
    assert not cars.any_close_behind(ahead)
    cars.arrived("ego", car(track, 9.0, 9.5, "ego"), 0.12)   # 3 m behind it, but from the future: refused
    assert cars.view_arrived(0.20, 0.05) == {"ego": "from the future"} and not cars.any_close_behind(ahead)
    ideal = inputs_of(controller, track, ("ego",))
    ideal.add_state("ego", car(track, 0.0, 9.0, "ego"), 0.0)
    assert ideal.any_close_behind(own) and not ideal.any_close_behind(car(track, 0.5, 8.0, "opp"))  # ahead


def test_a_topic_of_several_cars_queues_two_messages_a_car_one_car_only_the_newest():
    assert queue_size(1) == 1 and queue_size(3) == 6


def test_ov_k_of_the_node_draws_the_driver_of_the_headless_races_ov_k():
    """mpcc_node's build: drawn_driver(the profile, its policy file's MPCC, driver_seed, opponent_index)."""
    assert SETTINGS.opponent_index == 0  # a head-to-head race's OV unless told otherwise
    policies = ("aggressive", "passive", "cooperative")
    config = RaceConfig.from_yaml(profile="realistic", opponents=policies, predictor="cav", laps=1, max_duration=1.0,
                                  seed=7)
    session = Racer().session(config)
    session.reset()
    profile = load_profile("realistic", config_path("sim.yaml"))
    drawn = [drawn_driver(profile, MPCCConfig.from_yaml(str(policy_file(policy))), config.seed, opponent=index)
             for index, policy in enumerate(policies)]
    assert [entry[1] for entry in drawn] == [session.opponents[name].driver for name in session.opponent_names]
    raced = [session.cars[name].controller.config for name in session.opponent_names]
    # the same MPCC but for the solver's time cap, which the headless race lifts (simulated time stands still)
    assert [replace(entry[0], solver=config.solver) for entry, config in zip(drawn, raced)] == raced
    assert len({str(sorted(entry[1].items())) for entry in drawn}) == 3
