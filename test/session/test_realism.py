"""The realistic profile in the race: each part really in the loop, every draw seeded, bad settings refused."""
import dataclasses

import numpy as np
import pytest
import yaml

from kmdkl_racing.apps.race import Racer
from kmdkl_racing.session.config import RaceConfig
from kmdkl_racing.session.control_loop import ArrivalBuffer
from kmdkl_racing.session.profiles import SimulationProfile, drawn_link, load_profile
from kmdkl_racing.session.senses import RaceSenses
from kmdkl_racing.control.policies import load_policy
from kmdkl_racing.errors import InputError
from kmdkl_racing.paths import config_path
from kmdkl_racing.sim.actuation import ActuationConfig
from kmdkl_racing.sim.world import World

TIMING_KEYS = ("ev_solve_time", "ov_solve_time", "pred_time")


@pytest.fixture(scope="module")
def racer():
    return Racer()


@pytest.fixture(scope="module")
def realistic_race(racer):
    return racer.run(RaceConfig.from_yaml(profile="realistic", laps=1, max_duration=4.0, seed=5))


def position_error(estimated, truth):
    keep = np.all(np.isfinite(estimated[:, :2]), axis=1)
    return np.sqrt(np.mean(np.sum((estimated[keep, :2] - truth[keep, :2]) ** 2, axis=1))), keep


def test_each_car_drives_on_its_estimate_and_the_predictor_gets_the_exchanged_one(realistic_race):
    log, result = realistic_race.log, realistic_race.result
    own_error, own_rows = position_error(log["ev_est_state"], log["ev_state"])
    assert 1e-4 < own_error < 0.05                   # the estimator's error: not zero, not meters
    first = int(np.argmax(own_rows))                 # no estimate before the first pose, one ever after
    assert 1 <= first <= 3 and own_rows[first:].all()
    errors = result.estimation_error
    assert errors["ev_own_pos_rmse_m"] == pytest.approx(own_error)
    assert 1e-4 < errors["predictor_input_estimate_pos_rmse_m"] < 0.05
    # received states are tens of ms old, so at the time of use they lag the truth by more
    assert errors["predictor_input_pos_rmse_m"] > errors["predictor_input_estimate_pos_rmse_m"]
    ages = log["t"] - log["ov_recv_stamp"]
    assert 0.009 < np.nanmin(ages) and np.nanmax(ages) < 0.1
    # the predictor's history is the received states, not the truth
    seen = np.isfinite(log["ov_recv_frenet"][:, 0])
    assert not np.allclose(log["ov_recv_frenet"][seen], log["ov_frenet"][seen])
    exchange = result.exchange["to_ev"]
    assert exchange["dropped"] > 0 and exchange["accepted"] + exchange["dropped"] <= exchange["sent"]
    assert 10.0 <= exchange["latency_ms"]["mean"] <= 40.0


def test_the_result_names_the_profile_and_the_drawn_plant(realistic_race):
    result = realistic_race.result
    assert result.profile == "realistic"
    nominal = RaceConfig.from_yaml(profile="realistic").simulation.plant.ranges
    for name, (low, high) in nominal.items():
        assert low <= result.plant[name] <= high


def test_the_same_seed_draws_the_same_plant_and_another_seed_another(racer):
    def plant(seed):
        config = RaceConfig.from_yaml(profile="realistic", laps=1, max_duration=0.2, seed=seed)
        return racer.run(config).result.plant
    assert plant(1) == plant(1)
    assert plant(1) != plant(2)


def test_a_command_acts_after_the_configured_delay(track, vehicle_params):
    delay = 0.05
    profile = SimulationProfile(actuation=ActuationConfig(True, delay, 0.0, 100.0, False))
    world = World(track, vehicle_params)
    poses = {name: [float(v) for v in track.to_cartesian(s, 0.0, 0.0)] for name, s in (("ev", 0.5), ("ov", 2.0))}
    world.reset({name: pose + [1.0, 0.0, 0.0] for name, pose in poses.items()})
    senses = RaceSenses(world, track, profile, seed=0, names=("ev", "ov"))
    senses.command("ev", world.time, [2.0, 0.1])
    applied = []
    for _ in range(10):
        senses.step()
        applied.append(world.command("ev")[0])
    steps = int(round(delay / world.config.dt))
    assert applied[:steps] == [0.0] * steps and applied[steps] == 2.0


def test_the_ideal_profile_gives_the_log_it_always_gave(racer):
    log = racer.run(RaceConfig.from_yaml(profile="ideal", laps=1, max_duration=0.5, seed=5)).log
    assert not [key for key in log if "_est_" in key or "_recv_" in key]


@pytest.mark.parametrize("profiles, message", [
    ("realistic:\n    plant: {enabled: true, ranges: {friction: [0.9, 0.6]}, motor_gain: [1, 1], "
     "acceleration_noise: [0, 0, 0]}", r"profiles: realistic: plant: ranges: friction must be \[low, high\] with low <= high"),
    ("realistic:\n    plant: {enabled: true, ranges: {wings: [1, 2]}, motor_gain: [1, 1], acceleration_noise: [0, 0, 0]}",
     "the plant has no parameter 'wings'"),
    ("realistic:\n    exchange: {enabled: true, latency: [0.01, 0.02], drop_rate: 0.0, publish_rate: 50.0}",
     "exchange needs estimation"),
    ("realistic:\n    teleport: {enabled: true}", r"unknown key\(s\) \['teleport'\]"),
])
def test_bad_profiles_are_refused_with_the_file_and_key(tmp_path, profiles, message):
    text = config_path("sim.yaml").read_text().split("\nprofiles:")[0]
    path = tmp_path / "sim.yaml"
    path.write_text(text + "\nprofiles:\n  ideal: {}\n  " + profiles + "\n")
    with pytest.raises(InputError, match=message):
        RaceConfig.from_yaml(path, profile="realistic")


def test_an_unknown_profile_is_refused():
    with pytest.raises(InputError, match="unknown simulation profile 'rainy'; choose one of ideal, realistic"):
        RaceConfig.from_yaml(profile="rainy")


def test_every_part_of_the_shipped_realistic_profile_is_on():
    profile = RaceConfig.from_yaml(profile="realistic").simulation
    assert all(profile.uses(field.name) for field in dataclasses.fields(profile))


def test_the_same_seed_draws_the_same_driver_and_another_seed_another(racer):
    def driver(seed, policy="aggressive"):
        config = RaceConfig.from_yaml(profile="realistic", policy=policy, laps=1, max_duration=0.2, seed=seed)
        return racer.run(config).result.driver
    first = driver(1)
    assert first == driver(1) and first != driver(2)
    ranges = load_policy("aggressive").driver
    for name, value in first.items():
        low, high = getattr(ranges, name)
        assert low <= value <= high
    assert driver(1, "passive")["blocking_weight"] == 0.0     # a passive driver never blocks


def test_a_drawn_driver_does_not_outlive_its_race(racer):
    realistic = RaceConfig.from_yaml(profile="realistic", laps=1, max_duration=0.2, seed=4)
    ideal = RaceConfig.from_yaml(profile="ideal", laps=1, max_duration=0.5, seed=4)
    before = racer.run(ideal).log
    racer.run(realistic)
    after = racer.run(ideal).log
    assert all(np.array_equal(before[key], after[key]) for key in before if key not in TIMING_KEYS)


@pytest.mark.parametrize("driver, message", [
    ({"blocking_weight": [-100.0, 100.0]}, "driver.blocking_weight must not change sign"),
    ({"speed_limit": [1.8, 1.5]}, r"driver.speed_limit must be \[low, high\] with low <= high"),
    ({"speed_limit": [1.5, 3.0]}, "at least driver.speed_limit's high end"),
])
def test_bad_driver_ranges_are_refused_with_the_file_and_key(tmp_path, driver, message):
    data = yaml.safe_load(config_path("mpcc_opponent_aggressive.yaml").read_text())
    data["driver"].update(driver)
    path = tmp_path / "mpcc_opponent_wild.yaml"
    path.write_text(yaml.safe_dump(data))
    with pytest.raises(InputError, match=message) as error:
        load_policy(str(path))
    assert str(error.value).startswith(str(path) + ": ")


def test_the_ros_race_draws_one_link_per_car_from_its_seed_and_none_in_the_ideal_profile():
    realistic = load_profile("realistic", config_path("sim.yaml"))

    def draws(seed, car):
        link = drawn_link(realistic, seed, car)
        for i in range(200):
            link.send(0.01 * i, i)
        arrived = link.receive(10.0)
        return link.dropped, [latency for latency, _ in arrived]

    assert draws(3, "ego") == draws(3, "ego")
    assert draws(3, "ego") != draws(3, "opp") and draws(3, "ego") != draws(4, "ego")
    _, latencies = draws(3, "ego")
    assert min(latencies) >= realistic.exchange.latency[0] and max(latencies) <= realistic.exchange.latency[1]
    assert drawn_link(load_profile("ideal", config_path("sim.yaml")), 3, "ego") is None


def test_a_reader_with_a_reaction_delay_gets_the_newest_state_that_had_arrived_that_long_ago():
    arrivals = ArrivalBuffer()
    assert arrivals.newest(1.0) is None
    for arrival in (1.0, 1.02, 1.04, 1.06):
        arrivals.add(arrival, "state at %.2f" % arrival)
    assert arrivals.newest(1.06) == "state at 1.06"
    assert arrivals.newest(1.06, delay=0.03) == "state at 1.02"
    assert arrivals.newest(1.06, delay=0.5) is None
    arrivals.clear()
    assert arrivals.newest(2.0) is None
