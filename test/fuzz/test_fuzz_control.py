"""Fuzzing the MPCC's inputs (ROS-free: what mpcc_node's callbacks and timer run).

MPCCController.solve gets any state (NaN, far off the track, backwards, huge speeds, the wrong size),
any opponent distribution and speed limit, several solves in a row (the warm start carries over): it
never raises, and its command is finite, within the actuator limits, and a fallback whenever the state
is unusable. The car's control loop (session.control_loop.CarControlLoop, the loop mpcc_node runs) gets
any interleaving of own states, opponent predictions and states as the converters let them through,
with a clock that jitters and jumps: every period sends a finite command within the limits."""
import dataclasses
import math

import numpy as np
import pytest
from hypothesis import example, given
from hypothesis import strategies as st

from fuzzing import EXTREMES, Times, cheap_hostile, examples, physical
from kmdkl_racing.control import MPCCConfig, MPCCController
from kmdkl_racing.control.degraded import DegradedConfig
from kmdkl_racing.config_files import load_yaml
from kmdkl_racing.paths import config_path, default_track_path
from kmdkl_racing.session.control_loop import MODES, CarControlLoop
from kmdkl_racing.track import Track
from kmdkl_racing.trajectory import TrajectoryDistribution
from kmdkl_racing.vehicle import VehicleParams
from kmdkl_racing.vehicle_state import CarState

TRACK = Track.from_yaml(default_track_path())
PARAMS = VehicleParams.from_yaml()
HORIZON = 12


@pytest.fixture(scope="module")
def controller():
    return MPCCController(TRACK, PARAMS, MPCCConfig.from_yaml(config_path("mpcc_ego.yaml")))


def within_limits(command) -> bool:
    command = np.asarray(command, dtype=float)
    return (command.shape == (2,) and bool(np.all(np.isfinite(command)))
            and abs(command[0]) <= PARAMS.max_force and abs(command[1]) <= PARAMS.max_steering)


# ---------------------------------------------------------------------- inputs
along = st.integers(0, 999).map(Times(TRACK.length / 1000.0))
bounded = st.sampled_from([v for v in EXTREMES if math.isfinite(v) and abs(v) <= 1e6])


@st.composite
def track_states(draw):
    """States near the track (on it, beyond its edges, turned around), at any speed a state may hold."""
    s = draw(along)
    x, y, psi = TRACK.to_cartesian(s, draw(physical(3.0)), draw(physical(math.pi, 0.01)))
    speed = draw(st.one_of(physical(8.0), physical(30.0), bounded))
    return [float(x), float(y), float(psi), speed, draw(physical(2.0)), draw(st.one_of(physical(5.0), bounded))]


states = st.one_of(track_states(), track_states(), st.lists(cheap_hostile, min_size=6, max_size=6),
                   st.lists(physical(), min_size=0, max_size=9), st.sampled_from([None, "x", [[1.0] * 6]]))


@st.composite
def distributions(draw, finite_only: bool = False):
    """An opponent distribution: a CAV-like rollout from anywhere, or arrays of hostile numbers."""
    n = draw(st.integers(1, 14))
    dt = draw(st.sampled_from([0.05, 0.1, 0.2]))
    if draw(st.booleans()):
        s0, e_lat, speed = draw(along), draw(physical(2.0)), draw(physical(8.0))
        s = TRACK.wrap(s0 + speed * dt * np.arange(1, n + 1))
        x, y, psi = TRACK.to_cartesian(s, np.full(n, e_lat), np.zeros(n))
        frenet = np.column_stack([s, np.full(n, e_lat), np.zeros(n), np.full(n, speed)])
        xy, psi = np.column_stack([x, y]), np.asarray(psi)
    else:
        values = physical() if finite_only else cheap_hostile
        frenet = np.array(draw(st.lists(st.tuples(values, values, values, values), min_size=n, max_size=n)))
        xy = np.array(draw(st.lists(st.tuples(values, values), min_size=n, max_size=n)))
        psi = np.array(draw(st.lists(values, min_size=n, max_size=n)))
        frenet[:, 0] = np.abs(frenet[:, 0]) % TRACK.length if finite_only else frenet[:, 0]
    variance = draw(st.one_of(physical(1.0, 0.001).map(abs), st.just(0.0), bounded.map(abs)))
    xy_cov = np.tile(np.eye(2) * variance, (n, 1, 1))
    return TrajectoryDistribution("fuzz", draw(physical(0.5)), dt, frenet, np.zeros((n, 4, 4)), xy, psi, xy_cov)


#: stamped around 0: the loop's events shift them to their time
any_distribution, finite_distribution = distributions(), distributions(finite_only=True)


# ---------------------------------------------------------------------- the solve
@examples(60, slow=True)
@given(solves=st.lists(st.tuples(states, st.one_of(st.none(), any_distribution),
                                 st.one_of(st.none(), physical(10.0), st.sampled_from([0.0, -1.0, math.nan, 1e300])),
                                 st.integers(0, 40).map(Times(0.025))), min_size=1, max_size=4))
@example(solves=[([0.0, 0.0, 0.0, 1e300, 0.0, 0.0], None, None, 0.0)])  # a speed no car reaches: a fallback
# a lateral speed of -1e300: the solve raised, and the fallback's plan (the command's planned speed) was NaN
@example(solves=[([0.0, 0.0, 0.0, 1000000.0, -1e+300, 0.0], None, None, 0.0)])
def test_a_solve_never_raises_and_commands_within_the_limits(controller, solves):
    controller.reset()
    stamp = 0.0
    for state, opponent, speed_limit, step in solves:
        stamp += step
        result = controller.solve(state, opponent, stamp, speed_limit=speed_limit)
        assert within_limits(result.command), result.command
        assert result.status in ("ok", "fallback") and result.ok == (result.outcome in ("converged", "capped"))
        usable = (state is not None and not isinstance(state, str) and np.size(state) == 6
                  and np.all(np.isfinite(np.asarray(state, dtype=float))))
        if not usable:
            assert not result.ok
        assert math.isfinite(result.plan_states[1, 3]), "the command message's planned speed is not finite"


# ---------------------------------------------------------------------- the control loop
DEGRADED = DegradedConfig.from_dict(load_yaml(config_path("nodes.yaml"), "nodes")["mpcc_node"]["degraded"], "nodes")
clock_steps = st.one_of(st.integers(0, 4).map(Times(0.025)), st.integers(0, 4).map(Times(0.025)), physical(2.0),
                        st.sampled_from([30.0, -30.0]))


#: an own state as the estimator publishes it (finite, within MAX_MAGNITUDE) and its age, or none
own_states = st.one_of(st.none(), st.tuples(track_states(), st.one_of(st.integers(0, 10).map(Times(0.01)),
                                                                         physical(1.0))))


def own_state(drawn, now: float):
    if drawn is None:
        return None
    state, age = drawn
    s, e_lat, e_psi = (float(v) for v in TRACK.to_frenet(state[0], state[1], state[2]))
    return CarState("ego", now - age, np.array(state), s, e_lat, e_psi, 0, np.eye(6) * 1e-4)


@st.composite
def loop_events(draw):
    events, now = [], 50.0
    for _ in range(draw(st.integers(1, 8))):
        now += draw(clock_steps)
        kind = draw(st.sampled_from(["tick", "tick", "prediction", "state"]))
        events.append((kind, now, draw(finite_distribution if kind == "prediction" else own_states)))
    return events


@examples(40, slow=True)
@given(events=loop_events())
def test_every_period_of_the_control_loop_sends_a_finite_command_within_the_limits(controller, events):
    controller.reset()
    loop = CarControlLoop(controller, DEGRADED, 0.05, 0.25, 2.0)
    ticks = 0
    for kind, now, value in events:
        if kind == "prediction":
            refused = loop.add_prediction(dataclasses.replace(value, stamp=now + value.stamp), now)
        elif kind == "state":
            refused = None if value is None else loop.add_state(own_state(value, now), now)
        else:
            step = loop.tick(now, own_state(value, now), lambda _result: now + 0.01)
            ticks += 1
            assert within_limits(step.command), step
            assert step.mode in MODES
            assert (step.safe_stop is None) == (step.mode not in ("safe_stop", "stopped")) or step.mode == "stopped"
            continue
        assert refused is None or isinstance(refused, str)
    assert sum(loop.mode_counts.values()) == ticks
    assert sum(loop.solver_counts.values()) == loop.solves <= ticks
