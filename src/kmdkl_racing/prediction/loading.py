"""Rebuilding trained models from their model directories (`storage.py`): what the families'
loaders share (`gp_family.py`, `dnn_family.py`), each turning a bad model.json into a
ModelFileError that names the file, and the offline calibration a model.json holds.
"""
from typing import Callable, Optional, Tuple

from ..config_files import dataclass_from_dict
from ..errors import InputError
from .calibration import OfflineCalibration
from .features import NUM_FEATURES, FeatureSpec
from .normalization import Normalization
from .storage import CALIBRATION_KEY, METADATA_FILE, ModelFileError


def read_description(directory, metadata: dict, target_shape) -> Tuple[Normalization, FeatureSpec]:
    """The normalisation and the feature spec of model.json."""
    where = "%s/%s" % (directory, METADATA_FILE)
    try:
        spec = FeatureSpec.from_dict(metadata["feature_spec"])
        normalization = Normalization.from_dict(metadata["normalization"], NUM_FEATURES, target_shape)
    except KeyError as error:
        raise ModelFileError("%s lacks the field %s" % (where, error)) from error
    except (TypeError, ValueError) as error:
        raise ModelFileError("%s: %s" % (where, error)) from error
    return normalization, spec


def build_network(directory, metadata: dict, architecture_class: type, build: Callable,
                  added: Optional[dict] = None):
    """build(architecture) with model.json's architecture read as `architecture_class`; `added`:
    keys the class gained after models were written, with the values that mean "as before"."""
    where = "%s/%s" % (directory, METADATA_FILE)
    stored = metadata.get("architecture")
    if isinstance(stored, dict) and added:
        stored = {**added, **stored}
    try:
        architecture = dataclass_from_dict(architecture_class, stored, "%s: architecture" % where, required=True)
    except InputError as error:
        raise ModelFileError(str(error)) from error
    try:
        return build(architecture)
    except ValueError as error:
        raise ModelFileError("%s: bad architecture: %s" % (where, error)) from error


def offline_calibration(directory, metadata: dict, horizon: int) -> Optional[OfflineCalibration]:
    """model.json's offline calibration (`calibration.OfflineCalibration`), None when it has none
    (models trained before it existed); a malformed one is a ModelFileError."""
    data = metadata.get(CALIBRATION_KEY)
    if data is None:
        return None
    try:
        return OfflineCalibration.from_dict(data, horizon)
    except ValueError as error:
        raise ModelFileError("%s/%s: %s" % (directory, METADATA_FILE, error)) from error

