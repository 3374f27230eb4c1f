"""`kmdkl-racing finetune`: continue training an existing model on new data (the car's own bags
between heats), instead of training from scratch (`kmdkl-racing train`).

    kmdkl-racing extract-bag heat1_*.bag --out datasets/heat1
    kmdkl-racing finetune --from config/models/kmdkl --data datasets/heat1 --out models/kmdkl_heat1

Works for every learned kind (the parent's model.json names it). The parent's normalisation is
kept, the new data is split into train / validation / test stretches for early stopping and the
metrics, the offline calibration is refitted on the validation stretches, and the whole run stops
within `--time-cap` minutes (default 4); the model card records the parent
(`prediction.finetune`, `prediction.cards`). Then `kmdkl-racing gate` decides whether it races.
"""
from ..errors import InputError
from ..paths import default_track_path
from ..prediction.features import TARGET_NAMES
from ..prediction.finetune import (DEFAULT_LEARNING_RATE_SCALE, DEFAULT_SEGMENT_S, DEFAULT_SPLIT,
                                   DEFAULT_TIME_CAP_MINUTES, FREEZABLE, FinetuneSettings, finetune_model)
from ..prediction.predictor_config import load_predictor_config
from ..track import Track


def add_arguments(parser) -> None:
    parser.add_argument("--from", dest="parent", required=True, metavar="MODEL_DIR",
                        help="the model to start from (model.json, model.pt), e.g. config/models/kmdkl")
    parser.add_argument("--data", required=True, nargs="+", metavar="DIR",
                        help="the new dataset directories (extract-bag or generate), pooled")
    parser.add_argument("--out", required=True, metavar="DIR", help="model directory to write")
    parser.add_argument("--rehearse", nargs="+", default=[], metavar="DIR",
                        help="earlier datasets (e.g. of the parent's opponents) mixed into the training split")
    parser.add_argument("--rehearsal-ratio", type=float, default=1.0,
                        help="rehearsal windows per new training window, at most (default 1)")
    parser.add_argument("--new-share", type=float, default=0.25,
                        help="with rehearsal: the new windows are repeated to be at least this share of an epoch "
                             "(default 0.25)")
    parser.add_argument("--time-cap", type=float, default=DEFAULT_TIME_CAP_MINUTES, metavar="MINUTES",
                        help="minutes for the whole fine-tune, loading to saved (default %g)"
                        % DEFAULT_TIME_CAP_MINUTES)
    parser.add_argument("--learning-rate-scale", type=float, default=DEFAULT_LEARNING_RATE_SCALE,
                        help="times config/predictor.yaml's learning rates (default %g)" % DEFAULT_LEARNING_RATE_SCALE)
    parser.add_argument("--segment-s", type=float, default=DEFAULT_SEGMENT_S,
                        help="s: the split keeps stretches of at most this long together (default %g)"
                        % DEFAULT_SEGMENT_S)
    parser.add_argument("--split", type=float, nargs=3, default=list(DEFAULT_SPLIT), metavar=("TRAIN", "VAL", "TEST"),
                        help="fractions of the new data's stretches (default %s)" % " ".join("%g" % f for f in DEFAULT_SPLIT))
    parser.add_argument("--freeze", nargs="+", default=[], choices=FREEZABLE, metavar="GROUP",
                        help="GP parameter groups left as the parent had them: %s" % ", ".join(FREEZABLE))
    parser.add_argument("--config", metavar="YAML", help="predictor config (default: config/predictor.yaml)")
    parser.add_argument("--track", metavar="YAML", help="track file (default: the L-shape track)")
    parser.add_argument("--seed", type=int, help="override training.common.seed")
    parser.add_argument("--max-epochs", type=int, help="override the epoch limit")
    parser.add_argument("--patience", type=int, help="override the early-stopping patience")
    parser.add_argument("--threads", type=int, help="torch threads (default: training.common.threads)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")


def run(args) -> int:
    for name in ("max_epochs", "patience", "threads"):
        value = getattr(args, name)
        if value is not None and value < 1:
            raise InputError("--%s must be at least 1, got %d" % (name.replace("_", "-"), value))
    config = load_predictor_config(args.config)
    track = Track.from_yaml(args.track or default_track_path())
    overrides = {key: value for key, value in (("seed", args.seed), ("max_epochs", args.max_epochs),
                                               ("patience", args.patience), ("threads", args.threads))
                 if value is not None}
    settings = FinetuneSettings(args.time_cap, args.learning_rate_scale, args.segment_s, args.rehearsal_ratio,
                                tuple(args.split), tuple(args.freeze), args.new_share)
    metadata = finetune_model(args.parent, args.data, args.out, track, config, settings, args.rehearse, overrides,
                              progress=not args.no_progress)
    summary = metadata["training"]
    start = summary.get("start_validation_nll")
    print("%s from %s: best epoch %d of %d (%s; epoch 0 is the parent), validation NLL %.4f (parent %s), "
          "%.0f s in all; saved %s to %s"
          % (metadata["kind"], metadata["parent"]["id"], summary["best_epoch"], summary["epochs_run"],
             summary["stopped_by"], summary["best_validation_nll"], "n/a" if start is None else "%.4f" % start,
             summary["total_seconds"], metadata["id"], args.out))
    windows = metadata["data"]["windows"]
    rehearsal = metadata["data"].get("rehearsal")
    print("new data: %d windows in %d stretches (train %d, validation %d, test %d)%s"
          % (windows["total"], metadata["data"]["units"], windows["train"], windows["validation"], windows["test"],
             "" if not rehearsal else "; rehearsal of %s: %d training, %d validation windows"
             % (", ".join(rehearsal["datasets"]), rehearsal["windows"], rehearsal["validation_windows"])))
    one_step = metadata["test_metrics"]["one_step"]
    print("test one-step MSE " + ", ".join("%s %.3g" % (name, one_step["mse"][name]) for name in TARGET_NAMES))
    for label, horizon in (("validation", metadata["validation_metrics"]["horizon"]),
                           ("test", metadata["test_metrics"]["horizon"])):
        print("%s step-%d: longitudinal MSE %.4f m^2, lateral MSE %.4f m^2, NLL %.3f (%d windows)"
              % (label, horizon["step"], horizon["longitudinal_mse"], horizon["lateral_mse"], horizon["nll"],
                 horizon["windows"]))
    return 0
