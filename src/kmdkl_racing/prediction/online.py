"""Running a predictor on live data: the history buffer and the fall-back-to-CAV guard.

The ROS predictor node and the headless race both feed states as they arrive; the buffer
keeps the last M Frenet states of both cars one predictor step apart, and the guard runs the
configured predictor, falling back to CAV (and saying why) while the history is too short,
when an input is stale or when the model raises or returns non-finite numbers. A recalibrated
predictor (`calibrated.CalibratedPredictor`) is fed the OV's positions through the guard's
`observe`; CAV's stand-in predictions are neither recalibrated nor scored.

`load_guarded` builds the guard by name for a node: an unknown name is an InputError (the node
refuses to start: `predictor:=typo` must not race on CAV), a model that does not load gives a
guard that predicts with CAV and says so in every message, `<name>->cav (model failed to
load: <why>)`, so that nobody mistakes it for the predictor that was asked for.

Several OVs: a guard per OV, each with its own recalibration; `GuardedPredictor.twin` gives another
OV's guard on the model already loaded (`base.Predictor.twin`), and `predict_guarded` predicts them
together (one network pass for those of one model).

The buffer takes one entry per new OV stamp: a state whose stamp has not moved (the exchange
stalled) is not appended again, which would show the model a car that stopped; a stamp from
before the newest one by more than `restart_after` (the clock jumped back) restarts it.
"""
import copy
import logging
import time
from collections import deque
from typing import List, Optional, Sequence, Tuple, Union

import numpy as np

from ..errors import InputError
from ..track import Track
from ..trajectory import TrajectoryDistribution
from .base import InteractionHistory, Predictor, predict_batch
from .calibrated import CalibratedPredictor
from .settings import PredictorOptions

LOG = logging.getLogger(__name__)


REASON_LENGTH = 120  # characters of a load error kept in the message's predictor field


class HistoryBuffer:
    """The last `length` Frenet states of both cars, appended once per predictor step."""

    def __init__(self, length: int, restart_after: float = 0.5):
        self.length = int(length)
        self.restart_after = float(restart_after)
        self.repeats = 0     # appends refused because the OV stamp had not moved
        self.restarts = 0    # restarts on a stamp from the past (clock jumped back)
        self._ev = deque(maxlen=self.length)
        self._ov = deque(maxlen=self.length)
        self.ov_state = None
        self.stamp = None

    def __len__(self) -> int:
        return len(self._ov)

    def clear(self) -> None:
        self._ev.clear()
        self._ov.clear()
        self.ov_state = None
        self.stamp = None

    def append(self, stamp: float, ev_frenet, ov_frenet, ov_state) -> bool:
        """Add one step; False (nothing added) when `stamp` is not newer than the newest entry."""
        stamp = float(stamp)
        if self.stamp is not None and stamp <= self.stamp:
            if stamp >= self.stamp - self.restart_after:
                self.repeats += 1
                return False
            self.clear()
            self.restarts += 1
        self._ev.append(np.asarray(ev_frenet, dtype=float))
        self._ov.append(np.asarray(ov_frenet, dtype=float))
        self.ov_state = np.asarray(ov_state, dtype=float)
        self.stamp = stamp
        return True

    def resized(self, length: int) -> "HistoryBuffer":
        """A buffer of `length` steps holding the newest of these entries (a model swapped in that
        needs another history length goes on from what was seen)."""
        other = HistoryBuffer(length, self.restart_after)
        other._ev.extend(self._ev)
        other._ov.extend(self._ov)
        other.ov_state, other.stamp = self.ov_state, self.stamp
        other.repeats, other.restarts = self.repeats, self.restarts
        return other

    def history(self, ev_plan=None, ov_plan=None) -> InteractionHistory:
        if not self._ov:
            raise ValueError("the history buffer is empty")
        return InteractionHistory(self.stamp, np.array(self._ev), np.array(self._ov), self.ov_state,
                                  ev_plan=ev_plan, ov_plan=ov_plan)


class GuardedPredictor:
    """The configured predictor with CAV standing in whenever it cannot give a usable answer."""

    def __init__(self, predictor: Predictor, track: Track, requested: Optional[str] = None,
                 load_error: Optional[str] = None):
        from .registry import create_predictor

        self.predictor = predictor
        self.fallback = create_predictor("cav", track, {"horizon": predictor.horizon, "dt": predictor.dt})
        self.requested = requested or predictor.name
        self.load_error = load_error
        #: the model's id on its own predictions (`cards.model_id`; "" without a model file)
        self.model_id = (getattr(predictor, "model_id", None) or "") if load_error is None else ""

    @property
    def name(self) -> str:
        """The predictor asked for (also when its model failed to load and CAV stands in)."""
        return self.requested

    @property
    def fallback_label(self) -> str:
        """The predictor field of a message that CAV made in its place."""
        if self.load_error is not None:
            return "%s->cav (model failed to load: %s)" % (self.requested, self.load_error)
        return "%s->cav" % self.requested

    def twin(self) -> "GuardedPredictor":
        """The guard of another OV on the same loaded model (`base.Predictor.twin`): the same name,
        model id and load error, a predictor and stand-in of its own (its own recalibration)."""
        twin = copy.copy(self)
        twin.predictor = self.predictor.twin()
        twin.fallback = self.fallback.twin()
        return twin

    def observe(self, stamp: float, xy) -> int:
        """The OV's position at `stamp`, for a recalibrated predictor to score its earlier
        predictions with (`calibrated.CalibratedPredictor.observe`); returns the steps scored (0
        for a predictor that is not recalibrated). CAV's stand-in predictions are not scored."""
        if not isinstance(self.predictor, CalibratedPredictor):
            return 0
        return self.predictor.observe(stamp, xy)

    def calibration_status(self) -> Optional[dict]:
        """The recalibrator's state, None when the predictor is not recalibrated."""
        if not isinstance(self.predictor, CalibratedPredictor):
            return None
        return self.predictor.calibration_status()

    def _fallback(self, history: InteractionHistory, reason: str, started: float
                  ) -> Tuple[TrajectoryDistribution, Optional[str]]:
        prediction = self.fallback.predict(history)
        prediction.predictor = self.fallback_label
        prediction.model_id = ""
        prediction.computation_time = time.perf_counter() - started
        return prediction, reason

    def predict(self, history: InteractionHistory, stale: Optional[str] = None
                ) -> Tuple[TrajectoryDistribution, Optional[str]]:
        """The prediction and, when CAV stood in, the reason (None when the predictor ran)."""
        started = time.perf_counter()
        reason = self._stand_in_reason(history, stale)
        if reason is not None:
            return self._fallback(history, reason, started)
        try:
            prediction = self.predictor.predict(history)
        except Exception as error:  # a model failure must never stop the car: log and fall back
            LOG.warning("predictor %s failed (%s: %s); using CAV", self.predictor.name, type(error).__name__, error)
            return self._fallback(history, "%s failed: %s" % (self.predictor.name, error), started)
        return self._checked(history, prediction, started)

    def batchable(self, history: InteractionHistory, stale: Optional[str] = None):
        """The predictor's `batch_key` when it would run on `history` (None: it falls back or predicts alone)."""
        if self._stand_in_reason(history, stale) is not None:
            return None
        return self.predictor.batch_key

    def _stand_in_reason(self, history: InteractionHistory, stale: Optional[str]) -> Optional[str]:
        """Why CAV stands in before the predictor runs (its model did not load, an input is stale, the
        history is short); None: the predictor runs."""
        if self.load_error is not None:
            return "model failed to load: %s" % self.load_error
        if stale:
            return stale
        if not self.predictor.ready(history):
            return "history %d/%d steps" % (len(history.ov_frenet), self.predictor.history_length)
        return None

    def _checked(self, history: InteractionHistory, prediction: TrajectoryDistribution, started: float
                 ) -> Tuple[TrajectoryDistribution, Optional[str]]:
        if not (np.all(np.isfinite(prediction.xy_mean)) and np.all(np.isfinite(prediction.xy_cov))):
            LOG.warning("predictor %s returned non-finite numbers; using CAV", self.predictor.name)
            return self._fallback(history, "%s returned NaN" % self.predictor.name, started)
        prediction.computation_time = time.perf_counter() - started
        prediction.model_id = self.model_id
        return prediction, None


def predict_guarded(guards: Sequence[GuardedPredictor], histories: Sequence[InteractionHistory],
                    stale: Optional[Sequence[Optional[str]]] = None
                    ) -> List[Tuple[TrajectoryDistribution, Optional[str]]]:
    """What each guard's `predict` gives for its history (one guard per OV), the guards whose
    predictors share a model predicted in one batched pass (`base.predict_batch`); a batched
    prediction's `computation_time` is from the batch's start to its end. A batch that raises is
    predicted again guard by guard (each falling back on its own)."""
    stale = [None] * len(guards) if stale is None else list(stale)
    results: List[Optional[Tuple[TrajectoryDistribution, Optional[str]]]] = [None] * len(guards)
    batches = {}
    for index, (guard, history) in enumerate(zip(guards, histories)):
        key = guard.batchable(history, stale[index])
        if key is None:
            results[index] = guard.predict(history, stale=stale[index])
        else:
            batches.setdefault(key, []).append(index)
    for indices in batches.values():
        if len(indices) == 1:
            results[indices[0]] = guards[indices[0]].predict(histories[indices[0]])
            continue
        started = time.perf_counter()
        try:
            predictions = predict_batch([guards[index].predictor for index in indices],
                                        [histories[index] for index in indices])
        except Exception as error:  # as in `predict`: a model failure must never stop the car
            LOG.warning("batched prediction of %d OVs failed (%s: %s); predicting each alone", len(indices),
                        type(error).__name__, error)
            for index in indices:
                results[index] = guards[index].predict(histories[index])
            continue
        for index, prediction in zip(indices, predictions):
            results[index] = guards[index]._checked(histories[index], prediction, started)
    return results


def check_predictor_name(name: str) -> None:
    """InputError naming the known predictors unless `name` is one."""
    from .registry import predictor_names

    if name not in predictor_names():
        raise InputError("unknown predictor %r; choose one of %s" % (name, ", ".join(predictor_names())))


def load_guarded(name: str, track: Track, options: Union[None, dict, PredictorOptions] = None) -> GuardedPredictor:
    """The guard of predictor `name` built from `options` (`registry.create_predictor`'s; see the
    module docstring): unknown names raise InputError, a model that does not load (a bad or
    missing model file) gives a CAV guard that says so."""
    from .registry import create_predictor

    check_predictor_name(name)
    try:
        return GuardedPredictor(create_predictor(name, track, options), track)
    except (InputError, OSError, RuntimeError) as error:  # torch raises RuntimeError on a corrupt file
        reason = " ".join(str(error).split())
        if len(reason) > REASON_LENGTH:
            reason = reason[:REASON_LENGTH - 3] + "..."
        LOG.error("predictor %s: the model failed to load (%s); predicting with CAV", name, error)
        cav = create_predictor("cav", track)
        return GuardedPredictor(cav, track, requested=name, load_error=reason or type(error).__name__)
