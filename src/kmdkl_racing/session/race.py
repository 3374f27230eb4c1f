"""A steppable head-to-head race: the world, each car's senses and each car's control loop.

`RaceSession(config, parts).reset(seed)` places the cars on the seeded grid and draws the race's
plant, driver, sensor noise and links (`session.profiles`); each `step()` is one control period
and returns False once the race is over; `outcome()` gives the result and the log. The headless
race (`kmdkl-racing race`), `generate`, `evaluate` and the benchmarks all race through it.

Cars are a list of roles (`CarParts`): the EV (role `ego`, the predictor's car) and the OV (role
`opponent`, its policy's MPCC). Each is driven by `session.control_loop.CarControlLoop`, the loop
mpcc_node runs, with mpcc_node's settings (config/nodes.yaml): the degraded modes, failure runs,
overruns and the solver judgement act in the experiment as on the car. The EV's predictor runs as
predictor_node runs it (config/nodes.yaml predictor_node): at `prediction_rate`, CAV standing in
while an input is older than `state_timeout`, no prediction while one is older than `lost_after`.

Timing (paper Sec. V-A): both loops run at `control_rate` (20 Hz), the predictor at
`prediction_rate` (10 Hz), the physics at the world's step (0.01 s). At each control period both
cars decide simultaneously from what was available at that instant: the predictor first, on the
current states (and the EV's plan of the previous period), then the EV's loop against the newest
prediction and the OV's against what it knows of the EV: the EV's plan of the previous period in
the ideal profile (as over ROS), otherwise only the EV's exchanged state, a reaction delay late,
as a constant-velocity rollout (`cav_view`). Simulated time stands still while they compute, so
the measured solve and prediction times are reported but do not delay the commands (unless the
profile's `actuation.add_solve_time`; the supervisor's overrun check sees the same delay).

Truth: a car's software sees only its senses. While the cars decide, the world is sealed
(`World.sealed`): a read of a true state there raises `errors.TruthLeak`. The truth is read
before (the senses of the ideal profile, the log) and after (scoring: overtakes, collisions,
`prediction_scores`). NMPC(GT)'s privileged input is the OV's own plan (its definition).

Prediction: the history holds the last M = `predictor.history_length` Frenet states of both cars
as the EV had them, spaced by the predictor's dt, `ev_plan` the EV's latest plan and `ov_plan` the
OV's own latest plan (for NMPC(GT)), both re-timed with `align_plan`. A recalibrated predictor is
given every new OV state the EV learns to score its matured steps. The result scores the
predictions against the OV's true position (`prediction_scores`).
"""
import math
import time
from dataclasses import asdict, dataclass, field, replace
from typing import Dict, List, Optional, Tuple

import numpy as np

from ..control import MPCCConfig, MPCCController
from ..control.degraded import DegradedConfig
from ..control.policies import policy_name
from ..paths import config_path
from ..release import VERSION
from ..prediction.base import InteractionHistory
from ..prediction.online import GuardedPredictor
from ..ros.params import node_settings
from ..timing import overruns, summary_ms
from ..track import Track
from ..trajectory import TrajectoryDistribution, align_plan
from ..vehicle import VehicleParams
from ..vehicle_state import EV, OV
from ..sim.overtake import OvertakeDetector
from ..sim.world import World
from .config import RaceConfig, starting_states
from .control_loop import CarControlLoop, LoopStep
from .profiles import drawn_driver, drawn_world
from .result import SCHEMA_VERSION, RaceResult
from .scores import ood_flag_delays, prediction_scores
from .senses import RaceSenses, exchange_checks, observer_configs, realism_summary

NOT_SCORED = -1.0  # log pred_ood_score of a prediction no recalibrator scored (as in TrajectoryPrediction)


@dataclass(frozen=True)
class LoopSettings:
    """The nodes' settings a simulated car runs with (config/nodes.yaml): mpcc_node's degraded
    modes, own-state timeout and safe-stop force, predictor_node's input timeouts."""

    degraded: DegradedConfig
    state_timeout: float
    safe_stop_force: float
    prediction_state_timeout: float
    prediction_lost_after: float

    @classmethod
    def from_nodes_yaml(cls) -> "LoopSettings":
        def defaults(_name, default):
            return default

        mpcc, predictor = node_settings("mpcc_node", defaults), node_settings("predictor_node", defaults)
        return cls(DegradedConfig.from_dict(mpcc.degraded, "config/nodes.yaml: mpcc_node: degraded"),
                   float(mpcc.state_timeout), float(mpcc.safe_stop_force), float(predictor.state_timeout),
                   float(predictor.lost_after))


@dataclass
class CarParts:
    """What a car of a session is built from (the expensive parts, reused from race to race): its
    name, role (`ego` or `opponent`), MPCC controller and the controller's config as its file gives it."""

    name: str
    role: str
    controller: MPCCController
    nominal: MPCCConfig
    switches: Dict[str, MPCCConfig] = field(default_factory=dict)  # policy -> its config, for `RaceConfig.switches`


@dataclass
class RaceOutcome:
    """What a race produced: `result` (result.json) and `log` (name -> numpy array)."""

    result: RaceResult
    log: Dict[str, np.ndarray]


class RaceSession:
    """One race, stepped a control period at a time; see the module docstring."""

    def __init__(self, config: RaceConfig, track: Track, params: VehicleParams, cars: List[CarParts],
                 predictor: GuardedPredictor, cav, settings: LoopSettings, exchange=None):
        """`cars`: the EV's parts first, then the OV's; `cav`: the CAV predictor a car that knows the
        other only by its state plans against; `exchange`: state_exchange's checks (None: read from
        config/nodes.yaml when the profile exchanges states)."""
        self.config = config
        self.track = track
        self.params = params
        self.cars = {car.name: car for car in cars}
        self.predictor = predictor
        self.cav = cav
        self.settings = settings
        self.exchange = exchange
        self.done = True

    # ------------------------------------------------------------------ set-up
    def reset(self, seed: Optional[int] = None) -> None:
        """Start the race `seed` (default: the config's) from its grid."""
        config = self.config if seed is None else replace(self.config, seed=int(seed))
        config.validate()
        self.config = config
        self.wall_start = time.perf_counter()
        ev, ov = self.cars[EV], self.cars[OV]
        ev.controller.config = ev.nominal
        ov_config, self.driver = drawn_driver(config.simulation, ov.nominal, config.seed)
        ov.controller.config = ov_config
        self.reactions: Dict[bool, MPCCConfig] = {}  # near the OV or not -> the EV's config while reacting
        self.predictor.predictor.reset(config.seed)
        period = 1.0 / config.control_rate
        s = self.settings
        self.loops = {name: CarControlLoop(car.controller, s.degraded, period, s.state_timeout, s.safe_stop_force,
                                           self.cav) for name, car in self.cars.items()}
        for loop in self.loops.values():
            loop.restart()
        rng = np.random.default_rng(config.seed)
        self.start_states, self.start_progress = starting_states(self.track, config.start, rng, self.params)
        self.world, self.drawn, self.senses = self._world(config)
        self.recorder = _Recorder(seen=not config.simulation.ideal)
        self.overtakes = OvertakeDetector(config.overtake_hold)
        self.history_stride = max(int(round(self.predictor.predictor.dt * config.control_rate)), 1)
        self.max_ticks = int(math.ceil(config.time_limit * config.control_rate - 1e-9))
        self.tick_index = 0
        self.prediction: Optional[TrajectoryDistribution] = None
        self.predictions_lost = 0        # prediction periods without a prediction (an input lost)
        self.plans: Dict[str, Optional[TrajectoryDistribution]] = dict.fromkeys(self.cars)  # published plans
        self.results = dict.fromkeys(self.cars)  # each car's MPCCResult of the previous period
        self.observed: Optional[float] = None  # stamp of the last OV state given to the recalibrator
        actuation = config.simulation.actuation
        self.waits_for_solve = bool(config.simulation.uses("actuation") and actuation.add_solve_time)
        self.end_reason: Optional[str] = None
        self.pending_switches = list(config.switches)
        self.switched: List[Tuple[float, str]] = []  # (time, policy name) of every switch made
        self.done = False

    def _world(self, config: RaceConfig):
        """The race's world (the drawn plant, process noise), the draw, and its RaceSenses."""
        profile = config.simulation
        world, drawn = drawn_world(self.track, self.params, config.world, profile, config.seed)
        world.reset(self.start_states, progress=self.start_progress)
        estimator_config = sensor_config = None
        if profile.uses("estimation"):
            estimator_config, sensor_config = observer_configs(profile.estimation, config_path)
        checks = self.exchange
        if profile.uses("exchange") and checks is None:
            checks = self.exchange = exchange_checks(node_settings("state_exchange", lambda _name, default: default))
        senses = RaceSenses(world, self.track, profile, config.seed, list(self.cars), estimator_config, sensor_config,
                            checks, motor_gain=1.0 if drawn is None else drawn.motor_gain)
        return world, drawn, senses

    # ------------------------------------------------------------------ stepping
    def step(self) -> bool:
        """One control period; False (and nothing done) once the race is over."""
        if self.done:
            return False
        world, config = self.world, self.config
        if world.laps(EV) >= config.laps:
            return self._finish("laps")
        if config.stop_on_major and world.has_major_collision():
            return self._finish("major_collision")
        if self.tick_index >= self.max_ticks:
            return self._finish("time_limit")
        now = world.time
        while self.pending_switches and now >= self.pending_switches[0].at - 1e-9:
            self._switch(self.pending_switches.pop(0).policy, now)
        senses = self.senses
        self.recorder.add_state(world, now)
        ev_own, ov_own = senses.own_state(EV, now), senses.own_state(OV, now)
        ov_seen = senses.other_state(EV, now)
        ev_seen = senses.other_state(OV, now, delay=self.driver.get("reaction_delay", 0.0))
        self.recorder.add_seen(now, ev_own, ov_own, ov_seen, ev_seen)
        with world.sealed("a car's control loop"):
            steps = {EV: self._ego_software(now, ev_own, ov_seen), OV: self._opponent_software(now, ov_own, ev_seen)}
        for name, step in steps.items():
            solve_time = 0.0 if step.result is None else step.result.solve_time
            senses.command(name, now, step.command, solve_time)
            self.results[name] = step.result
            self.plans[name] = self._plan(step)
        self.recorder.add_decision(world, steps, {name: car.controller.config.horizon
                                                  for name, car in self.cars.items()})
        self.overtakes.update(now, world.progress(EV) - world.progress(OV))
        for _ in range(config.physics_per_control):
            senses.step()
        self.tick_index += 1
        return True

    def run(self) -> RaceOutcome:
        """Step until the race is over; its outcome."""
        while self.step():
            pass
        return self.outcome()

    def _sent_at(self, now: float):
        if self.waits_for_solve:
            return lambda result: now + result.solve_time
        return lambda _result: now

    def _ego_software(self, now: float, own, ov_seen) -> LoopStep:
        """The EV's predictor and control loop at `now`, from its own estimate and the OV as received."""
        loop, config = self.loops[EV], self.config
        if ov_seen is not None and (self.observed is None or ov_seen.stamp > self.observed):
            self.predictor.observe(ov_seen.stamp, ov_seen.state[:2])  # what the EV learnt of the OV
            self.observed = ov_seen.stamp
            loop.add_state(ov_seen, now)
        if self.tick_index % config.controls_per_prediction == 0:
            self._predict(now, own, ov_seen)
        reaction = config.ood_reaction
        reacting = bool(reaction.active and self.prediction is not None and self.prediction.ood_flag)
        ev = self.cars[EV]
        wanted = ev.nominal
        if reacting:
            near = own is not None and ov_seen is not None and abs(self.track.gap(ov_seen.s, own.s)) <= reaction.near
            if near not in self.reactions:
                self.reactions[near] = reaction.applied(ev.nominal, near)
            wanted = self.reactions[near]
        if ev.controller.config is not wanted:
            ev.controller.config = wanted
        self.recorder.reacting.append(reacting)
        return loop.tick(now, own, self._sent_at(now))

    def _predict(self, now: float, own, ov_seen) -> None:
        """One prediction period, as predictor_node runs it."""
        if own is None or ov_seen is None:
            return
        s = self.settings
        ages = {"own": now - own.stamp, "opponent": now - ov_seen.stamp}
        oldest = max(ages, key=ages.get)
        if ages[oldest] > s.prediction_lost_after:
            self.predictions_lost += 1
            return
        stale = "%s state %.2f s old" % (oldest, ages[oldest]) if ages[oldest] > s.prediction_state_timeout else None
        history = self._history(ov_seen)
        prediction, fallback_reason = self.predictor.predict(history, stale=stale)
        self.recorder.add_prediction(prediction.stamp, prediction, fallback_reason)
        self.prediction = prediction
        self.loops[EV].add_prediction(prediction, now)

    def _opponent_software(self, now: float, own, ev_seen) -> LoopStep:
        """The OV's control loop: the EV's plan and state (ideal), or its exchanged state only."""
        loop = self.loops[OV]
        if self.config.simulation.ideal:
            if ev_seen is not None:
                loop.add_state(ev_seen, now)
            if self.plans[EV] is not None:
                loop.add_prediction(self.plans[EV], now)
        else:
            loop.view_state(ev_seen, now)
        return loop.tick(now, own, self._sent_at(now))

    def _plan(self, step: LoopStep) -> Optional[TrajectoryDistribution]:
        """The plan a car publishes after a period: that of its solve, when there was one with finite numbers."""
        result = step.result
        if result is None or not (np.all(np.isfinite(result.plan_states)) and np.all(np.isfinite(result.plan_frenet))):
            return None
        return result.as_distribution(self.track)

    def _history(self, ov_seen) -> InteractionHistory:
        """The predictor's input, stamped with the time of the OV state it starts from (a received
        state is tens of ms old: its steps 1..N are counted from then, as on the car)."""
        recorder, predictor, stride = self.recorder, self.predictor.predictor, self.history_stride
        last = len(recorder.t) - 1
        rows = [last - stride * k for k in reversed(range(predictor.history_length)) if last - stride * k >= 0]
        if recorder.seen:  # the window stops at the first tick without both views (before the first pose)
            missing = [i for i in rows if not (np.all(np.isfinite(recorder.view_ev_frenet[i]))
                                               and np.all(np.isfinite(recorder.view_ov_frenet[i])))]
            rows = [i for i in rows if not missing or i > missing[-1]]

        def plan(result):
            if result is None:
                return None
            return align_plan(self.track, result.stamp, result.dt, result.plan_frenet, ov_seen.stamp,
                              predictor.horizon, predictor.dt)

        return InteractionHistory(
            stamp=ov_seen.stamp,
            ev_frenet=np.array([recorder.view_ev_frenet[i] for i in rows]),
            ov_frenet=np.array([recorder.view_ov_frenet[i] for i in rows]),
            ov_state=ov_seen.state, ev_plan=plan(self.results[EV]), ov_plan=plan(self.results[OV]))

    def _switch(self, policy: str, now: float) -> None:
        """The OV drives `policy` from now: its numbers, with its driver drawn for this race's seed."""
        ov = self.cars[OV]
        ov.controller.config, self.driver = drawn_driver(self.config.simulation, ov.switches[policy], self.config.seed)
        self.switched.append((now, policy_name(policy)))

    def _finish(self, reason: str) -> bool:
        self.end_reason = reason
        self.done = True
        self.cars[EV].controller.config = self.cars[EV].nominal
        return False

    # ------------------------------------------------------------------ the result
    def outcome(self) -> RaceOutcome:
        """The finished race's result and log."""
        config, world = self.config, self.world
        log = self.recorder.arrays(world, self.overtakes)
        result = self._result(log, time.perf_counter() - self.wall_start)
        result.update(prediction_scores(self.track, log, self.predictor.predictor.dt,
                                        self.predictor.calibration_status()))
        result["policy_switches"] = ood_flag_delays(log, self.switched,
                                                    self.predictor.calibration_status() is not None)
        result["ood_reaction"] = dict(asdict(config.ood_reaction),
                                      fraction=float(np.mean(log["ev_ood_reaction"])) if len(log["t"]) else 0.0)
        if not config.simulation.ideal:
            result.update(realism_summary(config, self.drawn, log, self.senses))
            result["driver"] = self.driver or None
            if self.senses.channels is not None:  # per accepted message, for latency distributions
                log["ov_recv_latency"] = np.array(self.senses.channels[EV].latencies)
                log["ev_recv_latency"] = np.array(self.senses.channels[OV].latencies)
        return RaceOutcome(RaceResult.from_dict(result, "race %d" % config.seed), log)

    def _result(self, log, wall_time: float) -> dict:
        config, world, overtakes = self.config, self.world, self.overtakes
        episodes = [e.to_dict() for e in world.episodes]
        solve_times = {name: log["%s_solve_time" % name][np.isfinite(log["%s_solve_time" % name])]
                       for name in self.cars}
        loops = {name: loop.summary() for name, loop in self.loops.items()}
        return {
            "schema_version": SCHEMA_VERSION,
            "package_version": VERSION,
            "policy": policy_name(config.policy),
            "predictor": config.predictor,
            "seed": config.seed,
            "laps": config.laps,
            "end_reason": self.end_reason,
            "laps_completed": world.laps(EV),
            "ov_laps_completed": world.laps(OV),
            "overtakes": len(overtakes.overtakes),
            "overtake_times": list(overtakes.overtakes),
            "collisions_minor": sum(1 for e in episodes if e["severity"] == "minor"),
            "collisions_major": sum(1 for e in episodes if e["severity"] == "major"),
            "collisions": episodes,
            "ev_left_track": world.left_track(EV),
            "ov_left_track": world.left_track(OV),
            "solve_time_ms": summary_ms(solve_times[EV]),
            "ov_solve_time_ms": summary_ms(solve_times[OV]),
            "ev_fallback_rate": float(np.mean(~log["ev_solve_ok"])) if len(log["t"]) else 0.0,
            "ov_fallback_rate": float(np.mean(~log["ov_solve_ok"])) if len(log["t"]) else 0.0,
            "supervisor": {name: summary["supervisor"] for name, summary in loops.items()},
            "solver": {name: summary["solver"] for name, summary in loops.items()},
            "prediction_time_ms": summary_ms(log["pred_time"]),
            # computations that took longer than their period on this machine (simulated time
            # stands still while they run, so here they cost nothing; on a car they would)
            "missed_periods": {"ev_mpcc": overruns(solve_times[EV], 1.0 / config.control_rate),
                               "ov_mpcc": overruns(solve_times[OV], 1.0 / config.control_rate),
                               "prediction": overruns(log["pred_time"], 1.0 / config.prediction_rate)},
            "predictions": int(len(log["pred_t"])),
            "predictions_lost": self.predictions_lost,
            "predictor_fallbacks": int(np.sum(log["pred_fallback"])),
            "predictor_fallback_reasons": dict(self.recorder.fallback_reasons),
            "duration_s": float(world.time),
            "wall_time_s": float(wall_time),
            "start": {name: {"progress": float(self.start_progress[name]),
                             "state": [float(v) for v in self.start_states[name]]} for name in (EV, OV)},
        }


def _state_or_nan(state) -> np.ndarray:
    return np.full(6, math.nan) if state is None else np.asarray(state.state, dtype=float)


def _frenet_or_nan(state) -> np.ndarray:
    if state is None:
        return np.full(4, math.nan)
    return np.array([state.s, state.e_lat, state.e_psi, state.state[3]], dtype=float)


class _Recorder:
    """Accumulates the per-tick and per-prediction rows of the race log.

    With `seen` (every profile but ideal) it also keeps what the cars' software was given:
    each car's own estimate (`ev_est_*`, `ov_est_*`) and the other car's state as received
    (`ov_recv_*`: the EV's view of the OV, the predictor's input; `ev_recv_*`: the OV's view),
    NaN while there is none; the predictor's history is built from these (`view_*_frenet`).
    Without it the views are the true states and the log is what it was before profiles.
    """

    def __init__(self, seen: bool = False):
        self.t: List[float] = []
        self.ev_frenet: List[np.ndarray] = []
        self.ov_frenet: List[np.ndarray] = []
        self.seen = seen
        self.view_ev_frenet = [] if seen else self.ev_frenet
        self.view_ov_frenet = [] if seen else self.ov_frenet
        self.rows: Dict[str, list] = {}
        self.predictions: Dict[str, list] = {}
        self.fallback_reasons: Dict[str, int] = {}
        self.reacting: List[bool] = []  # per tick: the EV reacted to the OOD flag

    def add_seen(self, now: float, ev_own, ov_own, ov_recv, ev_recv) -> None:
        if not self.seen:
            return
        self.view_ev_frenet.append(_frenet_or_nan(ev_own))
        self.view_ov_frenet.append(_frenet_or_nan(ov_recv))
        self._append(self.rows, ev_est_state=_state_or_nan(ev_own), ov_est_state=_state_or_nan(ov_own),
                     ev_est_frenet=self.view_ev_frenet[-1], ov_est_frenet=_frenet_or_nan(ov_own),
                     ov_recv_state=_state_or_nan(ov_recv), ov_recv_frenet=self.view_ov_frenet[-1],
                     ov_recv_stamp=math.nan if ov_recv is None else ov_recv.stamp,
                     ev_recv_state=_state_or_nan(ev_recv),
                     ev_recv_stamp=math.nan if ev_recv is None else ev_recv.stamp)

    def _append(self, table: Dict[str, list], **values) -> None:
        for key, value in values.items():
            table.setdefault(key, []).append(value)

    def add_state(self, world: World, now: float) -> None:
        self.t.append(now)
        self.ev_frenet.append(world.frenet(EV))
        self.ov_frenet.append(world.frenet(OV))
        self._append(self.rows, ev_state=world.state(EV), ov_state=world.state(OV),
                     ev_progress=world.progress(EV), ov_progress=world.progress(OV),
                     ev_lap=world.laps(EV), ov_lap=world.laps(OV),
                     prediction_index=len(self.predictions.get("pred_t", [])) - 1)

    def add_prediction(self, stamp: float, prediction: TrajectoryDistribution, fallback_reason: Optional[str]) -> None:
        """One prediction; `pred_t` is its stamp (the time of the OV state it starts from)."""
        self.rows["prediction_index"][-1] = len(self.predictions.get("pred_t", []))
        if fallback_reason is not None:
            self.fallback_reasons[fallback_reason] = self.fallback_reasons.get(fallback_reason, 0) + 1
        scale = (np.ones(prediction.horizon) if prediction.covariance_scale is None
                 else np.asarray(prediction.covariance_scale, dtype=float))
        self._append(self.predictions, pred_t=stamp, pred_fallback=fallback_reason is not None,
                     pred_time=prediction.computation_time,
                     pred_frenet_mean=prediction.frenet_mean, pred_frenet_cov=prediction.frenet_cov,
                     pred_xy_mean=prediction.xy_mean, pred_xy_cov=prediction.xy_cov, pred_psi=prediction.psi,
                     pred_covariance_scale=scale, pred_one_sigma_scale=prediction.one_sigma_scales(),
                     pred_ood_score=NOT_SCORED if prediction.ood_score is None else float(prediction.ood_score),
                     pred_ood_flag=bool(prediction.ood_flag))

    def add_decision(self, world: World, steps: Dict[str, LoopStep], horizons: Dict[str, int]) -> None:
        """Each car's period: the command at the wheels, the solve (time and plan NaN, ok False
        where nothing was solved) and the loop's mode."""
        for name, step in steps.items():
            result = step.result
            if result is None:
                states, frenet = np.full((horizons[name] + 1, 6), math.nan), np.full((horizons[name] + 1, 4), math.nan)
            else:
                states, frenet = result.plan_states, result.plan_frenet
            self._append(self.rows, **{"%s_command" % name: world.command(name),
                                       "%s_solve_time" % name: math.nan if result is None else result.solve_time,
                                       "%s_solve_ok" % name: result is not None and result.ok,
                                       "%s_mode" % name: step.mode,
                                       "%s_plan_states" % name: states, "%s_plan_frenet" % name: frenet})

    def arrays(self, world: World, overtakes: OvertakeDetector) -> Dict[str, np.ndarray]:
        log = {"t": np.array(self.t, dtype=float), "ev_frenet": np.array(self.ev_frenet).reshape(-1, 4),
               "ov_frenet": np.array(self.ov_frenet).reshape(-1, 4),
               "ev_ood_reaction": np.array(self.reacting, dtype=bool)}
        for key, values in list(self.rows.items()) + list(self.predictions.items()):
            log[key] = np.array(values)
        for key in ("ev_solve_time", "ov_solve_time", "pred_t", "pred_time", "pred_ood_score"):
            log.setdefault(key, np.zeros(0))
        for key, shape in (("pred_xy_mean", (0, 0, 2)), ("pred_xy_cov", (0, 0, 2, 2)),
                           ("pred_covariance_scale", (0, 0)), ("pred_one_sigma_scale", (0, 0))):
            log.setdefault(key, np.zeros(shape))
        for key in ("ev_solve_ok", "ov_solve_ok", "pred_fallback", "pred_ood_flag"):
            log.setdefault(key, np.zeros(0, dtype=bool))
        times = log["t"]
        episodes = world.episodes
        log["collision_t"] = np.array([e.start_time for e in episodes], dtype=float)
        log["collision_xy"] = np.array([e.point for e in episodes], dtype=float).reshape(-1, 2)
        log["collision_major"] = np.array([e.major for e in episodes], dtype=bool)
        indices = np.clip(np.searchsorted(times, overtakes.overtakes), 0, max(len(times) - 1, 0))
        log["overtake_t"] = np.array(overtakes.overtakes, dtype=float)
        log["overtake_xy"] = (log["ev_state"][indices, :2] if len(overtakes.overtakes)
                              else np.zeros((0, 2)))
        return log
