"""`kmdkl-racing gate`: a candidate model against the baseline on held-out logs; a damaged
candidate fails with its reason, the baseline against itself passes."""
import json

import numpy as np
import pytest
import torch

from kmdkl_racing.apps.gate import compare, log_of, run_gate
from kmdkl_racing.apps.stats import Bootstrap, SignFlip
from kmdkl_racing.cli import main
from kmdkl_racing.data.dataset import RaceRecord, write_dataset
from kmdkl_racing.paths import config_path
from kmdkl_racing.prediction.storage import WEIGHTS_FILE, read_metadata, save_model

SHIPPED = config_path("models", "kmdkl")


def lapping_race(track, seed, samples=200, dt=0.05):
    """Both cars lap near the centreline at a smoothly varying speed, the EV about 1 m behind."""
    rng = np.random.default_rng(seed)
    t = np.arange(samples) * dt
    v_ov = 1.5 + 0.1 * np.sin(0.5 * t + rng.uniform(0, 6))
    s_ov = rng.uniform(0, track.length) + np.concatenate([[0.0], np.cumsum(v_ov[:-1] * dt)])
    s_ev = s_ov - 1.0 - 0.2 * np.sin(0.3 * t)
    e_ov, e_ev = 0.1 * np.sin(0.4 * t), 0.1 * np.cos(0.5 * t)

    def frenet(s, e, v):
        return np.column_stack([track.wrap(s), e, np.gradient(e, dt) / v, v])

    ev, ov = frenet(s_ev, e_ev, np.gradient(s_ev, dt)), frenet(s_ov, e_ov, v_ov)

    def cartesian(f):
        x, y, psi = track.to_cartesian(f[:, 0], f[:, 1], f[:, 2])
        return np.column_stack([x, y, psi, f[:, 3], np.zeros(samples), np.zeros(samples)])

    arrays = dict(t=t, ev_state=cartesian(ev), ov_state=cartesian(ov), ev_frenet=ev, ov_frenet=ov,
                  ev_lap=np.zeros(samples, int), ov_lap=np.zeros(samples, int))
    return RaceRecord(arrays, {"seed": seed})


@pytest.fixture(scope="module")
def logs(track, tmp_path_factory):
    root = tmp_path_factory.mktemp("gate_logs")
    return [str(write_dataset(root / name, [lapping_race(track, seed + i) for i in range(2)], dt=0.05, track=track,
                              policy=name)) for name, seed in (("first", 0), ("second", 100))]


def damaged(tmp_path, name, change):
    """A copy of the shipped KM-DKL model with its weights changed by `change(state)`."""
    metadata = read_metadata(SHIPPED)
    state = torch.load(SHIPPED / WEIGHTS_FILE, weights_only=True)
    change(state)
    save_model(tmp_path / name, state, {key: value for key, value in metadata.items()
                                        if key not in ("format", "weights_sha256", "id")})
    return tmp_path / name


def perturbed(state):
    generator = torch.Generator().manual_seed(0)
    for key, value in state.items():
        if key.startswith("encoder") and value.dtype.is_floating_point:
            state[key] = value + 0.5 * value.std() * torch.randn(value.shape, generator=generator)


def test_a_damaged_candidate_fails_the_gate_with_the_reason(track, logs, tmp_path, capsys):
    candidate = damaged(tmp_path, "perturbed", perturbed)
    out = tmp_path / "gate.json"
    code = main(["gate", "--baseline", str(SHIPPED), "--candidate", str(candidate), "--logs"] + logs
                + ["--block-s", "3", "--resamples", "500", "--out", str(out)])
    printed = capsys.readouterr().out
    assert code == 1
    document = json.loads(out.read_text())
    assert document["verdict"] == "fail" and document["failures"]
    assert document["candidate"]["id"] == read_metadata(candidate)["id"] != document["baseline"]["id"]
    assert [group["name"] for group in document["groups"]] == ["first", "second"]
    group = document["groups"][0]
    assert group["races_scored"] == 2 and group["blocks"] >= 4 and group["predictions"] > 100
    mse = group["metrics"]["mse"]
    assert mse["candidate"] > mse["baseline"] and mse["worse"] and mse["low"] > 0.0
    assert any("lon+lat MSE" in failure and "worse by" in failure for failure in document["failures"])
    assert "verdict: FAIL" in printed and "WORSE" in printed and "step-12 lon+lat MSE" in printed
    assert "rule" in document and document["settings"]["block_s"] == 3.0


def test_the_baseline_against_itself_passes(track, logs, tmp_path, capsys):
    code = main(["gate", "--baseline", str(SHIPPED), "--candidate", str(SHIPPED), "--logs", logs[0],
                 "--block-s", "3", "--resamples", "200", "--out", str(tmp_path / "same.json")])
    assert code == 0
    document = json.loads((tmp_path / "same.json").read_text())
    assert document["verdict"] == "pass" and document["failures"] == []
    for row in document["groups"][0]["metrics"].values():
        assert row["difference"] == 0.0 and not row["worse"] and not row["better"]
    assert "verdict: PASS" in capsys.readouterr().out


def test_a_candidate_with_non_finite_predictions_fails(track, logs, tmp_path):
    def poisoned(state):
        key = next(key for key in state if key.startswith("encoder") and key.endswith("weight"))
        state[key] = torch.full_like(state[key], float("nan"))

    document = run_gate(SHIPPED, damaged(tmp_path, "nan", poisoned), logs[:1], track, block_s=3.0, resamples=200)
    assert document["verdict"] == "fail"
    assert any("non-finite prediction" in failure for failure in document["failures"])


def test_too_few_blocks_is_a_failure_not_a_pass(track, logs, tmp_path):
    document = run_gate(SHIPPED, SHIPPED, logs[:1], track, block_s=1000.0, resamples=200)
    assert document["verdict"] == "fail" and "no interval" in document["failures"][0]


def test_the_coverage_is_judged_by_its_distance_from_nominal():
    base = {"count": np.full(20, 10.0), "inside_2": np.full(20, 8.6)}   # nominal
    wide = {"count": np.full(20, 10.0), "inside_2": np.full(20, 10.0)}  # covers everything: farther
    row = compare(base, wide, "coverage_2", Bootstrap(resamples=200), SignFlip(permutations=99), 0.0, 0.0)
    nominal = row["nominal"]
    assert row["difference"] > 0.0 and row["worse"]
    assert row["worse_by"] == pytest.approx((1.0 - nominal) - abs(0.86 - nominal))
    row = compare(wide, base, "coverage_2", Bootstrap(resamples=200), SignFlip(permutations=99), 0.0, 0.0)
    assert row["difference"] < 0.0 and row["better"] and not row["worse"]
    # a margin larger than the change lets it pass
    row = compare(base, wide, "coverage_2", Bootstrap(resamples=200), SignFlip(permutations=99), 0.0, 0.2)
    assert not row["worse"]


def test_a_dataset_race_becomes_a_replayable_log(track):
    race = lapping_race(track, 3, samples=60)
    log = log_of(track, race.arrays, 12, 0.1)
    assert log["ev_plan_frenet"].shape == (60, 14, 4) and np.all(np.isfinite(log["ev_plan_frenet"]))
    # the plan at a row is the EV's recorded future, step 0 being now
    np.testing.assert_allclose(log["ev_plan_frenet"][5, 0], race.arrays["ev_frenet"][5], atol=1e-9)
    np.testing.assert_allclose(log["ev_plan_frenet"][5, 1, 1], race.arrays["ev_frenet"][7, 1], atol=1e-9)


@pytest.mark.parametrize("arguments, message", [
    (["--logs", "{tmp}/none"], "is not a directory"),
    (["--logs", "{tmp}"], "dataset.json is missing"),
    (["--logs", "{log}", "--block-s", "0"], "--block-s must be a positive"),
    (["--logs", "{log}", "--confidence", "1.5"], "--confidence must be in"),
])
def test_bad_input_is_one_line(logs, tmp_path, capsys, arguments, message):
    values = {"tmp": str(tmp_path), "log": logs[0]}
    with pytest.raises(SystemExit) as exit_info:
        main(["gate", "--baseline", str(SHIPPED), "--candidate", str(SHIPPED)]
             + [argument.format(**values) for argument in arguments])
    assert exit_info.value.code == 2
    error = capsys.readouterr().err
    assert message in error and "Traceback" not in error and len(error.strip().splitlines()) == 1
    with pytest.raises(SystemExit):
        main(["gate", "--baseline", str(tmp_path / "nothing"), "--candidate", str(SHIPPED), "--logs", logs[0]])
    assert "does not exist" in capsys.readouterr().err
