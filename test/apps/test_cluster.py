"""The protocol's races on a Dask cluster: a real scheduler and two workers on localhost give the same
results.json as local worker processes, also when a worker dies mid-run; an unreachable scheduler is
a clear error within 10 s."""
import importlib
import json
import socket
import threading
import time
from dataclasses import replace

import numpy as np
import pytest
import yaml

from kmdkl_racing.apps import experiment, parallel
from kmdkl_racing.apps.evaluate import evaluate
from kmdkl_racing.apps.experiment import ExperimentConfig
from kmdkl_racing.apps.generate import generate
from kmdkl_racing.session.config import RaceConfig
from kmdkl_racing.apps.summary import comparable
from kmdkl_racing.errors import InputError


def small_protocol(tmp_path):
    """6 races of 2.5 s: CAV and NMPC(GT) against both trained policies, CAV against the unseen
    policy, one held-out common log."""
    data = yaml.safe_load(experiment.config_path("experiment.yaml").read_text())
    data.update(predictors=["nmpc", "cav"], races_per_policy=1, laps=1, snapshots=1)
    data["unseen"].update(predictors=["cav"], races=1, laps=1)
    data["open_loop"].update(reference="nmpc", policies=["cooperative"], races=1, laps=1)
    data["suite"].update(races=0)  # not this test's point (its 240 races made the cluster run time out)
    data["multi"].update(races=0)  # nor the multi-opponent study's 180
    data["statistics"].update(compare="cav", resamples=200)
    path = tmp_path / "small.yaml"
    path.write_text(yaml.safe_dump(data))
    # iteration caps only: a solve stalled past the 1 s wall-time cap of config/sim.yaml (a worker starved by
    # the real-time rostest nodes of make test) ends early and changes its race; the same races must agree
    sim = yaml.safe_load(experiment.config_path("sim.yaml").read_text())
    sim["race"]["solver_time_limit"] = 3600.0
    sim_path = tmp_path / "sim.yaml"
    sim_path.write_text(yaml.safe_dump(sim))
    return replace(ExperimentConfig.from_yaml(path), max_duration=2.5, workers=2, sim_config=str(sim_path))


def _free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


def test_an_unreachable_scheduler_is_a_clear_error_within_10_s(monkeypatch):
    assert parallel.CONNECT_TIMEOUT_S < 10.0
    monkeypatch.setattr(parallel, "CONNECT_TIMEOUT_S", 2.0)
    # distributed imported before the clock starts (connect imports it at its first call): the bound
    # is on reaching no scheduler, not on an import that a niced or loaded worker makes slow
    importlib.import_module("distributed")
    started = time.monotonic()
    with pytest.raises(InputError, match="cannot reach the Dask scheduler at tcp://127.0.0.1:%d" % 1):
        parallel.connect("tcp://127.0.0.1:1")
    with pytest.raises(InputError, match="cannot reach the Dask scheduler"):
        parallel.connect("tcp://127.0.0.1:%d" % _free_port())
    assert time.monotonic() - started < 10.0
    with pytest.raises(InputError, match="tcp://HOST:PORT"):
        parallel.connect("127.0.0.1")


@pytest.mark.slow
def test_a_cluster_gives_the_same_results_as_local_processes(tmp_path, dask_cluster):
    config = small_protocol(tmp_path)
    local, cluster = tmp_path / "local", tmp_path / "cluster_run"
    evaluate(config, local, progress=False)
    clustered = replace(config, scheduler=dask_cluster.address)
    done = {}

    def run():
        try:
            done["paths"] = evaluate(clustered, cluster, progress=False)
        except BaseException as error:  # reported below
            done["error"] = error

    thread = threading.Thread(target=run)
    thread.start()
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and not list((cluster / "races").glob("*/*/*/result.json")):
        time.sleep(0.2)
    dask_cluster.kill_worker(1)  # a machine of the cluster dies mid-run: its race is rerun elsewhere
    thread.join(timeout=240)
    assert not thread.is_alive(), "the cluster run did not finish"
    assert "error" not in done, done.get("error")
    ours, theirs = (json.loads((path / "results.json").read_text()) for path in (local, cluster))
    assert len(ours["races"]) == len(theirs["races"]) == 6
    assert comparable(theirs) == comparable(ours)
    assert theirs["run"]["executor"].startswith("Dask cluster")
    # generate's races are tasks too: the same dataset through the (now one-worker) cluster
    base = RaceConfig.from_yaml(policy="passive", predictor="cav", seed=40, laps=1, max_duration=1.0, profile="ideal")
    records = {}
    for name, scheduler in (("local", None), ("cluster", dask_cluster.address)):
        records[name], _ = generate(base, races=2, seed=40, out=tmp_path / ("data_" + name), workers=1,
                                    progress=False, predictors=("cav",), scheduler=scheduler)
    for mine, theirs in zip(records["local"], records["cluster"]):
        assert mine.meta["seed"] == theirs.meta["seed"]
        for key, value in mine.arrays.items():
            np.testing.assert_array_equal(value, theirs.arrays[key])
