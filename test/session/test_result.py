"""result.json's typed schema: every reader goes through RaceResult, which refuses what it does not know."""
import json

import pytest

from kmdkl_racing.session.result import REQUIRED, SCHEMA_VERSION, RaceResult


def minimal(**changes) -> dict:
    """The keys every race writes (a ROS race's subset), with plausible values."""
    timing = {"mean": 4.0, "p50": 3.5, "p99": 9.0, "max": 12.0}
    data = {"policy": "passive", "predictor": "kmdkl", "seed": 3, "laps": 1, "end_reason": "laps",
            "laps_completed": 1, "ov_laps_completed": 1, "overtakes": 1, "overtake_times": [12.5],
            "collisions_minor": 0, "collisions_major": 0, "ev_left_track": False, "ov_left_track": False,
            "solve_time_ms": timing, "ov_solve_time_ms": timing, "ev_fallback_rate": 0.01, "ov_fallback_rate": 0.0,
            "prediction_time_ms": timing, "predictions": 200, "predictor_fallbacks": 2, "duration_s": 21.0,
            "schema_version": SCHEMA_VERSION}
    data.update(changes)
    return data


def test_a_result_round_trips_through_its_json(tmp_path):
    solver = {"backend": "sqp", "converged": 3, "capped": 400, "qp_failed": 0, "rejected": 1, "fallback": 2,
              "solves": 406}
    result = RaceResult.from_dict(minimal(solver={"ev": solver}, collisions=[{"severity": "minor", "time": 3.0}]))
    result.write(tmp_path / "result.json")
    again = RaceResult.load(tmp_path / "result.json")
    assert again == result and again.solver["ev"]["rejected"] == 1 and again.collisions[0]["time"] == 3.0
    assert "collisions" not in result.to_dict(collisions=False)
    assert RaceResult.from_record({"result": result.to_dict(collisions=False), "collisions": result.collisions}) == result


def test_the_release_that_raced_is_optional_and_kept():
    assert RaceResult.from_dict(minimal()).package_version is None  # a result.json from before 0.3.0
    result = RaceResult.from_dict(minimal(package_version="0.3.0"))
    assert result.package_version == "0.3.0" and result.to_dict()["package_version"] == "0.3.0"


def test_a_result_without_a_version_is_schema_1_and_has_no_loops():
    data = minimal()
    del data["schema_version"]
    result = RaceResult.from_dict(data)
    assert result.schema_version == 1 and result.solver == {} and result.loop_lines() == []
    assert "solves" not in result.summary_line()


def test_unknown_missing_and_newer_keys_are_errors_naming_the_file(tmp_path):
    with pytest.raises(ValueError, match="x.json: unknown result key.*overtakess"):
        RaceResult.from_dict(minimal(overtakess=1), "x.json")
    data = minimal()
    del data["seed"]
    with pytest.raises(ValueError, match="missing: seed"):
        RaceResult.from_dict(data)
    with pytest.raises(ValueError, match="schema %d is newer" % (SCHEMA_VERSION + 1)):
        RaceResult.from_dict(minimal(schema_version=SCHEMA_VERSION + 1))
    (tmp_path / "broken.json").write_text("{")
    with pytest.raises(ValueError, match="broken.json: cannot read"):
        RaceResult.load(tmp_path / "broken.json")
    with pytest.raises(ValueError, match="a mapping"):
        RaceResult.from_dict(json.loads("[1]"))
    assert "seed" in REQUIRED and "solver" not in REQUIRED


def test_the_summary_line_says_the_loops_and_the_coverage():
    modes = {"fresh": 390, "unseen": 0, "stand_in": 10, "held": 0, "stopped": 0, "safe_stop": 2}
    solver = {"backend": "ipopt", "converged": 400, "capped": 0, "qp_failed": 0, "rejected": 0, "fallback": 2,
              "solves": 402}
    result = RaceResult.from_dict(minimal(supervisor={"ev": modes}, solver={"ev": solver},
                                          prediction_coverage_1sigma=0.4, prediction_coverage_2sigma=0.85,
                                          prediction_calibration={"mode": "online"}))
    line = result.summary_line()
    assert "(ipopt: 400 converged, 2 fallback)" in line and "coverage 1/2-sigma 0.40/0.85" in line
    assert "calibration online" in line
    assert result.loop_lines() == ["EV loop: fresh 390, stand_in 10, safe_stop 2 periods; ipopt solves: "
                                   "converged 400, fallback 2"]
