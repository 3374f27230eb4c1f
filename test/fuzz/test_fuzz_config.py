"""Fuzzing every config reader: a shipped file's document with random values, wrong types, missing and
unknown keys, wrong list lengths, and whole files of garbage. A reader either returns its config or
raises the package's InputError naming where the problem is; no TypeError, KeyError, AttributeError
or UnicodeDecodeError ever reaches the caller (the CLI and the nodes print InputErrors as one clear
line, anything else as a traceback)."""
import copy
import dataclasses
import functools
import math
import tempfile
from pathlib import Path
from unittest import mock
from typing import Any, Dict, Optional, Tuple

import pytest
import yaml
from hypothesis import example, given
from hypothesis import strategies as st

from fuzzing import examples, mutated, yaml_scalars, yaml_values
from kmdkl_racing.config_files import check_value, dataclass_from_dict, load_yaml
from kmdkl_racing.control.config import MPCCConfig
from kmdkl_racing.control.degraded import DegradedConfig
from kmdkl_racing.errors import InputError
from kmdkl_racing.estimation.config import EstimatorConfig
from kmdkl_racing.estimation.exchange import ExchangeConfig
from kmdkl_racing.paths import config_path, default_track_path
from kmdkl_racing.ros.params import EXTRA_PRIVATE, NODE_SETTINGS, OTHER_PRIVATE, node_settings
from kmdkl_racing.session.config import RaceConfig
from kmdkl_racing.session.profiles import profiles_from_dict
from kmdkl_racing.sim.sensors import SensorConfig, SensorFaults
from kmdkl_racing.sim.world import WorldConfig
from kmdkl_racing.track import Track
from kmdkl_racing.vehicle import VehicleParams

SCRATCH = Path(tempfile.mkdtemp(prefix="kmdkl_fuzz_config_"))
WHERE = "FUZZ-WHERE"


@functools.lru_cache(maxsize=None)
def parsed(path):
    return load_yaml(path, str(path))


def shipped(name: str, *keys):
    """A shipped config file's document (or a section of it); callers copy before they change it."""
    document = parsed(config_path(name) if "/" not in name else Path(name))
    for key in keys:
        document = document[key]
    return document


def write(document=None, raw: Optional[bytes] = None, name: str = "fuzzed.yaml") -> Path:
    path = SCRATCH / name
    path.write_bytes(raw if raw is not None else yaml.safe_dump(document).encode())
    return path


def exchange_section():
    section = shipped("nodes.yaml", "state_exchange")
    return {field.name: section[field.name] for field in dataclasses.fields(ExchangeConfig)}


# name: (base document, reader(document) -> config); WHERE or the file's path is what the error must name
DICT_READERS = {
    "vehicle": (lambda: shipped("vehicle.yaml"), lambda d: VehicleParams.from_dict(d, WHERE)),
    "track": (lambda: shipped(str(default_track_path())), lambda d: Track.from_dict(d, WHERE)),
    "world": (lambda: shipped("sim.yaml", "world"), lambda d: WorldConfig.from_dict(d, WHERE)),
    "sensors": (lambda: shipped("sensors.yaml"), lambda d: SensorConfig.from_dict(d, WHERE)),
    "faults": (lambda: {"pose_jumps": [{"start": 1.0, "dx": 0.5, "duration": 2.0}],
                        "silences": [{"sensor": "imu", "start": 2.0, "end": 3.0}]},
               lambda d: SensorFaults.from_dict(d, WHERE)),
    "estimator": (lambda: shipped("estimator.yaml"), lambda d: EstimatorConfig.from_dict(d, WHERE)),
    "exchange": (exchange_section, lambda d: ExchangeConfig.from_dict(d, WHERE)),
    "degraded": (lambda: shipped("nodes.yaml", "mpcc_node", "degraded"), lambda d: DegradedConfig.from_dict(d, WHERE)),
    "mpcc ego": (lambda: shipped("mpcc_ego.yaml"), lambda d: MPCCConfig.from_dict(d, WHERE)),
    "mpcc opponent": (lambda: shipped("mpcc_opponent_aggressive.yaml"), lambda d: MPCCConfig.from_dict(d, WHERE)),
    "sim profiles": (lambda: shipped("sim.yaml", "profiles"), lambda d: profiles_from_dict(d, WHERE)),
}


def _experiment(path):
    from kmdkl_racing.apps.experiment import ExperimentConfig

    return ExperimentConfig.from_yaml(path)


def _datasets(path):
    from kmdkl_racing.apps.generate import dataset_presets

    return dataset_presets(path)


def _predictor_config(path):
    from kmdkl_racing.prediction.predictor_config import load_predictor_config

    return load_predictor_config(path)


# name: (shipped file, reader(path) -> config, examples of a mutated file): the readers given a file
# (the experiment's reader checks every predictor entry's options: ~0.5 s a file)
FILE_READERS = {
    "vehicle file": ("vehicle.yaml", VehicleParams.from_yaml, 20),
    "track file": (str(default_track_path()), Track.from_yaml, 20),
    "world file": ("sim.yaml", WorldConfig.from_yaml, 20),
    "sensor file": ("sensors.yaml", SensorConfig.from_yaml, 20),
    "estimator file": ("estimator.yaml", EstimatorConfig.from_yaml, 20),
    "mpcc file": ("mpcc_ego.yaml", MPCCConfig.from_yaml, 20),
    "race config": ("sim.yaml", RaceConfig.from_yaml, 20),
    "experiment": ("experiment.yaml", _experiment, 6),
    "datasets": ("datasets.yaml", _datasets, 20),
    "predictor config": ("predictor.yaml", _predictor_config, 20),
}


def refused_clearly(read, where: str):
    """Run `read`: a config, or an InputError whose message names `where`."""
    try:
        return read()
    except InputError as error:
        assert str(error).strip(), "an InputError without a message"
        assert where in str(error), "the error does not say where: %s" % error
        return None


# ---------------------------------------------------------------------- the properties
@pytest.mark.parametrize("name", sorted(DICT_READERS))
@examples(45)
@given(data=st.data())
def test_every_reader_refuses_a_mutated_document_with_an_input_error(name, data):
    base, read = DICT_READERS[name]
    document = data.draw(mutated(base()), label="document")
    config = refused_clearly(lambda: read(document), WHERE)
    if isinstance(config, Track):
        assert math.isfinite(config.length) and config.length > 0.0


@pytest.mark.parametrize("name", sorted(DICT_READERS))
@examples(25)
@given(document=yaml_values())
def test_every_reader_refuses_a_random_document_with_an_input_error(name, document):
    refused_clearly(lambda: DICT_READERS[name][1](document), WHERE)


@pytest.mark.parametrize("name", sorted(FILE_READERS))
def test_every_file_reader_refuses_a_mutated_file_with_an_input_error(name):
    shipped_file, read, count = FILE_READERS[name]
    base = shipped(shipped_file)

    @examples(count, slow=True)
    @given(document=mutated(base))
    def reads_or_refuses(document):
        path = write(document)
        refused_clearly(lambda: read(path), str(path))

    reads_or_refuses()


garbage = st.one_of(st.binary(max_size=200), st.text(max_size=200).map(lambda text: text.encode()),
                    st.sampled_from([b"\xff\xfe\x00a: 1", b"a: [1, 2", b"{", b"- - -\n  :", b"\x00\x01",
                                     b"a: !!python/object:os.system x", b"a: 1\na: 2\n", b"? [1, 2]\n: 3\n"]))


@pytest.mark.parametrize("name", sorted(FILE_READERS))
@examples(15, slow=True)
@given(raw=garbage)
@example(raw=b"world: {dt: \xff}\n")  # not UTF-8: was a UnicodeDecodeError traceback
def test_every_file_reader_refuses_garbage_with_an_input_error(name, raw):
    path = write(raw=raw)
    refused_clearly(lambda: FILE_READERS[name][1](path), str(path))


# ---------------------------------------------------------------------- the typed reader itself
@dataclasses.dataclass(frozen=True)
class Inner:
    gain: float = 1.0
    names: Tuple[str, ...] = ("a",)


@dataclasses.dataclass(frozen=True)
class Outer:
    count: int
    ratio: float = 0.5
    flag: bool = False
    label: Optional[str] = None
    span: Tuple[float, float] = (0.0, 1.0)
    extra: Dict = dataclasses.field(default_factory=dict)
    inner: Inner = Inner()
    anything: Any = None


def accepted(value, kind) -> bool:
    """Whether a value checked as `kind` came back with that type (the reader's promise)."""
    if kind is Any:
        return True
    if kind is float:
        return isinstance(value, float) and math.isfinite(value)
    if kind is int:
        return isinstance(value, int) and not isinstance(value, bool)
    return isinstance(value, kind)


@examples(100)
@given(data=st.dictionaries(st.one_of(st.sampled_from([f.name for f in dataclasses.fields(Outer)]), yaml_scalars()),
                            yaml_values(6), max_size=6),
       required=st.booleans())
@example(data={"count": 1, 3: 1}, required=False)  # keys of mixed types: sorting them was a TypeError
def test_dataclass_from_dict_checks_every_value_or_names_the_key(data, required):
    outer = refused_clearly(lambda: dataclass_from_dict(Outer, data, WHERE, required), WHERE)
    if outer is not None:
        assert set(data) <= {f.name for f in dataclasses.fields(Outer)}
        for kind, name in ((int, "count"), (float, "ratio"), (bool, "flag"), (dict, "extra"), (Inner, "inner")):
            assert accepted(getattr(outer, name), kind), name
        assert outer.label is None or isinstance(outer.label, str)
        assert len(outer.span) == 2 and all(accepted(v, float) for v in outer.span)
        assert all(isinstance(name, str) for name in outer.inner.names)


@examples(120)
@given(value=yaml_values(6), kind=st.sampled_from([bool, int, float, str, dict, Any, Optional[float], Tuple[float, ...],
                                                   Tuple[int, str], Inner]))
def test_check_value_returns_the_type_or_refuses(value, kind):
    checked = refused_clearly(lambda: check_value(value, kind, WHERE), WHERE)
    if checked is None:
        return
    if kind is Optional[float]:
        assert checked is None or accepted(checked, float)
    elif kind is Tuple[float, ...]:
        assert isinstance(checked, tuple) and all(accepted(v, float) for v in checked)
    elif kind is Tuple[int, str]:
        assert accepted(checked[0], int) and isinstance(checked[1], str)
    else:
        assert accepted(checked, kind)


# ---------------------------------------------------------------------- node settings (private parameters)
@pytest.mark.parametrize("node", sorted(NODE_SETTINGS))
@examples(25)
@given(data=st.data())
def test_node_settings_refuse_bad_private_parameters_with_an_input_error(node, data):
    fields = [field.name for field in dataclasses.fields(NODE_SETTINGS[node])]
    names = st.one_of(st.sampled_from(fields), st.text(min_size=1, max_size=8)) if fields else st.text(min_size=1)
    private = data.draw(st.dictionaries(names, yaml_values(4), max_size=3), label="private parameters")

    def get_param(name, default):
        return private.get(name[1:], default)

    with mock.patch("kmdkl_racing.ros.params.load_yaml", lambda path, what: copy.deepcopy(parsed(path))):
        settings = refused_clearly(lambda: node_settings(node, get_param, private_names=list(private)), node)
    if settings is not None:
        assert isinstance(settings, NODE_SETTINGS[node])
        assert set(private) <= set(fields) | set(OTHER_PRIVATE.get(node, ())) | set(EXTRA_PRIVATE)


# ---------------------------------------------------------------------- what fuzzing found (fixed)
def test_a_track_with_keys_of_mixed_types_is_refused_naming_them():
    """Sorting the unknown keys {1, 'x'} for the message was a TypeError."""
    document = copy.deepcopy(shipped(str(default_track_path())))
    document.update({1: 2, "x": 3})
    with pytest.raises(InputError, match=r"FUZZ-WHERE: unknown track field\(s\) \[1, 'x'\]"):
        Track.from_dict(document, WHERE)
    document = copy.deepcopy(shipped(str(default_track_path())))
    document["segments"][0][None] = 1
    with pytest.raises(InputError, match=r"segment 0 has unknown field\(s\) \[None\]"):
        Track.from_dict(document, WHERE)


def test_a_track_that_does_not_close_names_its_file():
    """The closure check named the track but not the file it came from."""
    document = copy.deepcopy(shipped(str(default_track_path())))
    document["segments"][1]["length"] += 1.0
    with pytest.raises(InputError, match="FUZZ-WHERE: track 'l_shape' does not close into a loop"):
        Track.from_dict(document, WHERE)


def test_a_bad_option_of_an_experiment_entry_names_the_file_and_the_entry():
    """A mistyped option of a predictor entry named the predictor, not the experiment file."""
    document = copy.deepcopy(shipped("experiment.yaml"))
    document["open_loop"]["variants"][-1]["options"]["samples"] = 100.5
    path = write(document)
    with pytest.raises(InputError, match=r"%s: open_loop: variants\[\d+\]: options given for the kmdkl predictor: "
                                         r"samples must be an integer" % path):
        _experiment(path)


# ---------------------------------------------------------------------- result.json
RESULT = Path(__file__).resolve().parents[2] / "results" / "realtime" / "fifo_2" / "result.json"


@examples(60)
@given(data=st.data())
def test_a_mutated_race_result_is_read_or_refused_with_a_value_error(data):
    """session.result.RaceResult.from_dict (result.json of every race, read by demo, the experiment's
    loader, the tools): its documented refusal is a ValueError naming the source."""
    import json

    from kmdkl_racing.session.result import RaceResult

    document = data.draw(mutated(json.loads(RESULT.read_text())), label="result")
    try:
        RaceResult.from_dict(document, WHERE)
    except ValueError as error:
        assert WHERE in str(error), error


def test_a_race_result_with_a_bad_schema_version_or_odd_keys_is_a_value_error():
    """A schema_version of another type was int()'s TypeError (or a ValueError not naming the file), and
    unknown keys of mixed types a TypeError of their sort and join."""
    import json

    from kmdkl_racing.session.result import RaceResult

    document = json.loads(RESULT.read_text())
    for version in (None, [2], "x", True):
        with pytest.raises(ValueError, match="FUZZ-WHERE: schema_version must be an integer"):
            RaceResult.from_dict(dict(document, schema_version=version), WHERE)
    odd = dict(document)
    odd.update({None: 1, False: 2})
    with pytest.raises(ValueError, match=r"FUZZ-WHERE: unknown result key\(s\) False, None"):
        RaceResult.from_dict(odd, WHERE)
    assert RaceResult.from_dict(document, WHERE).schema_version == document.get("schema_version", 1)


# ---------------------------------------------------------------------- the nodes' allow-lists
INPUT_NODES = sorted(name for name, section in shipped("nodes.yaml").items()
                     if isinstance(section, dict) and "inputs" in section)


@pytest.mark.parametrize("node", INPUT_NODES)
@examples(40)
@given(data=st.data())
def test_an_allow_list_section_is_read_or_refused_with_an_input_error(node, data):
    """ros.input_guard.input_rules on a node's mutated `inputs` section (config/nodes.yaml, or the
    ~inputs private parameter): the rules, or an InputError naming where."""
    from kmdkl_racing.ros.input_guard import ANY, input_rules

    base = shipped("nodes.yaml", node, "inputs")
    section = data.draw(mutated(base), label="inputs")
    rules = refused_clearly(lambda: input_rules(section, sorted(base), WHERE, "/ego/", "opp"), WHERE)
    if rules is not None:
        assert sorted(rules) == sorted(base)
        for rule in rules.values():
            assert rule.max_rate > 0.0 and rule.publishers
            assert all(name == ANY or name.startswith("/") for name in rule.publishers)


def test_an_allow_list_with_keys_of_mixed_types_is_refused_naming_them():
    """Sorting the unknown keys {None, 'state', ...} for the message was a TypeError."""
    from kmdkl_racing.ros.input_guard import input_rules

    base = copy.deepcopy(shipped("nodes.yaml", "predictor_node", "inputs"))
    expected = sorted(base)
    base["state"][None] = None
    with pytest.raises(InputError, match=r"FUZZ-WHERE: state must have exactly the keys max_rate and publishers, "
                                         r"got \[None, 'max_rate', 'publishers'\]"):
        input_rules(base, expected, WHERE, "/ego/", "opp")
    del base["state"][None]
    base[False] = {}
    with pytest.raises(InputError, match=r"unknown input\(s\) \[False\]"):
        input_rules(base, expected, WHERE, "/ego/", "opp")
