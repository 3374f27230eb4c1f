"""State estimation: the GTSAM fixed-lag smoother over pose, IMU and wheel speed (ROS-free)."""
from .config import EstimatorConfig
from .estimator import EstimatedState, EstimatorHealth, SensorHealth, StateEstimator
from .measurements import ImuMeasurement, PoseMeasurement, WheelSpeedMeasurement

__all__ = ["EstimatorConfig", "EstimatedState", "EstimatorHealth", "SensorHealth", "StateEstimator",
           "ImuMeasurement", "PoseMeasurement", "WheelSpeedMeasurement"]
