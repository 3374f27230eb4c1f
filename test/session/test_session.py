"""The steppable race session: reset/step, the cars' own loops in the result, and no read of the truth
from inside a car's software."""
import numpy as np
import pytest

from kmdkl_racing.apps.race import Racer
from kmdkl_racing.control import SOLVER_OUTCOMES
from kmdkl_racing.errors import InputError, TruthLeak
from kmdkl_racing.release import VERSION
from kmdkl_racing.session import control_loop
from kmdkl_racing.session.config import RaceConfig
from kmdkl_racing.session.control_loop import MODES
from kmdkl_racing.session.result import SCHEMA_VERSION


@pytest.fixture(scope="module")
def racer():
    return Racer()


def short(profile="ideal", **choices):
    return RaceConfig.from_yaml(profile=profile, laps=1, max_duration=choices.pop("max_duration", 2.0), **choices)


@pytest.mark.parametrize("profile", ["ideal", "realistic"])
def test_every_control_period_of_each_car_is_counted_in_one_mode_and_every_solve_in_one_outcome(racer, profile):
    outcome = racer.run(short(profile, seed=3))
    result, log = outcome.result, outcome.log
    assert result.schema_version == SCHEMA_VERSION and result.package_version == VERSION
    periods = len(log["t"])
    for car in ("ev", "ov"):
        modes, solver = result.supervisor[car], result.solver[car]
        assert sum(modes[mode] for mode in MODES) == periods
        assert sum(solver[outcome] for outcome in SOLVER_OUTCOMES) == solver["solves"]
        assert solver["backend"] == "sqp"
        assert solver["solves"] == int(np.sum(np.isfinite(log["%s_solve_time" % car])))
        assert [np.sum(log["%s_mode" % car] == mode) for mode in MODES] == [modes[mode] for mode in MODES]
    if profile == "realistic":  # no estimate in the first periods: the car's loop holds it, as on the car
        assert result.supervisor["ev"]["safe_stop"] >= 1 and log["ev_mode"][0] == "safe_stop"


def test_stepping_a_session_is_the_race_the_racer_runs(racer):
    config = short("realistic", seed=4, max_duration=1.5)
    whole = racer.run(config)
    session = racer.session(config)
    session.reset(seed=4)
    steps = 0
    while session.step():
        steps += 1
    stepped = session.outcome()
    assert steps == len(stepped.log["t"]) and not session.step()
    for key in ("ev_state", "ov_state", "ev_command", "pred_xy_mean"):
        np.testing.assert_array_equal(stepped.log[key], whole.log[key])
    assert stepped.result.supervisor == whole.result.supervisor


def test_a_read_of_the_true_state_from_inside_a_cars_loop_fails_the_race(racer, monkeypatch):
    session = racer.session(short(seed=5, max_duration=0.5))
    session.reset()
    tick = control_loop.CarControlLoop.tick

    def peeking(loop, now, own, sent_at):
        session.world.state("ov")  # what a leak would look like
        return tick(loop, now, own, sent_at)

    monkeypatch.setattr(control_loop.CarControlLoop, "tick", peeking)
    with pytest.raises(TruthLeak, match="a car's control loop read the true state"):
        session.step()


def test_the_truth_stays_readable_outside_the_cars_software(racer):
    session = racer.session(short(seed=5, max_duration=0.3))
    session.reset()
    session.step()
    assert np.all(np.isfinite(session.world.state("ev"))) and session.world.laps("ov") == 0


def test_a_race_on_the_ipopt_back_end_says_so_and_an_unknown_back_end_is_refused(racer):
    result = racer.run(short(seed=6, max_duration=0.5, backend="ipopt")).result
    assert result.solver["ev"]["backend"] == result.solver["ov"]["backend"] == "ipopt"
    assert result.solver["ev"]["converged"] + result.solver["ev"]["capped"] >= 1
    with pytest.raises(InputError, match="unknown MPCC back end 'nonsense'; choose one of"):
        short(backend="nonsense")
