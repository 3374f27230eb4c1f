"""The epoch loop that every family's trainer shares (`fit`), with its early stopping, and the
one-step metrics in physical units (`physical_metrics`).

A family (`gp_family.py`, `dnn_family.py`) builds its network, losses, optimiser and validation
NLL and hands them to `fit`: shuffled mini-batches, the validation NLL after each epoch, stopping
after `patience` epochs without improvement, at `max_epochs` or at `max_minutes`, and the best
epoch's state (a deep copy) loaded at the end; it returns a `Fit`. `training.py` scores and
saves it. `score_start` (a fine-tune, `finetune.py`): the state it starts from is scored first
as epoch 0, so the state kept is never worse on the validation split than the parent.
"""
import copy
import math
import time
from typing import Callable, NamedTuple

import numpy as np
import torch
from tqdm import tqdm

from .. import metrics
from .features import TARGET_NAMES
from .normalization import Normalization
from .settings import TrainingSettings


class Fit(NamedTuple):
    """What a family's trainer returns: the best network (eval mode) and how training went."""

    network: torch.nn.Module
    normalization: Normalization
    summary: dict       # `_EarlyStopping.restore`'s epochs, best epoch, validation NLL history
    one_step: dict      # `physical_metrics` of the one-step prediction on the test split


class _EarlyStopping:
    """Keeps a deep copy of the best state; says when `patience` epochs brought no improvement."""

    def __init__(self, patience: int, deadline: float):
        self.patience = int(patience)
        self.deadline = deadline
        self.best = math.inf
        self.best_epoch = -1
        self.best_state = None
        self.epochs = 0
        self.stopped_by = "max_epochs"
        self.history = []
        self.start_validation = None

    def start(self, module: torch.nn.Module, validation: float) -> None:
        """Record the state training starts from (a fine-tune's parent) as epoch 0: it is kept
        unless an epoch does better."""
        if math.isfinite(validation):
            self.best, self.best_epoch = validation, 0
            self.best_state = copy.deepcopy(module.state_dict())
        self.start_validation = validation

    def update(self, module: torch.nn.Module, train_loss: float, validation: float) -> bool:
        """Record an epoch; True when training should stop."""
        self.history.append([round(train_loss, 5), round(validation, 5)])
        self.epochs += 1
        if validation < self.best - 1e-4:
            self.best, self.best_epoch = validation, self.epochs
            self.best_state = copy.deepcopy(module.state_dict())
        if self.epochs - self.best_epoch >= self.patience:
            self.stopped_by = "patience"
            return True
        if time.monotonic() > self.deadline:
            self.stopped_by = "max_minutes"
            return True
        return False

    def restore(self, module: torch.nn.Module) -> dict:
        if self.best_state is None:
            raise RuntimeError("training diverged: no epoch gave a finite validation NLL")
        module.load_state_dict(self.best_state)
        summary = {"epochs_run": self.epochs, "best_epoch": self.best_epoch, "best_validation_nll": round(self.best, 5),
                   "stopped_by": self.stopped_by, "history": self.history}
        if self.start_validation is not None:
            summary["start_validation_nll"] = round(float(self.start_validation), 5)
        return summary


def _batches(indices: np.ndarray, size: int, rng) -> list:
    order = rng.permutation(indices)
    return [batch for batch in np.array_split(order, max(1, int(math.ceil(len(order) / size)))) if len(batch) >= 2]


def fit(model: torch.nn.Module, optimizer, train: np.ndarray, settings: TrainingSettings, rng,
        batch_loss: Callable[[np.ndarray], torch.Tensor], validation_nll: Callable[[], float],
        desc: str, progress: bool, score_start: bool = False) -> dict:
    """The epoch loop every trainer shares: shuffled mini-batches, validation NLL after each epoch,
    early stopping; leaves the best state loaded and the model in eval mode; returns the summary.
    `score_start` (a fine-tune): the validation NLL of the state it starts from is epoch 0."""
    stopping = _EarlyStopping(settings.patience, time.monotonic() + 60.0 * settings.max_minutes)
    if score_start:
        stopping.start(model, validation_nll())
    epochs = tqdm(range(settings.max_epochs), desc=desc, unit="epoch", disable=not progress)
    for _ in epochs:
        model.train()
        total, batches = 0.0, _batches(train, settings.batch_size, rng)
        for batch in batches:
            optimizer.zero_grad()
            loss = batch_loss(batch)
            loss.backward()
            optimizer.step()
            total += loss.item()
        validation = validation_nll()
        epochs.set_postfix(loss="%.3f" % (total / len(batches)), val_nll="%.4f" % validation)
        if stopping.update(model, total / len(batches), validation):
            break
    epochs.close()
    summary = stopping.restore(model)
    model.eval()
    return summary


def independent_nll(mean: np.ndarray, variance: np.ndarray, target: np.ndarray) -> np.ndarray:
    """NLL of each output under its own 1-D Gaussian (..., outputs), with no variance floor:
    the one-step deltas' variances are far below the evaluation's."""
    return metrics.gaussian_nll(mean[..., None], variance[..., None, None], target[..., None], floor=0.0)


def physical_metrics(mean, variance, target, y_mean, y_std) -> dict:
    """Per-output MSE and NLL in physical units from a normalised Gaussian prediction."""
    physical_mean = mean * y_std + y_mean
    physical_variance = variance * y_std ** 2
    mse = ((physical_mean - target) ** 2).mean(axis=0)
    nll = independent_nll(physical_mean, physical_variance, target).mean(axis=0)
    return {"windows": int(len(target)),
            "mse": {name: float(value) for name, value in zip(TARGET_NAMES, mse)},
            "nll": {name: float(value) for name, value in zip(TARGET_NAMES, nll)}}
