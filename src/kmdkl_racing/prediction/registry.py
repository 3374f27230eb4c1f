"""Build a predictor by name: the one place the simulator, the experiment and the node ask.

Each entry maps a name to a factory `(track, options) -> Predictor`; `options` are what the
caller changes of the predictor's options in config/predictor.yaml (`predictor_config`), such
as `model_dir`, `seed` or `calibration`. The learned kinds are `kinds.KINDS`. Unless its
`calibration` option is "none", the predictor comes wrapped in a
`calibrated.CalibratedPredictor` that recalibrates its covariances (`calibration.py`),
starting from its model's offline calibration (`Predictor.offline_calibration`, from
model.json); a model without one starts at scale 1, with a logged warning.
"""
import logging
from typing import Callable, Dict, Optional

from ..errors import InputError
from ..track import Track
from .base import Predictor
from .calibrated import CalibratedPredictor
from .calibration import CalibrationSettings, OnlineRecalibrator
from .cav import ConstantVelocityPredictor
from .kinds import KINDS
from .nmpc import OpponentPlanPredictor
from .predictor_config import calibration_settings, load_predictor_config, predictor_options

LOG = logging.getLogger(__name__)


def _fixed_circle(predictor_class) -> Callable[[Track, dict], Predictor]:
    """CAV or NMPC(GT): a deterministic predictor with the fixed circle `fixed_sigma`."""
    def factory(track: Track, options: dict) -> Predictor:
        options = predictor_options(predictor_class.name, overrides=options)
        return predictor_class(track, horizon=options.horizon, dt=options.dt, sigma=options.fixed_sigma)
    return factory


def _learned(kind: str) -> Callable[[Track, dict], Predictor]:
    def factory(track: Track, options: dict) -> Predictor:
        from .families import learned_predictor  # torch and gpytorch load only when a learned model is asked for

        options = predictor_options(kind, overrides=options)
        predictor = learned_predictor(kind, track, options)
        if predictor.offline_calibration is None and options.calibration != "none":
            LOG.warning("the %s model in %s has no offline calibration in its model.json: its covariances start "
                        "at scale 1 (add one with `kmdkl-racing calibrate --model-dir %s --data DATASET...`)",
                        kind, options.model_dir, options.model_dir)
        return predictor
    return factory


FACTORIES: Dict[str, Callable[[Track, dict], Predictor]] = {
    predictor.name: _fixed_circle(predictor) for predictor in (ConstantVelocityPredictor, OpponentPlanPredictor)}
FACTORIES.update((kind, _learned(kind)) for kind in KINDS)


def predictor_names():
    return sorted(FACTORIES)


def _calibration(name: str, options: dict) -> Optional[CalibrationSettings]:
    """The recalibration settings of predictor `name`, None for one config/predictor.yaml does
    not configure (a factory registered by a test or a plug-in)."""
    config = load_predictor_config()
    if name not in config.options:
        return None
    return calibration_settings(predictor_options(name, config, options))


def create_predictor(name: str, track: Track, options: Optional[dict] = None) -> Predictor:
    """The predictor called `name`, configured by `options` (recalibrated unless its
    `calibration` is "none"); unknown names are an InputError."""
    if name not in FACTORIES:
        raise InputError("unknown predictor %r; choose one of %s" % (name, ", ".join(predictor_names())))
    options = dict(options or {})
    predictor = FACTORIES[name](track, options)
    settings = _calibration(name, options)
    if settings is None or settings.mode == "none":
        return predictor
    return CalibratedPredictor(predictor, OnlineRecalibrator(settings, predictor.horizon,
                                                             predictor.offline_calibration))
