"""Fine-tuning an existing model on new data (`finetune_model`; the command line is
`apps.finetune`): the car's own recordings between heats, starting from the shipped model.

Every learned kind (KM-DKL, DKL, GPR, DNN) is warm-started the same way: its family's `train`
is given the parent model (`kinds.ModelFamily.train(start=...)`), so the network goes on from
the parent's weights (GP: encoder, inducing points, variational distribution, likelihood and
metric kernels; DNN: every layer) with fresh Adam moments and the learning rates of
config/predictor.yaml times `learning_rate_scale`.

**Normalisation: kept.** The parent's input and target normalisation stays as it is: the
weights were fitted in its units, and a refit on a few laps would move every input under them
(a new track's curvature range, an opponent that drives slower) before a single step of
training; kept, the new data is what the model sees through the same lens.

**The held-out split** is of the new data only: its races are cut into stretches of about
`segment_s` seconds (default 10 s; whole races when shorter), and these go at random (seeded) to
train, validation and test in the fractions `split` (default 0.8 / 0.1 / 0.1: a few laps are
mostly to learn from; each part gets at least one stretch), so even one long recording leaves
some aside (adjacent stretches share up to one window's history at their boundary). The
validation NLL after each epoch stops training (patience, epochs); the parent itself is scored
first as epoch 0, so the model saved is never worse on the validation split than its parent.
The test split gives the test metrics, the validation split the validation metrics and the
offline calibration, refitted (`training.save_trained`).

**Rehearsal** (optional): earlier datasets (e.g. a part of the parent's training data,
`rehearsal_dirs`) are cut into stretches like the new data; stretches drawn at random, about as
many windows as the new validation split, join the validation split (so early stopping also
watches the opponents the model knew), and of the rest at most `rehearsal_ratio` times as many
windows as the new training split join the training split. The test split stays the new data's:
`kmdkl-racing gate` checks the old opponents on held-out logs.

**The time cap** (`time_cap_minutes`, default 4 min: fits between heats on a 2-core machine) is
for the whole fine-tune, from loading to the saved model: the epoch loop gets what remains after
loading, less the measured cost of the scoring that follows (`_scoring_seconds`, at most half of
what remains: on a busy machine the scoring may then run past the cap, and the card says how long
it all took, `total_seconds`).
"""
import time
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Optional, Sequence, Tuple

import numpy as np
import torch

from ..config_files import dataclass_from_dict
from ..data.dataset import dataset_hash, read_metadata as read_dataset_metadata
from ..errors import InputError
from ..track import Track
from .base import InteractionHistory
from .cards import dataset_sources, model_id
from .families import family_of
from .kinds import TrainedModel, learned_kind
from .predictor_config import PredictorConfig, load_predictor_config, predictor_options, training_settings
from .settings import GPTrainingSettings, LearningRates
from .storage import read_metadata, update_metadata
from .training import save_trained
from .training_data import TrainingData, concatenate, load_training_data, split_indices

#: s of racing that the split keeps together at most
DEFAULT_SEGMENT_S = 10.0
#: train, validation, test fractions of the new data's stretches (few laps: most of them to train on)
DEFAULT_SPLIT = (0.8, 0.1, 0.1)
#: the fine-tune's learning rates are config/predictor.yaml's times this
DEFAULT_LEARNING_RATE_SCALE = 0.3
#: minutes for the whole fine-tune
DEFAULT_TIME_CAP_MINUTES = 4.0
#: the parameter groups of a GP model (`settings.LearningRates`) a fine-tune may leave as they are
FREEZABLE = ("encoder", "gp", "variational", "likelihood", "metric")
#: the epoch loop gets at least this long, whatever the estimate of the scoring says
MIN_LOOP_MINUTES = 0.1


@dataclass(frozen=True)
class FinetuneSettings:
    """What `finetune_model` does beyond config/predictor.yaml's training settings."""

    time_cap_minutes: float = DEFAULT_TIME_CAP_MINUTES
    learning_rate_scale: float = DEFAULT_LEARNING_RATE_SCALE
    segment_s: float = DEFAULT_SEGMENT_S
    rehearsal_ratio: float = 1.0
    split: Tuple[float, float, float] = DEFAULT_SPLIT
    freeze: Tuple[str, ...] = ()    # GP parameter groups (`FREEZABLE`) left as the parent had them
    new_share: float = 0.25         # with rehearsal: the new windows' share of an epoch, at least

    def check(self) -> None:
        """InputError (naming the command line's option) for a value no fine-tune can run with."""
        for name, option in (("time_cap_minutes", "--time-cap"), ("learning_rate_scale", "--learning-rate-scale"),
                             ("segment_s", "--segment-s")):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and np.isfinite(value) and value > 0):
                raise InputError("%s must be a positive number, got %r" % (option, value))
        if not (np.isfinite(self.rehearsal_ratio) and self.rehearsal_ratio >= 0):
            raise InputError("--rehearsal-ratio must be 0 or more, got %r" % self.rehearsal_ratio)
        if not 0.0 < self.new_share < 1.0:
            raise InputError("--new-share must be between 0 and 1, got %r" % self.new_share)
        unknown = sorted(set(self.freeze) - set(FREEZABLE))
        if unknown:
            raise InputError("--freeze: unknown parameter group(s) %s; choose from %s" % (unknown, ", ".join(FREEZABLE)))


def segment_units(data_dirs: Sequence, race_ids: np.ndarray, segment_s: float) -> np.ndarray:
    """Per window, the id of its stretch: each race (numbered in turn over the datasets, as
    `race_ids`) cut into round(duration / segment_s) (at least 1) stretches of equal window count."""
    dts = []
    for directory in data_dirs:
        metadata = read_dataset_metadata(directory)
        dts += [float(metadata["dt"])] * len(metadata.get("races", []))
    units = np.zeros(len(race_ids), dtype=int)
    next_unit = 0
    for race in np.unique(race_ids):
        members = np.flatnonzero(race_ids == race)  # in order: windows start at every sample
        duration = len(members) * dts[int(race)]
        pieces = max(1, int(round(duration / segment_s)))
        units[members] = next_unit + (np.arange(len(members)) * pieces) // len(members)
        next_unit += pieces
    return units


def new_repeats(new: int, old: int, share: float) -> int:
    """How often each of `new` training windows is repeated beside `old` rehearsal windows for the new
    ones to be about `share` of an epoch (at least once)."""
    return max(1, int(round(share * old / ((1.0 - share) * max(new, 1)))))


def _dataset_of_races(directories: Sequence) -> np.ndarray:
    """Per race (numbered in turn over the datasets), the index of its dataset."""
    counts = [len(read_dataset_metadata(directory).get("races", [])) for directory in directories]
    return np.repeat(np.arange(len(counts)), counts)


def _rehearsal_split(units: np.ndarray, datasets: np.ndarray, validation: int, rng):
    """(validation, training pool) window indices of the rehearsal data: of each dataset (`datasets`:
    per window), whole stretches drawn at random go to validation until they hold about `validation`
    windows (as many as the new data's), the rest to the pool."""
    held, pool = [], []
    for dataset in np.unique(datasets):
        count = 0
        for unit in rng.permutation(np.unique(units[datasets == dataset])):
            members = np.flatnonzero(units == unit)
            if count < validation:
                held.append(members)
                count += len(members)
            else:
                pool.append(members)
    join = lambda parts: np.sort(np.concatenate(parts)) if parts else np.zeros(0, dtype=int)
    return join(held), join(pool)


def _scaled(settings, scale: float, freeze: Sequence[str] = ()):
    """The training settings with every learning rate times `scale`, those of `freeze` 0 (Adam then
    leaves them as they are)."""
    if isinstance(settings, GPTrainingSettings):
        rates = settings.learning_rates
        return replace(settings, learning_rates=LearningRates(**{
            key: 0.0 if key in freeze else value * scale for key, value in asdict(rates).items()}))
    if freeze:
        raise InputError("--freeze applies to the GP models' parameter groups; a DNN is fine-tuned whole")
    return replace(settings, learning_rate=settings.learning_rate * scale)


def _scoring_seconds(family, kind, track, model: TrainedModel, options, data: TrainingData, split, settings) -> float:
    """The expected wall time of what follows the epoch loop (`training.save_trained`): the
    full-horizon predictions of the test metrics (twice for the GP family), the validation metrics
    and the calibration, at the measured time of one prediction."""
    windows = [index for index in split[1][:4]] or [0]
    predictor = family.predictor(kind, track, model, options)
    histories = [InteractionHistory(0.0, data.ev_history[index], data.ov_history[index], data.ov_state[index],
                                    ev_plan=data.ev_future[index, :predictor.horizon]) for index in windows]
    predictor.predict(histories[0])  # the first one builds what the others reuse
    started = time.perf_counter()
    for history in histories:
        predictor.predict(history)
    per_prediction = (time.perf_counter() - started) / len(histories)
    count = lambda indices, cap: min(int(np.sum(data.has_future[indices])), cap)
    rollouts = (2 if kind.variant is not None else 1) * count(split[2], settings.evaluation_windows)
    rollouts += count(split[1], settings.calibration_windows) + count(split[1], settings.evaluation_windows)
    return 1.5 * per_prediction * rollouts + 5.0


def finetune_model(parent_dir, data_dirs: Sequence, out_dir, track: Track, config: Optional[PredictorConfig] = None,
                   settings: FinetuneSettings = FinetuneSettings(), rehearsal_dirs: Sequence = (),
                   overrides: Optional[dict] = None, progress: bool = True) -> dict:
    """Fine-tune the model in `parent_dir` on the datasets `data_dirs` (see the module docstring),
    save it to `out_dir` and return its metadata. `overrides` replace training settings of
    `config` (seed, max_epochs, patience, threads, ...)."""
    started = time.monotonic()
    deadline = started + 60.0 * settings.time_cap_minutes
    settings.check()
    if Path(out_dir).resolve() == Path(parent_dir).resolve():
        raise InputError("--out %s is the parent model's directory: write the fine-tuned model elsewhere" % out_dir)
    parent = read_metadata(parent_dir)
    kind = learned_kind(parent["kind"])
    family = family_of(kind)
    config = config if config is not None else load_predictor_config()
    overrides = dict(overrides or {})
    if "max_minutes" in overrides:
        raise InputError("the fine-tune's time cap is --time-cap, not max_minutes")
    training = training_settings(kind.name, config, overrides)
    threads = torch.get_num_threads()
    torch.set_num_threads(training.threads)
    try:
        model, _ = family.load(kind, parent_dir)
        architecture = dataclass_from_dict(type(training.architecture), parent["architecture"],
                                           "%s: architecture" % parent_dir, required=True)
        training = _scaled(replace(training, architecture=architecture, split=tuple(settings.split)),
                           settings.learning_rate_scale, settings.freeze)
        options = predictor_options(kind.name, config)
        if abs(model.spec.dt - options.dt) > 1e-9:
            raise InputError("the model in %s steps %.3f s, config %s predicts every %.3f s"
                             % (parent_dir, model.spec.dt, config.path, options.dt))
        torch.manual_seed(training.seed)
        rng = np.random.default_rng(training.seed)
        horizon = family.data_horizon(training, options.horizon)
        new = load_training_data(data_dirs, track, model.spec, horizon)
        units = segment_units(data_dirs, new.race_ids, settings.segment_s)
        if len(np.unique(units)) < 3:
            raise InputError("the new data (%s) has %d stretch(es) of at most %.0f s; a fine-tune holds out "
                             "validation and test stretches and needs at least 3: record more laps or give a "
                             "shorter --segment-s" % (", ".join(str(d) for d in data_dirs),
                                                      len(np.unique(units)), settings.segment_s))
        split = split_indices(units, training.split, training.seed, "race")
        data, rehearsal_card = new, None
        if rehearsal_dirs:
            old = load_training_data(rehearsal_dirs, track, model.spec, horizon)
            held, pool = _rehearsal_split(segment_units(rehearsal_dirs, old.race_ids, settings.segment_s),
                                          _dataset_of_races(rehearsal_dirs)[old.race_ids], len(split[1]), rng)
            count = min(len(pool), int(round(settings.rehearsal_ratio * len(split[0]))))
            chosen = np.sort(rng.choice(pool, count, replace=False)) if count else np.zeros(0, int)
            # the new windows repeated so that they are at least `new_share` of what an epoch trains on
            repeats = new_repeats(len(split[0]), count, settings.new_share)
            data = concatenate(new, old)
            split = (np.concatenate([np.tile(split[0], repeats), len(new) + chosen]),
                     np.concatenate([split[1], len(new) + held]), split[2])
            rehearsal_card = {"windows": int(count), "validation_windows": int(len(held)), "new_repeats": repeats,
                              "datasets": [Path(d).name for d in rehearsal_dirs],
                              "hash": dataset_hash(rehearsal_dirs), "ratio": settings.rehearsal_ratio,
                              "sources": dataset_sources(rehearsal_dirs, old.race_ids)}
        seeded = replace(options, seed=training.seed)
        scoring = _scoring_seconds(family, kind, track, model, seeded, data, split, training)
        left = deadline - time.monotonic()
        loop_minutes = max(MIN_LOOP_MINUTES, (left - min(scoring, 0.5 * left)) / 60.0)
        training = replace(training, max_minutes=round(loop_minutes, 3))
        loop_started = time.monotonic()
        start_windows = int(parent.get("data", {}).get("windows", {}).get("train", 0) or 0)
        fit = family.train(kind, data, split, training, track, options.horizon, rng, progress, start=model,
                           start_windows=start_windows)
        summary = dict(fit.summary, seconds=round(time.monotonic() - loop_started, 1))
        data_card = {"datasets": [Path(d).name for d in data_dirs], "hash": dataset_hash(data_dirs),
                     "track": track.name,
                     "windows": {"total": len(new), "train": int(len(np.unique(split[0][split[0] < len(new)]))),
                                 "validation": int(np.sum(split[1] < len(new))), "test": len(split[2])},
                     "races": int(len(np.unique(new.race_ids))), "units": int(len(np.unique(units))),
                     "sources": dataset_sources(data_dirs, new.race_ids), "rehearsal": rehearsal_card}
        finetune = dict(asdict(settings), normalization="kept from the parent",
                        loop_minutes=round(loop_minutes, 3), scoring_estimate_s=round(scoring, 1))
        parent_card = {"id": model_id(parent), "directory": str(parent_dir), "kind": kind.name,
                       "weights_sha256": parent.get("weights_sha256"),
                       "data": {key: parent.get("data", {}).get(key) for key in ("datasets", "hash")}}
        metadata = save_trained(kind, fit, model.spec, data, split, training, options, track, rng, out_dir,
                                dict(summary, settings=asdict(training), finetune=finetune), data_card,
                                parent=parent_card)
        metadata["training"]["total_seconds"] = round(time.monotonic() - started, 1)
        update_metadata(out_dir, "training", metadata["training"])
        return metadata
    finally:
        torch.set_num_threads(threads)
