"""What a realistic race puts between the world and the cars' software (`RaceSenses`).

With the `estimation` part of the profile each car's loop gets its own GTSAM estimate
(`CarObserver`: the simulated sensors of `sim.sensors.SensorRig` fed to
`estimation.StateEstimator`, the Frenet state from `vehicle_state.ProgressTracker`, as
estimator_node does), and with `exchange` the other car's state arrives through
`StateChannel`: the sender's estimate over a `sim.link.DelayedLink` (latency drawn per
message, drops), checked by `estimation.exchange.ExchangeMonitor` like state_exchange; with
`actuation` a command reaches the wheels through `sim.actuation.Actuator`. `realism_summary`
writes what was drawn and how wrong each consumer's states were.

With more than two cars every car receives every other car's state, each pair over a channel of
its own (`channels[(receiver, sender)]`), all links drawing from the one link stream in the
order the states are sent, so that a two-car race draws what it always drew.
"""
import dataclasses
import math
from typing import List, Optional

import numpy as np

from ..estimation.config import EstimatorConfig
from ..estimation.estimator import StateEstimator
from ..estimation.exchange import ExchangeConfig, ExchangeMonitor
from ..sim.actuation import Actuator
from ..sim.link import DelayedLink, LinkConfig
from ..sim.sensors import SensorConfig, SensorRig
from ..track import Track
from ..vehicle_state import OV, CarState, ProgressTracker
from .control_loop import ArrivalBuffer
from .profiles import LINK_STREAM, SENSOR_STREAM, EstimationSettings, SimulationProfile, stream_rng, stream_seed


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
            self.rig = SensorRig(world, sensor_config, seed=stream_seed(seed, SENSOR_STREAM))
            self.observers = {name: CarObserver(name, track, estimator_config) for name in self.names}
        if profile.uses("exchange"):
            rng = stream_rng(seed, LINK_STREAM)
            # channels[(receiver, sender)]: the sender's states on their way to `receiver`
            self.channels = {(name, sender): StateChannel(profile.exchange, exchange_config, rng)
                             for name in self.names for sender in self._others(name)}
        if profile.uses("actuation"):
            self.actuators = {name: Actuator(profile.actuation, world.command(name)) for name in self.names}

    def _others(self, name: str) -> List[str]:
        return [other for other in self.names if other != name]

    def _sender(self, name: str, sender: Optional[str]) -> str:
        """`sender`, or the only other car when None."""
        if sender is not None:
            return sender
        others = self._others(name)
        if len(others) != 1:
            raise ValueError("car %s receives from %d cars: name the sender" % (name, len(others)))
        return others[0]

    # ------------------------------------------------------------------ what a car sees
    def own_state(self, name: str, now: float) -> Optional[CarState]:
        """The car's own state at `now`: the truth, or its estimate (None before its first pose)."""
        if self.observers is None:
            return self._truth(name, now)
        if now not in self._estimates.get(name, {}):
            self._estimates[name] = {now: self.observers[name].estimate(now)}
        return self._estimates[name][now]

    def other_state(self, name: str, now: float, delay: float = 0.0, sender: Optional[str] = None
                    ) -> Optional[CarState]:
        """The state of the car `sender` (None: the only other car) as `name` has it at `now`: the
        truth, its estimate, or the newest accepted over the exchange by `now - delay` (a driver's
        reaction delay; None until one is)."""
        sender = self._sender(name, sender)
        if self.channels is not None:
            return self.channels[(name, sender)].receive(now, delay)
        return self.own_state(sender, now)

    def channel(self, receiver: str, sender: str) -> StateChannel:
        """The exchange channel that carries `sender`'s states to `receiver`."""
        return self.channels[(receiver, sender)]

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
                for receiver in self._others(name):
                    channel = self.channels[(receiver, name)]
                    if channel.due(world.time):
                        state = self.own_state(name, world.time)
                        if state is not None:
                            self.truth_at_send[name][state.stamp] = world.state(name)
                            channel.send(world.time, state)


def exchange_key(receiver: str, sender: str, cars: int) -> str:
    """result.json `exchange`'s key of a channel: `to_<receiver>` between two cars, else
    `<sender>_to_<receiver>`."""
    return "to_%s" % receiver if cars == 2 else "%s_to_%s" % (sender, receiver)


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
        summary["exchange"] = {exchange_key(receiver, sender, len(senses.names)): channel.summary()
                               for (receiver, sender), channel in senses.channels.items()}
    if profile.uses("actuation"):
        summary["actuation"] = dataclasses.asdict(profile.actuation)
    return summary
