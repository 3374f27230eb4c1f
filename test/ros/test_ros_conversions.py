"""Message <-> core conversions: round trips, covariance layout, and refusal of unusable messages."""
import math
from types import SimpleNamespace

import numpy as np
import pytest
from geometry_msgs.msg import Quaternion

from kmdkl_racing.estimation.estimate import EstimatedState
from kmdkl_racing.measurements import ImuMeasurement, PoseMeasurement, WheelSpeedMeasurement
from kmdkl_racing.vehicle_state import CarState
from kmdkl_racing.msg import TrajectoryPrediction, VehicleCommand
from kmdkl_racing.prediction.base import distribution_with_fixed_circle
from kmdkl_racing.ros import topics
from kmdkl_racing.ros.conversions import (InvalidMessage, car_state_from_msg, car_state_to_msg, command_from_msg,
                                          command_to_msg, mpcc_command_msg, odometry_from_estimate,
                                          prediction_from_msg, prediction_to_msg, yaw_from_quaternion)
from kmdkl_racing.ros.sensors import imu, pose, wheel


def test_pose_round_trip_keeps_the_float64_stamp_and_the_heading():
    reading = PoseMeasurement(1797125479.123456, 1.5, -2.25, -3.0)
    back = pose.from_msg(pose.to_msg(reading, "ego", "map", None))
    assert back.stamp == pytest.approx(reading.stamp, abs=2e-6)  # float64 of an epoch stamp: ~0.2 us
    assert (back.x, back.y) == (1.5, -2.25)
    assert back.psi == pytest.approx(-3.0)


def test_yaw_from_any_nonzero_quaternion_and_refusal_of_bad_ones():
    half = 0.6
    q = Quaternion(0.0, 0.0, 3.0 * math.sin(half), 3.0 * math.cos(half))  # not normalised
    assert yaw_from_quaternion(q) == pytest.approx(2.0 * half)
    with pytest.raises(InvalidMessage, match="zero quaternion"):
        yaw_from_quaternion(Quaternion(0.0, 0.0, 0.0, 0.0))
    with pytest.raises(InvalidMessage, match="NaN"):
        yaw_from_quaternion(Quaternion(float("nan"), 0.0, 0.0, 1.0))
    message = pose.to_msg(PoseMeasurement(1.0, 0.0, 0.0, 0.0), "ego", "map", None)
    message.pose.position.x = float("inf")
    with pytest.raises(InvalidMessage):
        pose.from_msg(message)


def test_imu_and_wheel_round_trips_and_refusals():
    message = imu.to_msg(ImuMeasurement(2.5, 0.1, -0.2, 0.3), "ego", "map",
                         SimpleNamespace(accel_sigma=0.1, gyro_sigma=0.01))
    assert message.header.frame_id == "ego/imu_link"
    assert message.orientation_covariance[0] == -1.0
    assert message.angular_velocity_covariance[8] == pytest.approx(1e-4)
    assert imu.from_msg(message) == ImuMeasurement(2.5, 0.1, -0.2, 0.3)
    message.angular_velocity.z = float("nan")
    with pytest.raises(InvalidMessage):
        imu.from_msg(message)
    message = wheel.to_msg(WheelSpeedMeasurement(3.0, 1.25), "ego", "map", SimpleNamespace(sigma=0.03))
    assert (message.header.frame_id, message.child_frame_id) == ("ego/odom", "ego/base_link")
    assert wheel.from_msg(message) == WheelSpeedMeasurement(3.0, 1.25)
    assert message.twist.covariance[0] == pytest.approx(0.03 ** 2)


def test_odometry_puts_each_covariance_block_where_ros_expects_it():
    covariance = np.arange(36, dtype=float).reshape(6, 6)
    estimate = EstimatedState(4.0, np.array([1.0, 2.0, 0.5, 1.5, -0.1, 0.8]), covariance, np.zeros(3))
    message = odometry_from_estimate(estimate, "map", "ego/base_link")
    pose = np.reshape(message.pose.covariance, (6, 6))
    twist = np.reshape(message.twist.covariance, (6, 6))
    index = [0, 1, 5]  # x, y, yaw of (x, y, z, roll, pitch, yaw)
    np.testing.assert_array_equal(pose[np.ix_(index, index)], covariance[:3, :3])
    np.testing.assert_array_equal(twist[np.ix_(index, index)], covariance[3:, 3:])
    assert pose[2, 2] > 0.0 and pose[0, 2] == 0.0
    assert message.twist.twist.linear.x == 1.5 and message.twist.twist.angular.z == 0.8
    assert message.child_frame_id == "ego/base_link"
    assert 2.0 * math.atan2(message.pose.pose.orientation.z, message.pose.pose.orientation.w) == pytest.approx(0.5)


def test_car_state_round_trip_is_exact_and_nan_is_refused():
    state = CarState("opp", 12.345678901, np.array([1.0, 2.0, 3.0, 1.5, 0.1, -0.4]), 7.5, 0.2, -0.1, 2,
                     np.arange(36, dtype=float).reshape(6, 6) * 1e-3)
    back = car_state_from_msg(car_state_to_msg(state, "map"))
    assert back.car_id == "opp" and back.lap == 2
    assert back.stamp == pytest.approx(state.stamp, abs=2e-9)  # genpy keeps whole nanoseconds
    np.testing.assert_array_equal(back.state, state.state)
    np.testing.assert_array_equal(back.covariance, state.covariance)
    np.testing.assert_array_equal(back.frenet, [7.5, 0.2, -0.1, 1.5])
    message = car_state_to_msg(state, "map")
    message.v_lon = float("nan")
    with pytest.raises(InvalidMessage, match="NaN"):
        car_state_from_msg(message)


def test_prediction_round_trip(track):
    mean = np.column_stack([np.linspace(17.0, 18.5, 12), np.full(12, 0.2), np.zeros(12), np.full(12, 1.5)])
    distribution = distribution_with_fixed_circle(track, "cav", 3.0, 0.1, mean, 0.05)
    distribution.computation_time = 0.004
    back = prediction_from_msg(prediction_to_msg(distribution, "map"))
    assert back.predictor == "cav" and back.dt == pytest.approx(0.1) and back.horizon == 12
    np.testing.assert_allclose(back.frenet_mean, distribution.frenet_mean)
    np.testing.assert_allclose(back.xy_mean, distribution.xy_mean)
    np.testing.assert_allclose(back.xy_cov, distribution.xy_cov)
    np.testing.assert_allclose(back.frenet_cov[:, :2, :2], distribution.frenet_cov[:, :2, :2])
    assert back.computation_time == pytest.approx(0.004)
    message = prediction_to_msg(distribution, "map")
    message.xy_covariance = message.xy_covariance[:-1]
    with pytest.raises(InvalidMessage, match="xy_covariance"):
        prediction_from_msg(message)
    message = prediction_to_msg(distribution, "map")
    message.psi = message.psi[:5]
    with pytest.raises(InvalidMessage, match="psi"):
        prediction_from_msg(message)


def test_prediction_round_trip_keeps_the_calibration_and_refuses_bad_fields(track):
    from kmdkl_racing.prediction.calibration import CalibrationSettings, OnlineRecalibrator

    mean = np.column_stack([np.linspace(17.0, 18.5, 12), np.full(12, 0.2), np.zeros(12), np.full(12, 1.5)])
    raw = distribution_with_fixed_circle(track, "kmdkl", 3.0, 0.1, mean, 0.05)
    plain = prediction_from_msg(prediction_to_msg(raw, "map"))
    assert plain.covariance_scale is None and plain.ood_score is None and plain.calibration == "none"
    message = prediction_to_msg(raw, "map")
    assert message.calibration == "" and list(message.covariance_scale) == [] and message.ood_score == -1.0
    recalibrator = OnlineRecalibrator(CalibrationSettings("online", 0.05, (0.25, 25.0), 1.0, (0.5, 0.25)), 12)
    recalibrator._log_scale[0][2] = np.log(np.linspace(1.0, 4.0, 12)).tolist()
    recalibrator._log_scale[0][1] = np.log(0.5 * np.linspace(1.0, 4.0, 12)).tolist()
    recalibrator.ood_score, recalibrator.ood_flag = 0.7, True
    calibrated = recalibrator.calibrate(raw)
    message = prediction_to_msg(calibrated, "map")
    assert message.calibration == "online" and message.out_of_distribution and message.ood_score == 0.7
    back = prediction_from_msg(message)
    np.testing.assert_allclose(back.covariance_scale, np.linspace(1.0, 4.0, 12))
    np.testing.assert_allclose(back.one_sigma_scale, 0.5)
    np.testing.assert_allclose(back.xy_cov, raw.xy_cov * np.linspace(1.0, 4.0, 12)[:, None, None])
    assert back.ood_score == 0.7 and back.ood_flag and back.calibration == "online"
    for field, value, problem in (("covariance_scale", [1.0] * 5, "covariance_scale has 5 steps"),
                                  ("covariance_scale", [0.0] * 12, "covariance_scale <= 0"),
                                  ("one_sigma_scale", [1.0] * 5, "one_sigma_scale has 5 steps"),
                                  ("one_sigma_scale", [4.5] * 12, "one_sigma_scale outside"),
                                  ("ood_score", 1.5, "ood_score outside"), ("ood_score", float("nan"), "NaN")):
        message = prediction_to_msg(calibrated, "map")
        setattr(message, field, value)
        with pytest.raises(InvalidMessage, match=problem):
            prediction_from_msg(message)


def test_predictions_recorded_before_the_calibration_fields_still_read(track, tmp_path, old_prediction_class):
    rosbag = pytest.importorskip("rosbag")
    import genpy

    old_class = old_prediction_class
    assert old_class._md5sum != TrajectoryPrediction._md5sum and not hasattr(old_class(), "covariance_scale")
    mean = np.column_stack([np.linspace(1.0, 2.5, 12), np.full(12, 0.2), np.zeros(12), np.full(12, 1.5)])
    new = prediction_to_msg(distribution_with_fixed_circle(track, "cav", 3.0, 0.1, mean, 0.05), "map")
    old = old_class(**{name: getattr(new, name) for name in old_class.__slots__})
    with rosbag.Bag(str(tmp_path / "old.bag"), "w") as bag:
        bag.write("/ego/opponent/prediction", old, genpy.Time.from_sec(3.0))
    with rosbag.Bag(str(tmp_path / "old.bag")) as bag:
        (_, message, _), = list(bag.read_messages())
    assert message._md5sum == old_class._md5sum  # rosbag hands back the recorded definition
    distribution = prediction_from_msg(message)
    assert distribution.covariance_scale is None and distribution.ood_score is None and not distribution.ood_flag
    assert distribution.model_id == ""
    np.testing.assert_allclose(distribution.xy_mean, prediction_from_msg(new).xy_mean)


def test_the_model_id_travels_with_a_prediction(track):
    mean = np.column_stack([np.linspace(1.0, 2.5, 12), np.full(12, 0.2), np.zeros(12), np.full(12, 1.5)])
    distribution = distribution_with_fixed_circle(track, "kmdkl", 3.0, 0.1, mean, 0.05)
    assert prediction_to_msg(distribution, "map").model_id == ""
    distribution.model_id = "kmdkl-0123456789ab"
    message = prediction_to_msg(distribution, "map")
    assert message.model_id == "kmdkl-0123456789ab"
    assert prediction_from_msg(message).model_id == "kmdkl-0123456789ab"


def test_commands_from_an_mpcc_result_and_back():
    result = SimpleNamespace(command=np.array([1.2, -0.3]), stamp=5.0, status="fallback",
                             plan_states=np.array([[0, 0, 0, 1.0, 0, 0], [0, 0, 0, 1.4, 0, 0]]))
    message = mpcc_command_msg(result)
    assert message.status == VehicleCommand.STATUS_FALLBACK and message.speed == pytest.approx(1.4)
    np.testing.assert_array_equal(command_from_msg(message), [1.2, -0.3])
    assert command_to_msg([0.0, 0.0], 1.0, status="safe_stop").status == VehicleCommand.STATUS_SAFE_STOP
    with pytest.raises(ValueError):
        command_to_msg([0.0, 0.0], 1.0, status="maybe")
    message.force = float("nan")
    with pytest.raises(InvalidMessage):
        command_from_msg(message)


def test_topic_names_come_from_one_place():
    assert topics.car_topic("opp", topics.STATE) == "/opp/state"
    assert topics.car_topic("/ego/", topics.OPPONENT_STATE) == "/ego/opponent/state"
    assert topics.ground_truth_topic("ego") == "/sim/ego/ground_truth"
    assert topics.other_car("ego") == "opp" and topics.other_car("/opp") == "ego"
    with pytest.raises(ValueError):
        topics.other_car("truck")


def test_vehicle_state_heading_is_wrapped_into_the_message_range():
    state = CarState("ego", 1.0, np.array([0.0, 0.0, 5.4595, 1.0, 0.0, 0.0]))
    msg = car_state_to_msg(state, "map")
    assert -np.pi <= msg.psi < np.pi and msg.psi == pytest.approx(5.4595 - 2 * np.pi)


def test_a_plan_or_prediction_as_a_path_and_a_lap_record_as_a_message(track):
    from kmdkl_racing.laps import LapRecord
    from kmdkl_racing.ros.conversions import lap_time_to_msg, path_msg, planar_transform

    mean = np.column_stack([np.linspace(1.0, 2.1, 12), np.full(12, 0.2), np.zeros(12), np.full(12, 1.5)])
    distribution = distribution_with_fixed_circle(track, "cav", 3.0, 0.1, mean, 0.05)
    path = path_msg(distribution, "map")
    assert path.header.frame_id == "map" and path.header.stamp.to_sec() == 3.0 and len(path.poses) == 12
    assert [p.header.stamp.to_sec() for p in path.poses] == pytest.approx(3.0 + 0.1 * np.arange(1, 13))
    np.testing.assert_allclose([[p.pose.position.x, p.pose.position.y] for p in path.poses], distribution.xy_mean)
    message = lap_time_to_msg(LapRecord(2, 10.25, 10.1, 0.12, 55.5, 2), "red", "map")
    assert (message.car_id, message.lap, message.lap_time, message.best_lap_time, message.laps_timed) == \
        ("red", 2, 10.25, 10.1, 2)
    assert message.header.stamp.to_sec() == 55.5 and message.mean_abs_e_lat == 0.12
    transform = planar_transform(4.0, "red/odom", "red/base_link", 1.0, -2.0, math.pi / 2)
    assert transform.child_frame_id == "red/base_link" and transform.header.frame_id == "red/odom"
    assert transform.transform.rotation.z == pytest.approx(math.sqrt(0.5))
