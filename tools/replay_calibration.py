#!/usr/bin/env python3
"""Recalibration variants replayed on the logged races of a run: what their coverage would have been.

    python tools/replay_calibration.py out/experiment                      # the shipped settings
    python tools/replay_calibration.py out/experiment --step-size 0.15 --by-band --local-window 0.5

A race's log keeps each prediction's calibrated covariances and their scales, so the
predictor's raw covariances are known, and the OV positions the recalibrator was given
(`ov_recv_*`). This replays a fresh `OnlineRecalibrator` with other settings over the same
stream in the race's order (per control tick: the new OV observation, then the prediction) and
scores the step-12 1- and 2-sigma coverage as `evaluate` does (`apps.scoring`, true OV
positions, the band of the experiment config), for the Table I races and the unseen-policy
races of one predictor. With the settings of the run it reproduces the logged coverage; a
variant is screened in seconds instead of a protocol run. What a replay cannot show: in closed
loop other ellipses change where the EV drives, and so the races themselves.

`--by-band` is group-conditional (Mondrian) recalibration: one recalibrator for the predictions
made while the EV was close behind (the band's proximity, from the EV's own estimate and the
OV state it was given) and one for the others, every observation going to both.
"""
import argparse
import dataclasses
import logging
import sys
from pathlib import Path

import numpy as np

from kmdkl_racing.apps import scoring
from kmdkl_racing.apps.experiment import ExperimentConfig
from kmdkl_racing.errors import InputError
from kmdkl_racing.session.result import RaceResult
from kmdkl_racing.paths import default_track_path
from kmdkl_racing.prediction.calibration import OnlineRecalibrator
from kmdkl_racing.prediction.loading import offline_calibration
from kmdkl_racing.prediction.predictor_config import calibration_settings, predictor_options
from kmdkl_racing.prediction.storage import read_metadata
from kmdkl_racing.track import Track
from kmdkl_racing.trajectory import TrajectoryDistribution


class ByBand:
    """One recalibrator for the predictions made in the band and one for the others."""

    def __init__(self, make):
        self.groups = {True: make(), False: make()}

    def observe(self, stamp, xy):
        for recalibrator in self.groups.values():
            recalibrator.observe(stamp, xy)

    def calibrate(self, distribution, in_band: bool):
        return self.groups[in_band].calibrate(distribution)


def replayed(track: Track, log: dict, make, proximity, by_band: bool, dt: float = 0.1) -> dict:
    """The log with its predictions' covariances and scales as a fresh recalibrator gives them
    (`dt`: the predictor's step)."""
    recalibrator = ByBand(make) if by_band else make()
    scale = log["pred_covariance_scale"][:, :, None, None]
    raw_xy, raw_frenet = log["pred_xy_cov"] / scale, log["pred_frenet_cov"] / scale
    xy_cov, one_sigma, scales = (np.array(log[key], dtype=float) for key in
                                 ("pred_xy_cov", "pred_one_sigma_scale", "pred_covariance_scale"))
    made_at = {}
    for index, row in enumerate(scoring.prediction_rows(log)):
        made_at.setdefault(int(row), []).append(index)
    observed = None
    for row in range(len(log["t"])):
        stamp = log["ov_recv_stamp"][row]
        if np.isfinite(stamp) and (observed is None or stamp > observed):
            recalibrator.observe(stamp, log["ov_recv_state"][row, :2])
            observed = stamp
        for index in made_at.get(row, ()):
            if log["pred_fallback"][index]:
                continue  # CAV's stand-ins are neither recalibrated nor scored by the recalibrator
            distribution = TrajectoryDistribution(
                "replay", float(log["pred_t"][index]), dt, log["pred_frenet_mean"][index], raw_frenet[index],
                log["pred_xy_mean"][index], log["pred_psi"][index], raw_xy[index])
            if by_band:
                gap = track.gap(log["ov_recv_frenet"][row, 0], log["ev_est_frenet"][row, 0])
                calibrated = recalibrator.calibrate(distribution, bool(scoring.band_mask(gap, proximity)))
            else:
                calibrated = recalibrator.calibrate(distribution)
            xy_cov[index], scales[index] = calibrated.xy_cov, calibrated.covariance_scale
            one_sigma[index] = calibrated.one_sigma_scale
    return dict(log, pred_xy_cov=xy_cov, pred_one_sigma_scale=one_sigma, pred_covariance_scale=scales)


def coverage(track: Track, races, scoring_config, dt: float, blocking_policy=None, transform=None) -> dict:
    """Step-12 1- and 2-sigma coverage in the band and over every scored prediction, pooled."""
    counts = dict.fromkeys(("band", "band_1", "band_2", "all", "all_1", "all_2"), 0)
    for log, result in races:
        log = transform(log) if transform else log
        blocking = scoring.blocking_of(result, blocking_policy) if blocking_policy else None
        analysis = scoring.analyse_race(track, log, dt, scoring_config.start_s, scoring_config.proximity, blocking)
        band = analysis["in_band"]
        for prefix, mask in (("band", band), ("all", np.ones(len(band), bool))):
            counts[prefix] += int(mask.sum())
            for level in (1, 2):
                counts["%s_%d" % (prefix, level)] += int(analysis["inside_%d" % level][mask, -1].sum())
    return counts


def line(label: str, counts: dict) -> str:
    rate = lambda prefix, level: counts["%s_%d" % (prefix, level)] / max(counts[prefix], 1)
    return "| %s | %.2f / %.2f (%d) | %.2f / %.2f (%d) |" % (
        label, rate("band", 1), rate("band", 2), counts["band"], rate("all", 1), rate("all", 2), counts["all"])


def races_of(run: Path, study: str, label: str):
    paths = sorted((run / "races" / study / label).glob("*/log.npz"))
    return [(dict(np.load(path)), RaceResult.load(path.parent / "result.json")) for path in paths]


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("run", type=Path, help="a run directory of `kmdkl-racing evaluate --out` (its races/)")
    parser.add_argument("--predictor", default="kmdkl", help="the predictor whose races are replayed (the "
                        "entry labelled with its name; settings from config/predictor.yaml)")
    parser.add_argument("--config", default=None, help="the run's experiment config (default: config/experiment.yaml)")
    parser.add_argument("--step-size", type=float, help="gamma (default: config/predictor.yaml's)")
    parser.add_argument("--local-window", type=float, help="s of local inflation, 0 off (default: the config's)")
    parser.add_argument("--by-band", action="store_true", help="one recalibrator in the band, one outside")
    args = parser.parse_args(argv)
    logging.disable(logging.WARNING)  # a replay restarts on every race's clock: say nothing of it
    try:
        config = ExperimentConfig.from_yaml(args.config)
        options = predictor_options(args.predictor)
        settings = calibration_settings(options, args.predictor)
        changes = {key: value for key, value in (("step_size", args.step_size), ("local_window", args.local_window))
                   if value is not None}
        settings = dataclasses.replace(settings, **changes)
        settings.check("replayed settings")
        if not hasattr(options, "model_dir"):
            raise InputError("%s is not a learned predictor: only a model's offline calibration starts a replay"
                             % args.predictor)
        offline = offline_calibration(options.model_dir, read_metadata(options.model_dir), options.horizon)
    except (InputError, OSError, ValueError) as error:
        print("replay_calibration: %s" % error, file=sys.stderr)
        return 2
    track = Track.from_yaml(default_track_path())
    studies = (("Table I", races_of(args.run, "table", args.predictor), None),
               ("unseen %s" % config.unseen.policy, races_of(args.run, "unseen", args.predictor), config.unseen.policy))
    if not any(races for _, races, _ in studies):
        print("replay_calibration: no races of %r under %s/races" % (args.predictor, args.run), file=sys.stderr)
        return 2
    make = lambda: OnlineRecalibrator(settings, options.horizon, offline)
    variant = "gamma %g, local window %g s%s" % (settings.step_size, settings.local_window,
                                                  ", by band" if args.by_band else "")
    print("| %s races of %s | band: 1σ / 2σ (predictions) | all: 1σ / 2σ (predictions) |"
          % (args.predictor, args.run))
    print("|---|---|---|")
    for name, races, policy in studies:
        if not races:
            continue
        logged = coverage(track, races, config.scoring, options.dt, policy)
        print(line("%s, %d races, as logged" % (name, len(races)), logged))
        print(line("%s, replayed: %s" % (name, variant), coverage(
            track, races, config.scoring, options.dt, policy,
            lambda log: replayed(track, log, make, config.scoring.proximity, args.by_band, options.dt))))
    return 0


if __name__ == "__main__":
    sys.exit(main())
