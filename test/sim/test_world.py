"""The world's bookkeeping: progress across the lap line, laps, track bounds, zero-order hold."""
import dataclasses

import numpy as np
import pytest

from kmdkl_racing.sim.overtake import OvertakeDetector
from kmdkl_racing.sim.world import World, WorldConfig


def place(track, s, e_lat=0.0, e_psi=0.0, v_lon=1.0):
    x, y, psi = track.to_cartesian(s, e_lat, e_psi)
    return np.array([float(x), float(y), float(psi), v_lon, 0.0, 0.0])


def follow_centreline(world, name, speed=1.5):
    """A plain lane keeper for these tests: curvature feed-forward plus e_lat/e_psi feedback."""
    s, e_lat, e_psi, v_lon = world.frenet(name)
    wheelbase = world.params.wheelbase
    steering = np.arctan(wheelbase * world.track.curvature(s)) - 1.5 * e_lat - 1.0 * e_psi
    world.set_command(name, (4.0 * (speed - v_lon), steering))


def test_progress_is_continuous_across_the_lap_line_and_laps_count_from_the_start(track, vehicle_params):
    world = World(track, vehicle_params)
    start = track.length - 1.0
    world.reset({"ev": place(track, start, v_lon=1.5)})
    crossed_line = False
    previous = world.progress("ev")
    while world.laps("ev") == 0:
        for _ in range(5):
            world.step()
        follow_centreline(world, "ev")
        assert 0.0 < world.progress("ev") - previous < 0.2
        previous = world.progress("ev")
        if world.frenet("ev")[0] < 1.0:
            crossed_line = True
            assert world.laps("ev") == 0  # crossing s = 0 is not a lap for a car that started before it
        assert world.time < 20.0
    assert crossed_line
    assert world.progress("ev") - start == pytest.approx(track.length, abs=0.1)
    assert not world.left_track("ev")


def test_cutting_across_an_arc_centre_gains_no_progress(track, vehicle_params):
    # The tight right-hander's centre is at (0, 3); a car driving straight through it from the
    # straight before it has Frenet s jumping by ~1.6 m in one step.
    world = World(track, vehicle_params)
    world.reset({"ev": np.array([0.3, 2.5, np.arctan2(0.5, -0.3), 1.0, 0.0, 0.0])})
    start = world.progress("ev")
    s_start = world.frenet("ev")[0]
    world.advance(1.2)
    assert world.left_track("ev")
    assert track.gap(world.frenet("ev")[0], s_start) > 1.8  # where the projection puts it
    assert world.progress("ev") - start < 1.2  # no more than it drove


def test_a_car_driving_off_the_edge_is_flagged_for_good(track, vehicle_params):
    world = World(track, vehicle_params)
    world.reset({"ev": place(track, 0.3, e_lat=0.6, e_psi=0.5, v_lon=1.0)})
    world.advance(0.2)
    assert not world.left_track("ev") and not world.off_track("ev")
    world.advance(0.6)
    assert world.off_track("ev") and world.left_track("ev")
    world.set_command("ev", (0.0, -0.435))
    world.advance(1.5)
    assert not world.off_track("ev")
    assert world.left_track("ev")


def test_commands_are_held_and_saturated(track, vehicle_params):
    world = World(track, vehicle_params, dataclasses.replace(WorldConfig.from_yaml(), dt=0.01))
    world.reset({"ev": place(track, 0.2, v_lon=1.0)})
    world.set_command("ev", (100.0, -2.0))
    np.testing.assert_allclose(world.command("ev"), [vehicle_params.max_force, -vehicle_params.max_steering])
    world.advance(0.2)
    assert world.steps == 20 and world.time == pytest.approx(0.2)
    np.testing.assert_allclose(world.command("ev"), [vehicle_params.max_force, -vehicle_params.max_steering])


def test_progress_must_match_the_position(track, vehicle_params):
    world = World(track, vehicle_params)
    world.reset({"ev": place(track, 1.0)}, progress={"ev": 1.0 - track.length})
    assert world.progress("ev") == pytest.approx(1.0 - track.length)
    with pytest.raises(ValueError, match="does not match"):
        world.reset({"ev": place(track, 1.0)}, progress={"ev": 2.0})


# ---------------------------------------------------------------- overtakes
def feed(detector, times, leads):
    return [t for t, lead in zip(times, leads) if detector.update(t, lead) is not None]


def test_overtake_counts_after_the_hold_and_is_dated_at_the_crossing():
    times = np.arange(0.0, 3.0, 0.05)
    leads = np.where(times < 1.0, -0.5, 0.3)
    detector = OvertakeDetector(hold=1.0)
    confirmed_at = feed(detector, times, leads)
    assert detector.overtakes == [pytest.approx(1.0)]
    assert confirmed_at == [pytest.approx(2.0)]


def test_falling_back_within_the_hold_is_no_overtake():
    times = np.arange(0.0, 3.0, 0.05)
    leads = np.where((times >= 1.0) & (times < 1.9), 0.2, -0.2)
    detector = OvertakeDetector(hold=1.0)
    feed(detector, times, leads)
    assert detector.overtakes == []
    assert detector.pending is None


def test_repass_and_overtake_again_counts_twice():
    times = np.arange(0.0, 6.0, 0.05)
    leads = np.where(times < 1.0, -1.0, np.where(times < 2.5, 0.5, np.where(times < 3.5, -0.2, 0.4)))
    detector = OvertakeDetector(hold=1.0)
    feed(detector, times, leads)
    assert detector.overtakes == [pytest.approx(1.0), pytest.approx(3.5)]


def test_starting_ahead_or_ending_during_the_hold_is_no_overtake():
    detector = OvertakeDetector(hold=1.0)
    feed(detector, [0.0, 0.5, 1.5], [0.5, 0.5, 0.5])
    assert detector.overtakes == []
    detector = OvertakeDetector(hold=1.0)
    feed(detector, [0.0, 0.5, 1.0], [-0.5, 0.5, 0.5])
    assert detector.overtakes == [] and detector.pending == pytest.approx(0.5)


def test_a_sealed_world_refuses_every_read_of_the_truth_and_keeps_its_clock(track, vehicle_params):
    from kmdkl_racing.errors import TruthLeak

    world = World(track, vehicle_params)
    world.reset({"ev": place(track, 1.0)})
    truth = world.state("ev")
    with world.sealed("the test's car"):
        assert world.time == 0.0
        for read in (lambda: world.state("ev"), lambda: world.frenet("ev"), lambda: world.progress("ev"),
                     lambda: world.laps("ev"), lambda: world.has_major_collision(), lambda: world.names):
            with pytest.raises(TruthLeak, match="the test's car read the true state"):
                read()
    np.testing.assert_array_equal(world.state("ev"), truth)
    world.step()
    assert world.laps("ev") == 0 and not world.has_major_collision()
