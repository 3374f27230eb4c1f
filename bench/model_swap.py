#!/usr/bin/env python3
"""Hot-swap latency and missed prediction periods (issue 30: the swap changes model within 2 s of
the request without a missed prediction period).

Runs what predictor_node runs, without ROS: a 10 Hz loop (one thread, wall clock) that installs a
swapped model at the start of a period (`model_swap.PredictorModels.poll`, as the node's
`install_swapped_model`) and then predicts with the guard in use on a moving window (the default
probe shifted along the lap), while the request is made from another thread (as the reconfigure
callback's). Each of `--swaps` requests alternates between the shipped KM-DKL model and a copy with
nudged weights (another id). Per swap: the time from the request to the first prediction of the
new model, the load and self-check time, and over the whole run every period's start-to-start gap
and the predictions that did not come from a model (CAV stand-ins).

A missed period is a gap above 1.5 periods; those that begin within 2 s after a request are the
swap's to answer for, the others (a loaded machine's) are counted apart. Prints the figures and
the load average (what else was running); `--json` writes them.

    python bench/model_swap.py [--swaps 6] [--model-dir config/models/kmdkl] [--json OUT.json]
"""
import argparse
import json
import os
import shutil
import tempfile
import threading
import time
from pathlib import Path

import numpy as np
import torch

from kmdkl_racing.paths import config_path, default_track_path
from kmdkl_racing.prediction.model_swap import PredictorModels, default_probe
from kmdkl_racing.prediction.online import load_guarded
from kmdkl_racing.prediction.storage import WEIGHTS_FILE, read_metadata, save_model
from kmdkl_racing.track import Track

TARGET_S = 2.0
PERIOD_S = 0.1


def nudged_copy(source: Path, directory: Path) -> Path:
    metadata = read_metadata(source)
    state = torch.load(source / WEIGHTS_FILE, weights_only=True)
    key = next(key for key in state if key.endswith("raw_noise"))
    state[key] = state[key] + 1e-3
    save_model(directory, state, {k: v for k, v in metadata.items() if k not in ("format", "weights_sha256", "id")})
    return directory


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--swaps", type=int, default=6)
    parser.add_argument("--model-dir", default=str(config_path("models", "kmdkl")))
    parser.add_argument("--between", type=float, default=3.0, help="s between requests")
    parser.add_argument("--json", help="write the figures here")
    args = parser.parse_args()
    torch.set_num_threads(1)
    track = Track.from_yaml(default_track_path())
    load_before = os.getloadavg()
    work = Path(tempfile.mkdtemp(prefix="bench_swap_"))
    try:
        directories = [str(Path(args.model_dir).resolve()), str(nudged_copy(Path(args.model_dir), work / "nudged"))]
        guard = load_guarded("kmdkl", track, {"model_dir": directories[0]})
        models = PredictorModels(track, {"kmdkl": directories[0]})
        probe = default_probe(track, 10, 12, PERIOD_S)
        state = {"guard": guard, "stop": False}
        ticks, made = [], []  # (start of the period, model id of its prediction)

        def loop():
            start = time.perf_counter()
            k = 0
            while not state["stop"]:
                now = time.perf_counter()
                candidate = models.poll(state["guard"])
                if candidate is not None:
                    state["guard"] = candidate.guard
                history = probe
                history.ov_frenet[:, 0] = track.wrap(history.ov_frenet[:, 0] + 0.15)
                history.ev_frenet[:, 0] = track.wrap(history.ev_frenet[:, 0] + 0.15)
                history.ev_plan[:, 0] = track.wrap(history.ev_plan[:, 0] + 0.15)
                prediction, _ = state["guard"].predict(history)
                ticks.append(now)
                made.append((time.perf_counter(), prediction.model_id))
                k += 1
                time.sleep(max(0.0, start + k * PERIOD_S - time.perf_counter()))

        thread = threading.Thread(target=loop, daemon=True)
        thread.start()
        swaps, requests = [], []
        time.sleep(args.between)
        for index in range(args.swaps):
            target = directories[(index + 1) % 2]
            before = len(made)
            requested = time.perf_counter()
            requests.append(requested)
            models.request(target, state["guard"], "online")
            expected = None
            deadline = requested + 30.0
            while time.perf_counter() < deadline:
                status = models.swapper.status()
                if status["state"] in ("swapped", "failed"):
                    expected = status["model_id"]
                    break
                time.sleep(0.01)
            first = None
            while time.perf_counter() < deadline and first is None:
                first = next((t for t, identifier in made[before:] if identifier == expected), None)
                time.sleep(0.01)
            status = models.swapper.status()
            swaps.append({"model_dir": target, "model_id": expected, "state": status["state"],
                          "load_and_check_s": status["load_seconds"],
                          "request_to_first_prediction_s": None if first is None else first - requested})
            time.sleep(max(0.0, args.between - (time.perf_counter() - requested)))
        state["stop"] = True
        thread.join(5.0)
    finally:
        shutil.rmtree(work, ignore_errors=True)
    gaps = np.diff(ticks)
    gap_ends = np.asarray(ticks[1:])
    # a gap overlapping [request, request + 2 s] is one the swap may have caused
    near = np.zeros(len(gaps), bool)
    for requested in requests:
        near |= (gap_ends >= requested) & (gap_ends - gaps <= requested + TARGET_S)
    missed = gaps > 1.5 * PERIOD_S
    latencies = [s["request_to_first_prediction_s"] for s in swaps if s["request_to_first_prediction_s"] is not None]
    figures = {
        "swaps": swaps, "periods": int(len(ticks)), "period_s": PERIOD_S,
        "max_gap_s": float(gaps.max()), "missed_periods": int(np.sum(missed)),
        "missed_periods_during_swaps": int(np.sum(missed & near)),
        "max_gap_during_swaps_s": float(gaps[near].max()) if near.any() else None,
        "max_gap_elsewhere_s": float(gaps[~near].max()) if (~near).any() else None,
        "stand_ins": int(sum(1 for _, identifier in made if not identifier)),
        "latency_max_s": max(latencies) if latencies else None,
        "latency_median_s": float(np.median(latencies)) if latencies else None,
        "target_s": TARGET_S, "load_average_before": load_before, "load_average_after": os.getloadavg(),
        "cpus": os.cpu_count(),
    }
    figures["met"] = bool(latencies and len(latencies) == len(swaps) and figures["latency_max_s"] <= TARGET_S
                          and figures["missed_periods_during_swaps"] == 0)
    for swap in swaps:
        print("swap to %s: %s, load + self-check %.2f s, first prediction of the new model %s after the request"
              % (swap["model_id"], swap["state"], swap["load_and_check_s"] or float("nan"),
                 "%.2f s" % swap["request_to_first_prediction_s"] if swap["request_to_first_prediction_s"] is not None
                 else "never"))
    print("%d periods of %.0f ms: longest start-to-start gap %.0f ms within 2 s of a request, %.0f ms elsewhere; "
          "missed (> 1.5 periods) %d within 2 s of a request, %d in all; %d CAV stand-ins"
          % (figures["periods"], 1e3 * PERIOD_S, 1e3 * (figures["max_gap_during_swaps_s"] or 0.0),
             1e3 * (figures["max_gap_elsewhere_s"] or 0.0), figures["missed_periods_during_swaps"],
             figures["missed_periods"], figures["stand_ins"]))
    print("request to the new model's first prediction: median %.2f s, max %.2f s (target <= %.0f s): %s"
          % (figures["latency_median_s"] or float("nan"), figures["latency_max_s"] or float("nan"), TARGET_S,
             "met" if figures["met"] else "NOT met"))
    print("load average before %s, after %s (%d CPUs)" % (
        "/".join("%.1f" % v for v in load_before), "/".join("%.1f" % v for v in figures["load_average_after"]),
        figures["cpus"]))
    if args.json:
        Path(args.json).write_text(json.dumps(figures, indent=1) + "\n")
    return 0 if figures["met"] else 1


if __name__ == "__main__":
    raise SystemExit(main())
