#!/usr/bin/env python3
"""Time of one full KM-DKL Algorithm 1 prediction (Q=25 samples, N=12 steps) on one thread.

Calls `predict` of the registry's "kmdkl" predictor (the shipped model in config/models/kmdkl,
or --model-dir) on interaction histories spread around the track, after a warm-up, and in
the same run times the same model through GPyTorch's generic predictive, batched over the
samples and one sample at a time (the naive loop). Without a trained model it times an
untrained model of the configured size (the cost does not depend on the weights) and says so.

Wall time is what a caller waits; thread CPU time leaves out the time other processes on
a shared machine take the core. Targets (issue 4): p50 <= 10 ms, p99 <= 15 ms (wall).

It also times the prediction for each sample count of --samples (Algorithm 1's Q; default 25,
50, 100), and what the online recalibrator (`prediction.calibration`) adds to a prediction:
scaling its covariances and keeping it, plus scoring the matured steps of the two OV states
that arrive per prediction at 20 Hz (target, issue 17: <= 0.5 ms), without and with its local
inflation. Last, the prediction with everything on (issue 27's target: p50 <= 10 ms, p99 <= 15 ms
wall): the in-race adaptation (`--adaptation`, default `scale`; `prediction.adaptation`: one
matured step learnt per prediction, the rollout's variances scaled) and the recalibration as
config/predictor.yaml configures it, on consecutive histories of a drive (each one step on, as the
node's history buffer gives them), the OV's positions observed between predictions (not timed);
timed alternately call by call with the same predictor without the adaptation, so that the
adaptation's share is a difference within one run (wall and thread CPU).

Several OVs (issue 28's target: 3 OVs p99 <= 20 ms wall): 1, 2 and 3 OVs on a drive (OV b another
1.2 b m ahead, weaving in its own phase), one predictor each as config/predictor.yaml configures
"kmdkl" (each its own seed and recalibration), predicted one after another and in one batched pass
(`base.predict_batch`), alternately call by call (--opponent-calls; 0 skips), each OV observed
between the calls (not timed); printed with the cost per OV. With one OV both are the single
prediction: the pair shows the noise of the comparison.

    python bench/predict.py [--calls 300] [--naive-calls 3] [--model-dir DIR] [--samples 25,50,100]
                            [--adaptation scale|last_layer] [--opponent-calls 300] [--json]
"""
import argparse
import json
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import torch

from kmdkl_racing.paths import default_track_path
from kmdkl_racing.prediction.adaptation import make_adapter
from kmdkl_racing.prediction.base import InteractionHistory, predict_batch
from kmdkl_racing.prediction.calibrated import recalibrated
from kmdkl_racing.prediction.calibration import OnlineRecalibrator
from kmdkl_racing.prediction.dkl import GPDynamicsModel
from kmdkl_racing.prediction.features import FeatureSpec
from kmdkl_racing.prediction.kinds import KINDS
from kmdkl_racing.prediction.loading import offline_calibration
from kmdkl_racing.prediction.normalization import Normalization
from kmdkl_racing.prediction.predictor_config import calibration_settings, predictor_options, training_settings
from kmdkl_racing.prediction.settings import ADAPTATION_MODES, LearnedOptions
from kmdkl_racing.prediction.registry import create_predictor
from kmdkl_racing.prediction.rollout import SampledRolloutPredictor, constant_speed_plan
from kmdkl_racing.prediction.storage import METADATA_FILE, read_metadata
from kmdkl_racing.timing import summary_ms
from kmdkl_racing.track import Track

TARGETS_MS = {"p50_ms": 10.0, "p99_ms": 15.0}
RECALIBRATOR_TARGET_MS = 0.5
OPPONENTS_TARGET_P99_MS = 20.0  # 3 OVs, wall (issue 28)
OPPONENT_COUNTS = (1, 2, 3)
LOCAL_WINDOW_S = 0.5  # the recalibrator's local inflation, timed beside it (config/experiment_calibration.yaml's)


def histories(track: Track, count: int, steps: int):
    """OV ahead of the EV at `count` places around the lap, with the EV's constant-speed plan."""
    result = []
    for index, s_now in enumerate(np.linspace(0.0, track.length, count, endpoint=False)):
        t = 0.1 * np.arange(steps)[::-1]
        offset = 0.3 * np.sin(index)
        ov = np.column_stack([track.wrap(s_now - 1.5 * t), np.full(steps, offset), np.zeros(steps), np.full(steps, 1.5)])
        ev = np.column_stack([track.wrap(ov[:, 0] - 1.0), np.full(steps, -offset), np.zeros(steps),
                              np.full(steps, 1.7)])
        result.append(InteractionHistory(float(index), ev, ov, np.zeros(6), constant_speed_plan(track, ev[-1], 12, 0.1)))
    return result


def drive(track: Track, count: int, steps: int, ahead: float = 0.0, phase: float = 0.0):
    """`count` consecutive histories of `steps` steps, each 0.1 s after the one before, of the OV
    weaving 1-3 m (plus `ahead`) ahead of the EV round the lap, each with the OV's (x, y) at its
    stamp and halfway to the next."""
    t = 0.05 * np.arange(2 * (count + steps))
    s_ev = track.wrap(track.wrap(1.5 * t) - 2.0 - np.sin(0.3 * t))
    ov = np.column_stack([track.wrap(1.5 * t + ahead), 0.2 * np.sin(0.7 * t + phase), 0.05 * np.cos(0.7 * t + phase),
                          np.full(t.size, 1.5)])
    ev = np.column_stack([s_ev, np.full(t.size, -0.1), np.zeros(t.size), np.full(t.size, 1.7)])
    x, y, _ = track.to_cartesian(ov[:, 0], ov[:, 1], ov[:, 2])
    result = []
    for index in range(count):
        now = 2 * (index + steps - 1)
        window = slice(now - 2 * (steps - 1), now + 1, 2)
        history = InteractionHistory(t[now], ev[window], ov[window], np.zeros(6),
                                     constant_speed_plan(track, ev[now], 12, 0.1))
        result.append((history, [(t[now], (x[now], y[now])), (t[now + 1], (x[now + 1], y[now + 1]))]))
    return result


def untrained_predictor(track: Track, options: LearnedOptions) -> SampledRolloutPredictor:
    model = GPDynamicsModel(KINDS["kmdkl"].variant, training_settings("kmdkl").architecture)
    model.initialise_inducing(torch.randn(model.architecture.inducing_points, model.history_length, 10))
    model.train()
    model(torch.randn(2, model.history_length, 10))  # initialises the variational distribution
    normalization = Normalization(np.zeros(10), np.ones(10), np.array([0.15, 0.0, 0.0, 0.0]), np.full(4, 0.01))
    adapter = make_adapter(options.adaptation, model.encoder.latent_dim, 4, options.adaptation_settings(), options.dt)
    return SampledRolloutPredictor(track, model, normalization, FeatureSpec(), "kmdkl", options.samples,
                                   options.horizon, options.dt, options.sample_noise, adapter=adapter)


def recalibrator_cost(predictor, options, offline, cases, calls: int):
    """Wall and CPU summaries of the recalibrator's work per prediction, starting from the model's
    offline calibration `offline` (None: scale 1): calibrate() on a prediction, then observe()
    twice (20 Hz OV states), the OV moving as predicted at step 1."""
    recalibrator = OnlineRecalibrator(calibration_settings(options), predictor.horizon, offline)
    predictions = [predictor.predict(history) for history in cases[:20]]
    steps = []
    for index in range(calls):
        prediction = predictions[index % len(predictions)]
        stamp = 0.1 * index
        steps.append((prediction, stamp, prediction.xy_mean[0]))

    def step(item):
        prediction, stamp, position = item
        prediction.stamp = stamp
        recalibrator.calibrate(prediction)
        recalibrator.observe(stamp + 0.05, position)
        recalibrator.observe(stamp + 0.1, position)
    for item in steps[:50]:  # warm up, and fill the pending predictions
        step(item)
    return timed(step, steps[50:])


def adaptation_cost(track, options, trained, offline, mode: str, calls: int):
    """{"adapted": (wall, cpu), "plain": (wall, cpu)} summaries of the prediction with adaptation
    `mode` and the configured recalibration, and of the same predictor without the adaptation,
    timed alternately call by call (which one goes first alternates too) on a drive's histories:
    every call learns a step; the OV is observed between the calls (not timed)."""
    def build(adaptation):
        built = replace(options, adaptation=adaptation)
        if trained:
            return create_predictor("kmdkl", track, built)
        return recalibrated(untrained_predictor(track, built), calibration_settings(built), offline)
    predictors = {"adapted": build(mode), "plain": build("none")}
    steps = max(predictor.history_length for predictor in predictors.values())
    walls, cpus = {name: [] for name in predictors}, {name: [] for name in predictors}
    for index, (history, observations) in enumerate(drive(track, calls + 20, steps)):
        order = list(predictors.items())
        for name, predictor in order if index % 2 else order[::-1]:
            wall_start, cpu_start = time.perf_counter(), time.thread_time()
            predictor.predict(history)
            cpu, wall = time.thread_time() - cpu_start, time.perf_counter() - wall_start
            if index >= 20:  # the first calls warm up
                walls[name].append(wall)
                cpus[name].append(cpu)
            if hasattr(predictor, "observe"):
                for stamp, xy in observations:
                    predictor.observe(stamp, xy)
    return {name: (summary_ms(walls[name]), summary_ms(cpus[name])) for name in predictors}


def opponents_cost(track, options, trained, offline, calls: int):
    """Per number of OVs: {"sequential": (wall, cpu), "batched": (wall, cpu)} summaries of one
    prediction period of all of them, alternately call by call (see the module docstring)."""
    def build(ovs):
        built = []
        for number in range(ovs):
            predictor = (create_predictor("kmdkl", track, options) if trained else
                         recalibrated(untrained_predictor(track, options), calibration_settings(options), offline))
            predictor.reset(number)
            built.append(predictor)
        return built
    costs = {}
    for ovs in OPPONENT_COUNTS:
        sets = {"sequential": build(ovs), "batched": build(ovs)}
        runs = {"sequential": lambda predictors, histories: [predictor.predict(history) for predictor, history
                                                             in zip(predictors, histories)],
                "batched": predict_batch}
        steps = sets["sequential"][0].history_length
        walls, cpus = {name: [] for name in sets}, {name: [] for name in sets}
        drives = [drive(track, calls + 20, steps, 1.2 * number, float(number)) for number in range(ovs)]
        for index, call in enumerate(zip(*drives)):
            histories = [history for history, _ in call]
            order = list(sets.items())
            for name, predictors in order if index % 2 else order[::-1]:
                wall_start, cpu_start = time.perf_counter(), time.thread_time()
                runs[name](predictors, histories)
                cpu, wall = time.thread_time() - cpu_start, time.perf_counter() - wall_start
                if index >= 20:  # the first calls warm up
                    walls[name].append(wall)
                    cpus[name].append(cpu)
                for predictor, (_, observations) in zip(predictors, call):
                    for stamp, xy in observations if hasattr(predictor, "observe") else ():
                        predictor.observe(stamp, xy)
        costs[ovs] = {name: (summary_ms(walls[name]), summary_ms(cpus[name])) for name in sets}
    return costs


def timed(function, arguments):
    """Wall and thread CPU time summaries (`summary_ms`) of function(argument) for each argument."""
    wall, cpu = [], []
    for argument in arguments:
        wall_start, cpu_start = time.perf_counter(), time.thread_time()
        function(argument)
        cpu.append(time.thread_time() - cpu_start)
        wall.append(time.perf_counter() - wall_start)
    return summary_ms(wall), summary_ms(cpu)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--calls", type=int, default=300, help="timed predictions (default 300)")
    parser.add_argument("--naive-calls", type=int, default=3, help="timed per-sample loops (default 3, ~1 s each)")
    parser.add_argument("--model-dir", help="KM-DKL model directory (default: config/predictor.yaml's)")
    parser.add_argument("--samples", default="25,50,100", help="sample counts Q to time (default 25,50,100)")
    parser.add_argument("--adaptation", default="scale", choices=[mode for mode in ADAPTATION_MODES if mode != "none"],
                        help="the adaptation of the everything-on prediction (default scale)")
    parser.add_argument("--opponent-calls", type=int, default=300,
                        help="timed prediction periods per number of OVs, each way (default 300; 0 skips)")
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    args = parser.parse_args(argv)
    torch.set_num_threads(1)

    track = Track.from_yaml(default_track_path())
    options = predictor_options("kmdkl", overrides={"model_dir": args.model_dir} if args.model_dir else None)
    trained = (Path(options.model_dir) / METADATA_FILE).is_file()
    predictor = (create_predictor("kmdkl", track, replace(options, calibration="none")) if trained
                 else untrained_predictor(track, options))
    offline = (offline_calibration(options.model_dir, read_metadata(options.model_dir), options.horizon) if trained
               else None)
    cases = histories(track, 50, predictor.history_length)
    draws = np.random.default_rng(0).standard_normal((predictor.horizon, predictor.samples, 4))

    for history in cases[:20]:
        predictor.predict(history)
    calls = [cases[i % len(cases)] for i in range(args.calls)]
    wall, cpu = timed(predictor.predict, calls)
    batched, _ = timed(lambda history: predictor.sample(history, draws, path="gpytorch"), cases[:10])
    naive, _ = timed(lambda history: predictor.sample(history, draws, path="per_sample"), cases[:args.naive_calls])
    per_samples = {}
    for count in [int(value) for value in args.samples.split(",") if value.strip()]:
        sized_options = replace(options, samples=count, calibration="none")
        sized = (create_predictor("kmdkl", track, sized_options) if trained
                 else untrained_predictor(track, sized_options))
        for history in cases[:10]:
            sized.predict(history)
        sized_wall, sized_cpu = timed(sized.predict, calls[:max(args.calls // 3, 20)])
        per_samples[count] = {"p50_ms": sized_wall["p50"], "p99_ms": sized_wall["p99"], "cpu_p50_ms": sized_cpu["p50"]}
    adaptation = adaptation_cost(track, options, trained, offline, args.adaptation, args.calls)
    (adapted_wall, adapted_cpu), (plain_wall, plain_cpu) = adaptation["adapted"], adaptation["plain"]
    recal_wall, recal_cpu = recalibrator_cost(predictor, options, offline, cases, args.calls + 50)
    local_wall, _ = recalibrator_cost(predictor, replace(options, calibration_local_window=LOCAL_WINDOW_S), offline,
                                      cases, args.calls + 50)

    figures = {
        "p50_ms": wall["p50"], "p99_ms": wall["p99"], "max_ms": wall["max"],
        "cpu_p50_ms": cpu["p50"], "cpu_p99_ms": cpu["p99"],
        "gpytorch_batched_p50_ms": batched["p50"], "naive_p50_ms": naive["p50"],
        "calls": args.calls, "samples": predictor.samples, "horizon": predictor.horizon,
        "inducing_points": predictor.model.architecture.inducing_points,
        "model": options.model_dir if trained else "untrained (no model in %s)" % options.model_dir,
        "threads": torch.get_num_threads(),
        "per_samples": per_samples,
        "recalibrator_p50_ms": recal_wall["p50"], "recalibrator_p99_ms": recal_wall["p99"],
        "recalibrator_cpu_p50_ms": recal_cpu["p50"],
        "recalibrator_local_p50_ms": local_wall["p50"], "recalibrator_local_p99_ms": local_wall["p99"],
        "adaptation": args.adaptation, "calibration": options.calibration,
        "adapted_p50_ms": adapted_wall["p50"], "adapted_p99_ms": adapted_wall["p99"],
        "adapted_cpu_p50_ms": adapted_cpu["p50"], "adapted_cpu_p99_ms": adapted_cpu["p99"],
        "adapted_plain_p50_ms": plain_wall["p50"], "adapted_plain_p99_ms": plain_wall["p99"],
        "adapted_plain_cpu_p50_ms": plain_cpu["p50"], "adapted_plain_cpu_p99_ms": plain_cpu["p99"],
    }
    opponents = {}
    if args.opponent_calls > 0:
        for ovs, cost in opponents_cost(track, options, trained, offline, args.opponent_calls).items():
            entry = {}
            for name, (wall, cpu) in cost.items():
                entry.update({"%s_p50_ms" % name: wall["p50"], "%s_p99_ms" % name: wall["p99"],
                              "%s_cpu_p50_ms" % name: cpu["p50"], "%s_cpu_p99_ms" % name: cpu["p99"],
                              "%s_per_opponent_p50_ms" % name: wall["p50"] / ovs,
                              "%s_per_opponent_cpu_p50_ms" % name: cpu["p50"] / ovs})
            opponents[ovs] = entry
    figures["opponents"] = opponents
    if OPPONENT_COUNTS[-1] in opponents:
        figures["opponents_meet_target"] = opponents[OPPONENT_COUNTS[-1]]["batched_p99_ms"] <= OPPONENTS_TARGET_P99_MS
    figures["adaptation_share_p50_ms"] = figures["adapted_p50_ms"] - figures["adapted_plain_p50_ms"]
    figures["adaptation_share_cpu_p50_ms"] = figures["adapted_cpu_p50_ms"] - figures["adapted_plain_cpu_p50_ms"]
    figures["meets_targets"] = all(figures[key] <= limit for key, limit in TARGETS_MS.items())
    figures["adapted_meets_targets"] = (figures["adapted_p50_ms"] <= TARGETS_MS["p50_ms"]
                                        and figures["adapted_p99_ms"] <= TARGETS_MS["p99_ms"])
    figures["recalibrator_meets_target"] = max(figures["recalibrator_p50_ms"],
                                               figures["recalibrator_local_p50_ms"]) <= RECALIBRATOR_TARGET_MS
    if args.json:
        print(json.dumps(figures, sort_keys=True))
        return 0
    print("KM-DKL Algorithm 1, Q=%d N=%d, %d inducing points, 1 thread, model: %s"
          % (figures["samples"], figures["horizon"], figures["inducing_points"], figures["model"]))
    print("  fast path     wall p50 %6.2f ms  p99 %6.2f ms  max %6.2f ms   (targets p50 <= %.0f, p99 <= %.0f)"
          % (figures["p50_ms"], figures["p99_ms"], figures["max_ms"], TARGETS_MS["p50_ms"], TARGETS_MS["p99_ms"]))
    print("                cpu  p50 %6.2f ms  p99 %6.2f ms" % (figures["cpu_p50_ms"], figures["cpu_p99_ms"]))
    print("  GPyTorch, batched over samples   p50 %8.1f ms" % figures["gpytorch_batched_p50_ms"])
    print("  GPyTorch, one sample at a time   p50 %8.1f ms  (naive loop)" % figures["naive_p50_ms"])
    print("  targets met" if figures["meets_targets"] else "  targets NOT met")
    for count, times in per_samples.items():
        print("  Q = %3d       wall p50 %6.2f ms  p99 %6.2f ms  cpu p50 %6.2f ms"
              % (count, times["p50_ms"], times["p99_ms"], times["cpu_p50_ms"]))
    print("  recalibrator  wall p50 %6.3f ms  p99 %6.3f ms  cpu p50 %6.3f ms per prediction (target <= %.1f): %s"
          % (figures["recalibrator_p50_ms"], figures["recalibrator_p99_ms"], figures["recalibrator_cpu_p50_ms"],
             RECALIBRATOR_TARGET_MS, "met" if figures["recalibrator_meets_target"] else "NOT met"))
    print("    with local inflation (%.1f s window)  wall p50 %6.3f ms  p99 %6.3f ms"
          % (LOCAL_WINDOW_S, figures["recalibrator_local_p50_ms"], figures["recalibrator_local_p99_ms"]))
    print("  everything on (adaptation %s, calibration %s), a drive's histories, alternately with adaptation none:"
          % (figures["adaptation"], figures["calibration"]))
    print("    adaptation on   wall p50 %6.2f ms  p99 %6.2f ms   cpu p50 %6.2f ms  p99 %6.2f ms: %s"
          % (figures["adapted_p50_ms"], figures["adapted_p99_ms"], figures["adapted_cpu_p50_ms"],
             figures["adapted_cpu_p99_ms"], "targets met" if figures["adapted_meets_targets"] else "targets NOT met"))
    print("    adaptation none wall p50 %6.2f ms  p99 %6.2f ms   cpu p50 %6.2f ms  p99 %6.2f ms"
          % (figures["adapted_plain_p50_ms"], figures["adapted_plain_p99_ms"], figures["adapted_plain_cpu_p50_ms"],
             figures["adapted_plain_cpu_p99_ms"]))
    print("    the adaptation's share: wall p50 %+.2f ms, cpu p50 %+.2f ms"
          % (figures["adaptation_share_p50_ms"], figures["adaptation_share_cpu_p50_ms"]))
    if opponents:
        print("  several OVs (kmdkl, calibration %s, adaptation %s), one period of all, sequential and batched "
              "alternately:" % (options.calibration, options.adaptation))
        for ovs, entry in opponents.items():
            for name in ("sequential", "batched"):
                print("    %d OV%s %-10s wall p50 %6.2f ms  p99 %6.2f ms   cpu p50 %6.2f ms  p99 %6.2f ms   per OV: "
                      "wall p50 %5.2f ms, cpu p50 %5.2f ms"
                      % (ovs, "s" if ovs > 1 else " ", name, entry[name + "_p50_ms"], entry[name + "_p99_ms"],
                         entry[name + "_cpu_p50_ms"], entry[name + "_cpu_p99_ms"],
                         entry[name + "_per_opponent_p50_ms"], entry[name + "_per_opponent_cpu_p50_ms"]))
        if "opponents_meet_target" in figures:
            print("    %d OVs batched p99 <= %.0f ms: %s" % (OPPONENT_COUNTS[-1], OPPONENTS_TARGET_P99_MS,
                                                          "met" if figures["opponents_meet_target"] else "NOT met"))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
