"""MPCC configuration files and the compiled-solver cache (no solver is built here)."""
import copy
import dataclasses
import os
import subprocess
import threading

import pytest
import yaml

from kmdkl_racing.control import MPCCConfig
from kmdkl_racing.control import cache
from kmdkl_racing.control.config import WEIGHT_NAMES
from kmdkl_racing.control.policies import policy_file, shipped_policies
from kmdkl_racing.errors import InputError
from kmdkl_racing.paths import config_path

CONFIG_FILES = ("mpcc_ego.yaml",) + tuple(policy_file(policy).name for policy in shipped_policies())


def _raw(name="mpcc_ego.yaml"):
    with open(config_path(name)) as handle:
        return yaml.safe_load(handle)


@pytest.mark.parametrize("name", CONFIG_FILES)
def test_shipped_configs_load(name):
    config = MPCCConfig.from_yaml(config_path(name))
    assert config.horizon == 12 and config.dt == pytest.approx(0.1)
    assert config.solver.backend == "sqp"


def test_shipped_configs_share_one_solver_structure():
    """Weights and policies are NLP parameters: all the files need one compiled solver."""
    keys = {repr(MPCCConfig.from_yaml(config_path(name)).structure_key()) for name in CONFIG_FILES}
    assert len(keys) == 1


def test_policies_follow_the_design():
    ego = MPCCConfig.from_yaml(config_path("mpcc_ego.yaml"))
    aggressive, passive, cooperative = (MPCCConfig.from_yaml(config_path("mpcc_opponent_%s.yaml" % policy))
                                        for policy in ("aggressive", "passive", "cooperative"))
    assert (ego.speed_limit, aggressive.speed_limit) == (1.9, 1.6)
    assert (ego.cost.contouring, ego.cost.lag, ego.cost.progress) == (5.0, 500.0, 200.0)
    assert (ego.cost.force_rate, ego.cost.steering_rate) == (2.0, 20.0)
    assert ego.blocking.weight == 0.0 and ego.obstacle.enabled
    assert aggressive.blocking.weight == 500.0 and aggressive.obstacle.enabled
    assert passive.blocking.weight == 0.0 and not passive.obstacle.enabled and passive.cost.contouring == 300.0
    assert cooperative.blocking.weight == -aggressive.blocking.weight
    assert cooperative.cost == aggressive.cost and cooperative.obstacle == aggressive.obstacle


@pytest.mark.parametrize("edit, message", [
    (lambda d: d.pop("horizon"), "missing key(s) ['horizon']"),
    (lambda d: d.update(colour="red"), "unknown key(s) ['colour']"),
    (lambda d: d["cost"].update(lag="high"), "cost: lag must be a finite number"),
    (lambda d: d["cost"].update(lag=-1.0), "cost.lag must not be negative"),
    (lambda d: d["solver"].update(backend="snopt"), "solver.backend must be one of"),
    (lambda d: d["solver"].update(compile="yes"), "solver: compile must be true or false"),
    (lambda d: d.update(horizon=12.5), "horizon must be an integer"),
    (lambda d: d.update(progress_rate_max=1.0), "progress_rate_max"),
    (lambda d: d["obstacle"].pop("k_sigma"), "obstacle: missing key(s) ['k_sigma']"),
    (lambda d: d["obstacle"].update(max_obstacles=0), "obstacle.max_obstacles must be positive"),
    (lambda d: d["solver"].update(warm_start_mu=0.0), "solver.warm_start_mu must be positive"),
    (lambda d: d["track_bounds"].update(hard_margin=0.2), "track_bounds.hard_margin must be null or in [0"),
    (lambda d: d["track_bounds"].update(hard_margin=-0.01), "track_bounds.hard_margin must be null or in [0"),
    (lambda d: d["track_bounds"].pop("hard_margin"), "track_bounds: missing key(s) ['hard_margin']"),
])
def test_bad_configs_name_the_key(edit, message):
    data = copy.deepcopy(_raw())
    edit(data)
    with pytest.raises(InputError) as error:
        MPCCConfig.from_dict(data, source="test.yaml")
    assert message in str(error.value)
    assert "test.yaml" in str(error.value)


def test_each_weight_of_the_nlp_comes_from_its_config_key():
    config = MPCCConfig.from_yaml(config_path("mpcc_ego.yaml"))
    config = dataclasses.replace(
        config, track_bounds=dataclasses.replace(config.track_bounds, slack_linear=1.0, slack_quadratic=2.0),
        obstacle=dataclasses.replace(config.obstacle, slack_linear=3.0, slack_quadratic=4.0))
    weights = dict(zip(WEIGHT_NAMES, config.objective_weights()))
    assert len(weights) == len(config.objective_weights())
    assert {name: weights[name] for name in ("contouring", "lag", "steering_rate")} == {
        "contouring": 5.0, "lag": 500.0, "steering_rate": 20.0}
    assert [weights[name] for name in ("track_slack_linear", "track_slack_quadratic", "obstacle_slack_linear",
                                       "obstacle_slack_quadratic")] == [1.0, 2.0, 3.0, 4.0]


def test_unreadable_config_is_an_input_error(tmp_path):
    with pytest.raises(InputError, match="cannot read"):
        MPCCConfig.from_yaml(tmp_path / "missing.yaml")
    broken = tmp_path / "broken.yaml"
    broken.write_text("cost: [1,\n")
    with pytest.raises(InputError, match="not valid YAML"):
        MPCCConfig.from_yaml(broken)


# ---------------------------------------------------------------------- cache
def test_cache_root_search_order(monkeypatch, tmp_path):
    monkeypatch.setenv("KMDKL_RACING_CACHE", str(tmp_path / "explicit"))
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert cache.cache_root() == tmp_path / "explicit"
    monkeypatch.delenv("KMDKL_RACING_CACHE")
    assert cache.cache_root() == tmp_path / "xdg" / "kmdkl_racing"
    monkeypatch.delenv("XDG_CACHE_HOME")
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    assert cache.cache_root() == tmp_path / "home" / ".cache" / "kmdkl_racing"


def _tiny_source(calls):
    def write_source(directory):
        calls.append(directory)
        (directory / "tiny.c").write_text("double tiny(double x) { return 2.0 * x; }\n")
    return write_source


def test_compiled_library_is_built_once_per_key(monkeypatch, tmp_path):
    monkeypatch.setenv("KMDKL_RACING_CACHE", str(tmp_path))
    calls = []
    first = cache.compiled_library("tiny", {"n": 1}, _tiny_source(calls), "gcc", ["-O0"])
    again = cache.compiled_library("tiny", {"n": 1}, _tiny_source(calls), "gcc", ["-O0"])
    other = cache.compiled_library("tiny", {"n": 2}, _tiny_source(calls), "gcc", ["-O0"])
    assert first == again and first != other
    assert len(calls) == 2
    assert first.is_file() and str(first).startswith(str(tmp_path))
    assert (first.parent / "key.json").is_file()
    assert not [p for p in first.parent.iterdir() if p.name.startswith("build-")], "temporary build left behind"
    symbols = subprocess.run(["nm", "-D", str(first)], stdout=subprocess.PIPE, universal_newlines=True).stdout
    assert "tiny" in symbols


def test_concurrent_builds_leave_one_valid_library(monkeypatch, tmp_path):
    monkeypatch.setenv("KMDKL_RACING_CACHE", str(tmp_path))
    results, errors, calls = [], [], []

    def build():
        try:
            results.append(cache.compiled_library("tiny", {"n": 3}, _tiny_source(calls), "gcc", ["-O0"]))
        except Exception as error:  # collected and asserted below
            errors.append(error)

    threads = [threading.Thread(target=build) for _ in range(4)]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join()
    assert not errors
    assert len(calls) == 1, "the builders did not wait for the first one"
    assert len(set(results)) == 1 and results[0].is_file()
    assert os.path.getsize(str(results[0])) > 0


def test_missing_compiler_is_an_input_error(monkeypatch, tmp_path):
    monkeypatch.setenv("KMDKL_RACING_CACHE", str(tmp_path))
    with pytest.raises(InputError, match="compile: false"):
        cache.compiled_library("tiny", {"n": 4}, _tiny_source([]), "no-such-compiler-kmdkl", [])


def test_the_warm_start_barrier_reaches_only_the_warm_ipopt_instance():
    from kmdkl_racing.control.solver import solver_options

    solver = MPCCConfig.from_yaml(config_path("mpcc_ego.yaml")).solver
    low = dataclasses.replace(solver, warm_start_mu=1e-3)
    assert solver_options(low, None, warm=True)["ipopt.mu_init"] == 1e-3
    assert "ipopt.mu_init" not in solver_options(low, None, warm=False)
    assert "ipopt.mu_init" not in solver_options(dataclasses.replace(solver, warm_start_mu=None), None, warm=True)
