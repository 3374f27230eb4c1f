"""A car's inputs about every other car as its MPCC node gets them over ROS (ROS-free).

Every other car's checked state comes on one topic (`opponent/state`) and the EV's predictions
of every OV on one other (`opponent/prediction`), each message naming its car (its car id).
`OtherCarInputs` gives each input to that car's watch in the control loop (`ros.opponents.route`:
no car id is the first other car's; with one other car every input is that car's, whatever its car
id says, as before messages named their car), drops and counts the input of a car the node does not
deal with, keeps the exchanged states of a car that knows the others only by them (one
`ArrivalBuffer` per car, each read a reaction delay late: `view_arrived`) and, for the EV among
several OVs, decides every control period which cars it plans against (`update_ranges`: those
within the prediction radius, as the headless race's EV does, `session.race`).
"""
import threading
from typing import Dict, List, Optional, Sequence

from ..ros.opponents import route
from ..track import Track
from ..vehicle_state import CarState
from .config import close_behind, in_prediction_range
from .control_loop import VIEW_MODES, ArrivalBuffer, CarControlLoop


def queue_size(cars: int) -> int:
    """The subscriber queue of a topic carrying the messages of `cars` cars: one for one car (only the
    newest counts), else two per car, so that one car's burst does not push out another car's message."""
    return 1 if cars <= 1 else 2 * cars


class OtherCarInputs:
    """The other cars of one car's control loop `loop`, see the module docstring; thread-safe (a
    node's callbacks add inputs while its timer decides)."""

    def __init__(self, loop: CarControlLoop, track: Track, others: Sequence[str], radius: Optional[float] = None):
        """`others`: the node's other cars (`ros.opponents.other_cars`, the loop's `opponents`);
        `radius`: m along the track within which another car is planned against (the EV's
        prediction radius; None: every other car, always)."""
        self.loop, self.track = loop, track
        self.others = tuple(others)
        self.radius = radius
        self.lock = threading.Lock()
        self.arrivals: Dict[str, ArrivalBuffer] = {car: ArrivalBuffer() for car in self.others}
        self.newest: Dict[str, Optional[CarState]] = dict.fromkeys(self.others)  # the ranges, close_behind
        self.in_range: Dict[str, bool] = dict.fromkeys(self.others, True)
        self.dropped: Dict[str, int] = {}  # car id -> inputs of a car this node does not deal with

    @property
    def several(self) -> bool:
        return len(self.others) > 1

    def car(self, car_id: str) -> Optional[str]:
        """The other car an input naming `car_id` is of; None (and counted in `dropped`): a car this
        node does not deal with."""
        if not self.several:
            return self.others[0]
        car = route(car_id, self.others)
        if car is None:
            with self.lock:
                self.dropped[car_id] = self.dropped.get(car_id, 0) + 1
        return car

    def add_state(self, car: str, state: CarState, now: float) -> Optional[str]:
        """The checked state of `car` into its watch (and the ranges); the supervisor's reason when refused."""
        with self.lock:
            newest = self.newest[car]
            if newest is None or state.stamp >= newest.stamp:
                self.newest[car] = state
        return self.loop.add_state(state, now, car)

    def arrived(self, car: str, state: CarState, now: float) -> None:
        """A state of `car` arrived at `now`, for a car that knows the others only by their states."""
        with self.lock:
            self.arrivals[car].add(now, state)

    def view_arrived(self, now: float, delay: float) -> Dict[str, str]:
        """Each other car as seen `delay` s late (a driver's reaction delay): its newest state that had
        arrived by then, as its state and a CAV prediction (`CarControlLoop.view_state`); the
        supervisor's reasons by car where it refused one."""
        with self.lock:
            seen = {car: buffer.newest(now, delay) for car, buffer in self.arrivals.items()}
        refused = {car: self.loop.view_state(state, now, car) for car, state in seen.items()}
        with self.lock:  # the view the loop took, for `any_close_behind`
            self.newest.update((car, state) for car, state in seen.items() if state is not None and not refused[car])
        return {car: reason for car, reason in refused.items() if reason}

    def update_ranges(self, own: Optional[CarState]) -> None:
        """Plan from the next tick against the other cars within the radius of the own state `own`, by
        each car's newest state; one of unknown position counts as in range (the loop treats it as
        unseen), and without an own state the last decision holds. Without a radius nothing changes."""
        if self.radius is None or own is None:
            return
        with self.lock:
            self.in_range = {car: in_prediction_range(self.track, own.s, None if newest is None else newest.s,
                                                      self.radius) for car, newest in self.newest.items()}
            watched = [car for car in self.others if self.in_range[car]]
        self.loop.watch_only(watched)

    def any_close_behind(self, own: Optional[CarState]) -> bool:
        """Whether the loop's newest view of some other car puts it `CLOSE_BEHIND` the own state `own`
        (what a `+close` policy switch waits for, `session.config.PolicySwitch`)."""
        if own is None:
            return False
        with self.lock:
            return any(close_behind(self.track, own.s, None if state is None else state.s)
                       for state in self.newest.values())

    def planned_against(self) -> List[str]:
        """The other cars the loop takes into account (within the radius; every one without it)."""
        with self.lock:
            return [car for car in self.others if self.in_range[car]]

    def restart(self) -> None:
        """Forget the states (the clock jumped: what arrived is of the old clock)."""
        with self.lock:
            for buffer in self.arrivals.values():
                buffer.clear()
            self.newest = dict.fromkeys(self.others)

    def view(self, car: str) -> str:
        """What the loop planned `car` as at its last decision: the mode (as in the periods' counts) and the
        supervisor's message, or why it did not plan against it."""
        with self.loop.lock:
            planning = self.loop.supervisor.uses_opponent
            view = self.loop.supervisor.views.get(car)
        with self.lock:
            in_range = self.in_range[car]
        if not planning:
            return "not used"
        if not in_range:
            return "out of the prediction radius: not planned against"
        if view is None:
            return "none yet"
        return "%s: %s" % (VIEW_MODES[view.kind], view.message)

    def dropped_inputs(self) -> Dict[str, int]:
        """The inputs dropped as of a car this node does not deal with, by the car id they named."""
        with self.lock:
            return dict(self.dropped)

    def refused(self, car: str) -> Dict[str, int]:
        """The inputs of `car` its watch refused, by reason."""
        with self.loop.lock:
            return dict(self.loop.supervisor.watch(car).refused)
