"""The sensor readings the state estimator consumes, as the car's drivers (or the simulator) give them.

Stamps are float64 seconds (the sample time of the reading, not its arrival time). The ROS
nodes convert messages into these (`ros.sensors`), the simulator's sensor models
(`sim.sensor_models`) produce them directly. Each type names its sensor (`sensor`): the key of
that sensor's module in every layer's registry and of its sections in config/sensors.yaml and
config/estimator.yaml.
"""
import math
from dataclasses import dataclass
from typing import ClassVar

#: no reading of a 1/10 car comes near this magnitude (m, rad, m/s, m/s^2, rad/s): a larger finite value
#: is a corrupt message, and would overflow the estimator's maths (cos of an infinite heading), so
#: `is_finite` refuses it like a NaN (stamps, epoch seconds, need only be finite)
MAX_MAGNITUDE = 1e6


def _usable(stamp: float, *values: float) -> bool:
    return math.isfinite(stamp) and all(math.isfinite(v) and abs(v) <= MAX_MAGNITUDE for v in values)


@dataclass(frozen=True)
class PoseMeasurement:
    """A map-frame pose from the localisation (Cartographer): position of the centre of gravity, heading."""

    sensor: ClassVar[str] = "pose"
    stamp: float
    x: float
    y: float
    psi: float

    def is_finite(self) -> bool:
        return _usable(self.stamp, self.x, self.y, self.psi)


@dataclass(frozen=True)
class ImuMeasurement:
    """Body-frame specific force (m/s^2, x forward, y left) and yaw rate (rad/s, counter-clockwise).

    For a car in the plane: accel_x = dv_lon/dt - v_lat w_z and accel_y = dv_lat/dt + v_lon w_z.
    """

    sensor: ClassVar[str] = "imu"
    stamp: float
    accel_x: float
    accel_y: float
    yaw_rate: float

    def is_finite(self) -> bool:
        return _usable(self.stamp, self.accel_x, self.accel_y, self.yaw_rate)


@dataclass(frozen=True)
class WheelSpeedMeasurement:
    """Longitudinal speed from the wheel encoder / VESC (m/s, negative when reversing)."""

    sensor: ClassVar[str] = "wheel"
    stamp: float
    speed: float

    def is_finite(self) -> bool:
        return _usable(self.stamp, self.speed)
