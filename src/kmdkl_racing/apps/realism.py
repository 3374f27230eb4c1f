"""The simulation profiles (config/sim.yaml `profiles`) and what a realistic race puts between
the world and the cars' software.

`ideal` is the world without uncertainty: every consumer reads the true state, commands act
at once, the plant is the nominal car. `realistic` is what the cars live with, each part
switchable in the YAML:

- `estimation`: each car's MPCC gets its own GTSAM estimate (`CarObserver`: the simulated
  sensors of `sim.sensors.SensorRig` fed to `estimation.StateEstimator`, the Frenet state from
  `vehicle_state.ProgressTracker`, as estimator_node does), and the other car's state arrives
  through `StateChannel`: the sender's estimate over a `sim.link.DelayedLink` (latency drawn
  per message, drops), checked by `estimation.exchange.ExchangeMonitor` like state_exchange;
- `actuation`: a command acts after a fixed dead time, the steering through a servo model
  (`sim.actuation`);
- `plant`: the plant's parameters drawn per race, plus process noise (`sim.plant`), while
  the MPCCs and the predictor keep config/vehicle.yaml;
- `driver`: the opponent's policy parameters drawn per race from the ranges its policy file
  gives (`control`'s driver variation).

Every draw comes from the race's seed and is written to the result.
"""
import dataclasses
import math
import zlib
from dataclasses import dataclass
from collections import deque
from typing import Deque, List, Optional, Tuple

import numpy as np

from ..config_files import dataclass_from_dict, load_yaml
from ..errors import InputError
from ..estimation.config import EstimatorConfig
from ..estimation.estimator import StateEstimator
from ..estimation.exchange import ExchangeConfig, ExchangeMonitor
from ..sim.actuation import ActuationConfig, Actuator
from ..sim.link import DelayedLink, LinkConfig
from ..sim.plant import PlantVariation, ProcessNoise
from ..sim.sensors import SensorConfig, SensorRig
from ..prediction.base import InteractionHistory
from ..track import Track
from ..trajectory import TrajectoryDistribution
from ..vehicle_state import OV, CarState, ProgressTracker


@dataclass(frozen=True)
class EstimationSettings:
    """Whether each car drives on its own estimate; the estimator and sensor files (under config/)."""

    enabled: bool
    estimator: str
    sensors: str


@dataclass(frozen=True)
class DriverSettings:
    """Whether the opponent's policy parameters are drawn per race (ranges in the policy file)."""

    enabled: bool


@dataclass(frozen=True)
class SimulationProfile:
    """One profile of config/sim.yaml `profiles`; a part that is absent is off."""

    estimation: Optional[EstimationSettings] = None
    exchange: Optional[LinkConfig] = None
    actuation: Optional[ActuationConfig] = None
    plant: Optional[PlantVariation] = None
    driver: Optional[DriverSettings] = None

    @classmethod
    def from_dict(cls, data, where: str) -> "SimulationProfile":
        profile = dataclass_from_dict(cls, data, where) if data else cls()  # an absent part is off; a present one complete
        for name in ("exchange", "actuation", "plant"):
            part = getattr(profile, name)
            if part is not None:
                part.check("%s: %s" % (where, name))
        if profile.uses("exchange") and not profile.uses("estimation"):
            raise InputError("%s: exchange needs estimation (the exchanged states are the estimates)" % where)
        return profile

    def uses(self, part: str) -> bool:
        """Whether `part` is present and enabled."""
        settings = getattr(self, part)
        return settings is not None and settings.enabled

    @property
    def ideal(self) -> bool:
        return not any(self.uses(field.name) for field in dataclasses.fields(self))


def profiles_from_dict(data, where: str) -> dict:
    """name -> SimulationProfile of the `profiles` section."""
    if not isinstance(data, dict) or not data:
        raise InputError("%s must map profile names to their parts" % where)
    return {str(name): SimulationProfile.from_dict(part, "%s: %s" % (where, name)) for name, part in data.items()}


def profile_named(profiles: dict, name: str, path) -> SimulationProfile:
    """The profile `name` of a simulator file's `profiles` (see profiles_from_dict)."""
    if name not in profiles:
        raise InputError("%s: unknown simulation profile %r; choose one of %s" % (path, name, ", ".join(profiles)))
    return profiles[name]


def load_profile(name: str, path) -> SimulationProfile:
    """The profile `name` of the simulator YAML at `path` (config/sim.yaml's layout)."""
    data = load_yaml(path, "simulator config")
    profiles = profiles_from_dict(data.get("profiles") if isinstance(data, dict) else None, "%s: profiles" % path)
    return profile_named(profiles, name, path)


class CarObserver:
    """One car's state estimation from its simulated sensor readings, as estimator_node runs it."""

    def __init__(self, car_id: str, track: Track, config: EstimatorConfig):
        self.car_id = car_id
        self.estimator = StateEstimator(config)
        self.progress = ProgressTracker(track)

    def add(self, reading) -> None:
        self.estimator.add(reading)

    def estimate(self, now: float) -> Optional[CarState]:
        """The state at `now` with its Frenet pose and lap, or None before the first pose."""
        self.estimator.update(now)
        estimate = self.estimator.predict(now)
        if estimate is None:
            return None
        s, e_lat, e_psi, lap = self.progress.update(*estimate.state[:3])
        return CarState(self.car_id, estimate.stamp, estimate.state, s, e_lat, e_psi, lap, estimate.covariance)


ACCEPTED_KEPT = 64  # accepted states a channel keeps: > the longest reaction delay x the publish rate


class ArrivalBuffer:
    """States kept with their arrival time, so that a reader can act on what it had `delay` s ago
    (a driver's reaction delay), on the headless race's exchange and in mpcc_node alike."""

    def __init__(self, kept: int = ACCEPTED_KEPT):
        self._arrived: Deque[Tuple[float, CarState]] = deque(maxlen=kept)

    def add(self, arrival: float, state: CarState) -> None:
        self._arrived.append((arrival, state))

    def clear(self) -> None:
        self._arrived.clear()

    def newest(self, now: float, delay: float = 0.0) -> Optional[CarState]:
        """The newest state that had arrived by `now - delay` (None until one had)."""
        for arrival, state in reversed(self._arrived):
            if arrival <= now - delay + 1e-9:
                return state
        return None


def cav_view(cav, state: CarState) -> TrajectoryDistribution:
    """What a car that knows the other only by its exchanged `state` plans against: the `cav`
    predictor's constant-velocity rollout from it (the realistic OV's view of the EV: the EV's
    plan does not go over the air)."""
    frenet = np.array([[state.s, state.e_lat, state.e_psi, state.state[3]]])
    return cav.predict(InteractionHistory(stamp=state.stamp, ev_frenet=frenet, ov_frenet=frenet, ov_state=state.state))


class StateChannel:
    """One direction of the state exchange: the sender's estimates over a lossy link, checked on arrival."""

    def __init__(self, link: LinkConfig, checks: ExchangeConfig, rng: np.random.Generator):
        self.link = DelayedLink(link, rng)
        self.monitor = ExchangeMonitor(checks)
        self.period = 1.0 / link.publish_rate
        self._next_send = -math.inf
        self._accepted = ArrivalBuffer()
        self.latencies: List[float] = []

    def due(self, now: float) -> bool:
        """Whether the sender publishes at `now` (the link's publish rate)."""
        return now >= self._next_send - 1e-9

    def send(self, now: float, state: CarState) -> None:
        self.link.send(now, state)
        self._next_send = now + self.period

    def summary(self) -> dict:
        """Messages sent, dropped on the link, accepted and rejected (by reason), and the latencies."""
        latencies = np.array(self.latencies)
        return {"sent": self.link.sent, "dropped": self.link.dropped, "accepted": self.monitor.accepted,
                "rejected": {reason: count for reason, count in self.monitor.rejected.items() if count},
                "latency_ms": None if not len(latencies) else
                {"mean": float(1e3 * latencies.mean()), "p95": float(1e3 * np.percentile(latencies, 95)),
                 "max": float(1e3 * latencies.max())}}

    def receive(self, now: float, delay: float = 0.0) -> Optional[CarState]:
        """The newest state accepted by `now - delay` (None until one is)."""
        for latency, state in self.link.receive(now):
            if self.monitor.check(state, now) is None:
                self._accepted.add(now, state)
                self.latencies.append(latency)
        return self._accepted.newest(now, delay)


def exchange_checks(node_settings) -> ExchangeConfig:
    """The state_exchange node's checks (config/nodes.yaml) as the receiving car runs them."""
    return ExchangeConfig.from_settings(node_settings, "state_exchange settings")


def observer_configs(settings: EstimationSettings, config_path):
    """The estimator and sensor configs a realistic race runs with."""
    return (EstimatorConfig.from_yaml(config_path(settings.estimator)),
            SensorConfig.from_yaml(config_path(settings.sensors)))


def _stream_seed(seed: int, stream: int, *key: int) -> int:
    """An independent integer seed per random stream of a race (plant, noise, sensors, links,
    driver), and per `key` within a stream (a car's own link in the ROS race)."""
    return int(np.random.SeedSequence([int(seed), stream, *key]).generate_state(1)[0])


PLANT_STREAM, NOISE_STREAM, SENSOR_STREAM, LINK_STREAM, DRIVER_STREAM = range(1, 6)


def stream_rng(seed: int, stream: int, *key: int) -> np.random.Generator:
    return np.random.default_rng(_stream_seed(seed, stream, *key))


def drawn_plant(profile: SimulationProfile, nominal, seed: int):
    """(DrawnPlant, ProcessNoise) of the race `seed` (None, None without the plant part): the one
    draw the headless race and sim_node make, so that one seed is one car wherever it races."""
    if not profile.uses("plant"):
        return None, None
    return (profile.plant.draw(nominal, stream_rng(seed, PLANT_STREAM)),
            ProcessNoise(profile.plant.acceleration_noise, stream_rng(seed, NOISE_STREAM)))


def drawn_link(profile: SimulationProfile, seed: int, car_id: str) -> Optional[DelayedLink]:
    """The lossy link into car `car_id`'s state_exchange in the ROS race `seed` (None without the
    exchange part): the profile's latency and drop rate, drawn from a stream of its own per car."""
    if not profile.uses("exchange"):
        return None
    return DelayedLink(profile.exchange, stream_rng(seed, LINK_STREAM, zlib.crc32(car_id.encode())))


def drawn_driver(profile: SimulationProfile, policy, seed: int):
    """(MPCC config, drawn values) of the opponent's driver in race `seed` (the policy's own
    config and {} without the driver part), as the headless race and mpcc_node draw it."""
    if not profile.uses("driver"):
        return policy, {}
    return policy.drawn_driver(stream_rng(seed, DRIVER_STREAM))


class RaceSenses:
    """What each car's software sees of the world and how its commands reach the wheels.

    With the ideal profile a car reads the world's true states and its command acts at once
    (`world.set_command`), exactly as before profiles existed. Otherwise `step()` replaces
    `world.step()`: the actuators feed the world, the sensor rig steps it and the readings go
    to each car's observer, and each car publishes its estimate on its channel.
    """

    def __init__(self, world, track: Track, profile: SimulationProfile, seed: int, names,
                 estimator_config=None, sensor_config=None, exchange_config: Optional[ExchangeConfig] = None,
                 motor_gain: float = 1.0):
        self.world = world
        self.profile = profile
        self.names = list(names)
        self.motor_gain = float(motor_gain)
        self.rig = self.observers = self.channels = self.actuators = None
        self._estimates = {}
        self.truth_at_send = {name: {} for name in self.names}
        if profile.uses("estimation"):
            self.rig = SensorRig(world, sensor_config, seed=_stream_seed(seed, SENSOR_STREAM))
            self.observers = {name: CarObserver(name, track, estimator_config) for name in self.names}
        if profile.uses("exchange"):
            rng = stream_rng(seed, LINK_STREAM)
            # channels[receiver]: the other car's states on their way to `receiver`
            self.channels = {name: StateChannel(profile.exchange, exchange_config, rng) for name in self.names}
        if profile.uses("actuation"):
            self.actuators = {name: Actuator(profile.actuation, world.command(name)) for name in self.names}

    def _other(self, name: str) -> str:
        return next(other for other in self.names if other != name)

    # ------------------------------------------------------------------ what a car sees
    def own_state(self, name: str, now: float) -> Optional[CarState]:
        """The car's own state at `now`: the truth, or its estimate (None before its first pose)."""
        if self.observers is None:
            return self._truth(name, now)
        if now not in self._estimates.get(name, {}):
            self._estimates[name] = {now: self.observers[name].estimate(now)}
        return self._estimates[name][now]

    def other_state(self, name: str, now: float, delay: float = 0.0) -> Optional[CarState]:
        """The other car's state as `name` has it at `now`: the truth, its estimate, or the newest
        accepted over the exchange by `now - delay` (a driver's reaction delay; None until one is)."""
        other = self._other(name)
        if self.channels is not None:
            return self.channels[name].receive(now, delay)
        return self.own_state(other, now)

    def _truth(self, name: str, now: float) -> CarState:
        s, e_lat, e_psi, _ = self.world.frenet(name)
        return CarState(name, now, self.world.state(name), float(s), float(e_lat), float(e_psi), self.world.laps(name))

    # ------------------------------------------------------------------ commands and physics
    def command(self, name: str, now: float, command, solve_time: float = 0.0) -> None:
        command = np.array(command, dtype=float)
        if self.actuators is None:
            self.world.set_command(name, self._at_wheels(command))
            return
        extra = solve_time if self.profile.actuation.add_solve_time else 0.0
        self.actuators[name].command(now + extra, command)

    def _at_wheels(self, command: np.ndarray) -> np.ndarray:
        if self.motor_gain == 1.0:
            return command
        return np.array([command[0] * self.motor_gain, command[1]])

    def step(self) -> None:
        """One physics step of the world with everything between it and the cars' software."""
        world = self.world
        if self.actuators is not None:
            for name, actuator in self.actuators.items():
                world.set_command(name, self._at_wheels(actuator.step(world.time, world.config.dt)))
        if self.rig is None:
            world.step()
            return
        self.rig.step()
        for name, reading in self.rig.due(world.time):
            self.observers[name].add(reading)
        if self.channels is not None:
            for name in self.names:
                channel = self.channels[self._other(name)]
                if channel.due(world.time):
                    state = self.own_state(name, world.time)
                    if state is not None:
                        self.truth_at_send[name][state.stamp] = world.state(name)
                        channel.send(world.time, state)


def _position_rmse(estimated: np.ndarray, truth: np.ndarray) -> Optional[float]:
    """RMSE (m) of the x, y columns over the rows where an estimate exists; None if none does."""
    keep = np.all(np.isfinite(estimated[:, :2]), axis=1) if len(estimated) else np.zeros(0, dtype=bool)
    if not np.any(keep):
        return None
    error = estimated[keep, :2] - truth[keep, :2]
    return float(np.sqrt(np.mean(np.sum(error ** 2, axis=1))))


def realism_summary(config, drawn, log, senses: RaceSenses) -> dict:
    """The result.json entries of a race that was not ideal: what was drawn, and how wrong the
    states were that each consumer got: against the truth at the time it used them (`*_pos_rmse_m`:
    estimator error plus, for a received state, its age), and for the predictor's input also
    against the truth at its own stamp (`predictor_input_estimate_pos_rmse_m`: the estimator's
    error alone)."""
    profile = config.simulation
    summary = {"profile": config.profile, "plant": None if drawn is None else drawn.to_dict()}
    if "ev_est_state" in log:
        summary["estimation_error"] = {
            "ev_own_pos_rmse_m": _position_rmse(log["ev_est_state"], log["ev_state"]),
            "ov_own_pos_rmse_m": _position_rmse(log["ov_est_state"], log["ov_state"]),
            "predictor_input_pos_rmse_m": _position_rmse(log["ov_recv_state"], log["ov_state"]),
            "opponent_input_pos_rmse_m": _position_rmse(log["ev_recv_state"], log["ev_state"]),
        }
        received = np.isfinite(log["ov_recv_stamp"])
        ages = (log["t"] - log["ov_recv_stamp"])[received]
        summary["estimation_error"]["predictor_input_age_ms"] = (
            None if not len(ages) else {"mean": float(1e3 * np.mean(ages)), "max": float(1e3 * np.max(ages))})
        sent_truth = senses.truth_at_send.get(OV, {})
        if sent_truth and np.any(received):
            truth = np.array([sent_truth.get(stamp, np.full(6, math.nan)) for stamp in log["ov_recv_stamp"][received]])
            summary["estimation_error"]["predictor_input_estimate_pos_rmse_m"] = _position_rmse(
                log["ov_recv_state"][received], truth)
    if senses.channels is not None:
        summary["exchange"] = {"to_%s" % receiver: channel.summary() for receiver, channel in senses.channels.items()}
    if profile.uses("actuation"):
        summary["actuation"] = dataclasses.asdict(profile.actuation)
    return summary
