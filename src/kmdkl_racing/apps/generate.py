"""`kmdkl-racing generate`: a training dataset from races with random starting grids.

Race i of a run with seed S uses grid seed S + i and the EV collects with predictor i of the
collecting mix, in turn (config/datasets.yaml `collecting_predictors`: the OV's own plan,
NMPC(GT), lets the EV follow close and overtake, CAV keeps its distance, so the data holds
close following, side by side and overtakes). The races run in the simulation profile of
config/datasets.yaml (`realistic`), in parallel, one worker process per available core,
each worker reusing its solvers between races. The dataset is written with
`data.dataset.write_dataset`, sampled at the control step (0.05 s at 20 Hz): every control
tick of every race is one sample. A realistic race's samples are what the EV's software saw,
as a car's recording would hold them: its own estimate and the OV's state as the exchange
last delivered it (the predictor's input), from the first tick at which both exist.
Defaults for each shipped policy (races, laps, seed) live in config/datasets.yaml; a policy
file (`--policy FILE.yaml`) takes them from the command line. The metadata and the summary
line count the windows in the interaction band (0 <= s_ov - s_ev <= 2 m now) and the races
with an overtake.
"""
import time
from dataclasses import dataclass, fields, replace
from typing import Any, Dict, List, Optional, Sequence, Tuple

import numpy as np

from ..config_files import dataclass_from_dict, load_yaml
from ..control.policies import load_policy, policy_name, shipped_policies
from ..data.dataset import RACE_ARRAYS, RaceRecord, read_metadata, write_dataset
from ..errors import InputError
from ..paths import config_path
from ..prediction.features import FEATURE_NAMES, FeatureSpec, training_windows
from ..prediction.registry import predictor_names
from .parallel import connect, run_tasks, worker_count, worker_racer
from ..session.config import RaceConfig
from .race import Racer
from .race_command import POLICY_HELP, config_from_args, writable_directory

SEEN_ARRAYS = {"ev_state": "ev_est_state", "ev_frenet": "ev_est_frenet",
               "ov_state": "ov_recv_state", "ov_frenet": "ov_recv_frenet"}
INTERACTION_BAND = (0.0, 2.0)  # m of s_ov - s_ev
GAP_COLUMN = FEATURE_NAMES.index("gap")


@dataclass(frozen=True)
class DatasetPreset:
    """A default training dataset of config/datasets.yaml: how many races, of how many laps,
    from which first grid seed (every key required)."""

    races: int
    laps: int
    seed: int


@dataclass(frozen=True)
class DatasetPresetsFile:
    """config/datasets.yaml: the simulation profile and the EV's collecting predictors of every
    generated dataset, and `datasets`, a mapping of shipped policy names to presets."""

    profile: str
    collecting_predictors: Tuple[str, ...]
    datasets: Dict[str, Any]


def collection_settings(path=None) -> DatasetPresetsFile:
    """config/datasets.yaml as read (every key required, the predictors known)."""
    path = path or config_path("datasets.yaml")
    data = dataclass_from_dict(DatasetPresetsFile, load_yaml(path, "dataset presets"), str(path), required=True)
    unknown = [name for name in data.collecting_predictors if name not in predictor_names()]
    if unknown or not data.collecting_predictors:
        raise InputError("%s: collecting_predictors must name predictors of %s, got %r"
                         % (path, ", ".join(predictor_names()), list(data.collecting_predictors)))
    return data


def dataset_presets(path=None) -> Dict[str, DatasetPreset]:
    """config/datasets.yaml `datasets`: shipped policy name -> its DatasetPreset."""
    path = path or config_path("datasets.yaml")
    data = collection_settings(path)
    unknown = sorted(set(data.datasets) - set(shipped_policies()))
    if unknown:
        raise InputError("%s: datasets: %s are not shipped policies (%s)"
                         % (path, unknown, ", ".join(shipped_policies())))
    return {name: dataclass_from_dict(DatasetPreset, preset, "%s: datasets: %s" % (path, name), required=True)
            for name, preset in data.datasets.items()}


def dataset_arrays(log: Dict[str, np.ndarray]) -> Dict[str, np.ndarray]:
    """The dataset's arrays of one race: the true states of an ideal race; what the EV saw of a
    realistic one (its estimate, the OV as received), from the first tick at which it saw both."""
    if "ev_est_state" not in log:
        return {name: log[name] for name in RACE_ARRAYS}
    arrays = {name: log[SEEN_ARRAYS.get(name, name)] for name in RACE_ARRAYS}
    seen = np.isfinite(arrays["ev_state"]).all(axis=1) & np.isfinite(arrays["ov_state"]).all(axis=1)
    first = int(np.argmax(seen)) if seen.any() else len(seen)
    return {name: values[first:] for name, values in arrays.items()}


def _race_record(config: RaceConfig) -> Tuple[int, RaceRecord]:
    """Run one race in a worker; only the dataset arrays and the summary travel back."""
    outcome = worker_racer().run(config)
    summary_keys = ("seed", "policy", "predictor", "end_reason", "laps_completed", "overtakes", "collisions_minor",
                    "collisions_major", "ev_left_track", "ov_left_track", "ev_fallback_rate", "ov_fallback_rate",
                    "duration_s", "wall_time_s")
    return config.seed, RaceRecord(dataset_arrays(outcome.log), {key: getattr(outcome.result, key) for key in summary_keys})


def race_configs(base: RaceConfig, races: int, seed: int, predictors: Sequence[str]) -> List[RaceConfig]:
    """Race i: grid seed `seed + i`, the EV collecting with predictors[i % len(predictors)]."""
    return [replace(base, predictor=predictors[i % len(predictors)], seed=seed + i) for i in range(races)]


def interaction_counts(records: Sequence[RaceRecord], track, spec: FeatureSpec, dt: float) -> Dict[str, int]:
    """Training windows in all, those in the interaction band, and races with an overtake."""
    stride = int(round(spec.dt / dt))
    windows = band = 0
    for record in records:
        z, y = training_windows(track, record.arrays["ev_frenet"], record.arrays["ov_frenet"], spec, stride)
        windows += len(y)
        gap = z[:, -1, GAP_COLUMN] if len(y) else np.zeros(0)
        band += int(np.sum((gap >= INTERACTION_BAND[0]) & (gap <= INTERACTION_BAND[1])))
    return {"windows": windows, "band_windows": band,
            "races_with_overtake": sum(1 for record in records if record.meta["overtakes"] > 0)}


def generate(base: RaceConfig, races: int, seed: int, out, workers: Optional[int] = None,
             progress: bool = True, predictors: Optional[Sequence[str]] = None,
             scheduler: Optional[str] = None) -> Tuple[List[RaceRecord], float]:
    """Run the races and write the dataset to `out`; returns the records and the wall time (s).
    `predictors`: the EV's collecting mix (default: config/datasets.yaml's); `scheduler`: a Dask
    scheduler's address to run the races on its cluster instead of local processes."""
    if races < 1:
        raise InputError("--races must be at least 1, got %d" % races)
    predictors = tuple(predictors or collection_settings().collecting_predictors)
    configs = race_configs(base, races, seed, predictors)
    workers = worker_count(workers, races)
    started = time.perf_counter()
    finished = list(run_tasks(_race_record, configs, workers, "%s races" % policy_name(base.policy), progress,
                              scheduler=scheduler))
    records = [record for _, record in sorted(finished, key=lambda item: item[0])]
    elapsed = time.perf_counter() - started
    track = Racer().track(base)
    dt = 1.0 / base.control_rate
    counts = interaction_counts(records, track, FeatureSpec(), dt)
    write_dataset(out, records, dt=dt, track=track, policy=policy_name(base.policy), profile=base.profile,
                  collecting_predictors=list(predictors), seed=seed, laps=base.laps, generator="kmdkl-racing generate",
                  generation_wall_time_s=elapsed, workers=workers, scheduler=scheduler,
                  race_config=base.to_dict(), **counts)
    return records, elapsed


def add_arguments(parser) -> None:
    parser.add_argument("--policy", required=True, help=POLICY_HELP)
    parser.add_argument("--races", type=int, help="number of races (default: config/datasets.yaml)")
    parser.add_argument("--laps", type=int, help="EV laps per race (default: config/datasets.yaml)")
    parser.add_argument("--seed", type=int, help="seed of the first race's grid (default: config/datasets.yaml)")
    parser.add_argument("--workers", type=int, help="worker processes (default: one per available core)")
    parser.add_argument("--scheduler", help="run the races on the Dask cluster of this scheduler (tcp://HOST:PORT) "
                                            "instead of local processes")
    parser.add_argument("--track", help="track YAML (default: config/tracks/l_shape.yaml)")
    parser.add_argument("--config", help="simulator YAML (default: config/sim.yaml)")
    parser.add_argument("--profile", help="simulation profile (default: config/datasets.yaml's)")
    parser.add_argument("--predictors", help="the EV's collecting predictors, comma-separated, used in turn "
                                             "(default: config/datasets.yaml's)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.add_argument("--out", required=True, help="dataset directory")


def run(args) -> int:
    load_policy(args.policy)
    preset = dataset_presets().get(args.policy)
    for f in fields(DatasetPreset):
        if getattr(args, f.name) is None:
            if preset is None:
                raise InputError("--%s is required: config/datasets.yaml has no default for policy %s"
                                 % (f.name, args.policy))
            setattr(args, f.name, getattr(preset, f.name))
    if args.workers is not None and args.workers < 1:
        raise InputError("--workers must be at least 1, got %d" % args.workers)
    settings = collection_settings()
    args.profile = args.profile or settings.profile
    predictors = tuple(args.predictors.split(",")) if args.predictors else settings.collecting_predictors
    unknown = [name for name in predictors if name not in predictor_names()]
    if unknown:
        raise InputError("unknown collecting predictor(s) %s; choose from %s" % (unknown, ", ".join(predictor_names())))
    out = writable_directory(args.out)
    base = config_from_args(args, predictors[0])
    if args.scheduler:  # an unreachable scheduler is refused before any race
        connect(args.scheduler).close()
    records, elapsed = generate(base, args.races, args.seed, out, args.workers, progress=not args.no_progress,
                                predictors=predictors, scheduler=args.scheduler)
    counts = read_metadata(out)
    samples = sum(len(record) for record in records)
    majors = sum(1 for record in records if record.meta["collisions_major"])
    print("wrote %s: %d races (%s profile, EV collecting with %s), %d samples (%.0f s of racing), %d training "
          "windows (M=%d), %d in the 0-2 m interaction band, %d race(s) with an overtake, %d ended by a major "
          "collision, %.1f s wall time"
          % (out, len(records), base.profile, "/".join(predictors), samples, samples / base.control_rate,
             counts["windows"], FeatureSpec().history, counts["band_windows"], counts["races_with_overtake"],
             majors, elapsed))
    return 0
