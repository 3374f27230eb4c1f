"""Hot swap of a running predictor's model (`prediction.model_swap`): background load, self-check
on the probe window, the old model kept on any failure with the reason, the model id on every
prediction."""
import json
import shutil
import threading

import numpy as np
import pytest
import torch

from kmdkl_racing.errors import InputError
from kmdkl_racing.paths import config_path
from kmdkl_racing.prediction.cards import PROBE_KEY, model_id
from kmdkl_racing.prediction.model_swap import (ModelSwapper, PredictorModels, SwapCandidate, default_probe,
                                                load_candidate, self_check, stored_probe)
from kmdkl_racing.prediction.online import GuardedPredictor, HistoryBuffer, load_guarded
from kmdkl_racing.prediction.registry import create_predictor
from kmdkl_racing.prediction.storage import METADATA_FILE, WEIGHTS_FILE, read_metadata, save_model

SHIPPED = config_path("models", "kmdkl")


def copy_with_weights(tmp_path, name, change):
    """A copy of the shipped KM-DKL model whose weights `change(state)` altered (saved as a new model)."""
    metadata = read_metadata(SHIPPED)
    state = torch.load(SHIPPED / WEIGHTS_FILE, weights_only=True)
    change(state)
    directory = tmp_path / name
    save_model(directory, state, {key: value for key, value in metadata.items()
                                  if key not in ("format", "weights_sha256", "id")})
    return directory


def nudged(state):
    """A small, harmless change: another model (another id) that predicts almost the same."""
    key = next(key for key in state if key.endswith("raw_noise"))
    state[key] = state[key] + 1e-3


@pytest.fixture(scope="module")
def shipped_guard(track):
    return load_guarded("kmdkl", track, {"model_dir": str(SHIPPED)})


def test_the_shipped_model_passes_its_self_check_and_its_predictions_name_it(track, shipped_guard):
    candidate = load_candidate(SHIPPED, track, "kmdkl", horizon=12, dt=0.1)
    assert candidate.model_id == model_id(read_metadata(SHIPPED)) == "kmdkl-b3e458ade37a"
    assert candidate.probe == "default" and candidate.load_seconds > 0.0
    probe = default_probe(track, 10, 12, 0.1)
    prediction, reason = candidate.guard.predict(probe)
    assert reason is None and prediction.model_id == "kmdkl-b3e458ade37a"
    # a CAV stand-in carries no model id: it is not the model's prediction
    short = default_probe(track, 3, 12, 0.1)
    stand_in, reason = shipped_guard.predict(short)
    assert reason.startswith("history") and stand_in.model_id == "" and stand_in.predictor == "kmdkl->cav"
    assert load_guarded("cav", track).model_id == ""


def test_a_model_with_broken_weights_fails_its_self_check(track, tmp_path):
    def poisoned(state):
        key = next(key for key in state if key.startswith("encoder") and key.endswith("weight"))
        state[key] = torch.full_like(state[key], float("nan"))

    directory = copy_with_weights(tmp_path, "nan", poisoned)
    with pytest.raises(InputError, match="failed its self-check on the default probe window: .*not finite"):
        load_candidate(directory, track, "kmdkl")


def test_a_model_of_another_kind_or_horizon_is_refused(track):
    with pytest.raises(InputError, match="holds a dkl model; the node predicts with kmdkl"):
        load_candidate(config_path("models", "dkl"), track, "kmdkl")
    with pytest.raises(InputError, match="predicts 12 steps of 0.100 s, the running predictor 10 steps"):
        load_candidate(SHIPPED, track, "kmdkl", horizon=10, dt=0.1)
    with pytest.raises(InputError, match="does not exist"):
        load_candidate("/nowhere/model", track, "kmdkl")


def test_a_stored_probe_is_used_and_its_recorded_mean_checked(track, tmp_path):
    directory = tmp_path / "probed"
    shutil.copytree(SHIPPED, directory)
    predictor = create_predictor("kmdkl", track, {"model_dir": str(directory), "calibration": "none"})
    history = default_probe(track, 10, 12, 0.1)
    history.ov_frenet[:, 1] = 0.2  # not the default probe
    predictor.reset()
    expected = predictor.predict(history).xy_mean[-1]
    metadata = json.loads((directory / METADATA_FILE).read_text())
    metadata[PROBE_KEY] = {"ev_frenet": history.ev_frenet.tolist(), "ov_frenet": history.ov_frenet.tolist(),
                           "ov_state": history.ov_state.tolist(), "ev_plan": history.ev_plan.tolist(), "dt": 0.1,
                           "expected_last_xy": expected.tolist()}
    (directory / METADATA_FILE).write_text(json.dumps(metadata))
    assert stored_probe(metadata, 10, 12) is not None and stored_probe(metadata, 11, 12) is None
    assert stored_probe(metadata, 10, 8) is None
    assert load_candidate(directory, track, "kmdkl").probe == "stored"
    metadata[PROBE_KEY]["expected_last_xy"] = (expected + [0.5, 0.0]).tolist()
    (directory / METADATA_FILE).write_text(json.dumps(metadata))
    with pytest.raises(InputError, match="stored probe window: the probe's step-12 mean is 0.500 m from the one"):
        load_candidate(directory, track, "kmdkl")


def test_self_check_leaves_the_recalibrator_as_it_was(track):
    predictor = create_predictor("kmdkl", track, {"model_dir": str(SHIPPED)})
    before = predictor.calibration_status()
    assert self_check(predictor, default_probe(track, 10, 12, 0.1)) is None
    after = predictor.calibration_status()
    assert after["matured"] == before["matured"] and np.allclose(after["scales"], before["scales"])
    assert len(predictor.recalibrator._pending) == 0


class SlowLoad:
    """A loader that waits for `release` and then returns `result` or raises it."""

    def __init__(self, result):
        self.result = result
        self.release = threading.Event()
        self.calls = []

    def __call__(self, directory):
        self.calls.append(directory)
        assert self.release.wait(10.0)
        if isinstance(self.result, Exception):
            raise self.result
        return self.result


def test_the_old_model_stays_until_the_new_one_is_ready_and_one_request_runs_at_a_time(shipped_guard):
    candidate = SwapCandidate(shipped_guard, "/models/new", "kmdkl-new", "default", 0.3)
    load = SlowLoad(candidate)
    times = iter(range(100))
    swapper = ModelSwapper(load, clock=lambda: float(next(times)))
    assert swapper.poll() is None and swapper.status()["state"] == "idle"
    assert swapper.request("/models/new")
    assert not swapper.request("/models/other")  # one at a time
    assert swapper.poll() is None and swapper.busy() and swapper.status()["state"] == "loading"
    load.release.set()
    assert swapper.wait(10.0)
    status = swapper.status()
    assert status["state"] == "ready" and status["model_id"] == "kmdkl-new"
    assert swapper.poll() is candidate and swapper.poll() is None  # once
    status = swapper.status()
    assert status["state"] == "swapped" and status["swaps"] == 1 and status["swapped_at"] > status["requested_at"]
    assert load.calls == ["/models/new"]


def test_a_failed_load_keeps_the_old_model_and_says_why(shipped_guard):
    load = SlowLoad(InputError("/models/bad failed its self-check on the default probe window: NaN"))
    swapper = ModelSwapper(load)
    swapper.request("/models/bad")
    load.release.set()
    swapper.wait(10.0)
    assert swapper.poll() is None
    status = swapper.status()
    assert status["state"] == "failed" and "self-check" in status["reason"] and status["failures"] == 1
    assert not swapper.busy() and swapper.request("/models/bad")  # may be asked again


def test_predictor_models_swap_only_for_the_running_kind(track, shipped_guard, tmp_path):
    other = copy_with_weights(tmp_path, "nudged", nudged)
    models = PredictorModels(track, {"kmdkl": str(SHIPPED)})
    assert not models.wants("kmdkl", str(SHIPPED)) and not models.wants("kmdkl", " ")
    assert models.wants("kmdkl", str(other))
    line = models.request(str(other), shipped_guard, "online")
    assert "loading the kmdkl model" in line and "kmdkl-b3e458ade37a keeps predicting" in line
    assert models.swapper.wait(60.0)
    candidate = models.poll(shipped_guard)
    assert candidate is not None and candidate.model_id == model_id(read_metadata(other)) != shipped_guard.model_id
    assert models.model_dir("kmdkl") == str(other) and not models.wants("kmdkl", str(other))
    assert "swapped to the model %s" % candidate.model_id in models.swapped_line(candidate)
    assert models.warning(candidate.guard) is None
    assert dict(models.diagnostics(candidate.guard))["model id"] == candidate.model_id
    # a request that fails: WARN with the reason, the model in use unchanged
    models.request(str(tmp_path / "missing"), candidate.guard)
    models.swapper.wait(60.0)
    assert models.poll(candidate.guard) is None and models.model_dir("kmdkl") == str(other)
    warning = models.warning(candidate.guard)
    assert "model swap to %s failed" % (tmp_path / "missing") in warning and "does not exist" in warning
    assert warning.endswith("keeping %s" % candidate.model_id)
    # the predictor was switched to another kind while the model loaded: not installed
    models.request(str(SHIPPED), candidate.guard)
    models.swapper.wait(60.0)
    cav = GuardedPredictor(create_predictor("cav", track), track)
    assert models.poll(cav) is None and "switched to cav" in models.warning(cav)


def test_a_history_buffer_resized_keeps_its_newest_entries():
    buffer = HistoryBuffer(4)
    for k in range(6):
        buffer.append(0.1 * k, [k, 0, 0, 1], [k + 1, 0, 0, 1], [k, 0, 0, 1, 0, 0])
    shorter, longer = buffer.resized(2), buffer.resized(8)
    assert len(shorter) == 2 and shorter.history().ov_frenet[:, 0].tolist() == [5.0, 6.0]
    assert len(longer) == 4 and longer.length == 8 and longer.stamp == buffer.stamp
    longer.append(0.6, [6, 0, 0, 1], [7, 0, 0, 1], [6, 0, 0, 1, 0, 0])
    assert longer.history().ov_frenet[:, 0].tolist() == [3.0, 4.0, 5.0, 6.0, 7.0]
