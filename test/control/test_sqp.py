"""The SQP back end over HPIPM: its QP structure, the convexification, convergence to Ipopt's
optimum when iterated, the real-time iteration's plans, and the relaxed retry of an infeasible QP."""
import dataclasses

import numpy as np
import pytest

from kmdkl_racing.control import MPCCConfig, MPCCController
from kmdkl_racing.control.sqp import CURVATURE_FLOOR, convexified, qp_structure
from kmdkl_racing.paths import config_path

STRAIGHT_S = 5.6  # m, on the straight after the first hairpin


def _config(backend="sqp", **solver):
    config = MPCCConfig.from_yaml(config_path("mpcc_ego.yaml")).with_backend(backend)
    solver = dict({"max_wall_time": 60.0}, **solver)  # no binding time cap: answers independent of the load
    return dataclasses.replace(config, solver=dataclasses.replace(config.solver, **solver))


@pytest.fixture(scope="module")
def controllers(track, vehicle_params):
    return {"rti": MPCCController(track, vehicle_params, _config(backend="sqp", max_iter=1)),
            "sqp": MPCCController(track, vehicle_params, _config(backend="sqp", max_iter=60, tol=1e-6)),
            "ipopt": MPCCController(track, vehicle_params, _config(backend="ipopt", max_iter=200, tol=1e-8,
                                                                     acceptable_iter=0))}


def _state(track, s, e_lat, speed):
    x, y, psi = track.to_cartesian(s, e_lat, 0.0)
    return np.array([float(x), float(y), float(psi), speed, 0.0, 0.0])


def test_the_qp_structure_covers_every_variable_and_constraint(controllers):
    problem = controllers["rti"].problem
    structure = qp_structure(problem)
    assert structure["N"] == problem.horizon + 1
    assert len(structure["nx"]) == len(structure["nu"]) == len(structure["ng"]) == structure["N"] + 1
    assert sum(structure["nx"]) + sum(structure["nu"]) == problem.n_variables
    assert sum(structure["nx"][1:]) + sum(structure["ng"]) == problem.n_constraints
    assert structure["nu"][-2] == 2 and structure["nx"][-1] == 0  # the last stage's slacks as its controls


def test_convexified_blocks_are_positive_definite_and_keep_the_curvature_size():
    rng = np.random.default_rng(0)
    vectors = np.linalg.qr(rng.normal(size=(2, 5, 5)))[0]
    eigenvalues = np.array([[3.0, 1.0, 0.5, 0.2, 0.1], [2.0, -1.5, 0.0, 0.3, -1e-9]])
    blocks = np.einsum("kij,kj,klj->kil", vectors, eigenvalues, vectors)
    result = convexified(blocks)
    np.testing.assert_allclose(result[0], blocks[0], atol=1e-12)  # positive definite: unchanged
    np.testing.assert_allclose(np.sort(np.linalg.eigvalsh(result[1])),
                               np.sort([2.0, 1.5, CURVATURE_FLOOR, 0.3, CURVATURE_FLOOR]), atol=1e-12)


def test_iterated_sqp_reaches_the_ipopt_optimum(controllers, track):
    """Same NLP, two algorithms: iterated to convergence they give the same plan."""
    state = _state(track, STRAIGHT_S, 0.2, 1.4)
    results = {}
    for name in ("sqp", "ipopt"):
        controllers[name].reset()
        results[name] = controllers[name].solve(state, stamp=0.0)
        assert results[name].ok, results[name].message
    assert "converged" in results["sqp"].message, results["sqp"].message
    np.testing.assert_allclose(results["sqp"].plan_states, results["ipopt"].plan_states, atol=2e-3)
    np.testing.assert_allclose(results["sqp"].command, results["ipopt"].command, atol=2e-2)


def test_real_time_iterations_follow_the_optimum_in_closed_loop(controllers, track, vehicle_params):
    """One QP per period from the shifted previous solution: after the start, every command is
    close to the converged one at the same state."""
    from kmdkl_racing.vehicle import VehicleModel

    model = VehicleModel(vehicle_params, dt=0.05, substeps=2)
    rti, ipopt = controllers["rti"], controllers["ipopt"]
    rti.reset()
    ipopt.reset()
    state = _state(track, STRAIGHT_S, 0.0, 1.2)
    differences = []
    for tick in range(60):
        stamp = 0.05 * tick
        fast, converged = rti.solve(state, stamp=stamp), ipopt.solve(state, stamp=stamp)
        assert fast.ok and converged.ok, (fast.message, converged.message)
        assert fast.iterations == (5 if tick == 0 else 1)
        differences.append(np.abs(fast.command - converged.command))
        state = model.step(state, fast.command)
    differences = np.array(differences[10:])
    assert np.median(differences[:, 0]) < 0.1 and np.median(differences[:, 1]) < 0.01, np.median(differences, axis=0)
    assert np.max(differences[:, 1]) < 0.1, np.max(differences, axis=0)


def test_plans_of_the_real_time_iteration_are_simulated_from_their_inputs(controllers, track):
    rti = controllers["rti"]
    rti.reset()
    first = rti.solve(_state(track, STRAIGHT_S, 0.1, 1.4), stamp=0.0)
    second = rti.solve(first.plan_states[1], stamp=0.1)
    assert second.ok and second.iterations == 1
    model = rti.problem.model
    simulated = [second.plan_states[0]]
    for control in second.plan_inputs:
        simulated.append(model.step(simulated[-1], control))
    np.testing.assert_allclose(second.plan_states, np.array(simulated), atol=1e-9)


def test_an_infeasible_qp_is_retried_with_the_soft_track_margin_only(controllers, track):
    """A car well beyond the margin whose every later stage is held to it (no slack at all):
    the linearisation cannot get there in one step, so the QP is infeasible; the retry drops the
    hard line, keeps the soft margin's penalty and answers."""
    rti = controllers["rti"]
    rti.reset()
    state = _state(track, STRAIGHT_S, 0.8, 1.8)
    guess, s0, e_lat0 = rti._initial_guess(state, 0.0)
    parameters = rti._parameters(state, s0, guess.w, None, 0.0)
    rti._initial_slacks(guess.w, parameters)
    lbx, ubx = rti._bounds(state, None, e_lat0)
    ubx = ubx.copy()
    ubx[rti.problem.index["track_slack"][1:]] = 0.0
    solver = rti._cold_solver
    output = solver(x0=guess.w, p=parameters, lbx=lbx, ubx=ubx, lbg=rti.problem.lbg, ubg=rti.problem.ubg)
    stats = solver.stats()
    assert stats["hard_line_relaxed"] >= 1, stats
    assert "hard track line relaxed" in stats["return_status"]
    assert np.all(np.isfinite(output["x"]))
    assert rti.problem.dynamics_residual(output["g"]) < 1e-9


class _Recording:
    """A buffered function that keeps a copy of every call's inputs and outputs."""

    def __init__(self, buffered):
        self.buffered, self.args, self.results, self.calls = buffered, buffered.args, buffered.results, []

    def __call__(self):
        self.buffered()
        self.calls.append(([array.copy() for array in self.args], [array.copy() for array in self.results]))

    def stats(self):
        return self.buffered.stats()


def test_the_buffered_qp_step_gives_the_plain_calls_answers_call_after_call(controllers, track):
    """The QP is evaluated on preallocated arrays (an MX wrapper of the conic through a
    FunctionBuffer): every call must answer as a plain call on the same data does (a buffer of
    the hpipm conic itself kept answering with its first solution)."""
    import casadi as ca

    from kmdkl_racing.control.sqp import QP_INPUTS, QP_OUTPUTS

    controller = controllers["rti"]
    controller.reset()
    solver = controller._warm_solver
    recording = _Recording(solver._qp)
    solver._qp = recording
    try:
        state = _state(track, STRAIGHT_S, 0.1, 1.3)
        for tick in range(4):
            assert controller.solve(state, stamp=0.05 * tick).ok
    finally:
        solver._qp = recording.buffered
    assert len(recording.calls) >= 5  # a cold solve's 5 QPs and one per warm solve
    function = recording.buffered.function
    for inputs, outputs in recording.calls:
        plain = function(**{name: ca.DM(function.sparsity_in(name), values.tolist())
                            for name, values in zip(QP_INPUTS, inputs)})
        for name, buffered in zip(QP_OUTPUTS, outputs):
            np.testing.assert_array_equal(np.asarray(ca.DM(plain[name]).nonzeros()), buffered)
    assert len({outputs[0].tobytes() for _, outputs in recording.calls}) == len(recording.calls)  # new answers
