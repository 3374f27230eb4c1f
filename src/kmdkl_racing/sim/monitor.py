"""Following a race from the outside (the ROS race): laps, overtakes, collisions, timings.

The headless race knows everything from its own loop; a race run through roslaunch is
watched by `race_monitor`, which feeds this class the simulator's ground truth, its contact
episodes and the nodes' plans and predictions, and asks it when the race is over. The race
(and its clock) starts when both cars' MPCCs have published a plan: nodes that are still
loading solvers or models do not eat into the race. The
result has the keys of the headless race's result.json, and `log()` the arrays
`session.plot.plot_race` draws: both paths, the collisions and overtakes, and the EV's plans and the
predictions it was given (for the picture of the moment it passed). With `until_overtakes` the race
ends ("overtake") once the EV has completed that many overtakes (`make demo`: the first pass).
"""
from typing import Dict, List, Optional, Sequence

import numpy as np

from ..timing import overruns, summary_ms
from ..track import Track
from ..vehicle_state import EV, OV
from .overtake import OvertakeDetector



def plan_positions(x: Sequence[float], y: Sequence[float]) -> Optional[np.ndarray]:
    """The (N, 2) planned positions of a plan message's x and y (race_monitor's on_plan), None when
    there are none or their lengths disagree (a malformed plan is counted, not drawn)."""
    if len(x) != len(y) or not len(x):
        return None
    return np.column_stack([np.asarray(x, dtype=float), np.asarray(y, dtype=float)])


class RaceMonitor:
    """Accumulates one race's observations; `finished()` says when and why it ended."""

    def __init__(self, track: Track, laps: int, overtake_hold: float = 1.0, stop_on_major: bool = True,
                 labels: Optional[dict] = None, until_overtakes: int = 0):
        self.track = track
        self.laps = int(laps)
        self.until_overtakes = int(until_overtakes)
        self.stop_on_major = stop_on_major
        self.labels = dict(labels or {})
        self.overtakes = OvertakeDetector(overtake_hold)
        self.states: Dict[str, List[np.ndarray]] = {EV: [], OV: []}
        self.stamps: Dict[str, List[float]] = {EV: [], OV: []}
        self.first_lap: Dict[str, Optional[int]] = {EV: None, OV: None}
        self.laps_done = {EV: 0, OV: 0}
        self.progress = {EV: None, OV: None}
        self.left_track = {EV: False, OV: False}
        self.collisions: Dict[int, dict] = {}
        self.plan_times: Dict[str, List[float]] = {EV: [], OV: []}
        self.plan_stamps: Dict[str, List[float]] = {EV: [], OV: []}
        self.plan_fallbacks = {EV: 0, OV: 0}
        self.prediction_times: List[float] = []
        self.prediction_stamps: List[float] = []
        self.prediction_fallbacks = 0
        # what the EV was given and planned: (stamp, xy mean (N, 2), xy covariance (N, 2, 2), 1-sigma scale (N,))
        # per prediction, (stamp, planned xy (N + 1, 2)) per EV plan
        self.predicted: List[tuple] = []
        self.ev_plans: List[tuple] = []
        self.start: Optional[float] = None
        self.now: Optional[float] = None

    @property
    def racing(self) -> bool:
        """The race starts once both MPCCs have planned (until then the simulator holds the cars)."""
        return all(self.plan_stamps[car] for car in (EV, OV))

    def add_truth(self, car: str, stamp: float, state: Sequence[float], s: float, e_lat: float, lap: int) -> None:
        """A ground-truth sample of one car; the EV's samples also drive the overtake detector."""
        if car not in self.states or not self.racing:
            return
        self.start = stamp if self.start is None else self.start
        self.now = stamp if self.now is None else max(self.now, stamp)
        self.states[car].append(np.asarray(state, dtype=float)[:6])
        self.stamps[car].append(float(stamp))
        if self.first_lap[car] is None:
            self.first_lap[car] = int(lap)
        self.laps_done[car] = int(lap) - self.first_lap[car]
        previous = self.progress[car]
        other = self.progress[OV if car == EV else EV]
        if previous is None:  # anchored next to the other car, so that the lap line does not count as a lap
            self.progress[car] = float(s) if other is None else other + float(self.track.gap(s, other))
        else:
            self.progress[car] = previous + float(self.track.gap(s, previous))
        self.left_track[car] |= abs(e_lat) > self.track.width / 2.0
        if car == EV and self.progress[OV] is not None:
            self.overtakes.update(stamp, self.progress[EV] - self.progress[OV])

    def add_collision(self, episode_id: int, stamp: float, cars: Sequence[str], severity: str,
                      reasons: Sequence[str], x: float, y: float) -> None:
        """A contact episode (again when its classification changes: the latest wins)."""
        self.collisions[int(episode_id)] = {"time": float(stamp), "cars": list(cars), "severity": severity,
                                            "reasons": list(reasons), "x": float(x), "y": float(y)}

    def add_plan(self, car: str, stamp: float, solve_time: float, xy: Optional[np.ndarray] = None) -> None:
        """One MPCC solve of `car` (its published plan; the EV's planned positions `xy` kept for the plot)."""
        if car in self.plan_times:
            self.plan_times[car].append(float(solve_time))
            self.plan_stamps[car].append(float(stamp))
            if car == EV and xy is not None:
                self.ev_plans.append((float(stamp), np.asarray(xy, dtype=float)[:, :2]))

    def add_command(self, car: str, fallback: bool) -> None:
        """One command of `car` during the race; fallbacks (solver failure or safe stop) are counted."""
        if car in self.plan_fallbacks and self.racing:
            self.plan_fallbacks[car] += bool(fallback)

    def add_prediction(self, stamp: float, computation_time: float, fallback: bool, xy_mean=None, xy_cov=None,
                       one_sigma_scale=None) -> None:
        """One prediction of the OV; with its mean and covariance of (x, y) per step (and the 1-sigma
        scale of a calibrated one) kept for the plot."""
        self.prediction_times.append(float(computation_time))
        self.prediction_stamps.append(float(stamp))
        self.prediction_fallbacks += bool(fallback)
        if xy_mean is not None and xy_cov is not None:
            mean = np.asarray(xy_mean, dtype=float)
            scale = np.ones(len(mean)) if one_sigma_scale is None else np.asarray(one_sigma_scale, dtype=float)
            self.predicted.append((float(stamp), mean, np.asarray(xy_cov, dtype=float), scale))

    @property
    def duration(self) -> float:
        return 0.0 if self.start is None else float(self.now - self.start)

    def count(self, severity: str) -> int:
        return sum(1 for c in self.collisions.values() if c["severity"] == severity)

    def finished(self) -> Optional[str]:
        """"laps" once the EV completed its laps, "major_collision" at a major one, "overtake" once it
        completed `until_overtakes` overtakes (when asked to), else None."""
        if self.laps_done[EV] >= self.laps:
            return "laps"
        if self.stop_on_major and self.count("major"):
            return "major_collision"
        if self.until_overtakes > 0 and len(self.overtakes.overtakes) >= self.until_overtakes:
            return "overtake"
        return None

    @staticmethod
    def rate(stamps: Sequence[float]) -> Optional[float]:
        """Messages per second of (simulated) time over the span of `stamps`."""
        if len(stamps) < 2 or stamps[-1] <= stamps[0]:
            return None
        return (len(stamps) - 1) / (stamps[-1] - stamps[0])

    def result(self, end_reason: str, periods: Optional[Dict[str, float]] = None) -> dict:
        """The race's summary; `periods` (wall s of the EV's and OV's control period and of the
        prediction period) adds `missed_periods`, the computations that overran them."""
        missed = {} if periods is None else {"missed_periods": {
            "ev_mpcc": overruns(self.plan_times[EV], periods["mpcc"]),
            "ov_mpcc": overruns(self.plan_times[OV], periods["mpcc"]),
            "prediction": overruns(self.prediction_times, periods["prediction"])}}
        return dict(self.labels, **missed,
                    laps=self.laps, end_reason=end_reason, laps_completed=self.laps_done[EV],
                    ov_laps_completed=self.laps_done[OV], overtakes=len(self.overtakes.overtakes),
                    overtake_times=[t - (self.start or 0.0) for t in self.overtakes.overtakes],
                    collisions_minor=self.count("minor"), collisions_major=self.count("major"),
                    collisions=list(self.collisions.values()), ev_left_track=self.left_track[EV],
                    ov_left_track=self.left_track[OV], solve_time_ms=summary_ms(self.plan_times[EV]),
                    ov_solve_time_ms=summary_ms(self.plan_times[OV]),
                    ev_fallback_rate=self.plan_fallbacks[EV] / max(len(self.plan_times[EV]), 1),
                    ov_fallback_rate=self.plan_fallbacks[OV] / max(len(self.plan_times[OV]), 1),
                    prediction_time_ms=summary_ms(self.prediction_times), predictions=len(self.prediction_times),
                    predictor_fallbacks=self.prediction_fallbacks,
                    rates_hz={"ev_plan": self.rate(self.plan_stamps[EV]), "ov_plan": self.rate(self.plan_stamps[OV]),
                              "prediction": self.rate(self.prediction_stamps)},
                    duration_s=self.duration)

    def log(self) -> Dict[str, np.ndarray]:
        """The arrays `session.plot.plot_race` draws."""
        ev = np.array(self.states[EV]).reshape(-1, 6)
        collisions = list(self.collisions.values())
        overtake_xy = []
        for time in self.overtakes.overtakes:
            index = min(int(np.searchsorted(self.stamps[EV], time)), max(len(ev) - 1, 0))
            overtake_xy.append(ev[index, :2])
        return {"ev_state": ev, "ov_state": np.array(self.states[OV]).reshape(-1, 6),
                "collision_xy": np.array([[c["x"], c["y"]] for c in collisions]).reshape(-1, 2),
                "collision_major": np.array([c["severity"] == "major" for c in collisions], dtype=bool),
                "overtake_xy": np.array(overtake_xy).reshape(-1, 2),
                "overtake_t": np.array(self.overtakes.overtakes, dtype=float),
                "ev_t": np.array(self.stamps[EV], dtype=float), "ov_t": np.array(self.stamps[OV], dtype=float),
                "pred_t": np.array([p[0] for p in self.predicted], dtype=float),
                "pred_xy_mean": _stacked([p[1] for p in self.predicted], (0, 2)),
                "pred_xy_cov": _stacked([p[2] for p in self.predicted], (0, 2, 2)),
                "pred_one_sigma_scale": _stacked([p[3] for p in self.predicted], (0,)),
                "ev_plan_t": np.array([p[0] for p in self.ev_plans], dtype=float),
                "ev_plan_xy": [p[1] for p in self.ev_plans]}


def _stacked(arrays: List[np.ndarray], empty_shape: tuple) -> np.ndarray:
    """The arrays stacked (predictions of one horizon), or an empty array of the stack's rank."""
    return np.stack(arrays) if arrays else np.zeros((0,) + empty_shape)
