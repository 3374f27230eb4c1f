"""Following a race from the outside (the ROS race): laps, overtakes, collisions, timings.

The headless race knows everything from its own loop; a race run through roslaunch is
watched by `race_monitor`, which feeds this class the simulator's ground truth, its contact
episodes and the nodes' plans and predictions, and asks it when the race is over. The race
(and its clock) starts when every car's MPCC has published a plan: nodes that are still
loading solvers or models do not eat into the race.

The cars are the EV and one or more OVs (`cars`: their names on the track, as the simulator's
collisions name them, the EV's first); inside they have the headless race's roles, `ev`, then
`ov`, `ov2`, `ov3`, ... in the order given (`vehicle_state.opponent_names`). The result has the
keys of the headless race's result.json, filled as it fills them: `overtakes`, `overtake_times`
and `collisions_*` over every OV (the collisions between OVs too), the `ov_*` keys, `policy`,
`predictions`, `predictor_fallbacks` and `prediction_time_ms` the first OV's, `opponents` one
entry per OV (the EV's overtakes of it, by an overtake detector of its own, its collisions with
the EV, the EV's predictions of it, routed by their car id, scored by `scoring` against its
ground truth) and `ev_final_position` by unwrapped progress. `log()` has the arrays
`session.plot.plot_race` draws, under the headless log's keys: every car's path (`<car>_state`
and its stamps `<car>_t`), the collisions and overtakes, the EV's plans and the predictions it was
given of each OV (the first OV's `pred_*`, the others' `<car>_pred_*`). With `until_overtakes` the
race ends ("overtake") once the EV has completed that many overtakes (`make demo`: the first pass).
"""
from typing import Callable, Dict, List, NamedTuple, Optional, Sequence

import numpy as np

from ..errors import InputError
from ..timing import overruns, summary_ms
from ..track import Track
from ..vehicle_state import EV, OV, opponent_names
from .overtake import OvertakeDetector

# The ROS race's cars by default (ros.topics.CARS, kept equal by a test: sim does not import ros)
HEAD_TO_HEAD = ("ego", "opp")
# A scorer of one OV's predictions (session.scores.prediction_scores: track, log, step dt -> scores;
# race_monitor passes it, as sim does not import session)
Scoring = Callable[[Track, Dict[str, np.ndarray], float], dict]
COVERAGES = ("prediction_coverage_1sigma", "prediction_coverage_2sigma", "prediction_coverage_band_2sigma")


def plan_positions(x: Sequence[float], y: Sequence[float]) -> Optional[np.ndarray]:
    """The (N, 2) planned positions of a plan message's x and y (race_monitor's on_plan), None when
    there are none or their lengths disagree (a malformed plan is counted, not drawn)."""
    if len(x) != len(y) or not len(x):
        return None
    return np.column_stack([np.asarray(x, dtype=float), np.asarray(y, dtype=float)])


def log_key(car: str, key: str) -> str:
    """The log key of what concerns OV `car` (session.race.prediction_key's rule): `key` for the
    first OV, `<car>_<key>` for the others."""
    return key if car == OV else "%s_%s" % (car, key)


class GivenPrediction(NamedTuple):
    """A prediction the EV was given, as drawn and scored: xy mean (N, 2), covariance (N, 2, 2), the
    1-sigma scale per step (N,), whether CAV stood in and the step (s; None: not scored)."""

    stamp: float
    xy_mean: np.ndarray
    xy_cov: np.ndarray
    one_sigma_scale: np.ndarray
    fallback: bool
    dt: Optional[float]


class RaceMonitor:
    """Accumulates one race's observations; `finished()` says when and why it ended."""

    def __init__(self, track: Track, laps: int, overtake_hold: float = 1.0, stop_on_major: bool = True,
                 labels: Optional[dict] = None, until_overtakes: int = 0, cars: Sequence[str] = HEAD_TO_HEAD,
                 policies: Optional[Sequence[str]] = None, scoring: Optional[Scoring] = None):
        """`cars`: the names on the track, the EV's first; `policies`: the OVs' (default: the labels'
        policy for each); without `scoring` the opponents' prediction coverages are None."""
        if len(cars) < 2 or len(set(cars)) != len(cars):
            raise InputError("a race monitor needs the EV and at least one OV, each named once, got %s" % list(cars))
        self.track = track
        self.laps = int(laps)
        self.until_overtakes = int(until_overtakes)
        self.stop_on_major = stop_on_major
        self.labels = dict(labels or {})
        self.names: Dict[str, str] = dict(zip((EV,) + opponent_names(len(cars) - 1), cars))  # role -> name
        self.opponents: List[str] = list(self.names)[1:]
        policies = [self.labels.get("policy", "unknown")] * len(self.opponents) if policies is None else list(policies)
        if len(policies) != len(self.opponents):
            raise InputError("%d OV(s) but %d policies" % (len(self.opponents), len(policies)))
        self.policies = dict(zip(self.opponents, policies))
        self.scoring = scoring
        self.overtakes = {car: OvertakeDetector(overtake_hold) for car in self.opponents}  # the EV's of each OV
        self.states: Dict[str, List[np.ndarray]] = {car: [] for car in self.names}
        self.stamps: Dict[str, List[float]] = {car: [] for car in self.names}
        self.progresses: Dict[str, List[float]] = {car: [] for car in self.names}  # per sample, unwrapped
        self.first_lap: Dict[str, Optional[int]] = dict.fromkeys(self.names)
        self.laps_done = dict.fromkeys(self.names, 0)
        self.progress: Dict[str, Optional[float]] = dict.fromkeys(self.names)
        self.left_track = dict.fromkeys(self.names, False)
        self.collisions: Dict[int, dict] = {}
        self.plan_times: Dict[str, List[float]] = {car: [] for car in self.names}
        self.plan_stamps: Dict[str, List[float]] = {car: [] for car in self.names}
        self.plan_fallbacks = dict.fromkeys(self.names, 0)
        # per OV: the EV's predictions of it (every one counted, those with a shape kept for the plot)
        self.prediction_times: Dict[str, List[float]] = {car: [] for car in self.opponents}
        self.prediction_stamps: Dict[str, List[float]] = {car: [] for car in self.opponents}
        self.prediction_fallbacks = dict.fromkeys(self.opponents, 0)
        self.predicted: Dict[str, List[GivenPrediction]] = {car: [] for car in self.opponents}
        self.ev_plans: List[tuple] = []  # (stamp, planned xy (N + 1, 2)) per EV plan
        self.start: Optional[float] = None
        self.now: Optional[float] = None

    def role_of(self, name: Optional[str]) -> Optional[str]:
        """The role (`ev`, `ov`, `ov2`, ...) of the car named `name` on the track; None: no car of the race."""
        return next((role for role, known in self.names.items() if known == name), None)

    @property
    def racing(self) -> bool:
        """The race starts once every MPCC has planned (until then the simulator holds the cars)."""
        return all(self.plan_stamps[car] for car in self.names)

    def add_truth(self, car: str, stamp: float, state: Sequence[float], s: float, e_lat: float, lap: int) -> None:
        """A ground-truth sample of one car; the EV's samples also drive the overtake detectors."""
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
        if previous is None:  # anchored next to another car, so that the lap line does not count as a lap
            other = next((self.progress[o] for o in self.names if o != car and self.progress[o] is not None), None)
            self.progress[car] = float(s) if other is None else other + float(self.track.gap(s, other))
        else:
            self.progress[car] = previous + float(self.track.gap(s, previous))
        self.progresses[car].append(self.progress[car])
        self.left_track[car] |= abs(e_lat) > self.track.width / 2.0
        if car == EV:
            for opponent, detector in self.overtakes.items():
                if self.progress[opponent] is not None:
                    detector.update(stamp, self.progress[EV] - self.progress[opponent])

    def add_collision(self, episode_id: int, stamp: float, cars: Sequence[str], severity: str,
                      reasons: Sequence[str], x: float, y: float) -> None:
        """A contact episode of two cars named as on the track (again when its classification
        changes: the latest wins)."""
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
                       one_sigma_scale=None, car: str = OV, dt: Optional[float] = None) -> None:
        """One prediction the EV was given of OV `car`; with its mean and covariance of (x, y) per
        step (and the 1-sigma scale of a calibrated one) kept for the plot, and with its step `dt`
        scored against the OV's ground truth; one of a car not in the race is ignored."""
        if car not in self.predicted:
            return
        self.prediction_times[car].append(float(computation_time))
        self.prediction_stamps[car].append(float(stamp))
        self.prediction_fallbacks[car] += bool(fallback)
        if xy_mean is not None and xy_cov is not None:
            mean = np.asarray(xy_mean, dtype=float)
            scale = np.ones(len(mean)) if one_sigma_scale is None else np.asarray(one_sigma_scale, dtype=float)
            self.predicted[car].append(GivenPrediction(float(stamp), mean, np.asarray(xy_cov, dtype=float), scale,
                                                       bool(fallback), None if dt is None else float(dt)))

    @property
    def duration(self) -> float:
        return 0.0 if self.start is None else float(self.now - self.start)

    def count(self, severity: str, cars: Optional[set] = None) -> int:
        """The collisions of `severity`: all, or those between the two cars named `cars`."""
        return sum(1 for c in self.collisions.values()
                   if c["severity"] == severity and (cars is None or set(c["cars"]) == cars))

    def overtake_times(self) -> List[float]:
        """The stamps of the EV's completed overtakes of every OV, in time order."""
        return sorted(t for detector in self.overtakes.values() for t in detector.overtakes)

    def finished(self) -> Optional[str]:
        """"laps" once the EV completed its laps, "major_collision" at a major one, "overtake" once it
        completed `until_overtakes` overtakes (when asked to), else None."""
        if self.laps_done[EV] >= self.laps:
            return "laps"
        if self.stop_on_major and self.count("major"):
            return "major_collision"
        if self.until_overtakes > 0 and len(self.overtake_times()) >= self.until_overtakes:
            return "overtake"
        return None

    @staticmethod
    def rate(stamps: Sequence[float]) -> Optional[float]:
        """Messages per second of (simulated) time over the span of `stamps`."""
        if len(stamps) < 2 or stamps[-1] <= stamps[0]:
            return None
        return (len(stamps) - 1) / (stamps[-1] - stamps[0])

    def final_position(self) -> Optional[int]:
        """The EV's place at the end (1: ahead of every OV) by unwrapped progress; None before it raced."""
        if self.progress[EV] is None:
            return None
        return 1 + sum(int(self.progress[car] is not None and self.progress[car] > self.progress[EV])
                       for car in self.opponents)

    def result(self, end_reason: str, periods: Optional[Dict[str, float]] = None) -> dict:
        """The race's summary; `periods` (wall s of the cars' control period and of the prediction
        period) adds `missed_periods`, the computations that overran them."""
        missed = {}
        if periods is not None:
            missed = {"%s_mpcc" % car: overruns(self.plan_times[car], periods["mpcc"]) for car in self.names}
            missed.update((log_key(car, "prediction"), overruns(self.prediction_times[car], periods["prediction"]))
                          for car in self.opponents)
            missed = {"missed_periods": missed}
        rates = {"%s_plan" % car: self.rate(self.plan_stamps[car]) for car in self.names}
        rates.update((log_key(car, "prediction"), self.rate(self.prediction_stamps[car])) for car in self.opponents)
        return dict(self.labels, **missed,
                    laps=self.laps, end_reason=end_reason, laps_completed=self.laps_done[EV],
                    ov_laps_completed=self.laps_done[OV], overtakes=len(self.overtake_times()),
                    overtake_times=[t - (self.start or 0.0) for t in self.overtake_times()],
                    collisions_minor=self.count("minor"), collisions_major=self.count("major"),
                    collisions=list(self.collisions.values()), ev_left_track=self.left_track[EV],
                    ov_left_track=self.left_track[OV], solve_time_ms=summary_ms(self.plan_times[EV]),
                    ov_solve_time_ms=summary_ms(self.plan_times[OV]),
                    ev_fallback_rate=self.plan_fallbacks[EV] / max(len(self.plan_times[EV]), 1),
                    ov_fallback_rate=self.plan_fallbacks[OV] / max(len(self.plan_times[OV]), 1),
                    prediction_time_ms=summary_ms(self.prediction_times[OV]),
                    predictions=len(self.prediction_times[OV]), predictor_fallbacks=self.prediction_fallbacks[OV],
                    rates_hz=rates, duration_s=self.duration,
                    opponents=[self._opponent_result(car) for car in self.opponents],
                    ev_final_position=self.final_position())

    def _opponent_result(self, car: str) -> dict:
        """result.json's entry of OV `car` (session.result.OpponentResult): its policy, the EV's
        collisions with it and overtakes of it, its laps, and the EV's predictions of it and their scores."""
        pair = {self.names[EV], self.names[car]}
        scores = self._prediction_scores(car)
        return dict({"car": car, "policy": self.policies[car], "collisions_major": self.count("major", pair),
                     "collisions_minor": self.count("minor", pair), "overtaken": len(self.overtakes[car].overtakes),
                     "laps_completed": self.laps_done[car], "left_track": self.left_track[car],
                     "driver": None,  # drawn inside the OV's mpcc_node: the monitor does not see it
                     "predictions": len(self.prediction_times[car]),
                     "predictor_fallbacks": self.prediction_fallbacks[car]},
                    **{key: scores.get(key) for key in COVERAGES})

    def _prediction_scores(self, car: str) -> dict:
        """`scoring` of the EV's predictions of OV `car` made during the race (those of the first
        one's horizon, as a bag's are read) against its ground truth; the gap to the EV for the band
        from their unwrapped progress. The scores kept need no covariance scales or OOD flags: the
        log gives neutral ones."""
        truth_t = np.asarray(self.stamps[car], dtype=float)
        given = [p for p in self.predicted[car] if p.dt is not None and len(truth_t) and p.stamp >= truth_t[0]]
        given = [p for p in given if p.xy_mean.shape == given[0].xy_mean.shape]
        if self.scoring is None or not given:
            return {}
        horizon = len(given[0].xy_mean)
        log = {"t": truth_t, "ov_state": np.array(self.states[car]).reshape(-1, 6),
               "ov_frenet": np.asarray(self.progresses[car], dtype=float)[:, None],
               "pred_t": np.array([p.stamp for p in given]),
               "pred_fallback": np.array([p.fallback for p in given], dtype=bool),
               "pred_xy_mean": np.stack([p.xy_mean for p in given]), "pred_xy_cov": np.stack([p.xy_cov for p in given]),
               "pred_one_sigma_scale": np.stack([p.one_sigma_scale for p in given]),
               "pred_covariance_scale": np.ones((len(given), horizon)),
               "pred_ood_flag": np.zeros(len(given), dtype=bool)}
        if self.stamps[EV]:
            log["ev_frenet"] = np.interp(truth_t, self.stamps[EV], self.progresses[EV])[:, None]
        return self.scoring(self.track, log, float(np.median([p.dt for p in given])))

    def log(self) -> Dict[str, np.ndarray]:
        """The arrays `session.plot.plot_race` draws (the module docstring)."""
        states = {car: np.array(self.states[car]).reshape(-1, 6) for car in self.names}
        collisions = list(self.collisions.values())
        passed = sorted((t, car) for car, detector in self.overtakes.items() for t in detector.overtakes)
        ev = states[EV]
        overtake_xy = [ev[min(int(np.searchsorted(self.stamps[EV], t)), max(len(ev) - 1, 0)), :2] for t, _ in passed]
        log = {"collision_xy": np.array([[c["x"], c["y"]] for c in collisions]).reshape(-1, 2),
               "collision_major": np.array([c["severity"] == "major" for c in collisions], dtype=bool),
               "overtake_xy": np.array(overtake_xy).reshape(-1, 2),
               "overtake_t": np.array([t for t, _ in passed], dtype=float),
               "ev_plan_t": np.array([p[0] for p in self.ev_plans], dtype=float),
               "ev_plan_xy": [p[1] for p in self.ev_plans]}
        for car in self.names:
            log.update({"%s_state" % car: states[car], "%s_t" % car: np.array(self.stamps[car], dtype=float)})
        for car in self.opponents:
            given = self.predicted[car]
            log.update({log_key(car, "pred_t"): np.array([p.stamp for p in given], dtype=float),
                        log_key(car, "pred_xy_mean"): _stacked([p.xy_mean for p in given], (0, 2)),
                        log_key(car, "pred_xy_cov"): _stacked([p.xy_cov for p in given], (0, 2, 2)),
                        log_key(car, "pred_one_sigma_scale"): _stacked([p.one_sigma_scale for p in given], (0,))})
        if len(self.opponents) > 1:
            log["overtake_car"] = np.array([car for _, car in passed], dtype=str)
        return log


def _stacked(arrays: List[np.ndarray], empty_shape: tuple) -> np.ndarray:
    """The arrays stacked (predictions of one horizon), or an empty array of the stack's rank."""
    return np.stack(arrays) if arrays else np.zeros((0,) + empty_shape)
