"""Degraded modes of a car's MPCC loop: what it plans against, how fast it may go, when it stops.

ROS-free; `mpcc_node` feeds it its inputs and asks it, every control tick, what to do
(`ControlSupervisor.decide`) and, after the solve, whether the command may be used
(`ControlSupervisor.judge`). The car never races blind:

Opponent (`OpponentWatch`). The other car's predicted distribution (the ego's predictor, or
for the OV the EV's plan) is used while it is younger than `prediction_timeout`. Without one,
a fresh state of the other car (the state exchange's) stands in: a constant-velocity rollout
along the track whose position sigma grows along the horizon (`cav_sigma` + `cav_growth` t):
WARN, "conservative follow". Without either, the last known distribution is kept as a *ghost*:
its mean where it predicted the car (held at its last step), its sigma growing with the time
since the input stopped being fresh (`growth` m/s, at most `max_sigma`, never over this car): WARN, ERROR after
`error_after` s, and after `stop_after` s the car brakes to a stop. Inputs stamped more than
`max_future` s ahead of the clock (skew) or jumping impossibly far (`jump_speed`, `jump_margin`)
are refused and count as missing. While the obstacle is degraded (a stand-in or a ghost) the
speed limit is `near_speed` whenever it is within `near_distance` ahead along the track; before
any opponent input at all it is `near_speed` everywhere (where the other car is, is unknown).

Solver. `failure_run` failed solves in a row become a safe stop (ERROR) that lasts until
`recover_after` good solves in a row. Solves go on during it, so that the car knows when the
solver works again, and every `failure_run` failures the controller is told to start cold
(`reset_due`): the shifted plan of a failed solve is a poor guess, and a loaded CPU that made
one solve overrun its time cap would otherwise keep failing on it.

Overrun. A cycle overruns when its command goes out more than one control period after the
stamp of the own state it was planned from (a slow solve, a late tick, a starved estimator),
or when that state was already older than `late_input` at the solve. Above
`overrun_share` of the last `overrun_window` cycles, the speed limit falls linearly down to
`overrun_speed_factor` of itself (all cycles late), and the diagnostics say so (WARN).

Several other cars (`ControlSupervisor(opponents=...)`, the multi-opponent race): one watch per
car, each as above; the MPCC gets the list of their distributions, the speed limit is the lowest
any of them sets, the level the highest, the planned stop is due when any watch's is, and the
mode reported is the most degraded view (fresh, stand-in, ghost, unseen in that order).
`watch_only` narrows the cars taken into account (the EV plans against the OVs it predicts,
those within its prediction radius) while every watch keeps taking its inputs.

Clock jumps. `restart(jump, now)` forgets the inputs, runs and overruns, and the diagnostics say
"clock jumped" (WARN) for JUMP_REPORT s of the new clock.

Stops. A planned stop is the MPCC itself braking along the track (speed limit `crawl_speed`,
so it keeps steering through a curve) and, once slower than `crawl_speed` + `CRAWL_MARGIN`, the
safe stop that holds the car. A safe stop commands braking with the steering held.
"""
import math
from dataclasses import dataclass, replace
from typing import Any, Dict, Iterable, List, Optional, Sequence, Tuple

import numpy as np

from ..config_files import check_positive_fields, dataclass_from_dict
from ..errors import InputError
from ..timing import OverrunMonitor
from ..track import Track
from ..trajectory import TrajectoryDistribution

OK, WARN, ERROR = 0, 1, 2          # the levels of diagnostic_msgs/DiagnosticStatus
LEVEL_NAMES = ("OK", "WARN", "ERROR")
CRAWL_MARGIN = 0.1                 # m/s above crawl_speed at which a planned stop hands over to the safe stop
JUMP_REPORT = 1.0                  # s a clock jump stays in the diagnostics

FRESH, STAND_IN, GHOST, UNSEEN = "prediction", "stand-in", "ghost", "unseen"
DEGRADATION = (FRESH, STAND_IN, GHOST, UNSEEN)  # the view kinds, least degraded first


@dataclass(frozen=True)
class DegradedConfig:
    """The numbers of the degraded modes (config/nodes.yaml: mpcc_node.degraded); see the module docstring."""

    prediction_timeout: float   # s: an older prediction (plan) of the other car is not used as is
    state_timeout: float        # s: an older state of the other car does not make the stand-in
    max_future: float           # s: an input stamped further ahead of this clock is refused
    jump_speed: float           # m/s: a prediction whose position moved faster is refused ...
    jump_margin: float          # m    ... beyond this margin
    cav_sigma: float            # m: position sigma of the stand-in at its first step
    cav_growth: float           # m/s: growth of the stand-in's sigma along its horizon
    growth: float               # m/s: growth of a ghost's sigma with the age of the input
    max_sigma: float            # m: the largest sigma added to a ghost
    clearance: float            # m: a ghost's k-sigma stays this far inside the distance to this car
    error_after: float          # s without any usable opponent input: ERROR
    stop_after: float           # s without any usable opponent input: brake to a stop
    near_distance: float        # m ahead along the track where a degraded obstacle lowers the speed limit
    near_speed: float           # m/s: that speed limit
    failure_run: int            # failed solves in a row that become a safe stop
    recover_after: int          # good solves in a row that end it
    overrun_window: int         # control cycles over which overruns are counted
    overrun_share: float        # share of overruns above which the speed limit falls
    overrun_speed_factor: float  # speed-limit factor when every recent cycle overran
    late_input: float           # s: an own state older than this at the solve counts as an overrun
    crawl_speed: float          # m/s: a planned stop brakes to this, then the safe stop holds the car

    @classmethod
    def from_dict(cls, data: Any, where: str) -> "DegradedConfig":
        config = dataclass_from_dict(cls, data, where, required=True)
        check_positive_fields(config, where)
        for name in ("overrun_share", "overrun_speed_factor"):
            if getattr(config, name) > 1.0:
                raise InputError("%s: %s must be at most 1, got %r" % (where, name, getattr(config, name)))
        if config.stop_after < config.error_after:
            raise InputError("%s: stop_after (%g) must not come before error_after (%g)"
                             % (where, config.stop_after, config.error_after))
        return config


@dataclass
class ObstacleView:
    """What the MPCC plans against this tick, and what the operator is told about it."""

    distribution: Optional[TrajectoryDistribution]
    kind: str          # FRESH, STAND_IN, GHOST or UNSEEN
    age: float         # s since the newest usable input (0 for FRESH from a fresh prediction)
    level: int
    message: str
    stop: bool = False  # the planned stop is due (no usable input for stop_after s)


def cav_along_track(track: Track, s: float, e_lat: float, e_psi: float, speed: float, stamp: float, dt: float,
                    horizon: int, sigma0: float, growth: float, name: str) -> TrajectoryDistribution:
    """A constant-speed rollout along the track (e_lat and e_psi held) with a circular sigma growing
    linearly along the horizon: the stand-in for a missing prediction."""
    t = dt * np.arange(1, horizon + 1)
    s_k = track.wrap(s + max(speed, 0.0) * t)
    e_lat_k = np.full(horizon, e_lat)
    e_psi_k = np.full(horizon, e_psi)
    x, y, psi = track.to_cartesian(s_k, e_lat_k, e_psi_k)
    variance = (sigma0 + growth * t) ** 2
    frenet_cov = np.zeros((horizon, 4, 4))
    frenet_cov[:, 0, 0] = frenet_cov[:, 1, 1] = variance
    xy_cov = variance[:, None, None] * np.eye(2)[None]
    frenet = np.column_stack([s_k, e_lat_k, e_psi_k, np.full(horizon, speed)])
    return TrajectoryDistribution(name, float(stamp), float(dt), frenet, frenet_cov,
                                  np.column_stack([x, y]), np.asarray(psi, dtype=float), xy_cov)


def held_distribution(track: Track, source: TrajectoryDistribution, stamp: float, dt: float, horizon: int,
                      extra_sigma: float, name: str) -> TrajectoryDistribution:
    """`source` at stamp + dt * (1..horizon), held at its first and last steps outside them, its
    position variance raised by extra_sigma^2 (a ghost of an input that has stopped coming)."""
    steps = source.stamp + source.dt * np.arange(1, source.horizon + 1)
    times = np.clip(stamp + dt * np.arange(1, horizon + 1), steps[0], steps[-1])

    def at(values):
        values = np.asarray(values, dtype=float)
        flat = values.reshape(values.shape[0], -1)
        return np.column_stack([np.interp(times, steps, flat[:, i]) for i in range(flat.shape[1])]).reshape(
            (horizon,) + values.shape[1:])

    frenet = source.frenet_mean.copy()
    frenet[:, 0] = track.unwrap(frenet[:, 0])
    frenet = at(frenet)
    frenet[:, 0] = track.wrap(frenet[:, 0])
    psi = at(np.unwrap(source.psi))
    xy_cov = at(source.xy_cov) + extra_sigma ** 2 * np.eye(2)[None]
    frenet_cov = at(source.frenet_cov)
    frenet_cov[:, 0, 0] += extra_sigma ** 2
    frenet_cov[:, 1, 1] += extra_sigma ** 2
    return TrajectoryDistribution(name, float(stamp), float(dt), frenet, frenet_cov, at(source.xy_mean), psi, xy_cov)


def _position_at(distribution: TrajectoryDistribution, t: float) -> np.ndarray:
    steps = distribution.stamp + distribution.dt * np.arange(1, distribution.horizon + 1)
    return np.array([np.interp(t, steps, distribution.xy_mean[:, i]) for i in range(2)])


class OpponentWatch:
    """The other car as this car's MPCC may plan against it; see the module docstring."""

    def __init__(self, config: DegradedConfig, track: Track, horizon: int, dt: float):
        self.config = config
        self.track = track
        self.horizon = int(horizon)
        self.dt = float(dt)
        self.refused = {"from the future": 0, "jump": 0}
        self.restart()

    def restart(self) -> None:
        """Forget every input (the clock jumped; a new race)."""
        self.prediction: Optional[TrajectoryDistribution] = None
        self.state = None              # the newest CarState of the other car
        self.last_refusal: Optional[str] = None

    def add_prediction(self, prediction: TrajectoryDistribution, now: float) -> Optional[str]:
        """Take a prediction (plan) of the other car; the reason when it is refused."""
        c = self.config
        reason = None
        if prediction.stamp - now > c.max_future:
            reason = "from the future"
        elif self.prediction is not None and prediction.stamp > self.prediction.stamp:
            elapsed = prediction.stamp - self.prediction.stamp
            before = _position_at(self.prediction, prediction.stamp + prediction.dt)
            moved = float(np.hypot(*(prediction.xy_mean[0] - before)))
            if moved > c.jump_speed * elapsed + c.jump_margin:
                reason = "jump"
        if reason is not None:
            self.refused[reason] += 1
            self.last_refusal = "prediction %s" % reason
            return reason
        if self.prediction is None or prediction.stamp >= self.prediction.stamp - c.max_future:
            self.prediction = prediction
        return None

    def add_state(self, state, now: float) -> Optional[str]:
        """Take a state (vehicle_state.CarState) of the other car; the reason when it is refused."""
        if state.stamp - now > self.config.max_future:
            self.refused["from the future"] += 1
            self.last_refusal = "state from the future"
            return "from the future"
        if self.state is None or state.stamp >= self.state.stamp:
            self.state = state
        return None

    def _stand_in(self, state, stamp: float, name: str) -> TrajectoryDistribution:
        c = self.config
        return cav_along_track(self.track, state.s, state.e_lat, state.e_psi, float(state.state[3]), stamp,
                               self.dt, self.horizon, c.cav_sigma, c.cav_growth, name)

    def view(self, now: float, own_xy=None, k_sigma: float = 2.0) -> ObstacleView:
        """What to plan against at `now`; `own_xy` keeps a ghost from growing over this car."""
        c = self.config
        prediction, state = self.prediction, self.state
        prediction_age = math.inf if prediction is None else now - prediction.stamp
        state_age = math.inf if state is None else now - state.stamp
        if prediction is not None and -c.max_future <= prediction_age <= c.prediction_timeout:
            return ObstacleView(prediction, FRESH, max(prediction_age, 0.0), OK,
                                "opponent input from %s" % prediction.predictor)
        missing = ("no prediction" if prediction is None else "prediction %.2f s old" % prediction_age)
        if state is not None and -c.max_future <= state_age <= c.state_timeout:
            stand_in = self._stand_in(state, now, "cav_stand_in")
            return ObstacleView(stand_in, STAND_IN, max(state_age, 0.0), WARN,
                                "%s: CAV from the opponent's state, conservative follow" % missing)
        if prediction is None and state is None:
            return ObstacleView(None, UNSEEN, math.inf, WARN, "no opponent input yet: speed limited")
        # a ghost of the newest input: the prediction, or a stand-in made from the state when that is newer
        if prediction is None or (state is not None and state.stamp > prediction.stamp):
            source, age, fresh_for = self._stand_in(state, state.stamp, "cav_stand_in"), state_age, c.state_timeout
        else:
            source, age, fresh_for = prediction, prediction_age, c.prediction_timeout
        age = max(age, 0.0)
        # it grows from the moment the input stopped being fresh, so that the obstacle does not jump
        extra = min(c.growth * max(age - fresh_for, 0.0), c.max_sigma)
        if own_xy is not None and k_sigma > 0.0:
            position = _position_at(source, now + self.dt)
            distance = float(np.hypot(*(np.asarray(own_xy, dtype=float)[:2] - position)))
            extra = min(extra, max(distance - c.clearance, 0.0) / k_sigma)
        ghost = held_distribution(self.track, source, now, self.dt, self.horizon, extra, "ghost")
        stop = age >= c.stop_after
        level = ERROR if age >= c.error_after else WARN
        what = "opponent input lost for %.2f s (%s, opponent state %s): last known obstacle, sigma +%.2f m" % (
            age, missing, "none" if state is None else "%.2f s old" % state_age, extra)
        if stop:
            what += "; stopping"
        return ObstacleView(ghost, GHOST, age, level, what, stop)


@dataclass
class Decision:
    """What the control loop does this tick."""

    action: str                          # "solve", or "safe_stop" (nothing to solve from)
    opponent: Any                        # the distribution planned against (several cars: a list of them)
    speed_limit: float                   # m/s for this solve
    level: int
    message: str
    hold: Optional[str] = None           # solve, but command the safe stop: "failure run" or "stopped"


def _most_degraded(views: List[Tuple[Optional[str], ObstacleView]]) -> Optional[ObstacleView]:
    """The view of several cars' that the mode reports: the most degraded one, stopping when any does."""
    if not views:
        return None
    worst = max((view for _, view in views), key=lambda view: DEGRADATION.index(view.kind))
    return replace(worst, stop=any(view.stop for _, view in views))


class ControlSupervisor:
    """The degraded modes of one car's control loop (module docstring): the opponent watches, the
    failure run, the overruns, the own state's age, the planned and the safe stop.

    `opponents`: the names of the other cars, one watch each (none or one name: the one watch of a
    head-to-head race, `opponent`, which takes every input)."""

    def __init__(self, config: DegradedConfig, track: Track, horizon: int, dt: float, period: float,
                 state_timeout: float, uses_opponent: bool = True, opponents: Sequence[str] = ()):
        self.config = config
        self.track = track
        self.period = float(period)
        self.state_timeout = float(state_timeout)
        self.uses_opponent = bool(uses_opponent)
        names: List[Optional[str]] = list(opponents) if len(opponents) > 1 else [next(iter(opponents), None)]
        self.watches: Dict[Optional[str], OpponentWatch] = {name: OpponentWatch(config, track, horizon, dt)
                                                            for name in names}
        self.opponent = self.watches[names[0]]  # the first (in a head-to-head race the only) watch
        self.watched: Optional[set] = None      # the cars taken into account (None: every one)
        self.overruns = OverrunMonitor(period, config.overrun_window)
        self.failures_in_a_row = 0
        self.good_in_a_row = 0
        self.failed = False                  # in the safe stop of a failure run
        self.reset_due = False               # the controller should forget its plan and start cold
        self.failure_runs = 0
        self.safe_stops = 0                  # ticks that commanded a safe stop
        self.planned_stops = 0
        self.stopping = False
        self.view: Optional[ObstacleView] = None
        self.views: Dict[Optional[str], ObstacleView] = {}  # car -> its view at the last decision (those watched)
        self.level, self.message = WARN, "starting"
        self.clock_jumps = 0
        self._jump: Optional[Tuple[float, float]] = None   # (size, new-clock time) of the newest jump

    def restart(self, jump: Optional[float] = None, now: Optional[float] = None) -> None:
        """After a clock jump (of `jump` s, seen at `now`): forget inputs, runs and overruns (the
        counts of the run stay) and report the jump for a while."""
        if jump is not None and now is not None:
            self.clock_jumps += 1
            self._jump = (float(jump), float(now))
        for watch in self.watches.values():
            watch.restart()
        self.overruns.clear()
        self.failures_in_a_row = self.good_in_a_row = 0
        self.failed = self.stopping = False

    def watch(self, car: Optional[str] = None) -> OpponentWatch:
        """The watch of the other car `car` (with one watch, that one whatever `car` says)."""
        if len(self.watches) == 1:
            return self.opponent
        if car not in self.watches:
            raise InputError("no watch of car %r; the other cars are %s" % (car, ", ".join(map(str, self.watches))))
        return self.watches[car]

    def watch_only(self, cars: Optional[Iterable[str]]) -> None:
        """Take only `cars` into account from the next decision (None: every other car again)."""
        self.watched = None if cars is None else set(cars)

    def refused(self) -> Dict[str, int]:
        """The inputs refused by every watch, by reason."""
        counts: Dict[str, int] = {}
        for watch in self.watches.values():
            for reason, count in watch.refused.items():
                counts[reason] = counts.get(reason, 0) + count
        return counts

    def _views(self, now: float, own_xy, k_sigma: float) -> List[Tuple[Optional[str], ObstacleView]]:
        """(car, view) of every watch taken into account at `now`."""
        return [(car, watch.view(now, own_xy, k_sigma)) for car, watch in self.watches.items()
                if self.watched is None or car in self.watched]

    def speed_factor(self) -> float:
        """The overrun slow-down: 1 up to overrun_share of late cycles, down to overrun_speed_factor at all."""
        c = self.config
        share = self.overruns.fraction
        if share <= c.overrun_share:
            return 1.0
        return 1.0 - (1.0 - c.overrun_speed_factor) * (share - c.overrun_share) / max(1.0 - c.overrun_share, 1e-9)

    def decide(self, now: float, own, speed_limit: float, k_sigma: float) -> Decision:
        """The tick's decision from the own state (a CarState or None) at `now`; `speed_limit` and
        `k_sigma` are the MPCC config's."""
        c = self.config
        if own is None:
            return self._decided(Decision("safe_stop", None, 0.0, ERROR, "safe stop: no own state"))
        age = now - own.stamp
        if age > self.state_timeout:
            return self._decided(Decision("safe_stop", None, 0.0, ERROR, "safe stop: own state %.2f s old" % age))
        if age < -c.max_future:
            return self._decided(Decision("safe_stop", None, 0.0, ERROR,
                                          "safe stop: own state %.2f s in the future (clock skew or jump)" % -age))
        level, notes = OK, []
        limit = float(speed_limit)
        opponent = None
        stopping = False
        if self.uses_opponent:
            views = self._views(now, own.state[:2], k_sigma)
            self.view = _most_degraded(views)
            self.views = dict(views)
            several = len(self.watches) > 1
            if several:
                opponent = [view.distribution for _, view in views if view.distribution is not None]
            elif views:
                opponent = views[0][1].distribution
            for car, view in views:
                level = max(level, view.level)
                if view.kind != FRESH:
                    notes.append("%s: %s" % (car, view.message) if several else view.message)
                    if view.kind == UNSEEN or self._near(own, view.distribution):
                        limit = min(limit, c.near_speed)
                if view.stop:
                    limit = min(limit, c.crawl_speed)
                    stopping = True
        if stopping and not self.stopping:
            self.planned_stops += 1
        self.stopping = stopping
        if self._jump is not None and 0.0 <= now - self._jump[1] <= JUMP_REPORT:
            level = max(level, WARN)
            notes.append("the clock jumped by %+.2f s %.1f s ago: inputs restarted" % (self._jump[0],
                                                                                    now - self._jump[1]))
        factor = self.speed_factor()
        if factor < 1.0:
            level = max(level, WARN)
            limit *= factor
            notes.append("%.0f %% of the recent cycles overran the %.0f ms period: speed limit x%.2f"
                         % (100.0 * self.overruns.fraction, 1e3 * self.period, factor))
        hold = None
        if self.failed:
            hold = "failure run"
            notes.insert(0, "safe stop after a run of %d failed solves (%d good in a row of %d needed)" % (
                c.failure_run, self.good_in_a_row, c.recover_after))
        elif stopping and float(own.state[3]) < c.crawl_speed + CRAWL_MARGIN:
            hold = "stopped"
            notes.insert(0, "stopped")
        if hold is not None:
            level = ERROR
        return self._decided(Decision("solve", opponent, limit, level, "; ".join(notes) if notes else "solving",
                                      hold))

    def _decided(self, decision: Decision) -> Decision:
        self.level, self.message = decision.level, decision.message
        if decision.action == "safe_stop" or decision.hold:
            self.safe_stops += 1
        return decision

    def _near(self, own, distribution: Optional[TrajectoryDistribution]) -> bool:
        """Whether the obstacle's first step is ahead of this car within near_distance (or beside it)."""
        if distribution is None:
            return False
        gap = float(self.track.gap(distribution.frenet_mean[0, 0], own.s))
        return -1.0 <= gap <= self.config.near_distance

    def judge(self, decision: Decision, ok: bool, command, delay: float, input_age: float) -> Optional[str]:
        """After the solve of `decision`: count it (`ok`: the solver's answer was used) and its timing
        (`delay`: s from the own state's stamp to the command; `input_age`: the own state's age at
        the solve, late past late_input). Returns None when the command may be used, else why a
        safe stop goes out instead (the decision's hold, a failure run, a non-finite command)."""
        c = self.config
        self.overruns.add(self.period * 2.0 if input_age > c.late_input else delay)
        if ok:
            self.failures_in_a_row = 0
            self.reset_due = False
            self.good_in_a_row += 1
            if self.failed and self.good_in_a_row >= c.recover_after:
                self.failed = False
        else:
            self.good_in_a_row = 0
            self.failures_in_a_row += 1
            self.reset_due = self.failures_in_a_row % c.failure_run == 0
            if self.failures_in_a_row >= c.failure_run and not self.failed:
                self.failed = True
                self.failure_runs += 1
                self.safe_stops += decision.hold is None
                self.level = ERROR
                self.message = "safe stop: %d failed solves in a row" % self.failures_in_a_row + (
                    "; " + decision.message if decision.message != "solving" else "")
        if not np.all(np.isfinite(np.asarray(command, dtype=float))):
            self.level, self.message = ERROR, "safe stop: the MPCC's command is not finite"
            return "non-finite command"
        if self.failed:
            return "failure run"
        return decision.hold
