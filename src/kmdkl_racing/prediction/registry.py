"""Build a predictor by name: the one place the simulator, the experiment and the node ask.

Each entry maps a name to a factory `(track, options) -> Predictor`; `options` holds the
predictor's settings from config/predictor.yaml (and `model_dir` for learned models).
"""
from typing import Callable, Dict, Optional

from ..errors import InputError
from ..track import Track
from .base import Predictor
from .cav import ConstantVelocityPredictor


def _cav(track: Track, options: dict) -> Predictor:
    return ConstantVelocityPredictor(track, horizon=options.get("horizon", 12), dt=options.get("dt", 0.1),
                                     sigma=options.get("fixed_sigma", 0.1))


FACTORIES: Dict[str, Callable[[Track, dict], Predictor]] = {
    "cav": _cav,
}


def predictor_names():
    return sorted(FACTORIES)


def create_predictor(name: str, track: Track, options: Optional[dict] = None) -> Predictor:
    """The predictor called `name`, configured by `options`; unknown names are an InputError."""
    if name not in FACTORIES:
        raise InputError("unknown predictor %r; choose one of %s" % (name, ", ".join(predictor_names())))
    return FACTORIES[name](track, dict(options or {}))
