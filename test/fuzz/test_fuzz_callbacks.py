"""No exception escapes a node's callback: the work each subscriber callback of scripts/ does outside a
guard, run ROS-free on any message (random field values, NaN, infinities, huge numbers, disagreeing
array lengths, any frames and stamps), and what the node publishes from it afterwards.

- state_exchange.on_state: car_state_from_msg, the ExchangeMonitor's check, its status;
- estimator_node's sensor callbacks and timer: the frame check or the sensor's from_msg, the estimator's
  add, then update, predict, the progress, and the state, odometry and tf messages of the estimate;
- mpcc_node.on_opponent / on_opponent_state / on_state and its timer: the converters, the control
  loop's inputs, a period, and the command and plan messages it publishes;
- ackermann_adapter.on_command and its cycle: the DriveGuard and the drive it fills;
- lap_timer.on_state: the LapTimer;
- race_monitor.on_truth / on_plan / on_prediction / on_collision / on_diagnostics: the RaceMonitor.
(predictor_node's callbacks only convert: test_fuzz_conversions; its timer: test_fuzz_prediction.)"""
import math
from types import SimpleNamespace

import numpy as np
import pytest
from hypothesis import HealthCheck, example, given
from hypothesis import strategies as st

from fuzzing import EXTREMES, Times, cheap_hostile, examples, physical

pytest.importorskip("genpy", reason="the messages need the ROS set-up of `make test`")
import genpy  # noqa: E402
from ackermann_msgs.msg import AckermannDrive  # noqa: E402

from kmdkl_racing.control import MPCCConfig, MPCCController  # noqa: E402
from kmdkl_racing.control.degraded import DegradedConfig  # noqa: E402
from kmdkl_racing.config_files import load_yaml  # noqa: E402
from kmdkl_racing.estimation import EstimatorConfig, StateEstimator  # noqa: E402
from kmdkl_racing.estimation.exchange import REASONS, ExchangeConfig, ExchangeMonitor  # noqa: E402
from kmdkl_racing.laps import LapTimer  # noqa: E402
from kmdkl_racing.msg import TrajectoryPrediction, VehicleCommand, VehicleState  # noqa: E402
from kmdkl_racing.paths import config_path, default_track_path  # noqa: E402
from kmdkl_racing.ros.ackermann import DriveGuard, drive_target  # noqa: E402
from kmdkl_racing.ros.conversions import (InvalidMessage, car_state_from_msg, car_state_to_msg,  # noqa: E402
                                          command_to_msg, mpcc_command_msg, odometry_from_estimate,
                                          planar_transform, prediction_from_msg, prediction_to_msg)
from kmdkl_racing.ros.diagnostics import loop_counts  # noqa: E402
from kmdkl_racing.ros.frames import SensorFrames  # noqa: E402
from kmdkl_racing.ros.sensors import imu, pose, wheel  # noqa: E402
from kmdkl_racing.session.control_loop import CarControlLoop  # noqa: E402
from kmdkl_racing.sim.monitor import RaceMonitor, plan_positions  # noqa: E402
from kmdkl_racing.track import Track  # noqa: E402
from kmdkl_racing.vehicle import VehicleParams  # noqa: E402
from kmdkl_racing.vehicle_state import EV, OV, CarState, ProgressTracker  # noqa: E402

TRACK = Track.from_yaml(default_track_path())
PARAMS = VehicleParams.from_yaml()
NODES = load_yaml(config_path("nodes.yaml"), "nodes")
FAST = [HealthCheck.too_slow]

# ---------------------------------------------------------------------- messages
value = cheap_hostile
stamp_offset = st.one_of(st.integers(0, 10).map(Times(0.01)), physical(1.0), st.sampled_from(EXTREMES))


def ros_time(seconds: float) -> genpy.Time:
    """A message stamp near `seconds` (what is on the wire: uint32 seconds), clipped into its range."""
    if not math.isfinite(seconds):
        seconds = 0.0
    return genpy.Time.from_sec(min(max(seconds, 0.0), 4e9))


def lengths(n):
    """n for most fields, another length for some (a truncated or padded array)."""
    return st.one_of(st.just(n), st.just(n), st.just(n), st.integers(0, n + 2))


@st.composite
def vehicle_states(draw, now: float = 100.0):
    s = draw(st.integers(0, 99).map(Times(TRACK.length / 100.0)))
    x, y, psi = TRACK.to_cartesian(s, draw(physical(1.0)), 0.0)
    message = VehicleState(car_id="opp", x=float(x), y=float(y), psi=float(psi), v_lon=draw(physical(8.0)),
                           s=float(s), lap=draw(st.integers(0, 5)), covariance=[0.0] * 36)
    message.header.stamp = ros_time(now - draw(stamp_offset))
    for name in draw(st.lists(st.sampled_from(["x", "y", "psi", "v_lon", "w_z", "s", "e_lat"]), max_size=2)):
        setattr(message, name, draw(value))
    if draw(st.integers(0, 9)) == 0:
        message.covariance = [draw(value)] * draw(lengths(36))
    return message


@st.composite
def prediction_messages(draw, now: float = 100.0):
    n = draw(st.integers(1, 13))
    s0, speed = draw(st.integers(0, 99).map(Times(TRACK.length / 100.0))), draw(physical(8.0))
    s = TRACK.wrap(s0 + speed * 0.1 * np.arange(1, n + 1))
    x, y, psi = TRACK.to_cartesian(s, np.zeros(n), np.zeros(n))
    message = TrajectoryPrediction(predictor="fuzz", dt=draw(st.sampled_from([0.1, 0.1, 0.05, 0.0, -0.1, math.nan])),
                                   s=list(s), e_lat=[0.0] * n, e_psi=[0.0] * n, v_lon=[speed] * n, x=list(x), y=list(y),
                                   psi=list(psi), xy_covariance=[0.01, 0.0, 0.0, 0.01] * n, s_variance=[0.01] * n,
                                   e_lat_variance=[0.01] * n, ood_score=-1.0)
    message.header.stamp = ros_time(now - draw(stamp_offset))
    for name in draw(st.lists(st.sampled_from(["x", "y", "psi", "s", "xy_covariance", "covariance_scale"]),
                              max_size=2)):
        setattr(message, name, [draw(value)] * draw(lengths(4 * n if name == "xy_covariance" else n)))
    return message


# ---------------------------------------------------------------------- state_exchange
EXCHANGE = ExchangeConfig.from_dict({name: NODES["state_exchange"][name] for name in
                                     ("max_age", "max_future", "stale_after", "max_speed", "jump_margin")}, "nodes")


@examples(60)
@given(messages=st.lists(st.tuples(vehicle_states(), physical(0.5)), min_size=1, max_size=12))
def test_state_exchange_on_state_takes_any_message(messages):
    monitor = ExchangeMonitor(EXCHANGE)
    now = 100.0
    for message, step in messages:
        now += abs(step)
        try:  # StateExchangeNode.on_state
            reason = monitor.check(car_state_from_msg(message), now)
        except InvalidMessage:
            monitor.note_invalid(now)
            reason = "invalid"
        assert reason is None or reason in REASONS
        monitor.status(now)


# ---------------------------------------------------------------------- estimator_node
@st.composite
def sensor_messages(draw, now: float):
    kind = draw(st.sampled_from(["pose", "imu", "wheel"]))
    if kind == "pose":
        message = pose.to_msg(pose.PoseMeasurement(0.0, draw(physical(5.0)), draw(physical(5.0)), draw(physical(3.0))),
                              "ego", "map", None)
        message.header.frame_id = draw(st.sampled_from(["map", "map", "odom", ""]))
        if draw(st.booleans()):
            message.pose.position.x = draw(value)
        if draw(st.integers(0, 5)) == 0:
            message.pose.orientation.w = draw(value)
    elif kind == "imu":
        message = imu.to_msg(imu.ImuMeasurement(0.0, draw(physical(5.0)), draw(physical(5.0)), draw(physical(3.0))),
                             "ego", "map", SimpleNamespace(accel_sigma=0.1, gyro_sigma=0.01))
        message.header.frame_id = draw(st.sampled_from(["ego/base_link", "ego/imu_link", "ego/imu_link", "x"]))
        if draw(st.booleans()):
            message.angular_velocity.z = draw(value)
    else:
        message = wheel.to_msg(wheel.WheelSpeedMeasurement(0.0, draw(physical(8.0))), "ego", "map",
                               SimpleNamespace(sigma=0.03))
        if draw(st.booleans()):
            message.twist.twist.linear.x = draw(value)
    message.header.stamp = ros_time(now - draw(stamp_offset))
    return kind, message


@st.composite
def estimator_streams(draw):
    events, now = [], 100.0
    for _ in range(draw(st.integers(1, 25))):
        now += draw(st.one_of(st.integers(0, 4).map(Times(0.005)), physical(1.0)))
        events.append((now, draw(st.one_of(st.none(), sensor_messages(now)))))  # None: a timer tick
    return events


def imu_mount(target, source):
    if source == "ego/imu_link":
        return (0.05, 0.0, 0.03), (0.0, 0.0, 0.0, 1.0)
    if source == "odom":
        return (0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0)
    raise LookupError("no transform from %s" % source)


@examples(40, slow=True)
@given(events=estimator_streams())
def test_estimator_node_callbacks_and_timer_take_any_message(events):
    estimator = StateEstimator(EstimatorConfig.from_yaml())
    progress = ProgressTracker(TRACK)
    frames = SensorFrames("ego/base_link", "map", imu_mount)
    convert = {"imu": frames.imu, "pose": frames.pose, "wheel": wheel.from_msg}
    for now, event in events:
        if event is not None:  # EstimatorNode.reading's callback
            kind, message = event
            try:
                estimator.add(convert[kind](message))
            except InvalidMessage:
                estimator.note_invalid(kind)
            continue
        estimator.update(now)  # EstimatorNode.tick (it resets the estimator on an exception here; none comes)
        estimate = estimator.predict(now)
        if estimate is not None:
            s, e_lat, e_psi, lap = progress.update(*estimate.state[:3])
            state = CarState("ego", estimate.stamp, estimate.state, s, e_lat, e_psi, lap, estimate.covariance)
            assert car_state_from_msg(car_state_to_msg(state, "map")).is_finite()
            odometry_from_estimate(estimate, "map", "ego/base_link")
            planar_transform(estimate.stamp, "ego/odom", "ego/base_link", *estimate.state[:3])


# ---------------------------------------------------------------------- mpcc_node
@pytest.fixture(scope="module")
def loop():
    controller = MPCCController(TRACK, PARAMS, MPCCConfig.from_yaml(config_path("mpcc_ego.yaml")))
    degraded = DegradedConfig.from_dict(NODES["mpcc_node"]["degraded"], "nodes")
    return CarControlLoop(controller, degraded, 1.0 / NODES["mpcc_node"]["rate"], NODES["mpcc_node"]["state_timeout"],
                          NODES["mpcc_node"]["safe_stop_force"])


@st.composite
def mpcc_events(draw):
    events, now = [], 100.0
    for _ in range(draw(st.integers(1, 8))):
        now += draw(st.one_of(st.integers(1, 4).map(Times(0.025)), physical(1.0)))
        kind = draw(st.sampled_from(["state", "opponent", "opponent state", "tick", "tick"]))
        message = (draw(prediction_messages(now)) if kind == "opponent"
                   else draw(vehicle_states(now)) if kind != "tick" else None)
        events.append((now, kind, message))
    return events


@examples(30, slow=True, suppress_health_check=FAST)
@given(events=mpcc_events())
def test_mpcc_node_callbacks_and_timer_take_any_message(loop, events):
    loop.restart()
    own = None
    for now, kind, message in events:
        try:
            if kind == "state":  # MPCCNode.on_state
                own = car_state_from_msg(message)
            elif kind == "opponent":  # MPCCNode.on_opponent
                refused = loop.add_prediction(prediction_from_msg(message), now)
                assert refused is None or isinstance(refused, str)
            elif kind == "opponent state":  # MPCCNode.on_opponent_state
                refused = loop.add_state(car_state_from_msg(message), now)
                assert refused is None or isinstance(refused, str)
        except InvalidMessage:
            continue
        if kind != "tick":
            continue
        step = loop.tick(now, own, lambda _result: now + 0.005)  # MPCCNode.solve_and_publish
        command = (command_to_msg(step.command, now, 0.0, "safe_stop") if step.safe_stop
                   else mpcc_command_msg(step.result))
        assert all(math.isfinite(v) for v in (command.force, command.steering, command.speed)), command
        result = step.result
        if result is not None and np.all(np.isfinite(result.plan_states)) and np.all(np.isfinite(result.plan_frenet)):
            prediction_from_msg(prediction_to_msg(result.as_distribution(TRACK), "map"))


# ---------------------------------------------------------------------- ackermann_adapter
commands = st.builds(VehicleCommand, force=value, steering=value, speed=value,
                     status=st.sampled_from([VehicleCommand.STATUS_OK, VehicleCommand.STATUS_FALLBACK,
                                             VehicleCommand.STATUS_SAFE_STOP, 7]))


@examples(100)
@given(events=st.lists(st.tuples(st.one_of(st.none(), commands), physical(0.2)), min_size=1, max_size=15))
def test_ackermann_adapter_drives_only_finite_bounded_set_points(events):
    settings = NODES["ackermann_adapter"]
    guard = DriveGuard(PARAMS.mass, PARAMS.max_steering, settings["timeout"], 1.0 / settings["rate"])
    now = 10.0
    for command, step in events:
        now += step
        if command is not None:  # on_command
            guard.on_command(command, now)
            continue
        drive, state = guard.fill(AckermannDrive(), now)  # the adapter's loop
        assert all(math.isfinite(v) for v in (drive.speed, drive.steering_angle, drive.acceleration))
        assert drive.speed >= 0.0 and abs(drive.steering_angle) <= PARAMS.max_steering
        assert drive_target(drive).speed == drive.speed  # what the simulator's on_drive reads
        guard.summary(now)


# ---------------------------------------------------------------------- lap_timer
@examples(60)
@given(messages=st.lists(st.tuples(vehicle_states(), physical(0.3)), min_size=1, max_size=20))
def test_lap_timer_on_state_takes_any_message(messages):
    timer = LapTimer(TRACK.length)
    now = 100.0
    for message, step in messages:
        now += step
        try:
            state = car_state_from_msg(message)
        except InvalidMessage:
            continue
        record = timer.update(state.stamp, state.s, state.e_lat, state.lap)
        if record is not None:
            assert math.isfinite(record.lap_time) and record.lap_time > 0.0


# ---------------------------------------------------------------------- race_monitor
diagnostic_values = st.lists(st.tuples(st.sampled_from(["solves converged", "periods fresh", "backend", "solves",
                                                        "solves x y", "other"]),
                                       st.one_of(st.integers(-3, 9).map(str), st.text(max_size=5))), max_size=6)


@examples(60)
@given(truths=st.lists(st.tuples(st.sampled_from([EV, OV]), vehicle_states()), max_size=6),
       plans=st.lists(prediction_messages(), max_size=3), values=diagnostic_values)
@example(truths=[], plans=[TrajectoryPrediction(x=[1.0, 2.0], y=[1.0])], values=[])  # x and y of different lengths
def test_race_monitor_callbacks_take_any_message(truths, plans, values):
    monitor = RaceMonitor(TRACK, 3)
    for car, message in truths:  # on_truth
        try:
            truth = car_state_from_msg(message)
        except InvalidMessage:
            continue
        monitor.add_truth(car, truth.stamp, truth.state, truth.s, truth.e_lat, truth.lap)
    for message in plans:  # on_plan, on_prediction
        xy = plan_positions(message.x, message.y)
        monitor.add_plan(EV, message.header.stamp.to_sec(), message.computation_time, xy)
        try:
            given = prediction_from_msg(message)
            shape = {"xy_mean": given.xy_mean, "xy_cov": given.xy_cov, "one_sigma_scale": given.one_sigma_scales()}
        except InvalidMessage:
            shape = {}
        monitor.add_prediction(message.header.stamp.to_sec(), message.computation_time, "->cav" in message.predictor,
                               **shape)
    counts = loop_counts(values)  # on_diagnostics
    assert counts is None or set(counts) == {"supervisor", "solver"}
    monitor.finished()


# ---------------------------------------------------------------------- what fuzzing found (fixed)
def test_a_plan_whose_x_and_y_disagree_in_length_is_not_drawn():
    """race_monitor's on_plan stacked the EV plan's x and y itself: lengths that disagree were a ValueError
    in the subscriber callback; sim.monitor.plan_positions gives None for them (and for an empty plan)."""
    assert plan_positions([1.0, 2.0], [1.0]) is None and plan_positions([], []) is None
    assert plan_positions([1.0, 2.0], [3.0, 4.0]).tolist() == [[1.0, 3.0], [2.0, 4.0]]
    monitor = RaceMonitor(TRACK, 3)
    monitor.add_plan(EV, 1.0, 0.01, plan_positions([1.0, 2.0], [1.0]))
    assert monitor.plan_stamps[EV] == [1.0] and monitor.ev_plans == []


def test_a_lap_of_no_time_is_not_timed():
    """A lap count that stepped twice at one stamp (a repeated or corrupt state) timed a lap of 0 s, and
    that was the best lap from then on."""
    timer = LapTimer(TRACK.length)
    records = [timer.update(t, s, 0.0, lap) for t, s, lap in ((100.0, 10.0, 0), (100.0, 0.1, 1), (100.0, 0.1, 2))]
    assert records == [None, None, None] and timer.records == []
    assert 9.5 < timer.update(110.0, 0.2, 0.0, 3).lap_time < 10.0  # the next lap is timed
