"""A predictor with recalibrated covariances: any `Predictor` wrapped with an
`calibration.OnlineRecalibrator` (the registry wraps every predictor whose `calibration`
option is not "none", `recalibrated`).

Recalibration is this wrapper's, not the predictor interface's: `base.Predictor` predicts,
and a `CalibratedPredictor` also takes the OV's positions as the EV learnt them
(`observe(stamp, xy)`), which score the matured steps of its earlier predictions, and reports
the recalibrator's state (`calibration_status`). Whoever feeds positions (the guard of
`online.py`, the open-loop replay) asks `isinstance(predictor, CalibratedPredictor)`.
`predict` returns the wrapped predictor's distribution with its covariances scaled per step
(and the scales, the OOD score and flag), in the calibration group of the gap s_ov - s_ev its
history ends at (`calibration_band`: the passing band's scales of its own); `reset(seed)` (a new
race) restarts both. Attributes
the wrapper does not have (a model, its sample count, ...) are the wrapped predictor's.
"""
from typing import List, Optional, Sequence

from .base import InteractionHistory, Predictor
from .calibration import CalibrationSettings, OfflineCalibration, OnlineRecalibrator
from ..trajectory import TrajectoryDistribution


class CalibratedPredictor(Predictor):
    """`predictor` whose predictions pass through `recalibrator`."""

    def __init__(self, predictor: Predictor, recalibrator: OnlineRecalibrator):
        super().__init__(predictor.track, predictor.horizon, predictor.dt)
        self.inner = predictor
        self.recalibrator = recalibrator
        self.name = predictor.name

    def __getattr__(self, name):
        # only called for attributes not found normally; `inner` itself must exist (unpickling)
        if name == "inner":
            raise AttributeError(name)
        return getattr(self.inner, name)

    @property
    def history_length(self) -> int:
        return self.inner.history_length

    @property
    def model_id(self):
        return self.inner.model_id

    def ready(self, history: InteractionHistory) -> bool:
        return self.inner.ready(history)

    def reset(self, seed: Optional[int] = None) -> None:
        self.inner.reset(seed)
        self.recalibrator.reset()

    def observe(self, stamp: float, xy: Sequence[float]) -> int:
        """The OV's position (x, y) at `stamp`, as the EV learnt it: scores the steps of earlier
        predictions that it matured; returns how many."""
        return self.recalibrator.observe(stamp, xy)

    def gap(self, history: InteractionHistory) -> Optional[float]:
        """m, s_ov - s_ev of the history's last step: which calibration group its prediction is in
        (None when the recalibrator has one group)."""
        if self.recalibrator.settings.band is None or len(history.ov_frenet) == 0 or len(history.ev_frenet) == 0:
            return None
        return float(self.track.gap(history.ov_frenet[-1, 0], history.ev_frenet[-1, 0]))

    def predict(self, history: InteractionHistory) -> TrajectoryDistribution:
        return self.recalibrator.calibrate(self.inner.predict(history), self.gap(history))

    @property
    def batch_key(self):
        inner = self.inner.batch_key
        return None if inner is None else ("calibrated", inner)

    def predict_many(self, predictors: Sequence["CalibratedPredictor"], histories: Sequence[InteractionHistory]
                     ) -> List[TrajectoryDistribution]:
        """The wrapped predictors' batch, each prediction through its own recalibrator."""
        predictions = self.inner.predict_many([predictor.inner for predictor in predictors], histories)
        return [predictor.recalibrator.calibrate(prediction, predictor.gap(history))
                for predictor, prediction, history in zip(predictors, predictions, histories)]

    def twin(self) -> "CalibratedPredictor":
        """Another OV's predictor (`base.Predictor.twin`) with a recalibrator of its own, at the start
        this one had (the same settings and offline calibration)."""
        start = self.recalibrator
        return CalibratedPredictor(self.inner.twin(), OnlineRecalibrator(start.settings, start.horizon, start.offline))

    def calibration_status(self) -> dict:
        """The recalibrator's state (`calibration.OnlineRecalibrator.status`)."""
        return self.recalibrator.status()


def recalibrated(predictor: Predictor, settings: CalibrationSettings,
                 offline: Optional[OfflineCalibration] = None) -> Predictor:
    """`predictor` recalibrated by `settings` from the offline calibration of its model
    (`offline`, None: scale 1); `predictor` itself when the mode is "none"."""
    if settings.mode == "none":
        return predictor
    return CalibratedPredictor(predictor, OnlineRecalibrator(settings, predictor.horizon, offline))
