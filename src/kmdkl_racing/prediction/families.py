"""The learned kinds bound to their families: the one module that knows which code trains,
loads and runs each kind's networks (`FAMILIES`, `family_of`), and the predictor of a trained
model directory (`learned_predictor`).

    kinds.py        the specs: name, training settings, family key, GP variant (a leaf, no torch)
    gp_family.py    KM-DKL, DKL, GPR: `GPDynamicsModel` given its kind's `GPVariant`, Algorithm 1
    dnn_family.py   the DNN baseline
    families.py     this binding, above both; training, fine-tuning and the registry ask it

So a family module never looks a kind up by name and no module below imports one above: the
registry imports this module only when a learned predictor is asked for (torch loads then).
"""
from typing import Dict, NamedTuple, Optional

from ..track import Track
from .base import Predictor
from .calibration import OfflineCalibration
from .cards import model_id
from .dnn_family import DNN_FAMILY
from .gp_family import GP_FAMILY
from .kinds import ModelFamily, PredictorKind, learned_kind
from .loading import offline_calibration
from .settings import LearnedOptions
from .storage import ModelFileError

FAMILIES: Dict[str, ModelFamily] = {"gp": GP_FAMILY, "dnn": DNN_FAMILY}


def family_of(kind: PredictorKind) -> ModelFamily:
    """The family that trains, loads and runs the kinds like `kind`."""
    return FAMILIES[kind.family]


class LoadedPredictor(NamedTuple):
    """A trained model directory's predictor and what its model.json says of its covariances."""

    predictor: Predictor
    offline_calibration: Optional[OfflineCalibration]   # where a recalibrator starts; None: none (scale 1)


def learned_predictor(kind: str, track: Track, options: LearnedOptions) -> LoadedPredictor:
    """The predictor of the trained model in options.model_dir (with its id, `model_id`) and its
    model.json's offline calibration (None without one)."""
    predictor_kind = learned_kind(kind)
    family = family_of(predictor_kind)
    model, metadata = family.load(predictor_kind, options.model_dir)
    try:
        predictor = family.predictor(predictor_kind, track, model, options)
    except ValueError as error:  # the model's step or horizon does not fit the options
        raise ModelFileError("the model in %s cannot serve this predictor: %s" % (options.model_dir, error)) from error
    predictor.model_id = model_id(metadata)
    return LoadedPredictor(predictor, offline_calibration(options.model_dir, metadata, predictor.horizon))
