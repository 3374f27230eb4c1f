#!/usr/bin/env python3
"""Predictor variants replayed open loop on a run's logged races: the in-band coverage against
an opponent the model never saw, and what the variant costs against the trained ones.

    python tools/ablate_unseen.py out/experiment --out results/unseen_ablation
    python tools/ablate_unseen.py out/experiment --variant adapt:adaptation=last_layer \\
        --variant adapt-slow:adaptation=last_layer,adaptation_memory=30

Each variant is the predictor (`--predictor`, default kmdkl) with predictor options changed
(`NAME:KEY=VALUE,...`; values read as YAML); `base` is config/predictor.yaml's. Every variant
is replayed (`apps.open_loop.replay`: what the EV saw, the EV's logged plan, online
recalibration observing the OV as in the race) on the same races of the run: the unseen study's
races (`races/unseen/<predictor>/`, the cooperative OV) and the Table I races of the trained
policies (`races/table/<predictor>/`). Nothing is fitted on them; the replay only scores.

Per group of races and variant: step-12 2- and 1-sigma coverage over all predictions and in
the band (0 <= s_ov - s_ev <= 2 m, the true gap), the mean step-12 NLL (all and in-band) and the
step-12 lon + lat MSE; each variant's difference to `base` with its paired race-bootstrap
interval (`apps.stats.paired`, the race the unit). Writes ablation.json and ablation.md.
What a replay cannot show: in closed loop other predictions change where the EV drives.
"""
import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np
import torch
import yaml
from tqdm import tqdm

from kmdkl_racing.apps import stats
from kmdkl_racing.apps.open_loop import prediction_ticks, replay
from kmdkl_racing.errors import InputError
from kmdkl_racing.paths import default_track_path
from kmdkl_racing.prediction.predictor_config import predictor_options
from kmdkl_racing.prediction.registry import create_predictor
from kmdkl_racing.track import Track

BAND = (0.0, 2.0)
STEP = -1  # step 12, the last of the horizon
METRICS = ("coverage_2sigma", "coverage_1sigma", "coverage_band_2sigma", "coverage_band_1sigma",
           "nll", "nll_band", "mse")


def parse_variant(text: str):
    name, _, settings = text.partition(":")
    if not name or not settings:
        raise InputError("a variant is NAME:KEY=VALUE[,KEY=VALUE...], got %r" % text)
    options = {}
    for item in settings.split(","):
        key, equals, value = item.partition("=")
        if not equals:
            raise InputError("variant %s: %r is not KEY=VALUE" % (name, item))
        options[key.strip()] = yaml.safe_load(value)
    return name, options


def race_sums(scores) -> dict:
    """Numerators and denominators of every metric for one race's predictions."""
    in_band = (scores.gap >= BAND[0]) & (scores.gap <= BAND[1])
    finite_nll = np.isfinite(scores.nll[:, STEP])
    squared = scores.lon_error[:, STEP] ** 2 + scores.lat_error[:, STEP] ** 2
    return {
        "coverage_2sigma": (scores.inside_2[:, STEP].sum(), len(scores)),
        "coverage_1sigma": (scores.inside_1[:, STEP].sum(), len(scores)),
        "coverage_band_2sigma": (scores.inside_2[in_band, STEP].sum(), in_band.sum()),
        "coverage_band_1sigma": (scores.inside_1[in_band, STEP].sum(), in_band.sum()),
        "nll": (scores.nll[finite_nll, STEP].sum(), finite_nll.sum()),
        "nll_band": (scores.nll[finite_nll & in_band, STEP].sum(), (finite_nll & in_band).sum()),
        "mse": (squared.sum(), len(scores)),
    }


def replay_group(track, logs, variants, predictor_name, seconds):
    """{variant: {metric: (numerators (R,), denominators (R,))}} over the races `logs`."""
    sums = {name: {metric: ([], []) for metric in METRICS} for name in variants}
    predictors = {name: create_predictor(predictor_name, track, options=options) for name, options in variants.items()}
    for index, path in enumerate(tqdm(logs, desc=logs[0].parent.parent.name if logs else "", leave=False)):
        with np.load(path) as data:
            log = dict(data)
        first = next(iter(predictors.values()))
        stride = max(int(round(first.dt / float(np.median(np.diff(log["t"]))))), 1)
        rows = prediction_ticks(log, stride, max(p.history_length for p in predictors.values()),
                                first.horizon * first.dt)  # the same predictions for every variant
        for name, predictor in predictors.items():
            predictor.reset(index)  # a new race: the generator, the recalibrator and the adaptation restart
            started = time.perf_counter()
            scores = replay(track, log, predictor, rows, stride, plan_dt=first.dt)
            seconds[name] = seconds.get(name, 0.0) + time.perf_counter() - started
            seconds[name + "_predictions"] = seconds.get(name + "_predictions", 0) + len(scores)
            for metric, (numerator, denominator) in race_sums(scores).items():
                sums[name][metric][0].append(float(numerator))
                sums[name][metric][1].append(float(denominator))
    return sums


def summarise(sums, base="base"):
    table = {}
    for name, metrics in sums.items():
        row = {}
        for metric, (numerators, denominators) in metrics.items():
            numerators, denominators = np.array(numerators), np.array(denominators)
            row[metric] = float(numerators.sum() / denominators.sum()) if denominators.sum() else float("nan")
            row[metric + "_count"] = int(denominators.sum())
            if name != base:
                reference = sums[base][metric]
                row[metric + "_vs_base"] = stats.paired(numerators, reference[0], denominators, reference[1])
        table[name] = row
    return table


def markdown(report) -> str:
    lines = ["# Predictor variants replayed open loop on %s (predictor %s)" % (report["run"], report["predictor"]),
             "", "Step 12; band: 0 <= s_ov - s_ev <= 2 m (true gap); nominal coverage 0.86 (2-sigma), 0.39 (1-sigma). "
             "Difference to base [95 %, race bootstrap].", ""]
    for group, table in report["groups"].items():
        lines += ["## %s (%d races)" % (group, report["races"][group]), "",
                  "| variant | 2-sigma all | 1-sigma all | 2-sigma band | 1-sigma band | NLL all | NLL band | lon+lat MSE |",
                  "|---|---|---|---|---|---|---|---|"]
        for name, row in table.items():
            cells = []
            for metric in METRICS:
                text = "%.3f" % row[metric]
                versus = row.get(metric + "_vs_base")
                if versus:
                    text += " (%+.3f [%+.3f, %+.3f])" % (versus["difference"], versus["low"], versus["high"])
                cells.append(text)
            lines.append("| %s | %s |" % (name, " | ".join(cells)))
        lines.append("")
        lines.append("In-band predictions: %d." % table["base"]["coverage_band_2sigma_count"])
        lines.append("")
    lines += ["Replay time per prediction (ms): " + ", ".join(
        "%s %.2f" % (name, 1000.0 * report["seconds"][name] / max(report["seconds"][name + "_predictions"], 1))
        for name in report["variants"]), ""]
    return "\n".join(lines)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("run", help="an evaluate run directory (races/unseen, races/table)")
    parser.add_argument("--predictor", default="kmdkl")
    parser.add_argument("--variant", action="append", default=[], help="NAME:KEY=VALUE[,KEY=VALUE...]")
    parser.add_argument("--races", type=int, help="at most this many races per group")
    parser.add_argument("--out", help="directory for ablation.json and ablation.md")
    args = parser.parse_args()
    torch.set_num_threads(1)
    try:
        variants = dict([("base", {})] + [parse_variant(text) for text in
                                          (args.variant or ["adapt:adaptation=last_layer"])])
        for options in variants.values():
            predictor_options(args.predictor, overrides=options)  # a bad option is refused before any replay
        run = Path(args.run)
        groups = {}
        for study, policies in (("unseen", ("cooperative",)), ("table", ("aggressive", "passive"))):
            for policy in policies:
                logs = sorted((run / "races" / study / args.predictor).glob("%s_*/log.npz" % policy))
                if logs:
                    groups["%s %s" % (study, policy)] = logs[:args.races] if args.races else logs
        if not groups:
            raise InputError("%s holds no races of %s under races/unseen or races/table" % (run, args.predictor))
    except InputError as error:
        print("ablate_unseen: %s" % error, file=sys.stderr)
        return 2
    track = Track.from_yaml(default_track_path())
    seconds = {}
    report = {"run": str(run), "predictor": args.predictor, "variants": variants, "band": BAND,
              "races": {group: len(logs) for group, logs in groups.items()}, "groups": {}}
    report["seconds"] = seconds
    for group, logs in groups.items():
        report["groups"][group] = summarise(replay_group(track, logs, variants, args.predictor, seconds))
        if args.out:  # after every group: a long run that stops keeps what it finished
            write(Path(args.out), report)
    print(markdown(report))
    return 0


def write(out: Path, report: dict) -> None:
    out.mkdir(parents=True, exist_ok=True)
    (out / "ablation.json").write_text(json.dumps(report, indent=1, default=float) + "\n")
    (out / "ablation.md").write_text(markdown(report) + "\n")


if __name__ == "__main__":
    sys.exit(main())
