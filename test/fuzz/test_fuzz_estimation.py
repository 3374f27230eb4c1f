"""Fuzzing the estimator's inputs and the state exchange's checks (ROS-free: what estimator_node's and
state_exchange's callbacks and timers run).

The estimator gets any stream of pose, IMU and wheel readings: stamps that jitter, go back, jump ahead
or are NaN; values near the track, huge or non-finite; while the node's timer updates, predicts,
tracks the progress and asks for the health. No input may raise, and what is published is finite.
The exchange monitor gets any states at any arrival times, clock jumps included: every state is
accepted or rejected for one of its reasons, the counts add up, an accepted state is finite, fresh
and no impossible jump from the last one, and the status can always be reported. The allow-lists every
checked input runs before its callback (ros.input_guard.InputGuard) get any publishers at any rate."""
import math

import numpy as np
from hypothesis import example, given
from hypothesis import strategies as st

from fuzzing import EXTREMES, Times, cheap_hostile, examples, physical
from kmdkl_racing.estimation import EstimatorConfig, StateEstimator
from kmdkl_racing.estimation.exchange import LATENCY_WINDOW, REASONS, ExchangeConfig, ExchangeMonitor
from kmdkl_racing.measurements import ImuMeasurement, PoseMeasurement, WheelSpeedMeasurement
from kmdkl_racing.paths import default_track_path
from kmdkl_racing.track import Track
from kmdkl_racing.vehicle_state import CarState, ProgressTracker

CONFIG = EstimatorConfig.from_yaml()
TRACK = Track.from_yaml(default_track_path())

# ---------------------------------------------------------------------- streams of events
#: how the clock moves from one event to the next: mostly forward by sensor periods, sometimes
#: backwards, a jump, or a stamp that is not a number at all
forward = st.integers(0, 60).map(Times(0.0005))
steps = st.one_of(forward, forward, physical(0.05, 0.001), physical(5.0, 0.01),
                  st.sampled_from([1e6, -1e6, math.nan, math.inf]))
value = cheap_hostile
offset = st.one_of(physical(2.0), st.sampled_from(EXTREMES))          # a stamp that is off
jitter = st.one_of(physical(0.2), physical(0.2), value)                # the other car's motion
latency = st.one_of(st.integers(0, 100).map(Times(0.001)), physical(1.0), st.sampled_from(EXTREMES))


@st.composite
def estimator_events(draw):
    """(kind, stamp offset, values): a reading of one sensor, or a tick of the node's timer at the clock."""
    events, clock = [], 1000.0
    for _ in range(draw(st.integers(1, 30))):
        step = draw(steps)
        if math.isfinite(clock + step):
            clock += step
        kind = draw(st.sampled_from(["pose", "pose", "imu", "imu", "wheel", "tick", "tick"]))
        stamp = clock if draw(st.integers(0, 6)) else clock + draw(offset)
        count = {"pose": 3, "imu": 3, "wheel": 1, "tick": 0}[kind]
        events.append((kind, stamp, clock, tuple(draw(value) for _ in range(count)) + (0.0,) * (3 - count)))
    return events


def reading(kind, stamp, values):
    if kind == "pose":
        return PoseMeasurement(stamp, values[0], values[1], values[2])
    if kind == "imu":
        return ImuMeasurement(stamp, values[0], values[1], values[2])
    return WheelSpeedMeasurement(stamp, values[0])


def published_finite(estimate) -> bool:
    return (math.isfinite(estimate.stamp) and np.all(np.isfinite(estimate.state))
            and np.all(np.isfinite(estimate.covariance)) and -math.pi <= estimate.state[2] < math.pi)


# huge finite readings (a heading, a yaw rate of 9e307) made update() raise "math domain error" (cos(inf))
ORIGIN = (0.0, 0.0, 0.0)


@examples(60, slow=True)
@given(events=estimator_events())
@example(events=[("pose", 999.0, 1000.0, (0.0, 0.0, 8.98846567431158e+307))] + [("pose", 1000.0, 1000.0, ORIGIN)] * 5
         + [("tick", 1001000.0, 1001000.0, ORIGIN)])
@example(events=[("pose", 1000.0, 1000.0, ORIGIN), ("pose", 1000.0, 1000.0, ORIGIN),
                 ("imu", 1000.0, 1000.0, (0.0, 0.0, 8.98846567431158e+307)), ("pose", 1000.015625, 1000.015625, ORIGIN),
                 ("tick", 1001000.015625, 1001000.015625, ORIGIN)])
def test_the_estimator_takes_any_readings_and_publishes_only_finite_states(events):
    """estimator_node's callbacks (add) and timer (update, predict, the progress, the health) on any
    stream: nothing raises, and every state it would publish is finite."""
    estimator = StateEstimator(CONFIG)
    progress = ProgressTracker(TRACK)
    for kind, stamp, clock, values in events:
        if kind != "tick":
            assert estimator.add(reading(kind, stamp, values)) in (True, False)
            continue
        estimator.update(clock)
        estimate = estimator.predict(clock)
        if estimate is not None:
            assert published_finite(estimate), estimate
            s, e_lat, e_psi, lap = progress.update(*estimate.state[:3])
            assert all(math.isfinite(v) for v in (s, e_lat, e_psi)) and 0.0 <= s < TRACK.length and lap >= 0
        health = estimator.health(clock)
        assert health.initialised == (estimator.latest() is not None)
    for sensor in estimator.sensors:
        estimator.note_invalid(sensor)
    health = estimator.health(events[-1][2])
    assert sum(s.invalid for s in health.sensors.values()) >= len(estimator.sensors)


# ---------------------------------------------------------------------- the state exchange's checks
EXCHANGE = ExchangeConfig(max_age=0.3, max_future=0.05, stale_after=0.5, max_speed=8.0, jump_margin=0.5)


@st.composite
def exchange_events(draw):
    """(arrival, state or None for an unreadable message) of the other car, arriving on this car's clock."""
    events, clock, x, y = [], 500.0, 0.0, 0.0
    for _ in range(draw(st.integers(1, 30))):
        step = draw(steps)
        if math.isfinite(clock + step):
            clock += step
        if draw(st.integers(0, 9)) == 0:
            events.append((clock, None))
            continue
        x += draw(jitter)
        y += draw(jitter)
        delay = draw(latency)
        state = np.array([x, y, draw(value), 1.0, 0.0, 0.0])
        covariance = np.eye(6) if draw(st.integers(0, 9)) else np.full((6, 6), draw(value))
        events.append((clock, CarState("opp", clock - delay, state, draw(value), 0.0, 0.0, 0, covariance)))
    return events


@examples(60)
@given(events=exchange_events())
def test_the_exchange_accepts_only_fresh_finite_plausible_states_and_counts_every_one(events):
    monitor = ExchangeMonitor(EXCHANGE)
    last = None  # (arrival, state) of the last acceptance
    for now, state in events:
        if state is None:
            monitor.note_invalid(now)
            continue
        restarted = monitor.clock_restarts
        stale = monitor.stale(now)
        reason = monitor.check(state, now)
        if monitor.clock_restarts > restarted:
            last = None
        assert reason is None or reason in REASONS
        if reason is None:
            assert state.is_finite()
            assert -EXCHANGE.max_future <= now - state.stamp <= EXCHANGE.max_age
            if last is not None and not stale:
                elapsed = max(state.stamp - last[1].stamp, 0.0)
                moved = math.hypot(*(state.state[:2] - last[1].state[:2]))
                assert moved <= EXCHANGE.max_speed * elapsed + EXCHANGE.jump_margin
            last = (now, state)
        status = monitor.status(now)
        assert status.received == status.accepted + sum(status.rejected.values())
        assert set(status.rejected) == set(REASONS)
        assert sum(status.recent_rejected.values()) <= min(sum(status.rejected.values()), LATENCY_WINDOW)
        assert status.stale == (last is None or now - last[0] > EXCHANGE.stale_after)
        assert 0.0 <= status.rate <= LATENCY_WINDOW
        assert math.isnan(status.latency_mean) == (last is None)
        assert last is None or -EXCHANGE.max_future <= status.latency_max <= EXCHANGE.max_age


# ---------------------------------------------------------------------- the allow-lists (ros.input_guard)
publishers = st.sampled_from(["/ego/estimator", "/ego/state_exchange", "/intruder", "/play_1699999999", "", "/x" * 40,
                              "/ego/mpcc", "/opp/mpcc"])
guard_times = st.one_of(st.integers(0, 50).map(Times(0.001)), st.integers(0, 50).map(Times(0.001)), physical(3.0),
                        st.sampled_from([1e6, -1e6]))


@examples(60)
@given(events=st.lists(st.tuples(st.sampled_from(["state", "opponent_state", "plan"]), publishers, guard_times),
                       min_size=1, max_size=60))
def test_the_input_guard_admits_only_allowed_publishers_and_counts_every_drop(events):
    """What every checked input of the nodes runs for each message (node_kit.CheckedInputs): any
    publishers, bursts and a clock that jumps. A message is admitted or dropped as an intruder or over
    the rate, and counted; the diagnostics' report can always be made."""
    from kmdkl_racing.ros.input_guard import ANY, InputGuard, InputRule

    rules = {"state": InputRule(("/ego/estimator",), 250.0), "opponent_state": InputRule(("/ego/state_exchange",), 2.0),
             "plan": InputRule((ANY,), 50.0)}
    guard = InputGuard(rules, {key: "/ego/" + key for key in rules})
    now, admitted, dropped = 100.0, 0, 0
    for key, publisher, step in events:
        now += step
        drop = guard.admit(key, publisher, now)
        if drop is None:
            admitted += 1
            assert rules[key].allows(publisher)
        else:
            dropped += 1
            assert drop.reason in ("intruder", "rate") and drop.input == key
            assert (drop.reason == "intruder") == (not rules[key].allows(publisher))
        report = guard.report(now)
        assert report.level in (0, 1, 2) and report.message
    assert sum(guard.accepted.values()) == admitted
    assert sum(guard.dropped("intruder").values()) + sum(guard.dropped("rate").values()) == dropped
