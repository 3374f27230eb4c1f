"""Build a predictor by name: the one place the simulator, the experiment and the node ask.

`create_predictor(name, track, options)` resolves the predictor's options once
(`predictor_config.predictor_options`: config/predictor.yaml's `common` and `predictors.<name>`,
then what the caller changes, such as `model_dir`, `seed` or `calibration`; a caller that
resolved them already, a node, passes the `PredictorOptions` themselves) and builds it in one
pass from them: each entry of `FACTORIES` maps a name to a factory `(track, options) ->
Predictor`. The learned kinds are `kinds.KINDS`, loaded through their family (`families.py`).
Unless its `calibration` option is "none", the predictor comes wrapped in a
`calibrated.CalibratedPredictor` that recalibrates its covariances (`calibration.py`), starting
from its model's offline calibration (from model.json); a model without one starts at scale 1,
with a logged warning. A factory for a name that config/predictor.yaml does not configure (a
test's or a plug-in's) is given the caller's options as they are, and wraps nothing.
"""
import logging
from typing import Callable, Dict, Union

from ..errors import InputError
from ..track import Track
from .base import Predictor
from .calibrated import recalibrated
from .cav import ConstantVelocityPredictor
from .kinds import KINDS
from .nmpc import OpponentPlanPredictor
from .predictor_config import calibration_settings, load_predictor_config, predictor_options
from .settings import LearnedOptions, PredictorOptions

LOG = logging.getLogger(__name__)


def _fixed_circle(predictor_class) -> Callable[[Track, PredictorOptions], Predictor]:
    """CAV or NMPC(GT): a deterministic predictor with the fixed circle `fixed_sigma`."""
    def factory(track: Track, options: PredictorOptions) -> Predictor:
        predictor = predictor_class(track, horizon=options.horizon, dt=options.dt, sigma=options.fixed_sigma)
        return recalibrated(predictor, calibration_settings(options))
    return factory


def _learned(kind: str) -> Callable[[Track, LearnedOptions], Predictor]:
    def factory(track: Track, options: LearnedOptions) -> Predictor:
        from .families import learned_predictor  # torch and gpytorch load only when a learned model is asked for

        predictor, offline = learned_predictor(kind, track, options)
        if offline is None and options.calibration != "none":
            LOG.warning("the %s model in %s has no offline calibration in its model.json: its covariances start "
                        "at scale 1 (add one with `kmdkl-racing calibrate --model-dir %s --data DATASET...`)",
                        kind, options.model_dir, options.model_dir)
        return recalibrated(predictor, calibration_settings(options), offline)
    return factory


FACTORIES: Dict[str, Callable[[Track, PredictorOptions], Predictor]] = {
    predictor.name: _fixed_circle(predictor) for predictor in (ConstantVelocityPredictor, OpponentPlanPredictor)}
FACTORIES.update((kind, _learned(kind)) for kind in KINDS)


def predictor_names():
    return sorted(FACTORIES)


def create_predictor(name: str, track: Track, options: Union[None, dict, PredictorOptions] = None) -> Predictor:
    """The predictor called `name`, built from its options (see the module docstring): a dict of
    what the caller changes of config/predictor.yaml's, or the resolved `PredictorOptions`;
    recalibrated unless its `calibration` is "none"; unknown names are an InputError."""
    if name not in FACTORIES:
        raise InputError("unknown predictor %r; choose one of %s" % (name, ", ".join(predictor_names())))
    if not isinstance(options, PredictorOptions):
        config = load_predictor_config()
        if name not in config.options:  # a factory registered by a test or a plug-in
            return FACTORIES[name](track, dict(options or {}))
        options = predictor_options(name, config, options)
    return FACTORIES[name](track, options)
