#!/usr/bin/env python3
"""Wall time of a whole `kmdkl-racing finetune` (issue 30: within 5 minutes on a 2-core machine for
the bags of ~10 laps, measured alone).

Runs the command as a team runs it between heats (a fresh process: imports, loading the parent and
the data, the epoch loop, the scoring and the calibration, saving), `--repeats` times, and prints
per run the wall time, what its model card says (epochs, best epoch, stopped by, total_seconds)
and the load average before and after (what else was running). Without --data it generates the
data first (`kmdkl-racing generate`, 5 races of 2 laps against the cooperative OV = 10 laps, and
with --rehearse-default 6 races of each trained policy on config/datasets.yaml's seeds), outside
the timing.

    python bench/finetune.py [--data DIR ...] [--rehearse DIR ...] [--rehearsal-ratio R] [--from config/models/kmdkl]
        [--repeats 1] [--json OUT.json]
"""
import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPOSITORY = Path(__file__).resolve().parents[1]
TARGET_S = 300.0


def kmdkl_racing(*arguments) -> list:
    return [sys.executable, str(REPOSITORY / "bin" / "kmdkl-racing")] + [str(a) for a in arguments]


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--from", dest="parent", default=str(REPOSITORY / "config" / "models" / "kmdkl"))
    parser.add_argument("--data", nargs="+", help="the new datasets (default: 10 generated laps, cooperative OV)")
    parser.add_argument("--rehearse", nargs="+", default=[], help="rehearsal datasets")
    parser.add_argument("--rehearsal-ratio", type=float, help="finetune --rehearsal-ratio (default: finetune's)")
    parser.add_argument("--rehearse-default", action="store_true",
                        help="generate 6 races of each trained policy for rehearsal (without --rehearse)")
    parser.add_argument("--repeats", type=int, default=1)
    parser.add_argument("--json", help="write the figures here")
    args = parser.parse_args()
    work = Path(tempfile.mkdtemp(prefix="bench_finetune_"))
    data = args.data
    if not data:
        data = [str(work / "cooperative")]
        subprocess.run(kmdkl_racing("generate", "--policy", "cooperative", "--races", 5, "--laps", 2, "--seed",
                                    940000, "--out", data[0], "--no-progress"), check=True)
    rehearse = list(args.rehearse)
    if not rehearse and args.rehearse_default:
        for policy, seed in (("aggressive", 100000), ("passive", 200000)):
            rehearse.append(str(work / policy))
            subprocess.run(kmdkl_racing("generate", "--policy", policy, "--races", 6, "--laps", 2, "--seed", seed,
                                        "--out", rehearse[-1], "--no-progress"), check=True)
    runs = []
    for index in range(args.repeats):
        out = work / ("model_%d" % index)
        command = kmdkl_racing("finetune", "--from", args.parent, "--data", *data, "--out", out, "--no-progress",
                               *(["--rehearse", *rehearse] if rehearse else []),
                               *(["--rehearsal-ratio", args.rehearsal_ratio] if args.rehearsal_ratio else []))
        before = os.getloadavg()
        started = time.perf_counter()
        subprocess.run(command, check=True, stdout=subprocess.DEVNULL)
        seconds = time.perf_counter() - started
        card = json.loads((out / "model.json").read_text())
        training = card["training"]
        runs.append({"wall_s": round(seconds, 1), "total_seconds": training["total_seconds"],
                     "loop_seconds": training["seconds"], "epochs_run": training["epochs_run"],
                     "best_epoch": training["best_epoch"], "stopped_by": training["stopped_by"],
                     "new_windows": card["data"]["windows"]["total"],
                     "rehearsal_windows": (card["data"].get("rehearsal") or {}).get("windows"),
                     "load_average_before": before, "load_average_after": os.getloadavg()})
        print("finetune %d: %.0f s wall (card: %.0f s, epoch loop %.0f s), %d epochs, best %d, stopped by %s; "
              "%d new windows, %s rehearsal; load average before %s, after %s (%d CPUs): %s"
              % (index, seconds, training["total_seconds"], training["seconds"], training["epochs_run"],
                 training["best_epoch"], training["stopped_by"], card["data"]["windows"]["total"],
                 runs[-1]["rehearsal_windows"], "/".join("%.1f" % v for v in before),
                 "/".join("%.1f" % v for v in runs[-1]["load_average_after"]), os.cpu_count(),
                 "within %.0f s" % TARGET_S if seconds <= TARGET_S else "OVER %.0f s" % TARGET_S))
    figures = {"runs": runs, "target_s": TARGET_S, "data": data, "rehearse": rehearse,
               "rehearsal_ratio": args.rehearsal_ratio, "cpus": os.cpu_count(),
               "met": all(run["wall_s"] <= TARGET_S for run in runs)}
    if args.json:
        Path(args.json).write_text(json.dumps(figures, indent=1) + "\n")
    return 0 if figures["met"] else 1


if __name__ == "__main__":
    raise SystemExit(main())
