"""A steppable race of the EV against one or more OVs: the world, each car's senses and each
car's control loop.

`RaceSession(config, parts).reset(seed)` places the cars on the seeded grid and draws the race's
plant, driver, sensor noise and links (`session.profiles`); each `step()` is one control period
and returns False once the race is over; `outcome()` gives the result and the log. The headless
race (`kmdkl-racing race`), `generate`, `evaluate` and the benchmarks all race through it.

Cars are a list of roles (`CarParts`): the EV (role `ego`, the predictor's car) and each OV (role
`opponent`, its policy's MPCC; `ov`, then `ov2`, `ov3`, ... for `RaceConfig.opponents`, each
planning against every other car, the EV predicting each within `prediction_radius`). Each is
driven by `session.control_loop.CarControlLoop`, the loop mpcc_node runs, with mpcc_node's settings
(config/nodes.yaml): the degraded modes, failure runs, overruns and the solver judgement act in the
experiment as on the car. The EV's predictor runs as predictor_node runs it (config/nodes.yaml
predictor_node): at `prediction_rate`, CAV standing in while an input is older than
`state_timeout`, no prediction while one is older than `lost_after`.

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

Several OVs (`RaceConfig.opponents`; cars `ov`, `ov2`, ... in grid order, the EV starting
last): each OV has its own policy, driver draw (`profiles.drawn_driver` keyed by its number, the
first OV's the draw of a head-to-head race), estimator and exchanged state, and its loop plans
against every other car (the EV and the other OVs) as the one OV plans against the EV: their
plans in the ideal profile, otherwise their exchanged states as CAV rollouts; an aggressive OV's
blocking follows the nearest car behind it (`control.MPCCController`). Each car's MPCC is compiled
with a slot per other car, at most its `obstacle.max_obstacles` (the nearest are avoided). The EV
predicts each OV within `RaceConfig.prediction_radius` along the track with a predictor of its
own (its own online recalibration), from the EV's and that OV's states only (the other OVs are
not in its interaction features), several in range in one batched pass of the model
(`online.predict_guarded`), and its loop plans against those predictions; an OV out of
range is neither predicted nor planned against. Policy switches are the first OV's; one `+close`
(`PolicySwitch.when_close`) waits for a tick on which the OV's view puts another car close behind it.

Prediction: the history holds the last M = `predictor.history_length` Frenet states of both cars
as the EV had them, spaced by the predictor's dt, `ev_plan` the EV's latest plan and `ov_plan` the
OV's own latest plan (for NMPC(GT)), both re-timed with `align_plan`. A recalibrated predictor is
given every new OV state the EV learns to score its matured steps. The result scores the
predictions against the OV's true position (`prediction_scores`).
"""
import functools
import math
import time
from dataclasses import asdict, dataclass, field, replace
from typing import Dict, List, Optional, Sequence, Tuple, Union

import numpy as np

from ..control import MPCCConfig, MPCCController
from ..control.degraded import DegradedConfig
from ..control.policies import policy_name
from ..errors import InputError
from ..paths import config_path
from ..release import VERSION
from ..prediction.base import InteractionHistory
from ..prediction.online import GuardedPredictor, predict_guarded
from ..ros.params import node_settings
from ..timing import overruns, summary_ms
from ..track import Track
from ..trajectory import TrajectoryDistribution, align_plan
from ..vehicle import VehicleParams
from ..vehicle_state import EV, OV, CarState
from ..sim.overtake import OvertakeDetector
from ..sim.world import World
from .config import RaceConfig, close_behind, in_prediction_range, input_age, starting_states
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


@dataclass
class _Opponent:
    """What the race keeps of one OV beside its car: its number on the grid, its drawn driver, the
    EV's predictor of it (with its own recalibration state), the EV's overtakes of it, and what the
    EV last learnt and predicted of it."""

    name: str
    index: int
    predictor: GuardedPredictor
    overtakes: OvertakeDetector
    driver: Dict[str, float] = field(default_factory=dict)
    observed: Optional[float] = None   # stamp of the last state of it given to the recalibrator
    prediction: Optional[TrajectoryDistribution] = None
    in_range: bool = True              # within the EV's prediction radius


class RaceSession:
    """One race, stepped a control period at a time; see the module docstring."""

    def __init__(self, config: RaceConfig, track: Track, params: VehicleParams, cars: List[CarParts],
                 predictor: Union[GuardedPredictor, Sequence[GuardedPredictor]], cav, settings: LoopSettings,
                 exchange=None):
        """`cars`: the EV's parts first, then each OV's in grid order; `predictor`: the EV's
        predictor of the OV (several OVs: one per OV, in the same order); `cav`: the CAV predictor a
        car that knows the other only by its state plans against; `exchange`: state_exchange's
        checks (None: read from config/nodes.yaml when the profile exchanges states)."""
        self.config = config
        self.track = track
        self.params = params
        self.cars = {car.name: car for car in cars}
        self.opponent_names = [car.name for car in cars if car.name != EV]
        predictors = [predictor] if isinstance(predictor, GuardedPredictor) else list(predictor)
        if len(predictors) != len(self.opponent_names):
            raise InputError("a race of %d OVs needs as many predictors, got %d"
                             % (len(self.opponent_names), len(predictors)))
        self.predictors = dict(zip(self.opponent_names, predictors))
        self.predictor = predictors[0]  # the first OV's
        self.cav = cav
        self.settings = settings
        self.exchange = exchange
        self.done = True

    @property
    def several(self) -> bool:
        """Whether the race has more than one OV."""
        return len(self.opponent_names) > 1

    # ------------------------------------------------------------------ set-up
    def reset(self, seed: Optional[int] = None) -> None:
        """Start the race `seed` (default: the config's) from its grid."""
        config = self.config if seed is None else replace(self.config, seed=int(seed))
        config.validate()
        self.config = config
        self.wall_start = time.perf_counter()
        ev = self.cars[EV]
        ev.controller.config = ev.nominal
        self.opponents: Dict[str, _Opponent] = {}
        for index, name in enumerate(self.opponent_names):
            ov = self.cars[name]
            ov.controller.config, driver = drawn_driver(config.simulation, ov.nominal, config.seed, index)
            self.opponents[name] = _Opponent(name, index, self.predictors[name], OvertakeDetector(config.overtake_hold),
                                             driver)
        self.reactions: Dict[bool, MPCCConfig] = {}  # near an OV or not -> the EV's config while reacting
        for predictor in self.predictors.values():
            predictor.predictor.reset(config.seed)
        period = 1.0 / config.control_rate
        s = self.settings
        self.loops = {name: CarControlLoop(car.controller, s.degraded, period, s.state_timeout, s.safe_stop_force,
                                           self.cav, [other for other in self.cars if other != name])
                      for name, car in self.cars.items()}
        for loop in self.loops.values():
            loop.restart()
        rng = np.random.default_rng(config.seed)
        self.start_states, self.start_progress = starting_states(self.track, config.start, rng, self.params,
                                                                 len(self.opponent_names))
        self.world, self.drawn, self.senses = self._world(config)
        self.recorder = _Recorder(self.opponent_names, seen=not config.simulation.ideal)
        self.history_stride = max(int(round(self.predictor.predictor.dt * config.control_rate)), 1)
        self.max_ticks = int(math.ceil(config.time_limit * config.control_rate - 1e-9))
        self.tick_index = 0
        self.predictions_lost = 0        # prediction periods without a prediction (an input lost), all OVs'
        self.plans: Dict[str, Optional[TrajectoryDistribution]] = dict.fromkeys(self.cars)  # published plans
        self.results = dict.fromkeys(self.cars)  # each car's MPCCResult of the previous period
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
        self._due_switches(now, None)
        senses = self.senses
        self.recorder.add_state(world, now)
        own = {name: senses.own_state(name, now) for name in self.cars}
        seen_by_ev = {name: senses.other_state(EV, now, sender=name) for name in self.opponent_names}
        seen_by = {name: {other: senses.other_state(name, now, delay=opponent.driver.get("reaction_delay", 0.0),
                                                    sender=other) for other in self.cars if other != name}
                   for name, opponent in self.opponents.items()}
        if self.pending_switches and self.pending_switches[0].when_close:  # as the OV's own loop sees the others
            self._due_switches(now, own[OV] is not None and any(
                close_behind(self.track, own[OV].s, None if state is None else state.s)
                for state in seen_by[OV].values()))
        self.recorder.add_seen(now, own, seen_by_ev, seen_by[OV][EV])
        with world.sealed("a car's control loop"):
            steps = {EV: self._ego_software(now, own[EV], seen_by_ev)}
            for name in self.opponent_names:
                steps[name] = self._opponent_software(name, now, own[name], seen_by[name])
        for name, step in steps.items():
            solve_time = 0.0 if step.result is None else step.result.solve_time
            senses.command(name, now, step.command, solve_time)
            self.results[name] = step.result
            self.plans[name] = self._plan(step)
        self.recorder.add_decision(world, steps, {name: car.controller.config.horizon
                                                  for name, car in self.cars.items()})
        if self.several:
            self.recorder.add_ranges(self.opponents)
        for name, opponent in self.opponents.items():
            opponent.overtakes.update(now, world.progress(EV) - world.progress(name))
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

    def _ego_software(self, now: float, own, seen: Dict[str, Optional[CarState]]) -> LoopStep:
        """The EV's predictors and control loop at `now`, from its own estimate and each OV as received."""
        loop, config = self.loops[EV], self.config
        for name, opponent in self.opponents.items():
            ov_seen = seen[name]
            if ov_seen is not None and (opponent.observed is None or ov_seen.stamp > opponent.observed):
                opponent.predictor.observe(ov_seen.stamp, ov_seen.state[:2])  # what the EV learnt of the OV
                opponent.observed = ov_seen.stamp
                loop.add_state(ov_seen, now, name)
        if self.several:
            self._update_ranges(own, seen)
        if self.tick_index % config.controls_per_prediction == 0:
            self._predict(now, own, seen)
        watched = [opponent for opponent in self.opponents.values() if opponent.in_range]
        reaction = config.ood_reaction
        reacting = bool(reaction.active and any(opponent.prediction is not None and opponent.prediction.ood_flag
                                                for opponent in watched))
        ev = self.cars[EV]
        wanted = ev.nominal
        if reacting:
            near = own is not None and any(
                seen[opponent.name] is not None
                and abs(self.track.gap(seen[opponent.name].s, own.s)) <= reaction.near for opponent in watched)
            if near not in self.reactions:
                self.reactions[near] = reaction.applied(ev.nominal, near)
            wanted = self.reactions[near]
        if ev.controller.config is not wanted:
            ev.controller.config = wanted
        self.recorder.reacting.append(reacting)
        return loop.tick(now, own, self._sent_at(now))

    def _update_ranges(self, own, seen: Dict[str, Optional[CarState]]) -> None:
        """Which OVs the EV predicts and plans against: those within the prediction radius along the
        track, by its own estimate and the OV's newest state; one of unknown position counts as in range
        (the EV's loop treats it as unseen), and without an own estimate the last decision holds."""
        if own is None:
            return
        radius = self.config.prediction_radius
        for name, opponent in self.opponents.items():
            state = seen[name]
            opponent.in_range = in_prediction_range(self.track, own.s, None if state is None else state.s, radius)
        self.loops[EV].watch_only([name for name, opponent in self.opponents.items() if opponent.in_range])

    def _predict(self, now: float, own, seen: Dict[str, Optional[CarState]]) -> None:
        """One prediction period of every OV in range, as predictor_node runs it; several OVs are
        predicted together (`online.predict_guarded`: one network pass for those of one model)."""
        inputs = []
        for opponent in self.opponents.values():
            entry = self._prediction_input(now, own, seen[opponent.name], opponent) if opponent.in_range else None
            if entry is not None:
                inputs.append((opponent,) + entry)
        outcomes = predict_guarded([entry[0].predictor for entry in inputs], [entry[1] for entry in inputs],
                                   [entry[2] for entry in inputs])
        for (opponent, _history, _stale), (prediction, fallback_reason) in zip(inputs, outcomes):
            self.recorder.add_prediction(opponent.name, prediction.stamp, prediction, fallback_reason)
            opponent.prediction = prediction
            self.loops[EV].add_prediction(prediction, now, opponent.name)

    def _prediction_input(self, now: float, own, ov_seen, opponent: _Opponent):
        """(history, stale reason or None) of one OV's prediction; None: no prediction (an input
        missing, or lost: counted)."""
        if own is None or ov_seen is None:
            return None
        age = input_age(now, own.stamp, ov_seen.stamp, self.settings.prediction_state_timeout,
                        self.settings.prediction_lost_after)
        if age.lost:
            self.predictions_lost += 1
            return None
        return self._history(ov_seen, opponent), age.stale

    def _opponent_software(self, name: str, now: float, own, seen: Dict[str, Optional[CarState]]) -> LoopStep:
        """OV `name`'s control loop: every other car's plan and state (ideal), or its exchanged state only."""
        loop = self.loops[name]
        for other, state in seen.items():
            if self.config.simulation.ideal:
                if state is not None:
                    loop.add_state(state, now, other)
                if self.plans[other] is not None:
                    loop.add_prediction(self.plans[other], now, other)
            else:
                loop.view_state(state, now, other)
        return loop.tick(now, own, self._sent_at(now))

    def _plan(self, step: LoopStep) -> Optional[TrajectoryDistribution]:
        """The plan a car publishes after a period: that of its solve, when there was one with finite numbers."""
        result = step.result
        if result is None or not (np.all(np.isfinite(result.plan_states)) and np.all(np.isfinite(result.plan_frenet))):
            return None
        return result.as_distribution(self.track)

    def _history(self, ov_seen, opponent: _Opponent) -> InteractionHistory:
        """The input of the EV's predictor of `opponent`: the EV and that OV (the paper's interaction
        features; the other OVs are not in it), stamped with the time of the OV state it starts from
        (a received state is tens of ms old: its steps 1..N are counted from then, as on the car)."""
        recorder, predictor, stride = self.recorder, opponent.predictor.predictor, self.history_stride
        ev_views, ov_views = recorder.view_frenet[EV], recorder.view_frenet[opponent.name]
        last = len(recorder.t) - 1
        rows = [last - stride * k for k in reversed(range(predictor.history_length)) if last - stride * k >= 0]
        if recorder.seen:  # the window stops at the first tick without both views (before the first pose)
            missing = [i for i in rows if not (np.all(np.isfinite(ev_views[i])) and np.all(np.isfinite(ov_views[i])))]
            rows = [i for i in rows if not missing or i > missing[-1]]

        def plan(result):
            if result is None:
                return None
            return align_plan(self.track, result.stamp, result.dt, result.plan_frenet, ov_seen.stamp,
                              predictor.horizon, predictor.dt)

        return InteractionHistory(
            stamp=ov_seen.stamp,
            ev_frenet=np.array([ev_views[i] for i in rows]),
            ov_frenet=np.array([ov_views[i] for i in rows]),
            ov_state=ov_seen.state, ev_plan=plan(self.results[EV]), ov_plan=plan(self.results[opponent.name]))

    def _due_switches(self, now: float, close: Optional[bool]) -> None:
        """Make the first OV's switches that are due at `now` (`PolicySwitch.due`; `close`: whether a car
        is close behind it, None before its view of this period: a switch waiting for one waits)."""
        while self.pending_switches and self.pending_switches[0].due(now, close):
            self._switch(self.pending_switches.pop(0).policy, now)

    def _switch(self, policy: str, now: float) -> None:
        """The first OV drives `policy` from now: its numbers, with its driver drawn for this race's seed."""
        ov = self.cars[OV]
        ov.controller.config, self.opponents[OV].driver = drawn_driver(self.config.simulation, ov.switches[policy],
                                                                       self.config.seed)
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
        log = self.recorder.arrays(world, {name: opponent.overtakes for name, opponent in self.opponents.items()})
        result = self._result(log, time.perf_counter() - self.wall_start)
        result.update(prediction_scores(self.track, log, self.predictor.predictor.dt,
                                        self.predictor.calibration_status()))
        result["policy_switches"] = ood_flag_delays(log, self.switched,
                                                    self.predictor.calibration_status() is not None, self.track)
        result["ood_reaction"] = dict(asdict(config.ood_reaction),
                                      fraction=float(np.mean(log["ev_ood_reaction"])) if len(log["t"]) else 0.0)
        if not config.simulation.ideal:
            result.update(realism_summary(config, self.drawn, log, self.senses))
            result["driver"] = self.opponents[OV].driver or None
            if self.senses.channels is not None:  # per accepted message, for latency distributions
                log["ov_recv_latency"] = np.array(self.senses.channel(EV, OV).latencies)
                log["ev_recv_latency"] = np.array(self.senses.channel(OV, EV).latencies)
                for name in self.opponent_names[1:]:
                    log["%s_recv_latency" % name] = np.array(self.senses.channel(EV, name).latencies)
        result["opponents"] = [self._opponent_result(opponent, log) for opponent in self.opponents.values()]
        return RaceOutcome(RaceResult.from_dict(result, "race %d" % config.seed), log)

    def _opponent_result(self, opponent: _Opponent, log) -> dict:
        """result.json's entry of one OV: its policy, the EV's collisions with it and overtakes of it,
        and the EV's predictions of it scored against its true positions."""
        world, name = self.world, opponent.name
        episodes = [e for e in world.episodes if set(e.cars) == {EV, name}]
        scores = prediction_scores(self.track, opponent_log(log, name), opponent.predictor.predictor.dt,
                                   opponent.predictor.calibration_status())
        return {"car": name, "policy": policy_name(self.config.policies[opponent.index]),
                "collisions_major": sum(1 for e in episodes if e.major),
                "collisions_minor": sum(1 for e in episodes if not e.major),
                "overtaken": len(opponent.overtakes.overtakes), "laps_completed": world.laps(name),
                "left_track": world.left_track(name), "driver": opponent.driver or None,
                "predictions": int(len(log[prediction_key(name, "pred_t")])),
                "predictor_fallbacks": int(np.sum(log[prediction_key(name, "pred_fallback")])),
                "prediction_coverage_1sigma": scores["prediction_coverage_1sigma"],
                "prediction_coverage_2sigma": scores["prediction_coverage_2sigma"],
                "prediction_coverage_band_2sigma": scores["prediction_coverage_band_2sigma"]}

    def _result(self, log, wall_time: float) -> dict:
        config, world = self.config, self.world
        episodes = [e.to_dict() for e in world.episodes]
        solve_times = {name: log["%s_solve_time" % name][np.isfinite(log["%s_solve_time" % name])]
                       for name in self.cars}
        loops = {name: loop.summary() for name, loop in self.loops.items()}
        overtake_times = sorted(t for opponent in self.opponents.values() for t in opponent.overtakes.overtakes)
        period = 1.0 / config.control_rate
        missed = {"%s_mpcc" % name: overruns(solve_times[name], period) for name in self.cars}
        missed["prediction"] = overruns(log["pred_time"], 1.0 / config.prediction_rate)
        for name in self.opponent_names[1:]:
            missed["%s_prediction" % name] = overruns(log[prediction_key(name, "pred_time")],
                                                      1.0 / config.prediction_rate)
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
            "overtakes": len(overtake_times),
            "overtake_times": overtake_times,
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
            "missed_periods": missed,
            "predictions": int(len(log["pred_t"])),
            "predictions_lost": self.predictions_lost,
            "predictor_fallbacks": int(np.sum(log["pred_fallback"])),
            "predictor_fallback_reasons": dict(self.recorder.fallback_reasons[OV]),
            "duration_s": float(world.time),
            "wall_time_s": float(wall_time),
            "start": {name: {"progress": float(self.start_progress[name]),
                             "state": [float(v) for v in self.start_states[name]]} for name in self.cars},
            "ev_final_position": 1 + sum(int(world.progress(name) > world.progress(EV))
                                         for name in self.opponent_names),
        }


def prediction_key(name: str, key: str) -> str:
    """The log key of the EV's predictions of OV `name`: `key` (e.g. `pred_t`) for the first OV,
    `<name>_<key>` (`ov2_pred_t`) for the others."""
    return key if name == OV else "%s_%s" % (name, key)


PREDICTION_KEYS = ("pred_t", "pred_fallback", "pred_time", "pred_frenet_mean", "pred_frenet_cov", "pred_xy_mean",
                   "pred_xy_cov", "pred_psi", "pred_covariance_scale", "pred_one_sigma_scale", "pred_ood_score",
                   "pred_ood_flag")


def opponent_log(log: Dict[str, np.ndarray], name: str) -> Dict[str, np.ndarray]:
    """The race log as if OV `name` were the only OV (its states and the EV's predictions of it under
    the first OV's keys), for the scores made for one OV (`session.scores`)."""
    if name == OV:
        return log
    view = {key: values for key, values in log.items() if key not in PREDICTION_KEYS}
    view.update(ov_state=log["%s_state" % name], ov_frenet=log["%s_frenet" % name])
    view.update((key, log[prediction_key(name, key)]) for key in PREDICTION_KEYS if prediction_key(name, key) in log)
    return view


def _state_or_nan(state) -> np.ndarray:
    return np.full(6, math.nan) if state is None else np.asarray(state.state, dtype=float)


def _frenet_or_nan(state) -> np.ndarray:
    if state is None:
        return np.full(4, math.nan)
    return np.array([state.s, state.e_lat, state.e_psi, state.state[3]], dtype=float)


class _Recorder:
    """Accumulates the per-tick and per-prediction rows of the race log.

    Per car (prefix `ev`, `ov`, `ov2`, ...) its true state, Frenet pose, progress, lap, command, solve
    and mode; per OV the EV's predictions of it (`prediction_key`) and, per tick, the index of the
    newest one. With `seen` (every profile but ideal) it also keeps what the cars' software was
    given: each car's own estimate (`<car>_est_*`), each OV's state as the EV received it
    (`<ov>_recv_*`: the predictor's input) and the EV's state as the first OV received it
    (`ev_recv_*`), NaN while there is none; the predictor's histories are built from these
    (`view_frenet`). Without it the views are the true states and the log is what it was before
    profiles. With several OVs, `<ov>_in_range` says per tick whether the EV predicted each.
    """

    def __init__(self, opponents: Sequence[str], seen: bool = False):
        self.opponents = list(opponents)
        self.t: List[float] = []
        self.frenet: Dict[str, List[np.ndarray]] = {name: [] for name in [EV] + self.opponents}
        self.seen = seen
        self.view_frenet = {name: [] for name in self.frenet} if seen else self.frenet
        self.rows: Dict[str, list] = {}
        self.predictions: Dict[str, list] = {}
        self.fallback_reasons: Dict[str, Dict[str, int]] = {name: {} for name in self.opponents}
        self.reacting: List[bool] = []  # per tick: the EV reacted to the OOD flag

    def add_seen(self, now: float, own: Dict[str, Optional[CarState]], recv: Dict[str, Optional[CarState]],
                 ev_recv: Optional[CarState]) -> None:
        """`own`: each car's own estimate; `recv`: each OV as the EV received it; `ev_recv`: the EV as
        the first OV received it."""
        if not self.seen:
            return
        self.view_frenet[EV].append(_frenet_or_nan(own[EV]))
        self._append(self.rows, ev_est_state=_state_or_nan(own[EV]), ev_est_frenet=self.view_frenet[EV][-1],
                     ev_recv_state=_state_or_nan(ev_recv), ev_recv_stamp=math.nan if ev_recv is None else ev_recv.stamp)
        for name in self.opponents:
            self.view_frenet[name].append(_frenet_or_nan(recv[name]))
            self._append(self.rows, **{"%s_est_state" % name: _state_or_nan(own[name]),
                                       "%s_est_frenet" % name: _frenet_or_nan(own[name]),
                                       "%s_recv_state" % name: _state_or_nan(recv[name]),
                                       "%s_recv_frenet" % name: self.view_frenet[name][-1],
                                       "%s_recv_stamp" % name: math.nan if recv[name] is None else recv[name].stamp})

    def _append(self, table: Dict[str, list], **values) -> None:
        for key, value in values.items():
            table.setdefault(key, []).append(value)

    def add_state(self, world: World, now: float) -> None:
        self.t.append(now)
        for name, rows in self.frenet.items():
            rows.append(world.frenet(name))
            self._append(self.rows, **{"%s_state" % name: world.state(name), "%s_progress" % name: world.progress(name),
                                       "%s_lap" % name: world.laps(name)})
        for name in self.opponents:
            self._append(self.rows, **{prediction_key(name, "prediction_index"):
                                       len(self.predictions.get(prediction_key(name, "pred_t"), [])) - 1})

    def add_ranges(self, opponents) -> None:
        """Per OV (`session.race._Opponent`): whether the EV predicts it this tick."""
        for name, opponent in opponents.items():
            self._append(self.rows, **{"%s_in_range" % name: opponent.in_range})

    def add_prediction(self, name: str, stamp: float, prediction: TrajectoryDistribution,
                       fallback_reason: Optional[str]) -> None:
        """One prediction of OV `name`; `pred_t` is its stamp (the time of the OV state it starts from)."""
        key = functools.partial(prediction_key, name)
        self.rows[key("prediction_index")][-1] = len(self.predictions.get(key("pred_t"), []))
        if fallback_reason is not None:
            reasons = self.fallback_reasons[name]
            reasons[fallback_reason] = reasons.get(fallback_reason, 0) + 1
        scale = (np.ones(prediction.horizon) if prediction.covariance_scale is None
                 else np.asarray(prediction.covariance_scale, dtype=float))
        self._append(self.predictions, **{
            key("pred_t"): stamp, key("pred_fallback"): fallback_reason is not None,
            key("pred_time"): prediction.computation_time,
            key("pred_frenet_mean"): prediction.frenet_mean, key("pred_frenet_cov"): prediction.frenet_cov,
            key("pred_xy_mean"): prediction.xy_mean, key("pred_xy_cov"): prediction.xy_cov,
            key("pred_psi"): prediction.psi, key("pred_covariance_scale"): scale,
            key("pred_one_sigma_scale"): prediction.one_sigma_scales(),
            key("pred_ood_score"): NOT_SCORED if prediction.ood_score is None else float(prediction.ood_score),
            key("pred_ood_flag"): bool(prediction.ood_flag)})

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

    def arrays(self, world: World, overtakes: Dict[str, OvertakeDetector]) -> Dict[str, np.ndarray]:
        """The log; `overtakes`: the EV's overtake detector of each OV."""
        log = {"t": np.array(self.t, dtype=float), "ev_ood_reaction": np.array(self.reacting, dtype=bool)}
        log.update(("%s_frenet" % name, np.array(rows).reshape(-1, 4)) for name, rows in self.frenet.items())
        for key, values in list(self.rows.items()) + list(self.predictions.items()):
            log[key] = np.array(values)
        for name in [EV] + self.opponents:
            log.setdefault("%s_solve_time" % name, np.zeros(0))
            log.setdefault("%s_solve_ok" % name, np.zeros(0, dtype=bool))
        for name in self.opponents:
            key = functools.partial(prediction_key, name)
            for what in ("pred_t", "pred_time", "pred_ood_score"):
                log.setdefault(key(what), np.zeros(0))
            for what, shape in (("pred_xy_mean", (0, 0, 2)), ("pred_xy_cov", (0, 0, 2, 2)),
                                ("pred_covariance_scale", (0, 0)), ("pred_one_sigma_scale", (0, 0))):
                log.setdefault(key(what), np.zeros(shape))
            for what in ("pred_fallback", "pred_ood_flag"):
                log.setdefault(key(what), np.zeros(0, dtype=bool))
        times = log["t"]
        episodes = world.episodes
        log["collision_t"] = np.array([e.start_time for e in episodes], dtype=float)
        log["collision_xy"] = np.array([e.point for e in episodes], dtype=float).reshape(-1, 2)
        log["collision_major"] = np.array([e.major for e in episodes], dtype=bool)
        passed = sorted((t, name) for name, detector in overtakes.items() for t in detector.overtakes)
        overtake_times = [t for t, _ in passed]
        indices = np.clip(np.searchsorted(times, overtake_times), 0, max(len(times) - 1, 0))
        log["overtake_t"] = np.array(overtake_times, dtype=float)
        log["overtake_xy"] = (log["ev_state"][indices, :2] if len(overtake_times) else np.zeros((0, 2)))
        if len(overtakes) > 1:
            log["overtake_car"] = np.array([name for _, name in passed], dtype=str)
        return log
