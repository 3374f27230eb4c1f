"""Fine-tuning (`kmdkl-racing finetune`, `prediction.finetune`) and the model card it writes, on
small synthetic datasets and tiny models."""
import copy
import json

import numpy as np
import pytest
import torch
import yaml

from kmdkl_racing.cli import main
from kmdkl_racing.data.dataset import dataset_hash, write_dataset
from kmdkl_racing.paths import config_path
from kmdkl_racing.prediction import finetune as finetune_module
from kmdkl_racing.prediction.cards import card_lines, model_id
from kmdkl_racing.prediction.finetune import FinetuneSettings, finetune_model, new_repeats, segment_units
from kmdkl_racing.prediction.model_swap import load_candidate
from kmdkl_racing.prediction.predictor_config import load_predictor_config
from kmdkl_racing.prediction.registry import create_predictor
from kmdkl_racing.prediction.storage import METADATA_FILE, WEIGHTS_FILE, read_metadata
from kmdkl_racing.prediction.training import train_model
from kmdkl_racing.prediction.training_data import load_training_data
from kmdkl_racing.release import VERSION

from test_prediction_training import synthetic_race  # noqa: E402  (same directory)


@pytest.fixture(scope="module")
def datasets(track, tmp_path_factory):
    """The parent's data (a passive OV, three races) and the new opponent's (a blocking OV: four
    races, and one long race of 20 s)."""
    root = tmp_path_factory.mktemp("finetune_data")
    old = write_dataset(root / "old", [synthetic_race(track, i) for i in range(3)], dt=0.05, track=track,
                        policy="passive", profile="realistic", seed=7)
    new = write_dataset(root / "new", [synthetic_race(track, 20 + i, blocking=True) for i in range(4)],
                        dt=0.05, track=track, policy="blocker", source_bags=["/bags/heat1_0.bag", "/bags/heat1_1.bag"])
    long = write_dataset(root / "long", [synthetic_race(track, 40, samples=400, blocking=True)], dt=0.05,
                         track=track, policy="blocker")
    return {"old": str(old), "new": str(new), "long": str(long)}


@pytest.fixture(scope="module")
def tiny_config(tmp_path_factory):
    config = yaml.safe_load(config_path("predictor.yaml").read_text())
    config["training"]["common"].update(max_epochs=3, patience=2, evaluation_windows=5, calibration_windows=40)
    for name in ("kmdkl", "dkl", "gpr"):
        section = copy.deepcopy(config["training"][name])
        section["batch_size"] = 128
        section["architecture"].update(inducing_points=16, channels=8)
        config["training"][name] = section
    config["training"]["dnn"]["architecture"]["hidden"] = 8
    path = tmp_path_factory.mktemp("finetune_config") / "predictor.yaml"
    path.write_text(yaml.safe_dump(config))
    return load_predictor_config(path)


@pytest.fixture(scope="module")
def parents(track, datasets, tiny_config, tmp_path_factory):
    root = tmp_path_factory.mktemp("parents")
    for kind in ("kmdkl", "dkl", "gpr", "dnn"):
        train_model(kind, [datasets["old"]], root / kind, track, tiny_config, progress=False)
    return root


def test_a_trained_model_carries_its_card(track, datasets, parents):
    metadata = read_metadata(parents / "kmdkl")
    assert metadata["id"] == model_id(metadata) == "kmdkl-" + metadata["weights_sha256"][:12]
    assert metadata["parent"] is None
    package = metadata["package"]
    assert package["version"] == VERSION and len(package["commit"] or "") in (0, 40)
    source, = metadata["data"]["sources"]
    assert source["name"] == "old" and source["hash"] == dataset_hash([datasets["old"]])
    assert source["policy"] == "passive" and source["profile"] == "realistic" and source["seed"] == 7
    assert source["races"] == 3 and source["windows"] == metadata["data"]["windows"]["total"]
    validation = metadata["validation_metrics"]
    assert validation["one_step_nll"] == metadata["training"]["best_validation_nll"]
    assert validation["horizon"]["step"] == 12 and validation["horizon"]["windows"] == 5
    assert np.isfinite(validation["horizon"]["longitudinal_mse"])
    probe = metadata["probe"]
    assert np.asarray(probe["ov_frenet"]).shape == (10, 4) and np.asarray(probe["expected_last_xy"]).shape == (2,)
    # the stored probe is what a hot swap checks the model on, and it passes
    assert load_candidate(parents / "kmdkl", track, "kmdkl").probe == "stored"
    lines = "\n".join(card_lines(metadata, parents / "kmdkl"))
    assert "parent: none (trained from scratch)" in lines and "old: hash %s" % source["hash"][:12] in lines
    assert "policy passive, profile realistic, seed 7" in lines and "validation: step-12" in lines


@pytest.mark.parametrize("kind", ["kmdkl", "dkl", "gpr", "dnn"])
def test_every_kind_is_fine_tuned_from_its_parent(track, datasets, tiny_config, parents, tmp_path, kind):
    out = tmp_path / kind
    metadata = finetune_model(parents / kind, [datasets["new"]], out, track, tiny_config, progress=False)
    parent = read_metadata(parents / kind)
    saved = json.loads((out / METADATA_FILE).read_text())
    assert saved["kind"] == kind and saved["id"] == model_id(saved) == metadata["id"]
    assert saved["parent"]["id"] == parent["id"] and saved["parent"]["weights_sha256"] == parent["weights_sha256"]
    assert saved["parent"]["data"]["hash"] == parent["data"]["hash"]
    # the parent's normalisation is kept: the weights' units
    assert saved["normalization"] == parent["normalization"] and saved["architecture"] == parent["architecture"]
    data = saved["data"]
    assert data["datasets"] == ["new"] and data["hash"] == dataset_hash([datasets["new"]]) and data["rehearsal"] is None
    assert data["sources"][0]["bags"] == ["heat1_0.bag", "heat1_1.bag"] and data["sources"][0]["policy"] == "blocker"
    windows = data["windows"]
    assert windows["train"] + windows["validation"] + windows["test"] == windows["total"] and windows["validation"] > 0
    training = saved["training"]
    # the parent is epoch 0: the model saved is never worse on the validation split
    assert training["best_validation_nll"] <= training["start_validation_nll"]
    assert 0 <= training["best_epoch"] <= training["epochs_run"] <= 3
    assert training["finetune"]["normalization"] == "kept from the parent"
    assert training["total_seconds"] >= training["seconds"] >= 0.0  # rounded to 0.1 s: a DNN fine-tune can take less
    # the calibration refitted on the new data's validation stretches
    assert saved["calibration"]["source"] == "validation"
    assert saved["calibration"] != parent["calibration"]
    assert np.isfinite(saved["validation_metrics"]["horizon"]["nll"])
    assert create_predictor(kind, track, {"model_dir": str(out)}).model_id == saved["id"]
    assert load_candidate(out, track, kind).probe == "stored"
    assert "parent: %s" % parent["id"] in "\n".join(card_lines(saved))


def test_fine_tuning_starts_from_the_parents_weights(track, datasets, tiny_config, parents, tmp_path):
    parent = torch.load(parents / "dkl" / WEIGHTS_FILE, weights_only=True)
    # with learning rates near zero, the first epoch still scores what the parent scored (epoch 0)
    still = finetune_model(parents / "dkl", [datasets["new"]], tmp_path / "still", track, tiny_config,
                           FinetuneSettings(learning_rate_scale=1e-9), overrides={"max_epochs": 2, "patience": 10},
                           progress=False)["training"]
    assert abs(still["history"][0][1] - still["start_validation_nll"]) < 1e-3
    child = torch.load(tmp_path / "still" / WEIGHTS_FILE, weights_only=True)
    assert parent.keys() == child.keys() and all(torch.allclose(parent[key], child[key], atol=1e-5) for key in parent)
    # with the configured rates an epoch moves away from it; the saved state is the parent's only if
    # no epoch did better (epoch 0)
    moved = finetune_model(parents / "dkl", [datasets["new"]], tmp_path / "moved", track, tiny_config,
                           overrides={"max_epochs": 2, "patience": 10}, progress=False)["training"]
    assert abs(moved["history"][0][1] - moved["start_validation_nll"]) > 1e-3
    saved = torch.load(tmp_path / "moved" / WEIGHTS_FILE, weights_only=True)
    same = all(torch.allclose(parent[key], saved[key], atol=1e-5) for key in parent)
    assert same == (moved["best_epoch"] == 0)


def test_rehearsal_windows_join_the_training_split_only(track, datasets, tiny_config, parents, tmp_path):
    metadata = finetune_model(parents / "dnn", [datasets["new"]], tmp_path / "r", track, tiny_config,
                              FinetuneSettings(rehearsal_ratio=0.5), rehearsal_dirs=[datasets["old"]],
                              overrides={"max_epochs": 1}, progress=False)
    data = metadata["data"]
    rehearsal = data["rehearsal"]
    assert rehearsal["datasets"] == ["old"] and rehearsal["hash"] == dataset_hash([datasets["old"]])
    assert rehearsal["windows"] == round(0.5 * data["windows"]["train"])
    # whole rehearsal stretches join the validation split, about as many windows as the new data's
    assert rehearsal["validation_windows"] >= data["windows"]["validation"] > 0
    assert rehearsal["new_repeats"] == 1  # the new windows are half of the epoch already
    # the card's split counts are of the new data
    assert data["windows"]["train"] + data["windows"]["validation"] + data["windows"]["test"] == \
        data["windows"]["total"]


def test_the_new_windows_are_repeated_to_their_share_of_an_epoch():
    assert new_repeats(1000, 19000, 0.25) == 6     # 6000 of 25000: 24 %
    assert new_repeats(1000, 19000, 0.5) == 19
    assert new_repeats(1000, 1000, 0.25) == 1 and new_repeats(1000, 0, 0.5) == 1


def test_a_gp_fine_tune_counts_its_parents_windows_in_the_elbo(track, datasets, tiny_config, parents, tmp_path,
                                                              monkeypatch):
    import gpytorch

    from kmdkl_racing.prediction import gp_family

    counts = []

    class Recording(gpytorch.mlls.VariationalELBO):
        def __init__(self, likelihood, model, num_data, **kwargs):
            counts.append(num_data)
            super().__init__(likelihood, model, num_data, **kwargs)

    monkeypatch.setattr(gp_family.gpytorch.mlls, "VariationalELBO", Recording)
    metadata = finetune_model(parents / "gpr", [datasets["new"]], tmp_path / "elbo", track, tiny_config,
                              overrides={"max_epochs": 1}, progress=False)
    parent_train = read_metadata(parents / "gpr")["data"]["windows"]["train"]
    assert counts == [metadata["data"]["windows"]["train"] + parent_train]


def test_one_long_recording_is_split_into_stretches(track, datasets, tiny_config, parents, tmp_path):
    data = load_training_data([datasets["long"]], track, read_metadata_spec(parents / "dkl"), 12)
    units = segment_units([datasets["long"]], data.race_ids, 5.0)
    assert len(np.unique(units)) == round(len(data) * 0.05 / 5.0) and np.all(np.diff(units) >= 0)
    metadata = finetune_model(parents / "dkl", [datasets["long"]], tmp_path / "long", track, tiny_config,
                              FinetuneSettings(segment_s=5.0), overrides={"max_epochs": 1}, progress=False)
    assert metadata["data"]["races"] == 1 and metadata["data"]["units"] == len(np.unique(units))
    # too few stretches to hold any out: a clear error
    with pytest.raises(Exception, match="has 1 stretch\\(es\\) of at most 60 s; a fine-tune holds out"):
        finetune_model(parents / "dkl", [datasets["long"]], tmp_path / "no", track, tiny_config,
                       FinetuneSettings(segment_s=60.0), progress=False)


def read_metadata_spec(directory):
    from kmdkl_racing.prediction.features import FeatureSpec

    return FeatureSpec.from_dict(read_metadata(directory)["feature_spec"])


def test_the_time_cap_stops_the_epoch_loop(track, datasets, tiny_config, parents, tmp_path, monkeypatch):
    monkeypatch.setattr(finetune_module, "MIN_LOOP_MINUTES", 0.02)
    metadata = finetune_model(parents / "dnn", [datasets["new"]], tmp_path / "capped", track, tiny_config,
                              FinetuneSettings(time_cap_minutes=0.001),
                              overrides={"max_epochs": 100000, "patience": 100000}, progress=False)
    assert metadata["training"]["stopped_by"] == "max_minutes"
    assert metadata["training"]["finetune"]["loop_minutes"] == 0.02
    assert metadata["training"]["settings"]["max_minutes"] == 0.02


def test_cli_fine_tunes_and_prints_the_card(track, datasets, tiny_config, parents, tmp_path, capsys):
    out = tmp_path / "cli"
    code = main(["finetune", "--from", str(parents / "gpr"), "--data", datasets["new"], "--out", str(out),
                 "--config", str(tiny_config.path), "--max-epochs", "1", "--no-progress"])
    assert code == 0
    printed = capsys.readouterr().out
    parent_id = read_metadata(parents / "gpr")["id"]
    assert "gpr from %s: best epoch" % parent_id in printed and "validation step-12" in printed
    assert main(["model-info", str(out)]) == 0
    info = capsys.readouterr().out
    assert "parent: %s" % parent_id in info and "fine-tune: learning rates x0.3" in info
    assert main(["model-info", str(out), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["parent"]["id"] == parent_id


@pytest.mark.parametrize("arguments, message", [
    (["--from", "{parent}", "--data", "{new}", "--out", "{parent}"], "is the parent model's directory"),
    (["--from", "{tmp}/none", "--data", "{new}", "--out", "{tmp}/x"], "does not exist"),
    (["--from", "{parent}", "--data", "{tmp}", "--out", "{tmp}/x"], "dataset.json is missing"),
    (["--from", "{parent}", "--data", "{new}", "--out", "{tmp}/x", "--time-cap", "0"], "--time-cap must be a positive number"),
    (["--from", "{parent}", "--data", "{new}", "--out", "{tmp}/x", "--max-epochs", "0"], "--max-epochs must be"),
])
def test_cli_refuses_bad_input_in_one_line(datasets, parents, tmp_path, capsys, arguments, message):
    values = {"parent": str(parents / "dnn"), "new": datasets["new"], "tmp": str(tmp_path)}
    with pytest.raises(SystemExit) as exit_info:
        main(["finetune"] + [argument.format(**values) for argument in arguments] + ["--no-progress"])
    assert exit_info.value.code == 2
    error = capsys.readouterr().err
    assert message in error and "Traceback" not in error and len(error.strip().splitlines()) == 1


def test_frozen_groups_stay_as_the_parent_had_them(track, datasets, tiny_config, parents, tmp_path):
    from kmdkl_racing.errors import InputError

    metadata = finetune_model(parents / "dkl", [datasets["new"]], tmp_path / "frozen", track, tiny_config,
                              FinetuneSettings(freeze=("encoder",)), overrides={"max_epochs": 2, "patience": 10},
                              progress=False)
    assert metadata["training"]["settings"]["learning_rates"]["encoder"] == 0.0
    assert metadata["training"]["settings"]["learning_rates"]["gp"] > 0.0
    parent = torch.load(parents / "dkl" / WEIGHTS_FILE, weights_only=True)
    child = torch.load(tmp_path / "frozen" / WEIGHTS_FILE, weights_only=True)
    assert all(torch.equal(parent[key], child[key]) for key in parent if key.startswith("encoder."))
    with pytest.raises(InputError, match="a DNN is fine-tuned whole"):
        finetune_model(parents / "dnn", [datasets["new"]], tmp_path / "no", track, tiny_config,
                       FinetuneSettings(freeze=("encoder",)), progress=False)
    with pytest.raises(InputError, match="unknown parameter group"):
        finetune_model(parents / "dkl", [datasets["new"]], tmp_path / "no", track, tiny_config,
                       FinetuneSettings(freeze=("wheels",)), progress=False)
