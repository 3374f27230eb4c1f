"""The EV's predictions of every other car, as predictor_node makes them (ROS-free: the node hands it
the states and plans it receives and publishes what each period gives).

Per other car (`ros.opponents.other_cars`, in that order) a `PredictedCar`: its guard
(`prediction.online.GuardedPredictor`: the first car's is the one loaded, each further car's its
`twin`, on the same loaded model with a recalibration and adaptation of its own), its history
buffer, the positions it was seen at since the last period (for its recalibrator), its newest
state and its own MPCC's plan (for NMPC(GT)), and what the node reports of it: why it was or was
not predicted in the last period, the predictions and CAV fallbacks made, their computation times.

A period (`period(now)`) is the headless race's (`session.race.RaceSession._predict`) for every
car: CAV stands in while the car's or the EV's state is older than `state_timeout`; the car is not
predicted while one is older than `lost_after` (its history restarts; `config.input_age`, the one
rule of both); with several cars only those
within `radius` along the track are predicted (`config.in_prediction_range`; one car: everywhere),
all of them in one `online.predict_guarded` call (one network pass for those of one model). A car's
history grows with each new state of it while it is out of range too, so it is predicted on a full
history as soon as it comes near. A car lost or stale degrades its own prediction only.
"""
import threading
import time
from collections import deque
from dataclasses import dataclass, field
from typing import Deque, Dict, List, NamedTuple, Optional, Sequence, Tuple

from ..prediction.online import GuardedPredictor, HistoryBuffer, predict_guarded
from ..ros.opponents import route
from ..timing import RollingStats
from ..track import Track
from ..trajectory import TrajectoryDistribution, align_plan
from ..vehicle_state import CarState
from .config import in_prediction_range, input_age

OBSERVATIONS_KEPT = 200  # states of one car received between two periods, at most
TIMES_KEPT = 100         # computation times per car in the diagnostics' statistics


@dataclass
class PredictedCar:
    """One other car as the EV's predictor knows it (see the module docstring)."""

    name: str
    guard: GuardedPredictor
    buffer: HistoryBuffer
    state: Optional[CarState] = None
    plan: Optional[TrajectoryDistribution] = None
    observations: Deque[Tuple[float, float, float]] = field(default_factory=lambda: deque(maxlen=OBSERVATIONS_KEPT))
    reason: str = "starting"   # "ok", why CAV stood in, or why it was not predicted
    in_range: bool = True      # within the prediction radius (always, with one other car)
    published: int = 0
    fallbacks: int = 0
    times: RollingStats = field(default_factory=lambda: RollingStats(TIMES_KEPT))


class Published(NamedTuple):
    """One car's prediction of a period."""

    car: str
    prediction: TrajectoryDistribution
    fallback_reason: Optional[str]  # why CAV stood in; None: the predictor ran


class Period(NamedTuple):
    """What a period predicted, in the order of the cars, and how long its one batched call took."""

    predictions: List[Published]
    seconds: float


def history_length(guard: GuardedPredictor) -> int:
    return max(guard.predictor.history_length, 1)


class OpponentPredictions:
    """The predictions of `cars` (the node's other cars, the first the head-to-head opponent) made
    with `guard` (see the module docstring). The message callbacks and the period may run on
    different threads: what they share is read and written under `lock`."""

    def __init__(self, track: Track, cars: Sequence[str], guard: GuardedPredictor, state_timeout: float,
                 lost_after: float, radius: float):
        if not cars:
            raise ValueError("no other car to predict")
        self.track = track
        self.state_timeout = float(state_timeout)
        self.lost_after = float(lost_after)
        self.radius = float(radius)
        self.names = tuple(cars)
        self.lock = threading.Lock()
        self.own: Optional[CarState] = None
        self.own_plan: Optional[TrajectoryDistribution] = None
        self.cars: Dict[str, PredictedCar] = {
            name: PredictedCar(name, car_guard, HistoryBuffer(history_length(car_guard)))
            for name, car_guard in zip(self.names, self._guards(guard))}
        self.strangers: Dict[str, int] = {}  # car id -> its states dropped: a car this node does not predict

    @property
    def several(self) -> bool:
        return len(self.names) > 1

    @property
    def guard(self) -> GuardedPredictor:
        """The first car's guard: its name, model and load error are every car's."""
        return self.cars[self.names[0]].guard

    def _guards(self, guard: GuardedPredictor) -> List[GuardedPredictor]:
        """`guard` for the first car, a twin of it (the model not loaded again) for each further one."""
        return [guard] + [guard.twin() for _ in self.names[1:]]

    # ------------------------------------------------------------------ inputs
    def on_own_state(self, state: CarState) -> None:
        with self.lock:
            self.own = state

    def on_own_plan(self, plan: TrajectoryDistribution) -> None:
        with self.lock:
            self.own_plan = plan

    def on_opponent_state(self, state: CarState) -> Optional[str]:
        """Keep `state` as the newest of the car its car id names (`ros.opponents.route`: empty, the
        first car; with one other car every state is its, whatever its car id, as before states named
        their car); that car's name, or None for a car this node does not predict (counted, dropped)."""
        name = route(state.car_id, self.names) if self.several else self.names[0]
        with self.lock:
            if name is None:
                self.strangers[state.car_id] = self.strangers.get(state.car_id, 0) + 1
                return None
            car = self.cars[name]
            car.state = state
            car.observations.append((state.stamp, float(state.state[0]), float(state.state[1])))
        return name

    def on_opponent_plan(self, name: str, plan: TrajectoryDistribution) -> None:
        """The own plan of car `name` (its MPCC's), for the privileged NMPC(GT) predictor."""
        with self.lock:
            self.cars[name].plan = plan

    # ------------------------------------------------------------------ the predictor
    def use(self, guard: GuardedPredictor) -> None:
        """Predict every car with `guard` from now on (a switched predictor): fresh histories."""
        guards = self._guards(guard)
        with self.lock:
            for car, car_guard in zip(self.cars.values(), guards):
                car.guard, car.buffer = car_guard, HistoryBuffer(history_length(car_guard))

    def install(self, guard: GuardedPredictor) -> None:
        """A hot-swapped model takes over every car's predictions; the histories are kept (resized
        where the new model needs another length)."""
        guards = self._guards(guard)
        with self.lock:
            for car, car_guard in zip(self.cars.values(), guards):
                car.guard = car_guard
                if car.buffer.length != history_length(car_guard):
                    car.buffer = car.buffer.resized(history_length(car_guard))

    def restart(self) -> None:
        """Forget every state, plan and history (the clock jumped; each recalibrator restarts itself
        on a stamp from the past)."""
        with self.lock:
            self.own = self.own_plan = None
            for car in self.cars.values():
                car.buffer.clear()
                car.state = car.plan = None
                car.observations.clear()

    # ------------------------------------------------------------------ a period
    def period(self, now: float) -> Period:
        """One prediction period at `now` (see the module docstring)."""
        with self.lock:
            own, own_plan = self.own, self.own_plan
            work = []
            for car in self.cars.values():
                work.append((car, car.guard, car.buffer, car.state, car.plan, list(car.observations)))
                car.observations.clear()
        inputs = []
        for car, guard, buffer, state, plan, observations in work:
            for stamp, x, y in observations:  # the recalibrator scores the predictions that matured
                guard.observe(stamp, (x, y))
            entry = self._input(now, own, own_plan, car, guard, buffer, state, plan)
            if entry is not None:
                inputs.append((car, guard) + entry)
        if not inputs:
            return Period([], 0.0)
        started = time.perf_counter()
        outcomes = predict_guarded([entry[1] for entry in inputs], [entry[2] for entry in inputs],
                                   [entry[3] for entry in inputs])
        seconds = time.perf_counter() - started
        published = []
        for (car, *_), (prediction, reason) in zip(inputs, outcomes):
            car.reason = reason or "ok"
            car.fallbacks += reason is not None
            car.published += 1
            car.times.add(prediction.computation_time)
            published.append(Published(car.name, prediction, reason))
        return Period(published, seconds)

    def _input(self, now: float, own: Optional[CarState], own_plan, car: PredictedCar, guard: GuardedPredictor,
               buffer: HistoryBuffer, state: Optional[CarState], plan):
        """(history, stale reason or None) of `car`'s prediction at `now`, its newest state appended to
        its history when fresh; None: not predicted this period (`car.reason` says why, unless its
        history is still empty)."""
        if state is None or own is None:
            car.reason = "waiting for the %s state" % ("opponent's" if state is None else "own")
            return None
        lost, stale = input_age(now, own.stamp, state.stamp, self.state_timeout, self.lost_after)
        if lost:
            buffer.clear()
            car.reason = lost
            return None
        if stale is None:
            buffer.append(state.stamp, own.frenet, state.frenet, state.state)
        car.in_range = not self.several or in_prediction_range(self.track, own.s, state.s, self.radius)
        if not car.in_range:
            car.reason = "out of the %.1f m prediction radius (%.1f m along the track): not predicted" % (
                self.radius, abs(float(self.track.gap(state.s, own.s))))
            return None
        if len(buffer) == 0:
            return None
        predictor = guard.predictor
        history = buffer.history(self._plan_frenet(own_plan, buffer.stamp, predictor.horizon, predictor.dt),
                                 self._plan_frenet(plan, buffer.stamp, predictor.horizon, predictor.dt))
        return history, stale

    def _plan_frenet(self, plan: Optional[TrajectoryDistribution], stamp: float, horizon: int, dt: float):
        """A plan (steps 1..N after its own stamp) re-timed to steps 1..horizon after `stamp`; None
        without one, or with one further than `state_timeout` from `stamp`."""
        if plan is None or abs(stamp - plan.stamp) > self.state_timeout:
            return None
        return align_plan(self.track, plan.stamp + plan.dt, plan.dt, plan.frenet_mean, stamp, horizon, dt)
