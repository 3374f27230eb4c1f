"""The ROS race's monitor: start on the first plans, laps, overtakes, collisions, rates."""
import numpy as np
import pytest

from kmdkl_racing.sim.monitor import RaceMonitor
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
    assert len(monitor.overtakes.overtakes) == 1 and monitor.overtakes.overtakes[0] == pytest.approx(13.35, abs=0.06)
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
    assert monitor.overtakes.overtakes == []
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
