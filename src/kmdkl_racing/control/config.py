"""MPCC configuration: every weight, limit and solver setting, read from config/mpcc_*.yaml.

The YAML files are the single place where numbers live; this module only validates them
(unknown or missing keys and wrong types are an `InputError` naming the file and the key)
and gives them names. The split between "structural" settings (they change the compiled
solver: horizon, step, substeps, disks, backend, compiler flags) and "numeric" settings
(weights, limits, the blocking and obstacle terms; they are NLP parameters or bounds, so
changing them needs no recompile) is what `MPCCConfig.structure_key` encodes. An opponent
policy is such a file (see `control.policies`).
"""
import logging
from dataclasses import dataclass, fields, replace
from typing import Any, Dict, Optional, Tuple

from ..config_files import check_value, dataclass_from_dict, load_yaml
from ..errors import InputError

LOG = logging.getLogger(__name__)

ROLES = ("ego", "opponent")
BACKENDS = ("ipopt", "fatrop", "sqp")


@dataclass(frozen=True)
class CostWeights:
    """Weights of the objective of eq. (1).

    contouring, lag: Qc, Ql on the contouring and lag errors (m^-2).
    progress: q_s (Q_theta), the reward per metre of progress over the horizon, i.e.
        q_s Ts v_k at every stage (Liniger et al.; a reward per m/s at every stage would let
        the last stages' progress run metres ahead of the car).
    force, steering: input-magnitude weights R_u on F_xx^2 (N^-2) and delta^2 (rad^-2).
    force_rate, steering_rate: input-rate weights R_d, R_delta on the change of the input
        from one step to the next, (u_t - u_{t-1})^2 (N^-2, rad^-2), u_{-1} the last command.
    """

    contouring: float
    lag: float
    progress: float
    force: float
    steering: float
    force_rate: float
    steering_rate: float


@dataclass(frozen=True)
class TrackBoundsConfig:
    """Soft track bounds |e_lat| <= width/2 - margin; violations cost slack_linear * slack +
    slack_quadratic * slack^2 (an exact L1 penalty plus a quadratic that keeps it smooth).

    hard_margin (m, or null for soft bounds only): the planned CG never comes closer to the edge
    than this (the slack is bounded by margin - hard_margin at every stage after the first).
    Where the soft bound and the other car's ellipse conflict, the ellipse's slack then gives
    way instead of the track: the ellipse holds k_sigma standard deviations of margin, the
    edge none. A car already beyond the hard line may stay there `controller.HARD_BOUND_HOLD`
    stages, then comes back at `controller.HARD_BOUND_RECOVERY` m/s, so the problem stays feasible.
    """

    margin: float
    slack_linear: float
    slack_quadratic: float
    hard_margin: Optional[float]


@dataclass(frozen=True)
class ObstacleConfig:
    """Collision constraints against the other car: this car as `disks` disks along its
    heading, the other car as an ellipse in its heading frame.

    The ellipse's nominal semi-axes circumscribe the other car's footprint (sqrt(2) times
    the half length and half width) plus `extra_margin`; `k_sigma` standard deviations of
    the predicted position (along and across the other car's heading) are added to them,
    and each disk's radius is added so that the constraint is on the disk centres.
    Constraints are applied only while the other car is within `activation_distance` of
    this car's planned position at that stage. `enabled: false` drops them (the passive
    OV ignores the EV).

    max_obstacles (K): the most other cars' ellipses a solve constrains against, the nearest
    ones (`controller.nearest_obstacles`). A controller is compiled with min(K, the number of
    other cars its caller races) slots (`controller.obstacle_slots`), so a race against one
    opponent has the one-ellipse problem whatever K is.
    """

    enabled: bool
    k_sigma: float
    disks: int
    max_obstacles: int
    extra_margin: float
    activation_distance: float
    slack_linear: float        # cost per m of collision slack (an exact L1 penalty) ...
    slack_quadratic: float     # ... plus this per m^2 (keeps it smooth)


@dataclass(frozen=True)
class BlockingConfig:
    """The OV's blocking term weight * (e_lat - e_lat_ev)^2 / (1 + gap)^2, active at the
    stages where the EV is behind the OV by 0 <= gap <= range (m). A positive weight
    blocks, a negative one yields, zero disables it."""

    weight: float
    range: float


@dataclass(frozen=True)
class BackendLimits:
    """The caps of one solve on one back end: `max_iter` iterations and `max_wall_time` s (null:
    none, which only fatrop has, since CasADi's fatrop interface takes no time cap)."""

    max_iter: int
    max_wall_time: Optional[float]


@dataclass(frozen=True)
class SolverLimits:
    """`solver.limits`: each back end's own caps, so that switching `backend` never gives one
    solver another's numbers (Ipopt with the SQP's 2 iterations cannot converge). null: this
    file has no limits for that back end (it cannot be switched to it)."""

    sqp: Optional[BackendLimits]
    ipopt: Optional[BackendLimits]
    fatrop: Optional[BackendLimits]

    def of(self, backend: str) -> Optional[BackendLimits]:
        return getattr(self, backend)


@dataclass(frozen=True)
class AcceptanceTolerances:
    """How far a used answer may violate the two groups of `MPCCController._violations` that the
    SQP's closing simulation moves (its states; inputs and slacks stay within their bounds), each
    an error the car cannot tell from none: the standard deviation of the EV's state estimate
    from its true state in realistic headless races (3 races, 610 ticks).

    speed_limit (m/s): the estimate's speed error, 0.02 m/s.
    track (m): how far the planned CG may be beyond the hard track line: the estimate's lateral
        error, 0.005 m.
    In 48 realistic races (CAV predictor, 16 seeds per policy), 1e-3 for these would have
    rejected 0.93 % of the EV's 8851 solves (the speed limit 64 times, by up to 0.043 m/s; the
    line 18 times, by up to 0.15 m) and 0.16 % of the OV's; these numbers reject 0.21 % (the
    line 16 times, 11 of them answers of the SQP's QP retried without the line) and none of the
    OV's. Every other group (dynamics, initial state, input, progress-rate and slack bounds,
    which no converged answer missed by more than 1e-3) is held to `SolverConfig.constraint_tolerance`."""

    speed_limit: float
    track: float


@dataclass(frozen=True)
class SolverConfig:
    """Solver back end, its limits and the acceptance of its answers.

    backend: sqp (shipped: SQP over HPIPM, see `control.sqp`), ipopt (the reference) or fatrop;
        `MPCCConfig.with_backend` switches it together with its limits.
    limits: per back end, `max_iter` and `max_wall_time` (`BackendLimits`); the YAML's
        `limits.<backend>` become this config's `max_iter` and `max_wall_time`.
    compile: generate C code for the NLP functions and compile it with `compiler` and
        `compiler_flags` (cached, see `control.cache`).
    max_iter, max_wall_time: the caps in effect (not YAML keys: `limits` of `backend`; a
        `dataclasses.replace` of max_wall_time, the simulator's and the ROS node's time cap
        override, changes only this solve's cap). max_iter: iterations per solve (sqp: SQP
        iterations, 1 = the real-time iteration; a solve without multipliers takes at least
        `sqp.COLD_START_ITERATIONS`); max_wall_time: s per solve (Ipopt's, and the SQP's between
        iterations; None: no cap).
    objective_scale: factor on every weight inside the NLP. The shipped weights make the
        objective O(1e3..1e4); scaled to O(10) the multipliers and the interior point's
        barrier parameter and tolerances are on a sensible scale (fewer iterations).
    tol, acceptable_tol, acceptable_iter: convergence tolerances on the scaled problem; an
        iterate within acceptable_tol for acceptable_iter iterations ends the solve (Ipopt,
        fatrop; the SQP stops when its largest step is below tol).
    constraint_tolerance: Ipopt's and fatrop's (acceptable) constraint violation tolerance (m,
        rad, m/s), and how far a used answer of any back end may violate its dynamics, initial
        state and input, progress-rate and slack bounds (`MPCCController._violations`).
    acceptance: how far it may violate the speed limit and the hard track line
        (`AcceptanceTolerances`: what a re-simulated plan can move).
    warm_start_push: how far a warm start's variables and multipliers are pushed off their
        bounds (Ipopt's warm_start_*_push): large enough to let active sets change quickly.
    warm_start_mu: the barrier parameter a warm-started Ipopt solve begins with (mu_init;
        null: Ipopt's 0.1, meant for a cold start). Near the previous solution a small one
        saves the iterations that only bring the barrier down.
    force_failure: make every solve fail (tests and drills of the fallback path).
    """

    backend: str
    limits: SolverLimits
    compile: bool
    compiler: str
    compiler_flags: Tuple[str, ...]
    max_iter: int
    max_wall_time: Optional[float]
    objective_scale: float
    tol: float
    acceptable_tol: float
    acceptable_iter: int
    constraint_tolerance: float
    acceptance: AcceptanceTolerances
    warm_start_push: float
    warm_start_mu: Optional[float]
    force_failure: bool

    def solver_settings(self) -> Dict[str, Any]:
        """The settings baked into the solver instances (all but `limits`, whose selected entry
        is max_iter and max_wall_time, and objective_scale, acceptance and force_failure, which
        the controller applies itself)."""
        return {f.name: getattr(self, f.name) for f in fields(self)
                if f.name not in ("limits", "objective_scale", "acceptance", "force_failure")}


# The caps in effect: SolverConfig fields filled from `solver.limits.<backend>`, not YAML keys.
LIMIT_KEYS = tuple(f.name for f in fields(BackendLimits))


def _solver_section(data: Any, source: str) -> Any:
    """`data` with solver.max_iter and solver.max_wall_time filled in from solver.limits of the
    selected back end. A file of the earlier layout (those two keys, no `limits` and no
    `acceptance`) still loads, with a warning: its caps are its backend's only, and its one
    constraint_tolerance holds for every group, as it did."""
    if not isinstance(data, dict) or not isinstance(data.get("solver"), dict):
        return data  # dataclass_from_dict names what is wrong
    solver = dict(data["solver"])
    where = "%s: solver" % source
    backend = solver.get("backend")
    if backend not in BACKENDS:
        raise InputError("%s: solver.backend must be one of %s, got %r" % (source, BACKENDS, backend))
    flat = [key for key in LIMIT_KEYS if key in solver]
    if "limits" in solver:
        if flat:
            raise InputError("%s: %s belong in limits.<backend>, not beside limits" % (where, flat))
        limits = check_value(solver["limits"], SolverLimits, "%s: limits" % where, required=True)
    else:
        if len(flat) != len(LIMIT_KEYS):
            raise InputError("%s: missing key(s) ['limits']" % where)
        LOG.warning("%s: max_iter and max_wall_time beside backend are the earlier layout: they are the "
                    "limits of %s only, and constraint_tolerance is every group's acceptance unless "
                    "`acceptance` is given; write solver.limits.{sqp,ipopt,fatrop} and solver.acceptance "
                    "as config/mpcc_ego.yaml does", where, backend)
        if "acceptance" not in solver and "constraint_tolerance" in solver:
            solver["acceptance"] = {f.name: solver["constraint_tolerance"] for f in fields(AcceptanceTolerances)}
        own = check_value({key: solver.pop(key) for key in LIMIT_KEYS}, BackendLimits,
                          "%s: limits: %s" % (where, backend), required=True)
        limits = SolverLimits(**{name: own if name == backend else None for name in BACKENDS})
        solver["limits"] = {name: None if value is None else {key: getattr(value, key) for key in LIMIT_KEYS}
                            for name, value in ((name, limits.of(name)) for name in BACKENDS)}
    for name in BACKENDS:
        entry = limits.of(name)
        if entry is None:
            continue
        if entry.max_iter < 1:
            raise InputError("%s.limits.%s.max_iter must be at least 1, got %r" % (where, name, entry.max_iter))
        if name == "fatrop" and entry.max_wall_time is not None:
            raise InputError("%s.limits.fatrop.max_wall_time must be null: CasADi's fatrop takes no time cap"
                             % where)
        if name != "fatrop" and (entry.max_wall_time is None or entry.max_wall_time <= 0.0):
            raise InputError("%s.limits.%s.max_wall_time must be positive (a time cap per solve), got %r"
                             % (where, name, entry.max_wall_time))
    selected = limits.of(backend)
    if selected is None:
        raise InputError("%s.limits.%s is null: no limits for the selected backend %s" % (where, backend, backend))
    solver.update({key: getattr(selected, key) for key in LIMIT_KEYS})
    return dict(data, solver=solver)


@dataclass(frozen=True)
class FallbackConfig:
    """The conservative command used when a solve fails: the steering of the shifted
    previous plan (without a plan, of a pure-pursuit rollout along the centreline) with
    the force capped at `max_force` (N; 0 = coast, braking stays allowed)."""

    max_force: float


@dataclass(frozen=True)
class DriverVariation:
    """The family of drivers a policy stands for: [low, high] ranges from which the realistic
    simulation profile draws this car's numbers per race, so that "aggressive" is not one
    deterministic controller. `reaction_delay` (s) is how much older than the exchange made it
    the other car's state is when this driver acts on it."""

    speed_limit: Tuple[float, float]
    contouring: Tuple[float, float]
    blocking_weight: Tuple[float, float]
    blocking_range: Tuple[float, float]
    reaction_delay: Tuple[float, float]

    def check(self, fail) -> None:
        for field in fields(self):
            low, high = getattr(self, field.name)
            if low > high:
                fail("driver.%s must be [low, high] with low <= high, got %r" % (field.name, [low, high]))
        for name in ("speed_limit", "blocking_range"):
            if getattr(self, name)[0] <= 0:
                fail("driver.%s must be positive, got %r" % (name, list(getattr(self, name))))
        for name in ("contouring", "reaction_delay"):
            if getattr(self, name)[0] < 0:
                fail("driver.%s must not be negative, got %r" % (name, list(getattr(self, name))))
        low, high = self.blocking_weight
        if low < 0 < high:
            fail("driver.blocking_weight must not change sign (blocking or yielding), got %r" % ([low, high],))


# The soft constraints' slack penalties as (NLP weight name, config section, key).
SLACK_WEIGHTS = (("track_slack_linear", "track_bounds", "slack_linear"),
                 ("track_slack_quadratic", "track_bounds", "slack_quadratic"),
                 ("obstacle_slack_linear", "obstacle", "slack_linear"),
                 ("obstacle_slack_quadratic", "obstacle", "slack_quadratic"))
# Every weight of the objective, in the order of the NLP's weight parameters: the fields of
# CostWeights, then the slack penalties.
WEIGHT_NAMES = tuple(f.name for f in fields(CostWeights)) + tuple(name for name, _, _ in SLACK_WEIGHTS)


@dataclass(frozen=True)
class MPCCConfig:
    """One car's MPCC: its role (ego or opponent), horizon, limits, weights and solver settings."""

    name: str                           # a label: the EV's file says ego, a policy file its policy
    role: str                           # ego | opponent
    horizon: int
    dt: float
    substeps: int
    speed_limit: float
    progress_rate_max: float
    cost: CostWeights
    track_bounds: TrackBoundsConfig
    obstacle: ObstacleConfig
    blocking: BlockingConfig
    solver: SolverConfig
    fallback: FallbackConfig
    driver: Optional[DriverVariation]   # null: this car's numbers are never drawn (the EV)

    @classmethod
    def from_yaml(cls, path) -> "MPCCConfig":
        return cls.from_dict(load_yaml(path, "MPCC config"), source=str(path))

    @classmethod
    def from_dict(cls, data: Any, source: str = "<dict>") -> "MPCCConfig":
        """Validate a parsed config (every key required); every problem names the file and the key."""
        config = dataclass_from_dict(cls, _solver_section(data, source), source, required=True)
        config._check(source)
        return config

    def _check(self, source: str) -> None:
        def fail(message):
            raise InputError("%s: %s" % (source, message))

        if self.role not in ROLES:
            fail("role must be one of %s, got %r" % (ROLES, self.role))
        if self.solver.backend not in BACKENDS:
            fail("solver.backend must be one of %s, got %r" % (BACKENDS, self.solver.backend))
        positive = {"horizon": self.horizon, "dt": self.dt, "substeps": self.substeps,
                    "speed_limit": self.speed_limit, "obstacle.disks": self.obstacle.disks,
                    "obstacle.max_obstacles": self.obstacle.max_obstacles,
                    "solver.tol": self.solver.tol,
                    "solver.objective_scale": self.solver.objective_scale,
                    "solver.constraint_tolerance": self.solver.constraint_tolerance,
                    "solver.acceptance.speed_limit": self.solver.acceptance.speed_limit,
                    "solver.acceptance.track": self.solver.acceptance.track,
                    "solver.warm_start_push": self.solver.warm_start_push, "blocking.range": self.blocking.range}
        if self.solver.warm_start_mu is not None:
            positive["solver.warm_start_mu"] = self.solver.warm_start_mu
        for key, value in positive.items():
            if value <= 0:
                fail("%s must be positive, got %r" % (key, value))
        if self.driver is not None:
            self.driver.check(fail)
            if self.progress_rate_max < self.driver.speed_limit[1]:
                fail("progress_rate_max (%g) must be at least driver.speed_limit's high end (%g)"
                     % (self.progress_rate_max, self.driver.speed_limit[1]))
        if self.progress_rate_max < self.speed_limit:
            fail("progress_rate_max (%g) must be at least speed_limit (%g)" % (self.progress_rate_max,
                                                                                self.speed_limit))
        non_negative = dict(("cost." + f.name, getattr(self.cost, f.name)) for f in fields(CostWeights))
        non_negative.update(("%s.%s" % (section, key), getattr(getattr(self, section), key))
                            for _, section, key in SLACK_WEIGHTS)
        non_negative.update({"track_bounds.margin": self.track_bounds.margin,
                             "obstacle.k_sigma": self.obstacle.k_sigma,
                             "obstacle.extra_margin": self.obstacle.extra_margin,
                             "obstacle.activation_distance": self.obstacle.activation_distance,
                             "solver.acceptable_iter": self.solver.acceptable_iter,
                             "fallback.max_force": self.fallback.max_force})
        for key, value in non_negative.items():
            if value < 0:
                fail("%s must not be negative, got %r" % (key, value))
        hard = self.track_bounds.hard_margin
        if hard is not None and not 0.0 <= hard <= self.track_bounds.margin:
            fail("track_bounds.hard_margin must be null or in [0, track_bounds.margin = %g], got %r"
                 % (self.track_bounds.margin, hard))

    def with_backend(self, name: str) -> "MPCCConfig":
        """This config on back end `name` with that back end's own `solver.limits` (a max_wall_time
        set with `dataclasses.replace` is not carried over: it was the other back end's)."""
        if name not in BACKENDS:
            raise InputError("MPCC %s: unknown solver backend %r; choose one of %s" % (self.name, name, BACKENDS))
        limits = self.solver.limits.of(name)
        if limits is None:
            raise InputError("MPCC %s: solver.limits.%s is null in its file: it has no limits for %s"
                             % (self.name, name, name))
        return replace(self, solver=replace(self.solver, backend=name, max_iter=limits.max_iter,
                                            max_wall_time=limits.max_wall_time))

    def drawn_driver(self, rng) -> Tuple["MPCCConfig", Dict[str, float]]:
        """This config with its driver's numbers drawn from `driver`'s ranges (uniform, in the
        order of its fields), and the drawn values; unchanged where there is no driver."""
        if self.driver is None:
            return self, {}
        drawn = {field.name: float(rng.uniform(*getattr(self.driver, field.name))) for field in fields(self.driver)}
        config = replace(self, speed_limit=drawn["speed_limit"],
                         cost=replace(self.cost, contouring=drawn["contouring"]),
                         blocking=replace(self.blocking, weight=drawn["blocking_weight"],
                                          range=drawn["blocking_range"]))
        return config, drawn

    def objective_weights(self) -> Tuple[float, ...]:
        """The weights named by WEIGHT_NAMES, in that order (before `solver.objective_scale`)."""
        return (tuple(getattr(self.cost, f.name) for f in fields(CostWeights))
                + tuple(getattr(getattr(self, section), key) for _, section, key in SLACK_WEIGHTS))

    def structure_key(self) -> Dict[str, Any]:
        """The settings that change the generated solver (the rest are run-time numbers)."""
        return {"horizon": self.horizon, "dt": self.dt, "substeps": self.substeps,
                "disks": self.obstacle.disks, "backend": self.solver.backend,
                "compiler": self.solver.compiler, "compiler_flags": list(self.solver.compiler_flags)}
