"""Training (`kmdkl-racing train`) on small synthetic datasets, the split, early stopping, NMPC(GT)."""
import copy
import json

import numpy as np
import pytest
import torch
import yaml

from kmdkl_racing.cli import main
from kmdkl_racing.data.dataset import RaceRecord, dataset_hash, write_dataset
from kmdkl_racing.prediction.base import InteractionHistory
from kmdkl_racing.prediction.calibrated import CalibratedPredictor
from kmdkl_racing.prediction.calibration import OfflineCalibration
from kmdkl_racing.prediction.features import FeatureSpec, TARGET_NAMES
from kmdkl_racing.paths import config_path
from kmdkl_racing.prediction.predictor_config import load_predictor_config
from kmdkl_racing.prediction.registry import create_predictor
from kmdkl_racing.prediction.storage import METADATA_FILE, WEIGHTS_FILE
from kmdkl_racing.prediction.fitting import _EarlyStopping, independent_nll
from kmdkl_racing.prediction.training import train_model
from kmdkl_racing.prediction.training_data import load_training_data, load_windows, split_indices


def synthetic_race(track, seed, samples=160, dt=0.05, blocking=False):
    """Both cars lap at varying speed; a 'blocking' OV follows the EV's lateral offset."""
    rng = np.random.default_rng(seed)
    t = np.arange(samples) * dt
    v_ov = 1.4 + 0.15 * np.sin(0.7 * t + rng.uniform(0, 6))
    s_ov = rng.uniform(0, track.length) + np.concatenate([[0.0], np.cumsum(v_ov[:-1] * dt)])
    s_ev = s_ov - (1.0 + 0.5 * np.cos(0.3 * t))
    e_ev = 0.3 * np.sin(0.9 * t + rng.uniform(0, 6))
    e_ov = 0.5 * np.roll(e_ev, 4) if blocking else 0.2 * np.sin(0.4 * t)

    def frenet(s, e, v):
        return np.column_stack([track.wrap(s), e, np.gradient(e, dt) / v, v])

    ev_f, ov_f = frenet(s_ev, e_ev, np.gradient(s_ev, dt)), frenet(s_ov, e_ov, v_ov)

    def cartesian(f):
        x, y, psi = track.to_cartesian(f[:, 0], f[:, 1], f[:, 2])
        return np.column_stack([x, y, psi, f[:, 3], np.zeros(samples), np.zeros(samples)])

    arrays = dict(t=t, ev_state=cartesian(ev_f), ov_state=cartesian(ov_f), ev_frenet=ev_f, ov_frenet=ov_f,
                  ev_lap=(s_ev // track.length).astype(int), ov_lap=(s_ov // track.length).astype(int))
    return RaceRecord(arrays, {"seed": seed})


@pytest.fixture(scope="module")
def datasets(track, tmp_path_factory):
    root = tmp_path_factory.mktemp("datasets")
    aggressive = write_dataset(root / "aggressive", [synthetic_race(track, i, blocking=True) for i in range(3)],
                               dt=0.05, track=track, policy="aggressive")
    passive = write_dataset(root / "passive", [synthetic_race(track, 10 + i) for i in range(3)],
                            dt=0.05, track=track, policy="passive")
    return [str(aggressive), str(passive)]


@pytest.fixture(scope="module")
def tiny_yaml():
    """config/predictor.yaml with small models and few epochs, as parsed YAML."""
    config = yaml.safe_load(config_path("predictor.yaml").read_text())
    config["training"]["common"].update(max_epochs=3, patience=2, evaluation_windows=5)
    for name in ("kmdkl", "dkl", "gpr"):
        section = copy.deepcopy(config["training"][name])
        section["batch_size"] = 128
        section["architecture"].update(inducing_points=16, channels=8)
        config["training"][name] = section
    config["training"]["dnn"]["architecture"]["hidden"] = 8
    return config


@pytest.fixture(scope="module")
def tiny_config(tiny_yaml, tmp_path_factory):
    path = tmp_path_factory.mktemp("config") / "predictor.yaml"
    path.write_text(yaml.safe_dump(tiny_yaml))
    return load_predictor_config(path)


@pytest.mark.parametrize("kind", ["kmdkl", "dkl", "gpr", "dnn"])
def test_trained_model_is_saved_described_and_loadable(track, datasets, tiny_config, tmp_path, kind):
    out = tmp_path / kind
    metadata = train_model(kind, datasets, out, track, tiny_config, progress=False)
    assert (out / WEIGHTS_FILE).is_file() and (out / METADATA_FILE).is_file()
    saved = json.loads((out / METADATA_FILE).read_text())
    assert saved["kind"] == kind and saved["data"]["hash"] == dataset_hash(datasets)
    assert saved["data"]["datasets"] == ["aggressive", "passive"] and saved["data"]["races"] == 6
    assert FeatureSpec.from_dict(saved["feature_spec"]) == FeatureSpec()
    windows = saved["data"]["windows"]
    assert windows["train"] + windows["validation"] + windows["test"] == windows["total"]
    assert 1 <= saved["training"]["best_epoch"] <= saved["training"]["epochs_run"] <= 3
    for name in TARGET_NAMES:
        assert np.isfinite(saved["test_metrics"]["one_step"]["mse"][name])
        assert np.isfinite(saved["test_metrics"]["one_step"]["nll"][name])
    horizon = saved["test_metrics"]["horizon"]
    assert horizon["step"] == 12 and horizon["windows"] == 5 and np.isfinite(horizon["nll"])
    predictor = create_predictor(kind, track, {"model_dir": str(out)})
    data = load_training_data(datasets, track, FeatureSpec(), 12)
    history = InteractionHistory(0.0, data.ev_history[0], data.ov_history[0], data.ov_state[0], data.ev_future[0])
    distribution = predictor.predict(history)
    assert distribution.predictor == kind and distribution.frenet_mean.shape == (12, 4)
    assert np.all(np.linalg.eigvalsh(distribution.xy_cov) > 0.0)
    assert metadata["test_metrics"] == saved["test_metrics"]
    # the offline calibration on the validation split: the online recalibrator starts from it
    calibration = OfflineCalibration.from_dict(saved["calibration"], 12)
    assert calibration.source == "validation" and 0 < calibration.windows <= windows["validation"]
    assert np.all(calibration.scales > 0.0) and saved["calibration"]["coverage_scaled"]["2sigma"]
    assert isinstance(predictor, CalibratedPredictor) and predictor.recalibrator.mode == "online"
    assert np.allclose(distribution.covariance_scale, calibration.scales)


def test_calibrate_adds_the_offline_calibration_to_a_model_without_one(track, datasets, tiny_config, tmp_path,
                                                                      capsys, caplog):
    out = tmp_path / "dnn"
    train_model("dnn", datasets, out, track, tiny_config, {"max_epochs": 1}, progress=False)
    written = json.loads((out / METADATA_FILE).read_text())
    rewrite = dict(written)
    del rewrite["calibration"]
    (out / METADATA_FILE).write_text(json.dumps(rewrite))
    # a model from before: loads with scale 1 and a warning naming the command that fixes it
    with caplog.at_level("WARNING"):
        old = create_predictor("dnn", track, {"model_dir": str(out)})
    assert "kmdkl-racing calibrate" in caplog.text and np.all(old.recalibrator.scales == 1.0)
    # its own training data (listed in the other order): the validation split, as training scored it
    assert main(["calibrate", "--model-dir", str(out), "--data", datasets[1], datasets[0]]) == 0
    assert "(validation) written" in capsys.readouterr().out
    again = json.loads((out / METADATA_FILE).read_text())
    assert again["calibration"] == written["calibration"]
    assert again["weights_sha256"] == written["weights_sha256"]
    assert np.allclose(create_predictor("dnn", track, {"model_dir": str(out)}).recalibrator.scales,
                       written["calibration"]["covariance_scale"])
    # other data: all of its windows, and the model.json says where the calibration came from
    assert main(["calibrate", "--model-dir", str(out), "--data", datasets[0], "--windows", "30"]) == 0
    other = json.loads((out / METADATA_FILE).read_text())["calibration"]
    assert other["source"] == "datasets aggressive" and other["windows"] == 30
    with pytest.raises(SystemExit):
        main(["calibrate", "--model-dir", str(tmp_path / "nowhere"), "--data", datasets[0]])
    assert "nowhere does not exist" in capsys.readouterr().err


def test_kmdkl_is_trained_with_its_metric_kernels_and_dkl_without(track, datasets, tiny_config, tmp_path):
    train_model("kmdkl", datasets, tmp_path / "kmdkl", track, tiny_config, {"max_epochs": 1}, progress=False)
    train_model("dkl", datasets, tmp_path / "dkl", track, tiny_config, {"max_epochs": 1}, progress=False)
    kmdkl = torch.load(tmp_path / "kmdkl" / WEIGHTS_FILE, weights_only=True)
    dkl = torch.load(tmp_path / "dkl" / WEIGHTS_FILE, weights_only=True)
    assert "latent_kernel.raw_lengthscale" in kmdkl and "output_kernel.raw_lengthscale" in kmdkl
    assert not any(key.startswith(("latent_kernel", "output_kernel")) for key in dkl)
    # the metric kernels were trained: their lengthscales left GPyTorch's initial value
    initial = torch.zeros(1, 1)
    assert not torch.equal(kmdkl["latent_kernel.raw_lengthscale"], initial)


def test_training_is_reproducible_for_a_seed(track, datasets, tiny_config, tmp_path):
    for name in ("a", "b"):
        train_model("dkl", datasets, tmp_path / name, track, tiny_config, {"max_epochs": 1}, progress=False)
    first = torch.load(tmp_path / "a" / WEIGHTS_FILE, weights_only=True)
    second = torch.load(tmp_path / "b" / WEIGHTS_FILE, weights_only=True)
    assert all(torch.equal(first[key], second[key]) for key in first)
    train_model("dkl", datasets, tmp_path / "c", track, tiny_config, {"max_epochs": 1, "seed": 7}, progress=False)
    third = torch.load(tmp_path / "c" / WEIGHTS_FILE, weights_only=True)
    assert not all(torch.equal(first[key], third[key]) for key in first)


def test_early_stopping_restores_a_deep_copy_of_the_best_state():
    module = torch.nn.Linear(2, 1)
    stopping = _EarlyStopping(patience=2, deadline=float("inf"))
    with torch.no_grad():
        module.weight.fill_(1.0)
    assert not stopping.update(module, 1.0, validation=0.5)
    with torch.no_grad():
        module.weight.fill_(2.0)  # in place: a shallow copy of the state dict would follow this
    assert not stopping.update(module, 1.0, validation=0.9)
    assert stopping.update(module, 1.0, validation=0.8)
    summary = stopping.restore(module)
    assert torch.all(module.weight == 1.0)
    assert summary["best_epoch"] == 1 and summary["epochs_run"] == 3 and summary["stopped_by"] == "patience"


def test_one_step_nll_is_each_outputs_gaussian_nll_without_a_floor():
    rng = np.random.default_rng(0)
    mean, target = rng.normal(size=(50, 4)), rng.normal(size=(50, 4))
    variance = 10.0 ** rng.uniform(-9, 0, size=(50, 4))  # down to 1e-9: no floor may lift them
    expected = 0.5 * (np.log(2.0 * np.pi * variance) + (target - mean) ** 2 / variance)
    assert np.allclose(independent_nll(mean, variance, target), expected, rtol=1e-12, atol=0.0)


def test_training_data_lines_up_with_load_windows(track, datasets):
    data = load_training_data(datasets, track, FeatureSpec(), 12)
    z, y, race_ids = load_windows(datasets, track, FeatureSpec())
    assert np.array_equal(data.z, z) and np.array_equal(data.race_ids, race_ids)
    displacement = data.future_displacement(track)
    assert np.allclose(displacement[:, 0], y, atol=1e-5)
    # a window's last history row is the state its features were built from
    assert np.allclose(data.z[:, -1, 1:4], data.ov_history[:, -1, 1:4], atol=1e-5)
    # windows near a race's end have no full 12-step future
    assert data.has_future.any() and not data.has_future.all()
    assert np.all(np.isnan(data.ov_future[~data.has_future, -1]))


def test_race_split_keeps_each_race_in_one_part():
    race_ids = np.repeat(np.arange(10), 50)
    train, validation, test = split_indices(race_ids, [0.7, 0.15, 0.15], seed=0)
    parts = [set(race_ids[part]) for part in (train, validation, test)]
    assert parts[0].isdisjoint(parts[1]) and parts[0].isdisjoint(parts[2]) and parts[1].isdisjoint(parts[2])
    assert sorted(np.concatenate([train, validation, test])) == list(range(500))
    assert len(parts[1]) >= 1 and len(parts[2]) >= 1
    windows = split_indices(race_ids, [0.8, 0.1, 0.1], seed=0, by="window")
    assert [len(part) for part in windows] == [400, 50, 50]
    with pytest.raises(ValueError, match="at least 3 races"):
        split_indices(np.zeros(20, int), [0.7, 0.15, 0.15], seed=0)


def test_cli_trains_with_a_config_file(track, datasets, tiny_yaml, tmp_path, capsys):
    config_file = tmp_path / "predictor.yaml"
    config_file.write_text(yaml.safe_dump(tiny_yaml))
    out = tmp_path / "gpr"
    assert main(["train", "--model", "gpr", "--data"] + datasets
                + ["--out", str(out), "--config", str(config_file), "--max-epochs", "1", "--no-progress"]) == 0
    printed = capsys.readouterr().out
    assert "gpr: best epoch 1 of 1" in printed and "test step-12" in printed
    assert json.loads((out / METADATA_FILE).read_text())["training"]["settings"]["max_epochs"] == 1


def test_cli_reports_a_missing_dataset_in_one_line(tmp_path, capsys):
    with pytest.raises(SystemExit) as caught:
        main(["train", "--model", "dkl", "--data", str(tmp_path / "nothing"), "--out", str(tmp_path / "m")])
    assert caught.value.code == 2
    error = capsys.readouterr().err
    assert "kmdkl-racing train: error:" in error and "nothing" in error and "Traceback" not in error


def test_cli_reports_a_bad_training_config_in_one_line(datasets, tiny_yaml, tmp_path, capsys):
    def without_learning_rate(config):
        del config["training"]["dnn"]["learning_rate"]

    def split_by_policy(config):
        config["training"]["common"]["split_by"] = "policy"

    for model, problem, spoil in (
            ("dnn", "training.dnn (with training.common): missing key(s) ['learning_rate']", without_learning_rate),
            ("gpr", "split_by must be 'race' or 'window'", split_by_policy)):
        config = copy.deepcopy(tiny_yaml)
        spoil(config)
        config_file = tmp_path / ("%s.yaml" % model)
        config_file.write_text(yaml.safe_dump(config))
        with pytest.raises(SystemExit):
            main(["train", "--model", model, "--data"] + datasets + ["--out", str(tmp_path / model),
                                                                     "--config", str(config_file)])
        error = capsys.readouterr().err
        assert problem in error and "Traceback" not in error


def test_nmpc_returns_the_opponents_plan_with_a_fixed_circle(track):
    predictor = create_predictor("nmpc", track, {"fixed_sigma": 0.2})
    plan = np.column_stack([track.wrap(3.0 + 0.15 * np.arange(1, 13)), np.full(12, 0.1), np.zeros(12), np.full(12, 1.5)])
    ov = np.array([[3.0, 0.1, 0.0, 1.5]])
    history = InteractionHistory(1.0, ov - [1.0, 0, 0, 0], ov, np.zeros(6))
    assert not predictor.ready(history)
    history.ov_plan = plan
    assert predictor.ready(history)
    distribution = predictor.predict(history)
    assert distribution.predictor == "nmpc" and np.allclose(distribution.frenet_mean, plan)
    assert np.allclose(distribution.xy_cov, 0.04 * np.eye(2))


def test_make_models_generates_the_datasets_then_trains(tmp_path, monkeypatch):
    """make-models (used by `make models` and `evaluate --train`) wires generate, train and the
    closed-loop calibrations the shipped model of a kind carries together."""
    from kmdkl_racing.apps import calibrate_band, calibrate_ood, models

    generated, trained, calibrated = [], [], []
    for command, module in (("calibrate-ood", calibrate_ood), ("calibrate-band", calibrate_band)):
        monkeypatch.setattr(module, "run", lambda args, command=command: calibrated.append(
            (command, args.model_dir, args.predictor, args.races, args.seed, args.policies, args.profile,
             args.no_write)) or 0)

    def fake_generate(base, races, seed, out, workers, progress, predictors):
        generated.append((base.policy, races, seed, base.laps, base.profile, predictors))
        return [], 1.0

    monkeypatch.setattr("kmdkl_racing.apps.generate.generate", fake_generate)
    monkeypatch.setattr("kmdkl_racing.prediction.training.train_model",
                        lambda kind, dirs, out, track, progress: trained.append((kind, [p.name for p in dirs], out)))
    timings = models.make_models(tmp_path / "data", tmp_path / "models", ["kmdkl", "dnn"], progress=False)
    from kmdkl_racing.apps.generate import collection_settings, dataset_presets

    presets = dataset_presets()
    collection = collection_settings()
    assert generated == [(p, presets[p].races, presets[p].seed, presets[p].laps, collection.profile,
                          collection.collecting_predictors) for p in ("aggressive", "passive")]
    assert trained == [("kmdkl", ["aggressive", "passive"], tmp_path / "models" / "kmdkl"),
                       ("dnn", ["aggressive", "passive"], tmp_path / "models" / "dnn")]
    kmdkl_dir = str(tmp_path / "models" / "kmdkl")
    assert calibrated == [("calibrate-band", kmdkl_dir, "kmdkl", 20, 610000, "passive,aggressive", "realistic", False),
                          ("calibrate-ood", kmdkl_dir, "kmdkl", 30, 600000, "passive,aggressive", "realistic", False)]
    assert set(timings) == {"generate_aggressive_s", "generate_passive_s", "train_kmdkl_s", "train_dnn_s",
                            "calibrate_ood_kmdkl_s", "calibrate_band_kmdkl_s"}
    with pytest.raises(models.InputError, match="unknown model"):
        models.make_models(tmp_path / "d", tmp_path / "m", ["oracle"], progress=False)
