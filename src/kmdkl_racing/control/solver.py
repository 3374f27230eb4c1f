"""Build the CasADi NLP solver of an `MPCCProblem`: generated C code, compiled once, cached.

Two solver instances are made from the same compiled library: a *warm* one that starts
from the given primal and dual guess (Ipopt's warm_start_init_point, pushed
`warm_start_push` off the bounds) and a *cold* one with Ipopt's default start, for the
first call after a reset or a failure, when no dual guess exists.

Ipopt runs with MUMPS (the only linear solver CasADi's wheel ships), the adaptive barrier
strategy and no NLP scaling: the objective is scaled by `objective_scale` in the weights
instead, which also holds for fatrop.
"""
import hashlib
import os
import platform
import sys
from pathlib import Path
from typing import Dict, Tuple

import casadi as ca

from .. import track as track_module
from .. import vehicle as vehicle_module
from ..versions import DependencyError
from . import problem as problem_module
from .cache import load_compiled
from .config import WEIGHT_NAMES, SolverConfig
from .problem import MPCCProblem
from .sqp import SQPSolver

LIBRARY_NAME = "mpcc_nlp"
SQP_FUNCTIONS = ("mpcc_qp_data", "mpcc_constraints", "mpcc_rollout")  # what the sqp back end loads from the library
# The functions an nlpsol loads from a compiled library (what generate_dependencies emits).
NLP_FUNCTIONS = ("nlp_f", "nlp_g", "nlp_grad", "nlp_grad_f", "nlp_jac_g", "nlp_hess_l")


def _ipopt_options(config: SolverConfig, warm: bool) -> Dict:
    options = {
        "print_time": False,
        "error_on_fail": False,
        "calc_lam_p": False,  # parameter sensitivities: an extra evaluation nobody reads
        "ipopt.print_level": 0,
        "ipopt.sb": "yes",
        "ipopt.linear_solver": "mumps",
        # the KKT matrices are small and well scaled: MUMPS' own scaling and pivot ordering
        # searches cost more than they save
        "ipopt.mumps_permuting_scaling": 0,
        "ipopt.mumps_scaling": 0,
        "ipopt.mumps_pivot_order": 0,
        "ipopt.max_soc": 0,
        "ipopt.max_iter": int(config.max_iter),
        "ipopt.tol": float(config.tol),
        "ipopt.acceptable_tol": float(config.acceptable_tol),
        "ipopt.acceptable_iter": int(config.acceptable_iter),
        "ipopt.constr_viol_tol": float(config.constraint_tolerance),
        "ipopt.acceptable_constr_viol_tol": float(config.constraint_tolerance),
        "ipopt.mu_strategy": "adaptive",
        "ipopt.nlp_scaling_method": "none",
    }
    if config.max_wall_time is not None:  # None: no cap (Ipopt's own default, 1e20 s)
        options["ipopt.max_wall_time"] = float(config.max_wall_time)
    if warm:
        push = float(config.warm_start_push)
        options.update({
            "ipopt.warm_start_init_point": "yes",
            "ipopt.warm_start_bound_push": push,
            "ipopt.warm_start_slack_bound_push": push,
            "ipopt.warm_start_mult_bound_push": push,
        })
        if config.warm_start_mu is not None:
            options["ipopt.mu_init"] = float(config.warm_start_mu)
    return options


def _fatrop_options(config: SolverConfig, problem: MPCCProblem, warm: bool) -> Dict:
    """fatrop (1.1) through CasADi takes no time cap and no dual warm start: the warm
    instance differs only by starting closer to the bounds of the given primal guess."""
    fatrop = {"print_level": 0, "max_iter": int(config.max_iter), "tol": float(config.tol),
              "acceptable_iter": int(config.acceptable_iter),
              "constr_viol_tol": float(config.constraint_tolerance)}
    if warm:
        fatrop["bound_push"] = float(config.warm_start_push)
    return {"print_time": False, "error_on_fail": False, "structure_detection": "auto",
            "equality": problem.equality.tolist(), "fatrop": fatrop}


def solver_options(config: SolverConfig, problem: MPCCProblem, warm: bool) -> Dict:
    if config.backend == "fatrop":
        return _fatrop_options(config, problem, warm)
    return _ipopt_options(config, warm)


def structure_description(problem: MPCCProblem, config: SolverConfig) -> Dict:
    """Everything the generated code depends on (the sources of the formulation, the vehicle
    model and the track geometry, the order of the weight parameters): hashed into the cache
    directory name."""
    return {
        "sources_sha256": {module.__name__: hashlib.sha256(Path(module.__file__).read_bytes()).hexdigest()
                           for module in (problem_module, vehicle_module, track_module)},
        "weights": list(WEIGHT_NAMES),
        "casadi": ca.__version__,
        "python": "%d.%d" % sys.version_info[:2],
        "machine": platform.machine(),
        "backend": config.backend,
        "compiler": config.compiler,
        "compiler_flags": list(config.compiler_flags),
        "horizon": problem.horizon,
        "dt": problem.dt,
        "substeps": problem.model.substeps,
        "disks": problem.disks,
        "obstacle_slots": problem.obstacle_slots,
        "vehicle": problem.params.to_dict(),
        "track": {"width": problem.track.width,
                  "segments": [[seg.length, seg.curvature, seg.x0, seg.y0, seg.heading0]
                               for seg in problem.track.segments]},
    }


def build_solvers(problem: MPCCProblem, config: SolverConfig) -> Tuple[ca.Function, ca.Function]:
    """(warm, cold) solver Functions; compiled from generated C when `config.compile`.

    The NLP's derivatives are the problem's stage-assembled functions: given to Ipopt as
    options when interpreted, and written under the names the solver loads into the
    compiled library. (Interpreted fatrop takes no such options and differentiates the
    NLP itself: slower, same answers.)
    """
    backend = config.backend
    if backend == "sqp":
        return _build_sqp(problem, config)
    if not ca.has_nlpsol(backend):
        raise DependencyError("casadi %s has no %r NLP solver plugin (solver.backend of the MPCC config): "
                              "use backend: ipopt, or a casadi build that ships %s" % (ca.__version__, backend, backend))
    derivatives = problem.derivative_functions(backend)
    if not config.compile:
        extra = {}
        if backend == "ipopt":
            extra = {"jac_g": derivatives["nlp_jac_g"], "grad_f": derivatives["nlp_grad_f"],
                     "hess_lag": derivatives["nlp_hess_l"]}
        return tuple(ca.nlpsol(name, backend, problem.nlp, dict(solver_options(config, problem, warm), **extra))
                     for name, warm in (("mpcc_warm", True), ("mpcc_cold", False)))

    def write_source(directory: Path) -> None:
        generator = ca.nlpsol(LIBRARY_NAME, backend, problem.nlp, solver_options(config, problem, False))
        code = ca.CodeGenerator("%s.c" % LIBRARY_NAME, {"with_header": False})
        for name in NLP_FUNCTIONS:
            code.add(derivatives[name] if name in derivatives else generator.get_function(name))
        code.add(generator.oracle())
        code.generate(str(directory) + os.sep)

    def load(library: Path) -> Tuple[ca.Function, ca.Function]:
        return tuple(ca.nlpsol(name, backend, str(library), solver_options(config, problem, warm))
                     for name, warm in (("mpcc_warm", True), ("mpcc_cold", False)))

    # verified against the hash recorded at build time, rebuilt when it does not match or load
    return load_compiled(LIBRARY_NAME, structure_description(problem, config), write_source,
                         config.compiler, config.compiler_flags, load)


def _build_sqp(problem: MPCCProblem, config: SolverConfig) -> Tuple[SQPSolver, SQPSolver]:
    """(warm, cold) SQP solvers over HPIPM (see `sqp`): one instance serves as both, since a call
    without multipliers is what makes a solve cold and a call keeps no state but its stats. The
    QP data and the constraints come from the compiled library when `config.compile`."""
    if not ca.has_conic("hpipm"):
        raise DependencyError("casadi %s has no hpipm QP plugin (solver.backend: sqp of the MPCC config): use "
                              "backend: ipopt, or a casadi build that ships hpipm" % ca.__version__)
    functions = {"mpcc_qp_data": problem.derivative_functions("sqp")["mpcc_qp_data"],
                 "mpcc_constraints": problem.constraints, "mpcc_rollout": problem.rollout}

    def solvers(*loaded: ca.Function) -> Tuple[SQPSolver, SQPSolver]:
        solver = SQPSolver(problem, config, *loaded)
        return solver, solver

    if not config.compile:
        return solvers(*(functions[name] for name in SQP_FUNCTIONS))

    def write_source(directory: Path) -> None:
        code = ca.CodeGenerator("%s.c" % LIBRARY_NAME, {"with_header": False})
        for name in SQP_FUNCTIONS:
            code.add(functions[name])
        code.generate(str(directory) + os.sep)

    def load(library: Path) -> Tuple[SQPSolver, SQPSolver]:
        return solvers(*(ca.external(name, str(library)) for name in SQP_FUNCTIONS))

    return load_compiled(LIBRARY_NAME, structure_description(problem, config), write_source,
                         config.compiler, config.compiler_flags, load)
