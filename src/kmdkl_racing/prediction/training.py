"""Fit a learned predictor kind (KM-DKL, DKL, GPR or DNN) to generated datasets (`train_model`;
the command line is `apps.train`).

CPU only and seeded. The windows of all datasets are pooled (no policy labels) and split
at random into train / validation / test (whole races by default, `training.common.split_by`);
the normalisation is fitted on the training split. What differs per kind (the network, its
losses and optimiser, the validation NLL) is its family's (`families.py`: `gp_family`,
`dnn_family`), which trains it on the epoch loop they share (`fitting.fit`: early stopping,
the best epoch's state kept); this module scores what it returns and saves it
(`storage.py`), with the test metrics: one-step MSE and NLL per output in physical units,
and the last-step errors of full N-step predictions on test windows (the EV's recorded
future standing in for its plan), both scored by `kmdkl_racing.metrics`. Then the offline
calibration of the model's covariances on `calibration_windows` validation windows
(`offline_calibration_of`, `calibration.fit_offline`): the per-step covariance scales that the
online recalibrator starts from and the validation scores its OOD score is judged against.
Last the model card (`cards.py`: the data's sources, the package, the validation metrics, a
probe window) goes into model.json beside them (`save_trained`).

A fine-tune (`finetune.py`) runs the same epoch loop from an existing model: its family's
`train` is given the parent (`start`), and `fitting.fit` scores the parent first (epoch 0), so
the saved state is never worse on the validation split than the one it started from.
"""
import time
from dataclasses import asdict, replace
from pathlib import Path
from typing import Optional, Sequence

import numpy as np
import torch

from .. import metrics
from ..data.dataset import dataset_hash
from ..track import Track
from .base import InteractionHistory, Predictor
from .calibration import OfflineCalibration, fit_offline, raw_scores
from .cards import PROBE_KEY, dataset_sources, package_info, probe_window
from .families import family_of
from .features import FeatureSpec
from .fitting import Fit
from .kinds import PredictorKind, TrainedModel, learned_kind
from .predictor_config import PredictorConfig, load_predictor_config, predictor_options, training_settings
from .settings import TrainingSettings
from .storage import CALIBRATION_KEY, read_metadata, save_model
from .training_data import TrainingData, load_training_data, split_indices

# m^2 added to the step-N covariance of (s, e_lat) before its NLL: the floor these metrics have
# always used (the saved models' JSON holds them), well below the evaluation's
# metrics.COVARIANCE_FLOOR, which would lift the NLL of the narrow ellipses of good models
HORIZON_COVARIANCE_FLOOR = 1e-9


def train_model(kind: str, data_dirs: Sequence, out_dir, track: Track, config: Optional[PredictorConfig] = None,
                overrides: Optional[dict] = None, progress: bool = True) -> dict:
    """Train `kind` on the pooled datasets, save it to `out_dir` and return its metadata.

    `overrides` replace training settings of `config` (default: config/predictor.yaml)."""
    predictor_kind = learned_kind(kind)
    config = config if config is not None else load_predictor_config()
    settings = training_settings(kind, config, overrides)
    threads = torch.get_num_threads()
    torch.set_num_threads(settings.threads)
    try:
        return _train_and_save(predictor_kind, data_dirs, out_dir, track, config, settings, progress)
    finally:
        torch.set_num_threads(threads)


def _train_and_save(kind: PredictorKind, data_dirs: Sequence, out_dir, track: Track, config: PredictorConfig,
                    settings: TrainingSettings, progress: bool) -> dict:
    family = family_of(kind)
    options = predictor_options(kind.name, config)
    torch.manual_seed(settings.seed)
    rng = np.random.default_rng(settings.seed)
    spec = FeatureSpec(history=settings.architecture.history, dt=options.dt)
    data = load_training_data(data_dirs, track, spec, family.data_horizon(settings, options.horizon))
    split = split_indices(data.race_ids, settings.split, settings.seed, settings.split_by)
    started = time.monotonic()
    fit = family.train(kind, data, split, settings, track, options.horizon, rng, progress)
    summary = dict(fit.summary, seconds=round(time.monotonic() - started, 1))
    data_card = {"datasets": [Path(d).name for d in data_dirs], "hash": dataset_hash(data_dirs), "track": track.name,
                 "windows": {"total": len(data), "train": len(split[0]), "validation": len(split[1]),
                             "test": len(split[2])},
                 "races": int(len(np.unique(data.race_ids))),
                 "sources": dataset_sources(data_dirs, data.race_ids)}
    return save_trained(kind, fit, spec, data, split, settings, options, track, rng, out_dir,
                        dict(summary, settings=asdict(settings)), data_card, parent=None)


def save_trained(kind: PredictorKind, fit: Fit, spec: FeatureSpec, data: TrainingData, split, settings: TrainingSettings,
                 options, track: Track, rng, out_dir, training: dict, data_card: dict, parent: Optional[dict]) -> dict:
    """Score a fitted network (test metrics, validation metrics, the offline calibration on
    validation windows, the probe window), write its model directory with the model card
    (`cards.py`) and return the metadata."""
    family = family_of(kind)
    model = TrainedModel(fit.network, fit.normalization, spec)
    seeded = replace(options, seed=settings.seed)
    evaluation = _evaluation_indices(data, split[2], settings.evaluation_windows, rng)
    test_metrics = {"one_step": fit.one_step}
    test_metrics.update(family.rollout_metrics(kind, track, model, seeded,
                                               lambda predictor: horizon_metrics(predictor, data, evaluation, track)))
    validation = _evaluation_indices(data, split[1], settings.calibration_windows, rng)
    calibration = offline_calibration_of(family.predictor(kind, track, model, seeded), data, validation, track)
    # drawn after the calibration's windows, so that `kmdkl-racing calibrate` still redraws those
    checked = _evaluation_indices(data, split[1], settings.evaluation_windows, rng)
    validation_metrics = {"one_step_nll": fit.summary.get("best_validation_nll"),
                          "horizon": horizon_metrics(family.predictor(kind, track, model, seeded), data, checked,
                                                     track)}
    metadata = {
        "kind": kind.name,
        "architecture": asdict(fit.network.architecture),
        "normalization": fit.normalization.to_dict(),
        "feature_spec": spec.to_dict(),
        "training": training,
        "data": data_card,
        "parent": parent,
        "package": package_info(),
        "test_metrics": test_metrics,
        "validation_metrics": validation_metrics,
        CALIBRATION_KEY: calibration.to_dict(),
        PROBE_KEY: _probe(family.predictor(kind, track, model, seeded), data, checked if len(checked) else validation),
    }
    return read_metadata(save_model(out_dir, fit.network.state_dict(), metadata))


def _probe(predictor: Predictor, data: TrainingData, candidates: np.ndarray) -> Optional[dict]:
    """The probe of the model card: the first candidate window and the model's step-N mean on it."""
    if len(candidates) == 0:
        return None
    index = int(candidates[0])
    history = InteractionHistory(0.0, data.ev_history[index], data.ov_history[index], data.ov_state[index],
                                 ev_plan=data.ev_future[index, :predictor.horizon])
    predictor.reset()
    return probe_window(history, predictor.dt, predictor.predict(history).xy_mean[-1])


def _evaluation_indices(data: TrainingData, test: np.ndarray, count: int, rng) -> np.ndarray:
    candidates = test[data.has_future[test]]
    if len(candidates) > count:
        candidates = np.sort(rng.choice(candidates, count, replace=False))
    return candidates


def offline_calibration_of(predictor: Predictor, data: TrainingData, indices: np.ndarray, track: Track,
                           source: str = "validation") -> OfflineCalibration:
    """The offline calibration (`calibration.fit_offline`) of a predictor's own covariances on
    the given windows: each window predicted over the full horizon (the EV's recorded future
    as its plan, as in `horizon_metrics`), scored against the OV's recorded (x, y) per step."""
    if len(indices) == 0:
        raise ValueError("no %s windows with a full horizon to calibrate on" % source)
    horizon = predictor.horizon
    scores = np.full((len(indices), horizon), np.nan)
    for row, index in enumerate(indices):
        history = InteractionHistory(0.0, data.ev_history[index], data.ov_history[index], data.ov_state[index],
                                     ev_plan=data.ev_future[index, :horizon])
        distribution = predictor.predict(history)
        future = data.ov_future[index, :horizon]
        x, y, _ = track.to_cartesian(future[:, 0], future[:, 1], future[:, 2])
        scores[row] = raw_scores(distribution.xy_mean, distribution.xy_cov, np.column_stack([x, y]))
    return fit_offline(scores, source)


def horizon_metrics(predictor: Predictor, data: TrainingData, indices: np.ndarray, track: Track) -> dict:
    """Errors of the predicted OV position at the last step against the recorded one.

    longitudinal / lateral MSE (m^2) in the Frenet s / e_lat directions, and the NLL of the
    true (s, e_lat) under the predicted 2-D Gaussian; the EV's recorded future is its plan.
    """
    step = predictor.horizon - 1
    result = {"step": step + 1, "windows": int(len(indices))}
    if len(indices) == 0:
        return dict(result, longitudinal_mse=float("nan"), lateral_mse=float("nan"), nll=float("nan"))
    means, covariances = [], []
    for index in indices:
        history = InteractionHistory(0.0, data.ev_history[index], data.ov_history[index], data.ov_state[index],
                                     ev_plan=data.ev_future[index, :predictor.horizon])
        distribution = predictor.predict(history)
        means.append(distribution.frenet_mean[step, :2])
        covariances.append(distribution.frenet_cov[step, :2, :2])
    truth = data.ov_future[indices, step, :2]
    longitudinal, lateral = metrics.last_step_errors(track, means, truth)
    nll = metrics.gaussian_nll(means, covariances, truth, floor=HORIZON_COVARIANCE_FLOOR)
    return dict(result, longitudinal_mse=float(np.mean(longitudinal ** 2)), lateral_mse=float(np.mean(lateral ** 2)),
                nll=float(np.mean(nll)))
