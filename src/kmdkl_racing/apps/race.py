"""One head-to-head race: EV (MPCC + predictor) against OV (MPCC under a driving policy).

The policy is a shipped policy's name or the path of a policy file (`control.policies`);
results name it by its label (`policy_name`). The settings come from config/sim.yaml.

Timing (paper Sec. V-A): both MPCCs run at `control_rate` (20 Hz), the EV's predictor at
`prediction_rate` (10 Hz), the physics at the world's step (0.01 s). At each control tick
both cars decide simultaneously from what was available at that instant: the predictor
runs first on the current states (and the EV's plan of the previous tick), then the EV
solves against the newest prediction and the OV against the EV's plan of the previous
tick (`result.as_distribution`), as over ROS. Simulated time stands still while they
compute, so the measured solve and prediction times are reported but do not delay the
commands.

Prediction: the `InteractionHistory` holds the last M = `predictor.history_length` Frenet
states of both cars spaced by the predictor's dt, `ev_plan` the EV's latest plan and
`ov_plan` the OV's own latest plan (privileged, for NMPC(GT)), both re-timed with
`align_plan`. The predictor runs inside `prediction.online.GuardedPredictor`, as in the
ROS node: while it is not `ready()` (the first M - 1 prediction steps of a race), or if it
fails, CAV stands in, and the log (`pred_fallback`) and the result
(`predictor_fallback_reasons`) say so. A recalibrated predictor (`calibration` option, see
`prediction.calibration`) is given every new OV state the EV learns (the truth in `ideal`, the
state received over the exchange otherwise) to score its matured steps; the EV plans against
the scaled covariances. The result scores the predictions against the OV's true position
(`prediction_scores`), the log keeps the scales and OOD scores (`pred_covariance_scale`,
`pred_one_sigma_scale`, `pred_ood_score`, `pred_ood_flag`).

Start (seeded by `RaceConfig.seed`, independent of policy and predictor, so every
predictor meets the same grids): the OV anywhere on the lap, the EV a random centreline
gap behind it, each at its own random lateral offset, aligned with the track, moving at a
random moderate speed with the yaw rate of its path; grids whose footprints overlap are
redrawn.

End: after the EV has completed `laps` laps, at the first major collision (when
`stop_on_major`), or at the time limit (`laps * time_limit_per_lap` simulated seconds, or
`max_duration` if that is shorter: a short race for tests and smoke runs).
Overtake: see `sim.overtake.OvertakeDetector`; collisions: see `sim.world`.
"""
import json
import math
import time
from dataclasses import asdict, dataclass, field, fields, replace
from pathlib import Path
from typing import Any, Dict, List, Optional, Tuple

import numpy as np

from ..config_files import dataclass_from_dict, load_yaml
from ..control import MPCCConfig, MPCCController
from ..control.policies import load_policy, policy_file, policy_name
from ..errors import InputError
from ..paths import config_path, default_track_path
from .. import metrics
from ..prediction.base import InteractionHistory
from ..trajectory import TrajectoryDistribution, align_plan
from ..prediction.online import GuardedPredictor
from ..prediction.registry import create_predictor, predictor_names
from ..timing import overruns, summary_ms
from ..track import Track
from ..vehicle import VehicleParams
from ..vehicle_state import EV, OV
from ..sim.collision import footprint_contact
from ..sim.overtake import OvertakeDetector
from ..sim.world import World, WorldConfig
from .scoring import logged_one_sigma_scales
from .realism import (RaceSenses, SimulationProfile, cav_view, drawn_driver, drawn_plant, exchange_checks,
                      observer_configs, profile_named, profiles_from_dict, realism_summary)

MAX_START_DRAWS = 100
NOT_SCORED = -1.0  # log pred_ood_score of a prediction no recalibrator scored (as in TrajectoryPrediction)


@dataclass(frozen=True)
class StartConfig:
    """Ranges [low, high] of the uniformly drawn starting grid (config/sim.yaml `start`, every key required)."""

    gap: Tuple[float, float]
    lateral: Tuple[float, float]
    speed: Tuple[float, float]

    def check(self, where: str) -> None:
        """Raise InputError (naming `where`) for a range whose low end is above its high end."""
        for f in fields(self):
            low, high = getattr(self, f.name)
            if low > high:
                raise InputError("%s: %s must be [low, high] with low <= high, got %r" % (where, f.name, [low, high]))


@dataclass(frozen=True)
class RaceSettings:
    """config/sim.yaml `race` (every key required there; the module docstring explains them)."""

    laps: int
    stop_on_major: bool
    time_limit_per_lap: float
    control_rate: float
    prediction_rate: float
    overtake_hold: float
    ego_mpcc: str
    solver_time_limit: Optional[float]
    profile: str


@dataclass(frozen=True)
class SimulatorFile:
    """config/sim.yaml: the world's physics, the race settings, the starting grid and the
    simulation profiles (`apps.realism.profiles_from_dict` reads them)."""

    world: WorldConfig
    race: RaceSettings
    start: StartConfig
    profiles: Dict[str, Any]


@dataclass(frozen=True)
class OODReaction:
    """How the EV reacts while its prediction's out-of-distribution flag is up (a race choice,
    `RaceConfig.ood_reaction`; `prediction.calibration`): its MPCC keeps `k_sigma` standard
    deviations around the OV instead of its file's, and/or drives at most `speed_limit` m/s
    while the OV is within `near` m of centreline ahead or behind. None: no change (the default:
    no reaction, as config/experiment_ood.yaml chose). The MPCC file's numbers come back when the
    flag drops."""

    k_sigma: Optional[float] = None
    speed_limit: Optional[float] = None
    near: float = 3.0

    @property
    def active(self) -> bool:
        return self.k_sigma is not None or self.speed_limit is not None

    def check(self) -> None:
        for name in ("k_sigma", "speed_limit"):
            value = getattr(self, name)
            if value is not None and (isinstance(value, bool) or not isinstance(value, (int, float)) or value <= 0.0):
                raise InputError("ood_reaction.%s must be a positive number or null, got %r" % (name, value))
        if not self.near > 0.0:
            raise InputError("ood_reaction.near must be positive, got %r" % self.near)

    def applied(self, config, near: bool):
        """The EV's MPCC config while reacting (`near`: the OV is within `near` m)."""
        if self.k_sigma is not None:
            config = replace(config, obstacle=replace(config.obstacle, k_sigma=float(self.k_sigma)))
        if self.speed_limit is not None and near:
            config = replace(config, speed_limit=min(float(self.speed_limit), config.speed_limit))
        return config


@dataclass(frozen=True)
class RaceConfig(RaceSettings):
    """Everything that defines one race; picklable, so a process pool can take it.

    The settings of config/sim.yaml (`RaceSettings`, `world`, `start`, and `simulation`: the
    profile that `profile` names) and the race's own choices, which no YAML sets, so they keep
    defaults here (those of `kmdkl-racing race`): the OV's policy (a shipped name or a policy
    file, see `control.policies`), the EV's predictor, the seed of the grid, max_duration (s, a
    cap for short runs; None: no cap), track_path (None: the shipped track), predictor_options
    (e.g. {"calibration": "none"}), ood_reaction (`OODReaction`; default: none).
    """

    world: WorldConfig
    start: StartConfig
    simulation: SimulationProfile
    policy: str = "aggressive"
    predictor: str = "cav"
    seed: int = 0
    max_duration: Optional[float] = None
    track_path: Optional[str] = None
    predictor_options: Dict = field(default_factory=dict)
    ood_reaction: OODReaction = field(default_factory=OODReaction)

    @classmethod
    def from_yaml(cls, path=None, **choices) -> "RaceConfig":
        """The settings of config/sim.yaml (or `path`) with the race's `choices`, which may also
        override the settings (e.g. laps, or `profile`: one of the file's `profiles`)."""
        path = Path(path) if path else config_path("sim.yaml")
        sim = dataclass_from_dict(SimulatorFile, load_yaml(path, "simulator config"), str(path), required=True)
        sim.world.check("%s: world" % path)
        sim.start.check("%s: start" % path)
        profiles = profiles_from_dict(sim.profiles, "%s: profiles" % path)
        values = dict({f.name: getattr(sim.race, f.name) for f in fields(RaceSettings)}, world=sim.world,
                      start=sim.start)
        values.update(choices)
        config = cls(simulation=profile_named(profiles, values["profile"], path), **values)
        config.validate()
        return config

    def validate(self) -> None:
        """Raise InputError for settings no race can run with (a bad policy file included)."""
        load_policy(self.policy)
        if self.predictor not in predictor_names():
            raise InputError("unknown predictor %r; choose one of %s" % (self.predictor, ", ".join(predictor_names())))
        if self.laps < 1:
            raise InputError("laps must be at least 1, got %r" % self.laps)
        self.ood_reaction.check()
        for name in ("max_duration", "solver_time_limit"):
            value = getattr(self, name)
            if value is not None and (isinstance(value, bool) or not isinstance(value, (int, float)) or value <= 0.0):
                raise InputError("%s must be a positive number of seconds or null, got %r" % (name, value))
        physics_per_control = 1.0 / (self.control_rate * self.world.dt)
        controls_per_prediction = self.control_rate / self.prediction_rate
        for what, ratio in (("the control period / physics step", physics_per_control),
                            ("the prediction period / control period", controls_per_prediction)):
            if ratio < 1.0 - 1e-9 or abs(ratio - round(ratio)) > 1e-6:
                raise InputError("%s must be a whole number, got %.4f (control_rate %g Hz, prediction_rate "
                                 "%g Hz, physics dt %g s)" % (what, ratio, self.control_rate,
                                                              self.prediction_rate, self.world.dt))

    @property
    def time_limit(self) -> float:
        """Simulated seconds after which the race stops: laps x time_limit_per_lap, or max_duration if sooner."""
        limit = self.laps * self.time_limit_per_lap
        return limit if self.max_duration is None else min(limit, self.max_duration)

    @property
    def physics_per_control(self) -> int:
        return int(round(1.0 / (self.control_rate * self.world.dt)))

    @property
    def controls_per_prediction(self) -> int:
        return int(round(self.control_rate / self.prediction_rate))

    def to_dict(self) -> dict:
        return asdict(self)


@dataclass
class RaceOutcome:
    """What a race produced: `result` (the JSON summary) and `log` (name -> numpy array)."""

    result: dict
    log: Dict[str, np.ndarray]


def starting_states(track: Track, start: StartConfig, rng: np.random.Generator,
                    params: VehicleParams) -> Tuple[Dict[str, np.ndarray], Dict[str, float]]:
    """A random grid: car states and unwrapped progress (the EV's is behind the OV's)."""
    for _ in range(MAX_START_DRAWS):
        s_ov = rng.uniform(0.0, track.length)
        gap = rng.uniform(*start.gap)
        lateral = rng.uniform(*start.lateral, size=2)
        speed = rng.uniform(*start.speed, size=2)
        progress = {EV: s_ov - gap, OV: s_ov}
        states = {}
        for index, name in enumerate((EV, OV)):
            s = track.wrap(progress[name])
            x, y, psi = track.to_cartesian(s, lateral[index], 0.0)
            curvature = float(track.curvature(s))
            yaw_rate = speed[index] * curvature / (1.0 - curvature * lateral[index])
            states[name] = np.array([float(x), float(y), float(psi), speed[index], 0.0, yaw_rate])
        if footprint_contact(states[EV], states[OV], params.length, params.width) is None:
            return states, progress
    raise InputError("no starting grid without overlapping cars in %d draws; widen start.gap" % MAX_START_DRAWS)


class Racer:
    """Runs races, keeping the track, controllers and predictors it built for the next race.

    One per process: a parallel runner makes one in each worker so that the MPCC solvers
    are loaded once per process, not once per race.
    """

    def __init__(self):
        self._built: Dict[tuple, object] = {}

    def _get(self, key: tuple, build):
        if key not in self._built:
            self._built[key] = build()
        return self._built[key]

    @staticmethod
    def _track_path(config: RaceConfig) -> str:
        return config.track_path or str(default_track_path())

    def track(self, config: RaceConfig) -> Track:
        path = self._track_path(config)
        return self._get(("track", path), lambda: Track.from_yaml(path))

    def _params(self) -> VehicleParams:
        return self._get(("vehicle",), VehicleParams.from_yaml)

    def _controller(self, config: RaceConfig, car: str, path: Path, read):
        """The MPCC controller of `car` from the config file at `path`, which `read()` checks and reads."""
        track = self.track(config)

        def build():
            mpcc = read()
            if config.solver_time_limit is not None:
                mpcc = replace(mpcc, solver=replace(mpcc.solver, max_wall_time=float(config.solver_time_limit)))
            return MPCCController(track, self._params(), mpcc)

        key = ("mpcc", car, self._track_path(config), str(path.resolve()), config.solver_time_limit)
        controller = self._get(key, build)
        self._get(("nominal",) + key, lambda: controller.config)
        return controller, self._built[("nominal",) + key]

    def _predictor(self, config: RaceConfig) -> GuardedPredictor:
        track = self.track(config)
        options = json.dumps(config.predictor_options, sort_keys=True, default=str)
        return self._get(("predictor", self._track_path(config), config.predictor, options), lambda: GuardedPredictor(
            create_predictor(config.predictor, track, config.predictor_options), track))

    # ------------------------------------------------------------------ the race
    def run(self, config: RaceConfig) -> RaceOutcome:
        config.validate()
        wall_start = time.perf_counter()
        track = self.track(config)
        params = self._params()
        predictor = self._predictor(config)
        ego_path = config_path(config.ego_mpcc)
        ev_ctl, ev_nominal = self._controller(config, EV, ego_path, lambda: MPCCConfig.from_yaml(ego_path))
        if ev_ctl.config is not ev_nominal:  # a reaction of the previous race
            ev_ctl.config = ev_nominal
        reactions = {}  # (reacting near the OV or not) -> the EV's config while reacting
        ov_ctl, ov_nominal = self._controller(config, OV, policy_file(config.policy), lambda: load_policy(config.policy))
        ov_config, driver = drawn_driver(config.simulation, ov_nominal, config.seed)
        if ov_ctl.config is not ov_config:  # a drawn driver, or the nominal one back after it
            ov_ctl.config = ov_config
        predictor.predictor.reset(config.seed)
        ev_ctl.reset()
        ov_ctl.reset()
        rng = np.random.default_rng(config.seed)
        states, progress = starting_states(track, config.start, rng, params)
        world, senses, drawn = self._world(config, track, params)
        world.reset(states, progress=progress)
        senses = senses(world)
        recorder = _Recorder(seen=not config.simulation.ideal)
        overtakes = OvertakeDetector(config.overtake_hold)
        control_dt = 1.0 / config.control_rate
        history_stride = max(int(round(predictor.predictor.dt / control_dt)), 1)
        max_ticks = int(math.ceil(config.time_limit / control_dt - 1e-9))
        prediction: Optional[TrajectoryDistribution] = None
        ev_last = ov_last = None  # each car's MPCCResult of the previous tick
        observed = None  # stamp of the last OV state given to the predictor's recalibrator
        end_reason = "time_limit"
        for tick in range(max_ticks):
            now = world.time
            if world.laps(EV) >= config.laps:
                end_reason = "laps"
                break
            if config.stop_on_major and world.has_major_collision():
                end_reason = "major_collision"
                break
            recorder.add_state(world, now)
            ev_own, ov_own = senses.own_state(EV, now), senses.own_state(OV, now)
            ov_seen = senses.other_state(EV, now)
            ev_seen = senses.other_state(OV, now, delay=driver.get("reaction_delay", 0.0))
            recorder.add_seen(now, ev_own, ov_own, ov_seen, ev_seen)
            if ov_seen is not None and (observed is None or ov_seen.stamp > observed):
                predictor.observe(ov_seen.stamp, ov_seen.state[:2])  # what the EV learnt of the OV
                observed = ov_seen.stamp
            if tick % config.controls_per_prediction == 0 and ev_own is not None and ov_seen is not None:
                history = self._history(track, recorder, ov_seen, predictor.predictor, history_stride, now,
                                        ev_last, ov_last)
                prediction, fallback_reason = predictor.predict(history)
                recorder.add_prediction(prediction.stamp, prediction, fallback_reason)
            reacting = bool(config.ood_reaction.active and prediction is not None and prediction.ood_flag)
            if reacting:
                near = abs(world.progress(EV) - world.progress(OV)) <= config.ood_reaction.near
                if near not in reactions:
                    reactions[near] = config.ood_reaction.applied(ev_nominal, near)
                wanted = reactions[near]
            else:
                wanted = ev_nominal
            if ev_ctl.config is not wanted:
                ev_ctl.config = wanted
            recorder.reacting.append(reacting)
            ev_result = self._decide(ev_ctl, ev_own, prediction, now)
            ov_result = self._decide(ov_ctl, ov_own, self._opponent_of_ov(track, config, ev_last, ev_seen, now), now)
            for name, result in ((EV, ev_result), (OV, ov_result)):
                senses.command(name, now, result.command, result.solve_time)
            recorder.add_decision(world, ev_result, ov_result)
            ev_last, ov_last = ev_result, ov_result
            overtakes.update(now, world.progress(EV) - world.progress(OV))
            for _ in range(config.physics_per_control):
                senses.step()
        else:
            if world.laps(EV) >= config.laps:
                end_reason = "laps"
        if ev_ctl.config is not ev_nominal:
            ev_ctl.config = ev_nominal
        log = recorder.arrays(world, overtakes)
        result = self._result(config, world, log, overtakes, end_reason, time.perf_counter() - wall_start,
                              states, progress, recorder.fallback_reasons)
        result.update(prediction_scores(track, log, predictor.predictor.dt, predictor.calibration_status()))
        result["ood_reaction"] = dict(asdict(config.ood_reaction),
                                      fraction=float(np.mean(log["ev_ood_reaction"])) if len(log["t"]) else 0.0)
        if not config.simulation.ideal:
            result.update(realism_summary(config, drawn, log, senses))
            result["driver"] = driver or None
            if senses.channels is not None:  # per accepted message, for latency distributions
                log["ov_recv_latency"] = np.array(senses.channels[EV].latencies)
                log["ev_recv_latency"] = np.array(senses.channels[OV].latencies)
        return RaceOutcome(result, log)

    def _world(self, config: RaceConfig, track: Track, params: VehicleParams):
        """The race's world (the drawn plant, process noise) and a maker of its RaceSenses."""
        profile = config.simulation
        drawn, noise = drawn_plant(profile, params, config.seed)
        world = World(track, params if drawn is None else drawn.params, config.world, process_noise=noise)
        estimator_config = sensor_config = checks = None
        if profile.uses("estimation"):
            estimator_config, sensor_config = self._get(
                ("observer", profile.estimation), lambda: observer_configs(profile.estimation, config_path))
        if profile.uses("exchange"):
            from ..ros.params import node_settings

            checks = self._get(("exchange",), lambda: exchange_checks(
                node_settings("state_exchange", lambda name, default: default)))

        def senses(placed_world):
            return RaceSenses(placed_world, track, profile, config.seed, (EV, OV), estimator_config, sensor_config,
                              checks, motor_gain=1.0 if drawn is None else drawn.motor_gain)
        return world, senses, drawn

    @staticmethod
    def _decide(controller, own, opponent, now):
        """The MPCC's answer from the car's own state; a car whose estimator has no pose yet coasts."""
        if own is None:
            return controller.coast(now, "no state estimate yet")
        return controller.solve(own.state, opponent=opponent, stamp=now)

    def _opponent_of_ov(self, track, config: RaceConfig, ev_last, ev_seen, now):
        """What the OV's MPCC knows of the EV: its plan (ideal), or a constant-velocity prediction
        from the EV's state as the exchange delivered it."""
        if config.simulation.ideal:
            return None if ev_last is None else ev_last.as_distribution(track)
        if ev_seen is None:
            return None
        return cav_view(self._get(("ov_view", self._track_path(config)), lambda: create_predictor("cav", track, {})),
                        ev_seen)

    @staticmethod
    def _history(track, recorder, ov_seen, predictor, stride, now, ev_last, ov_last) -> InteractionHistory:
        """The predictor's input at `now`, stamped with the time of the OV state it starts from
        (a received state is tens of ms old: its steps 1..N are counted from then, as on the car)."""
        last = len(recorder.t) - 1
        rows = [last - stride * k for k in reversed(range(predictor.history_length)) if last - stride * k >= 0]
        if recorder.seen:  # the window stops at the first tick without both views (before the first pose)
            missing = [i for i in rows if not (np.all(np.isfinite(recorder.view_ev_frenet[i]))
                                               and np.all(np.isfinite(recorder.view_ov_frenet[i])))]
            rows = [i for i in rows if not missing or i > missing[-1]]

        def plan(result):
            if result is None:
                return None
            return align_plan(track, result.stamp, result.dt, result.plan_frenet, ov_seen.stamp, predictor.horizon,
                              predictor.dt)

        return InteractionHistory(
            stamp=ov_seen.stamp,
            ev_frenet=np.array([recorder.view_ev_frenet[i] for i in rows]),
            ov_frenet=np.array([recorder.view_ov_frenet[i] for i in rows]),
            ov_state=ov_seen.state, ev_plan=plan(ev_last), ov_plan=plan(ov_last))

    @staticmethod
    def _result(config, world, log, overtakes, end_reason, wall_time, states, progress, fallback_reasons) -> dict:
        episodes = [e.to_dict() for e in world.episodes]
        return {
            "policy": policy_name(config.policy),
            "predictor": config.predictor,
            "seed": config.seed,
            "laps": config.laps,
            "end_reason": end_reason,
            "laps_completed": world.laps(EV),
            "ov_laps_completed": world.laps(OV),
            "overtakes": len(overtakes.overtakes),
            "overtake_times": list(overtakes.overtakes),
            "collisions_minor": sum(1 for e in episodes if e["severity"] == "minor"),
            "collisions_major": sum(1 for e in episodes if e["severity"] == "major"),
            "collisions": episodes,
            "ev_left_track": world.left_track(EV),
            "ov_left_track": world.left_track(OV),
            "solve_time_ms": summary_ms(log["ev_solve_time"]),
            "ov_solve_time_ms": summary_ms(log["ov_solve_time"]),
            "ev_fallback_rate": float(np.mean(~log["ev_solve_ok"])) if len(log["t"]) else 0.0,
            "ov_fallback_rate": float(np.mean(~log["ov_solve_ok"])) if len(log["t"]) else 0.0,
            "prediction_time_ms": summary_ms(log["pred_time"]),
            # computations that took longer than their period on this machine (simulated time
            # stands still while they run, so here they cost nothing; on a car they would)
            "missed_periods": {"ev_mpcc": overruns(log["ev_solve_time"], 1.0 / config.control_rate),
                               "ov_mpcc": overruns(log["ov_solve_time"], 1.0 / config.control_rate),
                               "prediction": overruns(log["pred_time"], 1.0 / config.prediction_rate)},
            "predictions": int(len(log["pred_t"])),
            "predictor_fallbacks": int(np.sum(log["pred_fallback"])),
            "predictor_fallback_reasons": dict(fallback_reasons),
            "duration_s": float(world.time),
            "wall_time_s": float(wall_time),
            "start": {name: {"progress": float(progress[name]), "state": [float(v) for v in states[name]]}
                      for name in (EV, OV)},
        }


def prediction_scores(track: Track, log: Dict[str, np.ndarray], dt: float, status: Optional[dict] = None) -> dict:
    """The calibration of the race's predictions against the OV's true position (result.json).

    Scored: the predictions the configured predictor made (not CAV's stand-ins) whose step
    matured before the race ended, against the OV's true (x, y) then (interpolated in the log).
    prediction_coverage_1sigma / _2sigma: the share of step-N true positions inside the
    predicted 1- and 2-sigma sets (`metrics.inside_sets`; nominal 0.393 / 0.865; None without a
    scored one);
    prediction_nll_median: the median NLL of the step-N true position under the predicted 2-D
    Gaussian; ood_flag_fraction: the share of those predictions made with the OOD flag up
    (None when the predictor is not recalibrated). `prediction_calibration` adds every step's
    coverage and count, the same for the predictor's own covariances (the scaled ones divided
    by the scale: what the EV would have got uncalibrated, on this race's trajectories), and
    the recalibrator's mode, final scales and running coverage (`status`).
    """
    scored = ~np.asarray(log["pred_fallback"], dtype=bool)
    t = np.asarray(log["pred_t"], dtype=float)[scored]
    calibration = {"mode": status["mode"] if status else "none"}
    empty = {"prediction_coverage_1sigma": None, "prediction_coverage_2sigma": None, "prediction_nll_median": None,
             "ood_flag_fraction": None, "prediction_calibration": calibration}
    if t.size == 0 or len(log["t"]) < 2:
        return empty
    mean = np.asarray(log["pred_xy_mean"], dtype=float)[scored]
    cov = np.asarray(log["pred_xy_cov"], dtype=float)[scored]
    scale = np.asarray(log["pred_covariance_scale"], dtype=float)[scored]
    one_sigma = logged_one_sigma_scales(log, scored)
    horizon = mean.shape[1]
    times = t[:, None] + dt * np.arange(1, horizon + 1)[None, :]
    truth_t, truth = log["t"], log["ov_state"]
    actual = np.stack([np.interp(times, truth_t, truth[:, i]) for i in range(2)], axis=-1)
    actual[times > truth_t[-1] + 1e-9] = np.nan
    raw = cov / scale[:, :, None, None]
    per_step = {}
    for name, covariance, one_sigma_scale in (("calibrated", cov, one_sigma), ("uncalibrated", raw, 1.0)):
        valid, inside = metrics.ellipse_counts(mean, covariance, actual, one_sigma_scale)
        per_step[name] = {"matured": valid.tolist(),
                          "coverage_1sigma": (inside[1] / np.maximum(valid, 1)).round(4).tolist(),
                          "coverage_2sigma": (inside[2] / np.maximum(valid, 1)).round(4).tolist()}
    last = np.isfinite(actual[:, -1, 0])
    if not last.any():
        return dict(empty, prediction_calibration=dict(calibration, **per_step))
    nll = metrics.gaussian_nll(mean[last, -1], cov[last, -1], actual[last, -1])
    flags = np.asarray(log["pred_ood_flag"], dtype=bool)[scored]
    calibration.update(per_step)
    if status and "scales" in status:  # the recalibrator's own state (not known from a bag)
        calibration.update(final_scale=[round(v, 4) for v in status["scales"]],
                           running_coverage_1sigma=[None if not np.isfinite(v) else round(v, 4)
                                                    for v in status["coverage"][1]],
                           running_coverage_2sigma=[None if not np.isfinite(v) else round(v, 4)
                                                    for v in status["coverage"][2]],
                           ood_score_max=float(np.max(log["pred_ood_score"][scored]))
                           if np.any(log["pred_ood_score"][scored] >= 0.0) else None,
                           restarts=status["restarts"])
    return {"prediction_coverage_1sigma": per_step["calibrated"]["coverage_1sigma"][-1],
            "prediction_coverage_2sigma": per_step["calibrated"]["coverage_2sigma"][-1],
            "prediction_nll_median": float(np.median(nll)),
            "ood_flag_fraction": float(flags.mean()) if status else None,
            "prediction_calibration": calibration}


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

    def add_decision(self, world: World, ev_result, ov_result) -> None:
        self._append(self.rows, ev_command=world.command(EV), ov_command=world.command(OV),
                     ev_solve_time=ev_result.solve_time, ov_solve_time=ov_result.solve_time,
                     ev_solve_ok=ev_result.status == "ok", ov_solve_ok=ov_result.status == "ok",
                     ev_plan_states=ev_result.plan_states, ev_plan_frenet=ev_result.plan_frenet,
                     ov_plan_states=ov_result.plan_states, ov_plan_frenet=ov_result.plan_frenet)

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
