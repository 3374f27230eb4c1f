"""`kmdkl-racing make-models`: the shipped default models, regenerated from scratch.

Generates the default training datasets (config/datasets.yaml presets of the trained
policies) with the simulator, then trains every model on them pooled, exactly as
`kmdkl-racing generate` and `kmdkl-racing train` would, then fits the closed-loop calibrations
the shipped model of a kind carries (`CLOSED_LOOP_CALIBRATIONS`: calibrate-ood's conformal OOD
threshold, calibrate-band's passing-band scales), exactly as those commands would with the races
given there; `make models` and `kmdkl-racing evaluate --train` both run this.
"""
import argparse
import shutil
import time
from pathlib import Path
from typing import Dict, Optional, Sequence

from ..errors import InputError
from ..paths import config_path, default_track_path, package_root
from ..track import Track
from ..prediction.kinds import MODEL_KINDS

TRAINING_POLICIES = ("aggressive", "passive")
#: kind -> {command: races per trained policy}: the closed-loop calibrations (on races of the trained
#: policies at each command's own seeds) that the shipped model of the kind carries in model.json
#: (`calibration.band`: config/predictor.yaml gives KM-DKL `calibration_band`; `calibration.ood_conformal`),
#: fitted after training in this order: calibrate-band races one group, calibrate-ood the predictor as
#: configured, so its threshold is set on races like those it is used in (the band's scales in them)
CLOSED_LOOP_CALIBRATIONS: Dict[str, Dict[str, int]] = {"kmdkl": {"calibrate-band": 20, "calibrate-ood": 30}}


def closed_loop_calibrate(kind: str, model_dir, workers: Optional[int] = None) -> Dict[str, float]:
    """Run the kind's `CLOSED_LOOP_CALIBRATIONS` on `model_dir` as the commands would (their own
    flags and defaults, `--races` as given there); seconds per command."""
    from . import calibrate_band, calibrate_ood

    commands = {"calibrate-ood": calibrate_ood, "calibrate-band": calibrate_band}
    timings = {}
    for command, races in CLOSED_LOOP_CALIBRATIONS.get(kind, {}).items():
        parser = argparse.ArgumentParser(prog="kmdkl-racing " + command)
        commands[command].add_arguments(parser)
        flags = ["--model-dir", str(model_dir), "--predictor", kind, "--races", str(races)]
        args = parser.parse_args(flags + ([] if workers is None else ["--workers", str(workers)]))
        started = time.monotonic()
        commands[command].run(args)
        timings["%s_%s_s" % (command.replace("-", "_"), kind)] = time.monotonic() - started
    return timings


def make_models(datasets_dir=None, models_dir=None, kinds: Sequence[str] = MODEL_KINDS,
                workers: Optional[int] = None, progress: bool = True) -> dict:
    """Regenerate the datasets into `datasets_dir` and train `kinds` into `models_dir`/<kind>."""
    from .generate import collection_settings, dataset_presets, generate
    from ..session.config import RaceConfig
    from ..prediction.training import train_model

    datasets_dir = Path(datasets_dir) if datasets_dir else package_root() / "datasets"
    models_dir = Path(models_dir) if models_dir else config_path("models")
    unknown = [kind for kind in kinds if kind not in MODEL_KINDS]
    if unknown:
        raise InputError("unknown model(s) %s; choose from %s" % (unknown, list(MODEL_KINDS)))
    presets = dataset_presets()
    collection = collection_settings()
    timings = {}
    directories = []
    for policy in TRAINING_POLICIES:
        if policy not in presets:
            raise InputError("config/datasets.yaml has no preset for the training policy %s" % policy)
        preset = presets[policy]
        out = datasets_dir / policy
        shutil.rmtree(out, ignore_errors=True)
        base = RaceConfig.from_yaml(None, policy=policy, predictor=collection.collecting_predictors[0],
                                    seed=preset.seed, laps=preset.laps, profile=collection.profile)
        _, timings["generate_%s_s" % policy] = generate(base, preset.races, preset.seed, out, workers, progress,
                                                         collection.collecting_predictors)
        directories.append(out)
    track = Track.from_yaml(default_track_path())
    for kind in kinds:
        started = time.monotonic()
        train_model(kind, directories, models_dir / kind, track, progress=progress)
        timings["train_%s_s" % kind] = time.monotonic() - started
        timings.update(closed_loop_calibrate(kind, models_dir / kind, workers))
    return timings


def add_arguments(parser) -> None:
    parser.add_argument("--datasets", help="where the datasets go (default: datasets/ in the repository)")
    parser.add_argument("--out", help="model directory (default: config/models)")
    parser.add_argument("--models", nargs="+", default=list(MODEL_KINDS), help="which models to train")
    parser.add_argument("--workers", type=int, help="worker processes for the races (default: one per core)")


def run(args) -> int:
    timings = make_models(args.datasets, args.out, args.models, args.workers)
    print(", ".join("%s %.0f s" % (key[:-2], value) for key, value in timings.items()))
    return 0
