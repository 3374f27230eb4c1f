"""A car's full state as the cars exchange it (the VehicleState message), and its progress along the track.

`ProgressTracker` turns successive map-frame poses into Frenet coordinates that stay on the
same part of the track from one pose to the next (`Track.to_frenet` with `near_s`) and
counts laps: +1 each time the car crosses the lap line (s = 0) forwards, -1 backwards,
never below 0. A car that starts anywhere on the track has lap 0 until it first crosses.
"""
import math
from dataclasses import dataclass, field
from typing import Optional, Tuple

import numpy as np

from .measurements import MAX_MAGNITUDE
from .track import Track


#: The two roles of a head-to-head race: the ego vehicle and the opponent. The keys (and
#: prefixes) of every race log, result and monitor; the cars' ROS names are ros.topics.CARS.
EV, OV = "ev", "ov"


def opponent_names(count: int) -> Tuple[str, ...]:
    """The names of a race's `count` OVs in grid order: `ov` for the first (so a one-opponent race
    keeps its keys), then `ov2`, `ov3`, ... (the prefixes of their log keys)."""
    return tuple(OV if index == 0 else "%s%d" % (OV, index + 1) for index in range(int(count)))


@dataclass
class CarState:
    """[x, y, psi, v_lon, v_lat, w_z] with covariance, Frenet pose and lap count of one car at `stamp`."""

    car_id: str
    stamp: float
    state: np.ndarray                      # (6,)
    s: float = 0.0
    e_lat: float = 0.0
    e_psi: float = 0.0
    lap: int = 0
    covariance: np.ndarray = field(default_factory=lambda: np.zeros((6, 6)))

    @property
    def frenet(self) -> np.ndarray:
        """[s, e_lat, e_psi, v_lon], the feature definition's Frenet state."""
        return np.array([self.s, self.e_lat, self.e_psi, self.state[3]])

    def is_finite(self) -> bool:
        """Finite, and every number but the stamp within measurements.MAX_MAGNITUDE: a larger one is no
        state of a car (a corrupt or hostile message) and overflows the predictors' and the MPCC's maths."""
        values = np.concatenate([np.ravel(self.state), np.ravel(self.covariance), [self.s, self.e_lat, self.e_psi]])
        return bool(math.isfinite(self.stamp) and np.all(np.isfinite(values))
                    and np.all(np.abs(values) <= MAX_MAGNITUDE))


class ProgressTracker:
    """Frenet coordinates of one car's successive poses, with the lap-line crossing count."""

    def __init__(self, track: Track):
        self.track = track
        self._s: Optional[float] = None
        self.lap = 0

    def reset(self) -> None:
        self._s = None
        self.lap = 0

    def update(self, x: float, y: float, psi: float) -> Tuple[float, float, float, int]:
        """(s, e_lat, e_psi, lap) of the pose."""
        near = None if self._s is None else np.array(self._s)
        s, e_lat, e_psi = (float(v) for v in self.track.to_frenet(x, y, psi, near_s=near))
        if self._s is not None:
            step = float(self.track.gap(s, self._s))
            unwrapped = self._s + step
            if unwrapped >= self.track.length:
                self.lap += 1
            elif unwrapped < 0.0:
                self.lap = max(self.lap - 1, 0)
        self._s = s
        return s, e_lat, e_psi, self.lap
