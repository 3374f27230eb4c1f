"""MPCC behaviour: lapping alone, passing an obstacle, the OV policies, the fallback path.

All controllers share one compiled solver (weights and policies are NLP parameters), so a
clean cache compiles once (~10-30 s), then every test runs in seconds. The closed loops
here step the cars with `VehicleModel` directly: the race loop proper is `kmdkl_racing.sim`.
"""
import dataclasses

import numpy as np
import pytest

from kmdkl_racing.control import MPCCConfig, MPCCController, MPCCResult
from kmdkl_racing.control.controller import _StageGroups, ellipse_semi_axes, opponent_at_stages
from kmdkl_racing.control.problem import nominal_semi_axes
from kmdkl_racing.errors import InputError
from kmdkl_racing.paths import config_path
from kmdkl_racing.trajectory import TrajectoryDistribution
from kmdkl_racing.vehicle import VehicleModel

CONTROL_DT = 0.05  # s, the race loop's 20 Hz
STRAIGHT = (5.45, 7.74)  # s range of the straight after the first left hairpin
HOME_STRAIGHT = -2.0  # s (wrapped) where the 4.3 m straight across the lap line begins


# Only the iteration cap bounds a test's solve, as in the headless race: the YAMLs' 40 ms wall-time
# cap would make the outcome depend on how loaded the machine is (the cars keep it).
LOAD_INDEPENDENT_WALL_TIME = 1.0


def _config(name, backend=None, **solver):
    config = MPCCConfig.from_yaml(config_path(name))
    if backend is not None:
        config = config.with_backend(backend)  # with that back end's own limits
    solver = dict({"max_wall_time": LOAD_INDEPENDENT_WALL_TIME}, **solver)
    return dataclasses.replace(config, solver=dataclasses.replace(config.solver, **solver))


@pytest.fixture(scope="session")
def controllers(track, vehicle_params):
    names = {"ego": "mpcc_ego.yaml", "aggressive": "mpcc_opponent_aggressive.yaml",
             "passive": "mpcc_opponent_passive.yaml", "cooperative": "mpcc_opponent_cooperative.yaml"}
    built = {key: MPCCController(track, vehicle_params, _config(name)) for key, name in names.items()}
    # the Ipopt reference back end (the shipped one is the real-time iteration, sqp)
    built["ego_ipopt"] = MPCCController(track, vehicle_params, _config("mpcc_ego.yaml", backend="ipopt"))
    return built


@pytest.fixture
def controller(controllers):
    def get(key):
        controllers[key].reset()
        return controllers[key]
    return get


def _state_at(track, s, e_lat, speed):
    x, y, psi = track.to_cartesian(s, e_lat, 0.0)
    return np.array([float(x), float(y), float(psi), speed, 0.0, speed * float(track.curvature(s))])


def _straight_line(track, s0, e_lat, speed, stamp, dt=0.1, horizon=12, variance=0.0):
    """A car driving along the centreline at a constant offset: its plan as a distribution."""
    s = track.wrap(s0 + speed * dt * np.arange(1, horizon + 1))
    x, y, psi = track.to_cartesian(s, np.full(horizon, e_lat), np.zeros(horizon))
    frenet = np.column_stack([s, np.full(horizon, e_lat), np.zeros(horizon), np.full(horizon, speed)])
    return TrajectoryDistribution("test", stamp, dt, frenet, np.zeros((horizon, 4, 4)), np.column_stack([x, y]),
                                  psi, np.tile(variance * np.eye(2), (horizon, 1, 1)))


def _drive(controller, model, state, seconds, opponent=None):
    """Closed loop at 20 Hz; returns the states and results."""
    states, results = [state], []
    for tick in range(int(round(seconds / CONTROL_DT))):
        stamp = tick * CONTROL_DT
        result = controller.solve(state, opponent(stamp) if opponent else None, stamp=stamp)
        results.append(result)
        state = model.step(state, result.command)
        states.append(state)
    return np.array(states), results


@pytest.fixture(scope="module")
def model(vehicle_params):
    return VehicleModel(vehicle_params, dt=CONTROL_DT, substeps=2)


# ---------------------------------------------------------------------- the EV alone
@pytest.mark.parametrize("ego_name", ["ego", "ego_ipopt"])
def test_ego_laps_alone_near_its_speed_limit_within_bounds(controller, track, model, ego_name):
    ego = controller(ego_name)
    states, results = _drive(ego, model, _state_at(track, 0.2, 0.0, 1.5), 11.0)
    s, e_lat, _ = track.to_frenet(states[:, 0], states[:, 1], states[:, 2])
    travelled = np.sum(track.gap(s[1:], s[:-1]))
    assert travelled > track.length, "did not complete a lap in 11 s (%.2f m)" % travelled
    speed = states[20:, 3]
    assert np.mean(speed) > 0.9 * ego.config.speed_limit
    assert np.max(speed) < ego.config.speed_limit + 0.05
    assert np.max(np.abs(e_lat)) < track.width / 2.0 - ego.config.track_bounds.margin + 0.02
    assert np.mean([r.ok for r in results]) >= 0.99


def test_speed_limit_is_relaxed_along_a_braking_ramp_when_already_faster(controller, track):
    ego = controller("ego")
    result = ego.solve(_state_at(track, 1.0, 0.0, ego.config.speed_limit + 0.5), stamp=0.0)
    assert result.ok
    speeds = result.plan_states[1:, 3]
    assert np.all(np.diff(speeds[:4]) < 0.0), "does not brake towards the limit"
    assert speeds[-1] < ego.config.speed_limit + 1e-3


def test_ego_starts_from_standstill(controller, track, model):
    """Low speed is where the tyre model is stiffest and blends into the kinematic one."""
    states, results = _drive(controller("ego"), model, _state_at(track, 3.0, 0.5, 0.0), 1.5)
    assert all(r.ok for r in results)
    assert states[20, 3] > 1.5


def test_result_fields_are_consistent(controller, track):
    ego = controller("ego")
    state = _state_at(track, 1.0, 0.1, 1.2)
    result = ego.solve(state, stamp=3.0)
    n = ego.config.horizon
    assert isinstance(result, MPCCResult) and result.status == "ok"
    assert result.plan_states.shape == (n + 1, 6) and result.plan_inputs.shape == (n, 2)
    assert result.plan_frenet.shape == (n + 1, 4)
    np.testing.assert_allclose(result.plan_states[0], state)
    np.testing.assert_allclose(result.command, result.plan_inputs[0])
    assert abs(result.command[1]) <= ego.params.max_steering and abs(result.command[0]) <= ego.params.max_force
    s, e_lat, _ = track.to_frenet(result.plan_states[:, 0], result.plan_states[:, 1], result.plan_states[:, 2])
    np.testing.assert_allclose(result.plan_frenet[:, 1], e_lat, atol=1e-9)
    assert np.all((result.plan_frenet[:, 0] >= 0.0) & (result.plan_frenet[:, 0] < track.length))
    assert result.solve_time > 0.0 and result.iterations > 0 and result.stamp == 3.0


def test_plan_as_distribution(controller, track):
    ego = controller("ego")
    result = ego.solve(_state_at(track, 1.0, 0.0, 1.5), stamp=2.0)
    own = result.as_distribution(track)
    assert own.stamp == 2.0 and own.dt == ego.config.dt and own.horizon == ego.config.horizon
    np.testing.assert_allclose(own.xy_mean, result.plan_states[1:, :2])
    assert not np.any(own.xy_cov) and not np.any(own.frenet_cov)
    later = result.as_distribution(track, stamp=2.05, dt=0.1)
    halfway = 0.5 * (result.plan_frenet[1:-1, :2] + result.plan_frenet[2:, :2])
    np.testing.assert_allclose(later.frenet_mean[:-1, :2], halfway, atol=1e-9)
    x, y, _ = track.to_cartesian(later.frenet_mean[:, 0], later.frenet_mean[:, 1], later.frenet_mean[:, 2])
    np.testing.assert_allclose(later.xy_mean, np.column_stack([x, y]))


# ---------------------------------------------------------------------- obstacles
@pytest.mark.parametrize("ego_name", ["ego", "ego_ipopt"])
@pytest.mark.parametrize("obstacle_e_lat", [0.35, -0.35])
def test_ego_passes_a_parked_car_on_the_open_side(controller, track, model, vehicle_params, obstacle_e_lat,
                                                  ego_name):
    ego = controller(ego_name)
    obstacle_s = STRAIGHT[0] + 1.6
    parked = _state_at(track, obstacle_s, obstacle_e_lat, 0.0)

    def opponent(stamp):
        return _straight_line(track, obstacle_s, obstacle_e_lat, 0.0, stamp, variance=0.05 ** 2)

    start = _state_at(track, STRAIGHT[0] - 0.3, 0.0, 1.5)
    states, results = _drive(ego, model, start, 2.5, opponent)
    s, e_lat, _ = track.to_frenet(states[:, 0], states[:, 1], states[:, 2])
    beside = np.abs(track.gap(s, obstacle_s)) < 0.15
    assert beside.any(), "never drew level with the parked car"
    assert track.gap(s[-1], obstacle_s) > 0.5, "did not get past the parked car"
    open_side = -np.sign(obstacle_e_lat)
    assert np.all(open_side * (e_lat[beside] - obstacle_e_lat) > vehicle_params.width), "passed on the blocked side"
    a, b = ellipse_semi_axes(vehicle_params, ego.config.obstacle, ego.problem.disk_radius, 0.0, 0.0)
    centres = states[:, :2, None] + ego.problem.disk_offsets * np.stack([np.cos(states[:, 2]),
                                                                        np.sin(states[:, 2])], axis=1)[:, :, None]
    dx, dy = centres[:, 0] - parked[0], centres[:, 1] - parked[1]
    along = np.cos(parked[2]) * dx + np.sin(parked[2]) * dy
    across = -np.sin(parked[2]) * dx + np.cos(parked[2]) * dy
    assert np.min((along / a) ** 2 + (across / b) ** 2) > 0.9, "a disk entered the nominal ellipse"
    assert np.mean([r.ok for r in results]) >= 0.95


def test_the_hard_track_line_holds_where_the_ellipse_leaves_room_only_beyond_it(track, vehicle_params, model):
    """An uncertain parked car whose ellipse leaves a gap only beyond the hard line: with the
    track slack made cheap, soft bounds let the plan leave the track width to pass; the hard line
    keeps every planned and driven stage inside it (the EV stays behind instead)."""
    config = _config("mpcc_ego.yaml")
    cheap = dataclasses.replace(config.track_bounds, slack_linear=1.0, slack_quadratic=1.0)
    line = track.width / 2.0 - config.track_bounds.hard_margin
    obstacle_s = STRAIGHT[0] + 1.6

    def opponent(stamp):
        return _straight_line(track, obstacle_s, 0.0, 0.0, stamp, variance=0.3 ** 2)

    reach = {}
    for name, bounds in (("soft", dataclasses.replace(cheap, hard_margin=None)), ("hard", cheap)):
        controller = MPCCController(track, vehicle_params, dataclasses.replace(config, track_bounds=bounds))
        states, results = _drive(controller, model, _state_at(track, STRAIGHT[0] - 0.3, 0.3, 1.5), 2.5, opponent)
        assert np.mean([r.ok for r in results]) >= 0.95, name
        driven = np.abs(track.to_frenet(states[:, 0], states[:, 1], states[:, 2])[1])
        reach[name] = (max(np.max(np.abs(r.plan_frenet[1:, 1])) for r in results if r.ok), np.max(driven))
    assert reach["soft"][0] > line + 0.05, "the scenario does not push a soft plan beyond the line"
    assert reach["hard"][0] <= line + 0.005 and reach["hard"][1] <= line + 0.01, reach["hard"]


def test_a_car_already_beyond_the_hard_line_is_given_a_way_back(controller, track):
    ego = controller("ego")
    line = track.width / 2.0 - ego.config.track_bounds.hard_margin
    result = ego.solve(_state_at(track, STRAIGHT[0] + 0.3, line + 0.04, 1.5), stamp=0.0)
    assert result.ok, result.message
    e_lat = result.plan_frenet[:, 1]
    # back inside the line without lingering beyond it (a plan of the real-time iteration is one
    # SQP step from converged: it may settle a little once inside, as this one does)
    back = int(np.argmax(e_lat < line))
    assert back > 0 and np.all(e_lat[back:] < line), np.round(e_lat, 3)
    assert np.all(np.diff(e_lat[2:back + 1]) < 0.0), np.round(e_lat, 3)


def test_semi_axes_add_standard_deviations_not_variances(vehicle_params):
    config = _config("mpcc_ego.yaml").obstacle
    a0, b0 = ellipse_semi_axes(vehicle_params, config, 0.1, 0.0, 0.0)
    a, b = ellipse_semi_axes(vehicle_params, config, 0.1, 0.2 ** 2, 0.1 ** 2)
    assert a - a0 == pytest.approx(config.k_sigma * 0.2) and b - b0 == pytest.approx(config.k_sigma * 0.1)
    assert a0 == pytest.approx(nominal_semi_axes(vehicle_params)[0] + config.extra_margin + 0.1)


def test_opponent_variances_are_rotated_into_its_heading_frame(track):
    s0 = STRAIGHT[0] + 0.5
    heading = float(track.centreline(s0)[2])
    rotation = np.array([[np.cos(heading), -np.sin(heading)], [np.sin(heading), np.cos(heading)]])
    body = np.diag([0.3 ** 2, 0.1 ** 2])
    distribution = _straight_line(track, s0, 0.0, 1.0, 0.0)
    distribution.xy_cov = np.tile(rotation @ body @ rotation.T, (12, 1, 1))
    stages = opponent_at_stages(track, distribution, 0.0, 0.1, 12)
    np.testing.assert_allclose(stages["var_along"], 0.3 ** 2, rtol=1e-6)
    np.testing.assert_allclose(stages["var_across"], 0.1 ** 2, rtol=1e-6)


def test_opponent_is_re_timed_to_the_controller_clock(track):
    distribution = _straight_line(track, STRAIGHT[0], 0.2, 1.0, stamp=10.0)
    stages = opponent_at_stages(track, distribution, 10.05, 0.1, 12)
    expected = track.wrap(STRAIGHT[0] + 1.0 * (0.05 + 0.1 * np.arange(1, 13)))
    np.testing.assert_allclose(stages["s"], expected, atol=1e-9)
    np.testing.assert_allclose(stages["e_lat"], 0.2)


# ---------------------------------------------------------------------- OV policies
def _ov_plan(controller, track, ev_e_lat, gap, with_ev=True):
    """The OV's plan on the home straight (no bend within its horizon, so its own line is
    the centre) with the EV `gap` m behind at lateral offset ev_e_lat."""
    ov_s = float(track.wrap(HOME_STRAIGHT + 0.2))
    ev = _straight_line(track, ov_s - gap, ev_e_lat, 1.8, stamp=0.0) if with_ev else None
    result = controller.solve(_state_at(track, ov_s, 0.0, 1.5), ev, stamp=0.0)
    assert result.ok, result.message
    return result.plan_frenet[:, 1]


def test_passive_ov_ignores_the_ev(controller, track):
    passive = controller("passive")
    alone = _ov_plan(passive, track, 0.4, 0.8, with_ev=False)
    passive.reset()
    np.testing.assert_allclose(_ov_plan(passive, track, 0.4, 0.8), alone, atol=1e-6)


@pytest.mark.parametrize("side", [1.0, -1.0])
def test_aggressive_ov_moves_toward_the_ev_close_behind(controller, track, side):
    aggressive = controller("aggressive")
    alone = _ov_plan(aggressive, track, 0.45 * side, 1.0, with_ev=False)
    aggressive.reset()
    blocking = _ov_plan(aggressive, track, 0.45 * side, 1.0)
    assert side * (blocking[-1] - alone[-1]) > 0.15
    assert np.all(side * (blocking[4:] - alone[4:]) > 0.0)


@pytest.mark.parametrize("side", [1.0, -1.0])
def test_cooperative_ov_moves_away_from_the_ev(controller, track, side):
    cooperative = controller("cooperative")
    alone = _ov_plan(cooperative, track, 0.3 * side, 1.0, with_ev=False)
    cooperative.reset()
    yielding = _ov_plan(cooperative, track, 0.3 * side, 1.0)
    assert side * (yielding[-1] - alone[-1]) < -0.15


def test_aggressive_ov_does_not_block_an_ev_out_of_range(controller, track):
    aggressive = controller("aggressive")
    far_behind = aggressive.config.blocking.range + aggressive.config.obstacle.activation_distance
    alone = _ov_plan(aggressive, track, 0.45, far_behind, with_ev=False)
    aggressive.reset()
    np.testing.assert_allclose(_ov_plan(aggressive, track, 0.45, far_behind), alone, atol=1e-3)


# ---------------------------------------------------------------------- failures
def test_forced_failure_without_a_plan_gives_a_safe_rollout(track, vehicle_params):
    failing = MPCCController(track, vehicle_params, _config("mpcc_ego.yaml", force_failure=True))
    result = failing.solve(_state_at(track, 1.0, 0.2, 1.2), stamp=0.0)
    assert result.status == "fallback" and "forced failure" in result.message
    assert result.command[0] <= failing.config.fallback.max_force
    assert abs(result.command[1]) <= vehicle_params.max_steering
    assert result.plan_states.shape == (failing.config.horizon + 1, 6)
    assert np.all(np.isfinite(result.plan_states))


def test_forced_failure_shifts_the_previous_plan(controllers, track):
    ego = controllers["ego"]
    ego.reset()
    first = ego.solve(_state_at(track, 1.0, 0.0, 1.6), stamp=0.0)
    assert first.ok
    normal = ego.config
    try:
        ego.config = dataclasses.replace(normal, solver=dataclasses.replace(normal.solver, force_failure=True))
        second = ego.solve(first.plan_states[1], stamp=normal.dt)
    finally:
        ego.config = normal
    assert second.status == "fallback"
    np.testing.assert_allclose(second.plan_states[1:-1], first.plan_states[2:], atol=1e-9)
    beyond = ego.problem.model.step(first.plan_states[-1], first.plan_inputs[-1])
    np.testing.assert_allclose(second.plan_states[-1], beyond, atol=1e-9)
    assert second.command[1] == pytest.approx(first.plan_inputs[1, 1])
    assert second.command[0] == pytest.approx(min(first.plan_inputs[1, 0], normal.fallback.max_force))
    third = ego.solve(second.plan_states[1], stamp=2 * normal.dt)
    assert third.ok, "the controller does not recover after a failure: %s" % third.message


def test_numbers_can_change_at_run_time_but_not_the_structure(controllers, track):
    ego = controllers["ego"]
    normal = ego.config
    state = _state_at(track, 1.0, 0.0, 1.0)
    try:
        ego.config = dataclasses.replace(normal, speed_limit=1.2)
        ego.reset()
        slow = ego.solve(state, stamp=0.0)
        assert slow.ok and np.max(slow.plan_states[1:, 3]) < 1.2 + 1e-3
        with pytest.raises(InputError, match="new MPCCController"):
            ego.config = dataclasses.replace(normal, horizon=10)
        with pytest.raises(InputError, match="new MPCCController"):
            ego.config = dataclasses.replace(normal, solver=dataclasses.replace(normal.solver, max_iter=5))
    finally:
        ego.config = normal
        ego.reset()


def test_a_car_moved_far_from_its_plan_starts_cold(controller, track):
    ego = controller("ego")
    assert ego.solve(_state_at(track, 1.0, 0.0, 1.5), stamp=0.0).ok
    moved = ego.solve(_state_at(track, 10.0, 0.3, 1.0), stamp=0.05)
    assert moved.ok
    assert abs(track.gap(moved.plan_frenet[0, 0], 10.0)) < 1e-6
    lead = track.gap(track.wrap(moved.plan_progress), moved.plan_frenet[:, 0])
    assert np.max(np.abs(lead)) < 0.3, "the progress variable does not follow the car: %s" % lead


@pytest.mark.parametrize("state", [np.full(6, np.nan), np.zeros(4), "not a state"])
def test_bad_state_takes_the_fallback_without_raising(controller, state):
    result = controller("ego").solve(state, stamp=0.0)
    assert result.status == "fallback"
    assert np.all(np.isfinite(result.command))


def test_non_finite_opponent_takes_the_fallback(controller, track):
    ego = controller("ego")
    broken = _straight_line(track, 2.0, 0.0, 1.0, stamp=0.0)
    broken.xy_mean[3, 0] = np.nan
    result = ego.solve(_state_at(track, 1.0, 0.0, 1.5), broken, stamp=0.0)
    assert result.status == "fallback" and "not finite" in result.message


def test_stage_shift_interpolates_and_holds_the_end():
    rows = np.arange(4.0)[:, None] * np.array([[1.0, 10.0]])
    groups = _StageGroups(np.arange(rows.size).reshape(rows.shape))  # 4 stages x 2 slots, all present

    def shift(by):
        return groups.shift(rows.ravel(), by).reshape(rows.shape)

    np.testing.assert_allclose(shift(0.0), rows)
    np.testing.assert_allclose(shift(0.5)[:, 0], [0.5, 1.5, 2.5, 3.0])
    np.testing.assert_allclose(shift(1.0)[:, 1], [10.0, 20.0, 30.0, 30.0])


def test_a_failing_fallback_still_gives_a_coasting_command(controller, track, monkeypatch):
    ego = controller("ego")

    def broken(*args, **kwargs):
        raise RuntimeError("guess exploded")

    monkeypatch.setattr(ego, "_initial_guess", broken)
    result = ego.solve(_state_at(track, 1.0, 0.0, 1.5), stamp=0.0)
    assert result.status == "fallback" and "fallback failed" in result.message
    assert np.array_equal(result.command, np.zeros(2))
    assert result.plan_states.shape == (ego.config.horizon + 1, 6) and np.all(np.isfinite(result.plan_frenet))


def test_a_heading_wrapped_by_the_estimator_does_not_upset_the_warm_start(controller, track):
    """On the straight heading -x the estimated heading flips between +pi and -pi."""
    ego = controller("ego")
    ego.reset()
    state = _state_at(track, 6.0, 0.0, 1.5)
    first = ego.solve(state, stamp=0.0)
    assert first.ok
    flipped = first.plan_states[1].copy()
    flipped[2] -= 2.0 * np.pi
    second = ego.solve(flipped, stamp=0.1)
    assert second.ok, second.message
    assert second.iterations <= 20
    assert abs(second.plan_states[0, 2] - first.plan_states[1, 2]) < 1e-9  # continuous with the last plan
