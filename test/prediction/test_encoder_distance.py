"""The distance-aware encoder (prediction/encoder.py, `spectral_coefficient`): bounded stretch,
kept distances, deterministic in eval mode."""
import copy
from dataclasses import asdict, replace

import numpy as np
import torch

from kmdkl_racing.prediction.dkl import GPDynamicsModel
from kmdkl_racing.prediction.encoder import MultiScaleCausalEncoder, PerStepBlock, SoftSpectralNorm
from kmdkl_racing.prediction.fast import FastPredictive
from kmdkl_racing.prediction.features import FeatureSpec
from kmdkl_racing.prediction.gp_family import GP_FAMILY
from kmdkl_racing.prediction.kinds import KINDS
from kmdkl_racing.prediction.storage import save_model

from test_prediction_model import NORMALIZATION, SMALL, predict_windows

COEFFICIENT = 0.9
GELU_LIPSCHITZ = 1.13  # max |d/dx gelu(x)|


def spectral_norm_of(matrix: torch.Tensor) -> float:
    return float(torch.linalg.matrix_norm(matrix.reshape(matrix.shape[0], -1), ord=2))


def warm_up(module, inputs, passes=30):
    """Training-mode forward passes: each runs one power iteration of every normalised weight."""
    module.train()
    for _ in range(passes):
        module(inputs)
    module.eval()


def test_soft_spectral_norm_caps_a_large_weight_and_keeps_a_small_one():
    torch.manual_seed(0)  # unseeded, a draw whose top singular values lie close converges slower than 30 steps
    large = 5.0 * torch.randn(20, 8)
    small = 0.01 * torch.randn(20, 8)
    for weight, expected in ((large, COEFFICIENT), (small, spectral_norm_of(small))):
        norm = SoftSpectralNorm(weight, COEFFICIENT)
        norm.train()
        for _ in range(30):
            normalised = norm(weight)
        assert abs(spectral_norm_of(normalised) - expected) < 1e-3 * max(expected, 1.0)


def test_the_distance_aware_block_neither_stretches_nor_collapses_distances():
    torch.manual_seed(0)
    block = PerStepBlock(10, 50, spectral_coefficient=COEFFICIENT)
    with torch.no_grad():  # weights far larger than any initialisation: the normalisation must hold them
        block.first.parametrizations.weight.original.mul_(40.0)
        block.second.parametrizations.weight.original.mul_(40.0)
    inputs = torch.randn(400, 10)
    warm_up(block, inputs)
    a, b = torch.randn(300, 10), torch.randn(300, 10)
    ratio = (block(a) - block(b)).norm(dim=1) / (a - b).norm(dim=1)
    bound = GELU_LIPSCHITZ * COEFFICIENT ** 2
    assert float(ratio.min()) >= 1.0 - bound - 1e-3
    assert float(ratio.max()) <= 1.0 + bound + 1e-3
    residual = block.residual.weight
    assert torch.allclose(residual.T @ residual, torch.eye(10), atol=1e-5)  # an isometry of the features


def test_a_plain_block_can_collapse_what_the_distance_aware_one_keeps_apart():
    torch.manual_seed(1)
    plain = PerStepBlock(10, 50)
    with torch.no_grad():  # a plain block may learn to ignore an input feature entirely
        for layer in (plain.first, plain.residual):
            layer.weight[:, 0] = 0.0
    a = torch.randn(50, 10)
    b = a.clone()
    b[:, 0] += 3.0
    assert torch.allclose(plain(a), plain(b))
    aware = PerStepBlock(10, 50, spectral_coefficient=COEFFICIENT)
    warm_up(aware, torch.randn(100, 10))
    assert float((aware(a) - aware(b)).norm(dim=1).min()) >= 3.0 * (1.0 - GELU_LIPSCHITZ * COEFFICIENT ** 2) - 1e-3


def test_the_encoder_is_deterministic_in_eval_mode_and_its_last_step_map_matches():
    torch.manual_seed(2)
    encoder = MultiScaleCausalEncoder(spectral_coefficient=COEFFICIENT).double()
    windows = torch.randn(6, 10, 10, dtype=torch.float64)
    warm_up(encoder, windows)
    buffers = [buffer.clone() for buffer in encoder.buffers()]
    first, second = encoder(windows), encoder(windows)
    assert torch.equal(first, second)
    assert all(torch.equal(before, after) for before, after in zip(buffers, encoder.buffers()))
    weight, bias = encoder.last_step_weights()
    hidden = encoder.block(windows)[:, -encoder.receptive_field:, :]
    assert torch.allclose(hidden.reshape(6, -1) @ weight + bias, first, atol=1e-12)
    for conv in encoder.convs:
        assert spectral_norm_of(conv.weight) <= COEFFICIENT + 1e-3


def test_the_fast_predictive_of_a_distance_aware_model_equals_gpytorchs(tmp_path):
    torch.manual_seed(3)
    architecture = replace(SMALL, spectral_coefficient=COEFFICIENT)
    model = GPDynamicsModel(KINDS["kmdkl"].variant, architecture)
    model.initialise_inducing(torch.randn(architecture.inducing_points, 10, 10))
    warm_up(model, torch.randn(64, 10, 10))  # power iterations, and the variational distribution initialised
    fast = FastPredictive(model, NORMALIZATION)
    windows = np.random.default_rng(4).normal(size=(7, 10, 10))
    mean, latent_variance = predict_windows(fast, windows)
    reference = copy.deepcopy(model).double().eval()
    with torch.no_grad():
        latent = reference(torch.as_tensor(NORMALIZATION.windows(windows)))
    assert torch.allclose(mean, latent.mean, atol=1e-10)
    assert torch.allclose(latent_variance, latent.variance, atol=1e-10)
    # saved and loaded, it is the same model: the normalised weights' vectors travel in the state
    save_model(tmp_path, model.state_dict(), {"kind": "kmdkl", "architecture": asdict(architecture),
                                              "normalization": NORMALIZATION.to_dict(),
                                              "feature_spec": FeatureSpec().to_dict()})
    loaded = GP_FAMILY.load(KINDS["kmdkl"], tmp_path)[0].network
    assert loaded.encoder.spectral_coefficient == COEFFICIENT
    probe = torch.randn(5, 10, 10)
    with torch.no_grad():
        assert torch.equal(loaded.encoder(probe), model.encoder(probe))
