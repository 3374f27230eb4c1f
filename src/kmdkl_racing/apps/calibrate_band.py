"""`kmdkl-racing calibrate-band`: the passing band's own covariance scales, fitted on closed-loop races.

    kmdkl-racing calibrate-band --model-dir config/models/kmdkl --predictor kmdkl
    kmdkl-racing calibrate-band --model-dir config/models/kmdkl --predictor kmdkl --check out/unseen_suite/races/suite/kmdkl

A model's offline calibration is fitted on its validation split, windows of the generated
datasets, where the EV seldom sits close behind the OV. In closed-loop races the predictions made
in the passing band (the OV 0 to 2 m ahead, where the EV decides to pass) miss far more often: in
the committed realistic races of the trained aggressive policy, 0.60 of the step-12 positions lay
inside the 2-sigma ellipse, 0.82 over the whole race. This command races the model (online
calibration, one group, its car's settings: the headless race) against the trained policies on
grids of their own (`--seed`, away from every evaluation, dataset and calibrate-ood seed), scores
each in-band prediction's steps under the predictor's own covariance against the OV's true
positions (`session.scores.band_raw_scores`), and writes their per-step, per-level scales
(`calibration.fit_offline`: the nominal-coverage quantile of the scores over k^2) into model.json's
`calibration.band`; model.pt is not touched. A predictor with `calibration_band: [0.0, 2.0]` then
starts the predictions it makes in that band from these scales and recalibrates them online apart
from the others (Mondrian: a group of their own). On races drawn like the calibration races the
band's ellipses hold their nominal share; against other opponents nothing is guaranteed, and
`--check RACE_DIR...` reads finished races' logs and prints the in-band step-N coverage their raw
covariances would have had with these scales (no online update: an estimate, not a race).
"""
from pathlib import Path
from typing import Dict, List, Sequence

import numpy as np

from ..errors import InputError
from ..session.config import RaceConfig
from ..session.scores import BAND, band_raw_scores
from .calibrate_ood import add_race_arguments, calibration_configs


def add_arguments(parser) -> None:
    add_race_arguments(parser, seed=610000, races=15)
    parser.add_argument("--check", nargs="+", default=[], metavar="RACE_DIR",
                        help="after fitting, the in-band step-N coverage these scales give the logged predictions of "
                             "these finished races (directories holding <policy>_<i>/log.npz)")


def _race(config: RaceConfig):
    from .parallel import worker_racer

    racer = worker_racer()
    log = racer.run(config).log
    return config.seed, band_raw_scores(racer.track(config), log, prediction_dt(config))


def prediction_dt(config: RaceConfig) -> float:
    """s, the step of the race's predictions (its predictor's options)."""
    from ..prediction.predictor_config import predictor_options

    return predictor_options(config.predictor, overrides=config.predictor_options).dt


def band_scores(configs: Sequence[RaceConfig], workers=None, progress: bool = True) -> List[tuple]:
    """(seed, raw in-band scores (P, N)) of every calibration race, in seed order."""
    from .parallel import run_tasks

    return sorted(run_tasks(_race, configs, workers, "band calibration races", progress), key=lambda item: item[0])


def checked_coverage(directories: Sequence[str], level_scales: Dict[int, np.ndarray], dt: float) -> Dict[str, dict]:
    """Per directory and policy: in-band predictions and their step-N coverage per level, from the
    logged raw covariances, as logged and with `level_scales` ({k: (N,)})."""
    from ..paths import default_track_path
    from ..track import Track

    track = Track.from_yaml(default_track_path())
    checked = {}
    for directory in directories:
        logs = sorted(Path(directory).glob("*/log.npz"))
        if not logs:
            raise InputError("%s holds no finished race (<policy>_<i>/log.npz)" % directory)
        per_policy: Dict[str, list] = {}
        for path in logs:
            with np.load(path) as data:
                log = {key: data[key] for key in data.files}
            per_policy.setdefault(path.parent.name.rsplit("_", 1)[0], []).append(band_raw_scores(track, log, dt)[:, -1])
        rows = {}
        for policy, scores in sorted(per_policy.items()):
            last = np.concatenate(scores)
            last = last[np.isfinite(last)]
            rows[policy] = {"predictions": int(last.size), **{
                "coverage_%dsigma" % k: float(np.mean(last <= k * k * level_scales[k][-1])) if last.size else None
                for k in (1, 2)}}
        checked[str(directory)] = rows
    return checked


def run(args) -> int:
    from ..prediction.calibration import OfflineCalibration, fit_offline
    from ..prediction.storage import CALIBRATION_KEY, read_metadata, update_metadata
    from .parallel import limit_threads

    limit_threads()
    metadata = read_metadata(args.model_dir)
    if CALIBRATION_KEY not in metadata:
        raise InputError("%s has no offline calibration (the band's scales sit beside it): kmdkl-racing calibrate "
                         "first" % args.model_dir)
    configs = calibration_configs(args, {"calibration_band": None})
    races = band_scores(configs, args.workers)
    scores = np.concatenate([s for _, s in races]) if races else np.zeros((0, 0))
    if scores.shape[0] < 20:
        raise InputError("the calibration races made %d in-band predictions; at least 20 are needed (more --races)"
                         % scores.shape[0])
    policies = "/".join(dict.fromkeys(config.policy for config in configs))
    source = ("%d in-band predictions of %d races of %s, %s profile, seeds %d-%d, %d laps"
              % (scores.shape[0], len(races), policies, configs[0].profile, configs[0].seed, configs[-1].seed,
                 args.laps))
    band = fit_offline(scores, source)
    print("%s: band %s m, %s" % (args.model_dir, list(BAND), source))
    print("step-N scales: 2-sigma %.2f (1-sigma %.2f); raw coverage there 2-sigma %.3f, 1-sigma %.3f"
          % (band.level_scales[2][-1], band.level_scales[1][-1], band.coverage_raw[2][-1], band.coverage_raw[1][-1]))
    if not args.no_write:
        calibration = dict(metadata[CALIBRATION_KEY], band=dict(band.to_dict(), gap=list(BAND)))
        OfflineCalibration.from_dict(calibration)  # still a valid section
        update_metadata(args.model_dir, CALIBRATION_KEY, calibration)
        print("written to %s/model.json (calibration.band); a predictor with calibration_band: %s uses it"
              % (args.model_dir, list(BAND)))
    for directory, rows in checked_coverage(args.check, band.level_scales, prediction_dt(configs[0])).items():
        for policy, row in rows.items():
            print("%s %s: %d in-band predictions, step-N coverage with the band scales 2-sigma %s, 1-sigma %s"
                  % (directory, policy, row["predictions"],
                     *("n/a" if row["coverage_%dsigma" % k] is None else "%.3f" % row["coverage_%dsigma" % k]
                       for k in (2, 1))))
    return 0
