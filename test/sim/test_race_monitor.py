"""The ROS race's monitor: start on the first plans, laps, overtakes, collisions, rates."""
import json
from pathlib import Path

import numpy as np
import pytest

from kmdkl_racing.ros import topics
from kmdkl_racing.session.plot import plot_race
from kmdkl_racing.session.result import RaceResult
from kmdkl_racing.session.scores import prediction_scores
from kmdkl_racing.sim.monitor import HEAD_TO_HEAD, RaceMonitor
from kmdkl_racing.vehicle_state import EV, OV


def drive(monitor, track, t0, t1, ev_speed, ov_speed, ev_s0, ov_s0, dt=0.05):
    for t in np.arange(t0, t1, dt):
        for car, speed, s0 in ((OV, ov_speed, ov_s0), (EV, ev_speed, ev_s0)):
            s = s0 + speed * (t - t0)
            x, y, psi = track.to_cartesian(track.wrap(s), 0.0, 0.0)
            monitor.add_truth(car, t, [float(x), float(y), float(psi), speed, 0, 0], float(track.wrap(s)), 0.0,
                              int(s // track.length))
        if round(t / dt) % 1 == 0:
            for car in (EV, OV):
                monitor.add_plan(car, t, 0.01)
                monitor.add_command(car, False)
        if round(t / dt) % 2 == 0:
            monitor.add_prediction(t, 0.004, False)


def test_nothing_counts_before_both_cars_plan(track):
    monitor = RaceMonitor(track, laps=1)
    monitor.add_truth(EV, 0.0, np.zeros(6), 0.0, 0.0, 0)
    monitor.add_plan(EV, 0.0, 0.01)
    monitor.add_truth(EV, 0.1, np.zeros(6), 0.0, 0.0, 0)
    assert not monitor.racing and monitor.duration == 0.0 and not monitor.states[EV]
    monitor.add_plan(OV, 0.1, 0.01)
    assert monitor.racing


def test_a_lap_with_an_overtake_and_a_major_collision(track):
    monitor = RaceMonitor(track, laps=1, labels={"policy": "passive", "predictor": "cav", "seed": 3})
    monitor.add_plan(EV, 10.0, 0.01)
    monitor.add_plan(OV, 10.0, 0.01)
    drive(monitor, track, 10.0, 18.0, 1.8, 1.2, 0.0, 2.0)  # EV catches up 0.6 m/s: passes at t = 13.33
    assert monitor.finished() is None
    passes = monitor.overtakes[OV].overtakes
    assert len(passes) == 1 and passes[0] == pytest.approx(13.35, abs=0.06)
    drive(monitor, track, 18.0, 22.0, 1.8, 1.2, 8.0 * 1.8, 2.0 + 8.0 * 1.2)
    assert monitor.finished() == "laps"
    monitor.add_collision(0, 12.0, ["ego", "opp"], "minor", [], 1.0, 0.0)
    monitor.add_collision(1, 20.0, ["ego", "opp"], "minor", [], 2.0, 0.0)
    monitor.add_collision(1, 20.0, ["ego", "opp"], "major", ["depth"], 2.0, 0.0)
    result = monitor.result(monitor.finished())
    assert result["collisions_minor"] == 1 and result["collisions_major"] == 1 and result["overtakes"] == 1
    assert result["laps_completed"] == 1 and result["policy"] == "passive" and not result["ev_left_track"]
    assert result["rates_hz"]["ev_plan"] == pytest.approx(20.0, rel=0.02)
    assert result["rates_hz"]["prediction"] == pytest.approx(10.0, rel=0.05)
    log = monitor.log()
    assert log["collision_major"].tolist() == [False, True] and log["overtake_xy"].shape == (1, 2)
    assert RaceMonitor(track, laps=5, stop_on_major=True).finished() is None


def test_a_car_far_behind_is_not_counted_ahead(track):
    """Progress is unwrapped: an EV that drops 10 m behind (more than half a lap) stays behind."""
    monitor = RaceMonitor(track, laps=3, overtake_hold=0.5)
    monitor.add_plan(EV, 0.0, 0.01)
    monitor.add_plan(OV, 0.0, 0.01)
    drive(monitor, track, 0.0, 12.0, 0.7, 1.6, track.length - 0.5, 0.5)  # starts 1 m behind across the lap line
    assert monitor.overtakes[OV].overtakes == []
    assert monitor.progress[OV] - monitor.progress[EV] > track.length / 2


def test_commands_before_the_race_do_not_count(track):
    monitor = RaceMonitor(track, laps=1)
    monitor.add_command(EV, True)
    monitor.add_plan(EV, 0.0, 0.01)
    monitor.add_plan(OV, 0.0, 0.01)
    monitor.add_command(EV, False)
    monitor.add_command(EV, True)
    assert monitor.plan_fallbacks[EV] == 1


def test_the_result_counts_the_computations_that_overran_their_period(track):
    monitor = RaceMonitor(track, laps=1)
    for step, solve in enumerate((0.01, 0.07, 0.02, 0.06)):
        for car in (EV, OV):
            monitor.add_plan(car, 0.05 * step, solve if car == EV else 0.01)
        monitor.add_prediction(0.05 * step, 0.12 if step == 3 else 0.005, False)
    assert "missed_periods" not in monitor.result("laps")
    missed = monitor.result("laps", periods={"mpcc": 0.05, "prediction": 0.1})["missed_periods"]
    assert missed["ev_mpcc"]["count"] == 2 and missed["ov_mpcc"]["count"] == 0
    assert missed["prediction"]["count"] == 1 and missed["prediction"]["max_excess_ms"] == pytest.approx(20.0)


def test_the_race_can_end_at_the_first_pass_and_keeps_what_the_ev_was_given(track):
    monitor = RaceMonitor(track, laps=3, until_overtakes=1)
    monitor.add_plan(EV, 10.0, 0.01)
    monitor.add_plan(OV, 10.0, 0.01)
    drive(monitor, track, 10.0, 13.0, 1.8, 1.2, 0.0, 2.0)
    assert monitor.finished() is None  # the EV is still behind
    mean, cov = np.zeros((12, 2)), np.tile(np.eye(2) * 0.01, (12, 1, 1))
    monitor.add_prediction(13.0, 0.004, False, xy_mean=mean, xy_cov=cov, one_sigma_scale=np.full(12, 0.8))
    monitor.add_plan(EV, 13.0, 0.01, xy=np.ones((13, 6)))
    drive(monitor, track, 13.0, 15.0, 1.8, 1.2, 3.0 * 1.8, 2.0 + 3.0 * 1.2)  # passes at 13.33, held 1 s
    assert monitor.finished() == "overtake" and monitor.laps_done[EV] == 0
    log = monitor.log()
    assert log["overtake_t"][0] == pytest.approx(13.35, abs=0.06)
    assert log["pred_xy_mean"].shape == (1, 12, 2) and log["pred_xy_cov"].shape == (1, 12, 2, 2)
    assert log["pred_one_sigma_scale"][0, 0] == 0.8 and log["pred_t"].tolist() == [13.0]
    assert log["ev_plan_t"].tolist() == [13.0] and log["ev_plan_xy"][0].shape == (13, 2)
    assert len(log["ev_t"]) == len(log["ev_state"]) and len(log["ov_t"]) == len(log["ov_state"])
    assert RaceMonitor(track, laps=3).finished() is None  # until_overtakes 0: the laps decide


ONE_OPPONENT_RESULT = Path(__file__).with_name("race_monitor_one_opponent_result.json")


def head_to_head_race(track):
    """A synthetic ROS race of one OV: the EV passes it and completes its lap; solve and prediction
    times that overrun now and then, fallbacks, predictions with their ellipses, a minor and a major
    collision."""
    monitor = RaceMonitor(track, laps=1, labels={"policy": "aggressive", "predictor": "kmdkl", "seed": 4,
                                                 "runner": "roslaunch"})
    dt = 0.05
    for k in range(int(round(16.0 / dt))):
        t = 10.0 + k * dt
        for car, speed, s0 in ((OV, 1.2, 2.0), (EV, 1.8, 0.0)):
            s = s0 + speed * (t - 10.0)
            x, y, psi = track.to_cartesian(track.wrap(s), 0.0, 0.0)
            monitor.add_truth(car, t, [float(x), float(y), float(psi), speed, 0, 0], float(track.wrap(s)), 0.0,
                              int(s // track.length))
        for car in (EV, OV):
            solve = 0.01 + 0.001 * (k % 7) + (0.05 if car == EV and k % 40 == 0 else 0.0)
            monitor.add_plan(car, t, solve, np.full((3, 2), float(k)) if car == EV else None)
            monitor.add_command(car, k % 25 == 0)
        if k % 2 == 0:
            monitor.add_prediction(t, 0.004 + 0.0001 * (k % 5), k % 10 == 0, xy_mean=np.full((4, 2), float(k)),
                                   xy_cov=np.tile(np.eye(2) * 0.01, (4, 1, 1)), one_sigma_scale=np.full(4, 0.9))
        if monitor.finished():
            break
    monitor.add_collision(0, 12.0, ["ego", "opp"], "minor", [], 1.0, 0.5)
    monitor.add_collision(1, 13.0, ["ego", "opp"], "minor", [], 2.0, 0.5)
    monitor.add_collision(1, 13.0, ["ego", "opp"], "major", ["depth"], 2.0, 0.5)
    return monitor


def test_the_head_to_head_result_is_that_of_the_two_car_monitor(track):
    """The one-OV race's result.json: the keys and values the monitor wrote before it knew several
    OVs (race_monitor_one_opponent_result.json, written by it)."""
    monitor = head_to_head_race(track)
    result = json.loads(json.dumps(monitor.result(monitor.finished(), periods={"mpcc": 0.05, "prediction": 0.1})))
    opponents, position = result.pop("opponents"), result.pop("ev_final_position")
    assert result == json.loads(ONE_OPPONENT_RESULT.read_text())
    # and what the headless race adds for its one OV: its entry and the EV's place
    assert opponents == [{"car": "ov", "policy": "aggressive", "collisions_major": 1, "collisions_minor": 1,
                          "overtaken": 1, "laps_completed": 0, "left_track": False, "driver": None,
                          "predictions": 101, "predictor_fallbacks": 21, "prediction_coverage_1sigma": None,
                          "prediction_coverage_2sigma": None, "prediction_coverage_band_2sigma": None}]
    assert position == 1
    log = monitor.log()
    assert sorted(log) == ["collision_major", "collision_xy", "ev_plan_t", "ev_plan_xy", "ev_state", "ev_t",
                           "ov_state", "ov_t", "overtake_t", "overtake_xy", "pred_one_sigma_scale", "pred_t",
                           "pred_xy_cov", "pred_xy_mean"]
    assert log["ev_state"].shape == log["ov_state"].shape == (201, 6) and log["pred_xy_mean"].shape == (101, 4, 2)


# ---------------------------------------------------------------------- one EV and several OVs
OV2 = "ov2"
FIELD = {EV: (1.8, 0.0), OV: (1.2, 2.0), OV2: (1.7, 6.0)}  # role -> speed, progress at the start
LABELS = {"policy": "aggressive", "predictor": "kmdkl", "seed": 5, "runner": "roslaunch"}


def field_monitor(track, **settings):
    return RaceMonitor(track, laps=1, labels=LABELS, cars=("ego", "opp", "opp2"), policies=("aggressive", "passive"),
                       **settings)


def true_xy(track, car, t):
    """Where car `car` of FIELD is t s after the start."""
    speed, s0 = FIELD[car]
    x, y, _ = track.to_cartesian(track.wrap(s0 + speed * t), 0.0, 0.0)
    return float(x), float(y)


def race_field(monitor, track, t1, dt=0.05, offsets=None):
    """Every car of FIELD on the centreline at its speed from t = 0 to t1, every MPCC planning each
    period (the race starts at once); every other period the EV is given a prediction of each OV:
    its true future positions shifted by `offsets` (role -> m in x), step 0.1 s, every fifth one a
    CAV stand-in 3 m off."""
    offsets = offsets or {}
    for k in range(int(round(t1 / dt))):
        t = k * dt
        for car in FIELD:
            monitor.add_plan(car, t, 0.01)
            monitor.add_command(car, False)
        for car in (OV, OV2, EV):  # the EV's sample last: its lead over each OV of the same instant
            speed, s0 = FIELD[car]
            s = s0 + speed * t
            x, y, psi = track.to_cartesian(track.wrap(s), 0.0, 0.0)
            monitor.add_truth(car, t, [float(x), float(y), float(psi), speed, 0, 0], float(track.wrap(s)), 0.0,
                              int(s // track.length))
        if k % 2:
            continue
        for car in (OV, OV2):
            fallback = k % 10 == 0
            mean = np.array([true_xy(track, car, t + 0.1 * step) for step in range(1, 13)])
            mean[:, 0] += 3.0 if fallback else offsets.get(car, 0.0)
            monitor.add_prediction(t, 0.004, fallback, xy_mean=mean, xy_cov=np.tile(np.eye(2) * 0.01, (12, 1, 1)),
                                   car=car, dt=0.1)


def test_the_default_cars_are_the_ros_races():
    assert HEAD_TO_HEAD == topics.CARS


def test_the_race_starts_when_every_mpcc_has_planned(track):
    monitor = field_monitor(track)
    assert monitor.names == {EV: "ego", OV: "opp", OV2: "opp2"} and monitor.role_of("opp2") == OV2
    monitor.add_plan(EV, 0.0, 0.01)
    monitor.add_plan(OV, 0.0, 0.01)
    monitor.add_truth(OV2, 0.0, np.zeros(6), 0.0, 0.0, 0)
    assert not monitor.racing and not monitor.states[OV2] and monitor.duration == 0.0
    monitor.add_plan(OV2, 0.05, 0.01)
    monitor.add_truth(OV2, 0.1, np.zeros(6), 0.0, 0.0, 0)
    assert monitor.racing and len(monitor.states[OV2]) == 1


def test_overtakes_collisions_and_predictions_are_counted_per_opponent(track):
    monitor = field_monitor(track, scoring=prediction_scores)
    race_field(monitor, track, 10.5, offsets={OV2: 1.0})  # the EV passes the OV (at 3.3 s), not OV2
    assert monitor.finished() == "laps"
    monitor.add_collision(0, 2.0, ["ego", "opp"], "minor", [], 1.0, 0.0)
    monitor.add_collision(1, 4.0, ["opp", "opp2"], "minor", [], 2.0, 0.0)  # between OVs: in the totals only
    monitor.add_collision(2, 6.0, ["opp2", "ego"], "minor", [], 3.0, 0.0)
    monitor.add_collision(2, 6.0, ["opp2", "ego"], "major", ["depth"], 3.0, 0.0)
    result = monitor.result("laps", periods={"mpcc": 0.05, "prediction": 0.1})
    assert result["overtakes"] == 1 and result["overtake_times"][0] == pytest.approx(3.35, abs=0.06)
    assert result["collisions_minor"] == 2 and result["collisions_major"] == 1
    assert result["ev_final_position"] == 2  # OV2 (6 m ahead, 0.1 m/s slower) is still ahead
    assert result["policy"] == "aggressive" and result["predictions"] == 105 and result["predictor_fallbacks"] == 21
    assert set(result["missed_periods"]) == {"ev_mpcc", "ov_mpcc", "ov2_mpcc", "prediction", "ov2_prediction"}
    assert set(result["rates_hz"]) == {"ev_plan", "ov_plan", "ov2_plan", "prediction", "ov2_prediction"}
    assert result["rates_hz"]["ov2_prediction"] == pytest.approx(10.0)
    first, second = result["opponents"]
    assert (first["car"], first["policy"], first["overtaken"], first["collisions_minor"], first["collisions_major"]) \
        == ("ov", "aggressive", 1, 1, 0)
    assert (second["car"], second["policy"], second["overtaken"], second["collisions_minor"],
            second["collisions_major"]) == ("ov2", "passive", 0, 0, 1)
    assert first["predictions"] == second["predictions"] == 105 and second["predictor_fallbacks"] == 21
    # the OV predicted where it went: inside every ellipse, also while the EV was close behind it;
    # OV2 predicted 1 m off (10 sigma): never, and the EV never came within 2 m of it
    assert first["prediction_coverage_1sigma"] == first["prediction_coverage_2sigma"] == 1.0
    assert first["prediction_coverage_band_2sigma"] == 1.0
    assert second["prediction_coverage_1sigma"] == second["prediction_coverage_2sigma"] == 0.0
    assert second["prediction_coverage_band_2sigma"] is None
    assert first["laps_completed"] == 0 and not second["left_track"]
    parsed = RaceResult.from_dict(result, "the ROS race of two OVs")
    assert [entry.car for entry in parsed.opponents] == ["ov", "ov2"] and parsed.ev_final_position == 2
    assert "EV finished in position 2 of 3" in parsed.summary_line()


def test_an_overtake_of_each_opponent_counts_and_ends_a_race_until_two(track):
    monitor = field_monitor(track, until_overtakes=2)
    slow_ov2_field = dict(FIELD, **{OV2: (1.0, 4.0)})  # passed at 5 s
    for k in range(int(round(10.0 / 0.05))):
        t = k * 0.05
        for car, (speed, s0) in slow_ov2_field.items():
            monitor.add_plan(car, t, 0.01)
            s = s0 + speed * t
            monitor.add_truth(car, t, [0, 0, 0, speed, 0, 0], float(track.wrap(s)), 0.0, int(s // track.length))
        if monitor.finished():
            break
    assert monitor.finished() == "overtake" and t == pytest.approx(6.0, abs=0.06)
    assert [len(monitor.overtakes[car].overtakes) for car in (OV, OV2)] == [1, 1]
    result = monitor.result("overtake")
    assert result["overtakes"] == 2 and result["ev_final_position"] == 1
    assert result["overtake_times"] == sorted(result["overtake_times"])
    assert monitor.log()["overtake_car"].tolist() == ["ov", "ov2"]


def test_the_log_has_every_cars_path_and_race_png_draws_them(track, tmp_path):
    monitor = field_monitor(track)
    race_field(monitor, track, 4.0)
    log = monitor.log()
    for car in (EV, OV, OV2):
        assert log["%s_state" % car].shape == (80, 6) and len(log["%s_t" % car]) == 80
    assert log["pred_xy_mean"].shape == log["ov2_pred_xy_mean"].shape == (40, 12, 2)
    assert log["ov2_pred_xy_cov"].shape == (40, 12, 2, 2) and len(log["ov2_pred_t"]) == 40
    result = RaceResult.from_dict(monitor.result("time_limit"))
    assert plot_race(track, log, result, tmp_path / "race.png").stat().st_size > 0
