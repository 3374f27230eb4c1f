"""Several OVs predicted in one batched pass (`base.predict_batch`, `online.predict_guarded`): each
OV's prediction, its recalibration and its adaptation are what it gets alone (up to the rounding of
a larger matrix product), with the shipped models and config/predictor.yaml's options; and another
OV's predictor made on the loaded model (`twin`) is that of a model loaded again."""
import numpy as np
import pytest

from kmdkl_racing.prediction.base import InteractionHistory, predict_batch
from kmdkl_racing.prediction.online import GuardedPredictor, load_guarded, predict_guarded
from kmdkl_racing.prediction.registry import create_predictor
from kmdkl_racing.prediction.rollout import SampledRolloutPredictor, constant_speed_plan

OVS = 3
CALLS = 12
RTOL = 1e-9  # relative, each array against its largest entry (an angle near 0 is a difference of ~1)
RTOL_FLOAT32 = 1e-6  # the DNN's network computes in float32: a batch rounds differently at its precision


pytestmark = pytest.mark.usefixtures("one_torch_thread")


def drives(track, calls, steps, ovs=OVS):
    """Per call, each OV's history (the EV one car; OV b weaving 1.2 b + 1 m ahead of it, each its
    own phase) and each OV's observed (x, y) at the call's stamp."""
    t = 0.1 * np.arange(calls + steps)
    s_ev = track.wrap(1.6 * t)
    ev = np.column_stack([s_ev, np.full(t.size, -0.1), np.zeros(t.size), np.full(t.size, 1.6)])
    cars = []
    for number in range(ovs):
        ov = np.column_stack([track.wrap(s_ev + 1.0 + 1.2 * number + 0.3 * np.sin(0.5 * t + number)),
                              0.2 * np.sin(0.7 * t + number), 0.05 * np.cos(0.7 * t + number),
                              np.full(t.size, 1.5 + 0.1 * number)])
        cars.append((ov, np.column_stack(track.to_cartesian(ov[:, 0], ov[:, 1], ov[:, 2])[:2])))
    result = []
    for call in range(calls):
        rows = slice(call, call + steps)
        now = call + steps - 1
        plan = constant_speed_plan(track, ev[now], 12, 0.1)
        result.append([(InteractionHistory(t[now], ev[rows], ov[rows], np.zeros(6), ev_plan=plan), (t[now], xy[now]))
                       for ov, xy in cars])
    return result


def predictors(kind, track, options, seeds):
    built = []
    for seed in seeds:
        predictor = create_predictor(kind, track, options)
        predictor.reset(seed)
        built.append(predictor)
    return built


def assert_same(batched, alone, rtol=RTOL):
    for name in ("frenet_mean", "frenet_cov", "xy_mean", "xy_cov", "samples"):
        expected = getattr(alone, name)
        if expected is None:  # CAV's stand-in has no samples
            assert getattr(batched, name) is None
            continue
        np.testing.assert_allclose(getattr(batched, name), expected, rtol=rtol, atol=rtol * np.abs(expected).max(),
                                   err_msg=name)
    assert batched.stamp == alone.stamp and batched.predictor == alone.predictor
    assert batched.ood_score == alone.ood_score and batched.ood_flag == alone.ood_flag


def assert_same_status(batched, alone, rtol=RTOL):
    """The recalibrators' states: the same keys and counts, the scales to rounding."""
    assert batched.keys() == alone.keys()
    for key, value in alone.items():
        if isinstance(value, dict):
            assert_same_status(batched[key], value, rtol)
        elif isinstance(value, (list, float)):
            np.testing.assert_allclose(np.asarray(batched[key], dtype=float), np.asarray(value, dtype=float),
                                       rtol=rtol, err_msg=key)
        else:
            assert batched[key] == value, key


@pytest.mark.parametrize("kind, options", [
    ("kmdkl", {}), ("kmdkl", {"adaptation": "scale"}), ("kmdkl", {"adaptation": "last_layer"}),
    ("dkl", {"adaptation": "scale"}), ("gpr", {}), ("kmdkl", {"calibration": "none", "sample_noise": False}),
    ("dnn", {})])
def test_a_batch_of_three_ovs_predicts_what_each_predicts_alone(track, kind, options):
    seeds, rtol = [3, 4, 5], RTOL_FLOAT32 if kind == "dnn" else RTOL
    batch, alone = predictors(kind, track, options, seeds), predictors(kind, track, options, seeds)
    assert len({predictor.batch_key for predictor in batch + alone}) == 1
    steps = batch[0].history_length
    for call in drives(track, CALLS, steps):
        histories = [history for history, _ in call]
        for batched, predictor, history in zip(predict_batch(batch, histories), alone, histories):
            assert_same(batched, predictor.predict(history), rtol)
        for predictors_of_ov in (batch, alone):
            for predictor, (_, (stamp, xy)) in zip(predictors_of_ov, call):
                if hasattr(predictor, "observe"):
                    predictor.observe(stamp, xy)
    for batched, single in zip(batch, alone):  # each OV's own recalibration and adaptation, learnt alike
        if hasattr(single, "calibration_status"):
            assert_same_status(batched.calibration_status(), single.calibration_status(), rtol)
        if getattr(single, "adaptation", None) is not None:
            assert batched.adaptation_status() == single.adaptation_status()
            assert batched.adaptation_status()["observations"] == CALLS


@pytest.mark.parametrize("kind, options", [("kmdkl", {"adaptation": "scale"}), ("dnn", {})])
def test_a_batch_of_one_is_the_single_prediction_bit_for_bit(track, kind, options):
    one, twin = predictors(kind, track, options, [3, 3])
    for call in drives(track, 6, one.history_length, ovs=1):
        history = call[0][0]
        batched = one.inner.predict_many([one.inner], [history])[0]
        single = twin.inner.predict(history)
        for name in ("frenet_mean", "frenet_cov", "xy_mean", "xy_cov", "samples"):
            np.testing.assert_array_equal(getattr(batched, name), getattr(single, name))


def test_predictors_of_different_models_do_not_batch(track):
    kmdkl, dkl = create_predictor("kmdkl", track), create_predictor("dkl", track)
    call = drives(track, 1, max(kmdkl.history_length, dkl.history_length), ovs=2)[0]
    with pytest.raises(ValueError, match="different models"):
        predict_batch([kmdkl, dkl], [history for history, _ in call])
    with pytest.raises(ValueError, match="different models"):
        predict_batch([create_predictor("cav", track)] * 2, [history for history, _ in call])


def test_guards_batch_those_that_run_and_fall_back_on_their_own(track, monkeypatch):
    """Four OVs: one with too short a history, one stale, two predicted in one batch; each result
    (prediction or fallback and its reason) as its guard alone gives it."""
    batches = []
    original = SampledRolloutPredictor.predict_many

    def counted(self, predictors_, histories):
        batches.append(len(predictors_))
        return original(self, predictors_, histories)

    def guards():
        return [GuardedPredictor(predictor, track) for predictor in predictors("kmdkl", track, {}, [1, 2, 3, 4])]

    batched, alone = guards(), guards()
    call = drives(track, 1, batched[0].predictor.history_length, ovs=4)[0]
    histories = [history for history, _ in call]
    short = histories[0]
    histories[0] = InteractionHistory(short.stamp, short.ev_frenet[-3:], short.ov_frenet[-3:], short.ov_state,
                                      ev_plan=short.ev_plan)
    stale = [None, "opponent state 0.30 s old", None, None]
    monkeypatch.setattr(SampledRolloutPredictor, "predict_many", counted)
    results = predict_guarded(batched, histories, stale)
    assert batches == [2]
    for (prediction, reason), guard, history, why in zip(results, alone, histories, stale):
        expected, expected_reason = guard.predict(history, stale=why)
        assert reason == expected_reason and prediction.predictor == expected.predictor
        assert_same(prediction, expected)
    assert [reason is None for _, reason in results] == [False, False, True, True]


@pytest.mark.parametrize("kind, options", [("kmdkl", {"adaptation": "last_layer"}), ("dnn", {}),
                                           ("cav", {"calibration": "online"})])
def test_a_twin_shares_the_model_and_learns_only_its_own_ov(track, kind, options):
    """Another OV's predictor made by `twin` (predictor_node's further opponents) predicts what a
    predictor loaded again predicts, on the one loaded model, its recalibration and adaptation its
    own: what the first predictor learnt before is not in it, what it learns does not reach the first."""
    first, loaded_again = create_predictor(kind, track, options), create_predictor(kind, track, options)
    steps = max(first.history_length, 1)
    calls = drives(track, 2 * CALLS, steps, ovs=2)

    def feed(predictor, call, ov):
        history, (stamp, xy) = call[ov]
        prediction = predictor.predict(history)
        predictor.observe(stamp, xy)
        return prediction

    for call in calls[:CALLS]:
        feed(first, call, 0)
    twin = first.twin()
    if kind != "cav":
        assert twin.inner.model is first.inner.model
    learnt = first.calibration_status()
    for call in calls[CALLS:]:
        assert_same(feed(twin, call, 1), feed(loaded_again, call, 1), RTOL_FLOAT32 if kind == "dnn" else RTOL)
    assert_same_status(twin.calibration_status(), loaded_again.calibration_status())
    assert_same_status(first.calibration_status(), learnt)
    if getattr(first, "adapter", None) is not None:
        assert twin.adaptation_status() == loaded_again.adaptation_status()
        assert first.adaptation_status()["observations"] == CALLS


def test_a_twin_guard_keeps_the_name_model_and_load_error(track, tmp_path):
    guard = load_guarded("kmdkl", track)
    twin = guard.twin()
    assert (twin.name, twin.model_id, twin.load_error) == (guard.name, guard.model_id, None)
    assert twin.predictor is not guard.predictor and twin.fallback is not guard.fallback
    failed = load_guarded("kmdkl", track, {"model_dir": str(tmp_path)})  # no model there: CAV stands in
    assert failed.twin().load_error == failed.load_error is not None
    assert failed.twin().fallback_label == failed.fallback_label
