"""The checks on the other car's state (state_exchange)."""
import dataclasses

import numpy as np
import pytest

from kmdkl_racing.errors import InputError
from kmdkl_racing.estimation.exchange import ExchangeConfig, ExchangeMonitor
from kmdkl_racing.ros.params import node_settings
from kmdkl_racing.vehicle_state import CarState

SETTINGS = node_settings("state_exchange", lambda name, default: default)  # config/nodes.yaml, no overrides


def exchange_config(**overrides) -> ExchangeConfig:
    """The state_exchange checks of config/nodes.yaml with some values replaced."""
    return ExchangeConfig.from_settings(dataclasses.replace(SETTINGS, **overrides), "test")


def state_at(t, x=0.0, y=0.0):
    return CarState("opp", t, np.array([x, y, 0.0, 1.5, 0.0, 0.0]))


def test_fresh_consistent_states_pass_and_latency_is_measured():
    monitor = ExchangeMonitor(exchange_config())
    for k in range(50):
        t = 1.0 + 0.02 * k
        assert monitor.check(state_at(t, x=1.5 * (t - 1.0)), t + 0.004) is None
    status = monitor.status(2.0)
    assert status.accepted == 50 and not status.stale
    assert status.latency_mean == pytest.approx(0.004)
    assert status.rate == pytest.approx(50.0, abs=1.0)


def test_old_future_invalid_and_jumping_states_are_rejected():
    monitor = ExchangeMonitor(exchange_config(max_age=0.25))
    assert monitor.check(state_at(1.0), 1.0) is None
    assert monitor.check(state_at(0.5), 1.01) == "too old"
    assert monitor.check(state_at(1.2), 1.02) == "from the future"
    bad = state_at(1.03)
    bad.state[3] = float("nan")
    assert monitor.check(bad, 1.03) == "invalid"
    assert monitor.check(state_at(1.04, x=2.0), 1.04) == "jump"  # 2 m in 40 ms
    assert monitor.check(state_at(1.06, x=0.09), 1.06) is None    # 1.5 m/s is fine
    assert monitor.status(1.06).rejected == {"invalid": 1, "too old": 1, "from the future": 1, "jump": 1,
                                             "another car": 0}


def test_a_lasting_jump_is_believed_once_the_stream_went_stale():
    monitor = ExchangeMonitor(exchange_config(stale_after=0.3))
    assert monitor.check(state_at(1.0), 1.0) is None
    verdicts = [monitor.check(state_at(1.0 + 0.02 * k, x=3.0), 1.0 + 0.02 * k) for k in range(1, 30)]
    assert verdicts[0] == "jump"
    accepted_at = 1.0 + 0.02 * (1 + verdicts.index(None))
    assert accepted_at == pytest.approx(1.3, abs=0.021)
    assert all(v is None for v in verdicts[verdicts.index(None):])


def test_silence_makes_the_stream_stale():
    monitor = ExchangeMonitor(exchange_config(stale_after=0.3))
    assert monitor.stale(0.0)  # nothing yet
    monitor.check(state_at(1.0), 1.0)
    assert not monitor.stale(1.29)
    assert monitor.stale(1.31)
    assert monitor.status(1.5).silent_for == pytest.approx(0.5)


def test_exchange_config_from_the_node_settings_and_its_errors():
    checks = {field.name: getattr(SETTINGS, field.name) for field in dataclasses.fields(ExchangeConfig)}
    with pytest.raises(InputError, match="nodes.yaml: state_exchange: unknown key.*stale"):
        ExchangeConfig.from_dict(dict(checks, stale=0.2), "config/nodes.yaml: state_exchange")
    with pytest.raises(InputError, match="state_exchange: max_age must be a finite number"):
        ExchangeConfig.from_dict(dict(checks, max_age="old"), "config/nodes.yaml: state_exchange")
    with pytest.raises(InputError, match=r"missing key\(s\) \['jump_margin'\]"):
        ExchangeConfig.from_dict({k: v for k, v in checks.items() if k != "jump_margin"}, "state_exchange")
    with pytest.raises(InputError, match="positive"):
        exchange_config(max_age=-1.0)


def test_a_backward_clock_jump_restarts_the_monitor_instead_of_refusing_every_state():
    monitor = ExchangeMonitor(exchange_config())
    for k in range(20):
        t = 50.0 + 0.02 * k
        assert monitor.check(state_at(t, x=1.5 * (t - 50.0)), t + 0.002) is None
    # the clock goes back 40 s; the other car is somewhere else on the new clock
    assert monitor.check(state_at(10.0, x=5.0), 10.002) is None
    assert monitor.check(state_at(10.02, x=5.03), 10.022) is None
    status = monitor.status(10.03)
    assert status.clock_restarts == 1 and status.rejected["jump"] == 0 and not status.stale
    assert status.accepted == 22, "the counts survive the restart"


def test_recent_rejections_are_reported_by_reason():
    monitor = ExchangeMonitor(exchange_config())
    assert monitor.check(state_at(1.0), 1.0) is None
    assert monitor.check(state_at(1.5), 1.01) == "from the future"
    assert monitor.check(state_at(0.5), 1.02) == "too old"
    monitor.note_invalid(1.025)
    assert monitor.status(1.03).recent_rejected == {"from the future": 1, "too old": 1, "invalid": 1}
    assert monitor.status(2.5).recent_rejected == {}


def test_a_monitor_of_one_car_refuses_another_cars_state():
    """Several opponents: /opp2/state carrying a state of opp would put opp twice into the predictions."""
    monitor = ExchangeMonitor(exchange_config(), car="opp2")
    assert monitor.check(state_at(1.0), 1.0) == "another car"
    assert monitor.check(dataclasses.replace(state_at(1.01), car_id="opp2"), 1.01) is None
    assert monitor.check(dataclasses.replace(state_at(1.02), car_id=""), 1.02) is None  # unnamed: the topic's car
    assert monitor.status(1.03).rejected["another car"] == 1
    assert ExchangeMonitor(exchange_config()).check(state_at(1.0), 1.0) is None  # no car given: any id
