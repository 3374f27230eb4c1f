"""The learned predictor kinds, registered by name: one `PredictorKind` spec per kind.

A spec names the kind's training settings (a dataclass of `settings.py`, read from
`training.<name>` of config/predictor.yaml), its family (the code that trains, loads and runs
its networks, shared by the kinds of one family: the one-step GP models rolled out by
Algorithm 1; the multi-step DNN) and, for a GP kind, its `GPVariant`. Training, loading, the
model files and the registry ask the spec instead of testing the kind's name.

A leaf: the specs name their family by a key, and `families.py` binds the keys to the
families' modules, so nothing here imports a family (or torch), and the registry, the config
reader and the CLI name the kinds without loading them. `ModelFamily` is the interface those
modules implement.
"""
import abc
from dataclasses import dataclass
from typing import Any, Callable, Dict, NamedTuple, Optional

from ..errors import InputError
from .settings import DNNTrainingSettings, GPTrainingSettings


class TrainedModel(NamedTuple):
    """A network in eval mode with what turns recorded states into its inputs."""

    network: Any            # torch.nn.Module
    normalization: Any      # normalization.Normalization
    spec: Any               # features.FeatureSpec


class ModelFamily(abc.ABC):
    """How the kinds of one family are trained, loaded from a model directory and wrapped as predictors."""

    def data_horizon(self, settings, horizon: int) -> int:
        """Future steps per training window that training needs (at least the prediction horizon)."""
        return horizon

    @abc.abstractmethod
    def train(self, kind: "PredictorKind", data, split, settings, track, horizon: int, rng, progress: bool,
              start: Optional[TrainedModel] = None, start_windows: int = 0):
        """Fit a network on `data` (`training_data.TrainingData`) with the epoch loop of
        `training.fit`; returns a `training.Fit`. A new network, or with `start` (a fine-tune)
        that model's network, trained further in its normalisation; `start_windows`: the training
        windows the parent was fitted to (a variational GP's ELBO counts them)."""

    @abc.abstractmethod
    def load(self, kind: "PredictorKind", directory):
        """(TrainedModel, metadata) of a model directory (`storage.py`); bad files are ModelFileErrors."""

    @abc.abstractmethod
    def predictor(self, kind: "PredictorKind", track, model: TrainedModel, options):
        """The `base.Predictor` around a trained model, with `settings.LearnedOptions`-like options."""

    def rollout_metrics(self, kind: "PredictorKind", track, model: TrainedModel, options,
                        evaluate: Callable) -> Dict[str, dict]:
        """The test metrics of full-horizon predictions, `evaluate(predictor)` per way of predicting;
        "horizon" is the one the predictor runs with."""
        return {"horizon": evaluate(self.predictor(kind, track, model, options))}


@dataclass(frozen=True)
class GPVariant:
    """What sets one GP kind apart from the others of its family."""

    window_encoder: bool    # the multi-scale causal CNN over the window (false: the current z_k, GPR)
    metric_losses: bool     # trained with L_dist and L_sense and their kernels k_phi, k_y (KM-DKL)


@dataclass(frozen=True)
class PredictorKind:
    """A learned predictor kind: its name, its training settings class and its family."""

    name: str
    settings: type                       # the dataclass of training.<name> (with training.common)
    family: str                          # its family's key in `families.FAMILIES` ("gp", "dnn")
    variant: Optional[GPVariant] = None  # the GP family's per-kind choices


# in the order the CLI lists them
KINDS: Dict[str, PredictorKind] = {kind.name: kind for kind in (
    PredictorKind("kmdkl", GPTrainingSettings, "gp", GPVariant(window_encoder=True, metric_losses=True)),
    PredictorKind("dkl", GPTrainingSettings, "gp", GPVariant(window_encoder=True, metric_losses=False)),
    PredictorKind("gpr", GPTrainingSettings, "gp", GPVariant(window_encoder=False, metric_losses=False)),
    PredictorKind("dnn", DNNTrainingSettings, "dnn"),
)}
MODEL_KINDS = tuple(KINDS)


def learned_kind(name: str) -> PredictorKind:
    """The spec of kind `name`; an unknown name is an InputError."""
    if name not in KINDS:
        raise InputError("unknown model %r; choose one of %s" % (name, MODEL_KINDS))
    return KINDS[name]
