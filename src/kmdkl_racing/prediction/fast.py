"""A precomputed float64 copy of a trained `GPDynamicsModel`'s predictive, for Algorithm 1.

GPyTorch's generic predictive re-derives the inducing-point terms and builds lazy operators
on every call. Between predictions nothing about the model changes, so this class solves
once, in float64, per output:

    L L^T = K_ZZ + jitter I,   alpha = L^-T m,   B = L^-T (S - I) L^-1

after which the whitened variational predictive at a batch of latents x is

    mean(x) = mu + K_xZ alpha,    var_f(x) = k(x, x) + jitter + rowsum((K_xZ B) * K_xZ),

and var_y = var_f + noise. float64 keeps the cancellation in var_f accurate (B has entries
of order 1/jitter). Constant factors are folded into the precomputed terms: the input
normalisation into the first layer, sqrt(2 nu) / lengthscale into the scaled inducing
points, the output scale into alpha and B. The encoder is split the same way: the
per-step block runs once on each new step, and the multi-scale convolutions at the last
step are one matmul over a buffer of hidden steps
(`encoder.MultiScaleCausalEncoder.last_step_weights`). The tests check all of it against
GPyTorch's own predictive.
"""
import copy
import hashlib
import math

import gpytorch
import torch
import torch.nn.functional as F

from .. import versions
from .dkl import GPDynamicsModel
from .encoder import MultiScaleCausalEncoder
from .normalization import Normalization

versions.require(gpytorch)

DTYPE = torch.float64
MIN_VARIANCE = 1e-10  # gpytorch.settings.min_variance for float64


class FastPredictive:
    """Batched one-step predictive of a trained model on raw features, every constant term precomputed."""

    def __init__(self, model: GPDynamicsModel, normalization: Normalization):
        # constraint transforms (softplus) applied in float64 too: copy first, then read
        model = copy.deepcopy(model).to(DTYPE)
        with torch.no_grad():
            self._init_encoder(model, normalization)
            self._init_gp(model)

    def _init_encoder(self, model: GPDynamicsModel, normalization: Normalization) -> None:
        encoder = model.encoder
        self.receptive_field = encoder.receptive_field
        self.has_block = isinstance(encoder, MultiScaleCausalEncoder)
        scale = torch.as_tensor(1.0 / normalization.z_std, dtype=DTYPE)
        shift = torch.as_tensor(-normalization.z_mean / normalization.z_std, dtype=DTYPE)
        if not self.has_block:
            self.z_scale, self.z_shift = scale, shift
            self.hidden_size = encoder.latent_dim
            return
        block = encoder.block
        # (z * scale + shift) @ W^T + b  ==  z @ (scale * W^T) + (shift @ W^T + b)
        first = torch.cat([block.first.weight, block.residual.weight]).T  # (F, 2C): first layer and residual
        self.input_weight = (scale[:, None] * first).contiguous()
        self.input_bias = shift @ first + torch.cat([block.first.bias, block.residual.bias])
        self.second_weight = block.second.weight.T.contiguous()
        self.second_bias = block.second.bias.clone()
        self.hidden_size = encoder.channels
        self.latent_weight, self.latent_bias = encoder.last_step_weights(DTYPE)

    def _init_gp(self, model: GPDynamicsModel) -> None:
        gp = model.gp
        try:  # GPyTorch internals, not its public API: refuse clearly where a release renames them
            strategy = gp.variational_strategy.base_variational_strategy
            distribution = strategy._variational_distribution
            initialised, jitter = strategy.variational_params_initialized, strategy.jitter_val
            root = torch.tril(distribution.chol_variational_covar)
            variational_mean = distribution.variational_mean
        except AttributeError as error:
            raise versions.DependencyError(
                "gpytorch %s: the fast predictive reads variational-strategy internals that this release lacks (%s); "
                "it works with gpytorch 1.11 to 1.15" % (gpytorch.__version__, error)) from error
        if not bool(initialised.item()):
            raise ValueError("the model's variational distribution was never initialised (train or load it first)")
        self.nu = float(gp.covar_module.base_kernel.nu)
        if self.nu not in (0.5, 1.5, 2.5):
            raise ValueError("Matern nu must be 0.5, 1.5 or 2.5, got %r" % self.nu)
        self.jitter = float(jitter)
        outputscale = gp.covar_module.outputscale.reshape(-1, 1, 1)
        # distances in units of lengthscale / sqrt(2 nu): the Matern forms below take them as is
        self.input_scale = math.sqrt(2.0 * self.nu) / gp.covar_module.base_kernel.lengthscale.reshape(-1, 1, 1)
        scaled_inducing = strategy.inducing_points * self.input_scale  # (T, m, D)
        self.inducing_t = scaled_inducing.transpose(-1, -2).contiguous()  # (T, D, m)
        self.inducing_sq_norm = (scaled_inducing ** 2).sum(-1).unsqueeze(1)  # (T, 1, m)
        tasks, count = scaled_inducing.shape[:2]
        eye = torch.eye(count, dtype=DTYPE).expand(tasks, count, count)
        k_zz = outputscale * self._matern(scaled_inducing) + self.jitter * eye
        inv_chol = torch.linalg.solve_triangular(torch.linalg.cholesky(k_zz), eye, upper=False)  # L^-1
        middle = root @ root.transpose(-1, -2) - eye  # S - I
        # the kernel values below are the Matern part only; outputscale enters here
        self.alpha = outputscale * (inv_chol.transpose(-1, -2) @ variational_mean.unsqueeze(-1))
        self.middle = outputscale ** 2 * (inv_chol.transpose(-1, -2) @ middle @ inv_chol)
        self.prior_variance = (outputscale.reshape(-1, 1) + self.jitter)  # k(x, x) + jitter, (T, 1)
        self.constant_mean = gp.mean_module.constant.reshape(-1, 1)
        self.noise = model.noise_variance().reshape(-1)

    def fingerprint(self) -> str:
        """SHA-256 of every precomputed number: two predictives with the same one compute the same
        function, so their predictors can share one batched pass (`rollout.predict_batch`)."""
        digest = hashlib.sha256()
        for name, value in sorted(vars(self).items()):
            digest.update(name.encode())
            digest.update(value.detach().numpy().tobytes() if isinstance(value, torch.Tensor) else repr(value).encode())
        return digest.hexdigest()

    def _matern(self, scaled_x: torch.Tensor) -> torch.Tensor:
        """Matern correlation between scaled points (T, B, D) and the scaled inducing points -> (T, B, m)."""
        squared = torch.baddbmm(self.inducing_sq_norm, scaled_x, self.inducing_t, alpha=-2.0)
        distance = squared.add_((scaled_x * scaled_x).sum(-1, keepdim=True)).clamp_min_(1e-30).sqrt_()
        decay = distance.neg().exp_()
        if self.nu == 0.5:
            return decay
        if self.nu == 1.5:
            return decay.mul_(distance.add_(1.0))
        return decay.mul_(distance.mul(distance).div_(3.0).add_(distance).add_(1.0))

    def hidden(self, z: torch.Tensor) -> torch.Tensor:
        """Per-step block on raw features (B, 10) -> (B, hidden_size); GPR: the normalised features."""
        if not self.has_block:
            return torch.addcmul(self.z_shift, z, self.z_scale)
        both = torch.addmm(self.input_bias, z, self.input_weight)
        inner, residual = both[:, :self.hidden_size], both[:, self.hidden_size:]
        return F.gelu(torch.addmm(self.second_bias, F.gelu(inner), self.second_weight)).add_(residual)

    def latent(self, hidden_window: torch.Tensor) -> torch.Tensor:
        """(B, receptive_field, hidden_size) hidden steps, oldest first -> (B, latent_dim)."""
        if not self.has_block:
            return hidden_window[:, -1, :]
        flat = hidden_window.reshape(hidden_window.shape[0], -1)
        return torch.addmm(self.latent_bias, flat, self.latent_weight)

    def predict(self, latent: torch.Tensor):
        """Mean (B, T) and latent variance var_f (B, T) of the normalised outputs."""
        correlation = self._matern(latent.unsqueeze(0) * self.input_scale)  # (T, B, m)
        mean = torch.bmm(correlation, self.alpha).squeeze(-1).add_(self.constant_mean)
        variance = torch.linalg.vecdot(torch.bmm(correlation, self.middle), correlation).add_(self.prior_variance)
        return mean.T, variance.clamp_min_(MIN_VARIANCE).T
