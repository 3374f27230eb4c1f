"""Reading config/predictor.yaml: runtime options per predictor and training settings per model."""
import copy
from pathlib import Path
from typing import Optional

from ..config_files import load_yaml
from ..errors import InputError
from ..paths import config_path

SECTIONS = ("common", "predictors", "training")
TRAINING_KEYS = ("seed", "split", "max_epochs", "patience", "max_minutes", "evaluation_windows", "batch_size",
                 "architecture")
GP_TRAINING_KEYS = ("learning_rates", "losses")


class PredictorConfigError(InputError):
    """A predictor configuration file that cannot be used."""


def default_config_path() -> Path:
    return config_path("predictor.yaml")


def load_predictor_config(path=None) -> dict:
    """The parsed YAML, checked for its sections; model_dir values made absolute (relative to config/)."""
    path = Path(path) if path is not None else default_config_path()
    data = load_yaml(path, "predictor config", PredictorConfigError)
    if not isinstance(data, dict) or set(data) - set(SECTIONS):
        raise PredictorConfigError("predictor config %s must be a mapping with the sections %s"
                                   % (path, ", ".join(SECTIONS)))
    for section in SECTIONS:
        if not isinstance(data.get(section, {}), dict):
            raise PredictorConfigError("%s: section %r must be a mapping" % (path, section))
    for name, options in (data.get("predictors") or {}).items():
        if not isinstance(options, dict):
            raise PredictorConfigError("%s: predictors.%s must be a mapping" % (path, name))
        if "model_dir" in options:
            options["model_dir"] = str(path.parent / options["model_dir"])
    return data


def predictor_options(name: str, path=None, config: Optional[dict] = None) -> dict:
    """`common` merged with `predictors.<name>` (a copy; the caller may change it)."""
    config = config if config is not None else load_predictor_config(path)
    options = dict(config.get("common") or {})
    options.update((config.get("predictors") or {}).get(name) or {})
    return copy.deepcopy(options)


def training_settings(model: str, path=None, config: Optional[dict] = None) -> dict:
    """`training.common` merged with `training.<model>`; a missing model section is an error."""
    config = config if config is not None else load_predictor_config(path)
    training = config.get("training") or {}
    if model not in training:
        raise PredictorConfigError("predictor config has no training.%s section" % model)
    settings = dict(training.get("common") or {})
    settings.update(training[model] or {})
    required = TRAINING_KEYS + (("learning_rate",) if model == "dnn" else GP_TRAINING_KEYS)
    missing = [key for key in required if key not in settings]
    if missing:
        raise PredictorConfigError("predictor config: training.%s (with training.common) lacks %s"
                                   % (model, ", ".join(missing)))
    return copy.deepcopy(settings)
