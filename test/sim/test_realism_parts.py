"""The parts of the realistic world: actuation delay and servo, the lossy link, the drawn plant, process noise."""
import numpy as np
import pytest

from kmdkl_racing.errors import InputError
from kmdkl_racing.sim.actuation import ActuationConfig, Actuator
from kmdkl_racing.sim.link import DelayedLink, LinkConfig
from kmdkl_racing.sim.plant import PlantVariation, ProcessNoise
from kmdkl_racing.sim.world import World


def test_a_command_acts_after_the_delay_and_the_servo_follows_with_its_lag_and_rate_limit():
    actuator = Actuator(ActuationConfig(True, delay=0.02, steering_time_constant=0.05, steering_rate_limit=4.0, add_solve_time=False))
    actuator.command(0.0, [3.0, 0.1])
    dt = 0.01
    outputs = [actuator.step(k * dt, dt) for k in range(40)]
    assert np.allclose(outputs[0], [0.0, 0.0]) and np.allclose(outputs[1], [0.0, 0.0])  # t = 0, 0.01: not yet
    assert outputs[2][0] == 3.0                                                        # t = 0.02: the force acts
    steering = np.array([o[1] for o in outputs])
    assert np.all(np.diff(steering) <= 4.0 * dt + 1e-12)                               # never faster than the limit
    assert steering[2] == pytest.approx(0.1 * (1 - np.exp(-dt / 0.05)))                # first-order step, below the limit
    assert steering[-1] == pytest.approx(0.1, abs=0.002)                                # and it gets there


def test_a_slow_servo_is_rate_limited():
    actuator = Actuator(ActuationConfig(True, delay=0.0, steering_time_constant=0.0, steering_rate_limit=1.0, add_solve_time=False))
    actuator.command(0.0, [0.0, 0.4])
    steering = [actuator.step(k * 0.01, 0.01)[1] for k in range(50)]
    assert steering[9] == pytest.approx(0.1) and steering[-1] == pytest.approx(0.4)


def test_the_link_delays_each_message_by_its_own_latency_and_drops_some():
    link = DelayedLink(LinkConfig(True, latency=(0.01, 0.04), drop_rate=0.1, publish_rate=50.0),
                       np.random.default_rng(4))
    for k in range(1000):
        link.send(k * 0.02, k)
    arrived = link.receive(100.0)
    latencies = np.array([latency for latency, _ in arrived])
    assert 0.07 < link.dropped / link.sent < 0.13 and len(arrived) == link.sent - link.dropped
    assert latencies.min() >= 0.01 and latencies.max() <= 0.04
    assert link.receive(100.0) == []


def test_nothing_arrives_before_its_latency():
    link = DelayedLink(LinkConfig(True, latency=(0.03, 0.03), drop_rate=0.0, publish_rate=50.0),
                       np.random.default_rng(0))
    link.send(1.0, "a")
    assert link.receive(1.029) == [] and link.receive(1.03) == [(pytest.approx(0.03), "a")]


def test_a_cleared_link_forgets_what_was_in_flight_and_keeps_its_counts():
    link = DelayedLink(LinkConfig(True, latency=(0.03, 0.03), drop_rate=0.0, publish_rate=50.0),
                       np.random.default_rng(0))
    link.send(5.0, "on the old clock")
    link.clear()
    assert link.receive(10.0) == [] and link.sent == 1


def test_the_same_seed_draws_the_same_plant_and_another_seed_another(vehicle_params):
    variation = PlantVariation(True, {"friction": (0.65, 0.95), "mass": (2.2, 2.5)}, (0.9, 1.1), (0.2, 0.1, 0.5))
    variation.check("test")
    first = variation.draw(vehicle_params, np.random.default_rng(7))
    assert first == variation.draw(vehicle_params, np.random.default_rng(7))
    other = variation.draw(vehicle_params, np.random.default_rng(8))
    assert other.params.friction != first.params.friction
    assert 0.65 <= first.params.friction <= 0.95 and 2.2 <= first.params.mass <= 2.5
    assert first.params.lf == vehicle_params.lf                         # an unranged parameter stays nominal
    assert first.to_dict()["motor_gain"] == first.motor_gain


@pytest.mark.parametrize("ranges, motor_gain, message", [
    ({"wings": (1.0, 2.0)}, (1.0, 1.0), "the plant has no parameter 'wings'"),
    ({"friction": (0.9, 0.6)}, (1.0, 1.0), r"friction must be \[low, high\] with low <= high"),
    ({"mass": (-1.0, 2.0)}, (1.0, 1.0), "mass must be positive"),
    ({}, (1.2, 0.8), r"motor_gain must be \[low, high\] with low <= high"),
])
def test_bad_plant_ranges_are_refused(ranges, motor_gain, message):
    with pytest.raises(InputError, match=message):
        PlantVariation(True, ranges, motor_gain, (0.0, 0.0, 0.0)).check("sim.yaml: profiles: realistic: plant")


def test_process_noise_moves_the_velocities_only_and_a_world_without_it_is_unchanged(track, vehicle_params):
    def drive(noise):
        world = World(track, vehicle_params, process_noise=noise)
        x, y, psi = (float(v) for v in track.to_cartesian(1.0, 0.0, 0.0))
        world.reset({"car": [x, y, psi, 1.0, 0.0, 0.0]})
        world.set_command("car", [0.5, 0.0])
        world.advance(1.0)
        return world.state("car")
    quiet = drive(None)
    assert np.array_equal(quiet, drive(ProcessNoise((0.0, 0.0, 0.0), np.random.default_rng(1))))
    noisy = drive(ProcessNoise((0.5, 0.5, 2.0), np.random.default_rng(1)))
    assert not np.allclose(noisy, quiet)
    increments = ProcessNoise((1.0, 2.0, 3.0), np.random.default_rng(2)).velocity_increments(20000, 0.01)
    assert np.all(increments[:, :3] == 0.0)
    assert np.std(increments[:, 3:], axis=0) == pytest.approx(np.array([1.0, 2.0, 3.0]) * 0.1, rel=0.05)


def test_link_and_actuation_settings_are_checked():
    with pytest.raises(InputError, match="drop_rate must be in"):
        LinkConfig(True, (0.01, 0.02), 1.0, 50.0).check("x")
    with pytest.raises(InputError, match="latency must be"):
        LinkConfig(True, (0.03, 0.02), 0.0, 50.0).check("x")
    with pytest.raises(InputError, match="delay must be >= 0"):
        ActuationConfig(True, -0.01, 0.05, 4.0, False).check("x")
