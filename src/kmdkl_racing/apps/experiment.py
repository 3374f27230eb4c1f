"""The experiment protocol (paper Sec. V) in simulation: its configuration, its races, running them.

The studies' races, all in the config's simulation profile (`realistic` by default):

- Table I (`table`): every predictor entry races `races_per_policy` races against each trained
  policy; race i of every entry and policy starts from the grid of seed `seed + i` (and, in the
  realistic profile, meets the same drawn plant and driver), so the entries are compared on the
  same seeds;
- the unseen-policy study (`unseen`): the probabilistic entries against the cooperative OV, the
  same way;
- the unseen-opponent suite (`suite`): the suite's entries against opponents no model was trained
  on, from grids of `suite.seed`;
- more than one opponent (`multi`, issue 28): the multi-opponent study's entries race grids of
  several OVs (`multi.grids`; race i of every entry and grid from seed `multi.seed + i`), the EV
  starting behind them all;
- the common logs of the open-loop table (`open_loop`): held-out races of one reference EV
  against every policy of `open_loop.policies` (grids from `open_loop.seed`), beside the
  reference's own Table I races; every entry is replayed on all of them (`open_loop_study`).

A predictor entry is a registry name or {name, label, options, ood_reaction}: the label names it
everywhere (tables, race directories, comparisons), the options go to the race as
`RaceConfig.predictor_options` and ood_reaction ({k_sigma, speed_limit, near}) as its
`RaceConfig.ood_reaction` (the EV's reaction to the OOD flag), so variants of one predictor (say,
calibrated and not, reacting and not) can be listed side by side.

Each race is written to `OUT/races/<study>/<label>/<policy name>_<i>/` (result.json, log.npz,
race.png) through a `.partial` directory that is renamed when the race is complete, so a killed
run resumes where it stopped: finished races are kept, half-written ones are redone. The races
are tasks (`parallel.run_tasks`): local worker processes, or a Dask cluster; the worker runs the
race and sends its files back, the client writes them. `OUT/protocol.json` records the protocol
version and everything that defines the races (and, not compared, the release and commit that
started the run); a directory of another version or of other
races is refused rather than mixed in (more races per policy may be added to one).
"""
import hashlib
import json
import re
import shutil
import tempfile
from dataclasses import asdict, dataclass, field, fields, replace
from pathlib import Path
from typing import Any, Dict, List, Optional, Sequence, Tuple

import numpy as np

from ..config_files import dataclass_from_dict, load_yaml
from ..control.policies import load_policy, policy_name
from ..errors import InputError
from ..paths import config_path
from ..prediction.registry import predictor_names
from ..release import release_info
from ..session.result import RaceResult
from .race_command import LOG_FILE, RESULT_FILE

#: bump when what a race directory holds or how races are drawn changes: older directories are refused
PROTOCOL_VERSION = 2
PROTOCOL_FILE = "protocol.json"
#: written into protocol.json beside the identity when a run starts, never compared: the release and
#: the commit that started it (a run resumed by later code keeps them; results made before 0.3.0 lack them)
RECORDED_ONLY = ("package_version", "commit")
TABLE, UNSEEN, OPEN_LOOP, SUITE, MULTI = "table", "unseen", "open_loop", "suite", "multi"
LABEL_PATTERN = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.+-]*$")


@dataclass(frozen=True)
class PredictorEntry:
    """One column of a table: the registry `name`, its `label` and the `options` it races with."""

    name: str
    label: str
    options: Dict[str, Any] = field(default_factory=dict)
    ood_reaction: Dict[str, Any] = field(default_factory=dict)  # RaceConfig.ood_reaction's fields; {}: none

    @classmethod
    def parse(cls, value, where: str) -> "PredictorEntry":
        """A registry name, or a mapping {name, label (default: name), options (default: none)}."""
        if isinstance(value, str):
            entry = cls(value, value, {})
        elif isinstance(value, dict):
            read = dataclass_from_dict(_EntryFile, value, where)
            entry = cls(read.name, read.label or read.name, dict(read.options or {}), dict(read.ood_reaction or {}))
        else:
            raise InputError("%s must be a predictor name or a mapping {name, label, options}, got %r"
                             % (where, value))
        entry.check(where)
        return entry

    def check(self, where: str) -> None:
        from ..prediction.predictor_config import predictor_options

        if self.name not in predictor_names():
            raise InputError("%s: unknown predictor %r; known: %s" % (where, self.name, predictor_names()))
        if not LABEL_PATTERN.match(self.label):
            raise InputError("%s: label %r must be letters, digits and _ . + - (it names directories)"
                             % (where, self.label))
        try:
            predictor_options(self.name, overrides=self.options)  # unknown or mistyped options are refused here
            self.reaction()
        except InputError as error:  # name the entry of the file, not only the predictor
            raise InputError("%s: %s" % (where, error)) from None

    def reaction(self):
        """The entry's `RaceConfig.ood_reaction` (an InputError for unknown or bad fields)."""
        from ..session.config import OODReaction

        reaction = dataclass_from_dict(OODReaction, self.ood_reaction, "predictor %s: ood_reaction" % self.label)
        reaction.check()
        return reaction

    def to_dict(self) -> dict:
        entry = {"name": self.name, "label": self.label, "options": dict(self.options)}
        if self.ood_reaction:  # (only then: the identity of results made before the field is unchanged)
            entry["ood_reaction"] = dict(self.ood_reaction)
        return entry

    def __hash__(self) -> int:  # options is a dict: hash its JSON
        return hash((self.name, self.label, json.dumps(self.options, sort_keys=True, default=str),
                     json.dumps(self.ood_reaction, sort_keys=True, default=str)))


@dataclass(frozen=True)
class _EntryFile:
    name: str
    label: Optional[str] = None
    options: Optional[Dict] = None
    ood_reaction: Optional[Dict] = None


@dataclass(frozen=True)
class Scoring:
    """config/experiment.yaml `scoring`: one window for every predictor (see the YAML)."""

    start_s: float
    proximity: Tuple[float, float]


@dataclass(frozen=True)
class UnseenStudy:
    """config/experiment.yaml `unseen`: the unseen-policy study (Fig. 7)."""

    policy: str
    predictors: Tuple[Any, ...]
    races: int
    laps: int


@dataclass(frozen=True)
class SuiteOpponent:
    """One opponent of the unseen-opponent suite: a policy (a shipped name or a policy file), the
    policy switches it makes during the race (`POLICY@SECONDS[+close]`, `session.config.PolicySwitch`) and
    its label (default: the policy's name, then `_to_<policy>` per switch; it names directories)."""

    policy: str
    switch: Tuple[str, ...] = ()
    label: Optional[str] = None

    @classmethod
    def parse(cls, value, where: str) -> "SuiteOpponent":
        if isinstance(value, str):
            value = {"policy": value}
        opponent = dataclass_from_dict(cls, value, where)
        if opponent.label is None:
            label = "_to_".join([policy_name(opponent.policy)] + [policy_name(s.policy) for s in opponent.switches()])
            opponent = replace(opponent, label=label)
        if not LABEL_PATTERN.match(opponent.label):
            raise InputError("%s: label %r must be letters, digits and _ . + - (it names directories)"
                             % (where, opponent.label))
        try:
            load_policy(opponent.policy)
            for switch in opponent.switches():
                switch.check()
        except InputError as error:
            raise InputError("%s: %s" % (where, error)) from None
        return opponent

    def switches(self):
        from ..session.config import PolicySwitch

        return tuple(PolicySwitch.parse(text) for text in self.switch)

    def to_dict(self) -> dict:
        return {"policy": self.policy, "switch": list(self.switch), "label": self.label}


@dataclass(frozen=True)
class SuiteStudy:
    """config/experiment.yaml `suite`: the unseen-opponent suite. Held out: no model, scale or
    threshold is fitted on its races (`races: 0` leaves it out)."""

    opponents: Tuple[Any, ...]
    predictors: Tuple[Any, ...]
    races: int
    laps: int
    seed: int


@dataclass(frozen=True)
class MultiGrid:
    """One grid of the multi-opponent study: the OVs' policies in grid order (cars ov, ov2, ...; the
    EV starts behind them all), shipped names or policy files, and its label (default: the policies'
    names joined by `+`; it names directories)."""

    opponents: Tuple[str, ...]
    label: Optional[str] = None

    @classmethod
    def parse(cls, value, where: str) -> "MultiGrid":
        """A list of policies, or a mapping {opponents, label}."""
        if isinstance(value, (list, tuple)):
            value = {"opponents": list(value)}
        grid = dataclass_from_dict(cls, value, where)
        if not grid.opponents:
            raise InputError("%s: a grid needs at least one opponent" % where)
        try:
            for policy in grid.opponents:
                load_policy(policy)
        except InputError as error:
            raise InputError("%s: %s" % (where, error)) from None
        if grid.label is None:
            grid = replace(grid, label="+".join(policy_name(policy) for policy in grid.opponents))
        if not LABEL_PATTERN.match(grid.label):
            raise InputError("%s: label %r must be letters, digits and _ . + - (it names directories)"
                             % (where, grid.label))
        return grid

    def to_dict(self) -> dict:
        return {"opponents": list(self.opponents), "label": self.label}


@dataclass(frozen=True)
class MultiStudy:
    """config/experiment.yaml `multi`: more than one opponent (issue 28). Every entry races every
    grid on the same seeds (`races: 0` leaves it out)."""

    grids: Tuple[Any, ...]
    predictors: Tuple[Any, ...]
    races: int
    laps: int
    seed: int


@dataclass(frozen=True)
class OpenLoopStudy:
    """config/experiment.yaml `open_loop`: the common logs every entry is replayed on."""

    reference: str
    table_races: bool
    policies: Tuple[str, ...]
    races: int
    laps: int
    seed: int
    variants: Tuple[Any, ...]   # entries replayed on the common logs only (no races of their own)


@dataclass(frozen=True)
class StatisticsSettings:
    """config/experiment.yaml `statistics`: bootstrap intervals and paired comparisons."""

    confidence: float
    resamples: int
    seed: int
    compare: str


@dataclass(frozen=True)
class QuickProfile:
    """config/experiment.yaml `quick`: the race counts and laps of the --quick smoke test."""

    races_per_policy: int
    laps: int
    unseen_races: int
    open_loop_races: int


@dataclass(frozen=True)
class ExperimentSettings:
    """config/experiment.yaml (see its comments; every key required there)."""

    profile: str
    predictors: Tuple[Any, ...]
    policies: Tuple[str, ...]
    races_per_policy: int
    laps: int
    seed: int
    scoring: Scoring
    unseen: UnseenStudy
    suite: SuiteStudy
    multi: MultiStudy
    open_loop: OpenLoopStudy
    statistics: StatisticsSettings
    snapshots: int
    workers: int
    quick: QuickProfile


@dataclass(frozen=True)
class ExperimentConfig(ExperimentSettings):
    """The experiment as run: the settings, with every study's predictors read into PredictorEntry
    tuples (and the suite's opponents and the multi-opponent grids parsed), the quick profile applied when asked for, and the run's options from the
    command line, which no YAML sets: mode ("full" or "quick"), sim_config (None: config/sim.yaml),
    max_duration (None: races are not capped), scheduler (None: local processes; a Dask scheduler's
    address otherwise)."""

    mode: str = "full"
    sim_config: Optional[str] = None
    max_duration: Optional[float] = None
    scheduler: Optional[str] = None

    @classmethod
    def from_yaml(cls, path=None, quick: bool = False, profile: Optional[str] = None,
                  races: Optional[int] = None) -> "ExperimentConfig":
        """The config of `path` (default config/experiment.yaml); `quick`: its quick profile;
        `profile`: another simulation profile; `races`: races per policy of Table I and of the
        unseen study, per opponent of the suite and per grid of the multi-opponent study, where
        these run (after the quick profile)."""
        path = Path(path) if path else config_path("experiment.yaml")
        where = str(path)
        settings = dataclass_from_dict(ExperimentSettings, load_yaml(path, "experiment config"), where, required=True)
        values = {f.name: getattr(settings, f.name) for f in fields(ExperimentSettings)}
        values["predictors"] = _entries(settings.predictors, "%s: predictors" % where, {})
        table = {entry.label: entry for entry in values["predictors"]}
        values["unseen"] = replace(settings.unseen, predictors=_entries(settings.unseen.predictors,
                                                                         "%s: unseen: predictors" % where, table))
        values["open_loop"] = replace(settings.open_loop, variants=_entries(settings.open_loop.variants,
                                                                             "%s: open_loop: variants" % where, {}))
        values["suite"] = replace(
            settings.suite, predictors=_entries(settings.suite.predictors, "%s: suite: predictors" % where, table),
            opponents=tuple(SuiteOpponent.parse(value, "%s: suite: opponents[%d]" % (where, i))
                            for i, value in enumerate(settings.suite.opponents)))
        values["multi"] = replace(
            settings.multi, predictors=_entries(settings.multi.predictors, "%s: multi: predictors" % where, table),
            grids=tuple(MultiGrid.parse(value, "%s: multi: grids[%d]" % (where, i))
                        for i, value in enumerate(settings.multi.grids)))
        config = cls(**values)
        if quick:
            q = config.quick
            config = replace(config, mode="quick", races_per_policy=q.races_per_policy, laps=q.laps,
                             unseen=replace(config.unseen, races=q.unseen_races, laps=q.laps),
                             suite=replace(config.suite, races=min(config.suite.races, q.unseen_races), laps=q.laps),
                             multi=replace(config.multi, races=min(config.multi.races, q.unseen_races), laps=q.laps),
                             open_loop=replace(config.open_loop, races=q.open_loop_races, laps=q.laps))
        if profile is not None:
            config = replace(config, profile=profile)
        if races is not None:
            if races < 1:
                raise InputError("--races must be at least 1, got %d" % races)
            config = replace(config, races_per_policy=races, unseen=replace(config.unseen, races=races),
                             suite=replace(config.suite, races=races if config.suite.races else 0),
                             multi=replace(config.multi, races=races if config.multi.races else 0))
        config.validate(where)
        return config

    def validate(self, source: str = "experiment config") -> None:
        """Raise InputError for settings no experiment can run with (a bad policy file included)."""
        from ..session.config import RaceConfig

        RaceConfig.from_yaml(self.sim_config, profile=self.profile)  # an unknown profile is refused here
        for study, entries in ((TABLE, self.predictors), (UNSEEN, self.unseen.predictors),
                               (SUITE, self.suite.predictors), (MULTI, self.multi.predictors),
                               ("open-loop", self.open_loop_entries)):
            labels = [entry.label for entry in entries]
            if len(set(labels)) != len(labels):
                raise InputError("%s: the %s predictors have the same label twice: %s" % (source, study, labels))
        for policy in self.policies + (self.unseen.policy,) + self.open_loop.policies:
            load_policy(policy)
        for what, policies in (("policies", self.policies), ("open_loop: policies", self.open_loop.policies),
                               ("suite: opponents", tuple(o.label for o in self.suite.opponents)),
                               ("multi: grids", tuple(grid.label for grid in self.multi.grids))):
            names = [policy_name(policy) for policy in policies]
            if len(set(names)) != len(names):
                raise InputError("%s: %s %s have the same name twice (races are stored by it)"
                                 % (source, what, names))
        labels = [entry.label for entry in self.predictors]
        if self.open_loop.reference not in labels:
            raise InputError("%s: open_loop: reference %r is not a label of `predictors` (%s)"
                             % (source, self.open_loop.reference, labels))
        if self.statistics.compare not in labels:
            raise InputError("%s: statistics: compare %r is not a label of `predictors` (%s)"
                             % (source, self.statistics.compare, labels))
        if self.races_per_policy < 1 or self.laps < 1 or self.unseen.races < 0 or self.unseen.laps < 1 \
                or self.open_loop.races < 0 or self.open_loop.laps < 1 or self.suite.races < 0 or self.suite.laps < 1 \
                or self.multi.races < 0 or self.multi.laps < 1:
            raise InputError("%s: race counts and laps must be positive" % source)
        low, high = self.scoring.proximity
        if low > high:
            raise InputError("%s: scoring: proximity must be [low, high] with low <= high" % source)
        if self.scoring.start_s < 0.0:
            raise InputError("%s: scoring: start_s must be >= 0, got %r" % (source, self.scoring.start_s))
        stats = self.statistics
        if not 0.0 < stats.confidence < 1.0 or stats.resamples < 100:
            raise InputError("%s: statistics: confidence must lie in (0, 1) and resamples be >= 100" % source)
        if self.workers < 0:
            raise InputError("%s: workers must be 0 (one per core) or positive" % source)

    @property
    def open_loop_entries(self) -> Tuple[PredictorEntry, ...]:
        """What the open-loop table replays on the common logs: Table I's entries and the variants."""
        return self.predictors + self.open_loop.variants

    def entry(self, label: str) -> PredictorEntry:
        for entry in self.predictors + self.unseen.predictors + self.suite.predictors + self.multi.predictors:
            if entry.label == label:
                return entry
        raise KeyError(label)

    @property
    def reference(self) -> PredictorEntry:
        """The EV entry of the open-loop common logs."""
        return self.entry(self.open_loop.reference)


def _entries(values: Sequence, where: str, known: Dict[str, PredictorEntry]) -> Tuple[PredictorEntry, ...]:
    """Entries of a predictor list; a plain string that is a label of `known` stands for that entry."""
    return tuple(known[value] if isinstance(value, str) and value in known
                 else PredictorEntry.parse(value, "%s[%d]" % (where, i)) for i, value in enumerate(values))


@dataclass(frozen=True)
class RaceJob:
    """One race of the protocol and where its outputs go."""

    study: str
    entry: PredictorEntry
    policy: str
    index: int
    seed: int
    laps: int
    profile: str = "realistic"
    sim_config: Optional[str] = None
    max_duration: Optional[float] = None
    switches: Tuple[str, ...] = ()        # the OV's policy switches, POLICY@SECONDS[+close]
    opponent: Optional[str] = None        # the OV's label in directories (default: the policy's name)
    opponents: Tuple[str, ...] = ()       # every OV's policy in grid order (more than one OV; `policy` is the first)

    @property
    def label(self) -> str:
        return self.entry.label

    @property
    def predictor(self) -> str:
        return self.entry.name

    def directory(self, out) -> Path:
        return Path(out) / "races" / self.study / self.label / ("%s_%02d" % (self.opponent_name, self.index))

    @property
    def opponent_name(self) -> str:
        """The OV as tables and directories name it: its label in the suite (the grid's label in the
        multi-opponent study), else its policy's name."""
        return self.opponent or policy_name(self.policy)

    def race_config(self):
        from ..session.config import RaceConfig

        overrides = dict(policy=self.policy, predictor=self.predictor, seed=self.seed, laps=self.laps,
                         profile=self.profile, predictor_options=dict(self.entry.options))
        if self.entry.ood_reaction:
            overrides["ood_reaction"] = self.entry.reaction()
        if self.max_duration is not None:
            overrides["max_duration"] = self.max_duration
        if self.switches:
            from ..session.config import PolicySwitch

            overrides["switches"] = tuple(PolicySwitch.parse(text) for text in self.switches)
        if self.opponents:
            overrides["opponents"] = self.opponents
        return RaceConfig.from_yaml(self.sim_config, **overrides)


def race_jobs(config: ExperimentConfig) -> List[RaceJob]:
    """Every race of the protocol: Table I races, the unseen-policy races, the suite's, the
    multi-opponent study's, the held-out common logs."""
    common = dict(profile=config.profile, sim_config=config.sim_config, max_duration=config.max_duration)
    jobs = [RaceJob(TABLE, entry, policy, i, config.seed + i, config.laps, **common)
            for entry in config.predictors for policy in config.policies
            for i in range(config.races_per_policy)]
    unseen = config.unseen
    jobs += [RaceJob(UNSEEN, entry, unseen.policy, i, config.seed + i, unseen.laps, **common)
             for entry in unseen.predictors for i in range(unseen.races)]
    suite = config.suite
    jobs += [RaceJob(SUITE, entry, opponent.policy, i, suite.seed + i, suite.laps, switches=tuple(opponent.switch),
                     opponent=opponent.label, **common)
             for entry in suite.predictors for opponent in suite.opponents for i in range(suite.races)]
    multi = config.multi
    jobs += [RaceJob(MULTI, entry, grid.opponents[0], i, multi.seed + i, multi.laps, opponent=grid.label,
                     opponents=tuple(grid.opponents), **common)
             for entry in multi.predictors for grid in multi.grids for i in range(multi.races)]
    held_out = config.open_loop
    jobs += [RaceJob(OPEN_LOOP, config.reference, policy, i, held_out.seed + i, held_out.laps, **common)
             for policy in held_out.policies for i in range(held_out.races)]
    return jobs


def common_log_jobs(config: ExperimentConfig, jobs: Sequence[RaceJob]) -> List[RaceJob]:
    """The races every entry is replayed on: the reference's Table I races (if `table_races`) and
    the held-out races."""
    reference = config.open_loop.reference
    return [job for job in jobs if job.study == OPEN_LOOP
            or (config.open_loop.table_races and job.study == TABLE and job.label == reference)]


# ---------------------------------------------------------------------- protocol identity
def model_fingerprints(entries: Sequence[PredictorEntry]) -> Dict[str, Optional[str]]:
    """label -> the weights hash of its model file (None for a predictor without one)."""
    from ..prediction.predictor_config import predictor_options

    prints = {}
    for entry in entries:
        model_dir = getattr(predictor_options(entry.name, overrides=entry.options), "model_dir", None)
        digest = None
        if model_dir:
            try:
                digest = json.loads((Path(model_dir) / "model.json").read_text()).get("weights_sha256")
            except (OSError, ValueError):
                digest = "unreadable"
        prints[entry.label] = digest
    return prints


def _file_digest(path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()[:16]


def protocol_identity(config: ExperimentConfig) -> dict:
    """Everything that defines the races of a results directory (not how many there are, nor how
    they are scored): races of two directories with the same identity are interchangeable."""
    entries = {entry.label: entry for entry in config.predictors + config.unseen.predictors + config.open_loop.variants
               + (config.suite.predictors if config.suite.races else ())
               + (config.multi.predictors if config.multi.races else ())}
    identity = {
        "protocol_version": PROTOCOL_VERSION,
        "profile": config.profile,
        "sim_config": _file_digest(config.sim_config or config_path("sim.yaml")),
        "predictors": [entry.to_dict() for entry in config.predictors],
        "unseen_predictors": [entry.to_dict() for entry in config.unseen.predictors],
        "models": model_fingerprints(list(entries.values())),
        "policies": {policy_name(p): _file_digest(_policy_path(p))
                     for p in config.policies + (config.unseen.policy,) + config.open_loop.policies},
        "table": {"policies": [policy_name(p) for p in config.policies], "laps": config.laps, "seed": config.seed},
        "unseen": {"policy": policy_name(config.unseen.policy), "laps": config.unseen.laps, "seed": config.seed},
        "open_loop": {"reference": config.open_loop.reference, "policies": [policy_name(p) for p in
                                                                            config.open_loop.policies],
                      "laps": config.open_loop.laps, "seed": config.open_loop.seed},
        "max_duration": config.max_duration,
    }
    if config.suite.races:  # (only then: the identity of runs made before the suite is unchanged)
        suite = config.suite
        identity["suite"] = {"predictors": [entry.to_dict() for entry in suite.predictors],
                             "opponents": [opponent.to_dict() for opponent in suite.opponents],
                             "policies": {policy_name(p): _file_digest(_policy_path(p)) for p in sorted(
                                 {o.policy for o in suite.opponents} | {s.policy for o in suite.opponents
                                                                        for s in o.switches()})},
                             "laps": suite.laps, "seed": suite.seed}
    if config.multi.races:  # (only then, as the suite: the identity of runs made before the study is unchanged)
        multi = config.multi
        identity["multi"] = {"predictors": [entry.to_dict() for entry in multi.predictors],
                             "grids": [grid.to_dict() for grid in multi.grids],
                             "policies": {policy_name(p): _file_digest(_policy_path(p))
                                          for p in sorted({p for grid in multi.grids for p in grid.opponents})},
                             "laps": multi.laps, "seed": multi.seed}
    return identity


def _policy_path(policy: str) -> Path:
    from ..control.policies import policy_file

    return policy_file(policy)


def check_protocol(config: ExperimentConfig, out) -> None:
    """Refuse a results directory made by another protocol version or for other races; write the
    identity into a new one."""
    out = Path(out)
    path = out / PROTOCOL_FILE
    identity = json.loads(json.dumps(protocol_identity(config)))
    if path.is_file():
        try:
            recorded = json.loads(path.read_text())
        except ValueError as error:
            raise InputError("%s is not valid JSON (%s): not a results directory of this protocol" % (path, error))
        if recorded.get("protocol_version") != PROTOCOL_VERSION:
            raise InputError("%s holds races of protocol version %r, this is version %d: use another --out"
                             % (out, recorded.get("protocol_version"), PROTOCOL_VERSION))
        differs = sorted(key for key in (set(identity) | set(recorded)) - set(RECORDED_ONLY)
                         if identity.get(key) != recorded.get(key))
        if differs:
            raise InputError("%s holds races of another configuration (%s differ%s): they would be mixed in; "
                             "use another --out" % (out, ", ".join(differs), "s" if len(differs) == 1 else ""))
        return
    if (out / "races").exists():
        raise InputError("%s holds races but no %s (an earlier protocol version): use another --out"
                         % (out, PROTOCOL_FILE))
    out.mkdir(parents=True, exist_ok=True)
    started_by = release_info()
    identity.update(package_version=started_by["version"], commit=started_by["commit"])
    path.write_text(json.dumps(identity, indent=1, sort_keys=True) + "\n")


# ---------------------------------------------------------------------- running
def is_finished(job: RaceJob, out) -> bool:
    return (job.directory(out) / RESULT_FILE).is_file()


def race_task(job: RaceJob) -> Tuple[RaceJob, Dict[str, bytes]]:
    """Run one race where the task runs (a local worker or a Dask worker) and return its files."""
    from .parallel import worker_racer
    from .race_command import write_outputs

    racer = worker_racer()
    config = job.race_config()
    outcome = racer.run(config)
    with tempfile.TemporaryDirectory(prefix="kmdkl_race_") as scratch:
        write_outputs(outcome, racer.track(config), scratch)
        files = {path.name: path.read_bytes() for path in sorted(Path(scratch).iterdir()) if path.is_file()}
    return job, files


def store_race(job: RaceJob, files: Dict[str, bytes], out) -> Path:
    """Write a race's files into its directory, complete or not at all (a .partial directory renamed)."""
    final = job.directory(out)
    scratch = final.with_name(final.name + ".partial")
    shutil.rmtree(scratch, ignore_errors=True)
    scratch.mkdir(parents=True)
    for name, data in files.items():
        (scratch / name).write_bytes(data)
    shutil.rmtree(final, ignore_errors=True)
    scratch.rename(final)
    return final


def run_job(arguments) -> Tuple[RaceJob, RaceResult]:
    """Run one race here and store it under `out` (the single-process path, used by tests)."""
    job, out = arguments
    job, files = race_task(job)
    store_race(job, files, out)
    return job, RaceResult.from_dict(json.loads(files[RESULT_FILE].decode()), str(job.directory(out)))


def run_races(config: ExperimentConfig, out, progress: bool = True) -> Tuple[List[RaceJob], int]:
    """Run every race that is not finished yet; returns all jobs of the protocol and how many ran now."""
    from .parallel import run_tasks

    check_protocol(config, out)
    jobs = race_jobs(config)
    pending = [job for job in jobs if not is_finished(job, out)]
    if progress and len(pending) < len(jobs):
        print("resuming: %d of %d races already finished in %s" % (len(jobs) - len(pending), len(jobs), out))
    for job, files in run_tasks(race_task, pending, config.workers or None, "evaluation races", progress,
                                scheduler=config.scheduler):
        store_race(job, files, out)
    return jobs, len(pending)


def load_race(job: RaceJob, out) -> Tuple[RaceResult, Dict[str, np.ndarray]]:
    directory = job.directory(out)
    result = RaceResult.load(directory / RESULT_FILE)
    with np.load(directory / LOG_FILE) as data:
        log = {key: data[key] for key in data.files}
    return result, log


def config_summary(config: ExperimentConfig) -> dict:
    """The experiment as run, for results.json."""
    values = asdict(config)
    values["predictors"] = [entry.to_dict() for entry in config.predictors]
    values["unseen"]["predictors"] = [entry.to_dict() for entry in config.unseen.predictors]
    values["suite"]["predictors"] = [entry.to_dict() for entry in config.suite.predictors]
    values["suite"]["opponents"] = [opponent.to_dict() for opponent in config.suite.opponents]
    values["multi"]["predictors"] = [entry.to_dict() for entry in config.multi.predictors]
    values["multi"]["grids"] = [grid.to_dict() for grid in config.multi.grids]
    values["open_loop"]["variants"] = [entry.to_dict() for entry in config.open_loop.variants]
    for key in ("quick", "scheduler", "workers"):  # how the races ran, not what they are
        values.pop(key, None)
    return values
