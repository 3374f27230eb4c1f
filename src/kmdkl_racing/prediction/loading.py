"""Rebuilding trained models from their model directories (`storage.py`) and wrapping them as predictors."""
from functools import partial
from typing import Callable, Tuple

from ..track import Track
from .base import Predictor
from .dkl import GPDynamicsModel
from .dnn import DNNPredictor, MultiPathDNN
from .features import NUM_FEATURES, NUM_TARGETS, FeatureSpec
from .kinds import GP_KINDS
from .normalization import Normalization
from .rollout import SampledRolloutPredictor
from .storage import METADATA_FILE, ModelFileError, apply_state, load_model_files


def _described(directory, metadata: dict, target_shape) -> Tuple[Normalization, FeatureSpec]:
    where = "%s/%s" % (directory, METADATA_FILE)
    try:
        spec = FeatureSpec.from_dict(metadata["feature_spec"])
        normalization = Normalization.from_dict(metadata["normalization"], NUM_FEATURES, target_shape)
    except KeyError as error:
        raise ModelFileError("%s lacks the field %s" % (where, error)) from error
    except (TypeError, ValueError) as error:
        raise ModelFileError("%s: %s" % (where, error)) from error
    return normalization, spec


def _network(directory, build: Callable, *args):
    """build(*args) with the architecture of model.json; a bad one is a ModelFileError."""
    try:
        return build(*args)
    except (TypeError, ValueError, KeyError) as error:
        raise ModelFileError("%s/%s: bad architecture: %s" % (directory, METADATA_FILE, error)) from error


def load_gp_model(directory, kind: str):
    """(GPDynamicsModel in eval mode, Normalization, FeatureSpec, metadata) of a kmdkl/dkl/gpr directory."""
    metadata, state = load_model_files(directory, kind)
    normalization, spec = _described(directory, metadata, (NUM_TARGETS,))
    model = _network(directory, GPDynamicsModel, kind, metadata.get("architecture"))
    apply_state(model, state, directory)
    return model.eval(), normalization, spec, metadata


def load_dnn_model(directory):
    """(MultiPathDNN in eval mode, Normalization, FeatureSpec, metadata) of a dnn directory."""
    metadata, state = load_model_files(directory, "dnn")
    model = _network(directory, MultiPathDNN, metadata.get("architecture"))
    normalization, spec = _described(directory, metadata, (model.horizon, NUM_TARGETS))
    apply_state(model, state, directory)
    return model.eval(), normalization, spec, metadata


def learned_predictor(kind: str, track: Track, options: dict) -> Predictor:
    """The predictor of a trained model; options: model_dir, horizon, dt, samples, seed, sample_noise."""
    if "model_dir" not in options:
        raise ModelFileError("no model_dir given for the %s predictor" % kind)
    directory = options["model_dir"]
    horizon, dt = int(options.get("horizon", 12)), float(options.get("dt", 0.1))
    samples, seed = int(options.get("samples", 25)), options.get("seed", 0)
    if kind in GP_KINDS:
        model, normalization, spec, _ = load_gp_model(directory, kind)
        predictor = partial(SampledRolloutPredictor, name=kind, sample_noise=options.get("sample_noise", True))
    else:
        model, normalization, spec, _ = load_dnn_model(directory)
        predictor = DNNPredictor
    try:
        return predictor(track, model, normalization, spec, samples=samples, horizon=horizon, dt=dt, seed=seed)
    except ValueError as error:  # the model's step or horizon does not fit the options
        raise ModelFileError("the model in %s cannot serve this predictor: %s" % (directory, error)) from error
