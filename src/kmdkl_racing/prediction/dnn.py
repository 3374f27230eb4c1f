"""The DNN baseline (MultiPath++-style, Varadarajan et al. 2022, adapted as in the paper's Sec. V).

Input: the same interaction window z_{k-M+1..k} as DKL. A history encoder (LSTM over the
window) is context-gated by an encoding of the current step (MultiPath++'s context gating:
element-wise product of the two), and an MLP head outputs, for each of the N steps, the
mean and log-variance of the OV's Frenet displacement c(k+n) - c(k) (s wrapped). Trained
with the Gaussian negative log-likelihood; the predictor samples the per-step Gaussians
Q times and summarises them by eq. (5), like Algorithm 1's output. Several OVs
(`base.predict_batch`) go through the network as one batch of windows, each OV's samples drawn
from its own generator.
"""
import hashlib
from typing import List, Optional, Sequence

import numpy as np
import torch
from torch import nn

from ..track import Track
from ..trajectory import TrajectoryDistribution
from .base import InteractionHistory, LearnedPredictor, distribution_from_samples
from .features import NUM_FEATURES, NUM_TARGETS, FeatureSpec, apply_targets
from .normalization import Normalization
from .settings import DNNArchitecture


class MultiPathDNN(nn.Module):
    """Normalised windows (B, M, 10) -> normalised displacement mean and log-variance, each (B, N, 4)."""

    def __init__(self, architecture: DNNArchitecture):
        super().__init__()
        self.architecture = architecture
        hidden = architecture.hidden
        self.horizon = architecture.horizon
        self.history_encoder = nn.LSTM(NUM_FEATURES, hidden, batch_first=True)
        self.current_encoder = nn.Sequential(nn.Linear(NUM_FEATURES, hidden), nn.ReLU(), nn.Linear(hidden, hidden))
        self.head = nn.Sequential(nn.Linear(2 * hidden, 2 * hidden), nn.ReLU(),
                                  nn.Linear(2 * hidden, 2 * self.horizon * NUM_TARGETS))

    @property
    def history_length(self) -> int:
        return self.architecture.history

    def forward(self, windows: torch.Tensor):
        _, (state, _) = self.history_encoder(windows)
        history = state[-1]
        current = self.current_encoder(windows[:, -1, :])
        output = self.head(torch.cat([history * current, current], dim=-1))
        mean, log_variance = output.reshape(-1, 2, self.horizon, NUM_TARGETS).unbind(dim=1)
        return mean, log_variance


def gaussian_nll_loss(mean: torch.Tensor, log_variance: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """The training loss: mean over all entries of the Gaussian negative log-likelihood (with the constant).

    In torch, for the gradient; the metrics in physical units use `kmdkl_racing.metrics`."""
    return 0.5 * (np.log(2.0 * np.pi) + log_variance + (target - mean) ** 2 * torch.exp(-log_variance)).mean()


class DNNPredictor(LearnedPredictor):
    """Samples the DNN's per-step Gaussians Q times; mean and covariance by eq. (5)."""

    name = "dnn"

    def __init__(self, track: Track, model: MultiPathDNN, normalization: Normalization, spec: FeatureSpec,
                 samples: int = 25, horizon: int = 12, dt: float = 0.1, seed: Optional[int] = 0):
        super().__init__(track, model, normalization, spec, samples, horizon, dt, seed)
        if self.horizon > model.horizon:
            raise ValueError("the DNN predicts %d steps; %d were asked for" % (model.horizon, self.horizon))
        digest = hashlib.sha256()
        for name, value in sorted(model.state_dict().items()):
            digest.update(name.encode())
            digest.update(value.detach().numpy().tobytes())
        for value in (normalization.z_mean, normalization.z_std, normalization.y_mean, normalization.y_std):
            digest.update(np.asarray(value, dtype=float).tobytes())
        self._batch_key = ("dnn", digest.hexdigest(), self.samples, self.horizon, self.dt, id(track))

    @property
    def batch_key(self):
        """Equal for predictors of the same weights, normalisation, samples, horizon and track."""
        return self._batch_key

    def displacement(self, history: InteractionHistory):
        """Mean and variance (N, 4) of c(k+n) - c(k) in physical units."""
        means, variances = self._displacements([self._recent(history)[2]])
        return means[0], variances[0]

    def _displacements(self, z_windows):
        """Means and variances (B, N, 4) of the displacement for the z windows (M, 10), in one pass."""
        windows = np.stack([self.normalization.windows(z) for z in z_windows])
        with torch.inference_mode():
            mean, log_variance = self.model(torch.as_tensor(windows, dtype=torch.float32))
        scale = self.normalization.y_std[:self.horizon]
        mean = mean[:, :self.horizon].double().numpy() * scale + self.normalization.y_mean[:self.horizon]
        variance = np.exp(log_variance[:, :self.horizon].double().numpy()) * scale ** 2
        return mean, variance

    def predict(self, history: InteractionHistory) -> TrajectoryDistribution:
        return self.predict_many([self], [history])[0]

    def predict_many(self, predictors: Sequence["DNNPredictor"], histories: Sequence[InteractionHistory]
                     ) -> List[TrajectoryDistribution]:
        """Each predictor's prediction of its history, the windows through this one's network at
        once (their `batch_key`s equal), each drawing its samples from its own generator."""
        means, variances = self._displacements([predictor._recent(history)[2]
                                                for predictor, history in zip(predictors, histories)])
        predictions = []
        for predictor, history, mean, variance in zip(predictors, histories, means, variances):
            draws = mean + np.sqrt(variance) * predictor.rng.standard_normal((self.samples,) + mean.shape)
            ov_now = np.asarray(history.ov_frenet, dtype=float)[-1]
            samples = apply_targets(self.track, ov_now, draws)
            predictions.append(distribution_from_samples(self.track, self.name, history.stamp, self.dt, samples))
        return predictions
