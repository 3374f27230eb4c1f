"""`kmdkl-racing demo`: one simulated race through roslaunch until the EV has passed the OV, then its outcome.

Runs launch/sim_race.launch headless (sim_node, both cars' estimators, state exchange, the
ego's predictor, both MPCCs, race_monitor) with the shipped KM-DKL model, in the realistic world
of race seed 0 (the plant, the actuation, the Wi-Fi between the cars and the OV's driver drawn
from the seed, as `kmdkl-racing race --profile realistic --seed 0` draws them), against the
passive OV (or the policy given by name or file): it keeps its line and its speed and ignores the
EV, neither blocking nor avoiding it, so keeping the two apart while passing is the EV's alone,
around the OV's predicted ellipses. The aggressive OV blocks: through ROS the EV got past it in 4
of 7 runs on the development machine (seeds 0 and 30), the duel turning on small differences of
timing that a ROS race does not repeat, and in the ideal world it drives its own plan so exactly
that the EV rarely does. The race ends once the EV has passed (`--until-overtakes`, the pass held
for 1 s) or after `--laps` laps.
Keeps roslaunch's output in DIR/roslaunch.log, prints the outcome that race_monitor wrote to
DIR/result.json and whether and when the EV passed; DIR/race.png is the whole race and, beside
it, the moment of the pass with the OV's predicted 1- and 2-sigma ellipses and the EV's plan.
"""
import os
import shutil
import subprocess
import time
from pathlib import Path

from .. import realtime
from ..control import MPCCConfig
from ..control.policies import absolute_policy, load_policy, shipped_policies
from ..errors import InputError
from ..paths import config_path
from ..ros.params import node_settings
from ..session.plot import MOMENT_LEAD
from ..session.profiles import load_profile
from ..session.result import RaceResult


def add_arguments(parser) -> None:
    parser.add_argument("--out", default="out/demo", help="output directory (default: out/demo)")
    parser.add_argument("--predictor", default="kmdkl", help="the EV's predictor (default: kmdkl)")
    parser.add_argument("--policy", default="passive", help="the OV's policy: %s or a policy YAML file "
                        "(default: passive)" % ", ".join(shipped_policies()))
    parser.add_argument("--laps", type=int, default=3, help="EV laps at most (default: 3, the protocol's race)")
    parser.add_argument("--until-overtakes", type=int, default=1,
                        help="end the race once the EV has passed this many times (default: 1; 0: race every lap)")
    parser.add_argument("--profile", default="realistic", help="simulation profile of config/sim.yaml (default: "
                        "realistic, the world of race seed --seed)")
    parser.add_argument("--seed", type=int, default=0, help="the race seed the realistic world is drawn from "
                        "(default: 0)")
    parser.add_argument("--real-time-factor", type=float, default=1.0,
                        help="simulated seconds per wall second (default 1.0, real time, as on the cars; 0.5 gives "
                        "a loaded machine room)")
    parser.add_argument("--normal-priority", action="store_true",
                        help="run the estimators, MPCCs and predictor at normal priority instead of config/nodes.yaml's "
                             "SCHED_FIFO realtime_priority (roslaunch realtime:=false)")
    parser.add_argument("--timeout", type=float, default=900.0, help="wall-clock seconds before giving up")


def outcome_lines(result: RaceResult) -> list:
    """The race's outcome as a few readable lines."""
    fmt = lambda d: "/".join("%.1f" % (d[k] or 0.0) for k in ("p50", "p99", "max"))
    rates = result.rates_hz or {}
    return [
        "%s EV vs %s OV: %d/%d lap(s) in %.1f s of simulated time (%s)" % (
            result.predictor, result.policy, result.laps_completed, result.laps, result.duration_s,
            result.end_reason),
        "overtakes: %d   collisions: %d minor, %d major   EV left the track: %s" % (
            result.overtakes, result.collisions_minor, result.collisions_major, result.ev_left_track),
        "EV MPCC solve p50/p99/max: %s ms (fallback rate %.1f%%)   OV MPCC: %s ms" % (
            fmt(result.solve_time_ms), 100.0 * result.ev_fallback_rate, fmt(result.ov_solve_time_ms)),
        "prediction p50/p99/max: %s ms over %d predictions (%d CAV fallbacks)" % (
            fmt(result.prediction_time_ms), result.predictions, result.predictor_fallbacks),
        "rates (simulated time): EV plan %s Hz, OV plan %s Hz, prediction %s Hz" % tuple(
            "%.1f" % rates[k] if rates.get(k) else "n/a" for k in ("ev_plan", "ov_plan", "prediction")),
    ] + result.loop_lines() + real_time_lines(result) + missed_periods_lines(result)


def pass_lines(result: RaceResult, picture) -> list:
    """Whether and when the EV passed the OV, and where the picture of the moment is."""
    if not result.overtakes:
        return ["no pass: the EV stayed behind the %s OV for %d lap(s) (%s); race.png: %s" % (
            result.policy, result.laps_completed, result.end_reason, picture)]
    first = result.overtake_times[0]
    return ["the EV passed the %s OV %d time(s), first at t = %.1f s of racing (held for 1 s), with %d minor and "
            "%d major collision(s)" % (result.policy, result.overtakes, first, result.collisions_minor,
                                      result.collisions_major),
            "race.png: the whole race, and the moment %.1f s before the pass with the predicted 1/2-sigma ellipses "
            "and the EV's plan: %s" % (MOMENT_LEAD, picture)]


def scheduling_line(normal_priority: bool) -> str:
    """The real-time priorities config/nodes.yaml gives the car's nodes, and whether this machine grants them."""
    if normal_priority:
        return "scheduling: normal priority (--normal-priority)"
    priorities = {label: node_settings(node, lambda _name, default: default).realtime_priority
                  for label, node in (("estimator", "estimator_node"), ("MPCC", "mpcc_node"),
                                      ("predictor", "predictor_node"))}
    wanted = [value for value in priorities.values() if value]
    if not wanted:
        return "scheduling: normal priority (config/nodes.yaml sets no realtime_priority)"
    listed = ", ".join("%s %d" % item for item in priorities.items())
    refused = realtime.refusal(max(wanted))
    if refused is None:
        return "scheduling: SCHED_FIFO %s; the simulator and the tools at normal priority" % listed
    return ("scheduling: SCHED_FIFO (%s) refused here (%s): the nodes run at normal priority and may miss "
            "periods (docs/design/realtime.md: real-time scheduling)" % (listed, refused))


def real_time_lines(result: RaceResult) -> list:
    """The pace the simulation kept while racing (simulated s per wall s), if measured."""
    factor = result.real_time_factor
    return [] if factor is None else ["real-time factor achieved while racing: %.2f" % factor]


def missed_periods_lines(result: RaceResult) -> list:
    """How many computations overran their period (the count, share and worst excess), if measured."""
    missed = result.missed_periods
    if not missed:
        return []
    parts = ["%s %d (%.1f%%, worst +%.0f ms)" % (name, row["count"], 100.0 * row["fraction"], row["max_excess_ms"] or 0.0)
             for name, row in ((label, missed[key]) for label, key in (("EV MPCC", "ev_mpcc"), ("OV MPCC", "ov_mpcc"),
                                                                       ("prediction", "prediction")))]
    return ["missed periods: " + ", ".join(parts)]


def run(args) -> int:
    if shutil.which("roslaunch") is None or "ROS_PACKAGE_PATH" not in os.environ:
        raise InputError("roslaunch is not available: run `make demo`, or `source env.sh` first")
    if args.laps < 1 or args.real_time_factor <= 0 or args.until_overtakes < 0:
        raise InputError("--laps and --real-time-factor must be positive, --until-overtakes at least 0")
    load_profile(args.profile, config_path("sim.yaml"))  # an unknown profile is refused here
    load_policy(args.policy)
    out = Path(args.out).resolve()
    out.mkdir(parents=True, exist_ok=True)
    if (out / "result.json").exists():
        (out / "result.json").unlink()
    command = ["roslaunch", "kmdkl_racing", "sim_race.launch", "predictor:=%s" % args.predictor,
               "policy:=%s" % absolute_policy(args.policy), "laps:=%d" % args.laps,
               "until_overtakes:=%d" % args.until_overtakes, "profile:=%s" % args.profile, "seed:=%d" % args.seed,
               "out:=%s" % out,
               "real_time_factor:=%g" % args.real_time_factor, "realtime:=%s" % str(not args.normal_priority).lower(),
               # the control period lasts 1 / real_time_factor as long in wall time: so may a solve
               "max_wall_time:=%g" % (MPCCConfig.from_yaml(config_path("mpcc_ego.yaml")).solver.max_wall_time
                                      / args.real_time_factor)]
    env = dict(os.environ, ROS_HOME=str(out / "ros"))
    print("running: %s  (log: %s)" % (" ".join(command), out / "roslaunch.log"), flush=True)
    print(scheduling_line(args.normal_priority), flush=True)
    started = time.perf_counter()
    with open(out / "roslaunch.log", "w") as log:
        try:
            code = subprocess.run(command, stdout=log, stderr=subprocess.STDOUT, env=env, timeout=args.timeout).returncode
        except subprocess.TimeoutExpired:
            code = None
    if not (out / "result.json").is_file():
        tail = (out / "roslaunch.log").read_text(errors="replace").splitlines()[-40:]
        print("\n".join(tail))
        raise InputError("the race did not finish (roslaunch %s); see %s" % (
            "timed out" if code is None else "exited with %s" % code, out / "roslaunch.log"))
    result = RaceResult.load(out / "result.json")
    print("\n".join(outcome_lines(result)))
    print("\n".join(pass_lines(result, out / "race.png")))
    print("wall time %.0f s (release %s)" % (time.perf_counter() - started, result.package_version or "?"))
    return 0
