"""The one-step OV model of KM-DKL, DKL and GPR (paper Sec. IV-B): encoder + variational GP.

`GPDynamicsModel` maps normalised windows (B, M, 10) to a distribution over the normalised
one-step delta y (B, 4): a GPyTorch `ApproximateGP` with an independent multitask
variational strategy (one GP per output, each with its own Matern kernel, learned inducing
points and Cholesky variational distribution) on the encoder's latent, and a
`MultitaskGaussianLikelihood`. KM-DKL and DKL use the multi-scale causal CNN encoder; GPR
(Zhu et al.) uses the current z_k itself. KM-DKL also carries the metric kernels k_phi and
k_y of its training losses (`losses.py`).

Everything needed to rebuild a model lives in its `settings.GPArchitecture` (saved beside
the weights); the kind's `kinds.GPVariant`, given by the caller, picks the encoder and the
metric kernels. The inducing-point jitter is fixed in the architecture so that float32 and
float64 copies of a model, and the fast predictive of `fast.py`, compute the same thing.
"""
from typing import Optional

import gpytorch
import torch
from torch import nn

from .encoder import CurrentFeatures, MultiScaleCausalEncoder
from .features import NUM_FEATURES, NUM_TARGETS
from .kinds import GPVariant
from .settings import GPArchitecture


class IndependentVariationalGP(gpytorch.models.ApproximateGP):
    """One whitened SVGP per output, batched: Matern kernel with output scale, constant mean."""

    def __init__(self, inducing_points: torch.Tensor, nu: float, jitter: float):
        num_tasks, num_inducing = inducing_points.shape[:2]
        batch = torch.Size([num_tasks])
        distribution = gpytorch.variational.CholeskyVariationalDistribution(num_inducing, batch_shape=batch)
        base = gpytorch.variational.VariationalStrategy(self, inducing_points, distribution,
                                                        learn_inducing_locations=True, jitter_val=jitter)
        super().__init__(gpytorch.variational.IndependentMultitaskVariationalStrategy(base, num_tasks=num_tasks))
        self.mean_module = gpytorch.means.ConstantMean(batch_shape=batch)
        self.covar_module = gpytorch.kernels.ScaleKernel(gpytorch.kernels.MaternKernel(nu=nu, batch_shape=batch),
                                                         batch_shape=batch)

    def forward(self, x):
        return gpytorch.distributions.MultivariateNormal(self.mean_module(x), self.covar_module(x))


class GPDynamicsModel(nn.Module):
    """Normalised windows -> GP over the normalised one-step delta, of the kind whose `variant`
    it is (`kinds.KINDS[name].variant` of kmdkl, dkl or gpr)."""

    def __init__(self, variant: GPVariant, architecture: GPArchitecture,
                 initial_inducing: Optional[torch.Tensor] = None):
        super().__init__()
        if not isinstance(variant, GPVariant):
            raise ValueError("a GP model is built from its kind's GPVariant, got %r" % (variant,))
        self.variant = variant
        self.architecture = architecture
        if variant.window_encoder:
            self.encoder = MultiScaleCausalEncoder(NUM_FEATURES, architecture.channels, architecture.latent_dim,
                                                   architecture.kernel_sizes, architecture.history,
                                                   architecture.spectral_coefficient)
        else:
            self.encoder = CurrentFeatures(NUM_FEATURES)
        latent_dim = self.encoder.latent_dim
        shape = (NUM_TARGETS, architecture.inducing_points, latent_dim)
        if initial_inducing is None:
            initial_inducing = torch.zeros(shape)
        elif tuple(initial_inducing.shape) != shape:
            raise ValueError("initial inducing points have shape %s, expected %s"
                             % (tuple(initial_inducing.shape), shape))
        self.gp = IndependentVariationalGP(initial_inducing, architecture.nu, architecture.jitter)
        self.likelihood = gpytorch.likelihoods.MultitaskGaussianLikelihood(num_tasks=NUM_TARGETS)
        if variant.metric_losses:
            bounds = architecture.output_lengthscale_bounds
            constraint = gpytorch.constraints.Interval(*bounds) if bounds else None
            self.latent_kernel = gpytorch.kernels.MaternKernel(nu=architecture.nu)
            self.output_kernel = gpytorch.kernels.MaternKernel(nu=architecture.nu, lengthscale_constraint=constraint)

    @property
    def history_length(self) -> int:
        """Steps of history the model's input window holds: M for the encoder, 1 for GPR."""
        return self.architecture.history if self.variant.window_encoder else 1

    @property
    def uses_metric_losses(self) -> bool:
        return self.variant.metric_losses

    def initialise_inducing(self, windows: torch.Tensor) -> None:
        """Place every output's inducing points at the current encoder's latents of `windows` (m, M, 10)."""
        strategy = self.gp.variational_strategy.base_variational_strategy
        with torch.no_grad():
            latent = self.encoder(windows)
            if latent.shape != strategy.inducing_points.shape[1:]:
                raise ValueError("need %d windows to place the inducing points, got %d"
                                 % (strategy.inducing_points.shape[1], latent.shape[0]))
            strategy.inducing_points.copy_(latent.unsqueeze(0).expand_as(strategy.inducing_points))

    def forward(self, windows: torch.Tensor):
        """The latent GP f at the windows: a MultitaskMultivariateNormal over (B, 4)."""
        return self.gp(self.encoder(windows))

    def predictive(self, windows: torch.Tensor):
        """The predictive distribution of y (f plus the likelihood's noise)."""
        return self.likelihood(self(windows))

    def noise_variance(self) -> torch.Tensor:
        """(4,) observation noise of each output: task noise plus the shared noise."""
        return self.likelihood.task_noises + self.likelihood.noise
