"""How each answer of the MPCC's back end is judged (`MPCCResult.outcome`): every path is forced
here and shown to be used, or not, as its outcome says; and the per-back-end limits."""
import copy
import dataclasses
import logging

import numpy as np
import pytest
import yaml

from kmdkl_racing.control import SOLVER_OUTCOMES, MPCCConfig, MPCCController, MPCCResult
from kmdkl_racing.control.config import BACKENDS
from kmdkl_racing.control.solver import solver_options
from kmdkl_racing.errors import InputError
from kmdkl_racing.paths import config_path

STRAIGHT_S = 5.6  # m, on the straight after the first hairpin
LOAD_INDEPENDENT_WALL_TIME = 1.0  # s: only the iteration caps bind, whatever the machine's load


def _ego(backend=None, **solver):
    config = MPCCConfig.from_yaml(config_path("mpcc_ego.yaml"))
    if backend is not None:
        config = config.with_backend(backend)
    solver = dict({"max_wall_time": LOAD_INDEPENDENT_WALL_TIME}, **solver)
    return dataclasses.replace(config, solver=dataclasses.replace(config.solver, **solver))


@pytest.fixture(scope="module")
def controllers(track, vehicle_params):
    return {"shipped": MPCCController(track, vehicle_params, _ego()),
            "converging": MPCCController(track, vehicle_params, _ego(max_iter=60, tol=1e-6)),
            "ipopt": MPCCController(track, vehicle_params, _ego("ipopt"))}


@pytest.fixture
def controller(controllers):
    def get(name):
        controllers[name].reset()
        return controllers[name]
    return get


def _state(track, s=STRAIGHT_S, e_lat=0.1, speed=1.4):
    x, y, psi = track.to_cartesian(s, e_lat, 0.0)
    return np.array([float(x), float(y), float(psi), speed, 0.0, 0.0])


def _warm(controller, track):
    """A first (cold) solve, so that the next one from its plan's next state is warm."""
    first = controller.solve(_state(track), stamp=0.0)
    assert first.ok, first.message
    return first.plan_states[1]


def _assert_fallback(controller, result, outcome):
    assert result.outcome == outcome and result.status == "fallback" and not result.ok, result.message
    assert result.command[0] <= controller.config.fallback.max_force
    assert abs(result.command[1]) <= controller.params.max_steering
    assert np.all(np.isfinite(result.plan_states))


# ---------------------------------------------------------------------- used answers
def test_a_capped_real_time_iterate_that_passes_the_checks_is_used(controller, track):
    shipped = controller("shipped")
    state = _warm(shipped, track)
    result = shipped.solve(state, stamp=shipped.config.dt)
    assert result.outcome == "capped" and result.ok and result.iterations == 2, result.message
    assert "capped, iterate used" in result.message


@pytest.mark.parametrize("name", ["converging", "ipopt"])
def test_a_converged_answer_is_used(controller, track, name):
    converging = controller(name)
    result = converging.solve(_state(track), stamp=0.0)
    assert result.outcome == "converged" and result.ok, result.message
    assert result.iterations <= converging.config.solver.max_iter


def _judged(controller, track, monkeypatch):
    """(w, g, lbx, ubx) of an accepted solve, as `_judge` saw them."""
    captured = {}
    judge = controller._judge

    def keep(stats, w, g, lbx, ubx):
        captured.update(w=w.copy(), g=g.copy(), lbx=lbx, ubx=ubx)
        return judge(stats, w, g, lbx, ubx)

    monkeypatch.setattr(controller, "_judge", keep)
    assert controller.solve(_state(track), stamp=0.0).ok
    return captured["w"], captured["g"], captured["lbx"], captured["ubx"]


def test_the_checks_pass_an_accepted_answer_and_name_what_a_changed_one_violates(controller, track, monkeypatch):
    shipped = controller("shipped")
    w, g, lbx, ubx = _judged(shipped, track, monkeypatch)
    problem = shipped.problem
    assert shipped._violations(w, g, lbx, ubx) == []
    faster, gapped, beyond = w.copy(), g.copy(), g.copy()
    speed = problem.index["v_lon"][4]
    faster[speed] = ubx[speed] + 0.1
    gapped[np.flatnonzero(problem.constraint_kind == "gap")[7]] += 0.01
    # stage 3's CG 0.02 m beyond the hard line: e_c - b = (its row) + sigma = the slack's bound + 0.02
    slack, row = problem.index["track_slack"][3], problem.constraint_table[3, problem.slots("track")][0]
    beyond[row] = ubx[slack] + 0.02 - w[slack]
    [(group, size)] = shipped._violations(faster, g, lbx, ubx)
    assert group == "speed limit" and size == pytest.approx(0.1)
    assert shipped._violations(w, gapped, lbx, ubx) == [("dynamics", pytest.approx(0.01))]
    assert shipped._violations(w, beyond, lbx, ubx) == [("hard track line", pytest.approx(0.02))]
    # worst relative to its tolerance first: 0.02 m is 4 track tolerances, 0.01 ten dynamics ones
    both = gapped.copy()
    both[row] = beyond[row]
    assert [group for group, _ in shipped._violations(w, both, lbx, ubx)] == ["dynamics", "hard track line"]


def test_a_slack_that_understates_its_soft_row_is_no_violation(controller, track, monkeypatch):
    """The plan 0.03 m further beyond the soft margin, or deeper in the other car's ellipse, than
    its slacks say: a larger slack within its bounds would satisfy the rows, so the plan is that of
    a feasible iterate (the slacks price it; the SQP's re-simulation moved the states)."""
    shipped = controller("shipped")
    w, g, lbx, ubx = _judged(shipped, track, monkeypatch)
    problem = shipped.problem
    understated = g.copy()
    slack, row = problem.index["track_slack"][3], problem.constraint_table[3, problem.slots("track")][0]
    understated[row] = 0.03  # e_c - b = sigma + 0.03, within the hard line while sigma + 0.03 <= its bound
    assert w[slack] + 0.03 < ubx[slack]
    understated[problem.constraint_table[5, problem.slots("obstacle")][1]] = 0.5  # 1 - q = xi + 0.5
    assert shipped._violations(w, understated, lbx, ubx) == []


# ---------------------------------------------------------------------- rejected answers
class _Altered:
    """A back end that answers as the real one, then puts one variable of its answer `by` above its
    upper bound and reports success: a converged answer that violates a bound."""

    def __init__(self, solver, index, by):
        self.solver, self.index, self.by = solver, index, by

    def __call__(self, **arguments):
        output = dict(self.solver(**arguments))
        w = np.array(output["x"], dtype=float).ravel()
        w[self.index] = np.asarray(arguments["ubx"])[self.index] + self.by
        output["x"] = w
        return output

    def stats(self):
        return dict(self.solver.stats(), success=True, return_status="converged (test)")


@pytest.mark.parametrize("variable, stage, by, group", [("steering", 2, 0.05, "steering bound"),
                                                       ("v_lon", 5, 0.1, "speed limit")])
def test_an_answer_beyond_its_bounds_is_rejected_with_the_group_named(controller, track, monkeypatch, variable, stage,
                                                                      by, group):
    shipped = controller("shipped")
    index = int(shipped.problem.index[variable][stage])
    monkeypatch.setattr(shipped, "_cold_solver", _Altered(shipped._cold_solver, index, by))
    result = shipped.solve(_state(track), stamp=0.0)
    _assert_fallback(shipped, result, "rejected")
    assert "%s violated by %.3g" % (group, by) in result.message, result.message
    assert "converged" in result.message


def test_a_plan_the_relaxed_qp_took_beyond_the_hard_line_is_rejected(controller, track, monkeypatch):
    """The car well beyond the soft margin with no slack allowed at any later stage (no ramp back):
    the QP is infeasible, the SQP's retry without the hard line answers, and its re-simulated plan
    is beyond the line that this solve was given."""
    shipped = controller("shipped")
    _tighten_upper_bounds(shipped, monkeypatch, shipped.problem.index["track_slack"][1:], 0.0)
    result = shipped.solve(_state(track, e_lat=0.8, speed=1.8), stamp=0.0)
    _assert_fallback(shipped, result, "rejected")
    assert "hard track line relaxed" in result.message and "hard track line violated by" in result.message, \
        result.message


def _tighten_upper_bounds(mpcc, monkeypatch, index, value) -> None:
    """Every solve of `mpcc` gets its own bounds with the upper bounds at `index` set to `value`."""
    bounds = mpcc._bounds

    def tightened(*args):
        lower, upper = bounds(*args)
        upper = upper.copy()
        upper[index] = value
        return lower, upper

    monkeypatch.setattr(mpcc, "_bounds", tightened)


# ---------------------------------------------------------------------- failed QPs
class _FailingQP:
    """The SQP's buffered QP step, reporting HPIPM failure from its call `first` on."""

    def __init__(self, qp, first):
        self.qp, self.first, self.calls = qp, first, 0
        self.args, self.results = qp.args, qp.results

    def __call__(self):
        self.calls += 1
        self.qp()

    def stats(self):
        return dict(self.qp.stats(), success=self.calls < self.first, return_status=3)


def test_a_qp_failing_at_the_last_allowed_iteration_is_not_used(controller, track, monkeypatch):
    """Iteration 1 of the warm solve succeeds; iteration 2, the last allowed, fails even without the
    hard track line. The iteration count reaches the cap, but a failed QP is no capped iterate."""
    shipped = controller("shipped")
    state = _warm(shipped, track)
    solver = shipped._warm_solver
    failing = _FailingQP(solver._qp, first=2)
    monkeypatch.setattr(solver, "_qp", failing)
    result = shipped.solve(state, stamp=shipped.config.dt)
    _assert_fallback(shipped, result, "qp_failed")
    assert failing.calls == 3 and result.iterations == shipped.config.solver.max_iter  # the retry included
    assert result.message.startswith("fallback: sqp QP failed (HPIPM status 3) at iteration 2 of 2"), result.message
    assert solver.stats()["qp_failed"]


def test_a_speed_bound_the_car_cannot_brake_to_makes_the_qp_fail_and_the_controller_fall_back(controller, track,
                                                                                             monkeypatch):
    """v_lon <= 0.2 m/s one step (0.1 s) after 1.4 m/s would take 12 m/s^2 of braking, the car has
    2.1: no step satisfies the linearised dynamics and the bound, with or without the hard line."""
    shipped = controller("shipped")
    _tighten_upper_bounds(shipped, monkeypatch, shipped.problem.index["v_lon"][1], 0.2)
    result = shipped.solve(_state(track, speed=1.4), stamp=0.0)
    _assert_fallback(shipped, result, "qp_failed")
    assert "QP failed" in result.message and "at iteration 1 of" in result.message, result.message


def test_an_ordinary_solve_reports_no_failed_qp(controller, track):
    shipped = controller("shipped")
    assert shipped.solve(_state(track), stamp=0.0).ok
    assert shipped._cold_solver.stats()["qp_failed"] is False


# ---------------------------------------------------------------------- other fallbacks
def test_forced_failure_and_coasting_are_fallbacks(track, vehicle_params, controller):
    failing = MPCCController(track, vehicle_params, _ego(force_failure=True))
    _assert_fallback(failing, failing.solve(_state(track), stamp=0.0), "fallback")
    coasting = controller("shipped").coast(0.0, "no state estimate yet")
    assert coasting.outcome == "fallback" and coasting.status == "fallback"
    assert np.array_equal(coasting.command, np.zeros(2))


def test_bad_input_is_a_fallback(controller):
    result = controller("shipped").solve(np.full(6, np.nan), stamp=0.0)
    assert result.outcome == "fallback" and result.status == "fallback"


def test_a_result_refuses_an_outcome_that_contradicts_its_status():
    assert SOLVER_OUTCOMES == ("converged", "capped", "qp_failed", "rejected", "fallback")
    arrays = dict(command=np.zeros(2), plan_states=np.zeros((2, 6)), plan_frenet=np.zeros((2, 4)),
                  plan_inputs=np.zeros((1, 2)), plan_progress=np.zeros(2), message="", solve_time=0.0,
                  iterations=0, stamp=0.0, dt=0.1)
    assert MPCCResult(status="ok", outcome="capped", **arrays).ok
    for status, outcome in (("ok", "rejected"), ("fallback", "converged"), ("ok", "failed")):
        with pytest.raises(ValueError):
            MPCCResult(status=status, outcome=outcome, **arrays)


# ---------------------------------------------------------------------- limits per back end
def test_each_backend_gets_its_own_limits():
    shipped = MPCCConfig.from_yaml(config_path("mpcc_ego.yaml"))
    assert (shipped.solver.backend, shipped.solver.max_iter, shipped.solver.max_wall_time) == ("sqp", 2, 0.040)
    ipopt = shipped.with_backend("ipopt")
    assert (ipopt.solver.backend, ipopt.solver.max_iter, ipopt.solver.max_wall_time) == ("ipopt", 40, 0.040)
    options = solver_options(ipopt.solver, None, warm=True)
    assert options["ipopt.max_iter"] == 40 and options["ipopt.max_wall_time"] == 0.040
    fatrop = shipped.with_backend("fatrop")
    assert fatrop.solver.max_iter == 40 and fatrop.solver.max_wall_time is None
    assert ipopt.with_backend("sqp") == shipped
    keys = {repr(shipped.with_backend(name).structure_key()) for name in BACKENDS}
    assert len(keys) == len(BACKENDS)  # the compiled-solver cache tells back ends apart


def test_an_unknown_backend_is_an_input_error_listing_the_choices():
    with pytest.raises(InputError, match=r"unknown solver backend 'snopt'; choose one of \('ipopt', 'fatrop', 'sqp'\)"):
        MPCCConfig.from_yaml(config_path("mpcc_ego.yaml")).with_backend("snopt")


def _raw():
    with open(config_path("mpcc_ego.yaml")) as handle:
        return yaml.safe_load(handle)


@pytest.mark.parametrize("edit, message", [
    (lambda s: s["limits"].pop("ipopt"), "limits: missing key(s) ['ipopt']"),
    (lambda s: s["limits"]["ipopt"].update(max_iter=0), "solver.limits.ipopt.max_iter must be at least 1"),
    (lambda s: s["limits"]["sqp"].update(max_wall_time=None), "solver.limits.sqp.max_wall_time must be positive"),
    (lambda s: s["limits"]["fatrop"].update(max_wall_time=0.04), "limits.fatrop.max_wall_time must be null"),
    (lambda s: s.update(max_iter=3), "['max_iter'] belong in limits.<backend>"),
    (lambda s: s["limits"].update(sqp=None), "solver.limits.sqp is null: no limits for the selected backend"),
    (lambda s: s["acceptance"].update(track=0.0), "solver.acceptance.track must be positive"),
    (lambda s: s.pop("acceptance"), "solver: missing key(s) ['acceptance']"),
])
def test_bad_limits_name_the_key(edit, message):
    data = copy.deepcopy(_raw())
    edit(data["solver"])
    with pytest.raises(InputError) as error:
        MPCCConfig.from_dict(data, source="test.yaml")
    assert message in str(error.value) and "test.yaml" in str(error.value)


def test_a_file_of_the_earlier_layout_loads_with_its_limits_for_its_backend_only(caplog):
    data = copy.deepcopy(_raw())
    solver = data["solver"]
    solver.pop("limits")
    solver.pop("acceptance")
    solver.update(max_iter=3, max_wall_time=0.05)
    with caplog.at_level(logging.WARNING):
        config = MPCCConfig.from_dict(data, source="old.yaml")
    assert "earlier layout" in caplog.text
    assert (config.solver.max_iter, config.solver.max_wall_time) == (3, 0.05)
    assert config.solver.acceptance.speed_limit == config.solver.constraint_tolerance
    with pytest.raises(InputError, match="no limits for ipopt"):
        config.with_backend("ipopt")
