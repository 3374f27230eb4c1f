"""Build a predictor by name: the one place the simulator, the experiment and the node ask.

Each entry maps a name to a factory `(track, options) -> Predictor`; `options` holds the
predictor's settings from config/predictor.yaml (and `model_dir` for learned models).
"""
from typing import Callable, Dict, Optional

from ..errors import InputError
from ..track import Track
from .base import Predictor
from .cav import ConstantVelocityPredictor
from .kinds import MODEL_KINDS
from .nmpc import OpponentPlanPredictor
from .predictor_config import predictor_options


def _configured(name: str, options: dict) -> dict:
    """config/predictor.yaml's options for `name`, overridden by those given in code."""
    merged = predictor_options(name)
    merged.update(options)
    return merged


def _cav(track: Track, options: dict) -> Predictor:
    options = _configured("cav", options)
    return ConstantVelocityPredictor(track, horizon=options["horizon"], dt=options["dt"], sigma=options["fixed_sigma"])


def _nmpc(track: Track, options: dict) -> Predictor:
    options = _configured("nmpc", options)
    return OpponentPlanPredictor(track, horizon=options["horizon"], dt=options["dt"], sigma=options["fixed_sigma"])


def _learned(kind: str) -> Callable[[Track, dict], Predictor]:
    def factory(track: Track, options: dict) -> Predictor:
        from .loading import learned_predictor  # torch and gpytorch load only when a learned model is asked for

        return learned_predictor(kind, track, _configured(kind, options))
    return factory


FACTORIES: Dict[str, Callable[[Track, dict], Predictor]] = {"cav": _cav, "nmpc": _nmpc}
FACTORIES.update((kind, _learned(kind)) for kind in MODEL_KINDS)


def predictor_names():
    return sorted(FACTORIES)


def create_predictor(name: str, track: Track, options: Optional[dict] = None) -> Predictor:
    """The predictor called `name`, configured by `options`; unknown names are an InputError."""
    if name not in FACTORIES:
        raise InputError("unknown predictor %r; choose one of %s" % (name, ", ".join(predictor_names())))
    return FACTORIES[name](track, dict(options or {}))
