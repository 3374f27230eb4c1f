"""`kmdkl-racing calibrate-ood`: set a model's OOD alarm by split conformal prediction.

    kmdkl-racing calibrate-ood --model-dir config/models/kmdkl --predictor kmdkl
    kmdkl-racing calibrate-ood --model-dir config/models/kmdkl --predictor kmdkl --check out/experiment/races/table/kmdkl

Races the model (online calibration, its car's settings: the headless race) against the trained
policies on grids of their own (`--seed`, away from every evaluation and dataset seed), collects
the OOD score of every prediction it made (`prediction.calibration`: the share of recently matured
steps beyond the validation split's 90 % quantile), and writes the split-conformal threshold
(`calibration.ConformalOOD`, the ceil((n + 1)(1 - alpha))-th smallest score) into model.json's
`calibration.ood_conformal`; model.pt is not touched. A predictor with `ood_alarm: conformal`
then raises its flag exactly while the score is above it: on races drawn like the calibration
races at most `alpha` of the predictions. The scores of one race are correlated, so the share
varies from race to race; `--check RACE_DIR...` reads the logged scores of finished races (an
`evaluate` output's `races/<study>/<label>/`) and prints the share above the threshold per
policy: the false alarms on other trained-policy races, the detections on unseen ones.
"""
from collections import defaultdict
from dataclasses import replace
from pathlib import Path
from typing import Dict, List, Sequence

import numpy as np

from ..control.policies import load_policy, policy_name
from ..errors import InputError
from ..session.config import RaceConfig
from ..session.race import NOT_SCORED

CALIBRATION_POLICIES = ("passive", "aggressive")


def add_race_arguments(parser, seed: int, races: int) -> None:
    """The calibration races' flags (shared with calibrate-band, which has seeds of its own)."""
    parser.add_argument("--model-dir", required=True, metavar="DIR", help="model directory (model.json, model.pt)")
    parser.add_argument("--predictor", required=True, help="the model's predictor (kmdkl, dkl, gpr or dnn)")
    parser.add_argument("--policies", default=",".join(CALIBRATION_POLICIES),
                        help="the calibration races' OV policies, comma-separated (default: the trained %(default)s)")
    parser.add_argument("--races", type=int, default=races, help="races per policy (default: %(default)s)")
    parser.add_argument("--laps", type=int, default=3, help="EV laps per race (default: %(default)s, as Table I)")
    parser.add_argument("--seed", type=int, default=seed, help="grid seed of the first race (default: %(default)s)")
    parser.add_argument("--profile", default="realistic",
                        help="simulation profile of the calibration races (default: %(default)s, the experiment's and "
                             "the closest to a car's: the scores of an ideal race are not a car's)")
    parser.add_argument("--workers", type=int, help="worker processes (default: one per core)")
    parser.add_argument("--no-write", action="store_true", help="fit and check only; leave model.json as it is")


def add_arguments(parser) -> None:
    add_race_arguments(parser, seed=600000, races=8)
    parser.add_argument("--alpha", type=float, default=0.05,
                        help="the false-alarm share the threshold allows (default: %(default)s)")
    parser.add_argument("--check", nargs="+", default=[], metavar="RACE_DIR",
                        help="after fitting, the share of predictions above the threshold in these finished races "
                             "(directories holding <policy>_<i>/log.npz)")


def race_scores(log: Dict[str, np.ndarray]) -> np.ndarray:
    """The OOD scores of a race's own predictions (not CAV's stand-ins, not unscored ones)."""
    scored = ~np.asarray(log["pred_fallback"], dtype=bool)
    scores = np.asarray(log["pred_ood_score"], dtype=float)[scored]
    return scores[scores > NOT_SCORED]


def _race(config: RaceConfig):
    from .parallel import worker_racer

    return config.seed, policy_name(config.policy), race_scores(worker_racer().run(config).log)


def calibration_scores(configs: Sequence[RaceConfig], workers=None, progress: bool = True) -> List[tuple]:
    """(seed, policy, scores) of every calibration race, in seed order."""
    from .parallel import run_tasks

    return sorted(run_tasks(_race, configs, workers, "OOD calibration races", progress), key=lambda item: item[0])


def checked_shares(directories: Sequence[str], threshold: float) -> Dict[str, dict]:
    """Per directory and policy: races, predictions and the share of them above `threshold`."""
    shares = {}
    for directory in directories:
        logs = sorted(Path(directory).glob("*/log.npz"))
        if not logs:
            raise InputError("%s holds no finished race (<policy>_<i>/log.npz)" % directory)
        counts = defaultdict(lambda: [0, 0, 0])
        for path in logs:
            policy = path.parent.name.rsplit("_", 1)[0]
            with np.load(path) as data:
                scores = race_scores({key: data[key] for key in ("pred_fallback", "pred_ood_score")})
            counts[policy][0] += 1
            counts[policy][1] += int(scores.size)
            counts[policy][2] += int(np.sum(scores > threshold))
        shares[str(directory)] = {policy: {"races": r, "predictions": n, "above": above,
                                           "share": above / n if n else None}
                                  for policy, (r, n, above) in sorted(counts.items())}
    return shares


def calibration_configs(args, options: dict = None) -> List[RaceConfig]:
    """The calibration races of the flags of `add_race_arguments`: `--races` per policy, seeds from
    `--seed`, the model recalibrated online (and the predictor `options` changed)."""
    policies = [policy.strip() for policy in args.policies.split(",") if policy.strip()]
    for policy in policies:
        load_policy(policy)
    if not policies or args.races < 1 or args.laps < 1:
        raise InputError("--policies must name a policy, and --races and --laps must be positive")
    predictor_options = {"model_dir": str(Path(args.model_dir).resolve()), "calibration": "online", **(options or {})}
    base = RaceConfig.from_yaml(None, policy=policies[0], predictor=args.predictor, laps=args.laps,
                                profile=args.profile, predictor_options=predictor_options)
    return [replace(base, policy=policy, seed=args.seed + j * args.races + i)
            for j, policy in enumerate(policies) for i in range(args.races)]


def run(args) -> int:
    from ..prediction.calibration import ConformalOOD, OfflineCalibration
    from ..prediction.storage import CALIBRATION_KEY, read_metadata, update_metadata
    from .parallel import limit_threads

    limit_threads()
    metadata = read_metadata(args.model_dir)
    if CALIBRATION_KEY not in metadata:
        raise InputError("%s has no offline calibration (its OOD score needs one): kmdkl-racing calibrate first"
                         % args.model_dir)
    configs = calibration_configs(args)
    policies = list(dict.fromkeys(config.policy for config in configs))
    base = configs[0]
    races = calibration_scores(configs, args.workers)
    scores = np.concatenate([s for _, _, s in races]) if races else np.zeros(0)
    seeds = "%d-%d" % (configs[0].seed, configs[-1].seed)
    try:
        alarm = ConformalOOD.fit(scores, args.alpha, len(races), "%d races of %s, %s profile, seeds %s, %d laps"
                                 % (len(races), "/".join(policies), base.profile, seeds, args.laps))
    except ValueError as error:
        raise InputError(str(error)) from None
    per_race = [float(np.mean(s > alarm.threshold)) if s.size else float("nan") for _, _, s in races]
    print("%s: conformal OOD threshold %.4f (alpha %.3f) from %d scores of %d races (%s)"
          % (args.model_dir, alarm.threshold, alarm.alpha, alarm.scores, alarm.races, alarm.source))
    print("calibration races above it: %.3f of all predictions; per race median %.3f, max %.3f"
          % (float(np.mean(scores > alarm.threshold)), float(np.nanmedian(per_race)), float(np.nanmax(per_race))))
    if not args.no_write:
        calibration = dict(metadata[CALIBRATION_KEY], ood_conformal=alarm.to_dict())
        OfflineCalibration.from_dict(calibration)  # still a valid section
        update_metadata(args.model_dir, CALIBRATION_KEY, calibration)
        print("written to %s/model.json (calibration.ood_conformal); a predictor with ood_alarm: conformal uses it"
              % args.model_dir)
    for directory, shares in checked_shares(args.check, alarm.threshold).items():
        for policy, row in shares.items():
            print("%s %s: %d races, %d predictions, %s above the threshold"
                  % (directory, policy, row["races"], row["predictions"],
                     "n/a" if row["share"] is None else "%.3f" % row["share"]))
    return 0
