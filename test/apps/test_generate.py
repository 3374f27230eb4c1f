"""`generate`: races in worker processes written as a dataset that the loader turns into windows."""
from dataclasses import replace

import numpy as np
import pytest
import yaml

from kmdkl_racing import cli
from kmdkl_racing.data.dataset import read_dataset
from kmdkl_racing.prediction.training_data import load_windows
from kmdkl_racing.errors import InputError
from kmdkl_racing.prediction.features import FeatureSpec
from kmdkl_racing.apps.generate import dataset_presets, generate
from kmdkl_racing.apps.race import Racer
from kmdkl_racing.session.config import RaceConfig
from kmdkl_racing.paths import config_path


def test_generate_writes_every_race_in_seed_order_and_loads_as_windows(tmp_path, track):
    base = RaceConfig.from_yaml(policy="passive", predictor="cav", seed=40, laps=1, max_duration=1.5, profile="ideal")
    records, elapsed = generate(base, races=3, seed=40, out=tmp_path, workers=2, progress=False,
                                predictors=("cav", "nmpc"))
    metadata, races = read_dataset(tmp_path)
    assert metadata["dt"] == pytest.approx(0.05) and metadata["policy"] == "passive"
    assert metadata["collecting_predictors"] == ["cav", "nmpc"] and metadata["profile"] == "ideal"
    assert metadata["workers"] == 2 and elapsed > 0.0
    assert [race.meta["seed"] for race in races] == [40, 41, 42]
    assert [race.meta["predictor"] for race in races] == ["cav", "nmpc", "cav"]
    assert all(len(race) == 30 for race in races)
    z, y, race_ids = load_windows([tmp_path], track, FeatureSpec())
    # 30 samples at 0.05 s, M = 10 steps of 0.1 s: windows end at samples 18..27
    assert z.shape == (3 * 10, 10, 10) and y.shape == (30, 4)
    assert sorted(set(race_ids)) == [0, 1, 2]
    band = (z[:, -1, 0] >= 0.0) & (z[:, -1, 0] <= 2.0)
    assert metadata["windows"] == 30 and metadata["band_windows"] == int(band.sum())
    assert metadata["races_with_overtake"] == sum(race.meta["overtakes"] > 0 for race in races)


def test_a_realistic_dataset_holds_what_the_ev_saw(tmp_path, track):
    base = RaceConfig.from_yaml(policy="aggressive", predictor="cav", seed=50, laps=1, max_duration=1.5,
                                profile="realistic")
    records, _ = generate(base, races=1, seed=50, out=tmp_path, workers=1, progress=False, predictors=("cav",))
    outcome = Racer().run(replace(base, seed=50))
    arrays = read_dataset(tmp_path)[1][0].arrays
    first = len(outcome.log["t"]) - len(arrays["t"])
    assert 1 <= first <= 3                                   # the ticks before the first estimate are left out
    assert np.array_equal(arrays["ov_state"], outcome.log["ov_recv_state"][first:])
    assert np.array_equal(arrays["ev_frenet"], outcome.log["ev_est_frenet"][first:])
    assert not np.allclose(arrays["ov_state"], outcome.log["ov_state"][first:])


def test_shipped_presets_cover_the_training_policies():
    presets = dataset_presets()
    for policy in ("aggressive", "passive"):
        assert presets[policy].races > 0 and presets[policy].laps > 0
    assert presets["aggressive"].seed != presets["passive"].seed


@pytest.mark.parametrize("text, message", [
    ("datasets:\n  passive: {races: 2, laps: two, seed: 1}\n", "datasets: passive: laps must be an integer"),
    ("datasets:\n  passive: {races: 2, laps: 1}\n", "datasets: passive: missing key(s) ['seed']"),
    ("datasets:\n  reckless: {races: 2, laps: 1, seed: 1}\n", "['reckless'] are not shipped policies"),
    ("datasets: {}\npresets: {}\n", "unknown key(s) ['presets']"),
    ("datasets: {}\ncollecting_predictors: [oracle]\n", "collecting_predictors must name predictors"),
])
def test_bad_presets_are_input_errors(tmp_path, text, message):
    path = tmp_path / "datasets.yaml"
    settings = "profile: realistic\ncollecting_predictors: [nmpc, cav]\n"
    if "collecting_predictors" in text:
        settings = "profile: realistic\n"
    path.write_text(settings + text)
    with pytest.raises(InputError) as error:
        dataset_presets(path)
    assert str(path) in str(error.value) and message in str(error.value)


def test_generate_command_takes_a_policy_file_the_package_has_never_seen(tmp_path):
    data = yaml.safe_load(config_path("mpcc_opponent_passive.yaml").read_text())
    data["cost"]["contouring"] = 150.0
    policy = tmp_path / "mpcc_opponent_steady.yaml"
    policy.write_text(yaml.safe_dump(data))
    out = tmp_path / "data"
    assert cli.main(["generate", "--policy", str(policy), "--races", "1", "--laps", "1", "--seed", "5",
                     "--workers", "1", "--no-progress", "--out", str(out)]) == 0
    metadata, races = read_dataset(out)
    assert metadata["policy"] == "steady" and len(races) == 1 and races[0].meta["seed"] == 5


@pytest.mark.parametrize("arguments, message", [
    (["--policy", "reckless"], "unknown OV policy"),
    (["--policy", str(config_path("mpcc_ego.yaml"))], "a policy file has role opponent"),
    (["--policy", "/nonexistent/policy.yaml", "--races", "1", "--laps", "1", "--seed", "1"], "cannot read MPCC config"),
    (["--policy", "passive", "--races", "0"], "--races must be at least 1"),
    (["--policy", "passive", "--workers", "0"], "--workers must be at least 1"),
])
def test_generate_command_bad_input(tmp_path, capsys, arguments, message):
    with pytest.raises(SystemExit) as exit_info:
        cli.main(["generate", "--out", str(tmp_path / "data")] + arguments)
    assert exit_info.value.code == 2
    assert message in capsys.readouterr().err
