"""Reading config/predictor.yaml into the typed settings of `settings.py`.

    common              the PredictorOptions of every predictor
    predictors.<name>   what predictor <name> changes of `common`; a learned kind's model_dir
                        (relative to the file's directory)
    training.common     the TrainingSettings of every kind
    training.<kind>     the rest of the kind's settings (`kinds.KINDS[kind].settings`)

The whole file is checked when it is read (`config_files.dataclass_from_dict` with
`required=True`): an unknown section, predictor, kind or key, a wrong type or a missing value
is an InputError that names the file and the key.
"""
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Dict, Optional

from ..config_files import dataclass_from_dict, load_yaml
from ..errors import InputError
from ..paths import config_path
from .calibration import CalibrationSettings
from .kinds import KINDS, MODEL_KINDS
from .settings import ADAPTATION_MODES, AdaptationSettings, LearnedOptions, PredictorOptions, TrainingSettings

SECTIONS = ("common", "predictors", "training")
BASELINES = ("cav", "nmpc")  # the predictors without a model file (built in registry.py)


@dataclass(frozen=True)
class PredictorConfig:
    """A checked predictor config: the options of every predictor, the training settings per kind."""

    path: Path
    options: Dict[str, PredictorOptions]
    training: Dict[str, TrainingSettings]


def default_config_path() -> Path:
    return config_path("predictor.yaml")


def _mapping(data, where: str, known=None) -> dict:
    """`data` checked to be a mapping (None: empty) whose keys are all in `known`."""
    data = {} if data is None else data
    if not isinstance(data, dict):
        raise InputError("%s must be a mapping, got %r" % (where, data))
    unknown = sorted(set(data) - set(known)) if known is not None else []
    if unknown:
        raise InputError("%s: unknown key(s) %s; known: %s" % (where, unknown, list(known)))
    return data


def load_predictor_config(path=None) -> PredictorConfig:
    """The checked config at `path` (default: config/predictor.yaml)."""
    path = Path(path) if path is not None else default_config_path()
    document = _mapping(load_yaml(path, "predictor config"), "predictor config %s" % path, SECTIONS)
    common = _mapping(document.get("common"), "%s: common" % path)
    dataclass_from_dict(PredictorOptions, common, "%s: common" % path, required=True)
    predictors = _mapping(document.get("predictors"), "%s: predictors" % path, BASELINES + MODEL_KINDS)
    options = {}
    for name in BASELINES + MODEL_KINDS:
        where = "%s: predictors.%s" % (path, name)
        section = dict(_mapping(predictors.get(name), where))
        if isinstance(section.get("model_dir"), str):
            section["model_dir"] = str(path.parent / section["model_dir"])
        kind = LearnedOptions if name in KINDS else PredictorOptions
        options[name] = dataclass_from_dict(kind, {**common, **section}, where, required=True)
        calibration_settings(options[name], where)
        adaptation_settings(options[name], where)
    training_sections = _mapping(document.get("training"), "%s: training" % path, ("common",) + MODEL_KINDS)
    training_common = _mapping(training_sections.get("common"), "%s: training.common" % path)
    training = {}
    for name, section in training_sections.items():
        if name != "common":
            where = "%s: training.%s (with training.common)" % (path, name)
            merged = {**training_common, **_mapping(section, "%s: training.%s" % (path, name))}
            training[name] = dataclass_from_dict(KINDS[name].settings, merged, where, required=True)
    return PredictorConfig(path, options, training)


def _overridden(settings, overrides: Optional[dict], where: str):
    """`settings` with the values in `overrides`, checked like the file's."""
    if not overrides:
        return settings
    return dataclass_from_dict(type(settings), dict(asdict(settings), **overrides), where, required=True)


def calibration_settings(options: PredictorOptions, where: str = "predictor options") -> CalibrationSettings:
    """The recalibration settings of a predictor's options; values no recalibrator can run with
    (an unknown mode, bounds that exclude 1, ...) are an InputError naming `where`."""
    settings = CalibrationSettings(options.calibration, options.calibration_step_size, options.calibration_bounds,
                                   options.ood_window, options.ood_thresholds, options.calibration_local_window,
                                   options.calibration_local_steps, options.ood_alarm,
                                   None if options.calibration_band is None else tuple(options.calibration_band),
                                   options.calibration_band_step_size)
    try:
        settings.check(where)
    except ValueError as error:
        raise InputError(str(error)) from None
    return settings


def adaptation_settings(options: PredictorOptions, where: str = "predictor options") -> AdaptationSettings:
    """The in-race adaptation settings of a predictor's options; an unknown mode or a value it
    cannot run with is an InputError naming `where`."""
    settings = options.adaptation_settings()
    problems = settings.problems()
    if options.adaptation not in ADAPTATION_MODES:
        problems.insert(0, "adaptation must be one of %s, got %r" % (", ".join(ADAPTATION_MODES), options.adaptation))
    if problems:
        raise InputError("%s: %s" % (where, "; ".join(problems)))
    return settings


def predictor_options(name: str, config: Optional[PredictorConfig] = None,
                      overrides: Optional[dict] = None) -> PredictorOptions:
    """The options of predictor `name` (`common` + `predictors.<name>`), then `overrides` given in code."""
    config = config if config is not None else load_predictor_config()
    if name not in config.options:
        raise InputError("predictor config %s has no options for the predictor %r" % (config.path, name))
    where = "options given for the %s predictor" % name
    options = _overridden(config.options[name], overrides, where)
    if overrides:
        calibration_settings(options, where)
        adaptation_settings(options, where)
    return options


def training_settings(kind: str, config: Optional[PredictorConfig] = None,
                      overrides: Optional[dict] = None) -> TrainingSettings:
    """The settings of training kind `kind` (`training.common` + `training.<kind>`), then `overrides`."""
    config = config if config is not None else load_predictor_config()
    if kind not in config.training:
        raise InputError("predictor config %s has no training.%s section" % (config.path, kind))
    return _overridden(config.training[kind], overrides, "training overrides of %s" % kind)
