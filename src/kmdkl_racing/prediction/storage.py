"""The model file format: a directory with a state dict and a JSON that describes it.

    DIR/model.pt     torch.save(state_dict); loaded with torch.load(weights_only=True)
    DIR/model.json   {"format": 1, "kind": "kmdkl" | "dkl" | "gpr" | "dnn",
                      "architecture": {...}, "normalization": {...}, "feature_spec": {...},
                      "weights_sha256": "...", "training": {...}, "data": {...},
                      "test_metrics": {...}, "calibration": {...},
                      "id": "...", "parent": {...}, "package": {...}, "validation_metrics": {...},
                      "probe": {...}}

The JSON holds everything needed to rebuild the network before the weights are loaded
(architecture, normalisation constants, FeatureSpec) and what it was trained on (the
datasets' `dataset_hash`, the training settings and the test metrics) and, optionally, the
offline calibration of its covariances on the validation split (`calibration.py`; models
without one load with scale 1 and a warning). The SHA-256 of
model.pt ties the two files together, so a weights file from another training run is
refused instead of silently mispredicting. The model card (`id`, `parent`, `package`, the data's
`sources`, `validation_metrics`, `probe`) is `cards.py`'s; `save_model` writes the `id`.
"""
import hashlib
import io
import json
from pathlib import Path
from typing import Dict, Tuple

import torch

from .. import versions
from ..errors import InputError
from .cards import model_id
from .kinds import MODEL_KINDS

versions.require(torch)  # refuse a torch that cannot load the weights as below (weights_only)

FORMAT_VERSION = 1
WEIGHTS_FILE = "model.pt"
METADATA_FILE = "model.json"
#: model.json's optional offline calibration (`calibration.OfflineCalibration.to_dict`)
CALIBRATION_KEY = "calibration"


class ModelFileError(InputError):
    """A model directory that cannot be used; the message names the file and the problem."""


def save_model(directory, state_dict: Dict[str, torch.Tensor], metadata: dict) -> Path:
    """Write model.pt and model.json into `directory` (created if needed); returns the directory."""
    out = Path(directory)
    out.mkdir(parents=True, exist_ok=True)
    buffer = io.BytesIO()
    torch.save({key: value.detach().cpu().clone() for key, value in state_dict.items()}, buffer)
    weights = buffer.getvalue()
    (out / WEIGHTS_FILE).write_bytes(weights)
    document = dict(metadata, format=FORMAT_VERSION, weights_sha256=hashlib.sha256(weights).hexdigest())
    document["id"] = model_id(document)
    _write_metadata(out / METADATA_FILE, document)
    return out


def _write_metadata(path: Path, document: dict) -> None:
    """model.json written to a temporary file and renamed, so a reader never sees half of it."""
    temporary = path.with_name(path.name + ".tmp")
    with open(temporary, "w") as handle:
        json.dump(document, handle, indent=1, sort_keys=True)
        handle.write("\n")
    temporary.replace(path)


def update_metadata(directory, key: str, value) -> Path:
    """Set `key` of an existing model.json (e.g. its offline calibration), keeping the rest,
    the weights hash included (model.pt is not touched); returns the JSON's path."""
    metadata = read_metadata(directory)
    metadata[key] = value
    path = Path(directory) / METADATA_FILE
    _write_metadata(path, metadata)
    return path


def read_metadata(directory) -> dict:
    """The parsed model.json of a model directory, checked for format and kind."""
    path = Path(directory) / METADATA_FILE
    if not Path(directory).is_dir():
        raise ModelFileError("model directory %s does not exist (train one with `kmdkl-racing train`)" % directory)
    try:
        with open(path) as handle:
            metadata = json.load(handle)
    except FileNotFoundError:
        raise ModelFileError("%s is missing: %s is not a model directory" % (path, directory)) from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as error:
        raise ModelFileError("cannot read %s: %s" % (path, error)) from error
    if not isinstance(metadata, dict) or metadata.get("format") != FORMAT_VERSION:
        found = metadata.get("format") if isinstance(metadata, dict) else type(metadata).__name__
        raise ModelFileError("%s has model format %r; this code reads format %d" % (path, found, FORMAT_VERSION))
    if metadata.get("kind") not in MODEL_KINDS:
        raise ModelFileError("%s names model kind %r; expected one of %s" % (path, metadata.get("kind"), MODEL_KINDS))
    return metadata


def load_model_files(directory, expected_kind: str) -> Tuple[dict, Dict[str, torch.Tensor]]:
    """(metadata, state_dict) of a model directory holding a model of `expected_kind`."""
    metadata = read_metadata(directory)
    json_path = Path(directory) / METADATA_FILE
    if metadata["kind"] != expected_kind:
        raise ModelFileError("%s describes a %r model, not the %r model asked for"
                             % (json_path, metadata["kind"], expected_kind))
    path = Path(directory) / WEIGHTS_FILE
    try:
        weights = path.read_bytes()
    except OSError as error:
        raise ModelFileError("cannot read the weights %s: %s" % (path, error)) from error
    if hashlib.sha256(weights).hexdigest() != metadata.get("weights_sha256"):
        raise ModelFileError("%s does not match %s (SHA-256 differs): the weights come from another training run "
                             "or the file is damaged" % (path, json_path))
    try:
        state = torch.load(io.BytesIO(weights), map_location="cpu", weights_only=True)
    except Exception as error:  # torch raises RuntimeError, UnpicklingError, EOFError, ... on a bad file
        raise ModelFileError("cannot load the weights %s: %s" % (path, error)) from error
    if not isinstance(state, dict) or not all(isinstance(value, torch.Tensor) for value in state.values()):
        raise ModelFileError("%s does not hold a state dict of tensors" % path)
    return metadata, state


def apply_state(module: torch.nn.Module, state: Dict[str, torch.Tensor], directory) -> None:
    """load_state_dict that reports missing, unexpected or mis-shaped weights as a ModelFileError."""
    path = Path(directory) / WEIGHTS_FILE
    try:
        module.load_state_dict(state, strict=True)
    except RuntimeError as error:
        raise ModelFileError("the weights in %s do not fit the architecture in %s: %s"
                             % (path, Path(directory) / METADATA_FILE, " ".join(str(error).split()))) from error
