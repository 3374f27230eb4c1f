"""`make demo` prints the ROS race's result.json through the typed result: what race_monitor measures too."""
from kmdkl_racing.apps.demo import outcome_lines
from kmdkl_racing.session.result import RaceResult


def test_the_demo_prints_the_ros_race_with_its_rates_pace_and_missed_periods():
    timing = {"mean": 5.0, "p50": 4.0, "p99": 9.5, "max": 11.0}
    missed = {"count": 3, "fraction": 0.01, "max_excess_ms": 7.0}
    result = RaceResult.from_dict({
        "policy": "aggressive", "predictor": "kmdkl", "seed": 0, "laps": 1, "end_reason": "laps",
        "laps_completed": 1, "ov_laps_completed": 1, "overtakes": 0, "overtake_times": [], "collisions_minor": 1,
        "collisions_major": 0, "ev_left_track": False, "ov_left_track": False, "solve_time_ms": timing,
        "ov_solve_time_ms": timing, "ev_fallback_rate": 0.02, "ov_fallback_rate": 0.0, "prediction_time_ms": timing,
        "predictions": 120, "predictor_fallbacks": 4, "duration_s": 14.2, "schema_version": 2, "runner": "roslaunch",
        "rates_hz": {"ev_plan": 20.0, "ov_plan": 19.9, "prediction": None}, "real_time_factor": 0.98,
        "missed_periods": {"ev_mpcc": missed, "ov_mpcc": missed, "prediction": missed}}, "demo")
    lines = outcome_lines(result)
    assert lines[0] == "kmdkl EV vs aggressive OV: 1/1 lap(s) in 14.2 s of simulated time (laps)"
    assert "fallback rate 2.0%" in lines[2] and "(4 CAV fallbacks)" in lines[3]
    assert lines[4] == "rates (simulated time): EV plan 20.0 Hz, OV plan 19.9 Hz, prediction n/a Hz"
    assert "real-time factor achieved while racing: 0.98" in lines
    assert lines[-1].startswith("missed periods: EV MPCC 3 (1.0%, worst +7 ms)")
