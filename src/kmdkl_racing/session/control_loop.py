"""One car's control loop: the same in every simulated race and in mpcc_node.

The loop takes the car's inputs as they arrive (the opponent's prediction or plan, the
opponent's checked state; for an opponent that knows the other car only by its exchanged
state, that state as a constant-velocity view, `view_state`) and, once per control period
(`tick`), asks `control.degraded.ControlSupervisor` what to do: solve the MPCC against what the
supervisor lets it plan against, at the speed limit it sets, then judge the answer; or command
the safe stop. It never sees the world: what it is given is what the car's software has, so the
experiment measures the loop the car runs.

Modes of a control period (`mode_counts`; result.json `supervisor`): `fresh` (solving on a
fresh opponent input, or on none where the car plans without the opponent), `unseen` (no
opponent input yet: speed limited), `stand_in` (CAV from the opponent's state), `held` (the last
known obstacle, growing with its age), `stopped` (the planned stop: braking to a crawl, then
held), `safe_stop` (no usable own state, a failure run, a non-finite command). The outcome of
every solve is counted in `solver_counts` (`control.SOLVER_OUTCOMES`; result.json `solver`).

Several other cars (`opponents`, the multi-opponent race): each input names its car (`car`), the
supervisor keeps a watch per car and the MPCC plans against all of them
(`control.degraded.ControlSupervisor`); with one other car the names are not needed.
"""
import math
import threading
from collections import deque
from dataclasses import dataclass
from typing import Callable, Deque, Dict, Iterable, Optional, Sequence, Tuple

import numpy as np

from ..control import SOLVER_OUTCOMES, MPCCController, MPCCResult
from ..control.degraded import FRESH, GHOST, STAND_IN, UNSEEN, ControlSupervisor, Decision, DegradedConfig
from ..prediction.base import InteractionHistory
from ..trajectory import TrajectoryDistribution
from ..vehicle_state import CarState

MODES = ("fresh", "unseen", "stand_in", "held", "stopped", "safe_stop")
VIEW_MODES = {FRESH: "fresh", UNSEEN: "unseen", STAND_IN: "stand_in", GHOST: "held"}
STANDSTILL = 0.05  # m/s below which a safe stop stops braking
ACCEPTED_KEPT = 64  # states an ArrivalBuffer keeps: > the longest reaction delay x the publish rate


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


def uses_opponent(controller: MPCCController) -> bool:
    """Whether the car plans against the other car at all (the passive OV does not)."""
    config = controller.config
    return config.obstacle.enabled or config.blocking.weight != 0.0


@dataclass
class LoopStep:
    """What one control period did: the command sent, its mode, the solve behind it (None when
    nothing was solved), the supervisor's decision, and why a safe stop replaced the MPCC's
    command (None when the MPCC's command went out)."""

    command: np.ndarray
    mode: str
    result: Optional[MPCCResult]
    decision: Decision
    safe_stop: Optional[str]


class CarControlLoop:
    """The control loop of one car; see the module docstring. Thread-safe: a node's callbacks may
    add inputs while its timer ticks (the solve itself runs outside the lock)."""

    def __init__(self, controller: MPCCController, degraded: DegradedConfig, period: float, state_timeout: float,
                 safe_stop_force: float, cav=None, opponents: Sequence[str] = ()):
        self.controller = controller
        self.safe_stop_force = float(safe_stop_force)
        self.cav = cav
        config = controller.config
        self.supervisor = ControlSupervisor(degraded, controller.track, config.horizon, config.dt, period,
                                            state_timeout, uses_opponent(controller), opponents)
        self.lock = threading.Lock()
        self.steering = 0.0               # of the last command: a safe stop holds it
        self.own: Optional[CarState] = None
        self.viewed: Dict[Optional[str], float] = {}  # other car -> stamp of its newest state turned into a CAV view
        self.mode_counts: Dict[str, int] = dict.fromkeys(MODES, 0)
        self.solver_counts: Dict[str, int] = dict.fromkeys(SOLVER_OUTCOMES, 0)
        self.last: Optional[LoopStep] = None

    @property
    def solves(self) -> int:
        return sum(self.solver_counts.values())

    def use_controller(self, controller: MPCCController) -> None:
        """Drive with another controller from the next tick (a policy switch)."""
        with self.lock:
            self.controller = controller
            self.supervisor.uses_opponent = uses_opponent(controller)

    def restart(self, jump: Optional[float] = None, now: Optional[float] = None) -> None:
        """Forget the inputs and the plan (a clock jump of `jump` s seen at `now`, or a new race)."""
        with self.lock:
            self.supervisor.restart(jump, now)
            self.controller.reset()
            self.own = None
            self.viewed = {}

    # ------------------------------------------------------------------ inputs
    def add_prediction(self, prediction: TrajectoryDistribution, now: float, car: Optional[str] = None
                       ) -> Optional[str]:
        """The prediction (or plan) of the other car `car`; the reason when the supervisor refuses it."""
        with self.lock:
            return self.supervisor.watch(car).add_prediction(prediction, now)

    def add_state(self, state: CarState, now: float, car: Optional[str] = None) -> Optional[str]:
        """The checked state of the other car `car`; the reason when the supervisor refuses it."""
        with self.lock:
            return self.supervisor.watch(car).add_state(state, now)

    def view_state(self, state: Optional[CarState], now: float, car: Optional[str] = None) -> Optional[str]:
        """For a car that knows the other car `car` only by its exchanged state: a new `state` becomes
        both its state and its prediction (CAV from it); the reason when either is refused."""
        if state is None or (car in self.viewed and state.stamp <= self.viewed[car]):
            return None
        self.viewed[car] = state.stamp
        return self.add_state(state, now, car) or self.add_prediction(cav_view(self.cav, state), now, car)

    def watch_only(self, cars: Optional[Iterable[str]]) -> None:
        """Plan against only the other cars `cars` from the next tick (None: every one again)."""
        with self.lock:
            self.supervisor.watch_only(cars)

    # ------------------------------------------------------------------ the period
    def tick(self, now: float, own: Optional[CarState], sent_at: Callable[[MPCCResult], float]) -> LoopStep:
        """One control period at `now` from the car's own state; `sent_at(result)` is the time the
        command of that solve goes out (the node's clock after the solve; the headless race's
        simulated time, which stands still while the car computes)."""
        with self.lock:
            if own is not None:
                self.own = own
            controller = self.controller
            decision = self.supervisor.decide(now, own, controller.config.speed_limit,
                                              controller.config.obstacle.k_sigma)
        if decision.action == "safe_stop":
            return self._done(self._safe_stop(), "safe_stop", None, decision, decision.message)
        result = controller.solve(own.state, decision.opponent, own.stamp, speed_limit=decision.speed_limit)
        with self.lock:
            self.solver_counts[result.outcome] += 1
            refused = self.supervisor.judge(decision, result.ok, result.command, sent_at(result) - own.stamp,
                                            now - own.stamp)
            if self.supervisor.reset_due:  # a run of failures: start the next solve cold, from a rollout
                controller.reset()
            view = self.supervisor.view if self.supervisor.uses_opponent else None
        if refused is not None:
            mode = "stopped" if refused == "stopped" else "safe_stop"
            return self._done(self._safe_stop(result.command[1]), mode, result, decision, self.supervisor.message)
        self.steering = float(result.command[1])
        if view is None:
            mode = "fresh"
        else:
            mode = "stopped" if view.stop else VIEW_MODES[view.kind]
        return self._done(np.asarray(result.command, dtype=float), mode, result, decision, None)

    def _safe_stop(self, steering: Optional[float] = None) -> np.ndarray:
        """Brake, steering held (the last command's, or `steering` when finite)."""
        if steering is not None and math.isfinite(steering):
            self.steering = float(steering)
        speed = 0.0 if self.own is None else float(self.own.state[3])
        return np.array([-self.safe_stop_force if speed > STANDSTILL else 0.0, self.steering])

    def _done(self, command: np.ndarray, mode: str, result, decision: Decision, reason) -> LoopStep:
        self.mode_counts[mode] += 1
        self.last = LoopStep(command, mode, result, decision, reason)
        return self.last

    def summary(self) -> Dict[str, dict]:
        """result.json's `supervisor` and `solver` entries of this car."""
        supervisor = self.supervisor
        return {"supervisor": dict(self.mode_counts, failure_runs=supervisor.failure_runs,
                                   planned_stops=supervisor.planned_stops,
                                   refused_inputs=supervisor.refused()),
                "solver": dict(self.solver_counts, backend=self.controller.config.solver.backend,
                               solves=self.solves)}
