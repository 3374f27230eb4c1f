"""Sequential quadratic programming over HPIPM: the MPCC's real-time-iteration back end.

Each iteration linearises the NLP at the current iterate (constraint values and Jacobian,
cost gradient, exact Hessian of the Lagrangian at the current multipliers, all from one
compiled function), convexifies the Hessian stage by stage and solves the QP in the step
with HPIPM, CasADi's structure-exploiting interior point QP solver (a Riccati recursion over
the stages: its cost grows linearly with the horizon). The full step is taken, the QP's
multipliers become the NLP's, and the car states are simulated again from the new inputs
(the QP closes the linearised gaps only), so every iterate is a plan the model drives; a QP
the linearisation made infeasible is retried without the hard track line (the soft margin's
penalty stays: the controller uses such an answer only if its plan keeps within the line after
all, see `MPCCController._violations`). With `max_iter: 1` this is the real-time iteration of Diehl
et al. (2005): one QP per control period from the shifted previous solution, at a cost that
hardly varies from period to period; with more iterations it stops once the step is below
`tol`.

The Hessian of the Lagrangian is block diagonal per stage (see `problem`) but indefinite
(the curvature of the dynamics, the centreline and the ellipse constraints under their
multipliers); HPIPM needs it positive definite, so every stage block's eigenvalues are
replaced by their magnitudes, at least `CURVATURE_FLOOR` (acados' MIRROR regularisation).

The solver is called like a CasADi nlpsol Function (x0, p, lbx, ubx, lbg, ubg, lam_x0,
lam_g0 -> x, g, lam_x, lam_g) and reports `stats()` with the keys the controller reads, so
the controller's warm start, acceptance test and fallback are the same for every back end; its
own key `qp_failed` says that a QP failed even without the hard line (at whatever iteration:
the controller then falls back). g is the constraints at the closed iterate, which the
controller checks like any back end's answer: the simulation may leave bounds that the
linearised step kept (the speed limit, the track line).
"""
import math
import time
from typing import Dict, Optional

import casadi as ca
import numpy as np

from .config import SolverConfig
from .problem import NS, MPCCProblem

CURVATURE_FLOOR = 1.0e-4   # smallest eigenvalue of a convexified stage Hessian block (scaled objective)
QP_INFINITY = 1.0e4        # what HPIPM gets for an infinite bound on a step (every variable has a box)
QP_ITERATIONS = 50         # HPIPM's own iteration cap per QP
COLD_START_ITERATIONS = 5  # SQP iterations of a solve without multipliers (first of a race, after a fallback)


def qp_structure(problem: MPCCProblem) -> Dict:
    """HPIPM's stage dimensions of the MPCC's QP.

    Stage k's variables are [x_k (NS), u_k and slacks]; the interface has no controls at the
    last stage, so the last stage's slacks become the controls of stage N and an empty stage
    N + 1 closes the horizon (no states, no constraints).
    """
    n = problem.horizon
    rows = (problem.constraint_table >= 0).sum(axis=1)
    non_gap = rows - np.where(np.arange(n + 1) < n, NS, 0)
    return {"N": n + 1, "nx": [NS] * (n + 1) + [0], "nu": [int(size) - NS for size in problem.stage_size] + [0],
            "ng": [int(count) for count in non_gap] + [0]}


def block_diagonal_sparsity(problem: MPCCProblem) -> ca.Sparsity:
    """Dense blocks per stage: the pattern of the convexified Hessian."""
    return ca.diagcat(*[ca.DM.ones(int(size), int(size)) for size in problem.stage_size]).sparsity()


class _StageBlocks:
    """Scatter the nonzeros of a block diagonal sparse matrix into padded dense stage blocks and back."""

    def __init__(self, problem: MPCCProblem, pattern: ca.Sparsity):
        rows, columns = (np.asarray(index) for index in pattern.get_triplet())
        stage = np.searchsorted(problem.stage_start, columns, side="right") - 1
        self.size = int(problem.stage_size.max())
        self.stages = problem.horizon + 1
        self.flat = (stage * self.size + rows - problem.stage_start[stage]) * self.size + (
            columns - problem.stage_start[stage])
        padding = np.zeros((self.stages, self.size, self.size))
        for k, size in enumerate(problem.stage_size):
            padding[k, size:, size:] = np.eye(self.size - size)
        self.padding = padding

    def dense(self, values: np.ndarray) -> np.ndarray:
        blocks = self.padding.copy()
        blocks.reshape(-1)[self.flat] = values
        return blocks

    def values(self, blocks: np.ndarray) -> np.ndarray:
        return blocks.reshape(-1)[self.flat]


def convexified(blocks: np.ndarray, floor: float = CURVATURE_FLOOR) -> np.ndarray:
    """Each symmetric block with its eigenvalues replaced by their magnitudes, at least `floor`.

    Mirroring keeps the size of the curvature of a concave direction; clipping it to the floor
    instead left such directions all but free, and one-iteration plans swung from period to
    period (cars off the track in realistic races).
    """
    eigenvalues, vectors = np.linalg.eigh(blocks)
    return (vectors * np.maximum(np.abs(eigenvalues), floor)[:, None, :]) @ vectors.transpose(0, 2, 1)


class _Buffered:
    """A CasADi Function evaluated on preallocated numpy arrays (its FunctionBuffer).

    `args[i]` and `results[i]` are the nonzeros of input and output i (column-major), written
    and read in place: converting numpy arrays to and from DMs on every call costs about as
    much as these small functions' own work (the QP's conversions alone ~0.3 ms per call).
    """

    def __init__(self, function: ca.Function):
        self.function = function  # the buffer does not keep the function alive
        self.args = [np.zeros(function.nnz_in(i)) for i in range(function.n_in())]
        self.results = [np.zeros(function.nnz_out(i)) for i in range(function.n_out())]
        self._buffer, self._evaluate = function.buffer()
        for i, array in enumerate(self.args):
            self._buffer.set_arg(i, memoryview(array))
        for i, array in enumerate(self.results):
            self._buffer.set_res(i, memoryview(array))

    def __call__(self) -> None:
        self._evaluate()

    def stats(self) -> Dict:
        return self._buffer.stats()


QP_INPUTS = ("h", "g", "a", "lba", "uba", "lbx", "ubx")
QP_OUTPUTS = ("x", "lam_a", "lam_x")


def qp_step_function(qp: ca.Function) -> ca.Function:
    """The conic as an MX Function (h, g, a, lba, uba, lbx, ubx) -> (x, lam_a, lam_x).

    What a buffer evaluates: CasADi's hpipm conic itself gives wrong answers from the second
    evaluation through a FunctionBuffer on (casadi 3.8.2), called inside an MX Function it gives
    the plain call's answers, bit for bit; its stats are the wrapper's. All three outputs are
    needed: the hpipm interface writes lam_a without checking that anyone asked for it.
    """
    inputs = [ca.MX.sym(name, qp.sparsity_in(name)) for name in QP_INPUTS]
    solution = qp(**dict(zip(QP_INPUTS, inputs)))
    return ca.Function("mpcc_qp_step", inputs, [solution[name] for name in QP_OUTPUTS], list(QP_INPUTS),
                       list(QP_OUTPUTS))


# positions of the qp_data function's inputs and outputs, and of the QP step's
_X, _P, _LAM_G = 0, 1, 2
_G, _JAC_G, _GRAD_F, _HESS_L = 0, 1, 2, 3
_QP_H, _QP_G, _QP_A, _QP_LBA, _QP_UBA, _QP_LBX, _QP_UBX = range(len(QP_INPUTS))
_QP_X, _QP_LAM_A, _QP_LAM_X = range(len(QP_OUTPUTS))


class SQPSolver:
    """SQP with HPIPM QPs on an `MPCCProblem`; see the module docstring.

    `qp_data(w, p, lam_g) -> (g, jac_g, grad_f, hess_l)`, `constraints(w, p) -> g` and
    `rollout(X_0, inputs) -> X_1..X_N` are the problem's functions (compiled or not).
    """

    def __init__(self, problem: MPCCProblem, config: SolverConfig, qp_data: ca.Function,
                 constraints: ca.Function, rollout: ca.Function):
        self.problem = problem
        self.max_iter = int(config.max_iter)
        self.max_wall_time = math.inf if config.max_wall_time is None else float(config.max_wall_time)
        self.tol = float(config.tol)
        self._hard_line = np.zeros(problem.n_variables, dtype=bool)
        self._hard_line[problem.index["track_slack"]] = True
        hessian = block_diagonal_sparsity(problem)
        self._hessian_blocks = _StageBlocks(problem, hessian)
        self._hessian_input = _StageBlocks(problem, qp_data.sparsity_out(_HESS_L))
        options = dict(qp_structure(problem), error_on_fail=False, inf=QP_INFINITY,
                       hpipm={"iter_max": QP_ITERATIONS, "mode": "speed"})
        qp = ca.conic("mpcc_qp", "hpipm", {"h": hessian, "a": qp_data.sparsity_out(_JAC_G)}, options)
        self._qp = _Buffered(qp_step_function(qp))
        self._data = _Buffered(qp_data)
        self._constraints = _Buffered(constraints)
        self._rollout = _Buffered(rollout)
        self._stats: Dict = {}

    def _closed(self, w: np.ndarray) -> np.ndarray:
        """`w` with the car states X_1..X_N simulated from X_0 under its inputs: the QP's step
        closes the linearised gaps only; the simulation closes the nonlinear ones, so every
        iterate is a plan the car model can drive (the other gap rows are linear: exact already)."""
        problem = self.problem
        states = problem.state_index
        self._rollout.args[0][:] = w[states[0]]
        self._rollout.args[1][:] = w[problem.input_index].ravel()  # the 2 x N input matrix, column-major
        self._rollout()
        w[states[1:]] = self._rollout.results[0].reshape(-1, states.shape[1])
        return w

    def stats(self) -> Dict:
        return self._stats

    def __call__(self, x0, p, lbx, ubx, lbg, ubg, lam_x0: Optional[np.ndarray] = None,
                 lam_g0: Optional[np.ndarray] = None) -> Dict[str, np.ndarray]:
        started = time.perf_counter()
        data, qp = self._data, self._qp
        w = np.array(x0, dtype=float).ravel()
        lam_g = np.zeros(self.problem.n_constraints) if lam_g0 is None else np.array(lam_g0, dtype=float).ravel()
        lam_x = np.zeros(w.size) if lam_x0 is None else np.array(lam_x0, dtype=float).ravel()
        lbx, ubx, lbg, ubg = (np.asarray(bound, dtype=float).ravel() for bound in (lbx, ubx, lbg, ubg))
        data.args[_P][:] = np.asarray(p, dtype=float).ravel()
        status, converged, iterations, step = "iteration cap", False, 0, np.inf
        relaxed, qp_failed = 0, False
        limit = self.max_iter if lam_g0 is not None else max(self.max_iter, COLD_START_ITERATIONS)
        while iterations < limit:
            data.args[_X][:] = w
            data.args[_LAM_G][:] = lam_g
            data()
            g = data.results[_G]
            blocks = self._hessian_input.dense(data.results[_HESS_L])
            qp.args[_QP_H][:] = self._hessian_blocks.values(convexified(blocks))
            qp.args[_QP_G][:] = data.results[_GRAD_F]
            qp.args[_QP_A][:] = data.results[_JAC_G]
            np.subtract(lbg, g, out=qp.args[_QP_LBA])
            np.subtract(ubg, g, out=qp.args[_QP_UBA])
            np.subtract(lbx, w, out=qp.args[_QP_LBX])
            np.subtract(ubx, w, out=qp.args[_QP_UBX])
            qp()
            iterations += 1
            qp_stats = qp.stats()
            if not qp_stats.get("success", False):
                # the linearisation can be infeasible where the NLP is not (a sliding car near the
                # hard track line): the same QP with the soft track margin only
                qp.args[_QP_UBX][self._hard_line] = np.inf
                qp()
                relaxed += 1
                qp_stats = qp.stats()
                if not qp_stats.get("success", False):
                    status = "QP failed (HPIPM status %s) at iteration %d of %d" % (
                        qp_stats.get("return_status"), iterations, limit)
                    qp_failed = True
                    break
            d = qp.results[_QP_X]
            w = self._closed(w + d)
            lam_g = qp.results[_QP_LAM_A].copy()
            lam_x = qp.results[_QP_LAM_X].copy()
            step = float(np.max(np.abs(d)))
            if step <= self.tol:
                status, converged = "converged", True
                break
            if time.perf_counter() - started > self.max_wall_time:
                status = "time cap"
                break
        self._constraints.args[0][:] = w
        self._constraints.args[1][:] = data.args[_P]
        self._constraints()
        g = self._constraints.results[0].copy()
        capped = status in ("iteration cap", "time cap")  # before the note on relaxation
        if relaxed:
            status += " (hard track line relaxed in %d QP)" % relaxed
        # a failed QP is never "capped", even at the last allowed iteration: the controller falls back
        self._stats = {"success": converged, "iter_count": iterations, "return_status": status,
                       "unified_return_status": "SOLVER_RET_LIMITED" if capped else
                       ("SOLVER_RET_SUCCESS" if converged else "SOLVER_RET_UNKNOWN"),
                       "last_step": step, "hard_line_relaxed": relaxed, "qp_failed": qp_failed}
        return {"x": w, "g": g, "lam_x": lam_x, "lam_g": lam_g}
