"""Node settings: config/nodes.yaml's section of a node, overridden by its private parameters."""
from typing import Callable

from ..config_files import load_yaml
from ..errors import InputError
from ..paths import config_path


def node_settings(node: str, get_param: Callable) -> dict:
    """Every setting of `node`: the YAML value unless `get_param("~<key>")` (rospy's) has one.

    The YAML is the one place the defaults live; a launch file or `rosparam set` overrides
    them per car. A private parameter that is not in the YAML is not a setting of the node.
    """
    sections = load_yaml(config_path("nodes.yaml"), "node settings") or {}
    if node not in sections:
        raise InputError("config/nodes.yaml has no section %r" % node)
    return {key: get_param("~" + key, default) for key, default in sections[node].items()}


def namespace_car_id(namespace: str, default: str = "ego") -> str:
    """The car id a node's namespace names (rospy.get_namespace(): "/ego/" -> "ego"); `default` at the root."""
    return namespace.strip("/") or default
