"""`kmdkl-racing`: the command line of the project.

Each subcommand is a module of the applications layer (`apps/`) with `add_arguments(parser)`
and `run(args) -> int`; this file only lists them and imports just the chosen one, so the
command starts fast.
"""
import argparse
import importlib
import sys
from typing import List, Optional

from .errors import InputError
from .release import version_line

COMMANDS = {
    # name: (module, one-line help)
    "calibrate": ("kmdkl_racing.apps.calibrate", "add the offline calibration of its covariances to a trained model"),
    "calibrate-band": ("kmdkl_racing.apps.calibrate_band", "fit the passing band's own covariance scales on "
                       "closed-loop races of the trained policies"),
    "calibrate-ood": ("kmdkl_racing.apps.calibrate_ood", "set a model's OOD alarm by split conformal prediction on "
                      "races of the trained policies"),
    "demo": ("kmdkl_racing.apps.demo", "one simulated race through roslaunch until the KM-DKL EV has passed the "
             "OV: its outcome, and a picture of the pass"),
    "evaluate": ("kmdkl_racing.apps.evaluate", "run the paper's experiment in simulation and write a report"),
    "extract-bag": ("kmdkl_racing.apps.extract_bag", "turn recorded rosbags into a training dataset"),
    "replay-estimator": ("kmdkl_racing.apps.replay_bag", "run a car's state estimator again on a bag's raw sensors "
                         "and compare it with what the car estimated"),
    "race": ("kmdkl_racing.apps.race_command",
             "run one simulated race against one or more OVs (result.json, log.npz, race.png)"),
    "finetune": ("kmdkl_racing.apps.finetune", "continue training a model on new datasets (warm start, time cap)"),
    "gate": ("kmdkl_racing.apps.gate", "replay a candidate and a baseline model on held-out logs: pass or fail"),
    "generate": ("kmdkl_racing.apps.generate", "generate a training dataset from simulated races"),
    "results-section": ("kmdkl_racing.apps.results_section",
                        "write (or --check) the documentation's results page and the README's headline from an "
                        "evaluate results.json"),
    "make-models": ("kmdkl_racing.apps.models", "regenerate the default datasets and retrain every shipped model"),
    "model-info": ("kmdkl_racing.apps.model_info", "print a model's card (data, parent, package, settings, metrics)"),
    "train": ("kmdkl_racing.apps.train", "train a predictor model (kmdkl, dkl, gpr, dnn) on datasets"),
}


class _Version(argparse.Action):
    """--version: the release line, computed only when asked for (it runs git)."""

    def __call__(self, parser, namespace, values, option_string=None):
        parser.exit(0, version_line() + "\n")


def build_parser(argv: List[str]) -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="kmdkl-racing", description=__doc__.splitlines()[0])
    parser.add_argument("--version", action=_Version, nargs=0,
                        help="print the release (package.xml's version) and the git commit, then exit")
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND")
    subparsers.required = True
    chosen = argv[0] if argv else None
    for name, (module_name, help_text) in COMMANDS.items():
        sub = subparsers.add_parser(name, help=help_text, description=help_text)
        sub.set_defaults(module=module_name)
        if name == chosen:
            importlib.import_module(module_name).add_arguments(sub)
    return parser


def main(argv: Optional[List[str]] = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    parser = build_parser(argv)
    args = parser.parse_args(argv)
    module = importlib.import_module(args.module)
    try:
        return int(module.run(args) or 0)
    except InputError as error:  # one line, also for a multi-line message (a YAML parser's)
        parser.exit(2, "kmdkl-racing %s: error: %s\n" % (args.command, " ".join(str(error).split())))
    except KeyboardInterrupt:
        parser.exit(130, "kmdkl-racing %s: interrupted\n" % args.command)
