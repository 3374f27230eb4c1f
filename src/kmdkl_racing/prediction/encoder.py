"""The encoder Phi of DKL (paper eq. 1): interaction windows z_{k-M+1..k} -> latent policy phi_k.

Multi-scale causal CNN after SimTS: a per-step causal block (kernel size 1, so each step is
transformed on its own), then parallel causal 1-D convolutions with kernel sizes 3, 5, 7, 9
whose outputs are averaged; the latent is the output at the last (current) step.

Because the first block is per-step and only the last output is used, the latent is a fixed
linear map of the hidden features of the last max(kernel_sizes) steps: the convolutions are
evaluated at that step only (`MultiScaleCausalEncoder._last_step_map`), and Algorithm 1 uses
the same map to encode a growing rollout one new step at a time instead of re-running the
whole window. With M = 10 and kernels up to 9 the oldest step of the window is not seen.
"""
from typing import Sequence, Tuple

import torch
import torch.nn.functional as F
from torch import nn


class PerStepBlock(nn.Module):
    """The causal block of kernel size 1: two position-wise layers with GELU and a residual projection."""

    def __init__(self, num_features: int, channels: int):
        super().__init__()
        self.first = nn.Linear(num_features, channels)
        self.second = nn.Linear(channels, channels)
        self.residual = nn.Linear(num_features, channels)

    def forward(self, z: torch.Tensor) -> torch.Tensor:
        """(..., num_features) -> (..., channels)."""
        return F.gelu(self.second(F.gelu(self.first(z)))) + self.residual(z)


class MultiScaleCausalEncoder(nn.Module):
    """(B, M, num_features) windows -> (B, latent_dim) latent policies."""

    def __init__(self, num_features: int = 10, channels: int = 50, latent_dim: int = 11,
                 kernel_sizes: Sequence[int] = (3, 5, 7, 9), history: int = 10):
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
        self.block = PerStepBlock(num_features, channels)
        self.convs = nn.ModuleList(nn.Conv1d(channels, latent_dim, k) for k in self.kernel_sizes)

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
