"""The encoder Phi of DKL (paper eq. 1): interaction windows z_{k-M+1..k} -> latent policy phi_k.

Multi-scale causal CNN after SimTS: a per-step causal block (kernel size 1, so each step is
transformed on its own), then parallel causal 1-D convolutions with kernel sizes 3, 5, 7, 9
whose outputs are averaged; the latent is the output at the last (current) step.

Because the first block is per-step and only the last output is used, the latent is a fixed
linear map of the hidden features of the last max(kernel_sizes) steps
(`MultiScaleCausalEncoder.last_step_weights`): Algorithm 1 uses that to encode a growing
rollout one new step at a time instead of re-running the whole window.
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
        hidden = self.block(windows).transpose(1, 2)  # (B, C, M)
        outputs = [conv(F.pad(hidden, (k - 1, 0)))[..., -1] for k, conv in zip(self.kernel_sizes, self.convs)]
        return torch.stack(outputs).mean(dim=0)

    def last_step_weights(self, dtype=torch.float64) -> Tuple[torch.Tensor, torch.Tensor]:
        """The averaged convolutions at the last step as one linear map, summed in `dtype`.

        Returns (weight (K * C, L), bias (L,)) with K = receptive_field, such that
        latent = hidden[:, -K:, :].reshape(B, K * C) @ weight + bias, hidden being the
        per-step block's output ordered oldest first.
        """
        span = self.receptive_field
        weight = torch.zeros(self.latent_dim, span, self.channels, dtype=dtype)
        bias = torch.zeros(self.latent_dim, dtype=dtype)
        for k, conv in zip(self.kernel_sizes, self.convs):
            # conv.weight (L, C, k): tap j multiplies step (last - (k - 1) + j)
            weight[:, span - k:, :] += conv.weight.detach().to(dtype).permute(0, 2, 1)
            bias += conv.bias.detach().to(dtype)
        count = len(self.convs)
        return (weight / count).reshape(self.latent_dim, span * self.channels).T.contiguous(), bias / count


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
