"""`kmdkl-racing extract-bag`: turn recorded rosbags into a training dataset.

Reading and resampling the bags is `data.bag`; the windows counted for the summary are the
predictor's (`prediction.features`). With `--prediction-topic`, the predictions recorded there
(TrajectoryPrediction, old recordings without the calibration fields included) are written
beside the dataset as `predictions.npz` (the race log's `pred_*` arrays: means, covariances,
covariance scales, OOD scores and flags) and scored against the OV's state stream as the race
scores its predictions (`session.scores.prediction_scores`): the coverage of the 1- and 2-sigma
ellipses at the last step, the median NLL, the share with the OOD flag up.
"""
import numpy as np

from ..data.bag import (READERS, BagError, StateStream, read_prediction_stream, read_state_streams, split_at_resets,
                        streams_to_races)
from ..data.dataset import write_dataset
from ..errors import InputError
from ..paths import default_track_path
from ..prediction.features import FeatureSpec, training_windows
from ..track import Track


def add_arguments(parser) -> None:
    parser.add_argument("bags", nargs="+", metavar="BAG", help="rosbag files recorded with launch/record.launch")
    parser.add_argument("--out", required=True, help="dataset directory to write")
    parser.add_argument("--track", default=str(default_track_path()), help="track YAML the bags were recorded on")
    parser.add_argument("--ev-topic", default="/ego/state", help="VehicleState topic of the EV")
    parser.add_argument("--ov-topic", default="/ego/opponent/state",
                        help="VehicleState topic of the OV (use /sim/opp/ground_truth for simulated ground truth)")
    parser.add_argument("--ov-car", default="",
                        help="the OV's car id when --ov-topic (and --prediction-topic) carry several cars: a race of "
                             "several OVs records them all on the EV's opponent/state (e.g. opp2)")
    parser.add_argument("--dt", type=float, default=0.05, help="s, sampling step of the dataset")
    parser.add_argument("--max-gap", type=float, default=0.25, help="s, a longer dropout splits the race")
    parser.add_argument("--min-duration", type=float, default=2.0, help="s, shorter pieces are dropped")
    parser.add_argument("--policy", default="unknown", help="label stored in the metadata (not used for training)")
    parser.add_argument("--prediction-topic", help="TrajectoryPrediction topic to extract and score against the "
                                                   "OV's states (e.g. /ego/opponent/prediction)")
    parser.add_argument("--reader", choices=READERS, default="auto",
                        help="rosbag (ROS's), rosbags (pure Python, from PyPI: no ROS needed) or auto (rosbag where "
                             "it can be imported)")


def run(args) -> int:
    spec = FeatureSpec()
    stride = int(round(spec.dt / args.dt)) if args.dt > 0 else 0
    if stride < 1 or abs(stride * args.dt - spec.dt) > 1e-9:
        raise InputError("--dt %g s must divide the model step %g s (e.g. 0.05 or 0.1)" % (args.dt, spec.dt))
    if args.max_gap <= args.dt:
        raise InputError("--max-gap must be larger than --dt")
    track = Track.from_yaml(args.track)
    races, warnings, reports, ov = [], [], [], StateStream()
    for path in args.bags:  # each bag is its own recording: their stamps must not interleave
        ev_bag, ov_bag, bag_reports = read_state_streams([path], args.ev_topic, args.ov_topic, args.reader,
                                                         args.ov_car)
        ov.extend(ov_bag)
        reports += bag_reports
        warnings += [w for report in bag_reports for w in report.warnings]
        parts, split_warnings = split_at_resets(ev_bag, ov_bag, path)
        warnings += split_warnings
        for part, (ev_part, ov_part) in enumerate(parts):
            source = path if len(parts) == 1 else "%s (recording %d of %d)" % (path, part + 1, len(parts))
            try:
                races += streams_to_races(track, ev_part, ov_part, args.dt, args.max_gap, args.min_duration, source)
            except BagError as error:
                if len(args.bags) == 1 and len(parts) == 1:
                    raise
                warnings.append("%s; skipped" % error)
    if not races:
        raise BagError("no stretch of at least %.1f s with both cars' states in %s" % (args.min_duration, args.bags))
    windows = sum(len(training_windows(track, r.arrays["ev_frenet"], r.arrays["ov_frenet"], spec, stride)[1])
                  for r in races)
    write_dataset(args.out, races, args.dt, track, policy=args.policy, source_bags=list(args.bags),
                  warnings=warnings, ev_topic=args.ev_topic, ov_topic=args.ov_topic)
    seconds = sum(float(r.arrays["t"][-1]) for r in races)
    print("wrote %s: %d race(s), %.1f s, %d training windows (read with %s)"
          % (args.out, len(races), seconds, windows, reports[0].reader if reports else args.reader))
    for text in warnings:
        print("warning: " + text)
    if args.prediction_topic:
        extract_predictions(args, ov, track)
    return 0


PREDICTIONS_FILE = "predictions.npz"


def extract_predictions(args, ov, track: Track) -> dict:
    """Write the predictions of `--prediction-topic` beside the dataset and print their scores."""
    from pathlib import Path

    from ..session.scores import prediction_scores

    stream, reports = read_prediction_stream(args.bags, args.prediction_topic, args.reader, args.ov_car)
    arrays = stream.arrays()
    if not len(arrays["pred_t"]):
        raise BagError("no TrajectoryPrediction on %s in %s" % (args.prediction_topic, args.bags))
    np.savez_compressed(Path(args.out) / PREDICTIONS_FILE, **arrays)
    ov_t, ov_states, _ = ov.arrays()
    log = dict(arrays, t=ov_t, ov_state=ov_states)
    mode = sorted(set(arrays["pred_calibration"].tolist()))
    calibrated = any(m != "none" for m in mode)
    scores = prediction_scores(track, log, float(np.median(arrays["pred_dt"])),
                               {"mode": "/".join(mode)} if calibrated else None)
    print("wrote %s: %d prediction(s) of %s (calibration %s)" % (Path(args.out) / PREDICTIONS_FILE,
                                                                len(arrays["pred_t"]), args.prediction_topic,
                                                                "/".join(mode)))
    if scores["prediction_coverage_2sigma"] is not None:
        print("last-step coverage against %s: 1-sigma %.2f, 2-sigma %.2f (nominal 0.39, 0.86), median NLL %.2f%s"
              % (args.ov_topic, scores["prediction_coverage_1sigma"], scores["prediction_coverage_2sigma"],
                 scores["prediction_nll_median"],
                 "" if scores["ood_flag_fraction"] is None else ", OOD flag up %.0f %%"
                 % (100.0 * scores["ood_flag_fraction"])))
    for text in (w for report in reports for w in report.warnings):
        print("warning: " + text)
    return scores

