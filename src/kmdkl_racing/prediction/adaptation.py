"""In-race adaptation of a one-step GP model from the OV's matured steps.

The trained model (KM-DKL, DKL, GPR) knows the opponents it was trained on. Against another
one its one-step predictive is wrong in a way that repeats (a cooperative OV gives way where an
aggressive one would block), and Algorithm 1 compounds that over the horizon. Every new
prediction's history already holds the OV's last step as the EV learnt it: the window that
ended one step ago and the delta the OV then made. That is one matured one-step observation per
prediction, 0.1 s after it was predicted (a step-12 prediction matures 1.2 s later, often after
the pass it was made for: the online recalibration cannot follow a short passing episode). The
adapter learns from these during the race:

- **Variance scale** (modes `scale` and `last_layer`): per output t, kappa_t is the running mean
  of the squared standardised residuals (observed - mean)^2 / var of the (corrected) one-step
  predictive, judged before each update (prequential), starting from `inflation_count`
  pseudo-observations at 1. The rollout then samples every step with kappa_t var_t.
  With `band` set, one kappa per context: the predictions made while the OV is 0 to 2 m ahead
  of the EV (the passing band, where the model's errors are largest) and the others; each
  matured step updates the kappa of the context it was predicted in (group-conditional, as
  Mondrian conformal prediction conditions its quantile).
- **Mean** (mode `last_layer` only): a Bayesian linear correction of the normalised one-step
  mean, r_t = phi^T w_t + noise with phi = [latent, 1] and w_t ~ N(0, prior^2 I) at the start
  of a race, each observation weighed by 1 / var_t; the predictive variance gains the
  correction's own uncertainty phi^T Sigma_t phi.
- **Memory**: precision, moment and kappa decay with time constant `memory` seconds towards the
  prior, so a policy switch is followed instead of averaged in.

The cost is fixed: per observation one D x D solve per output (D = latent + 1, 12 for KM-DKL;
`last_layer` only), per rollout step two small matmuls or a scaling. `reset` (a new race) and a
clock jump back restore the prior; a step whose time does not advance (the same history
predicted twice) is not learnt again.
"""
import math
from typing import Optional

import torch

from .settings import ADAPTATION_MODES, AdaptationSettings

DTYPE = torch.float64
OUT_OF_BAND, IN_BAND = 0, 1


class StepAdapter:
    """The variance scales (and with `correct_mean` the Bayesian linear mean correction) of a
    one-step predictive on [latent, 1], learnt in the race."""

    def __init__(self, latent_dim: int, tasks: int, settings: AdaptationSettings, dt: float, correct_mean: bool):
        problems = settings.problems()
        if problems:
            raise ValueError("; ".join(problems))
        self.settings = settings
        self.correct_mean = bool(correct_mean)
        self.dim = int(latent_dim) + 1
        self.tasks = int(tasks)
        self.dt = float(dt)
        self.prior_precision = 1.0 / settings.prior ** 2
        self.contexts = 2 if settings.band is not None else 1
        self.restarts = 0          # resets on a clock jump back
        self.reset()

    def reset(self) -> None:
        """The prior: no correction, the model's own variance."""
        eye = torch.eye(self.dim, dtype=DTYPE)
        self.precision = (self.prior_precision * eye).expand(self.tasks, self.dim, self.dim).clone()
        self.moment = torch.zeros(self.tasks, self.dim, dtype=DTYPE)
        self.weights = torch.zeros(self.tasks, self.dim, dtype=DTYPE)
        self.covariance = (eye / self.prior_precision).expand(self.tasks, self.dim, self.dim).clone()
        count = self.settings.inflation_count
        self.score_sum = torch.full((self.contexts, self.tasks), count, dtype=DTYPE)
        self.score_count = torch.full((self.contexts, self.tasks), count, dtype=DTYPE)
        self.observations = 0      # steps learnt since the last reset
        self.last_stamp = None

    @property
    def kappa(self) -> torch.Tensor:
        """(contexts, T) the variance scales: row IN_BAND the passing band's when `band` is set."""
        return self.score_sum / self.score_count

    def context(self, gap: float) -> int:
        """The context of a prediction made with the OV `gap` metres ahead of the EV along the track."""
        band = self.settings.band
        return IN_BAND if band is not None and band[0] <= gap <= band[1] else OUT_OF_BAND

    def adjust(self, latent: torch.Tensor, mean: torch.Tensor, variance: torch.Tensor, context: int = OUT_OF_BAND):
        """The adapted (mean, variance), both (B, T), of the model's one-step predictive at `latent` (B, D-1)."""
        if self.observations == 0:
            return mean, variance
        scaled = variance * self.kappa[context]
        if not self.correct_mean:
            return mean, scaled
        phi = self._features(latent)
        corrected = mean + phi @ self.weights.T
        return corrected, scaled + torch.einsum("bi,tij,bj->bt", phi, self.covariance, phi)

    def learn(self, stamp: float, latent: torch.Tensor, mean: torch.Tensor, variance: torch.Tensor,
              observed: torch.Tensor, context: int = OUT_OF_BAND) -> bool:
        """One matured step: the model's predictive (mean, variance: (T,)) at the window's `latent` (D-1,),
        the normalised delta the OV made (T,) and the context the step was predicted in, for the
        history at `stamp`. False: not learnt (the stamp did not advance, or it jumped back and
        the adapter restarted, or a value is not finite)."""
        if self.last_stamp is not None:
            if stamp < self.last_stamp - self.settings.restart_after:
                self.restarts += 1
                self.reset()
            elif stamp <= self.last_stamp:
                return False
        elapsed = self.dt if self.last_stamp is None else stamp - self.last_stamp
        self.last_stamp = float(stamp)
        # on Python floats: four torch reductions of a few numbers cost more than the rest of the update
        if not (all(map(math.isfinite, observed.tolist() + mean.tolist() + latent.reshape(-1).tolist()))
                and all(value > 0.0 for value in variance.tolist())):
            return False
        adjusted_mean, adjusted_variance = self.adjust(latent.reshape(1, -1), mean.reshape(1, -1),
                                                       variance.reshape(1, -1), context)
        keep = math.exp(-max(elapsed, 0.0) / self.settings.memory)
        count = self.settings.inflation_count
        self.score_sum.mul_(keep).add_((1.0 - keep) * count)
        self.score_count.mul_(keep).add_((1.0 - keep) * count)
        self.score_sum[context] += (observed - adjusted_mean[0]) ** 2 / adjusted_variance[0]
        self.score_count[context] += 1.0
        if self.correct_mean:
            self._update_correction(latent, observed - mean, variance, keep)
        self.observations += 1
        return True

    def _features(self, latent: torch.Tensor) -> torch.Tensor:
        return torch.cat([latent, torch.ones(latent.shape[0], 1, dtype=latent.dtype)], dim=1)

    def _update_correction(self, latent, residual, variance, keep: float) -> None:
        phi = self._features(latent.reshape(1, -1))[0]
        weight = 1.0 / variance
        eye = torch.eye(self.dim, dtype=DTYPE)
        self.precision = (keep * self.precision + (1.0 - keep) * self.prior_precision * eye
                          + weight[:, None, None] * torch.outer(phi, phi))
        self.moment = keep * self.moment + (weight * residual)[:, None] * phi
        factor = torch.linalg.cholesky(self.precision)
        self.weights = torch.cholesky_solve(self.moment.unsqueeze(-1), factor).squeeze(-1)
        self.covariance = torch.cholesky_inverse(factor)

    def status(self) -> dict:
        """What the diagnostics and the race log show of it."""
        return {"observations": self.observations, "restarts": self.restarts,
                "kappa": [[round(float(value), 4) for value in row] for row in self.kappa],
                "correction_norm": round(float(self.weights.norm()), 4)}


def make_adapter(mode: str, latent_dim: int, tasks: int, settings: Optional[AdaptationSettings],
                 dt: float) -> Optional[StepAdapter]:
    """The adapter of predictor option `adaptation` (None for "none")."""
    if mode not in ADAPTATION_MODES:
        raise ValueError("adaptation must be one of %s, got %r" % (", ".join(ADAPTATION_MODES), mode))
    if mode == "none":
        return None
    return StepAdapter(latent_dim, tasks, settings, dt, correct_mean=(mode == "last_layer"))
