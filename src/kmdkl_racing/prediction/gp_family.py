"""The GP family: KM-DKL, DKL and GPR, one-step `GPDynamicsModel`s rolled out by Algorithm 1.

Training (paper eq. 4) minimises the negative ELBO (`num_data` = training windows) on
mini-batches; a kind with metric losses (KM-DKL) adds w2 * L_dist + w3 * L_sense, computed
on the latent and the normalised targets. Adam has one learning-rate group per part
(encoder, GP hyperparameters, variational parameters, likelihood, metric kernels). The
validation NLL is the one-step predictive's. A fine-tune (`start`) continues from the parent's
network and keeps its normalisation; its ELBO's `num_data` adds the parent's training windows
(`start_windows`). The trained model is tested over the full
horizon twice, sampling y = f + noise and sampling f only.
"""
from dataclasses import replace

import gpytorch
import numpy as np
import torch

from .adaptation import make_adapter
from .dkl import GPDynamicsModel
from .features import NUM_TARGETS
from .fitting import Fit, fit, independent_nll, physical_metrics
from .kinds import ModelFamily, TrainedModel
from .loading import build_network, read_description
from .losses import distance_matching_loss, sensitivity_loss
from .normalization import Normalization
from .rollout import SampledRolloutPredictor
from .settings import GP_ARCHITECTURE_ADDED, GPArchitecture
from .storage import apply_state, load_model_files

EVALUATION_BATCH = 4096


def _gp_predictive(model: GPDynamicsModel, windows: torch.Tensor):
    """Normalised predictive mean and variance (B, 4) of y, in evaluation batches."""
    model.eval()
    means, variances = [], []
    with torch.no_grad():
        for chunk in torch.split(windows, EVALUATION_BATCH):
            distribution = model.predictive(chunk)
            means.append(distribution.mean.double().numpy())
            variances.append(distribution.variance.double().numpy())
    return np.concatenate(means), np.concatenate(variances)


class GPFamily(ModelFamily):

    def train(self, kind, data, split, settings, track, horizon, rng, progress, start=None, start_windows=0) -> Fit:
        train, validation, test = split
        if start is None:
            normalization = Normalization.fit(data.z[train], data.y[train])
        else:  # a fine-tune keeps its parent's normalisation, the units its weights were fitted in
            normalization = start.normalization
        z = torch.as_tensor(normalization.windows(data.z), dtype=torch.float32)
        y = torch.as_tensor(normalization.targets(data.y), dtype=torch.float32)
        if start is None:
            model = GPDynamicsModel(kind.variant, settings.architecture)
            count = model.architecture.inducing_points
            model.initialise_inducing(z[rng.choice(train, count, replace=len(train) < count)])
        else:  # the parent's encoder, inducing points, variational distribution and likelihood
            model = start.network
        rates = settings.learning_rates
        groups = [
            {"params": list(model.encoder.parameters()), "lr": rates.encoder,
             "weight_decay": settings.encoder_weight_decay},
            {"params": list(model.gp.hyperparameters()), "lr": rates.gp},
            {"params": list(model.gp.variational_parameters()), "lr": rates.variational},
            {"params": list(model.likelihood.parameters()), "lr": rates.likelihood},
        ]
        if model.uses_metric_losses:
            metric = list(model.latent_kernel.parameters()) + list(model.output_kernel.parameters())
            groups.append({"params": metric, "lr": rates.metric})
        optimizer = torch.optim.Adam([group for group in groups if group["params"]])
        # a fine-tune's ELBO counts the windows its parent was fitted to as well: with only the few new
        # ones, the KL term (which does not shrink with the data) would pull the variational distribution
        # back towards the prior within a few epochs and undo what the parent learnt
        elbo = gpytorch.mlls.VariationalELBO(model.likelihood, model.gp, num_data=len(train) + int(start_windows))
        weights = settings.losses

        def batch_loss(batch: np.ndarray) -> torch.Tensor:
            latent = model.encoder(z[batch])
            loss = -elbo(model.gp(latent), y[batch])
            if model.uses_metric_losses:
                loss = loss + weights.w2 * distance_matching_loss(latent, y[batch], model.latent_kernel,
                                                                  model.output_kernel)
                loss = loss + weights.w3 * sensitivity_loss(model.output_kernel.lengthscale,
                                                            model.latent_kernel.lengthscale, latent,
                                                            weights.w1, weights.alpha)
            return loss

        def validation_nll() -> float:
            mean, variance = _gp_predictive(model, z[validation])
            return float(independent_nll(mean, variance, y[validation].numpy()).mean())

        summary = fit(model, optimizer, train, settings, rng, batch_loss, validation_nll,
                      "%s %s" % ("train" if start is None else "fine-tune", kind.name), progress,
                      score_start=start is not None)
        mean, variance = _gp_predictive(model, z[test])
        one_step = physical_metrics(mean, variance, data.y[test], normalization.y_mean, normalization.y_std)
        return Fit(model, normalization, summary, one_step)

    def load(self, kind, directory):
        metadata, state = load_model_files(directory, kind.name)
        normalization, spec = read_description(directory, metadata, (NUM_TARGETS,))
        model = build_network(directory, metadata, GPArchitecture,
                              lambda architecture: GPDynamicsModel(kind.variant, architecture), GP_ARCHITECTURE_ADDED)
        apply_state(model, state, directory)
        return TrainedModel(model.eval(), normalization, spec), metadata

    def predictor(self, kind, track, model, options) -> SampledRolloutPredictor:
        adapter = make_adapter(options.adaptation, model.network.encoder.latent_dim, NUM_TARGETS,
                               options.adaptation_settings(), options.dt)
        return SampledRolloutPredictor(track, model.network, model.normalization, model.spec, kind.name,
                                       options.samples, options.horizon, options.dt, options.sample_noise,
                                       options.seed, adapter)

    def rollout_metrics(self, kind, track, model, options, evaluate):
        metrics = {}
        for sample_noise in (True, False):
            predictor = self.predictor(kind, track, model, replace(options, sample_noise=sample_noise))
            metrics["horizon_sample_y" if sample_noise else "horizon_sample_f"] = evaluate(predictor)
        metrics["horizon"] = metrics["horizon_sample_y" if options.sample_noise else "horizon_sample_f"]
        return metrics


GP_FAMILY = GPFamily()
