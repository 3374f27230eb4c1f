"""The MPCC nonlinear program of the paper's eq. (1), built once in CasADi.

Stages k = 0..N, each with a state part and a control part, in this order in the
decision vector:

    x_k = [X_k (6), s_k, F_{k-1}, delta_{k-1}]      (car state, progress, previous input)
    u_k = [F_k, delta_k, v_k]   (k < N)  +  [sigma_k, xi_k]

X_k is the car's state, s_k its progress, v_k the progress rate, sigma_k and xi_k the
slacks of the track bounds and the collision constraints at stage k. A problem built with
several obstacle slots (`obstacle_slots`, one ellipse each: other cars) has one collision
slack per slot, xi_k^j, appended after xi_k = xi_k^0, each priced like xi_k: a slack shared
by the slots would let an overlap with one car that cannot be avoided (one already beside
this car) loosen every other car's constraint by as much.

Carrying the previous input in the state makes the input-rate cost stage-local: the
Hessian of the Lagrangian is block diagonal per stage and the constraint Jacobian has the
banded optimal-control pattern, which a structure-exploiting solver (fatrop) reads off the
sparsity and which keeps Ipopt's sparse factorisation cheap.

Constraints, in order, for k = 0..N-1 then the terminal stage:
  * gap closing x_{k+1} = [f(X_k, u_k) (symbolic RK4 of `kmdkl_racing.vehicle`),
    s_k + Ts v_k, F_k, delta_k];
  * stage 0: x_0 = [X_0, s_0, u_{-1}] (the measured state, eq. 1b);
  * track bounds  e_c - sigma <= b  and  e_c + sigma >= -b  (b = W/2 - margin),
    collision  active_k (2 - q_i) - 1 - xi <= 0  for every disk i (1 - q_i <= xi where
    active_k = 1, a constraint that never binds where 0), q_i the squared normalised
    distance of disk centre i from the other car's inflated ellipse; with several slots,
    these rows for slot 0, then for slot 1 (its ellipse, flag and slack xi^1), and so on. At
    stage 0 these only bind the slacks (X_0 is fixed); they are there so that stage 0 is a
    stage like any other and the generated code holds one copy of the RK4 derivatives.
The contouring error e_c is the signed lateral offset from the centreline point at s_k
(positive to the left, like the track's e_lat), the lag error e_l the offset along its
tangent; with s_k a decision variable they approximate the projection (Liniger et al.).

Everything that a YAML file or the race changes (weights, the bound width, the other
car's predicted ellipses, blocking weights) is an NLP *parameter*, not a constant: one
compiled solver serves the EV and every OV policy, and tuning needs no recompilation.

Derivatives are assembled from per-stage SX functions (value, Jacobian, gradient, exact
Hessian of the stage Lagrangian) instead of differentiating the whole NLP at once: the
generated C code holds each stage function once instead of N expanded copies, which
cuts the compile time several-fold at the same evaluation cost.
"""
import math
from typing import Dict, List, Tuple

import casadi as ca
import numpy as np

from ..track import Track
from ..vehicle import NU, NX, VehicleModel, VehicleParams
from .config import WEIGHT_NAMES

STATE_PART = ("x", "y", "psi", "v_lon", "v_lat", "w_z", "progress", "previous_force", "previous_steering")
INPUT_PART = ("force", "steering", "progress_rate")
SLACK_PART = ("track_slack", "obstacle_slack")
NS = len(STATE_PART)
VARIABLE_NAMES = STATE_PART + INPUT_PART + SLACK_PART
OBSTACLE_PARAMETERS = ("obstacle_x", "obstacle_y", "obstacle_cos", "obstacle_sin", "obstacle_inv_a2",
                       "obstacle_inv_b2", "obstacle_active")
STAGE_PARAMETERS = ("block_weight", "block_e_lat") + OBSTACLE_PARAMETERS
STAGE_KINDS = ("middle", "last")
CENTRELINE_SPACING = 0.025  # m between the knots of the centreline spline


class Layout:
    """Named slices of a flat vector, so that the controller never counts indices by hand."""

    def __init__(self, entries: List[Tuple[str, int]]):
        self.slices: Dict[str, slice] = {}
        offset = 0
        for name, size in entries:
            self.slices[name] = slice(offset, offset + size)
            offset += size
        self.size = offset

    def __getitem__(self, name: str) -> slice:
        return self.slices[name]


def stage_kind(k: int, horizon: int) -> str:
    return "last" if k == horizon else "middle"


def slot_name(name: str, slot: int) -> str:
    """The name of obstacle parameter or slack `name` in slot `slot`: slot 0 keeps the one-obstacle
    problem's names, so that a one-slot problem is the problem built before slots existed."""
    return name if slot == 0 else "%s_%d" % (name, slot)


def extra_slacks(obstacle_slots: int) -> Tuple[str, ...]:
    """The collision slacks of slots 1.., after the one-obstacle problem's two slacks."""
    return tuple(slot_name("obstacle_slack", slot) for slot in range(1, obstacle_slots))


def stage_variable_names(kind: str, obstacle_slots: int = 1) -> Tuple[str, ...]:
    """The decision variables of a stage of `kind`, in order."""
    own = {"middle": STATE_PART + INPUT_PART + SLACK_PART, "last": STATE_PART + SLACK_PART}[kind]
    return own + extra_slacks(obstacle_slots)


def stage_parameter_names(obstacle_slots: int = 1) -> Tuple[str, ...]:
    """The per-stage parameters, in order: the one-obstacle problem's, then slot 1's ellipse, ..."""
    return STAGE_PARAMETERS + tuple(slot_name(name, slot) for slot in range(1, obstacle_slots)
                                    for name in OBSTACLE_PARAMETERS)


def disk_offsets(params: VehicleParams, disks: int) -> Tuple[np.ndarray, float]:
    """Centres (m along the heading from the CG) and common radius of `disks` equal disks
    whose union covers the car's footprint rectangle."""
    piece = params.length / disks
    offsets = -params.length / 2.0 + piece * (np.arange(disks) + 0.5)
    radius = math.hypot(piece / 2.0, params.width / 2.0)
    return offsets, radius


def nominal_semi_axes(params: VehicleParams) -> Tuple[float, float]:
    """Semi-axes of the smallest-area ellipse around the footprint rectangle (sqrt(2) x half sides)."""
    return math.sqrt(2.0) * params.length / 2.0, math.sqrt(2.0) * params.width / 2.0


class MPCCProblem:
    """The NLP (variables, parameters, cost, constraints, derivatives) and its index layout.

    `nlp` is the dict for `casadi.nlpsol`; `derivative_functions(backend)` the Jacobian,
    gradient and Hessian functions in the signatures that backend loads; `lbg`/`ubg` the
    constant constraint bounds (`equality` marks the rows where they are equal: the gap
    closing and initial constraints); `index[name]` the decision-vector index of variable
    `name` at every stage (-1 where the stage has none); `variable_table` and
    `constraint_table` (stages x slots, -1 where absent) the same for all of w and g,
    which is how primal and dual guesses are shifted stage by stage.

    `obstacle_slots` ellipses (other cars) are constrained against, each with its own
    parameters, flag and slack (`obstacle_slacks`); the default, one, is the one-obstacle
    problem, expression for expression.
    """

    def __init__(self, track: Track, params: VehicleParams, horizon: int, dt: float, substeps: int,
                 disks: int, obstacle_slots: int = 1):
        if int(obstacle_slots) < 1:
            raise ValueError("MPCCProblem: obstacle_slots must be at least 1, got %r" % obstacle_slots)
        self.track = track
        self.params = params
        self.horizon = int(horizon)
        self.dt = float(dt)
        self.disks = int(disks)
        self.obstacle_slots = int(obstacle_slots)
        self.obstacle_slacks = ("obstacle_slack",) + extra_slacks(self.obstacle_slots)
        self.stage_parameters = stage_parameter_names(self.obstacle_slots)
        self.variable_names = VARIABLE_NAMES + extra_slacks(self.obstacle_slots)
        self.model = VehicleModel(params, dt=dt, substeps=substeps)
        self.disk_offsets, self.disk_radius = disk_offsets(params, self.disks)
        self.centreline = track.casadi_centreline(CENTRELINE_SPACING)
        n = self.horizon
        self.parameters = Layout([("x0", NX), ("s0", 1), ("u_prev", NU), ("weights", len(WEIGHT_NAMES)),
                                  ("bound", 1)] + [(name, n + 1) for name in self.stage_parameters])
        self._build_layout()
        self._stage = {kind: self._stage_functions(kind) for kind in STAGE_KINDS}
        self._build()

    # ------------------------------------------------------------------ layout
    def _build_layout(self) -> None:
        n = self.horizon
        self.index = {name: np.full(n + 1, -1, dtype=int) for name in self.variable_names}
        self.stage_start = np.zeros(n + 1, dtype=int)
        self.stage_size = np.zeros(n + 1, dtype=int)
        count = 0
        for k in range(n + 1):
            names = stage_variable_names(stage_kind(k, n), self.obstacle_slots)
            self.stage_start[k], self.stage_size[k] = count, len(names)
            for name in names:
                self.index[name][k] = count
                count += 1
        self.n_variables = count
        self.variable_table = np.stack([self.index[name] for name in self.variable_names], axis=1)
        self.state_index = np.stack([self.index[name] for name in STATE_PART[:NX]], axis=1)
        self.input_index = np.stack([self.index[name][:n] for name in ("force", "steering")], axis=1)

        kinds: List[str] = []
        sizes = {"gap": NS, "initial": NS, "track": 2, "obstacle": self.disks * self.obstacle_slots}
        self._slot_offset = dict(zip(sizes, np.cumsum([0] + list(sizes.values()))[:-1]))
        self._slot_size = sizes
        self.constraint_table = np.full((n + 1, sum(sizes.values())), -1, dtype=int)
        for k in range(n + 1):
            stage_rows = ([] if k == n else ["gap"]) + (["initial"] if k == 0 else []) + ["track", "obstacle"]
            for kind in stage_rows:
                slots = self._slot_offset[kind] + np.arange(sizes[kind])
                self.constraint_table[k, slots] = len(kinds) + np.arange(sizes[kind])
                kinds.extend([kind] * sizes[kind])
        self.constraint_kind = np.array(kinds)
        self.equality = (self.constraint_kind == "gap") | (self.constraint_kind == "initial")
        self.n_constraints = len(kinds)

    def slots(self, kind: str) -> slice:
        """The columns of `constraint_table` that hold constraints of `kind` (gap, initial, track, obstacle)."""
        start = self._slot_offset[kind]
        return slice(start, start + self._slot_size[kind])

    def obstacle_columns(self, slot: int) -> slice:
        """The columns of `constraint_table` that hold the collision rows of obstacle slot `slot`."""
        start = self._slot_offset["obstacle"] + slot * self.disks
        return slice(start, start + self.disks)

    # ------------------------------------------------------------------ stage functions
    def _stage_expressions(self, kind: str, z, q):
        """(next state part, constraint rows, cost) of one stage of `kind` (SX expressions)."""
        dt = self.dt
        x = z[:NS]
        weights = dict(zip(WEIGHT_NAMES, ca.vertsplit(q[:len(WEIGHT_NAMES)])))
        cost = 0
        next_state = ca.SX(0, 1)
        if kind == "middle":
            control, rate = z[NS:NS + NU], z[NS + NU]
            next_state = ca.vertcat(self.model.discrete(x[:NX], control), x[NX] + dt * rate, control)
            change = control - x[NX + 1:]
            cost += (weights["force"] * control[0] ** 2 + weights["steering"] * control[1] ** 2
                     + weights["force_rate"] * change[0] ** 2 + weights["steering_rate"] * change[1] ** 2
                     - weights["progress"] * dt * rate)

        names = stage_variable_names(kind, self.obstacle_slots)
        track_slack = z[names.index("track_slack")]
        obstacle_slacks = [z[names.index(name)] for name in self.obstacle_slacks]
        bound = q[len(WEIGHT_NAMES)]
        here = dict(zip(self.stage_parameters, ca.vertsplit(q[len(WEIGHT_NAMES) + 1:])))
        x_ref, y_ref, cos_h, sin_h = ca.vertsplit(self.centreline(x[NX]))
        dx, dy = x[0] - x_ref, x[1] - y_ref
        contouring = -sin_h * dx + cos_h * dy
        lag = cos_h * dx + sin_h * dy
        rows = [contouring - track_slack - bound, contouring + track_slack + bound]
        cos_psi, sin_psi = ca.cos(x[2]), ca.sin(x[2])
        for slot, obstacle_slack in enumerate(obstacle_slacks):
            ellipse = {name: here[slot_name(name, slot)] for name in OBSTACLE_PARAMETERS}
            for offset in self.disk_offsets:
                ddx = x[0] + offset * cos_psi - ellipse["obstacle_x"]
                ddy = x[1] + offset * sin_psi - ellipse["obstacle_y"]
                along = ellipse["obstacle_cos"] * ddx + ellipse["obstacle_sin"] * ddy
                across = -ellipse["obstacle_sin"] * ddx + ellipse["obstacle_cos"] * ddy
                distance = along ** 2 * ellipse["obstacle_inv_a2"] + across ** 2 * ellipse["obstacle_inv_b2"]
                # an inactive row reads -1 - xi <= 0: strictly satisfied, so it does not
                # duplicate the bound xi >= 0 (degenerate multipliers stall the dual iterates)
                rows.append(ellipse["obstacle_active"] * (2.0 - distance) - 1.0 - obstacle_slack)
        cost += (weights["contouring"] * contouring ** 2 + weights["lag"] * lag ** 2
                 + here["block_weight"] * (contouring - here["block_e_lat"]) ** 2
                 + weights["track_slack_linear"] * track_slack
                 + weights["track_slack_quadratic"] * track_slack ** 2
                 + weights["obstacle_slack_linear"] * obstacle_slacks[0]
                 + weights["obstacle_slack_quadratic"] * obstacle_slacks[0] ** 2)
        for obstacle_slack in obstacle_slacks[1:]:  # every slot's slack at slot 0's price
            cost += (weights["obstacle_slack_linear"] * obstacle_slack
                     + weights["obstacle_slack_quadratic"] * obstacle_slack ** 2)
        return next_state, ca.vertcat(*rows), cost

    def _stage_functions(self, kind: str) -> Dict[str, ca.Function]:
        """value, jacobian, gradient and hessian Functions of one stage of `kind`.

        The stage Lagrangian is lam_f cost - lam_next' next + lam_rows' rows: the gap
        closing rows x_{k+1} - next are linear in x_{k+1}, so all curvature is in z_k.
        """
        z = ca.SX.sym("z", len(stage_variable_names(kind, self.obstacle_slots)))
        q = ca.SX.sym("q", len(WEIGHT_NAMES) + 1 + len(self.stage_parameters))
        next_state, rows, cost = self._stage_expressions(kind, z, q)
        lam_f = ca.SX.sym("lam_f")
        lam_next = ca.SX.sym("lam_next", next_state.numel())
        lam_rows = ca.SX.sym("lam_rows", rows.numel())
        lagrangian = lam_f * cost - ca.dot(lam_next, next_state) + ca.dot(lam_rows, rows)
        hessian, _ = ca.hessian(lagrangian, z)
        name = "mpcc_%s" % kind
        return {
            "value": ca.Function(name, [z, q], [next_state, rows, cost]),
            "jacobian": ca.Function(name + "_jac", [z, q], [ca.jacobian(next_state, z), ca.jacobian(rows, z)]),
            "gradient": ca.Function(name + "_grad", [z, q], [ca.gradient(cost, z)]),
            "hessian": ca.Function(name + "_hess", [z, q, lam_f, lam_next, lam_rows], [hessian]),
        }

    # ------------------------------------------------------------------ the NLP
    def _stage_parameters(self, p, k: int):
        par = self.parameters
        return ca.vertcat(p[par["weights"]], p[par["bound"]], *[p[par[name]][k] for name in self.stage_parameters])

    def _build(self) -> None:
        n = self.horizon
        w = ca.MX.sym("w", self.n_variables)
        p = ca.MX.sym("p", self.parameters.size)
        lam_f = ca.MX.sym("lam_f")
        lam_g = ca.MX.sym("lam_g", self.n_constraints)
        par = self.parameters
        cost, rows, gradients, jacobian_rows, hessians = 0, [], [], [], []
        row = 0
        for k in range(n + 1):
            functions = self._stage[stage_kind(k, n)]
            start, size = int(self.stage_start[k]), int(self.stage_size[k])
            z, q = w[start:start + size], self._stage_parameters(p, k)
            next_state, stage_rows, stage_cost = functions["value"](z, q)
            jac_next, jac_rows = functions["jacobian"](z, q)
            cost += stage_cost
            gradients.append(functions["gradient"](z, q))
            blocks = []
            if k < n:
                rows.append(w[start + size:start + size + NS] - next_state)
                blocks.append(ca.horzcat(-jac_next, ca.MX(ca.DM.eye(NS))))
                lam_next = lam_g[row:row + NS]
                row += NS
            else:
                lam_next = ca.MX(0, 1)
            width = size + (NS if k < n else 0)
            if k == 0:
                rows.append(z[:NS] - ca.vertcat(p[par["x0"]], p[par["s0"]], p[par["u_prev"]]))
                blocks.append(ca.MX(ca.horzcat(ca.DM.eye(NS), ca.DM(NS, width - NS))))
                row += NS
            rows.append(stage_rows)
            blocks.append(ca.horzcat(jac_rows, ca.MX(jac_rows.size1(), width - size)))
            lam_rows = lam_g[row:row + stage_rows.numel()]
            row += stage_rows.numel()
            block = ca.vertcat(*blocks)
            after = self.n_variables - start - width
            jacobian_rows.append(ca.horzcat(ca.MX(block.size1(), start), block, ca.MX(block.size1(), after)))
            hessians.append(functions["hessian"](z, q, lam_f, lam_next, lam_rows))
        g = ca.vertcat(*rows)
        jacobian = ca.vertcat(*jacobian_rows)
        hessian = ca.diagcat(*hessians)
        gradient = ca.vertcat(*gradients)
        self.nlp = {"x": w, "p": p, "f": cost, "g": g}
        self._functions = {
            "jac_g": ca.Function("nlp_jac_g", [w, p], [g, jacobian], ["x", "p"], ["g", "jac_g_x"]),
            "grad_f_ipopt": ca.Function("nlp_grad_f", [w, p], [cost, gradient], ["x", "p"], ["f", "grad_f_x"]),
            "grad_f_fatrop": ca.Function("nlp_grad_f", [w, p], [gradient], ["x", "p"], ["grad_f_x"]),
            "hess_ipopt": ca.Function("nlp_hess_l", [w, p, lam_f, lam_g], [ca.triu(hessian)],
                                      ["x", "p", "lam_f", "lam_g"], ["triu_hess_gamma_x_x"]),
            "hess_fatrop": ca.Function("nlp_hess_l", [w, p, lam_f, lam_g],
                                       [lam_f * gradient + ca.mtimes(jacobian.T, lam_g), hessian],
                                       ["x", "p", "lam_f", "lam_g"], ["grad_gamma_x", "hess_gamma_x_x"]),
        }
        # the Hessian of the Lagrangian at lam_f = 1 as an expression (calling hess_fatrop for it
        # would evaluate that function's other output too: the stage Jacobians a second time)
        hessian_of_lagrangian = ca.substitute([hessian], [lam_f], [ca.MX(1.0)])[0]
        self._functions["qp_data"] = ca.Function(
            "mpcc_qp_data", [w, p, lam_g], [g, jacobian, gradient, hessian_of_lagrangian],
            ["x", "p", "lam_g"], ["g", "jac_g_x", "grad_f_x", "hess_l_x_x"])
        self.constraints = ca.Function("mpcc_constraints", [w, p], [g]).expand()
        # X_1..X_N (NX x N) of X_0 under the inputs u_0..u_{N-1} (NU x N): the gap closing done exactly
        self.rollout = self.model.discrete.mapaccum("mpcc_rollout", n)
        self.lbg, self.ubg = self._constraint_bounds()

    def derivative_functions(self, backend: str) -> Dict[str, ca.Function]:
        """{"nlp_jac_g", "nlp_grad_f", "nlp_hess_l"} in the signatures `backend` calls; for the
        sqp back end {"mpcc_qp_data"} (constraints, Jacobian, gradient and the Hessian of the
        Lagrangian with a unit cost multiplier, in one call)."""
        if backend == "sqp":
            return {"mpcc_qp_data": self._functions["qp_data"]}
        return {"nlp_jac_g": self._functions["jac_g"],
                "nlp_grad_f": self._functions["grad_f_%s" % backend],
                "nlp_hess_l": self._functions["hess_%s" % backend]}

    def _constraint_bounds(self) -> Tuple[np.ndarray, np.ndarray]:
        lower = np.zeros(self.n_constraints)
        upper = np.zeros(self.n_constraints)
        track_rows = np.flatnonzero(self.constraint_kind == "track")
        lower[track_rows[0::2]], upper[track_rows[0::2]] = -np.inf, 0.0
        lower[track_rows[1::2]], upper[track_rows[1::2]] = 0.0, np.inf
        obstacle_rows = self.constraint_kind == "obstacle"
        lower[obstacle_rows], upper[obstacle_rows] = -np.inf, 0.0
        return lower, upper

    # ------------------------------------------------------------------ numeric helpers
    def dynamics_residual(self, g: np.ndarray) -> float:
        """Largest violation of the gap-closing and initial equalities in constraint values g."""
        return float(np.max(np.abs(np.asarray(g).ravel()[self.equality])))
