"""`kmdkl-racing evaluate`: the paper's experiment in simulation, written as a report.

The races (Table I, the unseen policy, the unseen-opponent suite, more than one opponent, the
held-out common logs) and then the open-loop replays
run as tasks in local worker processes, or on a Dask cluster (`--scheduler tcp://HOST:PORT`);
finished races and replays are kept, so a killed run resumes. Then results.json and report.md.
"""
import time
from dataclasses import replace
from pathlib import Path

from ..errors import InputError


def add_arguments(parser) -> None:
    parser.add_argument("--config", help="experiment YAML (default: config/experiment.yaml)")
    parser.add_argument("--out", required=True, help="output directory (re-running resumes it)")
    parser.add_argument("--quick", action="store_true", help="the config's quick smoke-test profile")
    parser.add_argument("--profile", help="simulation profile of every race (default: the config's, realistic); "
                                          "`--profile ideal` for the ideal-world table")
    parser.add_argument("--races", type=int, help="races per policy and predictor, Table I and the unseen study, and "
                                                  "per opponent of the suite and grid of the multi-opponent study "
                                                  "where these run (default: the config's)")
    parser.add_argument("--train", action="store_true",
                        help="regenerate the datasets and retrain every model first (as `make models`)")
    parser.add_argument("--workers", type=int, help="local worker processes (default: the config's, 0 = one per core)")
    parser.add_argument("--scheduler", help="run the races on the Dask cluster of this scheduler (tcp://HOST:PORT) "
                                            "instead of local processes")
    parser.add_argument("--sim-config", help="simulator YAML for the races (default: config/sim.yaml)")
    parser.add_argument("--max-duration", type=float,
                        help="cap every race at this many simulated seconds (for smoke tests)")


def config_from_args(args):
    from .experiment import ExperimentConfig

    config = ExperimentConfig.from_yaml(args.config, quick=args.quick, profile=args.profile, races=args.races)
    if args.workers is not None:
        if args.workers < 0:
            raise InputError("--workers must be 0 (one per core) or positive, got %d" % args.workers)
        config = replace(config, workers=args.workers)
    if args.sim_config:
        config = replace(config, sim_config=str(Path(args.sim_config).resolve()))
    if args.max_duration is not None:
        if args.max_duration <= 0:
            raise InputError("--max-duration must be positive, got %r" % args.max_duration)
        config = replace(config, max_duration=args.max_duration)
    if args.scheduler:
        config = replace(config, scheduler=args.scheduler)
    return config


def evaluate(config, out, train: bool = False, progress: bool = True):
    """Run (or resume) the protocol in `out` and write its results; returns (results path, report path, summary)."""
    from ..paths import default_track_path
    from ..prediction.predictor_config import predictor_options
    from ..track import Track
    from .experiment import common_log_jobs, run_races
    from .open_loop_study import load_replay, run_replays
    from .parallel import available_cores, connect, worker_count
    from .report import write_report
    from .summary import summarise

    if config.scheduler:  # an unreachable scheduler is refused before anything is written
        connect(config.scheduler).close()
    started = time.perf_counter()
    if train:
        from .models import make_models

        make_models()
    jobs, ran = run_races(config, out, progress)
    sources = common_log_jobs(config, jobs)
    run_replays(config, sources, out, progress)
    minutes = (time.perf_counter() - started) / 60.0
    track = Track.from_yaml(default_track_path())
    replays = {str(source.directory(".")): load_replay(source, out) for source in sources}
    summary, extras = summarise(config, jobs, out, track, predictor_options("cav").dt, sources, replays)
    executor = ("Dask cluster %s" % config.scheduler if config.scheduler
                else "%d local worker process(es)" % worker_count(config.workers or None, max(ran, 1)))
    summary["run"] = {"races_run": ran, "wall_minutes": minutes, "executor": executor,
                      "races_per_minute": ran / minutes if ran and minutes > 0 else None, "cores": available_cores()}
    report = write_report(summary, extras, config, jobs, out, track)
    return Path(out) / "results.json", report, summary


def run(args) -> int:
    from .race_command import writable_directory
    from .tables import open_loop_markdown, run_line, table_markdown
    from .report import json_ready

    config = config_from_args(args)
    out = writable_directory(args.out)
    started = time.perf_counter()
    _, report, summary = evaluate(config, out, train=args.train)
    results = json_ready(summary)
    if results.get("open_loop", {}).get("groups", {}).get("trained"):
        print(open_loop_markdown(results))
        print()
    print(table_markdown(results))
    print("\n%s\n%d races in %.1f min; report: %s" % (run_line(results), len(summary["races"]),
                                                   (time.perf_counter() - started) / 60.0, report))
    return 0
