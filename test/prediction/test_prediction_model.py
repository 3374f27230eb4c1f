"""The DKL model, its fast predictive, Algorithm 1 and the model files (tiny random models, no training)."""
import copy
import hashlib
import json
from dataclasses import asdict, replace

import numpy as np
import pytest
import torch
import torch.nn.functional as F

from kmdkl_racing.errors import InputError
from kmdkl_racing.paths import config_path
from kmdkl_racing.prediction.base import InteractionHistory
from kmdkl_racing.prediction.dkl import GPDynamicsModel
from kmdkl_racing.prediction.families import family_of
from kmdkl_racing.prediction.fast import FastPredictive
from kmdkl_racing.prediction.features import FeatureSpec, interaction_features
from kmdkl_racing.prediction.kinds import KINDS
from kmdkl_racing.prediction.normalization import Normalization
from kmdkl_racing.prediction.predictor_config import training_settings
from kmdkl_racing.prediction.registry import create_predictor
from kmdkl_racing.prediction.rollout import SampledRolloutPredictor, constant_speed_plan
from kmdkl_racing.prediction.storage import METADATA_FILE, WEIGHTS_FILE, ModelFileError, save_model

SMALL = replace(training_settings("kmdkl").architecture, inducing_points=24, channels=12)
# inputs: a scaling that is not the identity, so that its folding into the fast path is checked;
# outputs: one-step deltas of a car at ~1.5 m/s (ds 0.15 m), small spread of the others
NORMALIZATION = Normalization(np.linspace(-1.0, 1.0, 10), np.linspace(0.5, 2.0, 10), np.array([0.15, 0.0, 0.0, 0.0]),
                              np.array([0.01, 0.01, 0.02, 0.02]))


def random_model(kind="kmdkl", nu=1.5, seed=0):
    """A model with random (not prior) variational parameters and hyperparameters."""
    torch.manual_seed(seed)
    model = GPDynamicsModel(KINDS[kind].variant, replace(SMALL, nu=nu))
    model.initialise_inducing(torch.randn(SMALL.inducing_points, 10, 10))
    model.train()
    model(torch.randn(3, 10, 10))  # GPyTorch initialises the variational distribution on the first call
    distribution = model.gp.variational_strategy.base_variational_strategy._variational_distribution
    count = SMALL.inducing_points
    with torch.no_grad():
        distribution.variational_mean.normal_()
        distribution.chol_variational_covar.copy_(0.5 * torch.eye(count) + 0.05 * torch.randn(4, count, count).tril())
        model.gp.covar_module.raw_outputscale.normal_()
        model.gp.covar_module.base_kernel.raw_lengthscale.normal_(0.5, 0.3)
        model.gp.mean_module.constant.normal_()
        model.likelihood.raw_task_noises.normal_(-2.0, 0.5)
    return model.eval()


def predict_windows(fast, windows):
    """Mean and var_f of the fast predictive for whole raw windows (B, M, 10), composed as
    Algorithm 1's engine composes it: the per-step block, the last-step map, the GP."""
    windows = torch.as_tensor(np.asarray(windows, dtype=float), dtype=torch.float64)
    batch, steps = windows.shape[:2]
    hidden = fast.hidden(windows.reshape(batch * steps, -1)).reshape(batch, steps, -1)
    return fast.predict(fast.latent(hidden[:, steps - fast.receptive_field:, :]))


def straight_history(track, s_ov=1.0, steps=10, ov_speed=1.5):
    t = 0.1 * np.arange(steps)
    ov = np.column_stack([track.wrap(s_ov - ov_speed * t[::-1]), np.full(steps, 0.2), np.zeros(steps),
                          np.full(steps, ov_speed)])
    ev = np.column_stack([track.wrap(ov[:, 0] - 0.8), np.full(steps, -0.2), np.zeros(steps), np.full(steps, 1.6)])
    plan = constant_speed_plan(track, ev[-1], 12, 0.1)
    return InteractionHistory(5.0, ev, ov, np.zeros(6), ev_plan=plan)


def predictor(track, kind="kmdkl", **options):
    return SampledRolloutPredictor(track, random_model(kind), NORMALIZATION, FeatureSpec(), kind, **options)


# ---------------------------------------------------------------- encoder and fast predictive
def test_encoder_is_the_average_of_causal_convolutions_at_the_last_step():
    encoder = random_model().encoder.double()
    windows = torch.randn(5, 10, 10, dtype=torch.float64)
    hidden = encoder.block(windows).transpose(1, 2)  # (B, C, M)
    sequences = [F.conv1d(F.pad(hidden, (k - 1, 0)), conv.weight, conv.bias)  # causal: left padding only
                 for k, conv in zip(encoder.kernel_sizes, encoder.convs)]
    assert all(sequence.shape[-1] == 10 for sequence in sequences)
    expected = torch.stack(sequences).mean(dim=0)[..., -1]
    assert torch.allclose(encoder(windows), expected, atol=1e-12)
    assert encoder.kernel_sizes == (3, 5, 7, 9) and encoder(windows).shape == (5, 11)


def test_last_step_weights_reproduce_the_multi_scale_convolutions():
    model = random_model().double()
    fast = FastPredictive(model, NORMALIZATION)
    windows = np.random.default_rng(0).normal(size=(5, 10, 10))
    hidden = fast.hidden(torch.as_tensor(windows.reshape(50, 10))).reshape(5, 10, -1)
    fused = fast.latent(hidden[:, 10 - fast.receptive_field:])
    normalised = torch.as_tensor(NORMALIZATION.windows(windows))
    assert torch.allclose(fused, model.encoder(normalised), atol=1e-12)
    # the oldest step lies outside the largest kernel (9 < M = 10)
    changed = normalised.clone()
    changed[:, 0] += 5.0
    assert torch.allclose(model.encoder(changed), model.encoder(normalised), atol=1e-12)


@pytest.mark.parametrize("kind", ["kmdkl", "gpr"])
@pytest.mark.parametrize("nu", [0.5, 1.5, 2.5])
def test_fast_predictive_equals_gpytorch(kind, nu):
    model = random_model(kind, nu)
    fast = FastPredictive(model, NORMALIZATION)
    windows = np.random.default_rng(1).normal(size=(7, 10, 10))
    mean, latent_variance = predict_windows(fast, windows)
    normalised = torch.as_tensor(NORMALIZATION.windows(windows))
    reference = copy.deepcopy(model).double().eval()
    with torch.no_grad():
        latent = reference(normalised)
        predictive = reference.predictive(normalised)
        single = model.predictive(normalised.float())
    assert torch.allclose(mean, latent.mean, atol=1e-10)
    assert torch.allclose(latent_variance, latent.variance, atol=1e-10)
    assert torch.allclose(latent_variance + fast.noise, predictive.variance, atol=1e-10)
    # and within 1e-5 of the float32 model itself
    assert torch.allclose(mean, single.mean.double(), atol=1e-5)
    assert torch.allclose(latent_variance + fast.noise, single.variance.double(), atol=1e-5)


def test_fast_predictive_refuses_an_untrained_model():
    with pytest.raises(ValueError, match="never initialised"):
        FastPredictive(GPDynamicsModel(KINDS["dkl"].variant, SMALL), NORMALIZATION)


# ---------------------------------------------------------------- Algorithm 1
@pytest.mark.parametrize("kind", ["kmdkl", "gpr"])
@pytest.mark.parametrize("sample_noise", [True, False])
def test_fast_rollout_equals_gpytorch_batched_and_per_sample(track, kind, sample_noise):
    rollout = predictor(track, kind, sample_noise=sample_noise, samples=4, horizon=6)  # the loop is slow
    draws = np.random.default_rng(4).standard_normal((6, 4, 4))
    history = straight_history(track)
    fast = rollout.sample(history, draws)
    assert fast.shape == (4, 6, 4)
    for path in ("gpytorch", "per_sample"):
        assert np.max(np.abs(fast - rollout.sample(history, draws, path=path))) < 1e-5, path


def test_prediction_mean_and_covariance_are_eq_5_of_the_samples(track):
    distribution = predictor(track).predict(straight_history(track))
    samples = distribution.samples
    assert samples.shape == (25, 12, 4)
    assert distribution.frenet_mean == pytest.approx(samples.mean(axis=0), abs=1e-9)
    for step in range(12):
        assert distribution.frenet_cov[step] == pytest.approx(np.cov(samples[:, step].T, ddof=1), abs=1e-12)
        x, y, _ = track.to_cartesian(samples[:, step, 0], samples[:, step, 1], samples[:, step, 2])
        assert distribution.xy_cov[step] == pytest.approx(np.cov(np.stack([x, y]), ddof=1), abs=1e-12)


class RecordingEngine:
    """Wraps the predictor's engine and keeps every z it is given."""

    def __init__(self, engine):
        self.engine = engine
        self.pushed = []

    def __getattr__(self, name):
        return getattr(self.engine, name)

    def push(self, z):
        self.pushed.append(np.array(z))
        self.engine.push(z)


def test_rollout_looks_up_curvature_at_each_samples_rolled_absolute_s(track):
    rollout = predictor(track)
    rollout._engine = RecordingEngine(rollout._engine)
    arc_start = track.segments[1].s_start  # straight -> left arc of curvature +1
    history = straight_history(track, s_ov=arc_start - 0.5)
    samples = rollout.sample(history, np.random.default_rng(0).standard_normal((12, 25, 4)))
    pushed = np.stack(rollout._engine.pushed)  # (N - 1, Q, 10): z of steps 1..N-1
    assert pushed.shape == (11, 25, 10)
    for step in range(11):
        rolled_s = samples[:, step, 0]
        assert np.array_equal(pushed[step, :, 7], track.curvature(rolled_s))
        assert np.array_equal(pushed[step, :, 8], track.curvature(rolled_s + 1.0))
        expected = interaction_features(track, samples[:, step], np.broadcast_to(history.ev_plan[step], (25, 4)))
        assert np.allclose(pushed[step], expected)
    # the samples drive from the straight into the arc, so the looked-up curvature changes
    assert set(np.unique(pushed[:, :, 7])) == {0.0, 1.0}
    # a look-up at the sampled delta (the original code's bug) would have stayed on the straight
    assert np.all(track.curvature(np.diff(samples[:, :, 0], axis=1)) == 0.0)


def test_rollout_wraps_s_at_the_lap_line(track):
    distribution = predictor(track).predict(straight_history(track, s_ov=track.length - 0.6))
    s = distribution.samples[..., 0]
    assert np.all((s >= 0.0) & (s < track.length))
    assert np.any(s < 1.0) and np.any(s > track.length - 0.6)
    steps = track.gap(distribution.frenet_mean[1:, 0], distribution.frenet_mean[:-1, 0])
    assert np.allclose(steps, 0.15, atol=0.05)  # the mean moves on smoothly across the line


def test_sampling_the_predictive_spreads_wider_than_the_latent(track):
    draws = np.random.default_rng(1).standard_normal((12, 25, 4))
    history = straight_history(track)
    with_noise = predictor(track, sample_noise=True).sample(history, draws)
    latent_only = predictor(track, sample_noise=False).sample(history, draws)
    assert np.all(with_noise[:, -1].std(axis=0) > latent_only[:, -1].std(axis=0))


def test_without_a_plan_the_ev_holds_its_speed(track):
    rollout = predictor(track)
    history = straight_history(track)
    draws = np.random.default_rng(2).standard_normal((12, 25, 4))
    with_plan = rollout.sample(history, draws)
    history.ev_plan = None
    assert np.allclose(rollout.sample(history, draws), with_plan)


def test_short_history_is_not_ready(track):
    rollout = predictor(track)
    history = straight_history(track, steps=6)
    assert not rollout.ready(history)
    with pytest.raises(ValueError, match="needs 10 steps"):
        rollout.predict(history)
    assert predictor(track, "gpr").ready(history)


# ---------------------------------------------------------------- model files
def save_random(directory, kind="kmdkl"):
    model = random_model(kind)
    metadata = {"kind": kind, "architecture": asdict(model.architecture), "normalization": NORMALIZATION.to_dict(),
                "feature_spec": FeatureSpec().to_dict()}
    save_model(directory, model.state_dict(), metadata)
    return directory


def test_saved_model_predicts_identically_after_loading(track, tmp_path):
    directory = save_random(tmp_path / "kmdkl")
    original = predictor(track, seed=3)
    loaded = create_predictor("kmdkl", track, {"model_dir": str(directory), "seed": 3})
    history = straight_history(track)
    first, second = original.predict(history), loaded.predict(history)
    assert loaded.name == "kmdkl" and loaded.samples == 25 and loaded.horizon == 12
    assert np.array_equal(first.samples, second.samples)
    assert np.array_equal(first.xy_cov, second.xy_cov)


def rewrite_json(directory, change):
    path = directory / METADATA_FILE
    data = json.loads(path.read_text())
    change(data)
    path.write_text(json.dumps(data))


def test_bad_model_files_are_refused_with_the_file_named(track, tmp_path):
    def load(directory, name="kmdkl"):
        with pytest.raises(ModelFileError) as caught:
            create_predictor(name, track, {"model_dir": str(directory)})
        assert isinstance(caught.value, InputError)
        return str(caught.value)

    assert "does not exist" in load(tmp_path / "nowhere")
    (tmp_path / "empty").mkdir()
    assert "model.json is missing" in load(tmp_path / "empty")

    good = save_random(tmp_path / "good")
    assert "not the 'dkl' model" in load(good, "dkl")

    broken_json = save_random(tmp_path / "broken_json")
    (broken_json / METADATA_FILE).write_text("{not json")
    assert str(broken_json / METADATA_FILE) in load(broken_json)

    truncated = save_random(tmp_path / "truncated")
    weights = (truncated / WEIGHTS_FILE).read_bytes()
    (truncated / WEIGHTS_FILE).write_bytes(weights[:len(weights) // 2])
    message = load(truncated)
    assert str(truncated / WEIGHTS_FILE) in message and "SHA-256" in message

    garbage = save_random(tmp_path / "garbage")
    (garbage / WEIGHTS_FILE).write_bytes(b"not a torch file")
    rewrite_json(garbage, lambda data: data.update(weights_sha256=hashlib.sha256(b"not a torch file").hexdigest()))
    assert "cannot load the weights %s" % (garbage / WEIGHTS_FILE) in load(garbage)

    swapped = save_random(tmp_path / "swapped")
    other = save_random(tmp_path / "other", "gpr")
    (swapped / WEIGHTS_FILE).write_bytes((other / WEIGHTS_FILE).read_bytes())
    assert "another training run" in load(swapped)

    resized = save_random(tmp_path / "resized")
    rewrite_json(resized, lambda data: data["architecture"].update(inducing_points=30))
    message = load(resized)
    assert "do not fit the architecture" in message and "inducing_points" in message

    mistyped = save_random(tmp_path / "mistyped")
    rewrite_json(mistyped, lambda data: data["architecture"].update(channels="wide"))
    assert "%s: architecture: channels must be an integer" % (mistyped / METADATA_FILE) in load(mistyped)

    no_spec = save_random(tmp_path / "no_spec")
    rewrite_json(no_spec, lambda data: data.pop("feature_spec"))
    assert "lacks the field 'feature_spec'" in load(no_spec)

    bad_normalization = save_random(tmp_path / "bad_normalization")
    rewrite_json(bad_normalization, lambda data: data["normalization"].update(z_std=[1.0] * 9))
    assert "z_std" in load(bad_normalization)

    other_step = save_random(tmp_path / "other_step")
    rewrite_json(other_step, lambda data: data["feature_spec"].update(dt=0.05))
    assert "cannot serve this predictor" in load(other_step)

    old_format = save_random(tmp_path / "old_format")
    rewrite_json(old_format, lambda data: data.update(format=0))
    assert "format 0" in load(old_format)


# ---------------------------------------------------------------- the shipped models
@pytest.mark.parametrize("kind", ["kmdkl", "dkl", "gpr"])
def test_shipped_model_fast_path_equals_gpytorch(track, kind):
    (model, normalization, spec), metadata = family_of(KINDS[kind]).load(KINDS[kind], config_path("models", kind))
    assert metadata["data"]["track"] == track.name and spec == FeatureSpec()
    windows = np.stack([interaction_features(track, h.ov_frenet, h.ev_frenet)
                        for h in (straight_history(track, s) for s in np.linspace(0.0, track.length, 40))])
    mean, latent_variance = predict_windows(FastPredictive(model, normalization), windows)
    normalised = torch.as_tensor(normalization.windows(windows))
    with torch.no_grad():
        reference = copy.deepcopy(model).double().eval().predictive(normalised)
        single = model.predictive(normalised.float())
    variance = latent_variance + FastPredictive(model, normalization).noise
    assert torch.allclose(mean, reference.mean, atol=1e-9) and torch.allclose(variance, reference.variance, atol=1e-9)
    # in physical units also within 1e-5 of the float32 model (whose own rounding is ~1e-5 normalised)
    scale = torch.as_tensor(normalization.y_std)
    assert torch.all((mean - single.mean.double()).abs() * scale < 1e-5)
    assert torch.all((variance - single.variance.double()).abs() * scale ** 2 < 1e-5)


@pytest.mark.parametrize("kind", ["kmdkl", "dkl", "gpr", "dnn"])
def test_shipped_models_predict_through_the_registry(track, kind):
    predictor = create_predictor(kind, track)
    distribution = predictor.predict(straight_history(track, s_ov=track.segments[1].s_start))
    assert distribution.predictor == kind and distribution.horizon == 12
    assert np.all(np.isfinite(distribution.xy_mean)) and np.all(np.linalg.eigvalsh(distribution.xy_cov) > 0.0)
    # the OV keeps driving forward at about its speed (1.5 m/s over 1.2 s)
    assert 1.0 < track.gap(distribution.frenet_mean[-1, 0], track.segments[1].s_start) < 3.0
