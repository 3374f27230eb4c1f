"""The experiment protocol: its config (entries with options), the race list, the one scoring rule on a
hand-built log (and the band races it cannot score, counted), the unseen band, the protocol check,
resuming, and a quick end-to-end run."""
import json
from pathlib import Path

import numpy as np
import pytest
import yaml

from kmdkl_racing.control.policies import policy_name
from kmdkl_racing.errors import InputError
from kmdkl_racing.apps import experiment
from kmdkl_racing.apps.experiment import ExperimentConfig, PredictorEntry, RaceJob, race_jobs
from kmdkl_racing import metrics
from kmdkl_racing.release import VERSION
from kmdkl_racing.apps import summary, tables
from kmdkl_racing.apps.report import json_ready
from kmdkl_racing.apps.scoring import UNSCORED, analyse_race, band_mask, race_scalars
from kmdkl_racing.metrics import gaussian_nll
from kmdkl_racing.session.result import OpponentResult, RaceResult

ENTRY = PredictorEntry("cav", "cav", {})


def hand_built_log(track, offset_lon=0.2, offset_lat=-0.1, sigma=0.1):
    """OV at 1.5 m/s on e_lat = 0.3, EV 1 m behind for 5 s then 3 m behind; predictions off by fixed offsets."""
    t = np.arange(0.0, 10.0, 0.05)
    ov_s = 2.0 + 1.5 * t
    ev_s = np.where(t < 5.0, ov_s - 1.0, ov_s - 3.0)
    frenet = lambda s, e: np.column_stack([track.wrap(s), np.full(t.size, e), np.zeros(t.size), np.full(t.size, 1.5)])
    ov_frenet, ev_frenet = frenet(ov_s, 0.3), frenet(ev_s, -0.3)
    x, y, psi = track.to_cartesian(ov_frenet[:, 0], 0.3, 0.0)
    ov_state = np.column_stack([x, y, psi, np.full(t.size, 1.5), np.zeros((t.size, 2))])
    pred_t = t[::2]  # 10 Hz, the last horizons (1.2 s) run past the end of the log
    steps = 0.1 * np.arange(1, 13)
    future_s = 2.0 + 1.5 * (pred_t[:, None] + steps[None, :])
    mean = np.stack([track.wrap(future_s + offset_lon), np.full(future_s.shape, 0.3 + offset_lat),
                     np.zeros(future_s.shape), np.full(future_s.shape, 1.5)], axis=-1)
    px, py, ppsi = track.to_cartesian(mean[..., 0], mean[..., 1], 0.0)
    k = len(pred_t)
    fallback = np.zeros(k, bool)
    fallback[:9] = True   # the history-based predictor's CAV stand-ins ...
    fallback[30] = True   # ... and one inside the scored window (an input too old)
    return {"t": t, "ov_frenet": ov_frenet, "ev_frenet": ev_frenet, "ov_state": ov_state, "pred_t": pred_t,
            "pred_fallback": fallback, "pred_frenet_mean": mean, "pred_xy_mean": np.stack([px, py], axis=-1),
            "pred_xy_cov": np.broadcast_to(sigma ** 2 * np.eye(2), (k, 12, 2, 2)).copy(),
            "pred_time": np.full(k, 0.004)}


def test_one_scoring_window_for_every_predictor(track):
    log = hand_built_log(track)
    analysis = analyse_race(track, log, 0.1, 1.0, (0.0, 2.0))
    scored = (log["pred_t"] >= 1.0 - 1e-9) & (log["pred_t"] + 1.2 <= log["t"][-1] + 1e-9)
    assert analysis["predictions"] == len(log["pred_t"])
    assert analysis["scored"] == scored.sum() and analysis["stand_ins"] == 1  # the one inside the window
    assert analysis["band"] == (scored & (log["pred_t"] < 5.0 - 1e-9)).sum()
    assert analysis["mse_lon"] == pytest.approx(0.04, abs=1e-6)
    assert analysis["mse_lat"] == pytest.approx(0.01, abs=1e-6)
    # the position error is ~0.2 along and 0.1 across the track (on straights exactly): NLL of that miss
    straight = gaussian_nll(np.zeros(2), 0.01 * np.eye(2), np.array([0.2, 0.1]))
    assert len(analysis["nll"]) == scored.sum()
    assert np.median(analysis["nll"]) == pytest.approx(straight, rel=0.2)
    assert analysis["inside_1"].shape == (scored.sum(), 12) and not analysis["inside_1"][:, -1].any()
    assert analysis["prediction_times_ms"] == pytest.approx([4.0] * int(scored.sum()))
    # a non-learned predictor scored on the same log has exactly the same window
    log["pred_fallback"][:] = False
    assert analyse_race(track, log, 0.1, 1.0, (0.0, 2.0))["scored"] == analysis["scored"]


def test_perfect_predictions_have_zero_error(track):
    analysis = analyse_race(track, hand_built_log(track, 0.0, 0.0), 0.1, 1.0, (0.0, 2.0))
    assert analysis["mse_lon"] < 1e-10 and analysis["mse_lat"] < 1e-10
    assert analysis["inside_1"].all()


def test_the_unseen_band_needs_the_cooperative_term_active(track):
    gap = np.array([-0.5, 0.0, 1.0, 2.0, 2.5, 3.5])
    assert list(band_mask(gap, (0.0, 2.0))) == [False, True, True, True, False, False]
    assert list(band_mask(gap, (0.0, 2.0), (-500.0, 1.5))) == [False, True, True, False, False, False]
    assert not band_mask(gap, (0.0, 2.0), (0.0, 3.5)).any()  # no term at all (passive)
    log = hand_built_log(track)
    within = analyse_race(track, log, 0.1, 1.0, (0.0, 2.0), blocking=(-500.0, 3.5))
    assert within["band"] == analyse_race(track, log, 0.1, 1.0, (0.0, 2.0))["band"]
    assert analyse_race(track, log, 0.1, 1.0, (0.0, 2.0), blocking=(-500.0, 0.5))["band"] == 0


def test_the_default_protocol(track):
    config = ExperimentConfig.from_yaml()
    assert config.profile == "realistic" and config.races_per_policy >= 30 and config.unseen.races >= 30
    jobs = race_jobs(config)
    table = [j for j in jobs if j.study == "table"]
    labels = [e.label for e in config.predictors]
    assert labels == ["nmpc", "cav", "dnn", "gpr", "dkl", "kmdkl"]
    assert len(table) == 6 * 2 * config.races_per_policy
    assert len([j for j in jobs if j.study == "unseen"]) == 4 * config.unseen.races
    held_out = [j for j in jobs if j.study == "open_loop"]
    assert len(held_out) == 3 * config.open_loop.races and {j.label for j in held_out} == {config.open_loop.reference}
    seeds = {p: sorted((j.policy, j.seed) for j in table if j.label == p) for p in labels}
    assert all(s == seeds["kmdkl"] for s in seeds.values())
    assert {j.policy for j in jobs if j.study == "unseen"} == {"cooperative"}
    assert all(j.profile == "realistic" for j in jobs)
    common = experiment.common_log_jobs(config, jobs)
    assert len(common) == len(held_out) + 2 * config.races_per_policy
    suite = [j for j in jobs if j.study == "suite"]
    opponents = [o.label for o in config.suite.opponents]
    assert len(opponents) >= 4 and len(suite) == 2 * len(opponents) * config.suite.races
    assert {j.opponent_name for j in suite} == set(opponents) and {j.label for j in suite} == {"kmdkl", "dkl"}
    switching = [j for j in suite if j.switches]
    assert switching and all(j.race_config().switches[0].policy == "cooperative" for j in switching[:1])
    trained = {policy_name(p) for p in config.policies}
    assert not trained & {j.opponent_name for j in suite if not j.switches}  # held out: none is a trained policy
    assert not {j.seed for j in suite} & {j.seed for j in jobs if j.study != "suite"}
    quick = ExperimentConfig.from_yaml(quick=True)
    assert quick.mode == "quick" and quick.laps == 1
    assert len(race_jobs(quick)) == 6 * 2 + 4 + 3 + 2 * len(opponents) + 3 * len(config.multi.grids)
    ideal = ExperimentConfig.from_yaml(quick=True, profile="ideal", races=2)
    assert ideal.profile == "ideal" and ideal.races_per_policy == 2 and ideal.unseen.races == 2
    assert race_jobs(ideal)[0].race_config().simulation.ideal


def test_the_multi_opponent_study_races_every_grid_on_its_own_seeds(tmp_path):
    config = ExperimentConfig.from_yaml()
    jobs = race_jobs(config)
    multi = [j for j in jobs if j.study == "multi"]
    grids = {grid.label: grid.opponents for grid in config.multi.grids}
    assert grids == {"aggressive+passive": ("aggressive", "passive"),
                     "aggressive+passive+cooperative": ("aggressive", "passive", "cooperative")}
    assert [e.label for e in config.multi.predictors] == ["kmdkl", "cav", "nmpc"] and config.multi.races >= 30
    assert len(multi) == 3 * 2 * config.multi.races and all(j.laps == 3 for j in multi)
    seeds = {}
    for job in multi:
        seeds.setdefault((job.label, job.opponent_name), []).append(job.seed)
    assert len(seeds) == 6 and len({tuple(s) for s in seeds.values()}) == 1  # every entry and grid, the same seeds
    others = {j.seed for j in jobs if j.study != "multi"}
    datasets = yaml.safe_load(experiment.config_path("datasets.yaml").read_text())["datasets"]
    others |= {d["seed"] + i for d in datasets.values() for i in range(d["races"])}
    assert not {j.seed for j in multi} & others
    race = next(j for j in multi if j.opponent_name == "aggressive+passive+cooperative").race_config()
    assert race.opponents == ("aggressive", "passive", "cooperative") and race.policy == "aggressive"
    assert multi[0].directory(tmp_path).relative_to(tmp_path).parts == ("races", "multi", "kmdkl",
                                                                        "aggressive+passive_00")
    assert experiment.protocol_identity(config)["multi"]["grids"][1]["opponents"] == list(grids[
        "aggressive+passive+cooperative"])
    quick = [j for j in race_jobs(ExperimentConfig.from_yaml(quick=True)) if j.study == "multi"]
    assert len(quick) == 3 * 2 and {j.index for j in quick} == {0} and {j.laps for j in quick} == {1}
    # races: 0 leaves it out, and the identity is what it was before the study
    off = ExperimentConfig.from_yaml(_write_config(tmp_path, lambda d: d["multi"].update(races=0)), races=4)
    assert not [j for j in race_jobs(off) if j.study == "multi"] and "multi" not in experiment.protocol_identity(off)


def test_bad_multi_opponent_grids_are_refused(tmp_path):
    def grids(value):
        return _write_config(tmp_path, lambda d: d["multi"].update(grids=value))

    for value, message in (([["aggressive", "reckless"]], r"multi: grids\[0\]: unknown OV policy 'reckless'"),
                           ([[]], r"multi: grids\[0\]: a grid needs at least one opponent"),
                           ([{"opponents": ["passive"], "label": "a/b"}], "label 'a/b'"),
                           ([{"opponents": ["passive"], "colour": "red"}], "unknown key"),
                           ([["passive", "aggressive"], {"opponents": ["passive", "aggressive"]}], "same name twice")):
        with pytest.raises(InputError, match=message):
            ExperimentConfig.from_yaml(grids(value))
    with pytest.raises(InputError, match="multi: predictors"):
        ExperimentConfig.from_yaml(_write_config(tmp_path, lambda d: d["multi"].update(predictors=["oracle"])))
    with pytest.raises(InputError, match="race counts and laps must be positive"):
        ExperimentConfig.from_yaml(_write_config(tmp_path, lambda d: d["multi"].update(laps=0)))


def test_the_calibration_study_races_kmdkl_calibrated_uncalibrated_and_inflated_on_the_table_seeds():
    config = ExperimentConfig.from_yaml(experiment.config_path("experiment_calibration.yaml"))
    default = ExperimentConfig.from_yaml()
    options = {entry.label: entry.options for entry in config.predictors}
    assert options == {"kmdkl": {}, "kmdkl-uncal": {"calibration": "none"},
                       "kmdkl-local": {"calibration_local_window": 0.5}}
    assert [e.label for e in config.unseen.predictors] == list(options) and config.statistics.compare == "kmdkl"
    jobs = race_jobs(config)
    seeds = {label: sorted((j.policy, j.seed) for j in jobs if j.study == "table" and j.label == label)
             for label in options}
    assert all(s == seeds["kmdkl"] for s in seeds.values())
    # the same races as the default protocol's KM-DKL column
    assert seeds["kmdkl"] == sorted((j.policy, j.seed) for j in race_jobs(default)
                                    if j.study == "table" and j.label == "kmdkl")
    local = next(j for j in jobs if j.label == "kmdkl-local")
    assert local.race_config().predictor_options == {"calibration_local_window": 0.5}


def test_an_entry_carries_the_evs_reaction_to_the_ood_flag_into_its_races(tmp_path):
    config = ExperimentConfig.from_yaml(experiment.config_path("experiment_ood.yaml"))
    reactions = {entry.label: entry.ood_reaction for entry in config.predictors}
    assert reactions == {"kmdkl": {}, "kmdkl-ood-k3": {"k_sigma": 3.0}, "kmdkl-ood-slow": {"speed_limit": 1.2}}
    by_label = {job.label: job.race_config() for job in race_jobs(config)}
    assert not by_label["kmdkl"].ood_reaction.active
    assert by_label["kmdkl-ood-k3"].ood_reaction.k_sigma == 3.0 and by_label["kmdkl-ood-k3"].ood_reaction.speed_limit is None
    assert by_label["kmdkl-ood-slow"].ood_reaction.speed_limit == 1.2
    # an entry without one keeps the identity it had before entries could carry one
    assert "ood_reaction" not in config.predictors[0].to_dict() and "ood_reaction" in config.predictors[1].to_dict()
    for bad, message in (({"k_sigma": -1.0}, "ood_reaction.k_sigma must be a positive number"),
                         ({"k_sigmaa": 3.0}, "unknown")):
        with pytest.raises(InputError, match=message):
            ExperimentConfig.from_yaml(_write_config(tmp_path, lambda d: d.update(
                predictors=["nmpc", "kmdkl", {"name": "kmdkl", "label": "kmdkl-r", "ood_reaction": bad}])))


def _write_config(tmp_path, edit):
    data = yaml.safe_load(experiment.config_path("experiment.yaml").read_text())
    edit(data)
    path = tmp_path / "experiment.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def test_predictor_entries_carry_labels_and_options(tmp_path):
    def edit(data):
        data["predictors"] = ["cav", {"name": "kmdkl", "label": "kmdkl-f", "options": {"sample_noise": False}},
                              "kmdkl"]
        data["unseen"]["predictors"] = ["kmdkl-f", "kmdkl"]
        data["open_loop"]["reference"] = "cav"
    config = ExperimentConfig.from_yaml(_write_config(tmp_path, edit), quick=True)
    entries = {e.label: e for e in config.predictors}
    assert entries["kmdkl-f"].name == "kmdkl" and entries["kmdkl-f"].options == {"sample_noise": False}
    assert config.unseen.predictors[0] is entries["kmdkl-f"]
    jobs = race_jobs(config)
    variant = [j for j in jobs if j.label == "kmdkl-f" and j.study == "table"][0]
    assert variant.directory(tmp_path).parent.name == "kmdkl-f"
    assert variant.race_config().predictor_options == {"sample_noise": False}
    assert variant.race_config().predictor == "kmdkl"


def test_bad_experiment_configs_are_refused(tmp_path):
    path = tmp_path / "bad.yaml"
    text = (experiment.config_path("experiment.yaml")).read_text()
    path.write_text(text.replace("predictors: [nmpc,", "predictors: [oracle,"))
    with pytest.raises(InputError, match="unknown predictor"):
        ExperimentConfig.from_yaml(path)
    path.write_text("predictors: [cav]\n")
    with pytest.raises(InputError, match=r"missing key\(s\) \['profile', 'policies'"):
        ExperimentConfig.from_yaml(path)
    path.write_text(text.replace("snapshots: 4", "snapshots: four"))
    with pytest.raises(InputError, match="snapshots must be an integer"):
        ExperimentConfig.from_yaml(path)
    path.write_text(text.replace("policies: [passive, aggressive]", "policies: [passive, reckless]"))
    with pytest.raises(InputError, match="unknown OV policy 'reckless'"):
        ExperimentConfig.from_yaml(path)
    path.write_text(text.replace("profile: realistic", "profile: dreamy"))
    with pytest.raises(InputError, match="unknown simulation profile 'dreamy'"):
        ExperimentConfig.from_yaml(path)
    bad_entries = [
        ({"name": "kmdkl", "label": "a/b"}, "label 'a/b'"),
        ({"name": "kmdkl", "options": {"flux": 1}}, "flux"),
        ({"label": "x"}, r"missing key\(s\) \['name'\]"),
        (3, "a predictor name or a mapping"),
    ]
    for entry, message in bad_entries:
        with pytest.raises(InputError, match=message):
            ExperimentConfig.from_yaml(_write_config(tmp_path, lambda d: d.update(predictors=["nmpc", entry])))
    with pytest.raises(InputError, match="same label twice"):
        ExperimentConfig.from_yaml(_write_config(tmp_path, lambda d: d.update(predictors=["nmpc", "cav", "cav"])))
    with pytest.raises(InputError, match="open_loop: reference 'gpr'"):
        ExperimentConfig.from_yaml(_write_config(tmp_path, lambda d: d.update(predictors=["nmpc", "kmdkl"]) or
                                                 d["open_loop"].update(reference="gpr")))
    with pytest.raises(InputError, match="--races must be at least 1"):
        ExperimentConfig.from_yaml(races=0)


def _policy_file(directory, name, edit=None):
    """A copy of the shipped aggressive policy as directory/name, changed by `edit(data)`."""
    data = yaml.safe_load(experiment.config_path("mpcc_opponent_aggressive.yaml").read_text())
    if edit:
        edit(data)
    path = directory / name
    path.write_text(yaml.safe_dump(data))
    return str(path)


def _experiment_with_policies(directory, policies):
    """config/experiment.yaml with its Table I `policies` replaced, written to directory."""
    return _write_config(directory, lambda data: data.update(policies=list(policies)))


def test_an_experiment_races_a_policy_file_under_its_name(tmp_path):
    policies = ["passive", _policy_file(tmp_path, "bold.yaml")]
    config = ExperimentConfig.from_yaml(_experiment_with_policies(tmp_path, policies))
    directories = {job.directory(tmp_path).name for job in race_jobs(config) if job.study == "table"}
    assert "bold_00" in directories and "passive_00" in directories


def test_an_experiment_refuses_a_bad_policy_file_before_racing(tmp_path):
    broken = _policy_file(tmp_path, "broken.yaml", lambda data: data["obstacle"].update(disks="four"))
    with pytest.raises(InputError) as error:
        ExperimentConfig.from_yaml(_experiment_with_policies(tmp_path, [broken]))
    assert broken in str(error.value) and "obstacle: disks must be an integer" in str(error.value)
    twin = _policy_file(tmp_path, "aggressive.yaml")
    with pytest.raises(InputError, match="same name twice"):
        ExperimentConfig.from_yaml(_experiment_with_policies(tmp_path, ["aggressive", twin]))


def test_a_results_directory_of_another_protocol_is_refused(tmp_path):
    config = ExperimentConfig.from_yaml(quick=True)
    experiment.check_protocol(config, tmp_path)
    recorded = json.loads((tmp_path / "protocol.json").read_text())
    assert recorded["protocol_version"] == experiment.PROTOCOL_VERSION and recorded["profile"] == "realistic"
    assert recorded["package_version"] == VERSION  # the release (and commit) that started the run ...
    experiment.check_protocol(config, tmp_path)  # the same protocol: accepted
    (tmp_path / "protocol.json").write_text(json.dumps(dict(recorded, package_version="0.2.0", commit="abc")))
    experiment.check_protocol(config, tmp_path)  # ... is recorded, not compared: later code may resume it
    (tmp_path / "protocol.json").write_text(json.dumps(recorded))
    more = ExperimentConfig.from_yaml(quick=True, races=3)
    experiment.check_protocol(more, tmp_path)  # more races of the same protocol: accepted
    with pytest.raises(InputError, match="another configuration \\(profile differs\\)"):
        experiment.check_protocol(ExperimentConfig.from_yaml(quick=True, profile="ideal"), tmp_path)
    (tmp_path / "protocol.json").write_text(json.dumps(dict(recorded, protocol_version=1)))
    with pytest.raises(InputError, match="protocol version 1"):
        experiment.check_protocol(config, tmp_path)
    old = tmp_path / "old"
    (old / "races" / "table").mkdir(parents=True)
    with pytest.raises(InputError, match="no protocol.json"):
        experiment.check_protocol(config, old)


def test_finished_races_are_not_run_again(tmp_path, monkeypatch):
    config = ExperimentConfig.from_yaml(quick=True)
    experiment.check_protocol(config, tmp_path)
    jobs = race_jobs(config)
    done = jobs[0].directory(tmp_path)
    done.mkdir(parents=True)
    (done / "result.json").write_text(json.dumps({}))
    jobs[1].directory(tmp_path).with_name(jobs[1].directory(tmp_path).name + ".partial").mkdir(parents=True)
    submitted = []

    def fake_tasks(function, items, workers, description, progress, scheduler=None):
        submitted.extend(items)
        return iter(())

    monkeypatch.setattr("kmdkl_racing.apps.parallel.run_tasks", fake_tasks)
    experiment.run_races(config, tmp_path, progress=False)
    assert jobs[0] not in submitted and jobs[1] in submitted and len(submitted) == len(jobs) - 1


def test_a_job_writes_its_race_only_when_complete(tmp_path):
    job = RaceJob("table", ENTRY, "passive", 0, 1000, 1, profile="realistic", max_duration=1.0)
    finished_job, result = experiment.run_job((job, tmp_path))
    directory = job.directory(tmp_path)
    assert finished_job == job and (directory / "result.json").is_file() and (directory / "log.npz").is_file()
    assert not directory.with_name(directory.name + ".partial").exists()
    assert result.duration_s == pytest.approx(1.0, abs=0.06) and result.profile == "realistic"


@pytest.mark.slow
def statistics_families(results: dict) -> dict:
    return results["statistics"]["families"]


def test_quick_evaluation_produces_a_complete_report(tmp_path):
    from kmdkl_racing.cli import main

    assert main(["evaluate", "--quick", "--max-duration", "3", "--out", str(tmp_path)]) == 0
    report = (tmp_path / "report.md").read_text()
    for heading in ("## Scoring rule", "## Prediction accuracy: open loop on common logs", "## Table I in closed loop",
                    "## Unseen (cooperative) policy", "## Paired comparisons", "## Calibration"):
        assert heading in report
    header = next(line for line in report.splitlines() if line.startswith("|  | NMPC(GT)"))
    assert header.split(" | ")[1:] == ["NMPC(GT)", "CAV", "DNN", "GPR", "DKL", "KM-DKL |"]
    results = json.loads((tmp_path / "results.json").read_text())
    assert results["profile"] == "realistic" and results["protocol_version"] == experiment.PROTOCOL_VERSION
    assert set(results["table"]) == {"nmpc", "cav", "dnn", "gpr", "dkl", "kmdkl"}
    assert set(results["unseen"]) == {"dkl", "kmdkl", "gpr", "dnn"}
    assert len(results["races"]) == 19 + 8 + 6
    # more than one opponent: both grids of every entry, per OV its coverage, its own Holm family
    assert "## More than one opponent" in report
    assert "| aggressive+passive+cooperative: ov3 (cooperative): 1σ / 2σ coverage at step 12" in report
    assert set(results["multi"]) == {"kmdkl", "cav", "nmpc"}
    grid = results["multi"]["kmdkl"]["aggressive+passive+cooperative"]
    assert grid["races"] == 1 and [o["car"] for o in grid["opponents"]] == ["ov", "ov2", "ov3"]
    assert set(results["comparisons"]["multi"]) == {"cav", "nmpc"} and "multi" in statistics_families(results)
    multi_races = [race for race in results["races"] if race["study"] == "multi"]
    assert all(len(race["opponent_scores"]) == len(race["result"]["opponents"]) for race in multi_races)
    # the suite: every opponent of both entries, a switching one with its switch, its own Holm family
    assert "## Unseen-opponent suite" in report and "| late_blocker: 1σ / 2σ coverage in the band" in report
    assert set(results["suite"]) == {"kmdkl", "dkl"}
    assert set(results["suite"]["kmdkl"]) == {"cooperative", "fast", "late_blocker", "aggressive_to_cooperative"}
    switched = results["suite"]["kmdkl"]["aggressive_to_cooperative"]
    assert "switches" not in switched  # a 3 s race ends before the switch at 15 s
    assert set(results["comparisons"]["suite"]) == {"dkl"}
    assert set(results["comparisons"]["suite"]["dkl"]) == {"nll_band", "coverage_2sigma_band"}
    assert "suite" in statistics_families(results)  # its own Holm family (sized by the finite p-values)
    for group in results["open_loop"]["groups"].values():  # identical windows for every predictor
        for window in ("band", "all"):
            counts = {row["windows"] for row in group[window]["predictors"].values()}
            assert counts == {group[window]["windows"]}
    assert results["open_loop"]["groups"]["trained"]["all"]["windows"] > 0
    # the variants are replayed on the same windows beside Table I's entries, and calibration shows in them
    replayed = results["open_loop"]["groups"]["trained"]["all"]["predictors"]
    assert set(replayed) == set(results["table"]) | {"kmdkl-uncal", "dkl-uncal", "gpr-uncal", "dnn-uncal",
                                                       "kmdkl-q50", "kmdkl-q100"}
    assert replayed["kmdkl"]["nll_last"]["value"] != replayed["kmdkl-uncal"]["nll_last"]["value"]
    assert "kmdkl-uncal" in report and "kmdkl-q100" in report
    cell = results["table"]["kmdkl"]["overtaking_rate"]
    assert set(cell) == {"value", "low", "high", "n"} and cell["n"] == 2
    assert set(results["comparisons"]["table"]) == {"nmpc", "cav", "dnn", "gpr", "dkl"}
    # the paired test and its correction are recorded, every comparison has its raw and adjusted p
    statistics = results["statistics"]
    assert statistics["correction"] == "holm" and statistics["permutations"] == 9999
    assert statistics["families"]["table"] == 5 * 5 and statistics["families"]["unseen"] == 3 * 2
    assert statistics["families"]["open_loop.trained.band"] == 11 * 5
    for metrics in results["comparisons"]["table"].values():
        for value in metrics.values():
            assert value["family"] == "table" and value["p_holm"] >= value["p"] > 0.0
    assert "Holm-adjusted" in report and "Wilcoxon" not in report
    assert all("band_unscored" in race["scores"] for race in results["races"])
    # every race's cars drove through their control loops, whose counts the report sums per entry
    assert all(race["result"]["schema_version"] == 2 and set(race["result"]["solver"]) == {"ev"} | {
        opponent["car"] for opponent in race["result"]["opponents"]} for race in results["races"])
    assert {len(race["result"]["opponents"]) for race in results["races"] if race["study"] != "multi"} == {1}
    loops = report[report.index("The cars' control loops"):]
    solves = sum(race["result"]["solver"]["ev"]["solves"] for race in results["races"]
                 if race["study"] == "table" and race["label"] == "kmdkl")
    assert "| KM-DKL | EV | %d |" % solves in loops
    for figure in ("nll_unseen.png", "calibration.png"):
        assert (tmp_path / figure).stat().st_size > 10000


def test_a_horizon_ending_a_rounding_error_past_the_log_is_scored(track):
    """The window admits a horizon ending up to 1e-9 s past the log (times are float sums): its
    truth is looked up at the log's end, so the race keeps its MSE (it was NaN, null in results.json)."""
    log = hand_built_log(track)
    k = int(np.flatnonzero(np.isclose(log["pred_t"], 3.8))[0])  # EV 1 m behind: in the band
    end = log["pred_t"][k] + 0.1 * 12
    rows = log["t"] <= 5.0 + 1e-9
    for key in ("t", "ov_frenet", "ev_frenet", "ov_state"):
        log[key] = log[key][rows]
    log["t"][-1] = end - 2e-13  # how the committed races ended: 1e-13 s short of the last horizon
    assert np.isnan(metrics.actual_frenet_at(track, [end], log["t"], log["ov_frenet"])).all()  # the trap
    analysis = analyse_race(track, log, 0.1, 1.0, (0.0, 2.0))
    assert analysis["in_band"][-1] and analysis["scored"] == k - 10 + 1  # scored from t = 1.0 to 3.8
    assert analysis["mse_lon"] == pytest.approx(0.04, abs=1e-6)
    assert analysis["mse_lat"] == pytest.approx(0.01, abs=1e-6)
    assert analysis["band_unscored"] == {"truth": 0, "prediction": 0}


def _record(analysis, policy="passive"):
    """results.json's record of a race that overtook once, cleanly; its RaceResult joins `analysis`."""
    timing = {"mean": None, "p50": None, "p99": None, "max": None}
    analysis["race"] = RaceResult(
        policy=policy, predictor="kmdkl", seed=0, laps=1, end_reason="laps", laps_completed=1, ov_laps_completed=1,
        overtakes=1, overtake_times=[5.0], collisions_minor=0, collisions_major=0, ev_left_track=False,
        ov_left_track=False, solve_time_ms=timing, ov_solve_time_ms=timing, ev_fallback_rate=0.0, ov_fallback_rate=0.0,
        prediction_time_ms=timing, predictions=0, predictor_fallbacks=0, duration_s=10.0)
    return {"policy": policy, "scores": race_scalars(analysis), "result": analysis["race"].to_dict(collisions=False),
            "collisions": []}


def test_a_band_race_without_a_score_is_counted_with_its_reason(track):
    good = analyse_race(track, hand_built_log(track), 0.1, 1.0, (0.0, 2.0))
    log = hand_built_log(track)
    log["pred_frenet_mean"][20, -1, 0] = np.nan  # one band prediction (t = 2.0) with no finite mean
    bad = analyse_race(track, log, 0.1, 1.0, (0.0, 2.0))
    assert np.isnan(bad["mse_lon"]) and bad["band_unscored"] == {"truth": 0, "prediction": 1}
    assert np.isfinite(bad["nll"]).all()  # the NLL (Cartesian mean) still has a value, as in the committed runs
    bootstrap = summary.Bootstrap(resamples=200)
    cells = json_ready(summary.table_cells([(_record(good), good), (_record(bad), bad)], bootstrap))
    assert cells["races_with_band"] == 2 and cells["mse_lon"]["n"] == 1  # left out of the MSE cell ...
    assert cells["races_band_unscored"] == 1 and cells["band_unscored_reasons"] == {"truth": 0, "prediction": 1}
    results = {"config": {"predictors": [{"label": "kmdkl"}]}, "table": {"kmdkl": cells}}
    text = tables.table_markdown(results)  # ... and counted in the table, with the reason
    assert "| Band races without an MSE (left out of the MSE cells) | 1 |" in text
    assert "KM-DKL 1" in text and UNSCORED["prediction"] in text
    # an older results file has no count: the band races its MSE cells lack, and the cause found since
    old = {k: v for k, v in cells.items() if k not in ("races_band_unscored", "band_unscored_reasons")}
    old_text = tables.table_markdown({"config": results["config"], "table": {"kmdkl": old}})
    assert "| Band races without an MSE (left out of the MSE cells) | 1 |" in old_text
    assert "predates the recorded reason" in old_text and "clips the look-up" in old_text


def _multi_pair(label, seed, final_position, collisions=(), laps_completed=2, inside_2=(8, 10)):
    """A 2-lap race of the EV against OVs aggressive (ov) and passive (ov2), started last: its record
    and analysis, with `inside_2` (inside, scored) of the EV's step-12 2-sigma sets of the first OV."""
    timing = {"mean": None, "p50": None, "p99": None, "max": None}
    episodes = [{"cars": list(cars), "severity": severity} for cars, severity in collisions]

    def with_ev(car, severity):
        return sum(1 for cars, kind in collisions if set(cars) == {"ev", car} and kind == severity)

    opponents = [OpponentResult(car=car, policy=policy, collisions_major=with_ev(car, "major"),
                                collisions_minor=with_ev(car, "minor"), overtaken=int(final_position <= 3 - k),
                                laps_completed=2, left_track=False, driver=None, predictions=40,
                                predictor_fallbacks=0, prediction_coverage_1sigma=None,
                                prediction_coverage_2sigma=None, prediction_coverage_band_2sigma=None)
                 for k, (car, policy) in enumerate((("ov", "aggressive"), ("ov2", "passive")), start=1)]
    race = RaceResult(
        policy="aggressive", predictor=label, seed=seed, laps=2,
        end_reason="major_collision" if any(kind == "major" for _, kind in collisions) else "laps",
        laps_completed=laps_completed, ov_laps_completed=2, overtakes=sum(o.overtaken for o in opponents),
        overtake_times=[], collisions_minor=sum(1 for _, kind in collisions if kind == "minor"),
        collisions_major=sum(1 for _, kind in collisions if kind == "major"), ev_left_track=False,
        ov_left_track=False, solve_time_ms=timing, ov_solve_time_ms=timing, ev_fallback_rate=0.0,
        ov_fallback_rate=0.0, prediction_time_ms=timing, predictions=80, predictor_fallbacks=0, duration_s=30.0,
        collisions=episodes, start={"ev": {"progress": 0.0}, "ov": {"progress": 1.0}, "ov2": {"progress": 2.5}},
        opponents=opponents, ev_final_position=final_position)
    scores = [{"predictions": 40, "scored": n, "inside_1": np.zeros((n, 12), bool),
               "inside_2": np.arange(n)[:, None].repeat(12, axis=1) < i} for i, n in (inside_2, (10, 10))]
    return {"policy": "aggressive+passive", "seed": seed}, {"race": race, "opponents": scores}


def test_the_multi_opponent_summary_of_hand_built_races():
    kmdkl = [_multi_pair("kmdkl", 0, 1), _multi_pair("kmdkl", 1, 3, [(("ev", "ov"), "major")], 1, (15, 30))]
    cav = [_multi_pair("cav", 0, 2, [(("ev", "ov2"), "minor")]), _multi_pair("cav", 1, 3, [(("ov", "ov2"), "major")], 1)]
    assert summary.start_position(kmdkl[0][1]["race"]) == 3
    bootstrap = summary.Bootstrap(resamples=200)
    cells = json_ready(summary.multi_cells(kmdkl, bootstrap))
    assert cells["races"] == 2 and cells["races_ended_by_ov_collision"] == 0
    assert cells["clean_finish_rate"]["value"] == 0.5 and cells["position_gain_rate"]["value"] == 0.5
    assert cells["positions_gained"]["value"] == 1.0 and cells["overtakes_per_race"]["value"] == 1.0
    assert cells["major_collisions_per_race"]["value"] == 0.5 and cells["minor_collisions_per_race"]["value"] == 0.0
    first, second = cells["opponents"]
    assert (first["car"], first["policy"], second["car"]) == ("ov", "aggressive", "ov2")
    assert first["coverage_2sigma_last"]["value"] == pytest.approx(23 / 40)  # pooled over the scored predictions
    assert first["scored"] == 40 and second["coverage_2sigma_last"]["value"] == 1.0
    assert first["major_collisions_per_race"]["value"] == 0.5 and second["major_collisions_per_race"]["value"] == 0.0
    assert first["coverage_1sigma_last"]["value"] == 0.0 and set(first["coverage_1sigma_last"]) == {"value", "low",
                                                                                                     "high", "n"}
    theirs = json_ready(summary.multi_cells(cav, bootstrap))
    assert theirs["races_ended_by_ov_collision"] == 1 and theirs["clean_finish_rate"]["value"] == 0.5
    assert theirs["minor_collisions_per_race"]["value"] == 0.5 and theirs["major_collisions_per_race"]["value"] == 0.0
    # KM-DKL against CAV on the same grids and seeds: one Holm family of its own
    families = {}
    compared = summary.multi_comparisons({"kmdkl": kmdkl, "cav": cav}, "kmdkl", bootstrap, summary.SignFlip(
        permutations=99), families)
    assert set(compared) == {"cav"} and set(compared["cav"]) == set(summary.MULTI_METRICS)
    assert compared["cav"]["positions_gained"]["difference"] == pytest.approx(0.5)
    assert compared["cav"]["positions_gained"]["n"] == 2 and families == {"multi": 6}
    assert all(value["family"] == "multi" for value in compared["cav"].values())
    results = json_ready({"config": {"multi": {"predictors": [{"label": "kmdkl"}, {"label": "cav"}],
                                               "grids": [{"label": "aggressive+passive"}]}},
                          "multi": {"kmdkl": {"aggressive+passive": cells}, "cav": {"aggressive+passive": theirs}}})
    text = tables.multi_markdown(results)
    assert text.splitlines()[0] == "|  | KM-DKL | CAV |"
    assert "| aggressive+passive: laps completed, no major collision | 0.50 [" in text
    assert "| aggressive+passive: ov (aggressive): 1σ / 2σ coverage at step 12 (nominal 0.39 / 0.86) | 0.00 [0.00," \
           " 0.00] / 0.57 [" in text
    assert "| aggressive+passive: races (ended by a collision between OVs) | 2 (0) | 2 (1) |" in text
    # a results file made before the study (and the suite) has no such table
    older = json.loads((Path(__file__).parent / "data" / "quick_results.json").read_text())
    assert "multi" not in older["config"] and tables.multi_markdown(older) == "" and tables.suite_markdown(older) == ""
