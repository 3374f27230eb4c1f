"""Calibrated uncertainty (uncertainty is a contract: docs/design/calibration.md): an online conformal
recalibrator of any probabilistic predictor's covariances and an out-of-distribution score.

Imports only base modules (numpy, `metrics`, `trajectory`), so that it can wrap any predictor
and be tested on synthetic data.

**Score.** A prediction made at `stamp` gives for each step h = 1..N a 2-D Gaussian
N(m_h, S_h) of the OV's (x, y) at stamp + h dt. The step *matures* when the OV's position at
that time is known: observations (what the EV was told of the OV) are interpolated linearly
between the two that bracket it, if they are at most `MAX_OBSERVATION_GAP` apart (otherwise
the step goes unscored and is counted as such). Its nonconformity score is the squared
Mahalanobis distance d2 = (x - m_h)^T S_h^-1 (x - m_h) under the predictor's own (raw)
covariance. The k-sigma ellipse of the scaled covariance c_h S_h holds x iff d2 <= k^2 c_h.

**Online recalibration** (`mode` "online"): adaptive conformal inference (Gibbs & Candes,
NeurIPS 2021) in its quantile-tracking form (online gradient descent on the pinball loss of
the set's radius, as in Angelopoulos, Candes & Tibshirani 2023), one parameter per horizon
step as in Dixit et al. 2023 and per level: the logs of the covariance scales c1_h and c2_h
whose 1-sigma and 2-sigma ellipses are the two sets. When a step-h prediction matures,

    log ck_h <- clip(log ck_h + gamma * (miss_k - alpha_k), log ck_min, log ck_max)   (k = 1, 2)

where miss_k = [d2 > k^2 ck_h'] is whether the k-sigma ellipse of the scale ck_h' that
prediction was issued with missed (without the local inflation below: then the EV's ellipse),
alpha_k = 1 - NOMINAL_COVERAGE[k] (0.607 at k = 1, 0.135 at k = 2) and gamma = `step_size`
(default 0.05: a scale moves by at most 4.4 % per matured prediction; a 2x overconfident
predictor, c = 4, is corrected from c = 1 in about 50 matured predictions, 5 s at 10 Hz; see
test/prediction/test_calibration.py). A scale per level, because the scores are heavier-tailed
than a chi-square(2) (in the committed closed-loop races KM-DKL's step-12 q86 / q39 ratio is 7.6
where a Gaussian's is 4.0): one scale per step can put at most the sum of the two levels'
misses at nominal (it did: 0.45 / 0.79 at step 12, results/soft_line/ at 0afbcf4). As in Gibbs & Candes'
Prop. 1, for any sequence of outcomes and as long as the bounds do not clip,
|(1/T) sum_t (miss_k,t - alpha_k)| <= (log(high / low) + gamma) / (gamma T) for each level: the
running coverage of both ellipses converges to nominal whatever the world does. The bounds
(`scale_bounds` [low, high], relative to the offline scale ck0_h: ck_h stays in
[low ck0_h, high ck0_h], i.e. the ellipse's axes within sqrt(low) .. sqrt(high) of the offline
ones) keep a burst of outliers from blowing the ellipse up without limit.

**What a calibrated distribution carries** (the contract per level): its covariances (xy and
Frenet) are the predictor's own times c2_h (`TrajectoryDistribution.covariance_scale`), so
their 2-sigma ellipse, the EV's margin at k = 2, is the calibrated 86 % set; the calibrated
39 % set is their 1-sigma ellipse with the variance times `one_sigma_scale` r_h = c1_h / c2_h
(at most 4: the 1-sigma set stays inside the 2-sigma one). The samples stay the predictor's
own.

**Local inflation** (mode "online", `local_window` > 0): the scores are heavy-tailed in time (in the
closed-loop races of the committed run, 2-s blocks of KM-DKL's step-12 scores have medians from
0.35 to 11, q10 to q90) and the update above sees a step-h miss only h steps later. The first
`local_steps` steps mature within a few tenths of a second and are hard when the later ones will
be, so each prediction's scales are multiplied by m = max(1, median of the recent short-step
scores, each divided by the validation median of its step), the median over those matured in
the last `local_window` s (at least `LOCAL_MIN_SCORES` of them, else m = 1), and capped at the
upper bound. It only inflates: m = 1 when the world looks like the validation data, and the
update above scores the ellipses of c_h alone, so the conformal scales are what they would be
without it and the EV's ellipses are never smaller than those (the bound above holds for the
c_h ellipses; the issued ones cover at least as often). Scoring the issued ellipses instead
(c_h m) let the update shrink c_h while m was up, and in closed loop against the unseen policy
the ellipses then fell short once m was down (2-sigma coverage 0.63 over all its predictions,
against 0.77 without inflation; config/experiment_calibration.yaml, 2026-12-16).

**Offline start.** A model's model.json may hold an `OfflineCalibration` fitted on its
validation split (`fit_offline`, written by `kmdkl-racing train` and `kmdkl-racing calibrate`):
the per-step scales of both levels (ck0_h: the nominal-coverage quantile of the step's scores
over k^2, the online update's fixed point), and the quantiles of the validation scores. The
scales start there, so the first seconds of a race are calibrated too. Mode "offline" keeps
them fixed; a predictor without one starts at c = 1 and assumes chi-square(2) scores. A
model.json written before the per-level scales starts both levels at its one scale (with a
warning naming the command that adds them).

**Out-of-distribution score.** Of the scores matured in the last `ood_window` seconds, the
fraction r above the validation split's 90 % quantile of its step (`OOD_QUANTILE`) is 0.1 when
the world looks like the validation data; the score is clip((r - 0.1) / 0.9, 0, 1): 0 in
distribution, 1 when every recent position is beyond what 90 % of validation positions were.
It is computed from the raw scores, so the online scale, which adapts the ellipses, does not
hide it. With fewer than `OOD_MIN_SCORES` recent scores it holds its last value. The flag has
hysteresis: raised when the score reaches `ood_thresholds[0]`, cleared when it falls to
`ood_thresholds[1]`. With `ood_alarm: conformal` the flag is up exactly while the score is above
the model's conformal threshold (`ConformalOOD`, model.json `calibration.ood_conformal`, fitted by
`kmdkl-racing calibrate-ood` on races of the trained policies): on races drawn like those, at
most `alpha` of the predictions raise it.

**Restarts.** `reset` (a new race) returns to the offline start: scales, pending predictions,
running coverage, OOD window and flag. So does a clock jump backwards (an input stamped more
than `CLOCK_JUMP_BACK` s before the newest one seen: a restarted simulation or bag); a gap of
more than `STALE_AFTER` s between observations drops the pending predictions (they can no
longer be scored) but keeps the scales.
"""
import logging
import math
from collections import deque
from dataclasses import dataclass, replace
from typing import Dict, Optional, Sequence, Tuple

import numpy as np

from ..metrics import NOMINAL_COVERAGE
from ..trajectory import MAX_ONE_SIGMA_SCALE, TrajectoryDistribution

LOG = logging.getLogger(__name__)

MODES = ("online", "offline", "none")
LEVELS = (1, 2)
#: miss rate each ellipse should have: 1 - nominal coverage
TARGET_MISS = {k: 1.0 - NOMINAL_COVERAGE[k] for k in LEVELS}
#: s, the longest interval between two observations a maturing step is interpolated across
MAX_OBSERVATION_GAP = 0.25
#: s, an input this much older than the newest one seen is a clock jump: restart
CLOCK_JUMP_BACK = 0.5
#: s, without observations for this long the pending predictions are dropped
STALE_AFTER = 3.0
#: quantile of the validation scores that the OOD score counts exceedances of
OOD_QUANTILE = 0.9
#: recent scores needed before the OOD score moves
OOD_MIN_SCORES = 12
OOD_ALARMS = ("hysteresis", "conformal")
#: calibration groups (Mondrian): the predictions made in the passing band (settings.band) and the others
OUT_OF_BAND, IN_BAND = 0, 1
#: recent short-step scores needed before the local inflation moves
LOCAL_MIN_SCORES = 3
#: pending predictions kept at most (a caller that never observes must not grow memory)
MAX_PENDING = 64
#: quantile levels of the validation scores kept in an OfflineCalibration
QUANTILE_LEVELS = (0.5, 0.8, 0.9, 0.95, 0.99)
#: the range of an offline scale (wider than any sensible online bounds)
OFFLINE_RANGE = (1e-3, 1e3)


@dataclass(frozen=True)
class CalibrationSettings:
    """How a predictor is recalibrated (config/predictor.yaml `calibration*`, `ood_*` options)."""

    mode: str                              # "online", "offline" or "none"
    step_size: float                       # gamma of the log-scale update
    scale_bounds: Tuple[float, float]      # [low, high] of the covariance scale, times the offline scale
    ood_window: float                      # s of matured scores the OOD score looks at
    ood_thresholds: Tuple[float, float]    # (raise, clear) of the OOD flag
    local_window: float = 0.0              # s of short-step scores the local inflation looks at (0: off)
    local_steps: int = 6                   # the first steps whose scores drive the local inflation
    ood_alarm: str = "hysteresis"          # the flag: ood_thresholds' hysteresis, or the model's conformal threshold
    band: Optional[Tuple[float, float]] = None  # m, s_ov - s_ev of the predictions with scales of their own (None: one group)
    band_step_size: Optional[float] = None  # gamma of the band group's update (None: step_size)

    def group_step_size(self, group: int) -> float:
        """gamma of `group`'s update: the band's own where it has one."""
        return self.band_step_size if group == IN_BAND and self.band_step_size is not None else self.step_size

    def check(self, where: str = "calibration settings") -> None:
        """Raise ValueError (naming `where`) for settings no recalibrator can run with."""
        low, high = self.scale_bounds
        raise_at, clear_at = self.ood_thresholds
        problems = []
        if self.mode not in MODES:
            problems.append("calibration must be one of %s, got %r" % (", ".join(MODES), self.mode))
        if not self.step_size > 0.0:
            problems.append("calibration_step_size must be positive, got %r" % self.step_size)
        if self.band_step_size is not None and not self.band_step_size > 0.0:
            problems.append("calibration_band_step_size must be positive (or null), got %r" % self.band_step_size)
        if not 0.0 < low <= 1.0 <= high:
            problems.append("calibration_bounds must be [low, high] with 0 < low <= 1 <= high, got %r"
                            % (list(self.scale_bounds),))
        if not self.local_window >= 0.0:
            problems.append("calibration_local_window must be >= 0 (0: off), got %r" % self.local_window)
        if not (isinstance(self.local_steps, int) and self.local_steps >= 1):
            problems.append("calibration_local_steps must be a positive integer, got %r" % (self.local_steps,))
        if not self.ood_window > 0.0:
            problems.append("ood_window must be positive, got %r" % self.ood_window)
        if self.ood_alarm not in OOD_ALARMS:
            problems.append("ood_alarm must be one of %s, got %r" % (", ".join(OOD_ALARMS), self.ood_alarm))
        if self.band is not None and not (len(self.band) == 2 and self.band[0] < self.band[1]):
            problems.append("calibration_band must be [low, high] with low < high (or null), got %r" % (self.band,))
        if not 0.0 <= clear_at < raise_at <= 1.0:
            problems.append("ood_thresholds must be [raise, clear] with 0 <= clear < raise <= 1, got %r"
                            % (list(self.ood_thresholds),))
        if problems:
            raise ValueError("%s: %s" % (where, "; ".join(problems)))


def chi2_2_quantile(probability: float) -> float:
    """The quantile of a chi-square distribution with 2 degrees of freedom: -2 ln(1 - p)."""
    return -2.0 * math.log(1.0 - probability)


@dataclass(frozen=True)
class OfflineCalibration:
    """Per-step covariance scales and score quantiles fitted on a validation split.

    scales (N,): c2 (the carried covariance's factor); one_sigma (N,): r = c1 / c2 (the module
    docstring); quantiles {level: (N,)} of the raw scores d2; windows: predictions fitted on;
    coverage_raw / coverage_scaled {k: (N,)}: the validation coverage before and after scaling.
    """

    scales: np.ndarray
    one_sigma: np.ndarray
    quantiles: Dict[float, np.ndarray]
    windows: int
    coverage_raw: Optional[Dict[int, np.ndarray]] = None
    coverage_scaled: Optional[Dict[int, np.ndarray]] = None
    source: str = "validation"
    ood_conformal: Optional[dict] = None   # `ConformalOOD.to_dict()`: the OOD score's threshold (calibrate-ood)
    band: Optional["OfflineCalibration"] = None  # the passing band's own scales (calibrate-band), fitted on `band_gap`
    band_gap: Optional[Tuple[float, float]] = None

    @property
    def horizon(self) -> int:
        return int(len(self.scales))

    @classmethod
    def identity(cls, horizon: int) -> "OfflineCalibration":
        """No offline calibration: scale 1 and chi-square(2) quantiles (a calibrated Gaussian)."""
        return cls(np.ones(horizon), np.ones(horizon),
                   {level: np.full(horizon, chi2_2_quantile(level)) for level in QUANTILE_LEVELS}, 0, source="none")

    @property
    def level_scales(self) -> Dict[int, np.ndarray]:
        """{k: (N,)} the covariance scale of each level's ellipse, relative to the raw covariance."""
        return {1: self.scales * self.one_sigma, 2: self.scales}

    def threshold(self, level: float = OOD_QUANTILE) -> np.ndarray:
        """(N,) the raw-score quantile at `level` (one of QUANTILE_LEVELS)."""
        return np.asarray(self.quantiles[level], dtype=float)

    def to_dict(self) -> dict:
        def lists(table):
            return None if table is None else {"%dsigma" % k: [round(float(v), 4) for v in table[k]] for k in table}
        return {"method": "aci_covariance_scale_per_level", "source": self.source, "windows": int(self.windows),
                "covariance_scale": [float(v) for v in self.scales],
                "one_sigma_scale": [float(v) for v in self.one_sigma],
                "score_quantiles": {"levels": list(QUANTILE_LEVELS),
                                    "values": [[float(v) for v in self.quantiles[level]]
                                               for level in QUANTILE_LEVELS]},
                "coverage_raw": lists(self.coverage_raw), "coverage_scaled": lists(self.coverage_scaled),
                **({} if self.ood_conformal is None else {"ood_conformal": dict(self.ood_conformal)}),
                **({} if self.band is None else {"band": dict(self.band.to_dict(), gap=list(self.band_gap))})}

    @classmethod
    def from_dict(cls, data: dict, horizon: Optional[int] = None) -> "OfflineCalibration":
        """Read `to_dict`'s output; ValueError (with the field) for a malformed one."""
        try:
            scales = np.asarray(data["covariance_scale"], dtype=float)
            if "one_sigma_scale" in data:
                one_sigma = np.asarray(data["one_sigma_scale"], dtype=float)
            else:
                LOG.warning("calibration written before the per-level scales: both levels start at its one "
                            "scale; kmdkl-racing calibrate --model-dir DIR --data DATASET... adds them")
                one_sigma = np.ones_like(scales)
            table = data["score_quantiles"]
            levels = [float(level) for level in table["levels"]]
            values = np.asarray(table["values"], dtype=float)
            windows = int(data.get("windows", 0))
        except (KeyError, TypeError, ValueError) as error:
            raise ValueError("calibration: missing or malformed field %s" % error) from error
        if scales.ndim != 1 or not scales.size or not np.all(np.isfinite(scales)) or np.any(scales <= 0.0):
            raise ValueError("calibration: covariance_scale must be positive finite numbers, one per step")
        if (one_sigma.shape != scales.shape or not np.all(np.isfinite(one_sigma)) or np.any(one_sigma <= 0.0)
                or np.any(one_sigma > MAX_ONE_SIGMA_SCALE)):
            raise ValueError("calibration: one_sigma_scale must be numbers in (0, %g], one per step"
                             % MAX_ONE_SIGMA_SCALE)
        if horizon is not None and scales.size < horizon:
            raise ValueError("calibration: covariance_scale has %d steps, the predictor predicts %d"
                             % (scales.size, horizon))
        if values.shape != (len(levels), scales.size) or not np.all(np.isfinite(values)):
            raise ValueError("calibration: score_quantiles must hold %d finite values per level" % scales.size)
        missing = [level for level in QUANTILE_LEVELS if level not in levels]
        if missing:
            raise ValueError("calibration: score_quantiles lack the level(s) %s" % missing)
        n = horizon or scales.size
        quantiles = {level: values[levels.index(level)][:n] for level in QUANTILE_LEVELS}
        conformal = data.get("ood_conformal")
        if conformal is not None:
            conformal = ConformalOOD.from_dict(conformal).to_dict()  # a malformed one is a ValueError here
        band, band_gap = None, None
        if data.get("band") is not None:
            try:
                band_gap = tuple(float(v) for v in data["band"]["gap"])
            except (KeyError, TypeError, ValueError) as error:
                raise ValueError("calibration: band: missing or malformed field %s" % error) from error
            if len(band_gap) != 2 or not band_gap[0] < band_gap[1]:
                raise ValueError("calibration: band: gap must be [low, high] with low < high, got %r" % (band_gap,))
            band = cls.from_dict({key: value for key, value in data["band"].items() if key != "band"}, n)
        return cls(scales[:n], one_sigma[:n], quantiles, windows, source=str(data.get("source", "validation")),
                   ood_conformal=conformal, band=band, band_gap=band_gap)


@dataclass(frozen=True)
class ConformalOOD:
    """A split-conformal threshold on the OOD score (`OnlineRecalibrator.ood_score`): on
    calibration races of the trained policies, `threshold` is the ceil((n + 1)(1 - alpha))-th
    smallest of their n prediction-time scores, so a prediction of a race drawn like them has a
    score above it with probability at most alpha (exchangeable scores; the scores of one race are
    correlated, so read it per race drawn, not per prediction). `source` says which races."""

    threshold: float
    alpha: float
    scores: int
    races: int
    source: str

    @classmethod
    def fit(cls, scores, alpha: float, races: int, source: str) -> "ConformalOOD":
        scores = np.sort(np.asarray(scores, dtype=float))
        if not 0.0 < alpha < 1.0:
            raise ValueError("alpha must lie in (0, 1), got %r" % alpha)
        if scores.size == 0 or not np.all(np.isfinite(scores)):
            raise ValueError("a conformal threshold needs finite scores, got %d" % scores.size)
        rank = int(math.ceil((scores.size + 1) * (1.0 - alpha)))
        if rank > scores.size:
            raise ValueError("%d scores are too few for alpha %g: at least %d are needed"
                             % (scores.size, alpha, int(math.ceil(1.0 / alpha)) - 1))
        return cls(float(scores[rank - 1]), float(alpha), int(scores.size), int(races), str(source))

    def to_dict(self) -> dict:
        return {"method": "split_conformal", "threshold": self.threshold, "alpha": self.alpha,
                "scores": self.scores, "races": self.races, "source": self.source}

    @classmethod
    def from_dict(cls, data: dict) -> "ConformalOOD":
        try:
            read = cls(float(data["threshold"]), float(data["alpha"]), int(data["scores"]), int(data["races"]),
                       str(data["source"]))
        except (KeyError, TypeError, ValueError) as error:
            raise ValueError("calibration: ood_conformal: missing or malformed field %s" % error) from error
        if not (0.0 <= read.threshold <= 1.0 and 0.0 < read.alpha < 1.0 and read.scores > 0):
            raise ValueError("calibration: ood_conformal: threshold must lie in [0, 1], alpha in (0, 1), scores > 0")
        return read


def offline_scales(scores) -> Tuple[float, float]:
    """(c1, c2) of one step's raw scores: ck the nominal-coverage quantile of the scores over k^2,
    where the k-sigma ellipse holds its nominal share (the online update's fixed point)."""
    scores = np.asarray(scores, dtype=float)
    scores = scores[np.isfinite(scores)]
    if scores.size == 0:
        return 1.0, 1.0
    low, high = OFFLINE_RANGE
    return tuple(float(np.clip(np.quantile(scores, NOMINAL_COVERAGE[k]) / (k * k), low, high)) for k in LEVELS)


def fit_offline(scores, source: str = "validation") -> OfflineCalibration:
    """The OfflineCalibration of raw scores d2 (K, N) (NaN: not scored)."""
    scores = np.asarray(scores, dtype=float)
    if scores.ndim != 2 or scores.shape[0] == 0:
        raise ValueError("need raw scores of shape (windows, steps), got %s" % (scores.shape,))
    horizon = scores.shape[1]
    c1, c2 = np.array([offline_scales(scores[:, h]) for h in range(horizon)]).T
    one_sigma = np.minimum(c1 / c2, MAX_ONE_SIGMA_SCALE)
    quantiles = {}
    for level in QUANTILE_LEVELS:
        column = [np.quantile(scores[np.isfinite(scores[:, h]), h], level) if np.isfinite(scores[:, h]).any()
                  else chi2_2_quantile(level) for h in range(horizon)]
        quantiles[level] = np.array(column, dtype=float)
    valid = np.isfinite(scores)
    counts = np.maximum(valid.sum(axis=0), 1)

    def coverage(level_scales):
        return {k: np.where(valid, scores <= k * k * level_scales[k], False).sum(axis=0) / counts for k in LEVELS}
    ones = np.ones(horizon)
    return OfflineCalibration(c2, one_sigma, quantiles, int(valid.any(axis=1).sum()), coverage({1: ones, 2: ones}),
                              coverage({1: c2 * one_sigma, 2: c2}), source)


def raw_scores(xy_mean, xy_cov, actual_xy) -> np.ndarray:
    """d2 of actual positions (..., 2) under N(xy_mean, xy_cov) (..., 2, 2): NaN where not finite."""
    residual = np.asarray(actual_xy, dtype=float) - np.asarray(xy_mean, dtype=float)
    cov = np.asarray(xy_cov, dtype=float)
    a, b, d = cov[..., 0, 0], cov[..., 0, 1], cov[..., 1, 1]
    det = a * d - b * b
    with np.errstate(divide="ignore", invalid="ignore"):
        score = (d * residual[..., 0] ** 2 - 2.0 * b * residual[..., 0] * residual[..., 1]
                 + a * residual[..., 1] ** 2) / det
    return np.where(np.isfinite(score) & (det > 0.0), score, np.nan)


class _Pending:
    """A prediction waiting for its steps to mature: the inverse raw covariances, the squared radii
    (under them) of the two sets it was issued with, and of the conformal sets (without the local
    inflation), per step."""

    __slots__ = ("stamp", "dt", "xy", "inverse", "issued", "base", "next", "group")

    def __init__(self, stamp: float, dt: float, xy: np.ndarray, cov: np.ndarray, issued: Dict[int, np.ndarray],
                 base: Dict[int, np.ndarray], group: int = 0):
        self.stamp, self.dt, self.group = stamp, dt, group
        self.xy = xy.tolist()
        a, b, d = cov[:, 0, 0], 0.5 * (cov[:, 0, 1] + cov[:, 1, 0]), cov[:, 1, 1]
        det = a * d - b * b
        self.inverse = np.column_stack([d / det, -b / det, a / det]).tolist()
        self.issued = np.column_stack([k * k * issued[k] for k in LEVELS]).tolist()
        self.base = np.column_stack([k * k * base[k] for k in LEVELS]).tolist()
        self.next = 0

    @property
    def steps(self) -> int:
        return len(self.xy)

    def target(self) -> float:
        return self.stamp + self.dt * (self.next + 1)


class OnlineRecalibrator:
    """The per-step covariance scales of one predictor, their running coverage and the OOD score.

    `calibrate(distribution)` returns the distribution with scaled covariances (and remembers
    it); `observe(stamp, xy)` gives the OV's position at `stamp` and scores the steps that
    matured; `reset()` starts a race afresh. Not thread-safe: one caller.
    """

    def __init__(self, settings: CalibrationSettings, horizon: int, offline: Optional[OfflineCalibration] = None):
        settings.check()
        self.settings = settings
        self.horizon = int(horizon)
        self.offline = offline if offline is not None else OfflineCalibration.identity(self.horizon)
        if self.offline.horizon < self.horizon:
            raise ValueError("the offline calibration has %d steps, the predictor predicts %d"
                             % (self.offline.horizon, self.horizon))
        low, high = settings.scale_bounds
        starts = [self.offline.level_scales]  # per group: OUT_OF_BAND, and IN_BAND when settings.band is set
        if settings.band is not None:
            starts.append(self._band_start())
        self._start = [{k: np.asarray(scale[:self.horizon], dtype=float) for k, scale in start.items()}
                       for start in starts]
        self._log_low = [{k: (np.log(start) + math.log(low)).tolist() for k, start in group.items()}
                         for group in self._start]
        self._log_high = [{k: (np.log(start) + math.log(high)).tolist() for k, start in group.items()}
                          for group in self._start]
        self._threshold = self.offline.threshold()[:self.horizon].tolist()
        self._typical = self.offline.threshold(0.5)[:self.horizon].tolist()
        self.ood_threshold = None  # the conformal alarm's threshold (settings.ood_alarm "conformal")
        if settings.ood_alarm == "conformal":
            if self.offline.ood_conformal is None:
                LOG.warning("ood_alarm conformal, but the model has no conformal OOD threshold: the flag uses "
                            "ood_thresholds; kmdkl-racing calibrate-ood --model-dir DIR adds one")
            else:
                self.ood_threshold = float(self.offline.ood_conformal["threshold"])
        self.restarts = 0  # at clock jumps (not at `reset`)
        self.reset()

    def _band_start(self) -> Dict[int, np.ndarray]:
        """The passing band's offline scales: the model's band calibration (calibrate-band), else the
        validation split's (the band then only learns online, apart from the other predictions)."""
        band, fitted = self.offline.band, self.offline.band_gap
        if band is None:
            LOG.warning("calibration_band %s, but the model has no band calibration: the band starts from the "
                        "validation scales; kmdkl-racing calibrate-band --model-dir DIR adds one",
                        list(self.settings.band))
            return self.offline.level_scales
        if band.horizon < self.horizon:
            raise ValueError("the band calibration has %d steps, the predictor predicts %d" % (band.horizon, self.horizon))
        if tuple(fitted) != tuple(self.settings.band):
            LOG.warning("calibration_band %s, but the model's band calibration was fitted on %s",
                        list(self.settings.band), list(fitted))
        return band.level_scales

    def group(self, gap: Optional[float]) -> int:
        """The calibration group of a prediction made with the OV `gap` metres ahead of the EV."""
        band = self.settings.band
        if band is None or gap is None or not band[0] <= gap <= band[1]:
            return OUT_OF_BAND
        return IN_BAND

    # ------------------------------------------------------------------ state
    def reset(self) -> None:
        """A new race: the offline scales, nothing pending or counted, the OOD score 0 and the flag down."""
        self._log_scale = [{k: np.log(start).tolist() for k, start in group.items()} for group in self._start]
        self._pending = deque(maxlen=MAX_PENDING)
        self._observations = deque()
        self._newest = None
        self.matured = np.zeros(self.horizon, dtype=int)
        self.inside = {k: np.zeros(self.horizon, dtype=int) for k in LEVELS}
        self.unscored = 0
        self._recent = deque()
        self._short = deque()  # (time, score / validation median) of the first local_steps steps
        self.local_multiplier = 1.0
        self.ood_score = 0.0
        self.ood_flag = False

    @property
    def mode(self) -> str:
        return self.settings.mode

    @property
    def scales(self) -> np.ndarray:
        """(N,) the covariance scale each step's next prediction gets (the 2-sigma level's, the local
        inflation included)."""
        return self._issued(self.conformal_scales())[0]

    @property
    def one_sigma_scales(self) -> np.ndarray:
        """(N,) the next prediction's one_sigma_scale: its 1-sigma level's scale over `scales`."""
        return self._issued(self.conformal_scales())[1]

    def _issued(self, conformal: Dict[int, np.ndarray], group: int = OUT_OF_BAND) -> Tuple[np.ndarray, np.ndarray]:
        """(scales, one-sigma scales) (N,) a prediction is issued with, from the `conformal` ones:
        the 2-sigma level's inflated scale and the 1-sigma level's over it, at most MAX_ONE_SIGMA_SCALE."""
        inflated = self._inflated(conformal, group)
        return inflated[2], np.minimum(inflated[1] / inflated[2], MAX_ONE_SIGMA_SCALE)

    def _inflated(self, conformal: Dict[int, np.ndarray], group: int = OUT_OF_BAND) -> Dict[int, np.ndarray]:
        """Each level's `conformal` scales times the local multiplier, at most its upper bound."""
        if self.local_multiplier == 1.0:
            return conformal
        return {k: np.minimum(scale * self.local_multiplier, np.exp(self._log_high[group][k]))
                for k, scale in conformal.items()}

    def conformal_scales(self, group: int = OUT_OF_BAND) -> Dict[int, np.ndarray]:
        """{k: (N,)} the scales the conformal update tracks per level for `group`, relative to the raw
        covariance (without the local inflation)."""
        if self.settings.mode == "none":
            return {k: np.ones(self.horizon) for k in LEVELS}
        return {k: np.exp(log_scale) for k, log_scale in self._log_scale[group].items()}

    def coverage(self) -> Dict[int, np.ndarray]:
        """{k: (N,)} running coverage of the issued k-sigma ellipses this race (NaN before any matured)."""
        with np.errstate(invalid="ignore", divide="ignore"):
            return {k: np.where(self.matured > 0, self.inside[k] / np.maximum(self.matured, 1), np.nan)
                    for k in LEVELS}

    def status(self) -> dict:
        """What a node's diagnostics show: mode, scales, running coverage, matured count, OOD score and flag."""
        coverage = self.coverage()
        return {"mode": self.mode, "scales": self.scales.tolist(), "one_sigma_scales": self.one_sigma_scales.tolist(),
                "matured": self.matured.tolist(),
                "coverage": {k: coverage[k].tolist() for k in LEVELS}, "unscored": self.unscored,
                "ood_score": self.ood_score, "ood_flag": self.ood_flag, "restarts": self.restarts,
                "local_multiplier": self.local_multiplier,
                "offline": self.offline.source,
                **({} if self.settings.band is None else
                   {"band_scales": self._issued(self.conformal_scales(IN_BAND), IN_BAND)[0].tolist()})}

    def _restart(self, why: str) -> None:
        LOG.warning("recalibrator: %s; restarting from the offline calibration", why)
        self.restarts += 1
        self.reset()

    def _clock(self, stamp: float) -> bool:
        """Track the newest stamp; False (after a restart) when `stamp` jumped back."""
        if self._newest is not None and stamp < self._newest - CLOCK_JUMP_BACK:
            self._restart("clock jumped back %.2f s" % (self._newest - stamp))
            self._newest = stamp
            return False
        if self._newest is None or stamp > self._newest:
            self._newest = stamp
        return True

    # ------------------------------------------------------------------ predictions
    def calibrate(self, distribution: TrajectoryDistribution, gap: Optional[float] = None) -> TrajectoryDistribution:
        """The distribution with every step's covariances multiplied by its (2-sigma level's) scale,
        the scales, the one-sigma scales and the OOD score and flag; a finite prediction is kept to
        be scored when it matures. `gap` (m, s_ov - s_ev when it was made) picks its group's scales."""
        stamp = float(distribution.stamp)
        self._clock(stamp)
        self._update_ood(stamp)
        self._update_local(stamp)
        n = min(self.horizon, distribution.horizon)
        group = self.group(gap)
        conformal = self.conformal_scales(group)
        scales, one_sigma = np.ones(distribution.horizon), np.ones(distribution.horizon)
        scales[:n], one_sigma[:n] = (values[:n] for values in self._issued(conformal, group))
        issued = {1: scales[:n] * one_sigma[:n], 2: scales[:n]}
        xy_cov = np.asarray(distribution.xy_cov, dtype=float)
        if np.all(np.isfinite(xy_cov)) and np.all(np.isfinite(distribution.xy_mean)):
            self._pending.append(_Pending(stamp, float(distribution.dt), np.asarray(distribution.xy_mean, float)[:n],
                                          xy_cov[:n], issued, {k: conformal[k][:n] for k in LEVELS}, group))
        return replace(distribution, xy_cov=xy_cov * scales[:, None, None],
                       frenet_cov=np.asarray(distribution.frenet_cov, dtype=float) * scales[:, None, None],
                       covariance_scale=scales, one_sigma_scale=one_sigma, ood_score=self.ood_score,
                       ood_flag=self.ood_flag, calibration=self.mode)

    # ------------------------------------------------------------------ observations
    def observe(self, stamp: float, xy: Sequence[float]) -> int:
        """The OV's position (x, y) at `stamp`; scores every step that matured; returns how many."""
        stamp = float(stamp)
        x, y = float(xy[0]), float(xy[1])
        if not (math.isfinite(stamp) and math.isfinite(x) and math.isfinite(y)):
            return 0
        if not self._clock(stamp):
            self._observations.append((stamp, x, y))
            return 0
        observations = self._observations
        if observations and stamp <= observations[-1][0]:
            return 0  # older than or as old as the last one: nothing new
        if observations and stamp - observations[-1][0] > STALE_AFTER:
            LOG.info("recalibrator: no observation for %.1f s; %d pending prediction(s) dropped",
                     stamp - observations[-1][0], len(self._pending))
            self._pending.clear()
        observations.append((stamp, x, y))
        while len(observations) > 2 and observations[1][0] < stamp - STALE_AFTER:
            observations.popleft()
        scored = 0
        for pending in self._pending:
            while pending.next < pending.steps and pending.target() <= stamp:
                scored += self._mature(pending)
                pending.next += 1
        # predictions come in stamp order, so the finished ones are at the front
        while self._pending and self._pending[0].next >= self._pending[0].steps:
            self._pending.popleft()
        return scored

    def _position_at(self, when: float):
        """(x, y) interpolated at `when` between the observations around it, or None."""
        observations = self._observations
        for index in range(len(observations) - 1, 0, -1):
            t1, x1, y1 = observations[index]
            t0, x0, y0 = observations[index - 1]
            if t0 <= when <= t1:
                if t1 - t0 > MAX_OBSERVATION_GAP:
                    return None
                f = (when - t0) / (t1 - t0) if t1 > t0 else 1.0
                return x0 + f * (x1 - x0), y0 + f * (y1 - y0)
            if t1 < when:
                return None
        return None

    def _mature(self, pending: _Pending) -> int:
        step = pending.next
        target = pending.target()
        position = self._position_at(target)
        if position is None:
            self.unscored += 1
            return 0
        mx, my = pending.xy[step]
        rx, ry = position[0] - mx, position[1] - my
        ia, ib, id_ = pending.inverse[step]
        score = ia * rx * rx + 2.0 * ib * rx * ry + id_ * ry * ry
        if not math.isfinite(score):
            self.unscored += 1
            return 0
        issued, base = pending.issued[step], pending.base[step]
        self.matured[step] += 1
        online = self.settings.mode == "online"
        for index, k in enumerate(LEVELS):
            self.inside[k][step] += score <= issued[index]
            if online:
                group = pending.group
                log_scale = self._log_scale[group][k]
                signal = (score > base[index]) - TARGET_MISS[k]
                log_scale[step] = min(max(log_scale[step] + self.settings.group_step_size(group) * signal,
                                          self._log_low[group][k][step]), self._log_high[group][k][step])
        self._recent.append((target, score > self._threshold[step]))
        if self.settings.mode == "online" and self.settings.local_window > 0.0 and step < self.settings.local_steps:
            self._short.append((target, score / self._typical[step]))
        return 1

    def _update_local(self, now: float) -> None:
        if self.settings.local_window <= 0.0 or self.settings.mode != "online":
            return
        short = self._short
        while short and short[0][0] < now - self.settings.local_window:
            short.popleft()
        if len(short) < LOCAL_MIN_SCORES:
            self.local_multiplier = 1.0
            return
        self.local_multiplier = max(1.0, float(np.median([score for _, score in short])))

    def _update_ood(self, now: float) -> None:
        recent = self._recent
        while recent and recent[0][0] < now - self.settings.ood_window:
            recent.popleft()
        if len(recent) < OOD_MIN_SCORES:
            return
        rate = sum(exceeded for _, exceeded in recent) / len(recent)
        self.ood_score = float(min(max((rate - (1.0 - OOD_QUANTILE)) / OOD_QUANTILE, 0.0), 1.0))
        if self.ood_threshold is not None:  # conformal: up exactly while the score is above the threshold
            self.ood_flag = self.ood_score > self.ood_threshold
            return
        raise_at, clear_at = self.settings.ood_thresholds
        if not self.ood_flag and self.ood_score >= raise_at:
            self.ood_flag = True
        elif self.ood_flag and self.ood_score <= clear_at:
            self.ood_flag = False
