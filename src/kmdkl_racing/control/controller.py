"""The MPCC controller: one receding-horizon solve per control tick, never raising.

`MPCCController.solve` turns the car's state (and the other car's predicted distribution)
into a command and an open-loop plan. Between calls it keeps the previous solution, shifts
it by the time that has passed (the control loop may run faster than the MPCC step) and
uses it, primal and dual, as the next initial guess; that is what keeps the interior point
iterations few. Every answer of the back end is judged before it is used (`_judge`): it
must satisfy the bounds and constraints of this solve after the fact (`_violations`), since
a capped iterate, and even a converged one whose plan the SQP re-simulated, may not. When a
solve fails, is rejected or raises, the shifted previous plan is returned with a conservative
command and status "fallback" (`MPCCResult.outcome` says which), so the race loop and the
ROS node always get something safe to apply.
"""
import copy
import logging
import time
from dataclasses import dataclass
from typing import Dict, List, Optional, Sequence, Tuple, Union

import numpy as np

from ..errors import InputError
from ..measurements import MAX_MAGNITUDE
from ..trajectory import TrajectoryDistribution, align_plan
from ..track import Track, wrap_angle
from ..vehicle import NU, NX, VehicleParams
from .config import MPCCConfig, ObstacleConfig
from .problem import MPCCProblem, nominal_semi_axes, slot_name
from .solver import build_solvers

LOG = logging.getLogger(__name__)

# Heuristic driver of the cold-start rollout (first call, after reset or a failure without
# any plan): pure pursuit of the centreline and a first-order speed loop. It only has to
# give the solver a dynamically consistent trajectory near the track.
ROLLOUT_LOOKAHEAD_TIME = 0.5   # s of travel to the pure-pursuit target
ROLLOUT_LOOKAHEAD_MIN = 0.4    # m
ROLLOUT_SPEED_FRACTION = 0.8   # of the speed limit
ROLLOUT_SPEED_TIME = 0.5       # s, time constant of the speed loop
BRAKING_SHARE = 0.8            # of the maximum deceleration assumed when relaxing the speed bound
JUMP_DISTANCE = 1.0            # m between the car and its last plan beyond which the plan is dropped
HARD_BOUND_RECOVERY = 0.5      # m/s at which a plan starting beyond the hard track line must come back
HARD_BOUND_HOLD = 2             # stages a plan starting beyond the hard track line may stay there (time to steer)
# The ellipse of an obstacle slot no car fills: inactive (its rows read -1 - xi <= 0 whatever its
# position), and far from any track as well, so that it could not constrain a plan even if it were active.
PARKED_ELLIPSE = {"obstacle_x": 1.0e4, "obstacle_y": 1.0e4, "obstacle_cos": 1.0, "obstacle_sin": 0.0,
                  "obstacle_inv_a2": 1.0, "obstacle_inv_b2": 1.0, "obstacle_active": 0.0}

# What became of a solve (MPCCResult.outcome): the first two are used (status "ok"), the rest
# answered with the fallback. converged: the back end converged and its answer passed the
# checks; capped: stopped by an iteration or time cap, and passed them; qp_failed: an SQP QP
# failed (even without the hard track line), at any iteration; rejected: a converged or capped
# answer that violates a bound or constraint of its solve; fallback: any other (forced failure,
# bad input, a back-end failure, an internal error, coasting).
SOLVER_OUTCOMES = ("converged", "capped", "qp_failed", "rejected", "fallback")
USED_OUTCOMES = ("converged", "capped")


@dataclass
class MPCCResult:
    """One solve: the command to apply now and the open-loop plan behind it.

    command (2,) [F_xx, delta], within the input bounds; plan_states (N+1, 6) X_0..X_N;
    plan_frenet (N+1, 4) [s, e_lat, e_psi, v_lon] of those states (s wrapped);
    plan_inputs (N, 2); plan_progress (N+1,) the MPCC's progress variables (not wrapped);
    status "ok" or "fallback" (the reason in `message`); outcome, one of `SOLVER_OUTCOMES`
    (status "ok" exactly for converged and capped); solve_time (s, wall time of the whole
    solve() call); iterations of the NLP solver; stamp and dt of the plan's step 0.
    """

    command: np.ndarray
    plan_states: np.ndarray
    plan_frenet: np.ndarray
    plan_inputs: np.ndarray
    plan_progress: np.ndarray
    status: str
    message: str
    solve_time: float
    iterations: int
    stamp: float
    dt: float
    outcome: str

    def __post_init__(self):
        if self.outcome not in SOLVER_OUTCOMES or (self.status == "ok") != (self.outcome in USED_OUTCOMES):
            raise ValueError("MPCCResult: status %r with outcome %r" % (self.status, self.outcome))

    @property
    def ok(self) -> bool:
        return self.status == "ok"

    def as_distribution(self, track: Track, stamp: Optional[float] = None,
                        dt: Optional[float] = None) -> TrajectoryDistribution:
        """The plan at steps 1..N after `stamp` (default: the plan's own), zero covariance.

        This is how the EV's plan reaches the OV's MPCC and the predictors. A different
        stamp or dt re-times the plan by interpolation (`align_plan`).
        """
        stamp = self.stamp if stamp is None else float(stamp)
        dt = self.dt if dt is None else float(dt)
        horizon = self.plan_frenet.shape[0] - 1
        if stamp == self.stamp and dt == self.dt:
            frenet = self.plan_frenet[1:].copy()
            xy = self.plan_states[1:, :2].copy()
            psi = self.plan_states[1:, 2].copy()
        else:
            frenet = align_plan(track, self.stamp, self.dt, self.plan_frenet, stamp, horizon, dt)
            x, y, psi = track.to_cartesian(frenet[:, 0], frenet[:, 1], frenet[:, 2])
            xy = np.column_stack([x, y])
        return TrajectoryDistribution("mpcc_plan", stamp, dt, frenet, np.zeros((horizon, 4, 4)), xy, psi,
                                      np.zeros((horizon, 2, 2)))


@dataclass
class _Guess:
    """A primal (and maybe dual) guess for the next solve, as flat NLP vectors."""

    w: np.ndarray
    lam_x: Optional[np.ndarray] = None
    lam_g: Optional[np.ndarray] = None


@dataclass
class _Previous:
    """What the controller remembers of its last plan."""

    stamp: float
    state: np.ndarray
    guess: _Guess


@dataclass
class WarmStart:
    """A controller's memory between solves (`MPCCController.warm_start`)."""

    previous: Optional[_Previous]
    u_prev: np.ndarray
    n_variables: int


class _StageGroups:
    """The entries of a stages x slots index table (-1 where absent), each with the indices of
    its slot at the stages where the slot exists, so that whole trajectories shift in a few
    array operations (one gather and one scatter, whatever the number of slots)."""

    def __init__(self, index: np.ndarray):
        size = int(index.max()) + 1
        targets, positions, counts, sources = [], [], [], []
        for column in range(index.shape[1]):
            entries = index[:, column][index[:, column] >= 0]
            # the slot's entries, then "one stage past its last": entry + size in [vector, beyond]
            source = np.append(entries, entries[-1] + size) if entries.size else entries
            for position, target in enumerate(entries):
                targets.append(target)
                positions.append(position)
                counts.append(entries.size)
                sources.append(source)
        width = max(source.size for source in sources)
        self.targets = np.array(targets)
        self.positions = np.array(positions, dtype=float)
        self.counts = np.array(counts)
        self.sources = np.array([np.pad(source, (0, width - source.size), mode="edge") for source in sources])
        self.rows = np.arange(self.targets.size)

    def shift(self, vector: np.ndarray, shift: float, beyond: Optional[np.ndarray] = None) -> np.ndarray:
        """`vector` with every entry advanced by `shift` stages along its own stages.

        Linear interpolation between stages; past an entry's last stage it moves towards
        `beyond[index of that last entry]`, or is held without `beyond`.
        """
        extended = vector if beyond is None else np.concatenate([vector, beyond])
        count = self.counts + (beyond is not None)  # stages to interpolate between, per entry
        where = np.clip(self.positions + shift, 0.0, count - 1.0)
        low = np.clip(np.floor(where).astype(int), 0, np.maximum(count - 2, 0))
        fraction = where - low
        below = extended[self.sources[self.rows, low]]
        above = extended[self.sources[self.rows, np.minimum(low + 1, count - 1)]]
        shifted = np.empty_like(vector)
        # a slot of one stage (and no beyond) is held as it is
        shifted[self.targets] = np.where(count > 1, (1.0 - fraction) * below + fraction * above, below)
        return shifted


Others = Union[None, TrajectoryDistribution, Sequence[TrajectoryDistribution]]


def obstacle_slots(config: MPCCConfig, opponents: int) -> int:
    """How many ellipses a controller for at most `opponents` other cars constrains against:
    `obstacle.max_obstacles` at most, and no more slots than cars (a slot costs rows every solve)."""
    if int(opponents) < 1:
        raise InputError("MPCC %s: a controller is built for at least one other car, got %r" % (config.name, opponents))
    return min(int(opponents), config.obstacle.max_obstacles)


class MPCCController:
    """MPCC of one car (the EV, or the OV under a policy: `config`); see the module docstring.

    `opponents` is the most other cars a solve will be given: the problem is compiled with
    `obstacle_slots(config, opponents)` ellipses, so the default, one, is the one-opponent
    problem whatever `obstacle.max_obstacles` says.
    """

    def __init__(self, track: Track, vehicle_params: VehicleParams, config: MPCCConfig, opponents: int = 1):
        self.track = track
        self.params = vehicle_params
        self._check_reach(config)
        self.opponents = int(opponents)
        self.obstacle_slots = obstacle_slots(config, self.opponents)
        self.problem = MPCCProblem(track, vehicle_params, config.horizon, config.dt, config.substeps,
                                   config.obstacle.disks, self.obstacle_slots)
        self._warm_solver, self._cold_solver = build_solvers(self.problem, config.solver)
        self._use_config(config)
        self._variable_groups = _StageGroups(self.problem.variable_table)
        self._constraint_groups = _StageGroups(self.problem.constraint_table)
        self._checks = _Checks(self.problem)
        self.reset()

    # ------------------------------------------------------------------ public API
    @property
    def config(self) -> MPCCConfig:
        return self._config

    @config.setter
    def config(self, config: MPCCConfig) -> None:
        """Swap in new numbers (weights, limits, k_sigma, policy terms) at run time; a change
        of structure (horizon, dt, substeps, disks, the number of obstacle slots) or of the
        solver's settings needs a new controller."""
        if (config.structure_key() != self._config.structure_key()
                or obstacle_slots(config, self.opponents) != self.obstacle_slots
                or config.solver.solver_settings() != self._config.solver.solver_settings()):
            raise InputError("MPCC %s: a different structure or solver setting needs a new MPCCController"
                             % config.name)
        self._check_reach(config)
        self._use_config(config)

    def _use_config(self, config: MPCCConfig) -> None:
        """Take `config` (already checked) and derive the weights and bounds from it."""
        self._config = config
        self._weights = config.solver.objective_scale * np.array(config.objective_weights())
        self._lbx, self._ubx = self._base_bounds()

    def _check_reach(self, config: MPCCConfig) -> None:
        reach = config.horizon * config.dt * config.progress_rate_max
        if reach >= self.track.length:
            raise InputError("MPCC %s: a plan may reach %.1f m ahead (horizon x dt x progress_rate_max), more "
                             "than the %.1f m lap the centreline covers" % (config.name, reach, self.track.length))

    def warm_start(self) -> "WarmStart":
        """A copy of what the next solve starts from (previous solution, duals, input)."""
        return WarmStart(copy.deepcopy(self._previous), self._u_prev.copy(), self.problem.n_variables)

    def start_from(self, warm: "WarmStart") -> None:
        """Start the next solve from another controller's `warm_start()` (same problem
        structure): how bench/mpcc.py solves the problem a candidate solved from the same guess."""
        if warm.n_variables != self.problem.n_variables:
            raise InputError("MPCC %s: a warm start of a problem with %d variables, not %d"
                             % (self.config.name, warm.n_variables, self.problem.n_variables))
        self._previous = copy.deepcopy(warm.previous)
        self._u_prev = warm.u_prev.copy()

    def reset(self) -> None:
        """Forget the previous plan, input and progress (new race, or the car was moved)."""
        self._previous: Optional[_Previous] = None
        self._u_prev = np.zeros(NU)

    def solve(self, state, opponent: Others = None, stamp: float = 0.0,
              speed_limit: Optional[float] = None) -> MPCCResult:
        """Plan from `state` (6,) at time `stamp` (s) given the other car's distribution, or a
        sequence of other cars' (the `obstacle_slots` nearest are avoided: `nearest_obstacles`).

        `speed_limit` (m/s) lowers the config's for this solve only (a variable bound: nothing is
        recompiled); the degraded modes use it. Never raises: any failure (solver, bad input,
        internal error) is logged and answered with the fallback.
        """
        started = time.perf_counter()
        try:
            return self._checked_solve(state, opponent, stamp, started, speed_limit)
        except Exception as error:  # even the fallback failed: the control loop still gets a command
            LOG.exception("MPCC %s: the fallback raised too; coasting straight", self.config.name)
            return self._coast(stamp, started, "fallback failed: %r" % error)

    def _checked_solve(self, state, opponent, stamp, started: float, speed_limit=None) -> MPCCResult:
        try:
            state = np.asarray(state, dtype=float).reshape(NX)
        except (TypeError, ValueError) as error:
            return self._fallback(None, stamp, started, "state is not a 6-vector: %s" % error)
        if not np.all(np.isfinite(state)) or np.any(np.abs(state) > MAX_MAGNITUDE):  # no car's: the plan would be NaN
            return self._fallback(None, stamp, started,
                                  "state is not finite (or beyond %g): %s" % (MAX_MAGNITUDE, state))
        others = _as_list(opponent)
        if not all(_finite_distribution(other) for other in others):
            return self._fallback(state, stamp, started, "the other car's distribution is not finite")
        if self._previous is not None:
            # estimators wrap the heading into [-pi, pi): keep it continuous with the previous
            # plan, or the warm start would be 2 pi off and Ipopt spend its iterations on it
            state = state.copy()
            state[2] = self._previous.state[2] + wrap_angle(state[2] - self._previous.state[2])
        try:
            return self._solve(state, others, float(stamp), started, speed_limit)
        except Exception as error:  # the control loop must get a command whatever went wrong
            LOG.exception("MPCC solve raised; using the fallback")
            return self._fallback(state, stamp, started, "internal error: %r" % error)

    def coast(self, stamp: float, reason: str) -> MPCCResult:
        """No solve: zero force and steering (a car that has no state to plan from)."""
        return self._coast(stamp, time.perf_counter(), reason)

    def _coast(self, stamp, started: float, reason: str) -> MPCCResult:
        """The last resort: zero force and steering, the last known state held as the plan."""
        state = self._previous.state if self._previous is not None else np.zeros(NX)
        n = self.config.horizon
        states = np.tile(state, (n + 1, 1))
        s, e_lat, e_psi = self.track.to_frenet(state[0], state[1], state[2])
        frenet = np.tile([float(s), float(e_lat), float(e_psi), state[3]], (n + 1, 1))
        self._u_prev = np.zeros(NU)
        return MPCCResult(np.zeros(NU), states, frenet, np.zeros((n, NU)), np.full(n + 1, float(s)), "fallback",
                          reason, time.perf_counter() - started, 0, float(stamp), self.config.dt, "fallback")

    # ------------------------------------------------------------------ the solve
    def _solve(self, state: np.ndarray, others: List[TrajectoryDistribution], stamp: float, started: float,
               speed_limit=None) -> MPCCResult:
        config = self.config
        guess, s0, e_lat0 = self._initial_guess(state, stamp)
        parameters = self._parameters(state, s0, guess.w, others, stamp)
        if guess.lam_x is None:
            self._initial_slacks(guess.w, parameters)
        if config.solver.force_failure:
            return self._fallback(state, stamp, started, "forced failure (solver.force_failure)", guess=guess)
        lbx, ubx = self._bounds(state, speed_limit, e_lat0)
        solver = self._warm_solver if guess.lam_x is not None else self._cold_solver
        arguments = dict(x0=guess.w, p=parameters, lbx=lbx, ubx=ubx, lbg=self.problem.lbg, ubg=self.problem.ubg)
        if guess.lam_x is not None:
            arguments.update(lam_x0=guess.lam_x, lam_g0=guess.lam_g)
        output = solver(**arguments)
        stats = solver.stats()
        iterations = int(stats.get("iter_count", -1))
        w = np.asarray(output["x"], dtype=float).ravel()
        outcome, message = self._judge(stats, w, np.asarray(output["g"], dtype=float).ravel(), lbx, ubx)
        if outcome not in USED_OUTCOMES:
            return self._fallback(state, stamp, started, message, iterations, guess, outcome)
        self._previous = _Previous(stamp, state, _Guess(w, np.asarray(output["lam_x"]).ravel(),
                                                        np.asarray(output["lam_g"]).ravel()))
        return self._result(state, w, "ok", message, started, iterations, stamp, outcome)

    def _judge(self, stats: Dict, w: np.ndarray, g: np.ndarray, lbx: np.ndarray, ubx: np.ndarray):
        """The outcome of the back end's answer (one of `SOLVER_OUTCOMES`) and the result's message.

        A converged answer or one stopped by the iteration or time cap (a suboptimal plan: what
        early termination in real-time MPC relies on) is used only if it satisfies this solve's
        bounds and constraints (`_violations`): neither the back end's status nor the dynamics
        residual, which the SQP's closing simulation makes zero, says that it does. A failed QP
        is never used, whatever the iteration it failed at.
        """
        status = "%s %s" % (self.config.solver.backend, stats.get("return_status", "unknown"))
        if not (np.all(np.isfinite(w)) and np.all(np.isfinite(g))):
            return "fallback", "%s: non-finite solution" % status
        if stats.get("qp_failed", False):
            return "qp_failed", "fallback: %s" % status
        if stats.get("success", False):
            outcome = "converged"
        elif (stats.get("unified_return_status") == "SOLVER_RET_LIMITED"
              or int(stats.get("iter_count", 0)) >= self.config.solver.max_iter):
            outcome = "capped"
        else:
            return "fallback", "fallback: %s" % status
        violations = self._violations(w, g, lbx, ubx)
        if violations:
            group, size = violations[0]
            others = "" if len(violations) == 1 else "; also %s" % ", ".join(name for name, _ in violations[1:])
            return "rejected", "rejected: %s (%s): %s violated by %.3g %s (tolerance %.3g%s)" % (
                status, outcome, group, size, VIOLATION_UNITS[group], self._tolerance(group), others)
        return outcome, status if outcome == "converged" else "%s: capped, iterate used" % status

    def _violations(self, w: np.ndarray, g: np.ndarray, lbx: np.ndarray, ubx: np.ndarray):
        """[(group, size)] of the groups of bounds and constraints that `w` (and g, the constraints
        at w) violates by more than the group's tolerance, worst (relative to it) first: the
        variable bounds of this solve (`lbx`, `ubx`: inputs, progress rate, the speed limit with
        its braking ramp, slacks >= 0) and every row of g: the dynamics and initial state as they
        are, the track and collision rows with their slacks closed, so that the hard track line
        (the track slack's upper bound) is where the planned CG is (`_Checks`). Sizes are in the
        units of `VIOLATION_UNITS`; the tolerances are `solver.acceptance` where it names the
        group, else `solver.constraint_tolerance`."""
        excess = [(size / self._tolerance(group), group, size)
                  for group, size in self._checks.sizes(w, g, lbx, ubx).items() if size > self._tolerance(group)]
        return [(group, size) for _, group, size in sorted(excess, reverse=True)]

    def _tolerance(self, group: str) -> float:
        solver = self.config.solver
        if group in ACCEPTANCE_GROUPS:
            return getattr(solver.acceptance, ACCEPTANCE_GROUPS[group])
        return solver.constraint_tolerance

    # ------------------------------------------------------------------ guesses
    def _initial_guess(self, state: np.ndarray, stamp: float):
        """The shifted previous solution (or a cold rollout), made consistent with the
        measured state: X_0, s_0 (projected near where the plan expected it), u_{-1}, and
        s_1..s_N re-integrated from the progress rates; with s_0 and the car's lateral offset
        there."""
        problem = self.problem
        elapsed = None if self._previous is None else stamp - self._previous.stamp
        guess = self._shifted(elapsed)
        if guess is not None:
            moved = float(np.hypot(*(guess.w[problem.state_index[0, :2]] - state[:2])))
            if moved > JUMP_DISTANCE:
                LOG.info("MPCC %s: the car is %.2f m from where its last plan put it; starting cold",
                         self.config.name, moved)
                guess = None
        near_s = None
        if guess is not None:
            near_s = self.track.wrap(guess.w[problem.index["progress"][0]])
        s0, e_lat0, _ = (float(v) for v in self.track.to_frenet(state[0], state[1], state[2], near_s=near_s))
        if guess is None:
            guess = self._cold_guess(state, s0)
        w = guess.w
        w[problem.state_index[0]] = state
        rates = w[problem.index["progress_rate"][:-1]]
        w[problem.index["progress"]] = s0 + np.concatenate([[0.0], np.cumsum(rates) * self.config.dt])
        w[problem.index["previous_force"][0]], w[problem.index["previous_steering"][0]] = self._u_prev
        w[problem.index["previous_force"][1:]] = w[problem.index["force"][:-1]]
        w[problem.index["previous_steering"][1:]] = w[problem.index["steering"][:-1]]
        return guess, s0, e_lat0

    def _shifted(self, elapsed: Optional[float]) -> Optional[_Guess]:
        """The previous solution advanced by `elapsed` seconds, or None when there is none or it is stale.

        Stage k of the new guess is the previous one at fractional stage k + elapsed/Ts:
        states are interpolated at the new stage times (the plan is extended by one model
        step at its end), inputs become their average over the new step. Duals are
        shifted the same way, each constraint and bound along its own stages.
        """
        previous = self._previous
        if previous is None or elapsed is None or elapsed < 0.0 or elapsed > self.config.horizon * self.config.dt / 2:
            return None
        shift = elapsed / self.config.dt
        guess = _Guess(self._variable_groups.shift(previous.guess.w, shift, self._beyond_plan(previous.guess.w)))
        if previous.guess.lam_x is not None:
            guess.lam_x = self._variable_groups.shift(previous.guess.lam_x, shift)
            guess.lam_g = self._constraint_groups.shift(previous.guess.lam_g, shift)
        return guess

    def _beyond_plan(self, w: np.ndarray) -> np.ndarray:
        """Every variable one stage past its last one: the state stepped by the model under
        the held last input, everything else (inputs, slacks) held."""
        problem, n = self.problem, self.config.horizon
        beyond = w.copy()
        last_input = w[problem.input_index[n - 1]]
        state = problem.state_index[n]
        beyond[state] = problem.model.step(w[state], last_input)
        beyond[problem.index["progress"][n]] = (w[problem.index["progress"][n]]
                                                + self.config.dt * w[problem.index["progress_rate"][n - 1]])
        beyond[problem.index["previous_force"][n]], beyond[problem.index["previous_steering"][n]] = last_input
        return beyond

    def _cold_guess(self, state: np.ndarray, s0: float) -> _Guess:
        """A dynamically consistent rollout of a pure-pursuit driver along the centreline."""
        vehicle, config, problem = self.params, self.config, self.problem
        n = config.horizon
        w = np.zeros(problem.n_variables)
        target_speed = ROLLOUT_SPEED_FRACTION * config.speed_limit
        x = state.copy()
        s = s0
        for k in range(n):
            speed = max(x[3], 0.0)
            lookahead = max(ROLLOUT_LOOKAHEAD_MIN, ROLLOUT_LOOKAHEAD_TIME * speed)
            tx, ty, _ = self.track.centreline(s + lookahead)
            bearing = np.arctan2(ty - x[1], tx - x[0]) - x[2]
            distance = np.hypot(tx - x[0], ty - x[1])
            steering = np.arctan2(2.0 * vehicle.wheelbase * np.sin(bearing), max(distance, 1e-3))
            force = vehicle.mass * (target_speed - x[3]) / ROLLOUT_SPEED_TIME
            control = problem.model.clip_control([force, steering])
            x = problem.model.step(x, control)
            s_next = float(self.track.to_frenet(x[0], x[1], x[2], near_s=self.track.wrap(s + speed * config.dt))[0])
            rate = np.clip(self.track.gap(s_next, self.track.wrap(s)) / config.dt, 0.0, config.progress_rate_max)
            s = s + rate * config.dt
            w[problem.input_index[k]] = control
            w[problem.index["progress_rate"][k]] = rate
            w[problem.state_index[k + 1]] = x
        return _Guess(w)

    def _initial_slacks(self, w: np.ndarray, parameters: np.ndarray) -> None:
        """Slacks that make the guess satisfy the soft constraints (an interior starting point)."""
        problem = self.problem
        w[problem.index["track_slack"]] = 0.0
        for slack in problem.obstacle_slacks:
            w[problem.index[slack]] = 0.0
        g = np.asarray(problem.constraints(w, parameters)).ravel()
        track = g[problem.constraint_table[:, problem.slots("track")]]
        w[problem.index["track_slack"]] = np.maximum(np.maximum(track[:, 0], -track[:, 1]), 0.0)
        for slot, slack in enumerate(problem.obstacle_slacks):
            obstacle = g[problem.constraint_table[:, problem.obstacle_columns(slot)]]
            w[problem.index[slack]] = np.maximum(np.max(obstacle, axis=1), 0.0)

    # ------------------------------------------------------------------ parameters and bounds
    def _base_bounds(self):
        problem, vehicle, config = self.problem, self.params, self.config
        lower = np.full(problem.n_variables, -np.inf)
        upper = np.full(problem.n_variables, np.inf)
        limits = {"force": (-vehicle.max_force, vehicle.max_force), "steering": (-vehicle.max_steering, vehicle.max_steering),
                  "progress_rate": (0.0, config.progress_rate_max), "track_slack": (0.0, np.inf)}
        limits.update((slack, (0.0, np.inf)) for slack in problem.obstacle_slacks)
        for name, (low, high) in limits.items():
            index = problem.index[name][problem.index[name] >= 0]
            lower[index], upper[index] = low, high
        upper[problem.index["v_lon"][1:]] = config.speed_limit
        if config.track_bounds.hard_margin is not None:
            upper[problem.index["track_slack"][1:]] = self._hard_slack()
        return lower, upper

    def _hard_slack(self) -> float:
        """The largest track slack of a stage after the first: up to the hard line."""
        return self.config.track_bounds.margin - self.config.track_bounds.hard_margin

    def _bounds(self, state: np.ndarray, speed_limit: Optional[float] = None, e_lat0: float = 0.0):
        """Variable bounds; the speed limit (the config's, or a lower one for this solve) is
        relaxed along a braking ramp when the car is already faster than it (after a push, or a
        lowered limit), and the hard track line along a ramp back when the car (at lateral offset
        e_lat0) is already beyond it, so the problem stays feasible."""
        upper = self._ubx
        if self.config.track_bounds.hard_margin is not None:
            beyond = abs(e_lat0) - (self.track.width / 2.0 - self.config.track_bounds.margin)
            if beyond > self._hard_slack():
                upper = upper.copy()
                stages = np.arange(1, self.config.horizon + 1)
                ramp = beyond - HARD_BOUND_RECOVERY * self.config.dt * np.maximum(0, stages - HARD_BOUND_HOLD)
                upper[self.problem.index["track_slack"][1:]] = np.maximum(self._hard_slack(), ramp)
        limit = self.config.speed_limit if speed_limit is None else min(float(speed_limit), self.config.speed_limit)
        speed = state[3]
        if speed > limit or limit < self.config.speed_limit:
            upper = upper.copy() if upper is self._ubx else upper
            braking = BRAKING_SHARE * self.params.max_force / self.params.mass
            ramp = speed - braking * self.config.dt * np.arange(1, self.config.horizon + 1)
            upper[self.problem.index["v_lon"][1:]] = np.maximum(limit, ramp)
        return self._lbx, upper

    def _parameters(self, state: np.ndarray, s0: float, w: np.ndarray, others: List[TrajectoryDistribution],
                    stamp: float) -> np.ndarray:
        problem, config = self.problem, self.config
        layout = problem.parameters
        values = np.zeros(layout.size)
        values[layout["x0"]] = state
        values[layout["s0"]] = s0
        values[layout["u_prev"]] = self._u_prev
        values[layout["weights"]] = self._weights
        values[layout["bound"]] = self.track.width / 2.0 - config.track_bounds.margin
        for name, stages in self._opponent_stages(w, others, stamp).items():
            values[layout[name]] = np.concatenate([[stages[0]], stages])
        return values

    def _opponent_stages(self, w: np.ndarray, others: List[TrajectoryDistribution],
                         stamp: float) -> Dict[str, np.ndarray]:
        """Per-stage (1..N) parameters of the collision constraints and the blocking term.

        The blocking term follows, at each stage, the nearest car behind within
        `blocking.range` (with one other car: that car, where it is behind).
        """
        n, config, problem = self.config.horizon, self.config, self.problem
        stages = {"block_weight": np.zeros(n), "block_e_lat": np.zeros(n)}
        for slot in range(problem.obstacle_slots):
            stages.update((slot_name(name, slot), np.full(n, value)) for name, value in PARKED_ELLIPSE.items())
        if not others:
            return stages
        views = [opponent_at_stages(self.track, other, stamp, config.dt, n) for other in others]
        positions = w[problem.state_index[1:, :2]]
        own_progress = self.track.wrap(w[problem.index["progress"][1:]])
        if config.blocking.weight != 0.0:
            gaps = np.array([self.track.gap(own_progress, view["s"]) for view in views])
            behind_each = (gaps >= 0.0) & (gaps <= config.blocking.range)
            nearest = np.argmin(np.where(behind_each, gaps, np.inf), axis=0)
            stage = np.arange(n)
            gap, behind = gaps[nearest, stage], behind_each[nearest, stage]
            weight = config.solver.objective_scale * config.blocking.weight
            stages["block_weight"] = np.where(behind, weight / (1.0 + gap) ** 2, 0.0)
            stages["block_e_lat"] = np.array([view["e_lat"] for view in views])[nearest, stage]
        if config.obstacle.enabled:
            ellipses, distances = zip(*(self._ellipse_stages(view, positions) for view in views))
            for slot, chosen in enumerate(nearest_obstacles(np.array(distances), problem.obstacle_slots)):
                stages.update((slot_name(name, slot), values) for name, values in ellipses[chosen].items())
        return stages

    def _ellipse_stages(self, other: Dict[str, np.ndarray], positions: np.ndarray):
        """(the per-stage ellipse parameters of the other car `other` (`opponent_at_stages`), its
        distance from the planned `positions` (N x 2) at each stage)."""
        obstacle = self.config.obstacle
        a, b = ellipse_semi_axes(self.params, obstacle, self.problem.disk_radius, other["var_along"],
                                 other["var_across"])
        distance = np.hypot(positions[:, 0] - other["x"], positions[:, 1] - other["y"])
        ellipse = dict(obstacle_x=other["x"], obstacle_y=other["y"], obstacle_cos=np.cos(other["psi"]),
                       obstacle_sin=np.sin(other["psi"]), obstacle_inv_a2=1.0 / a ** 2, obstacle_inv_b2=1.0 / b ** 2,
                       obstacle_active=(distance <= obstacle.activation_distance).astype(float))
        return ellipse, distance

    # ------------------------------------------------------------------ results
    def _result(self, state, w, status, message, started, iterations, stamp, outcome) -> MPCCResult:
        problem = self.problem
        states = w[problem.state_index]
        states[0] = state
        inputs = w[problem.input_index]
        progress = w[problem.index["progress"]]
        s, e_lat, e_psi = self.track.to_frenet(states[:, 0], states[:, 1], states[:, 2],
                                               near_s=self.track.wrap(progress))
        frenet = np.column_stack([s, e_lat, e_psi, states[:, 3]])
        command = problem.model.clip_control(inputs[0])
        if status != "ok":
            command[0] = min(command[0], self.config.fallback.max_force)
        self._u_prev = command.copy()
        return MPCCResult(command, states, frenet, inputs, progress, status, message,
                          time.perf_counter() - started, iterations, stamp, self.config.dt, outcome)

    def _fallback(self, state: Optional[np.ndarray], stamp: float, started: float, reason: str,
                  iterations: int = 0, guess: Optional[_Guess] = None, outcome: str = "fallback") -> MPCCResult:
        """The shifted previous plan with a conservative command (or a rollout without a plan).

        `guess` is `_initial_guess(state, stamp)` when the caller has already built it (a
        failed solve); its slacks may have been set by `_initial_slacks`, which changes
        nothing: the result reads no slacks, and the next solve, having no duals from a
        fallback, sets them again."""
        LOG.warning("MPCC %s fallback at t=%.3f: %s", self.config.name, stamp, reason)
        if state is None:
            state = self._previous.state if self._previous is not None else np.zeros(NX)
        if guess is None:
            guess = self._initial_guess(state, stamp)[0]
        self._previous = _Previous(stamp, state, _Guess(guess.w))
        return self._result(state, guess.w, "fallback", reason, started, iterations, stamp, outcome)


# The groups `MPCCController._violations` checks, with the units of their sizes: variable bounds,
# the equality rows, and the soft rows with their slacks closed (`_Checks`).
VIOLATION_UNITS = {"force bound": "N", "steering bound": "rad", "progress rate bound": "m/s",
                   "speed limit": "m/s", "track slack >= 0": "m", "obstacle slack >= 0": "(of q)",
                   "dynamics": "(m, rad, m/s, rad/s, N)", "initial state": "(m, rad, m/s, rad/s, N)",
                   "hard track line": "m", "collision rows": "(of q)"}
# the groups held to a field of `solver.acceptance` (AcceptanceTolerances) instead of constraint_tolerance
ACCEPTANCE_GROUPS = {"speed limit": "speed_limit", "hard track line": "track"}
_BOUND_GROUPS = (("force bound", "force", slice(None), "both"), ("steering bound", "steering", slice(None), "both"),
                 ("progress rate bound", "progress_rate", slice(None), "both"),
                 ("speed limit", "v_lon", slice(1, None), "upper"),
                 ("track slack >= 0", "track_slack", slice(None), "lower"),
                 ("obstacle slack >= 0", "obstacle_slack", slice(None), "lower"))
_ROW_GROUPS = (("dynamics", "gap"), ("initial state", "initial"))


class _Checks:
    """The sizes of the groups in VIOLATION_UNITS in a few vector operations (a loop over the
    groups cost ~0.13 ms a solve): the bounds and equality rows as segments of one gathered
    vector, and the soft rows with their slacks closed.

    The track and collision rows hold their slack (e_lat beyond the margin <= sigma; 1 - q <= xi,
    see `problem`): they are judged at the smallest slack that satisfies them and its lower
    bound, which must be within its upper bound. A slack prices a plan, the car does not drive it:
    a re-simulated plan whose returned slack understates its rows is still the plan of a feasible
    iterate unless no slack within its bounds would do, i.e. unless its CG is beyond the hard
    track line (the collision slacks have no upper bound: those constraints are soft). Each
    obstacle slot's rows are judged at its own slack; "obstacle slack >= 0" covers every slot's."""

    def __init__(self, problem: MPCCProblem):
        self.groups = list(VIOLATION_UNITS)
        parts = {"lower": [], "upper": [], "rows": []}  # per part: (group number, indices), in gather order
        for group, name, stages, side in _BOUND_GROUPS:
            names = problem.obstacle_slacks if name == "obstacle_slack" else (name,)
            index = np.concatenate([problem.index[own][stages] for own in names])
            for part in ("lower", "upper"):
                if side in ("both", part):
                    parts[part].append((self.groups.index(group), index[index >= 0]))
        for group, kind in _ROW_GROUPS:
            parts["rows"].append((self.groups.index(group), np.flatnonzero(problem.constraint_kind == kind)))
        self.lower, self.upper, self.rows = (np.concatenate([index for _, index in parts[part]])
                                             for part in ("lower", "upper", "rows"))
        segments = parts["lower"] + parts["upper"] + parts["rows"]
        self.segment_group = np.array([number for number, _ in segments])
        self.starts = np.cumsum([0] + [index.size for _, index in segments[:-1]])
        self.lbg, self.ubg = problem.lbg[self.rows], problem.ubg[self.rows]
        # soft rows (group, rows, sign, slack): each row times its sign holds for a slack at least
        # that value + the slack; track rows [e_c - sigma - b <= 0, e_c + sigma + b >= 0]: the second negated
        self.soft = [("hard track line", problem.constraint_table[:, problem.slots("track")], np.array([1.0, -1.0]),
                      problem.index["track_slack"])]
        for slot, slack in enumerate(problem.obstacle_slacks):
            self.soft.append(("collision rows", problem.constraint_table[:, problem.obstacle_columns(slot)],
                              np.ones(problem.disks), problem.index[slack]))

    def sizes(self, w: np.ndarray, g: np.ndarray, lbx: np.ndarray, ubx: np.ndarray) -> Dict[str, float]:
        """The largest violation in each group (0 where none)."""
        rows = g[self.rows]
        values = np.concatenate([lbx[self.lower] - w[self.lower], w[self.upper] - ubx[self.upper],
                                 np.maximum(self.lbg - rows, rows - self.ubg)])
        largest = np.zeros(len(self.groups))
        np.maximum.at(largest, self.segment_group, np.maximum.reduceat(values, self.starts))
        sizes = dict(zip(self.groups, largest.tolist()))
        for group, soft_rows, sign, slack in self.soft:
            needed = np.maximum(np.max(g[soft_rows] * sign, axis=1) + w[slack], lbx[slack])
            sizes[group] = max(sizes[group], float(max(0.0, np.max(needed - ubx[slack]))))
        return sizes


def _as_list(others: Others) -> List[TrajectoryDistribution]:
    """The other cars a solve is given, as a list (none, one distribution, or a sequence of them)."""
    if others is None:
        return []
    if isinstance(others, TrajectoryDistribution):
        return [others]
    return list(others)


def nearest_obstacles(distances: np.ndarray, slots: int) -> np.ndarray:
    """The indices of the (at most) `slots` cars nearest to the plan, in the callers' order.

    `distances` (cars x stages) is each car's Euclidean distance from the planned position at
    each stage, the measure the activation test uses, and a car's is its smallest: the ellipse
    constraints are Euclidean, so the cars that can bind the plan are the ones that come closest
    to it (distance along the track ignores lateral offsets and ranks a car just across a hairpin,
    metres of track away but close in the plane, as far). Ties go to the earlier car. The chosen cars keep their order in the caller's
    list, so that a car keeps its slot (and its shifted multipliers) from one solve to the next
    as long as the same cars are chosen.
    """
    closest = distances.min(axis=1)
    return np.sort(np.argsort(closest, kind="stable")[:slots])


def _finite_distribution(distribution: TrajectoryDistribution) -> bool:
    """Whether every number the controller reads from a distribution is finite."""
    try:
        arrays = (distribution.frenet_mean, distribution.xy_mean, distribution.psi, distribution.xy_cov,
                  distribution.stamp, distribution.dt)
        return all(np.all(np.isfinite(np.asarray(values, dtype=float))) for values in arrays)
    except (TypeError, ValueError, AttributeError):
        return False


def ellipse_semi_axes(params: VehicleParams, obstacle: ObstacleConfig, disk_radius: float, var_along,
                      var_across) -> Tuple[np.ndarray, np.ndarray]:
    """Semi-axes (m) of the other car's collision ellipse, inflated by this car's disk radius.

    nominal (circumscribing the footprint) + extra margin + k standard deviations, where
    the standard deviations are the square roots of the given position variances (m^2)
    along and across the other car's heading (Zhu et al. 2023, Sec. IV).
    """
    nominal_a, nominal_b = nominal_semi_axes(params)
    inflation = obstacle.extra_margin + disk_radius
    return (nominal_a + inflation + obstacle.k_sigma * np.sqrt(var_along),
            nominal_b + inflation + obstacle.k_sigma * np.sqrt(var_across))


def _resample(values: np.ndarray, position: np.ndarray, extrapolate: bool) -> np.ndarray:
    """Rows of `values` (M x C, equally spaced) at fractional row `position` (N,): linear
    interpolation, and linear extrapolation past both ends (or the end rows held)."""
    if values.shape[0] == 1:
        return np.repeat(values, position.size, axis=0)
    where = position if extrapolate else np.clip(position, 0.0, values.shape[0] - 1.0)
    low = np.clip(np.floor(where).astype(int), 0, values.shape[0] - 2)
    fraction = (where - low)[:, None]
    return (1.0 - fraction) * values[low] + fraction * values[low + 1]


def opponent_at_stages(track: Track, opponent: TrajectoryDistribution, stamp: float, dt: float,
                       horizon: int) -> Dict[str, np.ndarray]:
    """The other car's predicted pose and position variances at stamp + dt * (1..horizon).

    Returns x, y, psi, s (wrapped), e_lat and the position variances along and across the
    other car's heading (m^2: the xy covariance rotated into its heading frame). Poses are
    interpolated (extrapolated linearly past the prediction's ends), covariances
    interpolated and held constant beyond.
    """
    # fractional index into the prediction's steps 1..M of each of our stage times
    position = (stamp + dt * np.arange(1, horizon + 1) - opponent.stamp) / opponent.dt - 1.0
    s_raw = opponent.frenet_mean[:, 0]
    s_unwrapped = track.unwrap(s_raw)
    poses = _resample(np.column_stack([opponent.xy_mean, np.unwrap(opponent.psi), s_unwrapped,
                                       opponent.frenet_mean[:, 1]]), position, extrapolate=True)
    cov = _resample(opponent.xy_cov.reshape(-1, 4)[:, [0, 1, 3]], position, extrapolate=False)
    psi = poses[:, 2]
    cos_psi, sin_psi = np.cos(psi), np.sin(psi)
    var_along = cos_psi ** 2 * cov[:, 0] + 2.0 * cos_psi * sin_psi * cov[:, 1] + sin_psi ** 2 * cov[:, 2]
    var_across = sin_psi ** 2 * cov[:, 0] - 2.0 * cos_psi * sin_psi * cov[:, 1] + cos_psi ** 2 * cov[:, 2]
    return {"x": poses[:, 0], "y": poses[:, 1], "psi": psi, "s": track.wrap(poses[:, 3]), "e_lat": poses[:, 4],
            "var_along": np.maximum(var_along, 0.0), "var_across": np.maximum(var_across, 0.0)}
