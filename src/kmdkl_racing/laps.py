"""Lap timing from a car's stream of states (stamp, s, e_lat, lap count): what `lap_timer` publishes.

Works on any state stream, the estimator's on the real car as well as the simulator's ground
truth. A lap is timed from one lap-line crossing to the next, the crossing time interpolated
between the two states around it (at 100 Hz a crossing is then known to about a millisecond);
the part before the first crossing (the out-lap) is not a lap. mean |e_lat| is over the lap's
states. A lap count that goes down (the car backed over the line, the estimator reset) or a
stamp that goes back (a bag loop, a restarted simulation) ends the lap being timed without a
record; timing starts again at the next crossing.
"""
from dataclasses import dataclass
from typing import List, Optional


@dataclass(frozen=True)
class LapRecord:
    lap: int                 # number of the timed lap, 1 for the first full lap seen
    lap_time: float          # s
    best_lap_time: float     # s, best of the laps timed so far
    mean_abs_e_lat: float    # m, over the lap's states
    end_stamp: float         # s, the crossing that ended it
    laps_timed: int


class LapTimer:
    """Feed it every state with `update`; it returns a LapRecord when a lap ends."""

    def __init__(self, lap_length: float):
        if not lap_length > 0.0:
            raise ValueError("lap_length must be positive, got %r" % lap_length)
        self.lap_length = float(lap_length)
        self.records: List[LapRecord] = []
        self._reset()

    def _reset(self) -> None:
        self._previous = None  # (stamp, s, lap)
        self._lap_start: Optional[float] = None
        self._e_lat_sum = 0.0
        self._samples = 0

    @property
    def best(self) -> Optional[float]:
        return min(r.lap_time for r in self.records) if self.records else None

    def running(self, stamp: float) -> Optional[float]:
        """Seconds into the lap being timed, None before the first crossing."""
        return None if self._lap_start is None else stamp - self._lap_start

    def _crossing_time(self, stamp: float, s: float) -> float:
        t0, s0, _ = self._previous
        travelled = (self.lap_length - s0) + s
        fraction = (self.lap_length - s0) / travelled if travelled > 1e-9 else 1.0
        return t0 + min(max(fraction, 0.0), 1.0) * (stamp - t0)

    def update(self, stamp: float, s: float, e_lat: float, lap: int) -> Optional[LapRecord]:
        record = None
        previous = self._previous
        if previous is not None and (stamp < previous[0] or lap < previous[2]):
            self._reset()  # clock back or lap count back: what is being timed is void
            previous = None
        if previous is not None and lap > previous[2]:
            crossing = self._crossing_time(stamp, s)
            # a lap of no time (the lap count stepped twice at one stamp: a repeated or corrupt state) is void
            if self._lap_start is not None and lap == previous[2] + 1 and self._samples and crossing > self._lap_start:
                lap_time = crossing - self._lap_start
                best = min([lap_time] + [r.lap_time for r in self.records])
                record = LapRecord(len(self.records) + 1, lap_time, best, self._e_lat_sum / self._samples, crossing,
                                   len(self.records) + 1)
                self.records.append(record)
            self._lap_start = crossing
            self._e_lat_sum, self._samples = 0.0, 0
        if self._lap_start is not None:
            self._e_lat_sum += abs(float(e_lat))
            self._samples += 1
        self._previous = (float(stamp), float(s), int(lap))
        return record
