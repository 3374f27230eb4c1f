"""Message <-> core conversions shared by every node (no rospy: messages and genpy times only).

A message that cannot be used (a NaN anywhere, a zero-length quaternion) raises
`InvalidMessage` with the reason, which the node logs before dropping it. Sensor readings are
converted by their sensor's module in `ros.sensors`. Estimates become Odometry and VehicleState;
VehicleState <-> `CarState`; TrajectoryPrediction <-> `TrajectoryDistribution`; the MPCC's
result <-> VehicleCommand. Stamps are float64 seconds in the core.
"""
import math
from typing import Sequence

import genpy
import numpy as np
from geometry_msgs.msg import PoseStamped, Quaternion, TransformStamped
from nav_msgs.msg import Odometry, Path
from std_msgs.msg import Header

from ..errors import InputError
from ..estimation.estimate import EstimatedState
from ..vehicle_state import CarState
from ..laps import LapRecord
from ..msg import Collision, LapTime, TrajectoryPrediction, VehicleCommand, VehicleState
from ..trajectory import MAX_ONE_SIGMA_SCALE, TrajectoryDistribution
from ..track import wrap_angle
from .markers import yaw_quaternion

NOT_SCORED = -1.0  # TrajectoryPrediction.ood_score of a prediction no recalibrator scored
PLANAR_VARIANCE = 1e-6  # z, roll and pitch of a car on a flat track: known, but not exactly zero
COMMAND_STATUS = {"ok": VehicleCommand.STATUS_OK, "fallback": VehicleCommand.STATUS_FALLBACK,
                  "safe_stop": VehicleCommand.STATUS_SAFE_STOP}


class InvalidMessage(InputError):
    """A message whose content cannot be used; the text says why."""


def to_time(stamp: float) -> genpy.Time:
    return genpy.Time.from_sec(float(stamp))


def header(stamp: float, frame_id: str) -> Header:
    return Header(stamp=to_time(stamp), frame_id=frame_id)


def finite(what: str, *values: float) -> None:
    """Raise InvalidMessage naming `what` unless every value is finite."""
    if not all(math.isfinite(v) for v in values):
        raise InvalidMessage("%s has a NaN or infinite value" % what)


# ---------------------------------------------------------------------- orientation
def yaw_from_quaternion(q: Quaternion) -> float:
    """Heading (rotation about z) of a quaternion of any length > 0, in [-pi, pi)."""
    finite("orientation", q.x, q.y, q.z, q.w)
    # scaled by its largest component first: the squares of a huge quaternion would overflow
    largest = max(abs(q.x), abs(q.y), abs(q.z), abs(q.w))
    if largest < 1e-6:
        raise InvalidMessage("orientation is a zero quaternion")
    x, y, z, w = q.x / largest, q.y / largest, q.z / largest, q.w / largest
    norm = math.sqrt(x * x + y * y + z * z + w * w)
    if largest * norm < 1e-6:
        raise InvalidMessage("orientation is a zero quaternion")
    x, y, z, w = x / norm, y / norm, z / norm, w / norm
    return float(wrap_angle(math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))))


# ---------------------------------------------------------------------- estimates
def odometry_from_estimate(estimate: EstimatedState, frame_id: str, child_frame_id: str) -> Odometry:
    """Pose in the map frame, twist in the car's frame, both with their covariance blocks."""
    x, y, psi, v_lon, v_lat, w_z = (float(v) for v in estimate.state)
    c = estimate.covariance
    msg = Odometry()
    msg.header = header(estimate.stamp, frame_id)
    msg.child_frame_id = child_frame_id
    msg.pose.pose.position.x, msg.pose.pose.position.y = x, y
    msg.pose.pose.orientation = yaw_quaternion(psi)
    msg.twist.twist.linear.x, msg.twist.twist.linear.y = v_lon, v_lat
    msg.twist.twist.angular.z = w_z
    msg.pose.covariance = list(_planar_covariance(c[:3, :3]).ravel())
    msg.twist.covariance = list(_planar_covariance(c[3:, 3:]).ravel())
    return msg


def planar_transform(stamp: float, parent: str, child: str, x: float, y: float, yaw: float) -> TransformStamped:
    """The tf of a planar pose: `child` at (x, y) with heading yaw in `parent`."""
    msg = TransformStamped()
    msg.header = header(stamp, parent)
    msg.child_frame_id = child
    msg.transform.translation.x, msg.transform.translation.y = float(x), float(y)
    msg.transform.rotation = yaw_quaternion(float(yaw))
    return msg


def _planar_covariance(block: np.ndarray) -> np.ndarray:
    """A 3x3 covariance of (x, y, yaw) as ROS's 6x6 of (x, y, z, roll, pitch, yaw)."""
    full = np.diag([0.0, 0.0, PLANAR_VARIANCE, PLANAR_VARIANCE, PLANAR_VARIANCE, 0.0])
    index = [0, 1, 5]
    full[np.ix_(index, index)] = block
    return full


def car_state_to_msg(state: CarState, frame_id: str) -> VehicleState:
    msg = VehicleState()
    msg.header = header(state.stamp, frame_id)
    msg.car_id = state.car_id
    msg.x, msg.y, msg.psi, msg.v_lon, msg.v_lat, msg.w_z = (float(v) for v in state.state)
    msg.psi = float(wrap_angle(msg.psi))  # the message's convention; the simulator's heading is continuous
    msg.s, msg.e_lat, msg.e_psi = float(state.s), float(state.e_lat), float(state.e_psi)
    msg.lap = int(state.lap)
    msg.covariance = [float(v) for v in np.asarray(state.covariance, dtype=float).ravel()]
    return msg


def car_state_from_msg(msg: VehicleState) -> CarState:
    state = np.array([msg.x, msg.y, msg.psi, msg.v_lon, msg.v_lat, msg.w_z], dtype=float)
    covariance = np.array(msg.covariance, dtype=float)
    if covariance.size != 36:
        raise InvalidMessage("VehicleState covariance has %d entries, not 36" % covariance.size)
    result = CarState(msg.car_id, msg.header.stamp.to_sec(), state, float(msg.s), float(msg.e_lat),
                      float(msg.e_psi), int(msg.lap), covariance.reshape(6, 6))
    if not result.is_finite():
        raise InvalidMessage("VehicleState of %r has a NaN, infinite or impossibly large value" % msg.car_id)
    return result


# ---------------------------------------------------------------------- predictions and plans
def prediction_to_msg(distribution: TrajectoryDistribution, frame_id: str, car_id: str = "") -> TrajectoryPrediction:
    """The message of `distribution`, the trajectory of car `car_id` ("": one opponent, unnamed)."""
    msg = TrajectoryPrediction()
    msg.header = header(distribution.stamp, frame_id)
    msg.car_id = car_id
    msg.predictor = distribution.predictor
    msg.dt = float(distribution.dt)
    mean = np.asarray(distribution.frenet_mean, dtype=float)
    msg.s, msg.e_lat, msg.e_psi, msg.v_lon = (list(mean[:, i]) for i in range(4))
    msg.x = list(np.asarray(distribution.xy_mean, dtype=float)[:, 0])
    msg.y = list(np.asarray(distribution.xy_mean, dtype=float)[:, 1])
    msg.psi = list(np.asarray(distribution.psi, dtype=float))
    msg.xy_covariance = list(np.asarray(distribution.xy_cov, dtype=float).ravel())
    msg.s_variance = list(np.asarray(distribution.frenet_cov, dtype=float)[:, 0, 0])
    msg.e_lat_variance = list(np.asarray(distribution.frenet_cov, dtype=float)[:, 1, 1])
    msg.computation_time = float(distribution.computation_time)
    if distribution.covariance_scale is not None:
        msg.calibration = distribution.calibration
        msg.covariance_scale = [float(v) for v in np.asarray(distribution.covariance_scale, dtype=float)]
        msg.one_sigma_scale = [float(v) for v in distribution.one_sigma_scales()]
    msg.ood_score = NOT_SCORED if distribution.ood_score is None else float(distribution.ood_score)
    msg.out_of_distribution = bool(distribution.ood_flag)
    msg.model_id = distribution.model_id or ""
    return msg


def message_car_id(msg) -> str:
    """The car a TrajectoryPrediction is of ("" when it does not say: recorded before the field existed)."""
    return str(getattr(msg, "car_id", ""))


def prediction_from_msg(msg: TrajectoryPrediction) -> TrajectoryDistribution:
    """The distribution; its Frenet covariance holds the variances of s and e_lat (the message's)."""
    n = len(msg.s)
    per_step = {"e_lat": msg.e_lat, "e_psi": msg.e_psi, "v_lon": msg.v_lon, "x": msg.x, "y": msg.y,
                "psi": msg.psi, "s_variance": msg.s_variance, "e_lat_variance": msg.e_lat_variance}
    for name, values in per_step.items():
        if len(values) != n:
            raise InvalidMessage("TrajectoryPrediction %s has %d steps, s has %d" % (name, len(values), n))
    if len(msg.xy_covariance) != 4 * n:
        raise InvalidMessage("TrajectoryPrediction xy_covariance has %d entries, not 4 x %d"
                             % (len(msg.xy_covariance), n))
    if n == 0:
        raise InvalidMessage("TrajectoryPrediction has no steps")
    if not msg.dt > 0.0:  # NaN included; every consumer divides by it
        raise InvalidMessage("TrajectoryPrediction dt must be positive, got %r" % msg.dt)
    mean = np.column_stack([msg.s, msg.e_lat, msg.e_psi, msg.v_lon]).astype(float)
    frenet_cov = np.zeros((n, 4, 4))
    frenet_cov[:, 0, 0] = msg.s_variance
    frenet_cov[:, 1, 1] = msg.e_lat_variance
    xy = np.column_stack([msg.x, msg.y]).astype(float)
    xy_cov = np.array(msg.xy_covariance, dtype=float).reshape(n, 2, 2)
    finite("TrajectoryPrediction", float(np.sum(mean)), float(np.sum(xy)), float(np.sum(xy_cov)),
            float(np.sum(frenet_cov)), float(np.sum(msg.psi)), msg.dt)
    # a message recorded before the calibration fields (a dynamic class from an old bag) has none
    scale = np.array(getattr(msg, "covariance_scale", ()), dtype=float)
    if scale.size not in (0, n):
        raise InvalidMessage("TrajectoryPrediction covariance_scale has %d steps, s has %d" % (scale.size, n))
    one_sigma = np.array(getattr(msg, "one_sigma_scale", ()), dtype=float)
    if one_sigma.size not in (0, n):
        raise InvalidMessage("TrajectoryPrediction one_sigma_scale has %d steps, s has %d" % (one_sigma.size, n))
    ood_score = float(getattr(msg, "ood_score", NOT_SCORED))
    finite("TrajectoryPrediction calibration", float(np.sum(scale)), float(np.sum(one_sigma)), ood_score)
    if np.any(scale <= 0.0) or not (ood_score == NOT_SCORED or 0.0 <= ood_score <= 1.0):
        raise InvalidMessage("TrajectoryPrediction has a covariance_scale <= 0 or an ood_score outside [0, 1]")
    if np.any(one_sigma <= 0.0) or np.any(one_sigma > MAX_ONE_SIGMA_SCALE):
        raise InvalidMessage("TrajectoryPrediction has a one_sigma_scale outside (0, %g]" % MAX_ONE_SIGMA_SCALE)
    return TrajectoryDistribution(msg.predictor, msg.header.stamp.to_sec(), float(msg.dt), mean, frenet_cov, xy,
                                  np.array(msg.psi, dtype=float), xy_cov, float(msg.computation_time),
                                  covariance_scale=scale if scale.size else None,
                                  one_sigma_scale=one_sigma if one_sigma.size else None,
                                  ood_score=None if ood_score == NOT_SCORED else ood_score,
                                  ood_flag=bool(getattr(msg, "out_of_distribution", False)),
                                  calibration=(getattr(msg, "calibration", "") or "none") if scale.size else "none",
                                  model_id=str(getattr(msg, "model_id", "") or ""))


def path_msg(distribution: TrajectoryDistribution, frame_id: str) -> Path:
    """nav_msgs/Path of a plan's or a prediction's mean: one pose per step, stamped at the step's time."""
    msg = Path()
    msg.header = header(distribution.stamp, frame_id)
    xy = np.asarray(distribution.xy_mean, dtype=float)
    psi = np.asarray(distribution.psi, dtype=float)
    for step in range(xy.shape[0]):
        pose = PoseStamped()
        pose.header = header(distribution.stamp + (step + 1) * float(distribution.dt), frame_id)
        pose.pose.position.x, pose.pose.position.y = float(xy[step, 0]), float(xy[step, 1])
        pose.pose.orientation = yaw_quaternion(float(psi[step]))
        msg.poses.append(pose)
    return msg


def lap_time_to_msg(record: LapRecord, car_id: str, frame_id: str) -> LapTime:
    msg = LapTime()
    msg.header = header(record.end_stamp, frame_id)
    msg.car_id = car_id
    msg.lap, msg.laps_timed = int(record.lap), int(record.laps_timed)
    msg.lap_time, msg.best_lap_time = float(record.lap_time), float(record.best_lap_time)
    msg.mean_abs_e_lat = float(record.mean_abs_e_lat)
    return msg


# ---------------------------------------------------------------------- commands
def command_to_msg(command: Sequence[float], stamp: float, speed: float = 0.0, status: str = "ok") -> VehicleCommand:
    """u = [F_xx, delta] with the planned speed one step ahead and the status ("ok", "fallback", "safe_stop")."""
    if status not in COMMAND_STATUS:
        raise ValueError("status must be one of %s, got %r" % (sorted(COMMAND_STATUS), status))
    msg = VehicleCommand()
    msg.header.stamp = to_time(stamp)
    msg.force, msg.steering = float(command[0]), float(command[1])
    msg.speed = float(speed)
    msg.status = COMMAND_STATUS[status]
    return msg


def mpcc_command_msg(result) -> VehicleCommand:
    """The VehicleCommand of an MPCC result (control.MPCCResult): its command, the plan's next speed."""
    return command_to_msg(result.command, result.stamp, float(result.plan_states[1, 3]), result.status)


def command_from_msg(msg: VehicleCommand) -> np.ndarray:
    """u = [F_xx, delta]; a safe-stop command keeps its steering and the caller brakes."""
    finite("VehicleCommand", msg.force, msg.steering)
    return np.array([msg.force, msg.steering], dtype=float)


# ---------------------------------------------------------------------- simulated collisions
def collision_to_msg(episode_id: int, episode, frame_id: str) -> Collision:
    """A `sim.world.ContactEpisode` as a Collision message."""
    msg = Collision()
    msg.header = header(episode.start_time, frame_id)
    msg.id = int(episode_id)
    msg.cars = list(episode.cars)
    msg.severity = episode.severity
    msg.reasons = list(episode.reasons)
    msg.x, msg.y = float(episode.point[0]), float(episode.point[1])
    msg.max_normal_speed = float(episode.max_normal_speed)
    msg.max_depth = float(episode.max_depth)
    return msg
