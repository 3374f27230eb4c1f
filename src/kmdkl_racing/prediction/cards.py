"""Model cards: what a model.json records of where a model comes from, and its id.

`kmdkl-racing train` and `kmdkl-racing finetune` write, beside the architecture and the weights'
hash (`storage.py`):

    id          "<kind>-<first 12 hex digits of weights_sha256>" (`model_id`; a model.json
                written before cards has the same id, computed from its weights' hash)
    parent      a fine-tune's parent model: its id, directory, kind and weights_sha256 (null
                for a model trained from scratch)
    package     the release (`release.VERSION`, package.xml's) and git commit (with `dirty`:
                uncommitted changes) of the code that trained it (`package_info`)
    data        the pooled datasets' names and hash, track, window counts per split, races,
                and `sources`: per dataset its name, content hash (`data.dataset.dataset_hash`),
                races, windows, policy, simulation profile, collecting predictors, seed and the
                bags it was extracted from (`dataset_sources`)
    training    epochs, best epoch, stopping reason, seconds and the settings (as before)
    validation_metrics   one-step NLL and the step-N errors on validation windows
    test_metrics         as before (the test split)
    probe       one validation window and the model's step-N mean on it (`probe_window`): the
                self-check of a hot swap (`model_swap.py`) predicts on it

`card_lines` is what `kmdkl-racing model-info` prints. Kept free of torch.
"""
import json
from pathlib import Path
from typing import Dict, List, Optional, Sequence

import numpy as np

from ..data.dataset import dataset_hash, read_metadata as read_dataset_metadata
from ..release import release_info

#: hex digits of the weights' SHA-256 in a model id
ID_DIGITS = 12
#: model.json keys of the card (`storage.py` holds the rest)
PROBE_KEY = "probe"


def model_id(metadata: dict) -> str:
    """The id of a model: its kind and the start of its weights' SHA-256 (so two models with the
    same weights have the same id, and a model.json written before cards has one too)."""
    digest = str(metadata.get("weights_sha256") or "")
    return "%s-%s" % (metadata.get("kind", "model"), digest[:ID_DIGITS] if digest else "unhashed")


def package_info() -> Dict[str, Optional[object]]:
    """{"version", "commit", "dirty"} of the code running now (`release.release_info`)."""
    return release_info()


def dataset_sources(directories: Sequence, race_ids: np.ndarray) -> List[dict]:
    """Per dataset (in the order given, whose races are numbered in turn as `race_ids` number
    them): its name, content hash, races, windows and what it says of its origin."""
    sources, first = [], 0
    for directory in directories:
        metadata = read_dataset_metadata(directory)
        races = len(metadata.get("races", []))
        windows = int(np.sum((race_ids >= first) & (race_ids < first + races)))
        first += races
        bags = metadata.get("source_bags")
        sources.append({
            "name": Path(directory).name, "hash": dataset_hash([directory]), "races": races, "windows": windows,
            "policy": metadata.get("policy"), "profile": metadata.get("profile"),
            "collecting_predictors": metadata.get("collecting_predictors"), "seed": metadata.get("seed"),
            "bags": [Path(bag).name for bag in bags] if bags else None, "generator": metadata.get("generator"),
        })
    return sources


def probe_window(history, spec_dt: float, expected_xy) -> dict:
    """The probe of a model.json: an `InteractionHistory`'s arrays and the model's step-N mean
    (x, y) on it, rounded for the JSON."""
    def rounded(array):
        return np.round(np.asarray(array, dtype=float), 9).tolist()

    return {"ev_frenet": rounded(history.ev_frenet), "ov_frenet": rounded(history.ov_frenet),
            "ov_state": rounded(history.ov_state), "ev_plan": rounded(history.ev_plan), "dt": float(spec_dt),
            "expected_last_xy": rounded(expected_xy)}


def _number(value, digits: int = 4) -> str:
    if value is None:
        return "n/a"
    if isinstance(value, float):
        return ("%%.%dg" % digits) % value
    return str(value)


def _horizon_line(name: str, metrics: Optional[dict]) -> Optional[str]:
    if not metrics:
        return None
    return ("%s: step-%s lon MSE %s m^2, lat MSE %s m^2, NLL %s (%s windows)"
            % (name, metrics.get("step"), _number(metrics.get("longitudinal_mse")),
               _number(metrics.get("lateral_mse")), _number(metrics.get("nll")), metrics.get("windows")))


def card_lines(metadata: dict, directory=None) -> List[str]:
    """The model card of a model.json as readable lines (`kmdkl-racing model-info`)."""
    lines = ["model %s (%s)%s" % (model_id(metadata), metadata.get("kind"),
                                  "" if directory is None else " in %s" % directory)]
    if "id" not in metadata:
        lines.append("  (written before model cards: data sources, parent, package and validation metrics "
                     "are not recorded)")
    parent = metadata.get("parent")
    if parent:
        lines.append("parent: %s (%s)" % (parent.get("id"), parent.get("directory")))
    elif "id" in metadata:
        lines.append("parent: none (trained from scratch)")
    package = metadata.get("package")
    if package:
        commit = package.get("commit")
        lines.append("package: version %s, commit %s%s" % (
            package.get("version"), commit[:12] if commit else "unknown",
            " (with uncommitted changes)" if package.get("dirty") else ""))
    data = metadata.get("data", {})
    windows = data.get("windows", {})
    lines.append("data: %s on track %s, hash %s, %s races, windows %s" % (
        ", ".join(data.get("datasets", [])) or "?", data.get("track"), str(data.get("hash", "?"))[:12],
        data.get("races"), ", ".join("%s %s" % (k, windows[k]) for k in ("total", "train", "validation", "test")
                                     if k in windows)))
    for source in data.get("sources", []) or []:
        origin = []
        for key in ("policy", "profile", "seed"):
            if source.get(key) is not None:
                origin.append("%s %s" % (key, source[key]))
        if source.get("collecting_predictors"):
            origin.append("collected with %s" % "/".join(source["collecting_predictors"]))
        if source.get("bags"):
            origin.append("bags %s" % ", ".join(source["bags"]))
        lines.append("  %s: hash %s, %s races, %s windows%s" % (
            source.get("name"), str(source.get("hash"))[:12], source.get("races"), source.get("windows"),
            ("; " + ", ".join(origin)) if origin else ""))
    rehearsal = data.get("rehearsal")
    if rehearsal:
        lines.append("rehearsal: %s training and %s validation windows of %s" % (
            rehearsal.get("windows"), rehearsal.get("validation_windows"),
            ", ".join(source.get("name") for source in rehearsal.get("sources", []))))
    training = metadata.get("training", {})
    if training:
        settings = training.get("settings", {})
        lines.append("training: %s epochs, best %s (%s), validation NLL %s, %s s; seed %s, split %s by %s, "
                     "max %s epochs / %s min" % (
                         training.get("epochs_run"), training.get("best_epoch"), training.get("stopped_by"),
                         _number(training.get("best_validation_nll")), training.get("seconds"),
                         settings.get("seed"), settings.get("split"), settings.get("split_by"),
                         settings.get("max_epochs"), settings.get("max_minutes")))
        finetune = training.get("finetune")
        if finetune:
            lines.append("fine-tune: learning rates x%s, normalisation %s, held-out units of at most %s s, "
                         "time cap %s min" % (finetune.get("learning_rate_scale"), finetune.get("normalization"),
                                              finetune.get("segment_s"), finetune.get("time_cap_minutes")))
    validation = metadata.get("validation_metrics") or {}
    if validation.get("one_step_nll") is not None:
        lines.append("validation: one-step NLL %s" % _number(validation["one_step_nll"]))
    for name, metrics in (("validation", validation.get("horizon")),
                          ("test", (metadata.get("test_metrics") or {}).get("horizon"))):
        line = _horizon_line(name, metrics)
        if line:
            lines.append(line)
    calibration = metadata.get("calibration")
    if calibration:
        scales = calibration.get("covariance_scale") or []
        lines.append("offline calibration: %s windows (%s), step-N covariance scale %s" % (
            calibration.get("windows"), calibration.get("source"), _number(scales[-1]) if scales else "n/a"))
    else:
        lines.append("offline calibration: none")
    lines.append("probe window: %s" % ("stored" if metadata.get(PROBE_KEY) else "none (the self-check uses the "
                                                                               "default probe)"))
    return lines


def card_json(metadata: dict) -> str:
    """The card's fields as JSON (model-info --json): model.json without the arrays."""
    skipped = ("normalization", "feature_spec", PROBE_KEY)
    document = {key: value for key, value in metadata.items() if key not in skipped}
    document["id"] = model_id(metadata)
    training = dict(document.get("training", {}))
    training.pop("history", None)
    document["training"] = training
    return json.dumps(document, indent=1, sort_keys=True)
