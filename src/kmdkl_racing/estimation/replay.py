"""Offline runs of the estimator against simulated sensors, and its accuracy against ground truth.

`simulate_drive` drives one car with the simulator's `World` and records the true states
and the sensor readings with their arrival times; `replay` delivers the readings to a
`StateEstimator` in arrival order, the way the ROS node receives them, and records what the
node would publish (the prediction at a fixed rate); `accuracy` compares that with the
truth. Used by bench/estimator.py and the tests.
"""
import math
import time
from dataclasses import dataclass, field
from typing import Callable, Dict, List, Optional, Sequence, Tuple

import numpy as np

from ..sim.sensors import SensorConfig, SensorFaults, SensorRig
from ..sim.world import World, WorldConfig
from ..track import Track, wrap_angle
from ..vehicle import VehicleParams
from .drives import CenterlineFollower
from .estimator import StateEstimator
from .measurements import ImuMeasurement, PoseMeasurement, WheelSpeedMeasurement

Driver = Callable[[float, np.ndarray], np.ndarray]


@dataclass
class DriveRecord:
    times: np.ndarray                      # (n,) s
    states: np.ndarray                     # (n, 6) true states
    readings: List[Tuple[float, object]]   # (arrival time, measurement), in arrival order

    def truth_at(self, stamps) -> np.ndarray:
        """True states at `stamps`, linearly interpolated (heading unwrapped first)."""
        stamps = np.asarray(stamps, dtype=float)
        columns = [self.states[:, i] for i in range(6)]
        columns[2] = np.unwrap(columns[2])
        out = np.column_stack([np.interp(stamps, self.times, column) for column in columns])
        out[:, 2] = wrap_angle(out[:, 2])
        return out


def simulate_drive(track: Track, params: VehicleParams, duration: float, seed: int = 0,
                   sensors: SensorConfig = SensorConfig(), faults: SensorFaults = SensorFaults(),
                   driver: Optional[Driver] = None, start_s: float = 0.0, start_speed: float = 1.0,
                   physics_dt: float = 0.01, command_period: float = 0.05) -> DriveRecord:
    """A drive of `duration` s from the centre line at `start_s`, commands every command_period s."""
    world = World(track, params, WorldConfig(dt=physics_dt))
    x, y, psi = (float(v) for v in track.to_cartesian(start_s, 0.0, 0.0))
    world.reset({"car": [x, y, psi, start_speed, 0.0, 0.0]})
    driver = driver or CenterlineFollower(track, params).command
    rig = SensorRig(world, sensors, seed=seed, faults={"car": faults})
    steps = int(round(duration / physics_dt))
    command_every = max(int(round(command_period / physics_dt)), 1)
    times = [0.0]
    states = [world.state("car")]
    for step in range(steps):
        if step % command_every == 0:
            world.set_command("car", driver(world.time, world.state("car")))
        rig.step()
        times.append(world.time)
        states.append(world.state("car"))
    readings = [(arrival, reading) for arrival, (_, reading) in rig.queue.pop_due(math.inf)]
    return DriveRecord(np.array(times), np.array(states), readings)


@dataclass
class EstimateRecord:
    """What the node would have published, and what each smoother update cost."""

    stamps: List[float] = field(default_factory=list)
    states: List[np.ndarray] = field(default_factory=list)
    covariances: List[np.ndarray] = field(default_factory=list)
    update_ms: List[float] = field(default_factory=list)      # wall time of updates that ran the smoother
    update_cpu_ms: List[float] = field(default_factory=list)  # the same in this thread's CPU time
    predict_ms: List[float] = field(default_factory=list)


def feed(estimator: StateEstimator, reading) -> bool:
    """Hand one measurement to the estimator by its type."""
    if isinstance(reading, ImuMeasurement):
        return estimator.add_imu(reading)
    if isinstance(reading, PoseMeasurement):
        return estimator.add_pose(reading)
    if isinstance(reading, WheelSpeedMeasurement):
        return estimator.add_wheel(reading)
    raise TypeError("not a measurement: %r" % (reading,))


def replay(estimator: StateEstimator, readings: Sequence[Tuple[float, object]],
           publish_rate: float = 100.0) -> EstimateRecord:
    """Deliver readings in arrival order, updating after each; publish predict(t) every 1/publish_rate s.

    This is the node's loop on a simulated clock: the CPU-time figures are immune to other
    processes on the machine, the wall-time ones are not.
    """
    record = EstimateRecord()
    if not readings:
        return record
    period = 1.0 / publish_rate
    tick = readings[0][0]
    for arrival, reading in readings:
        while tick < arrival:
            _publish(estimator, tick, record)
            tick += period
        feed(estimator, reading)
        wall, cpu = time.perf_counter(), time.thread_time()
        ran = estimator.update(arrival)
        if ran:
            record.update_cpu_ms.append((time.thread_time() - cpu) * 1e3)
            record.update_ms.append((time.perf_counter() - wall) * 1e3)
    _publish(estimator, tick, record)
    return record


def _publish(estimator: StateEstimator, stamp: float, record: EstimateRecord) -> None:
    started = time.perf_counter()
    estimate = estimator.predict(stamp)
    record.predict_ms.append((time.perf_counter() - started) * 1e3)
    if estimate is not None:
        record.stamps.append(stamp)
        record.states.append(estimate.state)
        record.covariances.append(estimate.covariance)


def accuracy(record: EstimateRecord, drive: DriveRecord, skip: float = 2.0) -> Dict[str, float]:
    """RMSE of position, heading, velocities and the mean NEES of the position.

    Over the estimates from `skip` s after the first one to the end of the true trajectory.
    """
    stamps = np.array(record.stamps)
    keep = (stamps >= stamps[0] + skip) & (stamps <= drive.times[-1]) if len(stamps) else np.zeros(0, dtype=bool)
    if not np.any(keep):
        raise ValueError("no estimates after the first %.1f s to compare" % skip)
    stamps = stamps[keep]
    states = np.array(record.states)[keep]
    covariances = np.array(record.covariances)[keep]
    truth = drive.truth_at(stamps)
    error = states - truth
    error[:, 2] = wrap_angle(error[:, 2])
    position = error[:, :2]
    nees = np.einsum("ni,nij,nj->n", position, np.linalg.inv(covariances[:, :2, :2]), position)
    rms = np.sqrt(np.mean(error ** 2, axis=0))
    return {
        "pos_rmse_m": float(np.sqrt(np.mean(np.sum(position ** 2, axis=1)))),
        "yaw_rmse_deg": float(np.degrees(rms[2])),
        "vlon_rmse_mps": float(rms[3]),
        "vlat_rmse_mps": float(rms[4]),
        "wz_rmse_radps": float(rms[5]),
        "nees_pos": float(np.mean(nees)),
        "max_pos_error_m": float(np.max(np.linalg.norm(position, axis=1))),
        "samples": int(len(stamps)),
        "duration_s": float(stamps[-1] - stamps[0]),
    }
