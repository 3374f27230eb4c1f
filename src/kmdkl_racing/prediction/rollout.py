"""Algorithm 1: sampling-based multi-step prediction with a one-step GP model (KM-DKL, DKL, GPR).

Q sample trajectories start from the OV's current Frenet state and interaction window. At
each of the N steps ONE batched encoder + GP evaluation gives every sample's one-step
predictive; a delta y is drawn per sample, added to its state (s wrapped at the lap), and
the sample's next z is built by `features.interaction_features` from its rolled absolute
state (so the curvature is looked up at the sample's own s, not at its delta) and the EV's
planned state at that step. Mean and covariance follow eq. (5) (`base.distribution_from_samples`).

Several OVs (`predict_many`, through `base.predict_batch`): predictors of the same model (equal
`batch_key`) roll out their B histories together, B x Q rows in each step's one encoder + GP
evaluation (`twin` makes another OV's predictor on the same model and engine). Each keeps its own
generator, adaptation and recalibration, and each row's numbers depend on its own sample only, so
an OV's prediction in a batch is the one it gets alone up to the BLAS's rounding of a larger
matrix product.

What is sampled: by default the predictive y = f + noise (`sample_noise: true`), as in the
paper's Algorithm 1, whose variance it describes as epistemic plus aleatoric. In this
project the likelihood noise is not sensor noise (the datasets hold the simulator's true
states) but the part of the OV's one-step motion the latent cannot explain, i.e. real
spread of future positions; leaving it out (`sample_noise: false`, the original code's
choice) samples only the GP's epistemic uncertainty and gives narrower ellipses.

Without an EV plan in the history the EV is assumed to hold its speed along the track and
its lateral offset and heading error (a logged warning says so).
"""
import copy
import logging
from typing import List, NamedTuple, Optional, Sequence

import numpy as np
import torch

from ..track import Track
from ..trajectory import TrajectoryDistribution
from .base import InteractionHistory, LearnedPredictor, distribution_from_samples
from .dkl import GPDynamicsModel
from .fast import DTYPE, FastPredictive
from .adaptation import StepAdapter
from .features import NUM_TARGETS, FeatureSpec, apply_targets, interaction_features, one_step_targets
from .normalization import Normalization

LOG = logging.getLogger(__name__)


def constant_speed_plan(track: Track, ev_now, horizon: int, dt: float) -> np.ndarray:
    """The EV's Frenet states at steps 1..horizon if it holds speed, offset and heading error."""
    ev_now = np.asarray(ev_now, dtype=float)
    plan = np.tile(ev_now, (horizon, 1))
    plan[:, 0] = track.wrap(ev_now[0] + max(ev_now[3], 0.0) * dt * np.arange(1, horizon + 1))
    return plan


class _Member(NamedTuple):
    """One history of a rollout: its predictor (whose adapter adjusts its rows), the recent OV and EV
    states (M, 4), their z, the EV's plan and the prediction's adaptation context."""

    predictor: "SampledRolloutPredictor"
    ov: np.ndarray
    ev: np.ndarray
    z_history: np.ndarray
    plan: np.ndarray
    context: int


class _FastEngine:
    """G groups (histories) of Q rollouts at once on the precomputed predictive; hidden steps kept
    in a buffer preallocated per number of groups.

    `first` keeps the first step's (latent, mean, variance) of the last rollout, a row per group:
    the predictive at the window ending now, which the adapter learns from one prediction later."""

    def __init__(self, fast: FastPredictive, count: int, horizon: int):
        self.fast = fast
        self.span = fast.receptive_field
        self.count = count
        self.horizon = horizon
        self.buffers = {}
        self.buffer = None
        self.step = 0
        self.first = None

    def start(self, z_histories: Sequence[np.ndarray]) -> None:
        groups, hidden_size = len(z_histories), self.fast.hidden_size
        if groups not in self.buffers:
            self.buffers[groups] = torch.zeros(groups * self.count, self.span + self.horizon, hidden_size, dtype=DTYPE)
        self.buffer = self.buffers[groups]
        recent = np.concatenate([z_history[-self.span:] for z_history in z_histories])
        hidden = self.fast.hidden(torch.from_numpy(np.ascontiguousarray(recent, dtype=float)))
        self.buffer.view(groups, self.count, -1, hidden_size)[:, :, :self.span] = hidden.view(groups, 1, self.span, -1)
        self.step = 0

    def predict(self, with_noise: bool, with_latent: bool):
        """(latent, mean, variance) of every sample's one-step predictive, torch (rows, .): G rows at
        the first step, G x Q after it (the latent is computed on the way, whatever `with_latent`)."""
        window = self.buffer[:, self.step:self.step + self.span]
        if self.step == 0:  # every sample of a group still has its group's window: evaluate it once
            window = window[::self.count]
        latent = self.fast.latent(window)
        mean, variance = self.fast.predict(latent)
        if with_noise:
            variance = variance + self.fast.noise
        if self.step == 0:
            self.first = (latent, mean, variance)
        return latent, mean, variance

    def push(self, z: np.ndarray) -> None:
        self.buffer[:, self.span + self.step] = self.fast.hidden(torch.from_numpy(np.ascontiguousarray(z, dtype=float)))
        self.step += 1


class _GPyTorchEngine:
    """The reference: GPyTorch's generic predictive on whole windows."""

    def __init__(self, model: GPDynamicsModel, normalization: Normalization, count: int):
        self.model = model
        self.normalization = normalization
        self.count = count
        self.dtype = next(model.parameters()).dtype
        self.windows = None

    def start(self, z_histories: Sequence[np.ndarray]) -> None:
        self.windows = torch.cat([
            torch.as_tensor(self.normalization.windows(z_history), dtype=self.dtype).unsqueeze(0).repeat(self.count, 1, 1)
            for z_history in z_histories])

    def predict(self, with_noise: bool, with_latent: bool):
        """(latent or None, mean, variance) of every sample's one-step predictive; the latent (an
        encoder pass of its own here) only `with_latent`."""
        with torch.no_grad():
            distribution = self.model.predictive(self.windows) if with_noise else self.model(self.windows)
            latent = self.model.encoder(self.windows).double() if with_latent else None
            return latent, distribution.mean.double(), distribution.variance.double()

    def push(self, z: np.ndarray) -> None:
        new = torch.as_tensor(self.normalization.windows(z), dtype=self.dtype).unsqueeze(1)
        self.windows = torch.cat([self.windows[:, 1:], new], dim=1)


class SampledRolloutPredictor(LearnedPredictor):
    """Algorithm 1 around a trained `GPDynamicsModel` (name: "kmdkl", "dkl" or "gpr")."""

    def __init__(self, track: Track, model: GPDynamicsModel, normalization: Normalization, spec: FeatureSpec,
                 name: str, samples: int = 25, horizon: int = 12, dt: float = 0.1, sample_noise: bool = True,
                 seed: Optional[int] = 0, adapter: Optional[StepAdapter] = None):
        self.name = name
        super().__init__(track, model, normalization, spec, samples, horizon, dt, seed)
        self.sample_noise = bool(sample_noise)
        self._engine = _FastEngine(FastPredictive(self.model, normalization), self.samples, self.horizon)
        self.adapter = adapter
        self._warned_no_plan = False
        self._last_window = None  # (OV rows, EV rows, its row of engine.first) of the last fast rollout
        self._batch_key = ("rollout", self._engine.fast.fingerprint(), self.samples, self.horizon, self.dt,
                           self.sample_noise, spec.lookahead, normalization.y_mean.tobytes(),
                           normalization.y_std.tobytes(), id(track))

    @property
    def batch_key(self):
        """Equal for predictors of the same model, samples, horizon and track: what `predict_many` needs."""
        return self._batch_key

    @property
    def history_length(self) -> int:
        """The model's window, and with adaptation one step more: the step it learns from."""
        own = self.model.history_length
        return own if self.adapter is None else max(own, self._engine.span + 1)

    def reset(self, seed: Optional[int] = None) -> None:
        super().reset(seed)
        if self.adapter is not None:
            self.adapter.reset()

    def twin(self) -> "SampledRolloutPredictor":
        """Another OV's predictor on this model and engine (`base.Predictor.twin`): its own generator and
        adaptation, both at their start, and no window of a last rollout."""
        twin = copy.copy(self)
        twin.adapter = copy.deepcopy(self.adapter)  # before reset: the copy's reset must not restart ours
        twin._last_window = None
        twin.reset()
        return twin

    def adaptation_status(self) -> Optional[dict]:
        """The in-race adaptation's state (`adaptation.StepAdapter.status`), None when off."""
        return None if self.adapter is None else self.adapter.status()

    def predict(self, history: InteractionHistory) -> TrajectoryDistribution:
        return self.predict_many([self], [history])[0]

    def predict_many(self, predictors: Sequence["SampledRolloutPredictor"],
                     histories: Sequence[InteractionHistory]) -> List[TrajectoryDistribution]:
        """Each predictor's prediction of its history, all rolled out together on this one's engine
        (their `batch_key`s equal, `base.predict_batch` checks): each learns its last step and draws
        its samples' noise from its own generator, as `predict` alone does."""
        members, draws = [], []
        for predictor, history in zip(predictors, histories):
            if predictor.adapter is not None:
                with torch.inference_mode():
                    predictor._learn_last_step(history)
            draws.append(predictor.rng.standard_normal((self.horizon, self.samples, NUM_TARGETS)))
            members.append(predictor._member(history))
        with torch.inference_mode():
            trajectories = self._rollout(self._engine, members, draws)
        for index, member in enumerate(members):
            if member.predictor.adapter is not None:
                member.predictor._keep_window(member, tuple(value[index:index + 1] for value in self._engine.first))
        return [distribution_from_samples(predictor.track, predictor.name, history.stamp, predictor.dt, samples)
                for predictor, history, samples in zip(predictors, histories, trajectories)]

    def sample(self, history: InteractionHistory, standard_normal: np.ndarray, path: str = "fast") -> np.ndarray:
        """(Q, N, 4) sampled Frenet trajectories for the given standard normal draws (N, Q, 4).

        path "fast" (what `predict` uses) batches the Q samples through the precomputed
        predictive; "gpytorch" batches them through GPyTorch's generic predictive; and
        "per_sample" runs each sample on its own through GPyTorch (the naive loop the
        benchmark compares against). All three give the same trajectories.
        """
        count = standard_normal.shape[1]
        if path == "per_sample":
            member = self._member(history)
            return np.concatenate([
                self._rollout(_GPyTorchEngine(self.model, self.normalization, 1), [member],
                              [standard_normal[:, index:index + 1]])[0] for index in range(count)])
        if path == "gpytorch":
            return self._rollout(_GPyTorchEngine(self.model, self.normalization, count), [self._member(history)],
                                 [standard_normal])[0]
        if path != "fast":
            raise ValueError("path must be 'fast', 'gpytorch' or 'per_sample', got %r" % path)
        if count != self.samples:
            raise ValueError("draws for %d samples given; this predictor rolls out %d" % (count, self.samples))
        member = self._member(history)
        with torch.inference_mode():
            trajectories = self._rollout(self._engine, [member], [standard_normal])[0]
        if self.adapter is not None:
            self._keep_window(member, self._engine.first)
        return trajectories

    def _keep_window(self, member: _Member, first) -> None:
        """Keep the window a fast rollout started from and its first step's (latent, mean, variance)
        (one row), for `_learn_last_step` one prediction later."""
        span = self._engine.span
        self._last_window = (member.ov[-span:].copy(), member.ev[-span:].copy(), first)

    def _learn_last_step(self, history: InteractionHistory) -> bool:
        """Feed the adapter the OV's last step of `history`: the window that ended one step ago,
        the model's predictive there and the normalised delta the OV then made. When the last
        prediction's window is that window (the history moved on by one step), its first step's
        predictive is the one wanted and is not computed again."""
        span = self._engine.span
        ov = np.asarray(history.ov_frenet, dtype=float)
        ev = np.asarray(history.ev_frenet, dtype=float)
        if len(ov) < span + 1 or len(ev) < span + 1:
            return False
        window_ov, window_ev = ov[-span - 1:-1], ev[-span - 1:-1]
        last = self._last_window
        if last is not None and np.array_equal(last[0], window_ov) and np.array_equal(last[1], window_ev):
            latent, mean, variance = last[2]
        else:
            fast = self._engine.fast
            z = interaction_features(self.track, window_ov, window_ev, self.spec.lookahead)
            latent = fast.latent(fast.hidden(torch.from_numpy(np.ascontiguousarray(z))).unsqueeze(0))
            mean, variance = fast.predict(latent)
            if self.sample_noise:
                variance = variance + fast.noise
        delta = one_step_targets(self.track, ov[-2], ov[-1])
        observed = torch.from_numpy((delta - self.normalization.y_mean) / self.normalization.y_std)
        context = self.adapter.context(float(self.track.gap(ov[-2, 0], ev[-2, 0])))
        return self.adapter.learn(history.stamp, latent[0], mean[0], variance[0], observed, context)

    def _inputs(self, history: InteractionHistory):
        """The recent OV and EV states (M, 4), their z (M, 10) and the EV's plan (N, 4)."""
        ov, ev, z_history = self._recent(history)
        if history.ev_plan is None:
            if not self._warned_no_plan:
                LOG.warning("%s: no EV plan given; assuming the EV holds its speed and offset", self.name)
                self._warned_no_plan = True
            plan = constant_speed_plan(self.track, ev[-1], self.horizon, self.dt)
        else:
            plan = np.asarray(history.ev_plan, dtype=float)
            if plan.ndim != 2 or plan.shape[1] != 4 or plan.shape[0] < self.horizon - 1:
                raise ValueError("ev_plan must be (N, 4) with N >= %d, got %s" % (self.horizon - 1, plan.shape))
        return ov, ev, z_history, plan

    def _member(self, history: InteractionHistory) -> _Member:
        ov, ev, z_history, plan = self._inputs(history)
        # the context of the prediction: z's first feature is the gap s_ov - s_ev now
        context = self.adapter.context(float(z_history[-1, 0])) if self.adapter is not None else 0
        return _Member(self, ov, ev, z_history, plan, context)

    def _rollout(self, engine, members: Sequence[_Member], standard_normal: Sequence[np.ndarray]) -> np.ndarray:
        """(G, Q, N, 4) sampled trajectories of the G members, each from its draws (N, Q, 4)."""
        groups, count = len(members), standard_normal[0].shape[1]
        noise = np.stack(standard_normal, axis=1)  # (N, G, Q, 4)
        y_mean, y_std = self.normalization.y_mean, self.normalization.y_std
        state = np.concatenate([np.tile(member.ov[-1], (count, 1)) for member in members])
        plans = np.stack([member.plan[:self.horizon - 1] for member in members], axis=1)  # (N - 1, G, 4)
        trajectories = np.empty((groups * count, self.horizon, 4))
        engine.start([member.z_history for member in members])
        adapted = any(member.predictor.adapter is not None for member in members)
        for step in range(self.horizon):
            latent, mean, variance = engine.predict(self.sample_noise, adapted)
            mean, variance = _adjusted(members, latent, mean, variance)
            # (G, 1 or Q, T): the first step's predictive is one row per group, shared by its samples
            mean = mean.numpy().reshape(groups, -1, NUM_TARGETS)
            variance = variance.numpy().reshape(groups, -1, NUM_TARGETS)
            delta = (mean + np.sqrt(variance) * noise[step]) * y_std + y_mean
            state = apply_targets(self.track, state, delta.reshape(-1, NUM_TARGETS))
            trajectories[:, step] = state
            if step < self.horizon - 1:
                plan = plans[step, 0] if groups == 1 else np.repeat(plans[step], count, axis=0)
                engine.push(interaction_features(self.track, state, plan, self.spec.lookahead))
        return trajectories.reshape(groups, count, self.horizon, 4)


def _adjusted(members: Sequence[_Member], latent, mean, variance):
    """The one-step predictive (rows, T) with each member's rows adapted by its own adapter."""
    if all(member.predictor.adapter is None for member in members):
        return mean, variance
    rows = mean.shape[0] // len(members)
    parts = []
    for index, member in enumerate(members):
        chosen = slice(index * rows, (index + 1) * rows)
        adapter = member.predictor.adapter
        parts.append((mean[chosen], variance[chosen]) if adapter is None
                     else adapter.adjust(latent[chosen], mean[chosen], variance[chosen], member.context))
    if len(parts) == 1:
        return parts[0]
    return torch.cat([part[0] for part in parts]), torch.cat([part[1] for part in parts])
