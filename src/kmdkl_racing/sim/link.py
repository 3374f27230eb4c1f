"""A lossy radio link between the cars: each message arrives after its own latency, or not at all.

The state exchange on the cars runs over Wi-Fi: a message takes tens of milliseconds, a few
are lost, and they can arrive out of order. `DelayedLink.send` draws a latency uniformly
from `latency` and drops the message with probability `drop_rate` (seeded), `receive(now)`
returns what has arrived by `now`, in arrival order, with the latency each one had.
"""
import heapq
import itertools
from dataclasses import dataclass
from typing import Any, List, Tuple

import numpy as np

from ..errors import InputError


@dataclass(frozen=True)
class LinkConfig:
    """config/sim.yaml `profiles.<name>.exchange`."""

    enabled: bool
    latency: Tuple[float, float]    # s, [low, high] of the per-message latency
    drop_rate: float                # probability that a message is lost
    publish_rate: float             # Hz at which each car sends its estimated state

    def check(self, where: str) -> None:
        low, high = self.latency
        if not 0.0 <= low <= high:
            raise InputError("%s: latency must be [low, high] with 0 <= low <= high, got %r" % (where, list(self.latency)))
        if not 0.0 <= self.drop_rate < 1.0:
            raise InputError("%s: drop_rate must be in [0, 1), got %r" % (where, self.drop_rate))
        if self.publish_rate <= 0.0:
            raise InputError("%s: publish_rate must be positive, got %r" % (where, self.publish_rate))


class DelayedLink:
    """Messages in flight, ordered by arrival time; ties keep the sending order."""

    def __init__(self, config: LinkConfig, rng: np.random.Generator):
        self.config = config
        self.rng = rng
        self._in_flight: List[Tuple[float, int, float, Any]] = []
        self._order = itertools.count()
        self.sent = 0
        self.dropped = 0

    def send(self, now: float, message: Any) -> None:
        self.sent += 1
        latency = float(self.rng.uniform(*self.config.latency))
        if self.rng.random() < self.config.drop_rate:
            self.dropped += 1
            return
        heapq.heappush(self._in_flight, (now + latency, next(self._order), latency, message))

    def clear(self) -> None:
        """Forget what is in flight (a clock that jumped back: it would arrive on the old clock)."""
        self._in_flight.clear()

    def receive(self, now: float) -> List[Tuple[float, Any]]:
        """(latency, message) of every message that has arrived by `now`, in arrival order."""
        arrived = []
        while self._in_flight and self._in_flight[0][0] <= now + 1e-9:
            _, _, latency, message = heapq.heappop(self._in_flight)
            arrived.append((latency, message))
        return arrived
