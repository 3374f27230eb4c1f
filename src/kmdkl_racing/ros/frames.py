"""REP 103/105 frames of a car, and the frame check of incoming sensor messages (no rospy).

Each car `<car>` has the tree `map -> <car>/odom -> <car>/base_link`: the estimator broadcasts
`<car>/odom -> <car>/base_link` with its estimate and `map -> <car>/odom` as a fixed identity,
since a car localised in the shared map (Cartographer) has no odometry frame that drifts apart
from it; the URDF (`ros.description`) hangs the chassis, wheels and IMU under `base_link`.

`SensorFrames` checks the frame of each IMU and pose message before the estimator sees it:
a message in the frame the estimator works in passes unchanged; one in another frame with a
known static transform (`lookup(target, source)`, tf2 in the node) is transformed; one in a frame
that has none is refused with `InvalidMessage` naming the frame. Static transforms are looked
up once per frame and kept.
"""
import math
from typing import Callable, Dict, Tuple

import numpy as np

from ..measurements import ImuMeasurement, PoseMeasurement
from ..track import wrap_angle
from .conversions import InvalidMessage
from .sensors.imu import from_msg as imu_from_msg
from .sensors.pose import from_msg as pose_from_msg

Transform = Tuple[np.ndarray, np.ndarray]  # translation (3,), rotation matrix (3, 3): p_target = R p_source + t


def frame_names(car: str, prefix: str = "") -> Dict[str, str]:
    """The frames of a car (tf_prefix style): base_link, odom, imu_link, under `prefix/` when given."""
    root = "/".join(part.strip("/") for part in (prefix, car) if part.strip("/"))
    return {name: "%s/%s" % (root, name) for name in ("base_link", "odom", "imu_link")}


def rotation_matrix(x: float, y: float, z: float, w: float) -> np.ndarray:
    """The rotation of a quaternion (normalised here; a zero one is an error)."""
    norm = math.sqrt(x * x + y * y + z * z + w * w)
    if not math.isfinite(norm) or norm < 1e-9:
        raise InvalidMessage("transform has a zero or non-finite rotation")
    x, y, z, w = x / norm, y / norm, z / norm, w / norm
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


class SensorFrames:
    """Brings IMU readings into `base_frame` and poses into `map_frame`, or refuses them.

    `lookup(target, source)` returns the static transform (translation (3,), quaternion (x, y, z, w))
    that maps coordinates in `source` to `target`, or raises LookupError. `tracked_frame` is the
    frame whose pose the localisation reports (Cartographer's tracking_frame); when it is not the
    base frame the base frame's pose is derived from it.
    """

    def __init__(self, base_frame: str, map_frame: str, lookup: Callable, tracked_frame: str = ""):
        self.base_frame = base_frame
        self.map_frame = map_frame
        self.tracked_frame = tracked_frame or base_frame
        self.lookup = lookup
        self.known: Dict[Tuple[str, str], Transform] = {}

    def transform(self, target: str, source: str, what: str) -> Transform:
        key = (target, source)
        if key not in self.known:
            try:
                translation, quaternion = self.lookup(target, source)
            except LookupError as error:
                raise InvalidMessage("%s is in frame %r, which has no static transform to %r (%s)"
                                     % (what, source, target, error)) from None
            self.known[key] = (np.asarray(translation, dtype=float), rotation_matrix(*quaternion))
        return self.known[key]

    def imu(self, msg) -> ImuMeasurement:
        """The reading at the origin of the base frame: rotated, and the centripetal acceleration of the
        IMU's lever arm removed (the tangential part, from the yaw acceleration, is not known here and
        is left in: 1-2 % of the lateral acceleration for a few cm of offset)."""
        frame = msg.header.frame_id
        if frame == self.base_frame:
            return imu_from_msg(msg)
        if not frame:
            raise InvalidMessage("IMU message has an empty frame_id (expected %r or a frame under it)"
                                 % self.base_frame)
        translation, rotation = self.transform(self.base_frame, frame, "IMU message")
        reading = imu_from_msg(msg)  # checks the values used below
        a, w = msg.linear_acceleration, msg.angular_velocity
        values = (a.x, a.y, a.z, w.x, w.y, w.z)
        if not all(math.isfinite(v) for v in values):
            raise InvalidMessage("IMU reading has a NaN or infinite value")
        accel = rotation @ np.array(values[:3])
        gyro = rotation @ np.array(values[3:])
        accel[:2] += gyro[2] ** 2 * translation[:2]
        if not np.all(np.isfinite(accel[:2])) or not math.isfinite(gyro[2]):  # huge values times the transform
            raise InvalidMessage("IMU reading is out of range in frame %r" % self.base_frame)
        return ImuMeasurement(reading.stamp, float(accel[0]), float(accel[1]), float(gyro[2]))

    def pose(self, msg) -> PoseMeasurement:
        """The base frame's pose in the map frame."""
        reading = pose_from_msg(msg)
        frame = msg.header.frame_id
        x, y, psi = reading.x, reading.y, reading.psi
        if frame != self.map_frame:
            if not frame:
                raise InvalidMessage("pose message has an empty frame_id (expected %r)" % self.map_frame)
            translation, rotation = self.transform(self.map_frame, frame, "pose message")
            p = msg.pose.position
            full = rotation @ rotation_matrix(msg.pose.orientation.x, msg.pose.orientation.y, msg.pose.orientation.z,
                                              msg.pose.orientation.w)
            point = rotation @ np.array([p.x, p.y, p.z]) + translation
            x, y, psi = float(point[0]), float(point[1]), float(math.atan2(full[1, 0], full[0, 0]))
        if self.tracked_frame != self.base_frame:
            offset, rotation = self.transform(self.tracked_frame, self.base_frame, "base frame")
            c, s = math.cos(psi), math.sin(psi)
            x += c * offset[0] - s * offset[1]
            y += s * offset[0] + c * offset[1]
            psi += math.atan2(rotation[1, 0], rotation[0, 0])
        if not all(math.isfinite(v) for v in (x, y, psi)):  # huge values times the transform
            raise InvalidMessage("pose is out of range in frame %r" % self.map_frame)
        return PoseMeasurement(reading.stamp, float(x), float(y), float(wrap_angle(psi)))

