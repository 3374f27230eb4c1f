"""The encoder Phi of DKL (paper eq. 1): interaction windows z_{k-M+1..k} -> latent policy phi_k.

Multi-scale causal CNN after SimTS: a per-step causal block (kernel size 1, so each step is
transformed on its own), then parallel causal 1-D convolutions with kernel sizes 3, 5, 7, 9
whose outputs are averaged; the latent is the output at the last (current) step.

Because the first block is per-step and only the last output is used, the latent is a fixed
linear map of the hidden features of the last max(kernel_sizes) steps: the convolutions are
evaluated at that step only (`MultiScaleCausalEncoder._last_step_map`), and Algorithm 1 uses
the same map to encode a growing rollout one new step at a time instead of re-running the
whole window. With M = 10 and kernels up to 9 the oldest step of the window is not seen.

**Distance-aware variant** (`spectral_coefficient` set; after DUE, van Amersfoort et al. 2021,
and SNGP, Liu et al. 2020). A GP on a learned latent can only grow its variance for behaviour it
never saw if that behaviour lands far from the training latents; an unconstrained encoder may
map it right onto them (feature collapse) and the GP is then confidently wrong. So: the per-step
block's two layers and the convolutions are spectrally normalised (soft: W / max(1, sigma(W) / c),
sigma by power iteration), bounding how much the encoder can stretch its input, and the
residual projection is semi-orthogonal (an isometry of the 10 features into the channels), so
that h(z) = f(z) + Q z with Lip(f) <= 1.13 c^2 keeps ||h(a) - h(b)|| >= (1 - 1.13 c^2) ||a - b||:
different interaction states stay apart in the per-step features. The final 9 x C -> L map cannot
keep every distance (it reduces dimension), but it is Lipschitz-bounded too. In eval mode the
stored power-iteration vectors are used, so a trained model is deterministic and the fast
predictive (`fast.py`) reads the normalised weights as plain matrices.
"""
from typing import Optional, Sequence, Tuple

import torch
import torch.nn.functional as F
from torch import nn
from torch.nn.utils import parametrize
from torch.nn.utils.parametrizations import orthogonal


class SoftSpectralNorm(nn.Module):
    """Parametrization W -> W / max(1, sigma(W) / coefficient), sigma by one power iteration per
    training forward pass (the vectors kept as buffers: eval mode reuses them)."""

    def __init__(self, weight: torch.Tensor, coefficient: float):
        super().__init__()
        if not coefficient > 0.0:
            raise ValueError("spectral coefficient must be > 0, got %r" % coefficient)
        self.coefficient = float(coefficient)
        matrix = weight.detach().reshape(weight.shape[0], -1)
        generator = torch.Generator().manual_seed(0)
        u = torch.randn(matrix.shape[0], generator=generator, dtype=matrix.dtype)
        self.register_buffer("u", F.normalize(u, dim=0))
        self.register_buffer("v", F.normalize(matrix.T @ self.u, dim=0))

    def forward(self, weight: torch.Tensor) -> torch.Tensor:
        matrix = weight.reshape(weight.shape[0], -1)
        if self.training:
            with torch.no_grad():
                self.v.copy_(F.normalize(matrix.T @ self.u, dim=0))
                self.u.copy_(F.normalize(matrix @ self.v, dim=0))
        sigma = torch.dot(self.u.to(matrix.dtype), matrix @ self.v.to(matrix.dtype))
        return weight / torch.clamp(sigma / self.coefficient, min=1.0)


def spectrally_normalised(module: nn.Module, coefficient: Optional[float]) -> nn.Module:
    """`module` with its weight softly spectrally normalised at `coefficient` (None: as it is)."""
    if coefficient is not None:
        parametrize.register_parametrization(module, "weight", SoftSpectralNorm(module.weight, coefficient))
    return module


class PerStepBlock(nn.Module):
    """The causal block of kernel size 1: two position-wise layers with GELU and a residual projection
    (distance-aware: the layers spectrally normalised, the projection semi-orthogonal)."""

    def __init__(self, num_features: int, channels: int, spectral_coefficient: Optional[float] = None):
        super().__init__()
        self.first = spectrally_normalised(nn.Linear(num_features, channels), spectral_coefficient)
        self.second = spectrally_normalised(nn.Linear(channels, channels), spectral_coefficient)
        self.residual = nn.Linear(num_features, channels)
        if spectral_coefficient is not None:
            orthogonal(self.residual)

    def forward(self, z: torch.Tensor) -> torch.Tensor:
        """(..., num_features) -> (..., channels)."""
        return F.gelu(self.second(F.gelu(self.first(z)))) + self.residual(z)


class MultiScaleCausalEncoder(nn.Module):
    """(B, M, num_features) windows -> (B, latent_dim) latent policies."""

    def __init__(self, num_features: int = 10, channels: int = 50, latent_dim: int = 11,
                 kernel_sizes: Sequence[int] = (3, 5, 7, 9), history: int = 10,
                 spectral_coefficient: Optional[float] = None):
        super().__init__()
        self.kernel_sizes = tuple(int(k) for k in kernel_sizes)
        if not self.kernel_sizes or min(self.kernel_sizes) < 1:
            raise ValueError("kernel sizes must be positive, got %s" % (kernel_sizes,))
        if max(self.kernel_sizes) > history:
            raise ValueError("the largest kernel (%d) must not reach past the history of %d steps"
                             % (max(self.kernel_sizes), history))
        self.history = int(history)
        self.channels = int(channels)
        self.latent_dim = int(latent_dim)
        self.spectral_coefficient = spectral_coefficient
        self.block = PerStepBlock(num_features, channels, spectral_coefficient)
        self.convs = nn.ModuleList(spectrally_normalised(nn.Conv1d(channels, latent_dim, k), spectral_coefficient)
                                   for k in self.kernel_sizes)

    @property
    def receptive_field(self) -> int:
        """How many of the most recent steps the latent depends on."""
        return max(self.kernel_sizes)

    def forward(self, windows: torch.Tensor) -> torch.Tensor:
        hidden = self.block(windows)[:, -self.receptive_field:, :]  # (B, K, C), the steps the latent sees
        weight, bias = self._last_step_map()
        return torch.addmm(bias, hidden.reshape(hidden.shape[0], -1), weight)

    def _last_step_map(self, dtype=None) -> Tuple[torch.Tensor, torch.Tensor]:
        """The causal convolutions, averaged, evaluated at the last step only: one linear map.

        Tap j of a kernel of size k multiplies step (last - (k - 1) + j); the latent is the
        only output used, so computing the full output sequence (and its backward pass, slow
        in small convolutions) would be wasted. Returns (weight (K * C, L), bias (L,)) for
        hidden steps ordered oldest first, K = receptive_field; combined in `dtype` if given.
        """
        span = self.receptive_field
        taps = [F.pad(conv.weight.to(dtype), (span - k, 0)) for k, conv in zip(self.kernel_sizes, self.convs)]
        weight = torch.stack(taps).mean(dim=0).permute(2, 1, 0).reshape(span * self.channels, self.latent_dim)
        bias = torch.stack([conv.bias.to(dtype) for conv in self.convs]).mean(dim=0)
        return weight, bias

    def last_step_weights(self, dtype=torch.float64) -> Tuple[torch.Tensor, torch.Tensor]:
        """`_last_step_map` detached and in `dtype`, for the fast predictive of Algorithm 1.

        latent = hidden[:, -K:, :].reshape(B, K * C) @ weight + bias, with hidden the
        per-step block's output ordered oldest first.
        """
        with torch.no_grad():
            weight, bias = self._last_step_map(dtype)
        return weight.contiguous(), bias


class CurrentFeatures(nn.Module):
    """The GPR baseline's 'encoder': the current z_k only (Zhu et al. 2023), no learned transform."""

    def __init__(self, num_features: int = 10):
        super().__init__()
        self.latent_dim = int(num_features)

    @property
    def receptive_field(self) -> int:
        return 1

    def forward(self, windows: torch.Tensor) -> torch.Tensor:
        return windows[:, -1, :]
