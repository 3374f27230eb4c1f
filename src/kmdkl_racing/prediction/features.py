"""The one definition of the predictor's input z_k and target y_k (paper Sec. IV-B).

A car's Frenet state is c = [s, e_lat, e_psi, v_lon]. The interaction feature
z_k = [s_ov - s_ev (wrapped to the lap), e_lat_ov, e_psi_ov, v_lon_ov, e_lat_ev, e_psi_ev,
v_lon_ev, eta(s_ov), eta(s_ov + zeta), eta(s_ov + 2 zeta)] and the target is the one-step
delta y_k = c_ov(k+1) - c_ov(k) with s and e_psi wrapped. Training, Algorithm 1 rollouts
and the ROS node all call these functions.
"""
from dataclasses import asdict, dataclass

import numpy as np

from ..track import Track, wrap_angle

FEATURE_NAMES = ("gap", "ov_e_lat", "ov_e_psi", "ov_v_lon", "ev_e_lat", "ev_e_psi", "ev_v_lon",
                 "curvature_0", "curvature_1", "curvature_2")
TARGET_NAMES = ("ds", "de_lat", "de_psi", "dv_lon")
NUM_FEATURES = len(FEATURE_NAMES)
NUM_TARGETS = len(TARGET_NAMES)


@dataclass(frozen=True)
class FeatureSpec:
    """What a trained model was built with; saved beside its weights and checked at load."""

    history: int = 10          # M, steps of interaction history including the current one
    lookahead: float = 1.0     # zeta, m between curvature look-ahead points
    dt: float = 0.1            # s, time between history steps (and one prediction step)
    feature_names: tuple = FEATURE_NAMES
    target_names: tuple = TARGET_NAMES

    def to_dict(self) -> dict:
        data = asdict(self)
        data["feature_names"] = list(self.feature_names)
        data["target_names"] = list(self.target_names)
        return data

    @classmethod
    def from_dict(cls, data: dict) -> "FeatureSpec":
        spec = cls(history=int(data["history"]), lookahead=float(data["lookahead"]), dt=float(data["dt"]),
                   feature_names=tuple(data["feature_names"]), target_names=tuple(data["target_names"]))
        if spec.feature_names != FEATURE_NAMES or spec.target_names != TARGET_NAMES:
            raise ValueError("feature spec %s does not match this code's features %s -> %s"
                             % (data, FEATURE_NAMES, TARGET_NAMES))
        return spec


_LOOKAHEAD_POINTS = np.arange(3.0)


def interaction_features(track: Track, ov_frenet, ev_frenet, lookahead: float = 1.0) -> np.ndarray:
    """z for Frenet states of the OV and EV, arrays (..., 4) that broadcast -> (..., 10).

    The curvature is looked up at the OV's absolute progress (wrapped), never at a delta.
    """
    ov = np.asarray(ov_frenet, dtype=float)
    ev = np.asarray(ev_frenet, dtype=float)
    s_ov = ov[..., 0]
    # filled column by column: Algorithm 1 calls this at every step, where stacking was a third of its cost
    z = np.empty(np.broadcast_shapes(ov.shape[:-1], ev.shape[:-1]) + (NUM_FEATURES,))
    z[..., 0] = track.gap(s_ov, ev[..., 0])
    z[..., 1:4] = ov[..., 1:4]
    z[..., 4:7] = ev[..., 1:4]
    # the three look-ahead points in one lookup
    z[..., 7:] = track.curvature(s_ov[..., None] + lookahead * _LOOKAHEAD_POINTS)
    return z


def one_step_targets(track: Track, ov_now, ov_next) -> np.ndarray:
    """y = c_ov(k+1) - c_ov(k) with the s delta wrapped at the lap and e_psi wrapped to a circle."""
    now = np.asarray(ov_now, dtype=float)
    nxt = np.asarray(ov_next, dtype=float)
    return np.stack([track.gap(nxt[..., 0], now[..., 0]), nxt[..., 1] - now[..., 1],
                     wrap_angle(nxt[..., 2] - now[..., 2]), nxt[..., 3] - now[..., 3]], axis=-1)


def apply_targets(track: Track, ov_now, delta) -> np.ndarray:
    """c_ov(k+1) = c_ov(k) + y with s wrapped into the lap and e_psi into [-pi, pi)."""
    now = np.asarray(ov_now, dtype=float)
    step = np.asarray(delta, dtype=float)
    nxt = now + step
    nxt[..., 0] = track.wrap(nxt[..., 0])
    nxt[..., 2] = wrap_angle(nxt[..., 2])
    return nxt


def window_indices(length: int, history: int, stride: int = 1):
    """The sample indices of every training window of a race of `length` samples.

    Returns last (K,), each window's current sample k (the first has `history` - 1 steps
    before it, the last still has its next step k + stride), and steps (K, history), the
    window's samples k - (history - 1) * stride .. k, oldest first.
    """
    last = np.arange((history - 1) * stride, length - stride)
    steps = last[:, None] + stride * (np.arange(history) - (history - 1))[None, :]
    return last, steps


def training_windows(track: Track, ev_frenet, ov_frenet, spec: FeatureSpec, stride: int = 1):
    """All (z_{k-M+1..k}, y_k) pairs of one race sampled every `spec.dt`.

    ev_frenet, ov_frenet: (T, 4) states at a fixed step of spec.dt / stride (a log at a
    higher rate than the model uses every `stride`-th sample, starting at every offset).
    Returns Z (K, M, 10) float32 and Y (K, 4) float32.
    """
    ev = np.asarray(ev_frenet, dtype=float)
    ov = np.asarray(ov_frenet, dtype=float)
    if ev.shape != ov.shape or ev.ndim != 2 or ev.shape[1] != 4:
        raise ValueError("ev_frenet and ov_frenet must both be (T, 4); got %s and %s" % (ev.shape, ov.shape))
    z = interaction_features(track, ov, ev, spec.lookahead)
    last, steps = window_indices(ev.shape[0], spec.history, stride)
    if last.size == 0:
        empty = np.zeros((0, spec.history, NUM_FEATURES), np.float32)
        return empty, np.zeros((0, NUM_TARGETS), np.float32)
    windows = z[steps]
    targets = one_step_targets(track, ov[last], ov[last + stride])
    return windows.astype(np.float32), targets.astype(np.float32)
