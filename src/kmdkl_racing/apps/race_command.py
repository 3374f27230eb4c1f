"""`kmdkl-racing race`: one race, written as DIR/result.json, DIR/log.npz and DIR/race.png: head to head
(`--policy`), or against several OVs (`--opponents aggressive,passive,FILE.yaml`: cars ov, ov2, ...)."""
from dataclasses import fields
from pathlib import Path
from typing import Tuple

import numpy as np

from ..control.config import BACKENDS
from ..control.policies import absolute_policy, load_policy, shipped_policies
from ..errors import InputError
from ..track import Track
from ..session.config import OODReaction, PolicySwitch, RaceConfig
from ..session.race import RaceOutcome
from .race import Racer

RESULT_FILE, LOG_FILE, PLOT_FILE = "result.json", "log.npz", "race.png"
POLICY_HELP = "OV policy: %s, or a policy YAML file" % ", ".join(shipped_policies())
CHOICES = {f.name: f.default for f in fields(RaceConfig) if f.name in ("policy", "predictor", "seed",
                                                                       "prediction_radius")}


def parse_opponents(text: str) -> Tuple[str, ...]:
    """The policies of `--opponents` (comma-separated names or files, each made absolute); InputError
    for an empty entry or list, or an unknown policy."""
    parts = [part.strip() for part in str(text).split(",")]
    if not parts or any(not part for part in parts):
        raise InputError("--opponents is a comma-separated list of policies (e.g. aggressive,passive,FILE.yaml), "
                         "got %r" % (text,))
    for part in parts:
        load_policy(part)
    return tuple(absolute_policy(part) for part in parts)


def opponent_choices(args) -> dict:
    """The RaceConfig choices of the OVs: `--policy` (one OV) or `--opponents` (several); both is an InputError."""
    policy, opponents = getattr(args, "policy", None), getattr(args, "opponents", None)
    if policy is not None and opponents is not None:
        raise InputError("--policy and --opponents both given: --policy is the one-opponent race, --opponents "
                         "lists every OV's policy (its first is the first OV's)")
    if opponents is not None:
        choices = {"opponents": parse_opponents(opponents)}
        choices["policy"] = choices["opponents"][0]
        return choices
    return {"policy": absolute_policy(CHOICES["policy"] if policy is None else policy)}


def add_arguments(parser) -> None:
    parser.add_argument("--policy", help=POLICY_HELP + " (default: %s)" % CHOICES["policy"])
    parser.add_argument("--opponents", metavar="POLICY,POLICY,...",
                        help="race several OVs, in grid order (cars ov, ov2, ov3, ...): comma-separated policies, "
                             "each a shipped name or a policy YAML file; not with --policy")
    parser.add_argument("--prediction-radius", type=float,
                        help="with several OVs, the EV predicts those within this many metres along the track "
                             "(default: %g)" % CHOICES["prediction_radius"])
    parser.add_argument("--predictor", default=CHOICES["predictor"],
                        help="the EV's predictor (see prediction.registry; default: %(default)s)")
    parser.add_argument("--model-dir", help="directory of a learned predictor's model")
    parser.add_argument("--calibration", choices=("online", "offline", "none"),
                        help="recalibration of the predictor's covariances (default: config/predictor.yaml's)")
    parser.add_argument("--ood-k-sigma", type=float,
                        help="while the prediction is out of distribution, the EV keeps this many standard deviations")
    parser.add_argument("--ood-speed-limit", type=float,
                        help="while the prediction is out of distribution, the EV's speed limit (m/s) near the OV")
    parser.add_argument("--backend", choices=BACKENDS,
                        help="both cars' MPCC solver back end, each with its own iteration and time limits "
                             "(default: the MPCC files')")
    parser.add_argument("--switch", action="append", default=[], metavar="POLICY@SECONDS[+close]",
                        help="the OV drives POLICY (a shipped name or a policy file) from SECONDS after the start, "
                             "e.g. cooperative@20; with +close at the first control period from then on with "
                             "another car 0-4 m behind it, e.g. cooperative@8+close; repeat for more switches")
    parser.add_argument("--laps", type=int, help="EV laps to race (default: config/sim.yaml)")
    parser.add_argument("--seed", type=int, default=CHOICES["seed"],
                        help="seed of the starting grid (default: %(default)s)")
    parser.add_argument("--track", help="track YAML (default: config/tracks/l_shape.yaml)")
    parser.add_argument("--config", help="simulator YAML (default: config/sim.yaml)")
    parser.add_argument("--profile", help="simulation profile of the simulator YAML: ideal or realistic "
                                          "(default: its race.profile)")
    parser.add_argument("--max-duration", type=float, help="stop the race after this many simulated seconds")
    parser.add_argument("--continue-after-major", action="store_true",
                        help="keep racing after a major collision instead of ending the race")
    parser.add_argument("--out", required=True, help="output directory")


def config_from_args(args, predictor: str) -> RaceConfig:
    """The RaceConfig of the race/generate command line (every flag validated) with the EV's `predictor`."""
    overrides = dict(opponent_choices(args), seed=args.seed, predictor=predictor)
    if getattr(args, "prediction_radius", None) is not None:
        overrides["prediction_radius"] = args.prediction_radius
    options = {}
    if getattr(args, "model_dir", None):
        options["model_dir"] = args.model_dir
    if getattr(args, "calibration", None):
        options["calibration"] = args.calibration
    if options:
        overrides["predictor_options"] = options
    if getattr(args, "ood_k_sigma", None) is not None or getattr(args, "ood_speed_limit", None) is not None:
        overrides["ood_reaction"] = OODReaction(k_sigma=args.ood_k_sigma, speed_limit=args.ood_speed_limit)
    if getattr(args, "backend", None):
        overrides["backend"] = args.backend
    if getattr(args, "switch", None):
        parsed = sorted((PolicySwitch.parse(text) for text in args.switch), key=lambda switch: switch.at)
        overrides["switches"] = tuple(PolicySwitch(switch.at, absolute_policy(switch.policy)) for switch in parsed)
    if args.laps is not None:
        overrides["laps"] = args.laps
    if args.track:
        Track.from_yaml(args.track)
        overrides["track_path"] = str(Path(args.track).resolve())
    if getattr(args, "max_duration", None) is not None:
        overrides["max_duration"] = args.max_duration
    if getattr(args, "profile", None):
        overrides["profile"] = args.profile
    if getattr(args, "continue_after_major", False):
        overrides["stop_on_major"] = False
    return RaceConfig.from_yaml(args.config, **overrides)


def writable_directory(path) -> Path:
    """Create `path` if needed and check that files can be written there (InputError if not)."""
    directory = Path(path)
    try:
        directory.mkdir(parents=True, exist_ok=True)
        probe = directory / ".write_test"
        probe.write_text("")
        probe.unlink()
    except OSError as error:
        raise InputError("cannot write to output directory %s: %s" % (directory, error)) from error
    return directory


def write_outputs(outcome: RaceOutcome, track: Track, directory) -> Path:
    """result.json, log.npz (every array of the race log) and race.png in `directory`."""
    from ..session.plot import plot_race

    directory = writable_directory(directory)
    outcome.result.write(directory / RESULT_FILE)
    np.savez_compressed(directory / LOG_FILE, **outcome.log)
    plot_race(track, outcome.log, outcome.result, directory / PLOT_FILE)
    return directory


def run(args) -> int:
    from .parallel import limit_threads

    # one thread, as in evaluate's and generate's workers: a seed then gives the same race
    # whichever command runs it, and two races side by side do not spin in torch's thread pools
    # (on 2 cores that made a KM-DKL prediction 70x slower)
    limit_threads()
    config = config_from_args(args, args.predictor)
    out = writable_directory(args.out)
    racer = Racer()
    outcome = racer.run(config)
    write_outputs(outcome, racer.track(config), out)
    print(outcome.result.summary_line())
    print("wrote %s" % ", ".join(str(out / name) for name in (RESULT_FILE, LOG_FILE, PLOT_FILE)))
    return 0
