"""Fuzzing the predictor's history and its guard (ROS-free: what predictor_node's timer runs each period).

Any stream of own and opponent states the state exchange lets through (finite, but of any size, at any
stamps: repeated, backwards, jumping) and any plans (re-timed with align_plan) goes into the
HistoryBuffer; the GuardedPredictor then predicts from whatever history it holds, stale or not, with
the configured predictor or CAV in its place. The buffer keeps its promises (at most `length` rows,
newest stamp last, a stalled stamp not appended) and the guard always answers with a finite
distribution of the predictor's horizon: that is what goes to the MPCC."""
import hashlib
import json
import math
import tempfile
from pathlib import Path

import numpy as np
import pytest
from hypothesis import example, given
from hypothesis import strategies as st

from fuzzing import EXTREMES, Times, examples, mutated, physical
from kmdkl_racing.measurements import MAX_MAGNITUDE
from kmdkl_racing.paths import default_track_path
from kmdkl_racing.prediction.base import InteractionHistory
from kmdkl_racing.prediction.online import HistoryBuffer, load_guarded
from kmdkl_racing.track import Track
from kmdkl_racing.trajectory import align_plan

TRACK = Track.from_yaml(default_track_path())
#: the extremes a state may hold and still pass car_state_from_msg (vehicle_state.CarState.is_finite: within
#: MAX_MAGNITUDE), what a buggy or hostile publisher gets through; a plan's numbers may be any finite ones
finite_extremes = st.sampled_from([v for v in EXTREMES if math.isfinite(v)])
state_extremes = st.sampled_from([v for v in EXTREMES if math.isfinite(v) and abs(v) <= MAX_MAGNITUDE])
number = st.one_of(physical(), physical(), physical(), state_extremes)
progress = st.one_of(st.integers(0, 1000).map(Times(TRACK.length / 1000.0)), number)
stamp_step = st.one_of(st.integers(0, 20).map(Times(0.01)), st.integers(0, 20).map(Times(0.01)), physical(2.0),
                       finite_extremes)
frenet = st.tuples(progress, number, number, number)
cartesian = st.tuples(number, number, number, number, number, number)
plan_frenet = st.tuples(st.one_of(progress, finite_extremes), st.one_of(number, finite_extremes), number, number)


@st.composite
def streams(draw):
    """(stamp, ev_frenet, ov_frenet, ov_state) appended once per period, as predictor_node does."""
    rows, stamp = [], 100.0
    for _ in range(draw(st.integers(1, 14))):
        stamp += draw(stamp_step)
        rows.append((stamp, draw(frenet), draw(frenet), draw(cartesian)))
    return rows


plans = st.one_of(st.none(), st.tuples(physical(1.0), st.sampled_from([0.05, 0.1, 0.2]),
                                       st.lists(plan_frenet, min_size=1, max_size=13)))


@examples(40)
@given(rows=streams(), length=st.integers(1, 12))
def test_the_history_buffer_keeps_the_newest_rows_in_order(rows, length):
    buffer = HistoryBuffer(length)
    newest, repeats, restarts = None, 0, 0
    for stamp, ev, ov, state in rows:
        restart = newest is not None and stamp < newest - buffer.restart_after
        appended = buffer.append(stamp, ev, ov, state)
        assert appended == (newest is None or stamp > newest or restart)
        repeats += not appended
        restarts += restart
        if appended:
            newest = stamp
        assert buffer.stamp == newest and 1 <= len(buffer) <= length
        history = buffer.history()
        assert history.ov_frenet.shape == history.ev_frenet.shape == (len(buffer), 4)
        assert np.array_equal(history.ov_frenet[-1], np.asarray(ov, dtype=float)) or not appended
    assert (buffer.repeats, buffer.restarts) == (repeats, restarts)


@pytest.fixture(scope="module", params=["cav", "nmpc", "kmdkl", "dnn"])
def guard(request):
    """The guard predictor_node builds, with the shipped models (a learned one and the DNN)."""
    guard = load_guarded(request.param, TRACK)
    assert guard.load_error is None, guard.load_error
    return guard


def check_prediction(prediction, predictor):
    assert prediction.horizon == predictor.horizon
    for name in ("frenet_mean", "xy_mean", "psi", "xy_cov", "frenet_cov"):
        assert np.all(np.isfinite(getattr(prediction, name))), "%s of %s is not finite" % (name, prediction.predictor)
    assert np.all(prediction.xy_cov[:, 0, 0] >= 0.0) and np.all(prediction.xy_cov[:, 1, 1] >= 0.0)
    assert np.all((prediction.frenet_mean[:, 0] >= 0.0) & (prediction.frenet_mean[:, 0] < TRACK.length))


@examples(25, slow=True)
@given(rows=streams(), ev_plan=plans, ov_plan=plans, stale=st.one_of(st.none(), st.just("opponent state 0.5 s old")))
@example(rows=[(100.0, (0.0, 0.0, 0.0, 1.0), (1.0, 0.0, 0.0, 1e6), (0.0, 0.0, 0.0, 1e6, 0.0, -1e6))],
         ev_plan=None, ov_plan=None, stale=None)  # the largest state car_state_from_msg lets through
def test_the_guard_always_answers_with_a_finite_prediction(guard, rows, ev_plan, ov_plan, stale):
    predictor = guard.predictor
    buffer = HistoryBuffer(max(predictor.history_length, 1))
    for stamp, ev, ov, state in rows:
        buffer.append(stamp, ev, ov, state)
        guard.observe(stamp, state[:2])

    def retimed(plan):  # predictor_node's _plan_frenet
        if plan is None:
            return None
        offset, dt, points = plan
        plan_stamp = buffer.stamp + offset
        return align_plan(TRACK, plan_stamp + dt, dt, np.array(points, dtype=float), buffer.stamp,
                          predictor.horizon, predictor.dt)

    history = buffer.history(retimed(ev_plan), retimed(ov_plan))
    prediction, reason = guard.predict(history, stale=stale)
    assert reason is None or (isinstance(reason, str) and reason)
    assert (reason is None) == (prediction.predictor == predictor.name) or "->cav" in prediction.predictor
    check_prediction(prediction, predictor)
    assert guard.calibration_status() is None or isinstance(guard.calibration_status(), dict)


@pytest.fixture(scope="module")
def cav():
    return load_guarded("cav", TRACK)


@examples(60, slow=True)
@given(ov_state=cartesian, ov=frenet, ev=frenet, stamp=st.one_of(physical(1000.0), finite_extremes))
def test_cav_from_any_finite_state_is_finite(cav, ov_state, ov, ev, stamp):
    guard = cav
    history = InteractionHistory(stamp, np.array([ev], dtype=float), np.array([ov], dtype=float),
                                 np.array(ov_state, dtype=float))
    prediction, _ = guard.predict(history)
    check_prediction(prediction, guard.predictor)


# ---------------------------------------------------------------------- model directories
MODELS = Path(__file__).resolve().parents[2] / "config" / "models"
SCRATCH = Path(tempfile.mkdtemp(prefix="kmdkl_fuzz_models_"))


@st.composite
def damaged_models(draw):
    """A shipped model directory's files with model.json mutated, model.pt damaged (its hash updated in
    model.json, so that torch reads it), or both."""
    kind = draw(st.sampled_from(["dnn", "kmdkl"]))
    metadata = json.loads((MODELS / kind / "model.json").read_text())
    weights = (MODELS / kind / "model.pt").read_bytes()
    damage = draw(st.sampled_from(["model.json", "model.pt", "both"]))
    if damage != "model.pt":
        metadata = draw(mutated(metadata))
    if damage != "model.json":
        data = bytearray(weights)
        for _ in range(draw(st.integers(1, 4))):
            at = draw(st.integers(0, len(data) - 1))
            data[at:at + 8] = draw(st.binary(min_size=1, max_size=8))
        del data[draw(st.integers(len(data) // 2, len(data))):]
        weights = bytes(data)
        if isinstance(metadata, dict):
            metadata["weights_sha256"] = hashlib.sha256(weights).hexdigest()
    return kind, metadata, weights


@examples(20, slow=True)
@given(model=damaged_models())
def test_a_damaged_model_loads_as_cav_saying_why(model):
    """load_guarded, as predictor_node starts (and switches) with a model directory: a model that does not
    load gives CAV labelled with the reason, never an exception; either way the predictions are finite."""
    kind, metadata, weights = model
    directory = Path(tempfile.mkdtemp(dir=SCRATCH))
    (directory / "model.json").write_text(json.dumps(metadata))
    (directory / "model.pt").write_bytes(weights)
    guard = load_guarded(kind, TRACK, {"model_dir": str(directory)})
    assert guard.load_error is None or (isinstance(guard.load_error, str) and guard.load_error)
    frenet = np.tile([1.0, 0.0, 0.0, 2.0], (12, 1))
    history = InteractionHistory(1.0, frenet, frenet + [1.0, 0, 0, 0], np.array([0.0, 0.0, 0.0, 2.0, 0.0, 0.0]))
    prediction, reason = guard.predict(history)
    check_prediction(prediction, guard.predictor)
    if guard.load_error is not None:
        assert prediction.predictor.startswith("%s->cav (model failed to load: " % kind) and reason


# ---------------------------------------------------------------------- what fuzzing found (fixed)
def test_a_state_of_impossible_size_is_refused_before_it_reaches_the_predictor():
    """An opponent state with a finite but huge speed (1e300) or position passed every check, and the
    guard's CAV stand-in from it was NaN (published as the prediction); such a state is no car's:
    CarState.is_finite (car_state_from_msg, the state exchange) refuses it like a NaN."""
    from kmdkl_racing.estimation.exchange import ExchangeConfig, ExchangeMonitor
    from kmdkl_racing.vehicle_state import CarState

    for state in ([0.0, 0.0, 0.0, 1e300, 0.0, 0.0], [1e7, 0.0, 0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 1e300, 1.0, 0.0, 0.0]):
        car = CarState("opp", 100.0, np.array(state), 1.0, 0.0, 0.0, 0, np.eye(6))
        assert not car.is_finite()
        monitor = ExchangeMonitor(ExchangeConfig(0.3, 0.05, 0.5, 8.0, 0.5))
        assert monitor.check(car, 100.0) == "invalid"
    assert CarState("opp", 1.8e9, np.array([1e6, -1e6, 3.0, 1e6, 0.0, -1e6]), 1.0, 0.0, 0.0, 0, np.eye(6)).is_finite()
