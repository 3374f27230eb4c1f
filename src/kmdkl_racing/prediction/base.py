"""The predictor interface shared by the simulator, the experiment and the ROS node.

A predictor gets an `InteractionHistory` (the last M Frenet states of both cars, the OV's
current Cartesian state, the EV's planned future) and returns a `TrajectoryDistribution`
over steps 1..N: per-step mean and covariance in Frenet and Cartesian coordinates.

The interface is `predict`, `history_length`, `ready` and `reset`; `predict_batch` predicts several
OVs at once, in one network pass where their predictors share a model (`batch_key`), and `twin` gives
the predictor of another OV on the same loaded model (not loaded again). Recalibration is not part of
it: a recalibrated predictor is a `calibrated.CalibratedPredictor` around one of these, which
also takes the OV's observed positions (`observe`) and reports its state.
"""
import abc
import copy
from dataclasses import dataclass
from typing import List, Optional, Sequence

import numpy as np

from ..track import Track
from ..trajectory import TrajectoryDistribution
from .features import interaction_features


@dataclass
class InteractionHistory:
    """Everything a predictor may look at, at time `stamp`.

    ev_frenet, ov_frenet: (M, 4) [s, e_lat, e_psi, v_lon], oldest first, spaced by the
        predictor's dt, the last row being now. Shorter histories are allowed; learned
        predictors then report `ready() == False` and the caller falls back to CAV.
    ov_state: (6,) the OV's current Cartesian state [x, y, psi, v_lon, v_lat, w_z].
    ev_plan: (N, 4) the EV's planned Frenet states at steps 1..N (the MPCC's previous
        open-loop solution, re-timed to now with `align_plan`).
    ov_plan: (N, 4) the OV's own open-loop MPCC plan (privileged, NMPC(GT) only).
    """

    stamp: float
    ev_frenet: np.ndarray
    ov_frenet: np.ndarray
    ov_state: np.ndarray
    ev_plan: Optional[np.ndarray] = None
    ov_plan: Optional[np.ndarray] = None


class Predictor(abc.ABC):
    """Predicts the OV's trajectory distribution from the interaction history."""

    name = "predictor"
    #: the id of a trained model's files (`cards.model_id`), None for a predictor without one
    model_id = None

    def __init__(self, track: Track, horizon: int = 12, dt: float = 0.1):
        self.track = track
        self.horizon = int(horizon)
        self.dt = float(dt)

    @property
    def history_length(self) -> int:
        """Steps of history the predictor needs (1: only the current state)."""
        return 1

    def reset(self, seed: Optional[int] = None) -> None:
        """Start afresh (a new race): predictors that draw samples restart their generator from
        `seed`, so a race does not depend on what the same predictor object predicted before."""

    def ready(self, history: InteractionHistory) -> bool:
        return len(history.ov_frenet) >= self.history_length and len(history.ev_frenet) >= self.history_length

    def twin(self) -> "Predictor":
        """The predictor of another OV on the same model: what was loaded (weights, precomputed tables,
        the track) shared, read only while predicting; what it learns of its OV its own, started afresh.
        Here a shallow copy that is `reset` (a new generator): a predictor that keeps more of its OV
        than `reset` replaces overrides this."""
        twin = copy.copy(self)
        twin.reset()
        return twin

    @abc.abstractmethod
    def predict(self, history: InteractionHistory) -> TrajectoryDistribution:
        """The distribution at steps 1..N; `computation_time` is filled in by the caller's clock."""

    @property
    def batch_key(self):
        """Predictors with the same key (not None) can predict together (`predict_batch`); None: alone."""
        return None

    def predict_many(self, predictors: Sequence["Predictor"], histories: Sequence[InteractionHistory]
                     ) -> List[TrajectoryDistribution]:
        """Each predictor's prediction of its history (this one and the others share `batch_key`);
        one by one here, a learned predictor batches them."""
        return [predictor.predict(history) for predictor, history in zip(predictors, histories)]


class LearnedPredictor(Predictor):
    """A sampling predictor around a trained model of interaction windows (the DNN and Algorithm 1).

    The model must step `spec.dt` = dt and needs its `history_length` steps of history; the
    `samples` (at least 2) draws come from a generator seeded with `seed`, restarted by `reset`.
    """

    def __init__(self, track: Track, model, normalization, spec, samples: int, horizon: int, dt: float,
                 seed: Optional[int]):
        super().__init__(track, horizon, dt)
        if abs(spec.dt - self.dt) > 1e-9:
            raise ValueError("the model steps %.3f s but the predictor was asked for %.3f s" % (spec.dt, self.dt))
        if samples < 2:
            raise ValueError("%s needs at least 2 samples for a covariance, got %d" % (self.name, samples))
        self.model = model.eval()
        self.normalization = normalization
        self.spec = spec
        self.samples = int(samples)
        self.seed = seed
        self.rng = np.random.default_rng(seed)

    @property
    def history_length(self) -> int:
        return self.model.history_length

    def reset(self, seed: Optional[int] = None) -> None:
        self.rng = np.random.default_rng(self.seed if seed is None else seed)

    def _recent(self, history: InteractionHistory):
        """The last `history_length` Frenet states (M, 4) of the OV and the EV and their z (M, 10)."""
        if not self.ready(history):
            raise ValueError("%s needs %d steps of history, got %d" % (self.name, self.history_length,
                                                                       min(len(history.ov_frenet), len(history.ev_frenet))))
        length = self.history_length
        ov = np.asarray(history.ov_frenet, dtype=float)[-length:]
        ev = np.asarray(history.ev_frenet, dtype=float)[-length:]
        return ov, ev, interaction_features(self.track, ov, ev, self.spec.lookahead)


def predict_batch(predictors: Sequence[Predictor], histories: Sequence[InteractionHistory]
                  ) -> List[TrajectoryDistribution]:
    """Each predictor's prediction of its history (one predictor per OV, each with its own state),
    the same as each `predict` alone up to rounding, in one pass where their `batch_key`s are equal."""
    if len(predictors) != len(histories):
        raise ValueError("%d predictors for %d histories" % (len(predictors), len(histories)))
    if len(predictors) == 1:
        return [predictors[0].predict(histories[0])]
    key = predictors[0].batch_key
    if key is None or any(predictor.batch_key != key for predictor in predictors[1:]):
        raise ValueError("predictors of different models or settings cannot predict in one batch")
    return predictors[0].predict_many(predictors, histories)


def distribution_from_samples(track: Track, name: str, stamp: float, dt: float, samples) -> TrajectoryDistribution:
    """Mean and covariance of sampled Frenet trajectories by eq. (5), in Frenet and Cartesian.

    samples: (Q, N, 4). The s coordinate is averaged relative to the first sample's s, so a
    spread across the lap line does not average to the middle of the track. The Cartesian
    covariance comes from the samples mapped through the track (no linearisation).
    """
    samples = np.asarray(samples, dtype=float)
    q = samples.shape[0]
    if q < 2:
        raise ValueError("need at least two samples for a covariance, got %d" % q)
    reference = samples[0, :, 0]
    relative = samples.copy()
    relative[..., 0] = reference + track.gap(samples[..., 0], reference)
    mean = relative.mean(axis=0)
    centred = relative - mean
    frenet_cov = np.einsum("qni,qnj->nij", centred, centred) / (q - 1)
    x, y, psi = track.to_cartesian(samples[..., 0], samples[..., 1], samples[..., 2])
    xy = np.stack([x, y], axis=-1)
    xy_mean = xy.mean(axis=0)
    xy_centred = xy - xy_mean
    xy_cov = np.einsum("qni,qnj->nij", xy_centred, xy_centred) / (q - 1)
    psi_mean = np.arctan2(np.sin(psi).mean(axis=0), np.cos(psi).mean(axis=0))
    mean[:, 0] = track.wrap(mean[:, 0])
    return TrajectoryDistribution(name, stamp, dt, mean, frenet_cov, xy_mean, psi_mean, xy_cov, samples=samples)


def distribution_with_fixed_circle(track: Track, name: str, stamp: float, dt: float, frenet_mean,
                                   sigma: float) -> TrajectoryDistribution:
    """A deterministic trajectory with the fixed circular uncertainty the paper gives CAV and NMPC."""
    mean = np.asarray(frenet_mean, dtype=float).copy()
    mean[:, 0] = track.wrap(mean[:, 0])
    n = mean.shape[0]
    x, y, psi = track.to_cartesian(mean[:, 0], mean[:, 1], mean[:, 2])
    variance = sigma ** 2
    frenet_cov = np.tile(np.diag([variance, variance, 0.0, 0.0]), (n, 1, 1))
    xy_cov = np.tile(variance * np.eye(2), (n, 1, 1))
    return TrajectoryDistribution(name, stamp, dt, mean, frenet_cov, np.column_stack([x, y]), psi, xy_cov)
