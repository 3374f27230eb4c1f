#!/usr/bin/env python3
"""MPCC solve-time benchmark: receding-horizon races of the EV against an OV policy.

Runs races of the simulator (`kmdkl_racing.session.race`, CAV predictor, the MPCC YAMLs'
real-time caps: the simulator's own `solver_time_limit` override is switched off) until
at least --steps EV solves were made, and prints the EV's solve-time percentiles and
success rate ("ok" = a converged solve, or one stopped by a cap, whose answer passes the
controller's checks of its bounds and constraints). The EV's ellipse constraints are live
whenever the OV is within the activation distance; the share of such solves is printed too,
with the OV's figures, the solver's compile-or-load time and the machine's load average (the
figures are wall time on a shared machine: compare runs made under similar load).

The candidate (the shipped MPCC, or another --backend and solver settings changed with --set, in
the EV's and the OV's YAML alike) is raced beside the Ipopt reference (the shipped YAMLs with
backend ipopt and their solver.limits.ipopt: 40 iterations) in the same run, race by race on
the same seeds, so both see the same load: the table shows both and the candidate's ratios.
--profile realistic races on the drawn plants (model mismatch), the shipped one on the nominal car.
--agreement repeats each of the candidate EV's solves with a converged Ipopt solve of the same
problem (same state, other car's distribution, stamp and initial guess; to tolerance 1e-6 within 200
iterations) and prints how far the candidate's commands and plans are from it
(the solve times are those of the candidate alone; the load is higher, so time such runs apart).
Then the candidate EV's solve time per number of obstacle slots K = 1, 2, 3 (`obstacle_scene`): a
controller built for K other cars laps past K slow cars (--slot-steps solves each), K = 1 being the
one-opponent problem the races use; the issue-28 target is p99 <= 8 ms at K = 3.

    python bench/mpcc.py                 # the shipped MPCC beside the Ipopt reference
    python bench/mpcc.py --json          # one JSON object: p50_ms, p99_ms, max_ms, success_rate, ...
    python bench/mpcc.py --set solver.warm_start_mu=1e-3 --set solver.limits.ipopt.max_iter=20 --backend ipopt
    python bench/mpcc.py --backend fatrop --steps 600 --profile realistic
    python bench/mpcc.py --agreement     # and how far its plans are from converged ones
    python bench/mpcc.py --slot-steps 0  # without the per-K solve times
"""
import argparse
import json
import os
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path
from typing import Optional

import numpy as np
import yaml

from kmdkl_racing.config_files import load_yaml
from kmdkl_racing.control import MPCCConfig, MPCCController
from kmdkl_racing.errors import InputError
from kmdkl_racing.control.policies import policy_file, shipped_policies
from kmdkl_racing.paths import config_path, default_track_path
from kmdkl_racing.apps.race import Racer
from kmdkl_racing.session.config import RaceConfig
from kmdkl_racing.track import Track
from kmdkl_racing.trajectory import TrajectoryDistribution
from kmdkl_racing.vehicle import VehicleModel, VehicleParams

RACE_SECONDS = 20.0  # s of simulated race per seed (400 control ticks at 20 Hz)
REFERENCE = ("ipopt", [])  # backend and settings of the Ipopt reference (limits: the YAMLs' solver.limits.ipopt)
CONVERGED_ITERATIONS = 200  # the agreement reference: Ipopt run to its tolerance
CONVERGED_WALL_TIME = 1.0   # s
CONVERGED_TOLERANCE = 1.0e-6  # and no "acceptable" early stop
SLOT_COUNTS = (1, 2, 3)  # K of the per-K solve times
# (s at time 0 in m ahead of the EV, e_lat m, speed m/s) of the slow cars of the per-K scene: car j
# is in the scenes of K > j, each across the EV's path so that its ellipse binds when the EV passes
SCENE_CARS = ((1.0, 0.1, 0.5), (1.8, -0.2, 0.5), (2.6, 0.15, 0.5))
SCENE_START = -2.0  # s (wrapped) of the EV at the start: the home straight
SCENE_DT = 0.05     # s, the race loop's 20 Hz


class Agreement:
    """How far one EV controller's answers are from a converged Ipopt solve of the same problem.

    `observe` is called after each solve of the watched controller with what it was given and
    the warm start it solved from; the reference solves the same NLP from that same guess to
    convergence, so each comparison is of the watched answer and the optimum it approximates
    (from another guess a converged solve may settle in another local optimum: the other side
    of the other car).
    """

    def __init__(self, track: Track, params: VehicleParams, watched: MPCCConfig):
        self.watched = watched
        converged = replace(watched.solver, backend="ipopt", max_iter=CONVERGED_ITERATIONS,
                            max_wall_time=CONVERGED_WALL_TIME, tol=CONVERGED_TOLERANCE, acceptable_iter=0)
        self.reference = MPCCController(track, params, replace(watched, solver=converged))
        self.rows = []
        self.skipped = 0

    def observe(self, state, opponent, stamp: float, warm_start, result, speed_limit=None) -> None:
        self.reference.start_from(warm_start)
        reference = self.reference.solve(state, opponent=opponent, stamp=stamp, speed_limit=speed_limit)
        if not (reference.ok and result.ok):
            self.skipped += 1
            return
        command = np.abs(result.command - reference.command)
        plan = np.hypot(*(result.plan_states[:, :2] - reference.plan_states[:, :2]).T)
        self.rows.append((command[0], command[1], float(plan.max())))

    def report(self) -> dict:
        rows = np.asarray(self.rows, dtype=float).reshape(-1, 3)
        figures = {"n": int(rows.shape[0]), "skipped": self.skipped}
        for column, name in enumerate(("force_n", "steering_rad", "plan_xy_m")):
            values = rows[:, column] if rows.size else np.full(1, np.nan)
            figures[name] = {"p50": float(np.percentile(values, 50)), "p99": float(np.percentile(values, 99)),
                             "max": float(values.max())}
        return figures


def _watch(agreement: Agreement) -> None:
    """Make every solve of the agreement's watched controller (the EV's, in the race's control loop)
    report what it was given and its answer to it."""
    solve = MPCCController.solve

    def solve_and_compare(controller, state, opponent=None, stamp=0.0, speed_limit=None):
        if controller.config != agreement.watched:
            return solve(controller, state, opponent, stamp, speed_limit)
        warm_start = controller.warm_start()
        result = solve(controller, state, opponent, stamp, speed_limit)
        agreement.observe(state, opponent, stamp, warm_start, result, speed_limit)
        return result

    MPCCController.solve = solve_and_compare


def _scene_prediction(track: Track, car, stamp: float, horizon: int, dt: float) -> TrajectoryDistribution:
    """The exact prediction of a scene car (constant speed and offset along the centreline)."""
    ahead, e_lat, speed = car
    s = track.wrap(SCENE_START + ahead + speed * (stamp + dt * np.arange(1, horizon + 1)))
    x, y, psi = track.to_cartesian(s, np.full(horizon, e_lat), np.zeros(horizon))
    frenet = np.column_stack([s, np.full(horizon, e_lat), np.zeros(horizon), np.full(horizon, speed)])
    return TrajectoryDistribution("scene", stamp, dt, frenet, np.zeros((horizon, 4, 4)), np.column_stack([x, y]),
                                  psi, np.zeros((horizon, 2, 2)))


def obstacle_scene(track: Track, params: VehicleParams, config: MPCCConfig, slots: int, steps: int) -> dict:
    """The solve times of an EV controller built for `slots` other cars (`slots` obstacle slots)
    lapping for `steps` control periods past the first `slots` of SCENE_CARS (which it laps again
    and again), stepped with the vehicle model (the cars do not collide); with the share of the
    solves with an ellipse live (a car within the activation distance of the EV)."""
    controller = MPCCController(track, params, config, opponents=slots)
    model = VehicleModel(params, dt=SCENE_DT, substeps=2)
    x, y, psi = track.to_cartesian(track.wrap(SCENE_START), 0.0, 0.0)
    state = np.array([float(x), float(y), float(psi), 0.0, 0.0, 0.0])
    cars = SCENE_CARS[:slots]
    seconds, ok, live = [], [], []
    for tick in range(steps):
        stamp = tick * SCENE_DT
        others = [_scene_prediction(track, car, stamp, config.horizon, config.dt) for car in cars]
        result = controller.solve(state, others, stamp=stamp)
        seconds.append(result.solve_time)
        ok.append(result.ok)
        positions = [track.to_cartesian(track.wrap(SCENE_START + ahead + speed * stamp), e_lat, 0.0)[:2]
                     for ahead, e_lat, speed in cars]
        live.append(min(float(np.hypot(x - state[0], y - state[1])) for x, y in positions)
                    <= config.obstacle.activation_distance)
        state = model.step(state, result.command)
    return dict(_percentiles(seconds, ok), slots=controller.obstacle_slots, ellipse_active_share=float(np.mean(live)))


def _percentiles(seconds, ok):
    ms = np.asarray(seconds, dtype=float) * 1000.0
    return {"n": int(ms.size), "p50_ms": float(np.percentile(ms, 50)), "p95_ms": float(np.percentile(ms, 95)),
            "p99_ms": float(np.percentile(ms, 99)), "max_ms": float(ms.max()), "mean_ms": float(ms.mean()),
            "success_rate": float(np.mean(ok))}


def _override(data: dict, key: str, value) -> None:
    """data[a][b] = value for key "a.b" (the key must exist: a typo is an error, not a no-op)."""
    *sections, name = key.split(".")
    for section in sections:
        data = data[section]
    if name not in data:
        raise KeyError(key)
    data[name] = value


def _value(text: str):
    """A YAML value; '1e-3' too (YAML 1.1 reads it as a string)."""
    value = yaml.safe_load(text)
    if isinstance(value, str):
        try:
            return float(value)
        except ValueError:
            return value
    return value


def _config_file(directory: Path, shipped: Path, label: str, backend: Optional[str], overrides) -> str:
    """The path of the shipped YAML, or of a copy with another backend (None: the shipped one) and the overrides."""
    if backend is None and not overrides:
        return str(shipped)
    data = load_yaml(shipped, "MPCC config")
    if backend is not None:
        data["solver"]["backend"] = backend
    for key, value in overrides:
        _override(data, key, value)
    path = directory / label
    path.mkdir(exist_ok=True)
    path = path / shipped.name
    path.write_text(yaml.safe_dump(data))
    return str(path)


def _race_figures(racer, args, seed, ego_file, opponent_file, figures) -> None:
    config = RaceConfig.from_yaml(policy=opponent_file, predictor="cav", seed=seed, laps=3, profile=args.profile,
                                  max_duration=RACE_SECONDS, solver_time_limit=None, ego_mpcc=ego_file)
    outcome = racer.run(config)
    log = outcome.log
    for car in ("ev", "ov"):  # the periods with a solve (a safe stop without an own state solves nothing)
        solved = np.isfinite(log["%s_solve_time" % car])
        figures["%s_time" % car].extend(log["%s_solve_time" % car][solved])
        figures["%s_ok" % car].extend(log["%s_solve_ok" % car][solved])
    gap = np.hypot(*(log["ev_state"][:, :2] - log["ov_state"][:, :2]).T)
    figures["near"].extend(gap <= figures["activation"])
    figures["races"].append({key: getattr(outcome.result, key) for key in ("seed", "end_reason", "overtakes",
                                                                  "collisions_minor", "collisions_major",
                                                                  "ev_left_track")})


def run(args) -> dict:
    track = Track.from_yaml(default_track_path())
    params = VehicleParams.from_yaml()
    overrides = [(key, _value(value)) for key, value in (item.split("=", 1) for item in args.set)]
    variants = {"reference": REFERENCE, "candidate": (args.backend, overrides)}
    with tempfile.TemporaryDirectory() as scratch:
        files, figures = {}, {}
        for label, (backend, changes) in variants.items():
            files[label] = (_config_file(Path(scratch), config_path("mpcc_ego.yaml"), label, backend, changes),
                            _config_file(Path(scratch), policy_file(args.policy), label, backend, changes))
            started = time.perf_counter()
            ego_config = MPCCConfig.from_yaml(files[label][0])
            MPCCController(track, params, ego_config)  # compiles the solver into the cache if needed
            figures[label] = {"ev_time": [], "ev_ok": [], "ov_time": [], "ov_ok": [], "near": [], "races": [],
                              "activation": ego_config.obstacle.activation_distance,
                              "backend": ego_config.solver.backend,
                              "build_s": time.perf_counter() - started}
        agreement = None
        if args.agreement:
            agreement = Agreement(track, params, MPCCConfig.from_yaml(files["candidate"][0]))
            _watch(agreement)
        racer = Racer()
        seed = args.seed
        while len(figures["candidate"]["ev_time"]) < args.steps:
            for label in variants:  # the same seed back to back: both under the same load
                _race_figures(racer, args, seed, *files[label], figures[label])
            seed += 1
        ego_candidate = MPCCConfig.from_yaml(files["candidate"][0])
        per_slots = {str(slots): obstacle_scene(track, params, ego_candidate, slots, args.slot_steps)
                     for slots in (SLOT_COUNTS if args.slot_steps > 0 else ())}
    reports = {}
    for label, (_, changes) in variants.items():
        data = figures[label]
        report = _percentiles(data["ev_time"], data["ev_ok"])
        report.update({"backend": data["backend"], "settings": {key: value for key, value in changes},
                       "ellipse_active_share": float(np.mean(data["near"])),
                       "opponent": _percentiles(data["ov_time"], data["ov_ok"]),
                       "build_or_load_s": data["build_s"], "races": data["races"]})
        reports[label] = report
    report = dict(reports["candidate"], policy=args.policy, predictor="cav", profile=args.profile,
                  load_average=list(os.getloadavg()), machine={"cpus": os.cpu_count()}, obstacle_slots=per_slots)
    if agreement is not None:
        report["agreement"] = agreement.report()
    reference = reports["reference"]
    report["reference"] = reference
    report["ratio"] = {key: report[key] / reference[key] for key in ("p50_ms", "p99_ms", "max_ms", "mean_ms")}
    return report


TARGETS = (("p50_ms", 4.0), ("p99_ms", 12.0), ("max_ms", 20.0))  # issue 15, EV solves
TARGET_SUCCESS = 0.995
TARGET_SLOTS_P99 = (3, 8.0)  # issue 28: K = 3 obstacles, p99 ms


def _rows(name: str, report: dict):
    for car, figures in (("EV", report), ("OV", report["opponent"])):
        print("  %-10s %-4s %8.1f %8.1f %8.1f %8.1f %8.1f %8.1f%%" % (
            name, car, figures["p50_ms"], figures["p95_ms"], figures["p99_ms"], figures["max_ms"],
            figures["mean_ms"], 100.0 * figures["success_rate"]))


def _outcomes(report: dict) -> str:
    races = report["races"]
    return "%d races: %d overtakes, %d minor / %d major collision(s), EV left the track in %d" % (
        len(races), sum(r["overtakes"] for r in races), sum(r["collisions_minor"] for r in races),
        sum(r["collisions_major"] for r in races), sum(bool(r["ev_left_track"]) for r in races))


def print_table(report: dict) -> None:
    settings = ", ".join("%s=%s" % item for item in report["settings"].items()) or "shipped settings"
    print("MPCC solve time, %s backend (%s), EV vs %s OV (CAV predictor), %s profile, %d EV solves"
          % (report["backend"], settings, report["policy"], report["profile"], report["n"]))
    print("  load average %.2f %.2f %.2f on %d CPUs; solver build/load %.1f s"
          % (*report["load_average"], report["machine"]["cpus"], report["build_or_load_s"]))
    print("  EV ellipse constraints live in %.0f%% of the solves" % (100.0 * report["ellipse_active_share"]))
    print("  %-10s %-4s %8s %8s %8s %8s %8s %9s" % ("", "car", "p50 ms", "p95 ms", "p99 ms", "max ms", "mean ms",
                                                   "success"))
    _rows("reference", report["reference"])
    _rows("candidate", report)
    print("  candidate / reference (EV): " + ", ".join("%s %.2f" % (key[:-3], value)
                                                      for key, value in report["ratio"].items()))
    print("  reference: " + _outcomes(report["reference"]))
    print("  candidate: %s" % _outcomes(report))
    verdict = ["%s %.1f %s %.0f" % (key, report[key], "<=" if report[key] <= limit else ">", limit)
               for key, limit in TARGETS]
    verdict.append("success %.1f%% %s %.1f%%" % (100.0 * report["success_rate"],
                                               ">=" if report["success_rate"] >= TARGET_SUCCESS else "<",
                                               100.0 * TARGET_SUCCESS))
    print("  targets (EV): " + ", ".join(verdict))
    if report["obstacle_slots"]:
        print("  EV solve time per number of obstacle slots K (%s backend; K slow cars lapped, no race):"
              % report["backend"])
        print("    %-3s %8s %8s %8s %8s %9s %6s" % ("K", "solves", "p50 ms", "p99 ms", "max ms", "success", "live"))
        for figures in report["obstacle_slots"].values():
            print("    %-3d %8d %8.1f %8.1f %8.1f %8.1f%% %5.0f%%" % (
                figures["slots"], figures["n"], figures["p50_ms"], figures["p99_ms"], figures["max_ms"],
                100.0 * figures["success_rate"], 100.0 * figures["ellipse_active_share"]))
        slots, limit = TARGET_SLOTS_P99
        if str(slots) in report["obstacle_slots"]:
            p99 = report["obstacle_slots"][str(slots)]["p99_ms"]
            print("  target (EV, K = %d): p99 %.1f %s %.0f" % (slots, p99, "<=" if p99 <= limit else ">", limit))
    if "agreement" in report:
        agreement = report["agreement"]
        print("  agreement with a converged Ipopt solve of the same problem (%d EV solves, %d skipped: "
              "either not ok):" % (agreement["n"], agreement["skipped"]))
        for key, label in (("force_n", "command force |diff| N"), ("steering_rad", "command steering |diff| rad"),
                           ("plan_xy_m", "plan position, largest diff over the horizon, m")):
            print("    %-48s p50 %.3f  p99 %.3f  max %.3f" % (label, agreement[key]["p50"], agreement[key]["p99"],
                                                            agreement[key]["max"]))


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--steps", type=int, default=400, help="at least this many EV solves (default 400)")
    parser.add_argument("--policy", default="aggressive", choices=shipped_policies())
    parser.add_argument("--backend", default=None, choices=("ipopt", "fatrop", "sqp"),
                        help="the candidate's solver back end (default: the shipped YAMLs')")
    parser.add_argument("--seed", type=int, default=1, help="first race seed (default 1)")
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                        help="a candidate's MPCC setting, e.g. solver.limits.sqp.max_iter=3 (repeatable; "
                             "YAML values)")
    parser.add_argument("--profile", default="ideal", help="simulation profile of the races (default ideal)")
    parser.add_argument("--agreement", action="store_true",
                        help="compare each candidate EV solve with a converged Ipopt solve of the same problem")
    parser.add_argument("--slot-steps", type=int, default=400,
                        help="EV solves per number of obstacle slots K = 1, 2, 3 (default 400; 0: none)")
    parser.add_argument("--json", action="store_true", help="print one JSON object instead of the table")
    args = parser.parse_args(argv)
    if args.steps < 1:
        parser.error("--steps must be positive")
    if args.slot_steps < 0:
        parser.error("--slot-steps must not be negative")
    if any("=" not in item for item in args.set):
        parser.error("--set takes KEY=VALUE, e.g. solver.limits.sqp.max_iter=3")
    try:
        report = run(args)
    except KeyError as error:
        parser.error("--set: the MPCC config has no setting %s" % error)
    except InputError as error:
        parser.error(str(error))
    if args.json:
        print(json.dumps(report))
    else:
        print_table(report)
    return 0


if __name__ == "__main__":
    sys.exit(main())
