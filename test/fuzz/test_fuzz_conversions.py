"""Fuzzing the ROS message converters (ros.conversions, ros.sensors, ros.frames): messages with any field
values (NaN, infinities, huge numbers), per-step arrays of disagreeing lengths, covariances of the wrong
length, any stamps and frames. A converter either gives a usable core value (finite, consistent shapes)
or raises InvalidMessage, which every node callback catches, logs and counts; nothing else may escape."""
import dataclasses
import math

import numpy as np
import pytest
from hypothesis import example, given
from hypothesis import strategies as st

from fuzzing import any_float, examples, hostile_float
from kmdkl_racing.measurements import MAX_MAGNITUDE, ImuMeasurement, PoseMeasurement
from kmdkl_racing.vehicle_state import CarState

genpy = pytest.importorskip("genpy", reason="the message converters need the ROS set-up of `make test`")
from geometry_msgs.msg import PoseStamped, Quaternion  # noqa: E402
from nav_msgs.msg import Odometry  # noqa: E402
from sensor_msgs.msg import Imu  # noqa: E402

from kmdkl_racing.msg import TrajectoryPrediction, VehicleCommand, VehicleState  # noqa: E402
from kmdkl_racing.ros.conversions import (InvalidMessage, car_state_from_msg, car_state_to_msg,  # noqa: E402
                                          command_from_msg, prediction_from_msg, prediction_to_msg,
                                          yaw_from_quaternion)
from kmdkl_racing.ros.frames import SensorFrames  # noqa: E402
from kmdkl_racing.ros.sensors import imu, pose, wheel  # noqa: E402
from kmdkl_racing.trajectory import MAX_ONE_SIGMA_SCALE  # noqa: E402

UINT32 = st.integers(0, 2 ** 32 - 1)
stamps = st.builds(genpy.Time, UINT32, st.integers(0, 999999999))


def converted(convert, message):
    """convert(message), or None where it was refused with InvalidMessage (the only refusal allowed)."""
    try:
        return convert(message)
    except InvalidMessage as error:
        assert str(error)
        return None


def vector(length, values=hostile_float):
    return length.flatmap(lambda n: st.lists(values, min_size=n, max_size=n))


# ---------------------------------------------------------------------- orientation
quaternions = st.builds(Quaternion, hostile_float, hostile_float, hostile_float, hostile_float)


@examples(100)
@given(q=quaternions)
@example(q=Quaternion(1e200, 0.0, 1e200, 1e200))  # the squared norm overflowed to inf: a heading of 0 or NaN
def test_a_heading_from_any_quaternion_is_finite_and_that_of_its_direction(q):
    yaw = converted(yaw_from_quaternion, q)
    if yaw is None:
        return
    assert math.isfinite(yaw) and -math.pi <= yaw < math.pi
    scale = max(abs(q.x), abs(q.y), abs(q.z), abs(q.w))  # the same rotation, scaled so that nothing overflows
    x, y, z, w = (v / scale for v in (q.x, q.y, q.z, q.w))
    norm = math.sqrt(x * x + y * y + z * z + w * w)
    x, y, z, w = x / norm, y / norm, z / norm, w / norm
    expected = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    assert math.isclose(math.remainder(yaw - expected, 2.0 * math.pi), 0.0, abs_tol=1e-9)


# ---------------------------------------------------------------------- VehicleState
@st.composite
def vehicle_states(draw):
    message = VehicleState()
    message.header.stamp = draw(stamps)
    message.header.frame_id = draw(st.text(max_size=8))
    message.car_id = draw(st.text(max_size=8))
    for name in ("x", "y", "psi", "v_lon", "v_lat", "w_z", "s", "e_lat", "e_psi"):
        setattr(message, name, draw(hostile_float))
    message.lap = draw(UINT32)
    message.covariance = draw(st.one_of(vector(st.just(36)), vector(st.integers(0, 72)),
                                        st.just([0.0] * 36)))
    return message


@examples(100)
@given(message=vehicle_states())
def test_a_vehicle_state_converts_to_a_finite_state_or_is_refused(message):
    state = converted(car_state_from_msg, message)
    if state is None:
        return
    assert isinstance(state, CarState) and state.is_finite()
    assert state.state.shape == (6,) and state.covariance.shape == (6, 6)
    assert len(message.covariance) == 36
    back = car_state_to_msg(state, message.header.frame_id)
    assert back.x == message.x and back.v_lon == message.v_lon and list(back.covariance) == list(message.covariance)


# ---------------------------------------------------------------------- TrajectoryPrediction
PER_STEP = ("e_lat", "e_psi", "v_lon", "x", "y", "psi", "s_variance", "e_lat_variance")


@st.composite
def predictions(draw):
    """Predictions of a random horizon, most fields of that length, some of another (truncated or padded)."""
    n = draw(st.integers(0, 14))
    message = TrajectoryPrediction()
    message.header.stamp = draw(stamps)
    message.predictor = draw(st.text(max_size=8))
    message.dt = draw(st.one_of(st.just(0.1), hostile_float))
    values = st.one_of(st.floats(-30.0, 30.0), hostile_float)

    def field(length, positive=False):
        if draw(st.integers(0, 9)) == 0:  # a truncated or padded array
            length = draw(st.integers(0, length + 3))
        element = st.floats(0.01, 3.0) if positive and draw(st.booleans()) else values
        return draw(st.lists(element, min_size=length, max_size=length))

    message.s = field(n)
    for name in PER_STEP:
        setattr(message, name, field(n, positive=name.endswith("variance")))
    message.xy_covariance = field(4 * n, positive=True)
    message.computation_time = draw(hostile_float)
    calibrated = draw(st.booleans())
    message.calibration = draw(st.sampled_from(["", "online", "offline"]))
    message.covariance_scale = field(n, positive=True) if calibrated else []
    message.one_sigma_scale = field(n, positive=True) if calibrated and draw(st.booleans()) else []
    message.ood_score = draw(st.one_of(st.just(-1.0), st.floats(0.0, 1.0), hostile_float))
    message.out_of_distribution = draw(st.booleans())
    return message


@examples(80)
@given(message=predictions())
def test_a_prediction_converts_to_a_consistent_finite_distribution_or_is_refused(message):
    distribution = converted(prediction_from_msg, message)
    if distribution is None:
        return
    n = distribution.horizon
    assert n >= 1 and n == len(message.s)
    shapes = {"frenet_mean": (n, 4), "frenet_cov": (n, 4, 4), "xy_mean": (n, 2), "psi": (n,), "xy_cov": (n, 2, 2)}
    for name, shape in shapes.items():
        array = np.asarray(getattr(distribution, name))
        assert array.shape == shape and np.all(np.isfinite(array)), name
    assert math.isfinite(distribution.stamp) and math.isfinite(distribution.dt)
    assert distribution.dt > 0.0, "a step of %r s: every consumer divides by it" % distribution.dt
    if distribution.covariance_scale is not None:
        assert np.all(distribution.covariance_scale > 0.0)
    scales = distribution.one_sigma_scales()
    assert np.all((scales > 0.0) & (scales <= MAX_ONE_SIGMA_SCALE))
    assert distribution.ood_score is None or 0.0 <= distribution.ood_score <= 1.0
    again = prediction_from_msg(prediction_to_msg(distribution, "map"))
    assert np.array_equal(again.frenet_mean, distribution.frenet_mean)
    assert np.array_equal(again.xy_cov, distribution.xy_cov)


@examples(100)
@given(force=any_float, steering=any_float)
def test_a_command_is_finite_or_refused(force, steering):
    message = VehicleCommand(force=force, steering=steering)
    command = converted(command_from_msg, message)
    if command is not None:
        assert command.shape == (2,) and np.all(np.isfinite(command))


# ---------------------------------------------------------------------- the sensors' messages
@st.composite
def pose_messages(draw, frames=st.just("map")):
    message = PoseStamped()
    message.header.stamp = draw(stamps)
    message.header.frame_id = draw(frames)
    p = message.pose.position
    p.x, p.y, p.z = draw(hostile_float), draw(hostile_float), draw(hostile_float)
    message.pose.orientation = draw(quaternions)
    return message


@st.composite
def imu_messages(draw, frames=st.just("ego/base_link")):
    message = Imu()
    message.header.stamp = draw(stamps)
    message.header.frame_id = draw(frames)
    for vector3 in (message.linear_acceleration, message.angular_velocity):
        vector3.x, vector3.y, vector3.z = draw(hostile_float), draw(hostile_float), draw(hostile_float)
    return message


@st.composite
def wheel_messages(draw):
    message = Odometry()
    message.header.stamp = draw(stamps)
    message.twist.twist.linear.x = draw(hostile_float)
    return message


def finite_reading(reading) -> bool:
    """Every field finite (the estimator refuses magnitudes no car reaches itself), a heading wrapped."""
    values = [getattr(reading, field.name) for field in dataclasses.fields(reading)]
    return (all(math.isfinite(v) for v in values)
            and (not isinstance(reading, PoseMeasurement) or -math.pi <= reading.psi < math.pi))


@examples(100)
@given(message=st.one_of(pose_messages(), imu_messages(), wheel_messages()))
def test_a_sensor_message_converts_to_a_finite_reading_or_is_refused(message):
    module = {PoseStamped: pose, Imu: imu, Odometry: wheel}[type(message)]
    reading = converted(module.from_msg, message)
    if reading is not None:
        assert finite_reading(reading), reading


frames = st.sampled_from(["map", "ego/base_link", "ego/imu_link", "ego/odom", "", "unknown"])
transforms = st.tuples(st.tuples(hostile_float, hostile_float, hostile_float),
                       st.tuples(hostile_float, hostile_float, hostile_float, hostile_float))


@examples(100)
@given(message=st.one_of(pose_messages(frames), imu_messages(frames)),
       known=st.dictionaries(st.tuples(frames, frames), transforms, max_size=4), tracked=frames)
def test_the_frame_check_gives_a_finite_reading_or_refuses_it(message, known, tracked):
    """SensorFrames as the estimator node runs it: any frame, any static transform tf might hold
    (NaN, huge, a zero rotation), any tracked frame."""
    def lookup(target, source):
        if (target, source) not in known:
            raise LookupError("no transform from %s to %s" % (source, target))
        return known[(target, source)]

    checked = SensorFrames("ego/base_link", "map", lookup, tracked)
    convert = checked.pose if isinstance(message, PoseStamped) else checked.imu
    reading = converted(convert, message)
    if reading is not None:
        assert isinstance(reading, (PoseMeasurement, ImuMeasurement)) and finite_reading(reading), reading


@examples(100)
@given(state=st.lists(st.floats(-MAX_MAGNITUDE, MAX_MAGNITUDE), min_size=6, max_size=6), stamp=st.floats(0.0, 4e9))
def test_every_state_of_a_car_survives_the_round_trip(state, stamp):
    car = CarState("ego", stamp, np.array(state), 1.0, 0.1, 0.0, 2, np.eye(6))
    back = car_state_from_msg(car_state_to_msg(car, "map"))
    assert np.array_equal(back.state[[0, 1, 3, 4, 5]], car.state[[0, 1, 3, 4, 5]])
    assert -math.pi <= back.state[2] < math.pi or not math.isfinite(back.state[2])


# ---------------------------------------------------------------------- what fuzzing found (fixed)
def test_a_prediction_with_a_step_of_zero_or_less_is_refused():
    """dt = 0 was accepted: the MPCC's and the predictor's re-timing divide by it (inf, then NaN)."""
    message = TrajectoryPrediction(dt=0.0, s=[0.0, 0.1], e_lat=[0.0] * 2, e_psi=[0.0] * 2, v_lon=[1.0] * 2,
                                   x=[0.0] * 2, y=[0.0] * 2, psi=[0.0] * 2, xy_covariance=[0.0] * 8,
                                   s_variance=[1.0] * 2, e_lat_variance=[0.0] * 2, ood_score=-1.0)
    for dt in (0.0, -0.1, float("nan")):
        message.dt = dt
        with pytest.raises(InvalidMessage, match="dt must be positive"):
            prediction_from_msg(message)
    message.dt = 0.1
    assert prediction_from_msg(message).dt == 0.1


def test_readings_that_overflow_in_the_frame_transform_are_refused():
    """A finite but huge yaw rate made the IMU's lever-arm term inf - inf = NaN; a huge position
    rotated into the map frame became inf: both came out as readings."""
    frames = SensorFrames("ego/base_link", "map", lambda target, source: ((0.1, 0.0, 0.0), (0.0, 0.0, 0.6, 0.8)))
    message = Imu()
    message.header.frame_id = "ego/imu_link"
    message.angular_velocity.z = 1e300
    with pytest.raises(InvalidMessage, match="out of range"):
        frames.imu(message)
    message = PoseStamped()
    message.header.frame_id = "odom"
    message.pose.orientation.w = 1.0
    message.pose.position.x = message.pose.position.y = 1.7e308
    with pytest.raises(InvalidMessage, match="out of range"):
        frames.pose(message)


def test_a_vehicle_state_of_impossible_size_is_refused():
    """A VehicleState with a finite but huge value passed, and made CAV predict NaN (test_fuzz_prediction)."""
    message = VehicleState(car_id="opp", v_lon=1e300, covariance=[0.0] * 36)
    with pytest.raises(InvalidMessage, match="impossibly large"):
        car_state_from_msg(message)
    message.v_lon, message.x = 5.0, 1e6
    assert car_state_from_msg(message).state[0] == 1e6
