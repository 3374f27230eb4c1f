"""The open-loop table: every predictor entry replayed on the same recorded races (common logs).

The common logs are the races of one reference EV (`open_loop.reference`: its Table I races and
held-out races against every policy of `open_loop.policies`, see `experiment`). On each log every
entry predicts at the same rows (`open_loop.prediction_ticks` with the longest history any entry
needs, every 0.1 s, while the horizon lies inside the race), from what the EV saw then, and each
prediction is scored against what the OV then did (`open_loop.replay`). So every entry is scored
on identical windows; the scoring window (t >= start_s) and the band are applied when the numbers
are summarised.

A replay is a task like a race (`parallel.run_tasks`): the log travels with it, the scores come
back, and the client writes them to `OUT/open_loop/<study>__<label>__<race>.npz` (complete or
not at all), so a killed run resumes here too.
"""
import io
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Dict, List, Sequence, Tuple

import numpy as np

from ..paths import default_track_path
from ..track import Track
from .experiment import PredictorEntry, RaceJob
from .race_command import LOG_FILE

REPLAY_DIR = "open_loop"
SCORE_KEYS = ("lon_error", "lat_error", "nll", "inside_1", "inside_2")
_CACHE: Dict[tuple, object] = {}


@dataclass(frozen=True)
class ReplayJob:
    """Replay `entries` on the race of `source` (its log.npz as bytes)."""

    source: RaceJob
    entries: Tuple[PredictorEntry, ...]
    log_bytes: bytes


def replay_path(source: RaceJob, out) -> Path:
    name = "__".join((source.study, source.label, source.directory(out).name))
    return Path(out) / REPLAY_DIR / (name + ".npz")


def _cached(key: tuple, build):
    if key not in _CACHE:
        _CACHE[key] = build()
    return _CACHE[key]


def _predictor(entry: PredictorEntry, track: Track):
    from ..prediction.registry import create_predictor

    key = ("predictor", entry.name, json.dumps(entry.options, sort_keys=True, default=str))
    return _cached(key, lambda: create_predictor(entry.name, track, entry.options))


def replay_task(job: ReplayJob) -> Tuple[RaceJob, Dict[str, np.ndarray]]:
    """Replay every entry on the log where the task runs; returns the scores as named arrays:
    `t`, `gap` per window, `<label>__<score>` (windows, steps) per entry and score."""
    from .open_loop import prediction_ticks, replay
    from .parallel import limit_threads

    limit_threads()
    track = _cached(("track",), lambda: Track.from_yaml(default_track_path()))
    with np.load(io.BytesIO(job.log_bytes)) as data:
        log = {key: data[key] for key in data.files}
    predictors = [(entry, _predictor(entry, track)) for entry in job.entries]
    control_dt = float(np.median(np.diff(log["t"]))) if len(log["t"]) > 1 else 0.05
    dts = {round(p.dt, 9) for _, p in predictors}
    horizons = {p.horizon for _, p in predictors}
    if len(dts) != 1 or len(horizons) != 1:
        raise ValueError("open-loop replay needs one prediction step and horizon for every entry, got %s, %s"
                         % (sorted(dts), sorted(horizons)))
    dt, horizon = dts.pop(), horizons.pop()
    stride = max(int(round(dt / control_dt)), 1)
    history = max(p.history_length for _, p in predictors)
    rows = prediction_ticks(log, stride, history, horizon * dt)
    arrays = {"rows": rows}
    for entry, predictor in predictors:
        predictor.reset(job.source.seed)
        scores = replay(track, log, predictor, rows, stride, plan_dt=dt)
        arrays["t"], arrays["gap"] = scores.t, scores.gap
        for key in SCORE_KEYS:
            arrays["%s__%s" % (entry.label, key)] = getattr(scores, key)
    return job.source, arrays


def store_replay(source: RaceJob, arrays: Dict[str, np.ndarray], out) -> Path:
    path = replay_path(source, out)
    path.parent.mkdir(parents=True, exist_ok=True)
    partial = path.with_name(path.name + ".partial")
    with open(partial, "wb") as handle:
        np.savez_compressed(handle, **arrays)
    partial.replace(path)
    return path


def run_replays(config, sources: Sequence[RaceJob], out, progress: bool = True) -> List[RaceJob]:
    """Replay every open-loop entry (Table I's and the variants) on every common log not replayed yet (in parallel)."""
    from .parallel import run_tasks

    pending = [source for source in sources if not replay_path(source, out).is_file()]

    def jobs():
        for source in pending:
            yield ReplayJob(source, config.open_loop_entries, (source.directory(out) / LOG_FILE).read_bytes())

    for source, arrays in run_tasks(replay_task, jobs(), config.workers or None, "open-loop replays", progress,
                                    scheduler=config.scheduler):
        store_replay(source, arrays, out)
    return list(sources)


def load_replay(source: RaceJob, out) -> Dict[str, np.ndarray]:
    with np.load(replay_path(source, out)) as data:
        return {key: data[key] for key in data.files}
