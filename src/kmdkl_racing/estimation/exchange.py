"""Checks on the other car's state before this car uses it (the state_exchange node's logic, ROS-free).

Each received state is checked for
- NaN/inf anywhere (rejected: "invalid");
- its age on arrival, now - stamp (older than `max_age`: "too old"; stamped more than
  `max_future` s ahead of now, a clock problem: "from the future");
- an impossible jump from the last accepted state: farther than `max_speed` x elapsed +
  `jump_margin` (rejected: "jump");
- the car it names: a monitor of car `car` refuses a state of another car id ("another car"), so
  that one car's topic cannot carry a second car's state into the predictions of the first;
and the stream as a whole is stale once no state has been accepted for `stale_after` s:
the node then stops republishing (nothing stale reaches the predictor) and says so. The
first state after a stale spell is taken wherever it is (it has nothing recent to be
compared with), so a lasting jump of the other car (its relocalisation) is believed after
`stale_after` s, during which this car reports the other stale.
Latency (arrival age) statistics are kept over the last LATENCY_WINDOW accepted states.

A clock that jumps back (this car's: `now` earlier than the last acceptance by more than
CLOCK_BACK s) restarts the monitor (`restart`, counted in `clock_restarts`; the counts stay):
without it every state after the jump would be refused as a "jump" until the clock caught up.
"""
import math
from collections import deque
from dataclasses import dataclass, field, fields
from typing import Any, Deque, Dict, Optional

import numpy as np

from ..config_files import check_positive_fields, dataclass_from_dict
from ..vehicle_state import CarState

REASONS = ("invalid", "too old", "from the future", "jump", "another car")
LATENCY_WINDOW = 200  # accepted states in the latency and rate statistics
CLOCK_BACK = 0.1      # s: `now` this far before the last acceptance means the clock went back
RECENT = 1.0          # s of rejections the status reports as recent (the diagnostics' WARN)


@dataclass(frozen=True)
class ExchangeConfig:
    """The checks; their values are config/nodes.yaml's state_exchange section (node settings)."""

    max_age: float        # s, oldest acceptable stamp on arrival
    max_future: float     # s, clock skew tolerated
    stale_after: float    # s without an accepted state: the other car is stale
    max_speed: float      # m/s, faster than any 1/10 car: a bigger jump is impossible
    jump_margin: float    # m, added to max_speed x elapsed

    @classmethod
    def from_dict(cls, data: Any, where: str) -> "ExchangeConfig":
        config = dataclass_from_dict(cls, data, where, required=True)
        check_positive_fields(config, where)
        return config

    @classmethod
    def from_settings(cls, settings, where: str) -> "ExchangeConfig":
        """The checks from the node's settings (an object with these fields among others)."""
        return cls.from_dict({field.name: getattr(settings, field.name) for field in fields(cls)}, where)


@dataclass
class ExchangeStatus:
    received: int
    accepted: int
    rejected: Dict[str, int]
    stale: bool
    silent_for: float           # s since the last accepted state (inf before the first)
    latency_mean: float         # s, mean age on arrival of the recent accepted states
    latency_max: float
    rate: float                 # Hz of accepted states over the recent window
    clock_restarts: int = 0     # restarts after this car's clock went back
    recent_rejected: Dict[str, int] = field(default_factory=dict)  # per reason, over the last RECENT s


class ExchangeMonitor:
    """Accepts or rejects the other car's states; tells when the stream went stale."""

    def __init__(self, config: ExchangeConfig, car: str = ""):
        """`car`: the car whose states these are ("": any car id is taken)."""
        self.config = config
        self.car = car
        self.received = 0
        self.accepted = 0
        self.rejected = {reason: 0 for reason in REASONS}
        self._rejections: Deque = deque(maxlen=LATENCY_WINDOW)  # (arrival, reason)
        self.clock_restarts = 0
        self.restart()

    def restart(self) -> None:
        """Forget the last accepted state and the statistics (the clock went back); counts stay."""
        self._last: Optional[CarState] = None
        self._last_accepted_at = -math.inf
        self._latencies: Deque[float] = deque(maxlen=LATENCY_WINDOW)
        self._arrivals: Deque[float] = deque(maxlen=LATENCY_WINDOW)

    def clock_went_back(self, now: float) -> bool:
        """Whether `now` is before the last acceptance (by CLOCK_BACK); then restart, and True."""
        if now < self._last_accepted_at - CLOCK_BACK:
            self.restart()
            self.clock_restarts += 1
            return True
        return False

    def check(self, state: CarState, now: float) -> Optional[str]:
        """None if `state` (arriving at `now`) may be used, else the reason it may not."""
        self.received += 1
        self.clock_went_back(now)
        reason = self._reason(state, now)
        if reason is not None:
            self.rejected[reason] += 1
            self._rejections.append((now, reason))
            return reason
        self._accept(state, now)
        return None

    def note_invalid(self, now: Optional[float] = None) -> None:
        """Count a state that could not even be read (a malformed message, a NaN) arriving at `now`."""
        self.received += 1
        self.rejected["invalid"] += 1
        if now is not None:
            self._rejections.append((now, "invalid"))

    def _reason(self, state: CarState, now: float) -> Optional[str]:
        c = self.config
        if not state.is_finite():
            return "invalid"
        if self.car and state.car_id and state.car_id != self.car:
            return "another car"
        age = now - state.stamp
        if age > c.max_age:
            return "too old"
        if age < -c.max_future:
            return "from the future"
        last = self._last
        if last is not None and not self.stale(now):
            elapsed = max(state.stamp - last.stamp, 0.0)
            distance = float(np.hypot(state.state[0] - last.state[0], state.state[1] - last.state[1]))
            if distance > c.max_speed * elapsed + c.jump_margin:
                return "jump"
        return None

    def _accept(self, state: CarState, now: float) -> None:
        self.accepted += 1
        self._last = state
        self._last_accepted_at = now
        self._latencies.append(now - state.stamp)
        self._arrivals.append(now)

    def stale(self, now: float) -> bool:
        return now - self._last_accepted_at > self.config.stale_after

    def status(self, now: float) -> ExchangeStatus:
        latencies = np.array(self._latencies) if self._latencies else np.array([math.nan])
        recent = [t for t in self._arrivals if now - 1.0 < t <= now]
        recent_rejected: Dict[str, int] = {}
        for arrival, reason in self._rejections:
            if now - RECENT < arrival <= now:
                recent_rejected[reason] = recent_rejected.get(reason, 0) + 1
        return ExchangeStatus(self.received, self.accepted, dict(self.rejected), self.stale(now),
                              now - self._last_accepted_at, float(np.mean(latencies)),
                              float(np.max(latencies)), float(len(recent)), self.clock_restarts, recent_rejected)
