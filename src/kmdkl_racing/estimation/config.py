"""Settings of the state estimator (config/estimator.yaml): noise it assumes, timing, gating, smoother."""
from dataclasses import asdict, dataclass, fields
from typing import Optional

from ..config_files import dataclass_from_dict, load_yaml
from ..errors import InputError
from ..paths import config_path


@dataclass(frozen=True)
class EstimatorConfig:
    """Every number the estimator uses; the YAML file documents each one."""

    # pose source (Cartographer)
    pose_position_sigma: float = 0.015
    pose_heading_sigma: float = 0.01
    pose_huber_k: float = 3.0
    # IMU
    imu_rate: float = 100.0
    accel_sigma: float = 0.1
    gyro_sigma: float = 0.01
    accel_bias_sigma: float = 0.1
    gyro_bias_sigma: float = 0.02
    accel_bias_walk: float = 0.005
    gyro_bias_walk: float = 0.0005
    # wheel speed
    wheel_sigma: float = 0.03
    wheel_compensation_accel: float = 0.5
    # motion model
    kinematic_position_sigma: float = 0.002
    kinematic_heading_sigma: float = 0.005
    velocity_process_sigma: float = 0.02
    yaw_rate_mean_sigma: float = 0.02
    yaw_accel_sigma: float = 3.0
    no_imu_accel_sigma: float = 3.0
    no_imu_lateral_sigma: float = 0.3
    rear_axle_distance: float = 0.165
    initial_speed_sigma: float = 1.0
    initial_lateral_speed_sigma: float = 0.3
    initial_yaw_rate_sigma: float = 1.0
    # timing
    lag: float = 0.5
    node_period: float = 0.025
    min_node_interval: float = 0.005
    max_pose_gap: float = 0.1
    max_wait: float = 0.05
    max_extrapolation: float = 0.5
    time_jump_reset: float = 1.0
    pose_timeout: float = 0.2
    imu_timeout: float = 0.05
    wheel_timeout: float = 0.1
    # pose jumps
    gate_chi2: float = 16.27
    jump_min_position: float = 0.1
    jump_min_heading: float = 0.1
    relocalise_after: float = 0.5

    @classmethod
    def from_dict(cls, data: Optional[dict], where: str = "estimator") -> "EstimatorConfig":
        config = dataclass_from_dict(cls, data, where)
        for field in fields(cls):
            if getattr(config, field.name) < 0:
                raise InputError("%s: %s must be a finite number >= 0, got %r"
                                 % (where, field.name, getattr(config, field.name)))
        for key in ("pose_position_sigma", "pose_heading_sigma", "accel_sigma", "gyro_sigma", "wheel_sigma",
                    "imu_rate", "lag", "node_period", "kinematic_position_sigma", "kinematic_heading_sigma",
                    "yaw_accel_sigma", "no_imu_accel_sigma", "gate_chi2"):
            if getattr(config, key) <= 0.0:
                raise InputError("%s: %s must be positive" % (where, key))
        if config.lag < 4.0 * config.node_period:
            raise InputError("%s: lag (%.3f s) must span at least 4 node periods" % (where, config.lag))
        return config

    @classmethod
    def from_yaml(cls, path=None) -> "EstimatorConfig":
        path = path or config_path("estimator.yaml")
        return cls.from_dict(load_yaml(path, "estimator config"), str(path))

    def to_dict(self) -> dict:
        return asdict(self)
