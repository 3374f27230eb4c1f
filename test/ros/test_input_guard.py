"""The allow-lists and rate limits of the nodes' inputs (ros.input_guard), ROS-free."""
import re

import pytest

from kmdkl_racing.errors import InputError
from kmdkl_racing.ros import input_guard
from kmdkl_racing.ros.input_guard import (ANY, ERROR, OK, WARN, InputGuard, InputRule, RateMeter, TokenBucket,
                                          input_rules, is_rosbag_play, resolve_publisher)
from kmdkl_racing.ros.params import NODE_INPUTS, node_settings


def private(values):
    return lambda name, default: values.get(name, default)


def guard(publishers=("/ego/estimator",), rate=100.0):
    return InputGuard({"state": InputRule(tuple(publishers), rate)}, {"state": "/ego/state"})


def test_names_resolve_in_the_cars_namespace_with_the_other_car():
    assert resolve_publisher("estimator", "/ego/", "opp", "here") == "/ego/estimator"
    assert resolve_publisher("/sim", "/ego/", "opp", "here") == "/sim"
    assert resolve_publisher("/{other}/estimator", "/ego/", "opp", "here") == "/opp/estimator"
    assert resolve_publisher("/{other}/mpcc", "/red/", "/blue/", "here") == "/blue/mpcc"
    assert resolve_publisher("estimator", "/", None, "here") == "/estimator"
    assert resolve_publisher(ANY, "/ego/", None, "here") == ANY
    with pytest.raises(InputError, match=r"here: '/\{other\}/mpcc' names the other car, but this node does not know it"):
        resolve_publisher("/{other}/mpcc", "/ego/", None, "here")
    for bad in ("", "~private", "a b", "/x//y", "{others}/x", 3):
        with pytest.raises(InputError, match="is not a node name"):
            resolve_publisher(bad, "/ego/", "opp", "here")


def test_every_control_node_has_rules_for_its_inputs_from_the_launch_files():
    """The defaults are the nodes the launch files start for each topic (launch/estimator.launch, ego.launch,
    opponent.launch), resolved in the car's namespace."""
    expected = {
        "predictor_node": {"state": ("/ego/estimator",), "opponent_state": ("/ego/state_exchange",),
                           "plan": ("/ego/mpcc",), "opponent_plan": ("/opp/mpcc",)},
        "mpcc_node": {"state": ("/ego/estimator",), "opponent_prediction": ("/ego/predictor",),
                      "opponent_plan": ("/opp/mpcc",), "opponent_state": ("/ego/state_exchange",)},
        "state_exchange": {"state": ("/opp/estimator",)},
        "estimator_node": {"pose": (ANY,), "imu": (ANY,), "wheel": (ANY,)},
    }
    for node, inputs in expected.items():
        settings = node_settings(node, private({}))
        rules = input_rules(settings.inputs, NODE_INPUTS[node], node, "/ego/", "opp")
        assert {key: rule.publishers for key, rule in rules.items()} == inputs
        assert all(rule.max_rate > 0.0 for rule in rules.values())


def test_a_private_parameter_replaces_one_list_and_keeps_the_rate():
    settings = node_settings("state_exchange", private({"~inputs": {"state": {"publishers": ["/faults_relay"]}}}))
    rules = input_rules(settings.inputs, NODE_INPUTS["state_exchange"], "state_exchange", "/ego/", "opp")
    assert rules["state"] == InputRule(("/faults_relay",), 250.0)


def test_a_bad_inputs_section_is_an_input_error_naming_it():
    rule = {"publishers": ["estimator"], "max_rate": 10.0}
    with pytest.raises(InputError, match=r"n: inputs: missing input\(s\) \['plan'\]; unknown input\(s\) \['plna'\]"):
        input_rules({"state": rule, "plna": rule}, ("state", "plan"), "n: inputs", "/ego/")
    with pytest.raises(InputError, match=r"n: state: publishers is empty: every message would be dropped"):
        input_rules({"state": {"publishers": [], "max_rate": 1.0}}, ("state",), "n", "/ego/")
    with pytest.raises(InputError, match=r"n: state: max_rate must be positive"):
        input_rules({"state": {"publishers": ["a"], "max_rate": 0.0}}, ("state",), "n", "/ego/")
    with pytest.raises(InputError, match=r"n: state must have exactly the keys max_rate and publishers"):
        input_rules({"state": {"publishers": ["a"]}}, ("state",), "n", "/ego/")
    with pytest.raises(InputError, match=r"n: state: publishers must be a list"):
        input_rules({"state": {"publishers": "estimator", "max_rate": 1.0}}, ("state",), "n", "/ego/")
    with pytest.raises(InputError, match=r"n: state: max_rate must be a finite number"):
        input_rules({"state": {"publishers": ["a"], "max_rate": "fast"}}, ("state",), "n", "/ego/")


def test_only_the_expected_publisher_is_listened_to_and_intruders_are_counted_by_name():
    g = guard()
    assert g.admit("state", "/ego/estimator", 1.0) is None
    drop = g.admit("state", "/spoofer", 1.01)
    assert (drop.reason, drop.input, drop.publisher, drop.first) == ("intruder", "state", "/spoofer", True)
    for i in range(9):
        assert not g.admit("state", "/spoofer", 1.02 + 0.01 * i).first
    g.admit("state", "/other_spoofer", 1.2)
    assert g.dropped("intruder") == {("state", "/spoofer"): 10, ("state", "/other_spoofer"): 1}
    assert g.accepted["state"] == 1
    report = g.report(1.5)
    assert report.level == ERROR
    assert "/spoofer on /ego/state (10 dropped)" in report.message and "/other_spoofer" in report.message
    assert ("intruder /spoofer on /ego/state", "10") in report.values
    assert ("publishers of /ego/state", "/ego/estimator") in report.values


def test_an_intruder_is_error_for_a_while_then_warned_of_for_the_rest_of_the_run():
    g = guard()
    g.admit("state", "/spoofer", 10.0)
    assert g.report(10.0 + input_guard.INTRUDER_RECENT - 0.1).level == ERROR
    later = g.report(10.0 + input_guard.INTRUDER_RECENT + 20.0)
    assert later.level == WARN and "earlier intruder: /spoofer on /ego/state (1 dropped, last 25 s ago)" in later.message
    assert g.admit("state", "/spoofer", 40.0).first  # back after a quiet spell: logged again


def test_a_replayed_bag_is_named_as_one():
    assert is_rosbag_play("/play_1699999999123456789") and is_rosbag_play("/base/play_12")
    assert not is_rosbag_play("/player") and not is_rosbag_play("/play_x") and not is_rosbag_play("/display_1")
    g = guard()
    g.admit("state", "/play_1699999999123456789", 3.0)
    report = g.report(3.1)
    assert report.level == ERROR
    assert "/play_1699999999123456789 (rosbag play: a recorded bag replayed on the live master) on /ego/state" \
        in report.message


def test_anyone_may_publish_an_input_without_a_named_driver():
    g = InputGuard({"imu": InputRule((ANY,), 250.0)})
    assert g.admit("imu", "/whatever_driver", 1.0) is None
    assert g.report(1.0).level == OK
    assert ("publishers of imu", "anyone") in g.report(1.0).values


def test_the_token_bucket_holds_a_burst_and_refills_at_its_rate():
    bucket = TokenBucket(10.0, 3.0)
    assert [bucket.take(0.0) for _ in range(4)] == [True, True, True, False]
    assert not bucket.take(0.05) and bucket.take(0.11)  # 0.1 s: one token
    assert 10 <= sum(bucket.take(1.0 + 0.001 * i) for i in range(1000)) <= 3 + 10 + 1
    assert bucket.take(0.5)  # the clock went back: full again


def test_a_flood_from_an_allowed_publisher_is_cut_to_its_rate_and_warned_of_by_topic():
    g = guard(("/ego/estimator", "/buggy"), rate=250.0)
    # 10 s at 2 kHz from /buggy and the expected 100 Hz from /ego/estimator, in the order they arrive
    messages = sorted([(1.0 + i / 2000.0, "/buggy") for i in range(20000)]
                      + [(1.0 + i / 100.0, "/ego/estimator") for i in range(1000)])
    admitted = [publisher for now, publisher in messages if g.admit("state", publisher, now) is None]
    flood, real = admitted.count("/buggy"), admitted.count("/ego/estimator")
    assert real == 1000  # the expected publisher has a bucket of its own: never starved
    assert 250 * 10 <= flood <= 250 * 10 + 250 * input_guard.BURST + 1
    drops = g.dropped("rate")[("state", "/buggy")]
    assert drops == 20000 - flood
    report = g.report(10.9999)
    assert report.level == WARN
    assert re.match(r"rate limited: /ego/state from /buggy at (\d+) Hz over its 250 Hz limit \(%d dropped\)$"
                    % drops, report.message), report.message
    assert 1950 <= int(re.search(r"at (\d+) Hz", report.message).group(1)) <= 2050
    assert g.report(10.9 + input_guard.RATE_RECENT + 0.1).level == OK


def test_the_first_drop_of_a_spell_is_flagged_and_the_clock_going_back_starts_again():
    g = guard(rate=10.0)
    flags = [g.admit("state", "/ego/estimator", 5.0) for _ in range(5)]
    assert flags[:3] == [None] * 3 and flags[3].first and not flags[4].first
    assert g.admit("state", "/ego/estimator", 1.0) is None  # jumped back: a fresh bucket
    assert g.report(1.0).level == WARN  # the spell heard just before the jump is still recent


def test_many_intruder_names_are_tracked_up_to_a_limit():
    g = guard()
    for i in range(3 * input_guard.MAX_TRACKED):
        g.admit("state", "/anon_%d" % i, 1.0 + i * 1e-3)
    dropped = g.dropped("intruder")
    assert len(dropped) == input_guard.MAX_TRACKED + 1
    assert dropped[("state", input_guard.OTHERS)] == 2 * input_guard.MAX_TRACKED
    assert sum(dropped.values()) == 3 * input_guard.MAX_TRACKED


def test_the_rate_meter_counts_the_last_second():
    meter = RateMeter()
    for i in range(100):  # 50 Hz from 3.0 to 4.98
        meter.add(3.0 + i * 0.02)
    assert meter.rate(4.99) == pytest.approx(50.0, abs=1.0)
    assert meter.rate(5.5) == pytest.approx(25.0, abs=1.0)  # half of the last bin is still inside the second
    assert meter.rate(6.5) == 0.0 and RateMeter().rate(1.0) == 0.0
