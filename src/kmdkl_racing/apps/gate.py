"""`kmdkl-racing gate`: may a candidate model race in place of the baseline? Both are replayed
open loop on the same held-out logs, and the candidate passes when it is not worse on any metric
beyond the paired interval, on every group of logs.

    kmdkl-racing gate --baseline config/models/kmdkl --candidate models/kmdkl_heat1 \\
        --logs datasets/heat2_cooperative datasets/heldout_aggressive datasets/heldout_passive

**Logs.** Each `--logs DIR` is one group: a dataset directory (`kmdkl-racing extract-bag` from
bags, or `kmdkl-racing generate`), none of whose races either model was trained on. Every race
of it is replayed with `open_loop.replay`, as the open-loop tables replay races: at every 0.1 s
from the first time both cars have a full history, while the horizon lies inside the race, each
model predicts from the dataset's states (the EV's recorded future standing in for its plan, as
in the training's test metrics) and is scored against the OV's recorded states; a recalibrated
model observes the OV as it goes, as on the car. Both models predict at the same rows with the
same seed.

**Metrics** (at the last step, 1.2 s ahead): longitudinal and lateral MSE, their sum, the mean
2-D NLL, and the coverage of the 1- and 2-sigma ellipses (nominal 0.39 and 0.86).

**Paired intervals.** The predictions of a race are cut into blocks of `--block-s` seconds
(default 10 s, longer than the 1.2 s over which errors are correlated); the block is the unit
of a paired bootstrap (`stats.paired`, `--resamples` resamples, seeded) of the difference
candidate - baseline of each metric's ratio of sums, with the sign-flip p-value of the same
difference. For the coverages the compared quantity is the distance from nominal,
|coverage - nominal| (an ellipse too large or too small is worse), bootstrapped on the same
resamples.

**The rule.** The candidate fails a group when, for any metric, the whole interval of its
difference lies on the worse side of the baseline by more than the margin (`--margin`, a fraction
of the baseline's value for the MSEs and the NLL, default 0; `--coverage-margin`, absolute, for
the coverages, default 0); when it gave any non-finite prediction or raised where the baseline
did not; or when a group has fewer than `MIN_BLOCKS` (5) blocks (no interval that can tell).
It passes when no group fails.
`gate.json` (default CANDIDATE/gate.json) holds the verdict, the rule, the settings and every
figure; the exit status is 0 on pass, 1 on fail (2 on bad input).
"""
import json
import math
from pathlib import Path
from typing import Dict, List, Optional, Sequence

import numpy as np

from .. import metrics
from ..data.dataset import read_dataset
from ..errors import InputError
from ..paths import default_track_path
from ..track import Track
from .stats import Bootstrap, SignFlip, paired

FORMAT = 1
#: blocks a group needs for an interval that can say anything (with 2, the sign-flip p is at least 0.25)
MIN_BLOCKS = 5
METRICS = ("lon_mse", "lat_mse", "mse", "nll", "coverage_1", "coverage_2")
LABELS = {"lon_mse": "step-12 lon MSE (m^2)", "lat_mse": "step-12 lat MSE (m^2)",
          "mse": "step-12 lon+lat MSE (m^2)", "nll": "step-12 NLL", "coverage_1": "1-sigma coverage",
          "coverage_2": "2-sigma coverage"}
NOMINAL = {"coverage_1": float(metrics.NOMINAL_COVERAGE[1]), "coverage_2": float(metrics.NOMINAL_COVERAGE[2])}
RULE = ("fail a group when any metric's paired interval of candidate - baseline lies wholly on the worse side "
        "beyond the margin (MSE, NLL: higher is worse, margin a fraction of the baseline's value; coverage: "
        "farther from nominal is worse, margin absolute), when the candidate gave a non-finite prediction or "
        "raised, or when the group has fewer than %d blocks; pass when no group fails" % MIN_BLOCKS)


def add_arguments(parser) -> None:
    parser.add_argument("--baseline", required=True, metavar="MODEL_DIR", help="the model racing now")
    parser.add_argument("--candidate", required=True, metavar="MODEL_DIR", help="the model that would replace it")
    parser.add_argument("--logs", required=True, nargs="+", metavar="DIR",
                        help="held-out dataset directories, one group each (extract-bag or generate)")
    parser.add_argument("--out", metavar="JSON", help="where gate.json goes (default: CANDIDATE/gate.json)")
    parser.add_argument("--calibration", choices=("online", "offline", "none"),
                        help="recalibration of both models' covariances (default: config/predictor.yaml's)")
    parser.add_argument("--block-s", type=float, default=10.0, help="s of predictions per bootstrap unit (default 10)")
    parser.add_argument("--confidence", type=float, default=0.95, help="of the paired intervals (default 0.95)")
    parser.add_argument("--resamples", type=int, default=2000, help="bootstrap resamples (default 2000)")
    parser.add_argument("--margin", type=float, default=0.0,
                        help="fraction of the baseline's MSE / NLL the candidate may be worse by (default 0)")
    parser.add_argument("--coverage-margin", type=float, default=0.0,
                        help="how much farther from nominal the coverage may be (default 0)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the predictors' samples and the bootstrap")
    parser.add_argument("--track", metavar="YAML", help="track file (default: the L-shape track)")


def log_of(track: Track, arrays: Dict[str, np.ndarray], horizon: int, dt: float) -> Dict[str, np.ndarray]:
    """An open-loop log (`open_loop.replay`'s keys) of a dataset race: its states, and as each car's
    plan at every row its recorded states over the next horizon + 1 steps (times past the race's
    end clipped to it)."""
    t = np.asarray(arrays["t"], dtype=float)
    log = {key: np.asarray(arrays[key], dtype=float) for key in ("ev_frenet", "ov_frenet", "ov_state")}
    log["t"] = t
    times = np.minimum(t[:, None] + dt * np.arange(horizon + 2)[None, :], t[-1])
    for car in ("ev", "ov"):
        future = metrics.actual_frenet_at(track, times.ravel(), t, log["%s_frenet" % car])
        log["%s_plan_frenet" % car] = future.reshape(len(t), horizon + 2, 4)
    return log


def _race_scores(track, log, predictors, seed: int):
    """Per model the last-step scores of every prediction on one race's log: {label: arrays}, or
    {label: "error text"} for a model that raised; and the prediction times."""
    from .open_loop import prediction_ticks, replay

    dt = predictors[0][1].dt
    horizon = predictors[0][1].horizon
    sample_dt = float(np.median(np.diff(log["t"]))) if len(log["t"]) > 1 else dt
    stride = max(int(round(dt / sample_dt)), 1)
    history = max(predictor.history_length for _, predictor in predictors)
    rows = prediction_ticks(log, stride, history, horizon * dt)
    out, times = {}, log["t"][rows]
    for label, predictor in predictors:
        predictor.reset(seed)
        try:
            scores = replay(track, log, predictor, rows, stride, plan_dt=dt)
        except Exception as error:  # a damaged candidate may raise: that is its verdict, not a crash
            out[label] = "%s: %s" % (type(error).__name__, " ".join(str(error).split())[:200])
            continue
        out[label] = {"lon2": scores.lon_error[:, -1] ** 2, "lat2": scores.lat_error[:, -1] ** 2,
                      "nll": scores.nll[:, -1], "inside_1": scores.inside_1[:, -1].astype(float),
                      "inside_2": scores.inside_2[:, -1].astype(float)}
    return out, times


def _unit_sums(per_race: List[dict], label: str, blocks: List[np.ndarray], units: int) -> Dict[str, np.ndarray]:
    """Per block: the sums of each score and the count of predictions."""
    sums = {key: np.zeros(units) for key in ("lon2", "lat2", "nll", "inside_1", "inside_2", "count", "finite")}
    for race, block in zip(per_race, blocks):
        scores = race[label]
        finite = np.ones(len(block), bool)
        for key in ("lon2", "lat2", "nll"):
            finite &= np.isfinite(scores[key])
        np.add.at(sums["count"], block, 1.0)
        np.add.at(sums["finite"], block, finite.astype(float))
        for key in ("lon2", "lat2", "nll", "inside_1", "inside_2"):
            np.add.at(sums[key], block, np.where(finite, scores[key], 0.0))
    return sums


def _numerators(sums: Dict[str, np.ndarray], metric: str) -> np.ndarray:
    if metric == "mse":
        return sums["lon2"] + sums["lat2"]
    return sums[{"lon_mse": "lon2", "lat_mse": "lat2", "nll": "nll", "coverage_1": "inside_1",
                 "coverage_2": "inside_2"}[metric]]


def compare(base: Dict[str, np.ndarray], cand: Dict[str, np.ndarray], metric: str, bootstrap: Bootstrap,
            sign_flip: SignFlip, margin: float, coverage_margin: float) -> dict:
    """One metric of one group: both values, the paired difference candidate - baseline with its
    interval and p, the relative change, and whether the candidate is worse beyond the margin."""
    den = base["count"]
    num_b, num_c = _numerators(base, metric), _numerators(cand, metric)
    result = paired(num_c, num_b, den, den, bootstrap=bootstrap, sign_flip=sign_flip)
    value_b, value_c = num_b.sum() / den.sum(), num_c.sum() / den.sum()
    index = bootstrap.indices([0] * len(den))
    with np.errstate(invalid="ignore", divide="ignore"):
        sample_b = num_b[index].sum(axis=1) / den[index].sum(axis=1)
        sample_c = num_c[index].sum(axis=1) / den[index].sum(axis=1)
    row = {"baseline": float(value_b), "candidate": float(value_c), "difference": result["difference"],
           "low": result["low"], "high": result["high"], "p": result["p"], "units": result["n"]}
    if metric in NOMINAL:
        nominal = NOMINAL[metric]
        worse = np.abs(sample_c - nominal) - np.abs(sample_b - nominal)
        low, high = bootstrap.bounds(worse)
        row.update(nominal=nominal, worse_by=float(abs(value_c - nominal) - abs(value_b - nominal)),
                   worse_low=low, worse_high=high, threshold=float(coverage_margin))
    else:
        # relative to the baseline's magnitude (an NLL may be negative)
        relative_low, relative_high = bootstrap.bounds((sample_c - sample_b) / np.abs(sample_b))
        row.update(relative_change=float((value_c - value_b) / abs(value_b)) if value_b else float("nan"),
                   relative_low=relative_low, relative_high=relative_high,
                   worse_by=result["difference"], worse_low=result["low"], worse_high=result["high"],
                   threshold=float(margin * abs(value_b)))
    worse_low = row["worse_low"]
    row["worse"] = bool(np.isfinite(worse_low) and worse_low > row["threshold"])
    row["better"] = bool(np.isfinite(row["worse_high"]) and row["worse_high"] < 0.0)
    return row


def gate_group(track: Track, directory, predictors, seed: int, block_s: float, bootstrap: Bootstrap,
               sign_flip: SignFlip, margin: float, coverage_margin: float) -> dict:
    """Replay both models on every race of one dataset directory and compare them (see the module
    docstring); the group's entry of gate.json."""
    metadata, races = read_dataset(directory)
    horizon, dt = predictors[0][1].horizon, predictors[0][1].dt
    per_race, blocks, errors = [], [], {}
    units = 0
    for race in races:
        scores, times = _race_scores(track, log_of(track, race.arrays, horizon, dt), predictors, seed)
        failed = {label: value for label, value in scores.items() if isinstance(value, str)}
        if failed:
            for label, text in failed.items():
                errors.setdefault(label, []).append("%s: %s" % (race.meta.get("file", "race"), text))
            continue
        if not len(times):
            continue
        block = ((times - times[0]) // block_s).astype(int)
        _, block = np.unique(block, return_inverse=True)
        blocks.append(units + block)
        units += int(block.max()) + 1
        per_race.append(scores)
    group = {"name": Path(directory).name, "directory": str(directory), "policy": metadata.get("policy"),
             "races": len(races), "races_scored": len(per_race), "blocks": units,
             "predictions": int(sum(len(b) for b in blocks)), "metrics": {}, "failures": []}
    if "baseline" in errors:
        raise InputError("the baseline model raised on %s: %s" % (directory, "; ".join(errors["baseline"][:3])))
    if "candidate" in errors:
        group["failures"].append("the candidate raised on %d race(s): %s" % (len(errors["candidate"]),
                                                                            "; ".join(errors["candidate"][:3])))
        return group
    if units < MIN_BLOCKS:
        group["failures"].append("only %d block(s) of %g s of predictions, fewer than %d: no interval that can "
                                 "tell (give more logs or a shorter --block-s)" % (units, block_s, MIN_BLOCKS))
        return group
    sums = {label: _unit_sums(per_race, label, blocks, units) for label, _ in predictors}
    for label in ("baseline", "candidate"):
        group["%s_nonfinite" % label] = int(sums[label]["count"].sum() - sums[label]["finite"].sum())
    if group["candidate_nonfinite"] > group["baseline_nonfinite"]:
        group["failures"].append("the candidate gave %d non-finite prediction(s) (the baseline %d)"
                                 % (group["candidate_nonfinite"], group["baseline_nonfinite"]))
    for metric in METRICS:
        row = compare(sums["baseline"], sums["candidate"], metric, bootstrap, sign_flip, margin, coverage_margin)
        group["metrics"][metric] = row
        if row["worse"]:
            if metric in NOMINAL:
                group["failures"].append(
                    "%s: %.3f against the baseline's %.3f is farther from nominal %.2f by %.3f [%.3f, %.3f]"
                    % (LABELS[metric], row["candidate"], row["baseline"], row["nominal"], row["worse_by"],
                       row["worse_low"], row["worse_high"]))
            else:
                group["failures"].append(
                    "%s: %.4g against the baseline's %.4g, worse by %.4g [%.4g, %.4g] (%+.0f %%)"
                    % (LABELS[metric], row["candidate"], row["baseline"], row["difference"], row["low"],
                       row["high"], 100.0 * row["relative_change"]))
    return group


def _verdict_word(row: dict) -> str:
    return "WORSE" if row["worse"] else ("better" if row["better"] else "same")


def table_lines(group: dict, confidence: float) -> List[str]:
    lines = ["%s (%s): %d race(s), %d predictions in %d blocks" % (
        group["name"], group.get("policy") or "?", group["races_scored"], group["predictions"], group["blocks"])]
    if group["metrics"]:
        lines.append("  %-27s %10s %10s  %-34s %8s  %s" % ("metric", "baseline", "candidate",
                                                         "candidate - baseline [%.0f %%]" % (100 * confidence),
                                                         "change", "verdict"))
        for metric in METRICS:
            row = group["metrics"][metric]
            change = ("%+.0f %%" % (100.0 * row["relative_change"]) if "relative_change" in row
                      else "%+.3f" % row["worse_by"])
            lines.append("  %-27s %10.4g %10.4g  %+10.4g [%+.4g, %+.4g]%s %8s  %s" % (
                LABELS[metric], row["baseline"], row["candidate"], row["difference"], row["low"], row["high"],
                " " * max(0, 34 - len("%+10.4g [%+.4g, %+.4g]" % (row["difference"], row["low"], row["high"]))),
                change, _verdict_word(row)))
    for failure in group["failures"]:
        lines.append("  FAIL: " + failure)
    return lines


def _model_entry(directory) -> dict:
    from ..prediction.cards import model_id
    from ..prediction.storage import read_metadata

    metadata = read_metadata(directory)
    return {"directory": str(directory), "id": model_id(metadata), "kind": metadata["kind"]}


def run_gate(baseline, candidate, logs: Sequence, track: Track, calibration: Optional[str] = None,
             block_s: float = 10.0, confidence: float = 0.95, resamples: int = 2000, margin: float = 0.0,
             coverage_margin: float = 0.0, seed: int = 0) -> dict:
    """The gate's document (gate.json's content; see the module docstring)."""
    if not (block_s > 0 and math.isfinite(block_s)):
        raise InputError("--block-s must be a positive number of seconds, got %r" % block_s)
    if not 0.5 <= confidence < 1.0:
        raise InputError("--confidence must be in [0.5, 1), got %r" % confidence)
    if resamples < 100:
        raise InputError("--resamples must be at least 100, got %d" % resamples)
    if margin < 0 or coverage_margin < 0:
        raise InputError("--margin and --coverage-margin must be 0 or more")
    import torch

    threads = torch.get_num_threads()
    torch.set_num_threads(1)  # more threads spin-wait on a busy machine: ~10x slower predictions on 2 cores
    try:
        return _run_gate(baseline, candidate, logs, track, calibration, block_s, confidence, resamples, margin,
                         coverage_margin, seed)
    finally:
        torch.set_num_threads(threads)


def _run_gate(baseline, candidate, logs, track, calibration, block_s, confidence, resamples, margin,
              coverage_margin, seed) -> dict:
    from ..prediction.registry import create_predictor

    models = {"baseline": _model_entry(baseline), "candidate": _model_entry(candidate)}
    predictors = []
    for label, directory in (("baseline", baseline), ("candidate", candidate)):
        options = {"model_dir": str(directory), "seed": seed}
        if calibration:
            options["calibration"] = calibration
        predictors.append((label, create_predictor(models[label]["kind"], track, options)))
    if {(p.horizon, round(p.dt, 9)) for _, p in predictors} != {(predictors[0][1].horizon,
                                                                 round(predictors[0][1].dt, 9))}:
        raise InputError("the two models predict different horizons or steps: they cannot be compared")
    bootstrap, sign_flip = Bootstrap(confidence, resamples, seed), SignFlip(seed=seed)
    groups = [gate_group(track, directory, predictors, seed, block_s, bootstrap, sign_flip, margin, coverage_margin)
              for directory in logs]
    failures = ["%s: %s" % (group["name"], text) for group in groups for text in group["failures"]]
    return {"format": FORMAT, "verdict": "fail" if failures else "pass", "rule": RULE, "failures": failures,
            "baseline": models["baseline"], "candidate": models["candidate"],
            "settings": {"calibration": calibration or "config/predictor.yaml's", "block_s": block_s,
                         "confidence": confidence, "resamples": resamples, "margin": margin,
                         "coverage_margin": coverage_margin, "seed": seed, "step": predictors[0][1].horizon},
            "groups": groups}


def _json_safe(value):
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {key: _json_safe(item) for key, item in value.items()}
    if isinstance(value, list):
        return [_json_safe(item) for item in value]
    return value


def run(args) -> int:
    for directory in args.logs:
        if not Path(directory).is_dir():
            raise InputError("--logs %s is not a directory" % directory)
    track = Track.from_yaml(args.track or default_track_path())
    document = run_gate(args.baseline, args.candidate, args.logs, track, args.calibration, args.block_s,
                        args.confidence, args.resamples, args.margin, args.coverage_margin, args.seed)
    print("gate: candidate %s against baseline %s" % (document["candidate"]["id"], document["baseline"]["id"]))
    for group in document["groups"]:
        print("\n".join(table_lines(group, args.confidence)))
    out = Path(args.out) if args.out else Path(args.candidate) / "gate.json"
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(_json_safe(document), indent=1, sort_keys=True) + "\n")
    print("verdict: %s (%s)" % (document["verdict"].upper(), out))
    for failure in document["failures"]:
        print("  " + failure)
    return 0 if document["verdict"] == "pass" else 1
