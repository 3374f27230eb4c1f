"""The MPCC against several other cars: K obstacle slots, the nearest cars in them, parked slots.

A controller built for one opponent (the default) is the one-ellipse problem whatever
`obstacle.max_obstacles` says; one built for more has min(K, cars) slots. The closed loops step
the EV with `VehicleModel` past cars that drive along the centreline at constant offsets (their
predictions exact, without variance), on the home straight. Beyond the one-slot problem they
compile one more solver (three slots, ~15 s on a clean cache).
"""
import dataclasses

import numpy as np
import pytest

from kmdkl_racing.control import MPCCConfig, MPCCController
from kmdkl_racing.control.controller import PARKED_ELLIPSE, ellipse_semi_axes, nearest_obstacles, obstacle_slots
from kmdkl_racing.control.problem import MPCCProblem, slot_name, stage_variable_names
from kmdkl_racing.control.solver import structure_description
from kmdkl_racing.errors import InputError
from kmdkl_racing.paths import config_path
from kmdkl_racing.trajectory import TrajectoryDistribution
from kmdkl_racing.vehicle import VehicleModel

CONTROL_DT = 0.05  # s, the race loop's 20 Hz
START = -2.0  # s (wrapped) where the EV starts: the 4.3 m home straight
# (s at time 0, e_lat, speed) of three slow cars on the EV's way, each across its path
CARS = ((-1.0, 0.1, 0.5), (-0.2, -0.2, 0.5), (0.6, 0.15, 0.5))
# the per-stage parameters of the one-obstacle problem, in order (before slots existed)
ONE_OBSTACLE_PARAMETERS = ("x0", "s0", "u_prev", "weights", "bound", "block_weight", "block_e_lat", "obstacle_x",
                           "obstacle_y", "obstacle_cos", "obstacle_sin", "obstacle_inv_a2", "obstacle_inv_b2",
                           "obstacle_active")


def _config():
    """The EV's MPCC with only the iteration cap bounding a solve (as in test_mpcc: load independent)."""
    config = MPCCConfig.from_yaml(config_path("mpcc_ego.yaml"))
    return dataclasses.replace(config, solver=dataclasses.replace(config.solver, max_wall_time=1.0))


@pytest.fixture(scope="module")
def controllers(track, vehicle_params):
    config = _config()
    return {slots: MPCCController(track, vehicle_params, config, opponents=slots) for slots in (1, 3)}


@pytest.fixture
def controller(controllers):
    def get(slots):
        controllers[slots].reset()
        return controllers[slots]
    return get


@pytest.fixture(scope="module")
def model(vehicle_params):
    return VehicleModel(vehicle_params, dt=CONTROL_DT, substeps=2)


def _prediction(track, car, stamp, horizon=12, dt=0.1):
    s0, e_lat, speed = car
    s = track.wrap(s0 + speed * (stamp + dt * np.arange(1, horizon + 1)))
    x, y, psi = track.to_cartesian(s, np.full(horizon, e_lat), np.zeros(horizon))
    frenet = np.column_stack([s, np.full(horizon, e_lat), np.zeros(horizon), np.full(horizon, speed)])
    return TrajectoryDistribution("test", stamp, dt, frenet, np.zeros((horizon, 4, 4)), np.column_stack([x, y]), psi,
                                  np.zeros((horizon, 2, 2)))


def _pose(track, car, time):
    s0, e_lat, speed = car
    x, y, psi = track.to_cartesian(track.wrap(s0 + speed * time), e_lat, 0.0)
    return float(x), float(y), float(psi)


def _start(track, speed=1.5):
    x, y, psi = track.to_cartesian(track.wrap(START), 0.0, 0.0)
    return np.array([float(x), float(y), float(psi), speed, 0.0, 0.0])


def _clearance(controller, vehicle_params, state, pose) -> float:
    """The smallest squared normalised distance q of the EV's disk centres (at `state`) from a car's
    ellipse at `pose` without variance: the collision rows hold q >= 1."""
    a, b = ellipse_semi_axes(vehicle_params, controller.config.obstacle, controller.problem.disk_radius, 0.0, 0.0)
    x, y, psi = pose
    centres = state[:2] + np.outer(controller.problem.disk_offsets, [np.cos(state[2]), np.sin(state[2])])
    dx, dy = centres[:, 0] - x, centres[:, 1] - y
    along, across = np.cos(psi) * dx + np.sin(psi) * dy, -np.sin(psi) * dx + np.cos(psi) * dy
    return float(np.min((along / a) ** 2 + (across / b) ** 2))


def _pass_cars(controller, track, model, vehicle_params, cars, ticks=100):
    """Drive the EV past `cars` (all given to every solve); per car the smallest q of the driven
    states and of the plans (at the stages where the car is within the activation distance), the
    EV's lead over each car at the end (m along the track), and the outcomes."""
    state = _start(track)
    driven, planned = np.full(len(cars), np.inf), np.full(len(cars), np.inf)
    travelled, outcomes = 0.0, []
    for tick in range(ticks):
        stamp = tick * CONTROL_DT
        result = controller.solve(state, [_prediction(track, car, stamp) for car in cars], stamp=stamp)
        outcomes.append(result.outcome)
        for index, car in enumerate(cars):
            driven[index] = min(driven[index], _clearance(controller, vehicle_params, state, _pose(track, car, stamp)))
            for k in range(1, controller.config.horizon + 1):
                pose = _pose(track, car, stamp + k * controller.config.dt)
                if np.hypot(*(result.plan_states[k, :2] - pose[:2])) <= controller.config.obstacle.activation_distance:
                    planned[index] = min(planned[index],
                                         _clearance(controller, vehicle_params, result.plan_states[k], pose))
        before = track.to_frenet(state[0], state[1], state[2])[0]
        state = model.step(state, result.command)
        travelled += float(track.gap(track.to_frenet(state[0], state[1], state[2])[0], before))
    lead = np.array([START + travelled - (s0 + speed * ticks * CONTROL_DT) for s0, _, speed in cars])
    return driven, planned, lead, outcomes


# ---------------------------------------------------------------------- structure
def test_a_controller_for_one_opponent_has_the_one_obstacle_problem(controllers, track, vehicle_params):
    """K (max_obstacles: 3 shipped) is a cap: a caller racing one opponent gets one slot, with the
    parameters, variables and structure description (the cache key's contents) of the problem as it
    was before slots; its solves are those of the same problem built with obstacle_slots=1."""
    config = _config()
    assert config.obstacle.max_obstacles == 3
    one = controllers[1]
    assert one.obstacle_slots == 1 and one.problem.obstacle_slots == 1
    assert tuple(one.problem.parameters.slices) == ONE_OBSTACLE_PARAMETERS
    assert stage_variable_names("middle") == stage_variable_names("middle", 1)
    assert one.problem.variable_names[-2:] == ("track_slack", "obstacle_slack")
    assert one.problem.obstacle_slacks == ("obstacle_slack",)
    explicit = MPCCProblem(track, vehicle_params, config.horizon, config.dt, config.substeps, config.obstacle.disks,
                           obstacle_slots=1)
    default = MPCCProblem(track, vehicle_params, config.horizon, config.dt, config.substeps, config.obstacle.disks)
    assert structure_description(default, config.solver) == structure_description(explicit, config.solver)
    assert structure_description(default, config.solver) == structure_description(one.problem, config.solver)
    assert structure_description(controllers[3].problem, config.solver)["obstacle_slots"] == 3


def test_one_opponent_as_a_list_is_the_single_call_to_the_bit(controller, track):
    state, car = _start(track), CARS[0]
    single = controller(1).solve(state, _prediction(track, car, 0.0), stamp=0.0)
    listed = controller(1).solve(state, [_prediction(track, car, 0.0)], stamp=0.0)
    assert single.ok
    for name in ("command", "plan_states", "plan_inputs", "plan_progress"):
        assert getattr(single, name).tobytes() == getattr(listed, name).tobytes(), name


def test_slots_are_the_cap_or_the_cars_whichever_is_fewer():
    config = _config()
    assert [obstacle_slots(config, cars) for cars in (1, 2, 3, 5)] == [1, 2, 3, 3]
    two = dataclasses.replace(config, obstacle=dataclasses.replace(config.obstacle, max_obstacles=2))
    assert obstacle_slots(two, 5) == 2
    with pytest.raises(InputError, match="at least one other car"):
        obstacle_slots(config, 0)


def test_a_config_with_another_number_of_slots_needs_a_new_controller(controllers):
    three = controllers[3]
    fewer = dataclasses.replace(three.config, obstacle=dataclasses.replace(three.config.obstacle, max_obstacles=2))
    with pytest.raises(InputError, match="needs a new MPCCController"):
        three.config = fewer
    controllers[1].config = fewer  # one slot either way: a change of numbers only
    controllers[1].config = _config()


# ---------------------------------------------------------------------- nearest-K selection
def test_the_nearest_cars_are_chosen_and_keep_the_callers_order():
    distances = np.array([[5.0, 4.0], [1.0, 3.0], [2.5, 0.5], [2.0, 2.0]])  # cars x stages; closest 4, 1, 0.5, 2
    assert nearest_obstacles(distances, 3).tolist() == [1, 2, 3]
    assert nearest_obstacles(distances, 2).tolist() == [1, 2]
    assert nearest_obstacles(distances, 1).tolist() == [2]
    assert nearest_obstacles(distances[:2], 3).tolist() == [0, 1]
    assert nearest_obstacles(np.ones((3, 2)), 2).tolist() == [0, 1]  # ties: the earlier cars


def test_the_slots_hold_the_nearest_cars_and_the_rest_are_parked(controller, track):
    three = controller(3)
    w = three._initial_guess(_start(track), 0.0)[0].w
    far = (8.0, 0.0, 0.5)  # the other side of the lap: farther than any of CARS
    cars = [far, CARS[2], CARS[0], CARS[1]]
    stages = three._opponent_stages(w, [_prediction(track, car, 0.0) for car in cars], 0.0)
    for slot, car in enumerate(cars[1:]):  # the three nearest, in the order they were given
        x, y, _ = _pose(track, car, three.config.dt)
        assert (stages[slot_name("obstacle_x", slot)][0], stages[slot_name("obstacle_y", slot)][0]) == \
            pytest.approx((x, y))
    two_cars = three._opponent_stages(w, [_prediction(track, car, 0.0) for car in CARS[:2]], 0.0)
    for name, value in PARKED_ELLIPSE.items():
        assert np.all(two_cars[slot_name(name, 2)] == value), name
    assert np.any(two_cars["obstacle_active_1"] == 1.0)


# ---------------------------------------------------------------------- solutions
def test_the_ev_passes_three_cars_clear_of_each_ellipse(controller, track, model, vehicle_params):
    driven, planned, lead, outcomes = _pass_cars(controller(3), track, model, vehicle_params, CARS)
    assert np.all(lead > 1.0), "did not pass every car: leads %s m" % lead
    assert np.all(planned >= 1.0 - 1e-3), "a plan enters an ellipse: q %s" % planned
    assert np.all(driven >= 0.98), "the EV came into an ellipse: q %s" % driven
    assert all(outcome in ("converged", "capped") for outcome in outcomes)


def test_with_two_cars_in_three_slots_the_ev_keeps_clear_of_both(controller, track, model, vehicle_params):
    driven, planned, lead, _ = _pass_cars(controller(3), track, model, vehicle_params, CARS[:2], ticks=80)
    assert np.all(lead > 1.0) and np.all(planned >= 1.0 - 1e-3) and np.all(driven >= 0.98), (lead, planned, driven)


def test_one_slot_avoids_only_the_nearest_of_three_cars(controller, track, model, vehicle_params):
    """What the slots are for: the one-slot problem given the same cars plans into an ellipse."""
    _, planned, _, _ = _pass_cars(controller(1), track, model, vehicle_params, CARS)
    assert np.min(planned) < 0.5


def test_parked_slots_do_not_change_the_solution(controller, track, model):
    """Three slots with one car (two parked) against one slot: the same closed loop, to the
    tolerance of HPIPM's interior point on a QP with the parked slots' extra slacks."""
    one, three = controller(1), controller(3)
    states = [_start(track), _start(track)]
    for tick in range(60):
        stamp = tick * CONTROL_DT
        prediction = _prediction(track, CARS[0], stamp)
        results = [one.solve(states[0], prediction, stamp=stamp), three.solve(states[1], [prediction], stamp=stamp)]
        assert results[0].ok and results[1].ok
        np.testing.assert_allclose(results[1].command, results[0].command, atol=1e-4)
        np.testing.assert_allclose(results[1].plan_states, results[0].plan_states, atol=1e-3)
        states = [model.step(state, result.command) for state, result in zip(states, results)]
