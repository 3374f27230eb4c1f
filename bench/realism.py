#!/usr/bin/env python3
"""What the realistic simulation profile puts between the world and the cars, over a few races.

Races the shipped KM-DKL EV against aggressive and passive OVs with the `realistic` profile and,
on the same seeds, the `ideal` one, then prints:
- the estimation error each consumer saw (own estimates, the predictor's input at its stamp and
  at the time of use), the exchange's latency and drops;
- the drawn plant parameters (min/max over the races) against the configured ranges;
- the wall time of a realistic race relative to an ideal one (target <= 1.5x; other processes
  on the machine move both alike, the ratio is what counts);
- the open-loop step-12 errors of every predictor replayed on the realistic races (the same
  windows for all, EV close behind: 0 <= s_ov - s_ev <= 2 m), beside the paper's hardware
  Table I magnitudes (longitudinal 0.18-0.75 m^2, lateral 0.14-0.58 m^2).

    python bench/realism.py [--seeds 2] [--laps 1] [--predictors cav,nmpc,gpr,dnn,dkl,kmdkl] [--json]
"""
import argparse
import json
import sys

import numpy as np

from kmdkl_racing.apps.open_loop import prediction_ticks, replay
from kmdkl_racing.apps.race import RaceConfig, Racer
from kmdkl_racing.prediction.registry import create_predictor
from kmdkl_racing.timing import summary_ms

PAPER_HARDWARE = {"longitudinal_mse_m2": (0.18, 0.75), "lateral_mse_m2": (0.14, 0.58)}
POLICIES = ("aggressive", "passive")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=2, help="races per policy (default 2)")
    parser.add_argument("--laps", type=int, default=1, help="EV laps per race (default 1)")
    parser.add_argument("--predictors", default="cav,nmpc,gpr,dnn,dkl,kmdkl", help="replayed open loop")
    parser.add_argument("--json", action="store_true", help="print one JSON object instead of a report")
    args = parser.parse_args(argv)

    racer = Racer()
    realistic, wall = [], {"ideal": [], "realistic": []}
    for policy in POLICIES:
        for seed in range(args.seeds):
            for profile in ("ideal", "realistic"):
                config = RaceConfig.from_yaml(profile=profile, policy=policy, predictor="kmdkl", laps=args.laps,
                                              seed=100 + seed)
                outcome = racer.run(config)
                wall[profile].append(outcome.result.wall_time_s / max(outcome.result.duration_s, 1e-9))
                if profile == "realistic":
                    realistic.append(outcome)
    track = racer.track(RaceConfig.from_yaml())
    ranges = RaceConfig.from_yaml(profile="realistic").simulation.plant.ranges
    report = {
        "races": len(realistic),
        "wall_time_ratio_realistic_to_ideal": float(np.mean(wall["realistic"]) / np.mean(wall["ideal"])),
        "estimation_error": {key: float(np.mean([o.result.estimation_error[key] for o in realistic]))
                             for key in ("ev_own_pos_rmse_m", "ov_own_pos_rmse_m", "predictor_input_pos_rmse_m",
                                         "predictor_input_estimate_pos_rmse_m", "opponent_input_pos_rmse_m")},
        "exchange_latency_ms": summary_ms(np.concatenate([o.log["ov_recv_latency"] for o in realistic])),
        "exchange_drop_rate": float(np.mean([o.result.exchange["to_ev"]["dropped"]
                                             / max(o.result.exchange["to_ev"]["sent"], 1) for o in realistic])),
        "outcomes": {"major_collisions": sum(o.result.collisions_major for o in realistic),
                     "minor_collisions": sum(o.result.collisions_minor for o in realistic),
                     "ev_left_track": sum(bool(o.result.ev_left_track) for o in realistic),
                     "overtakes": sum(o.result.overtakes for o in realistic)},
        "plant_drawn": {name: [min(o.result.plant[name] for o in realistic),
                               max(o.result.plant[name] for o in realistic), list(ranges[name])]
                        for name in sorted(ranges)},
        "open_loop_step12": {},
        "paper_hardware_step12": PAPER_HARDWARE,
    }
    for name in args.predictors.split(","):
        predictor = create_predictor(name, track, {})
        stride = int(round(predictor.dt / (1.0 / RaceConfig.from_yaml().control_rate)))
        lon, lat, windows = [], [], 0
        for outcome in realistic:
            predictor.reset(0)
            rows = prediction_ticks(outcome.log, stride, max(predictor.history_length, 10),
                                    predictor.horizon * predictor.dt)
            scores = replay(track, outcome.log, predictor, rows, stride, plan_dt=predictor.dt)
            close = (scores.gap >= 0.0) & (scores.gap <= 2.0)
            lon.extend(scores.lon_error[close, -1] ** 2)
            lat.extend(scores.lat_error[close, -1] ** 2)
            windows += int(close.sum())
        report["open_loop_step12"][name] = {"longitudinal_mse_m2": float(np.mean(lon)) if lon else None,
                                            "lateral_mse_m2": float(np.mean(lat)) if lat else None,
                                            "windows": windows}
    if args.json:
        print(json.dumps(report, indent=2))
        return 0
    print("realistic profile over %d races (%d laps each, seeds 100.., aggressive and passive OV)"
          % (report["races"], args.laps))
    print("wall time per simulated second, realistic / ideal: %.2fx (target <= 1.5x)"
          % report["wall_time_ratio_realistic_to_ideal"])
    for key, value in report["estimation_error"].items():
        print("  %-40s %.4f m" % (key, value))
    latency = report["exchange_latency_ms"]
    print("exchange latency: mean %.1f, p50 %.1f, p99 %.1f, max %.1f ms; drop rate %.3f"
          % (latency["mean"], latency["p50"], latency["p99"], latency["max"], report["exchange_drop_rate"]))
    print("outcomes: %s" % report["outcomes"])
    print("drawn plant (min, max over races; configured range):")
    for name, (low, high, configured) in report["plant_drawn"].items():
        print("  %-12s %.4f .. %.4f   of %s" % (name, low, high, configured))
    print("open-loop step-12 MSE, EV close behind (m^2); paper's hardware: lon %s, lat %s"
          % (PAPER_HARDWARE["longitudinal_mse_m2"], PAPER_HARDWARE["lateral_mse_m2"]))
    for name, row in report["open_loop_step12"].items():
        print("  %-6s lon %.4f  lat %.4f  (%d windows)" % (name, row["longitudinal_mse_m2"] or float("nan"),
                                                           row["lateral_mse_m2"] or float("nan"), row["windows"]))
    return 0


if __name__ == "__main__":
    sys.exit(main())
