"""Node settings: config/nodes.yaml with private parameters on top, both type-checked."""
import pytest

from kmdkl_racing.errors import InputError
from kmdkl_racing.ros import params
from kmdkl_racing.ros.params import NODE_SETTINGS, PredictorNodeSettings, node_settings


def private(values):
    """A stand-in for rospy.get_param over the given private parameters."""
    return lambda name, default: values.get(name, default)


def test_yaml_values_with_private_overrides():
    settings = node_settings("predictor_node", private({"~rate": 5, "~not_a_setting": 1}))
    assert isinstance(settings, PredictorNodeSettings)
    assert settings.rate == 5.0 and isinstance(settings.rate, float)
    assert settings.state_timeout == 0.3 and settings.predictor == "kmdkl"
    assert not hasattr(settings, "not_a_setting")


def test_every_node_has_a_section_and_unknown_nodes_are_refused():
    for node in NODE_SETTINGS:
        assert isinstance(node_settings(node, private({})), NODE_SETTINGS[node])
    with pytest.raises(InputError, match="no settings are defined for node 'teleport_node'"):
        node_settings("teleport_node", private({}))


def test_an_ill_typed_private_parameter_is_named():
    with pytest.raises(InputError, match=r"private parameter ~rate of mpcc_node must be a finite number, got 'fast'"):
        node_settings("mpcc_node", private({"~rate": "fast"}))
    with pytest.raises(InputError, match=r"~stop_on_major of race_monitor must be true or false"):
        node_settings("race_monitor", private({"~stop_on_major": "yes"}))


def test_the_yaml_must_give_every_setting_and_no_other(tmp_path, monkeypatch):
    (tmp_path / "nodes.yaml").write_text("estimator_node:\n  rate: 100.0\n")
    monkeypatch.setattr(params, "config_path", lambda name: tmp_path / name)
    with pytest.raises(InputError, match=r"nodes.yaml: estimator_node: missing key\(s\) \['frame_id', 'publish_tf', 'realtime_priority', 'inputs'\]"):
        node_settings("estimator_node", private({}))
    (tmp_path / "nodes.yaml").write_text("estimator_node:\n  rate: 100.0\n  frame_id: map\n  publish_tf: true\n  rte: 3\n")
    with pytest.raises(InputError, match=r"unknown key\(s\) \['rte'\]"):
        node_settings("estimator_node", private({}))


def test_private_parameter_names_are_the_first_level_under_the_node():
    names = ["/ego/mpcc/rate", "/ego/mpcc/track", "/ego/mpcc_other/rate", "/sim/faults/ego/silences",
             "/ego/mpcc/start/ego/s", "/ego/mpcc/start/opp/s", "/use_sim_time"]
    assert params.private_parameter_names(names, "/ego/mpcc") == ["rate", "start", "track"]
    assert params.private_parameter_names(names, "/sim") == ["faults"]


def test_an_unknown_private_parameter_is_refused_by_name():
    with pytest.raises(InputError, match=r"unknown private parameter\(s\) ~stale_afer of state_exchange"):
        node_settings("state_exchange", private({}), private_names=["car_id", "other", "stale_afer", "diagnostic_period"])
    with pytest.raises(InputError, match=r"~model_dri, ~rat of predictor_node"):
        node_settings("predictor_node", private({}), private_names=["model_dri", "rat", "track"])


def test_the_documented_other_parameters_of_every_node_are_accepted():
    for node in NODE_SETTINGS:
        names = [field for field in params.OTHER_PRIVATE[node]] + list(params.EXTRA_PRIVATE)
        settings = node_settings(node, private({}), private_names=names)
        node_settings(node, private({}), private_names=[f for f in vars(settings)] + names)


def test_dynamic_reconfigure_parameters_are_known_to_their_nodes():
    cfg = pytest.importorskip("kmdkl_racing.cfg", reason="generated with `make build`")
    for node, config in (("mpcc_node", "MPCCNodeConfig"), ("predictor_node", "PredictorNodeConfig")):
        module = __import__("kmdkl_racing.cfg.%s" % config, fromlist=["config_description"])
        names = [parameter["name"] for parameter in module.config_description["parameters"]]
        node_settings(node, private({}), private_names=names)
    assert cfg is not None


def test_a_private_parameter_overrides_one_key_of_a_section():
    settings = node_settings("mpcc_node", private({"~degraded": {"stop_after": 3.0}}))
    assert settings.degraded["stop_after"] == 3.0
    assert settings.degraded["error_after"] == node_settings("mpcc_node", private({})).degraded["error_after"]


def test_the_nodes_prediction_radius_is_the_headless_races():
    """The ROS race predicts the opponents within the radius the headless race predicts them in."""
    from kmdkl_racing.session.config import DEFAULT_PREDICTION_RADIUS

    assert node_settings("predictor_node", lambda name, default: default).prediction_radius == DEFAULT_PREDICTION_RADIUS
