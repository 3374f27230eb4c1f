"""`kmdkl-racing calibrate`: add the offline calibration of its covariances to an existing model.

    kmdkl-racing calibrate --model-dir config/models/kmdkl --data datasets/aggressive datasets/passive

`kmdkl-racing train` writes the offline calibration into model.json itself; this command adds
(or refits) it for a model trained before it existed, or on other data. Given the model's own
training datasets (the same `dataset_hash` as in its model.json) it scores the validation
split, drawn as training drew it (model.json's split settings and seed); given other datasets
it scores all their windows (and says so). Up to `--windows` windows with a full horizon are
predicted with the model's own covariances and scored per step
(`prediction.training.offline_calibration_of`); model.json gets the `calibration` section
(`prediction.calibration.OfflineCalibration`), model.pt is not touched.
"""
from pathlib import Path

import numpy as np

from ..errors import InputError
from ..paths import default_track_path
from ..track import Track


def add_arguments(parser) -> None:
    parser.add_argument("--model-dir", required=True, metavar="DIR", help="model directory (model.json, model.pt)")
    parser.add_argument("--data", required=True, nargs="+", metavar="DIR", help="dataset directories")
    parser.add_argument("--windows", type=int,
                        help="windows to score (default: config/predictor.yaml training.common.calibration_windows)")
    parser.add_argument("--track", metavar="YAML", help="track file (default: the L-shape track)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the window draw and of the predictor's samples")


def calibrate_model(model_dir, data_dirs, track: Track, windows=None, seed: int = 0):
    """Fit and write the offline calibration of the model in `model_dir`; returns (calibration, source)."""
    from ..data.dataset import dataset_hash
    from ..prediction.features import FeatureSpec
    from ..prediction.predictor_config import load_predictor_config, predictor_options, training_settings
    from ..prediction.registry import create_predictor
    from ..prediction.storage import CALIBRATION_KEY, read_metadata, update_metadata
    from ..prediction.training import offline_calibration_of
    from ..prediction.training_data import load_training_data, split_indices

    metadata = read_metadata(model_dir)
    kind = metadata["kind"]
    config = load_predictor_config()
    options = predictor_options(kind, config, {"model_dir": str(model_dir), "calibration": "none", "seed": seed})
    predictor = create_predictor(kind, track, options)
    windows = windows if windows is not None else training_settings(kind, config).calibration_windows
    if windows < 1:
        raise InputError("--windows must be at least 1, got %d" % windows)
    data_dirs = [Path(d) for d in data_dirs]
    trained_on = metadata.get("data", {})
    same_data = trained_on.get("hash") == dataset_hash(data_dirs)
    if same_data:  # the training's order of datasets gives the training's race ids, hence its split
        names = list(trained_on.get("datasets", []))
        data_dirs.sort(key=lambda d: names.index(d.name) if d.name in names else len(names))
    spec = FeatureSpec.from_dict(metadata["feature_spec"])
    data = load_training_data(data_dirs, track, spec, predictor.horizon)
    if same_data:
        settings = metadata["training"]["settings"]
        indices = split_indices(data.race_ids, settings["split"], settings["seed"], settings["split_by"])[1]
        source = "validation"
    else:
        indices = np.arange(len(data))
        source = "datasets %s" % ", ".join(d.name for d in data_dirs)
    candidates = indices[data.has_future[indices]]
    if len(candidates) > windows:
        candidates = np.sort(np.random.default_rng(seed).choice(candidates, windows, replace=False))
    calibration = offline_calibration_of(predictor, data, candidates, track, source)
    update_metadata(model_dir, CALIBRATION_KEY, calibration.to_dict())
    return calibration, source


def run(args) -> int:
    track = Track.from_yaml(args.track or default_track_path())
    calibration, source = calibrate_model(args.model_dir, args.data, track, args.windows, args.seed)
    print("%s: offline calibration on %d windows (%s) written to its model.json"
          % (args.model_dir, calibration.windows, source))
    print("step            " + " ".join("%6d" % (h + 1) for h in range(calibration.horizon)))
    print("cov. scale      " + " ".join("%6.2f" % v for v in calibration.scales))
    print("1-sigma scale   " + " ".join("%6.2f" % v for v in calibration.one_sigma))
    for k in (1, 2):
        print("%d-sigma before  " % k + " ".join("%6.2f" % v for v in calibration.coverage_raw[k]))
        print("%d-sigma after   " % k + " ".join("%6.2f" % v for v in calibration.coverage_scaled[k]))
    print("(nominal coverage 0.39 at 1 sigma, 0.86 at 2 sigma)")
    return 0
