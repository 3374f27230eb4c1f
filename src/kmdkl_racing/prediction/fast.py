"""A precomputed float64 copy of a trained `GPDynamicsModel`'s predictive, for Algorithm 1.

GPyTorch's generic predictive re-derives the inducing-point terms and builds lazy operators
on every call. Between predictions nothing about the model changes, so this class solves
once, in float64:

    L L^T = K_ZZ + jitter I,   alpha = L^-T m,   B = L^-T (S - I) L^-1     (per output)

after which the whitened variational predictive of a batch of latents x is

    mean(x) = mu + K_xZ alpha,    var_f(x) = k(x, x) + jitter + rowsum((K_xZ B) * K_xZ),

and var_y = var_f + noise. float64 keeps the cancellation in var_f accurate (B has entries
of order 1/jitter). The encoder is split the same way: the per-step block runs once on each
new step, and the multi-scale convolutions at the last step are one matmul over a buffer of
hidden steps (`encoder.MultiScaleCausalEncoder.last_step_weights`). `tests` check both
against GPyTorch's own predictive.
"""
import copy
import math

import torch
import torch.nn.functional as F

from .dkl import GPDynamicsModel
from .encoder import MultiScaleCausalEncoder

DTYPE = torch.float64
MIN_VARIANCE = 1e-10  # gpytorch.settings.min_variance for float64


def _matern(distance: torch.Tensor, nu: float) -> torch.Tensor:
    if nu == 0.5:
        return torch.exp(-distance)
    scaled = math.sqrt(2.0 * nu) * distance
    if nu == 1.5:
        return (1.0 + scaled) * torch.exp(-scaled)
    if nu == 2.5:
        return (1.0 + scaled + scaled * scaled / 3.0) * torch.exp(-scaled)
    raise ValueError("Matern nu must be 0.5, 1.5 or 2.5, got %r" % nu)


class FastPredictive:
    """Batched one-step predictive of a trained model with every constant term precomputed."""

    def __init__(self, model: GPDynamicsModel):
        # constraint transforms (softplus) applied in float64 too: copy first, then read
        model = copy.deepcopy(model).to(DTYPE)
        with torch.no_grad():
            self._init_encoder(model)
            self._init_gp(model)

    def _init_encoder(self, model: GPDynamicsModel) -> None:
        encoder = model.encoder
        self.receptive_field = encoder.receptive_field
        self.has_block = isinstance(encoder, MultiScaleCausalEncoder)
        if self.has_block:
            block = encoder.block
            self.block = [(layer.weight.detach().T.contiguous(), layer.bias.detach())
                          for layer in (block.first, block.second, block.residual)]
            self.latent_weight, self.latent_bias = encoder.last_step_weights(DTYPE)
            self.hidden_size = encoder.channels
        else:
            self.hidden_size = encoder.latent_dim

    def _init_gp(self, model: GPDynamicsModel) -> None:
        gp = model.gp
        strategy = gp.variational_strategy.base_variational_strategy
        distribution = strategy._variational_distribution
        if not bool(strategy.variational_params_initialized.item()):
            raise ValueError("the model's variational distribution was never initialised (train or load it first)")
        self.nu = float(gp.covar_module.base_kernel.nu)
        self.jitter = float(strategy.jitter_val)
        lengthscale = gp.covar_module.base_kernel.lengthscale.detach().reshape(-1, 1, 1)
        self.outputscale = gp.covar_module.outputscale.detach().reshape(-1)
        self.constant_mean = gp.mean_module.constant.detach().reshape(-1)
        self.lengthscale = lengthscale
        self.scaled_inducing = strategy.inducing_points.detach() / lengthscale  # (T, m, D)
        self.inducing_sq_norm = (self.scaled_inducing ** 2).sum(-1).unsqueeze(1)  # (T, 1, m)
        tasks, count = self.scaled_inducing.shape[:2]
        eye = torch.eye(count, dtype=DTYPE).expand(tasks, count, count)
        k_zz = self._kernel(self.scaled_inducing) + self.jitter * eye
        chol = torch.linalg.cholesky(k_zz)
        inv_chol = torch.linalg.solve_triangular(chol, eye, upper=False)  # L^-1
        mean = distribution.variational_mean.detach()
        root = torch.tril(distribution.chol_variational_covar.detach())
        middle = root @ root.transpose(-1, -2) - eye  # S - I
        self.alpha = (inv_chol.transpose(-1, -2) @ mean.unsqueeze(-1))  # (T, m, 1)
        self.middle = inv_chol.transpose(-1, -2) @ middle @ inv_chol  # (T, m, m)
        self.noise = model.noise_variance().detach().reshape(-1)

    def _kernel(self, scaled_x: torch.Tensor) -> torch.Tensor:
        """outputscale * Matern between scaled points (T, B, D) and the scaled inducing points -> (T, B, m)."""
        squared = torch.baddbmm(self.inducing_sq_norm, scaled_x, self.scaled_inducing.transpose(-1, -2), alpha=-2.0)
        squared = squared + (scaled_x ** 2).sum(-1, keepdim=True)
        distance = squared.clamp_min(1e-30).sqrt()
        return self.outputscale.reshape(-1, 1, 1) * _matern(distance, self.nu)

    def hidden(self, z: torch.Tensor) -> torch.Tensor:
        """Per-step block on normalised features (B, 10) -> (B, hidden_size)."""
        if not self.has_block:
            return z
        (w1, b1), (w2, b2), (wr, br) = self.block
        inner = F.gelu(torch.addmm(b1, z, w1))
        return F.gelu(torch.addmm(b2, inner, w2)) + torch.addmm(br, z, wr)

    def latent(self, hidden_window: torch.Tensor) -> torch.Tensor:
        """(B, receptive_field, hidden_size) hidden steps, oldest first -> (B, latent_dim)."""
        if not self.has_block:
            return hidden_window[:, -1, :]
        flat = hidden_window.reshape(hidden_window.shape[0], -1)
        return torch.addmm(self.latent_bias, flat, self.latent_weight)

    def predict(self, latent: torch.Tensor):
        """Mean (B, T) and latent variance var_f (B, T) of the normalised outputs."""
        scaled = latent.unsqueeze(0) / self.lengthscale  # (T, B, D)
        k_xz = self._kernel(scaled)
        mean = torch.bmm(k_xz, self.alpha).squeeze(-1) + self.constant_mean.reshape(-1, 1)
        variance = (torch.bmm(k_xz, self.middle) * k_xz).sum(-1)
        variance = variance + (self.outputscale + self.jitter).reshape(-1, 1)
        return mean.T, variance.clamp_min(MIN_VARIANCE).T

    def predict_windows(self, windows: torch.Tensor):
        """Mean and var_f for whole normalised windows (B, M, 10), for tests and evaluation."""
        batch, steps = windows.shape[:2]
        hidden = self.hidden(windows.to(DTYPE).reshape(batch * steps, -1)).reshape(batch, steps, -1)
        return self.predict(self.latent(hidden[:, steps - self.receptive_field:, :]))
