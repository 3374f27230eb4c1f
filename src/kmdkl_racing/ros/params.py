"""Node settings: config/nodes.yaml's section of a node, overridden by its private parameters.

Each node's settings are one dataclass; the YAML is the one place their values live (every
key required, none unknown), and a private parameter of the same name (a launch file's
`<param>` or `rosparam set`) overrides a value after the same type check, so that a wrong
type is an InputError naming the parameter instead of a traceback deep in the node.

A private parameter that is neither a setting nor one of the node's other documented
parameters (OTHER_PRIVATE: its files, car id, the parameters dynamic_reconfigure mirrors,
diagnostic_updater's period) is refused too: a misspelled `~stale_afer` would otherwise be
silently ignored and the node run on the YAML's value. Every node logs the InputError with
logfatal and refuses to start.
"""
import dataclasses
from dataclasses import dataclass
from typing import Callable, Dict, Iterable, List, Optional, Sequence, Type

from ..config_files import check_value, dataclass_from_dict, load_yaml
from ..errors import InputError
from ..paths import config_path

NODES_FILE = "nodes.yaml"


@dataclass
class PredictorNodeSettings:
    predictor: str          # the ego's opponent predictor at start
    model_dir: str          # "" for config/predictor.yaml's model directory
    calibration: str        # online | offline | none; "" for config/predictor.yaml's
    rate: float             # Hz
    state_timeout: float    # s: an older input makes the prediction a CAV fallback
    lost_after: float       # s: an older input stops the predictions
    prediction_radius: float  # m along the track: with several opponents only those this near are predicted
    frame_id: str
    threads: int            # torch's intra-op threads (0: torch's default, one per core)
    realtime_priority: int  # SCHED_FIFO priority of the node's threads (0: normal scheduling; kmdkl_racing.realtime)
    inputs: dict            # input -> {publishers, max_rate}: who may publish it, how fast (ros.input_guard)


@dataclass
class MPCCNodeSettings:
    role: str               # ego | opponent
    policy: str             # the opponent's policy
    switch: str             # the opponent's policy switches, "POLICY@SECONDS[+close][,...]" after its first solve
    config: str             # MPCC YAML ("" for the role's default)
    backend: str            # solver back end: sqp | ipopt | fatrop ("" for the MPCC YAML's)
    max_wall_time: float    # s, solver time cap (0: the MPCC YAML's)
    rate: float             # Hz
    state_timeout: float    # s: an older own state commands a safe stop
    safe_stop_force: float  # N of braking during a safe stop
    frame_id: str
    degraded: dict          # the degraded modes: control.degraded.DegradedConfig.from_dict checks them
    sim_profile: str        # a simulation profile of config/sim.yaml ("" on a car: the policy's nominal driver)
    driver_seed: int        # the race seed the opponent's driver is drawn from when sim_profile has `driver`
    opponent_index: int     # the opponent's number among the OVs (0: the first), keying its driver draw as the race's
    realtime_priority: int  # SCHED_FIFO priority of the node's threads (0: normal scheduling)
    inputs: dict            # input -> {publishers, max_rate} (ros.input_guard)


@dataclass
class StateExchangeSettings:
    max_age: float
    max_future: float
    stale_after: float
    max_speed: float
    jump_margin: float
    check_rate: float       # Hz of the staleness check
    sim_profile: str        # a simulation profile of config/sim.yaml ("" on a car): its exchange part is emulated
    link_seed: int          # the race seed the emulated link's latencies and drops are drawn from
    inputs: dict            # input -> {publishers, max_rate} (ros.input_guard)


@dataclass
class EstimatorNodeSettings:
    rate: float             # Hz of odom and state
    frame_id: str
    publish_tf: bool        # broadcast <car>/odom -> <car>/base_link (and map -> <car>/odom, static)
    realtime_priority: int  # SCHED_FIFO priority of the node's threads (0: normal scheduling)
    inputs: dict            # sensor -> {publishers, max_rate} (ros.input_guard)


@dataclass
class AckermannAdapterSettings:
    rate: float             # Hz of drive commands
    timeout: float          # s without a VehicleCommand: speed 0


@dataclass
class RaceMonitorSettings:
    laps: int
    time_limit: float       # s of simulated racing
    startup_timeout: float  # s of wall time for both MPCCs to start
    stop_on_major: bool
    until_overtakes: int    # end the race once the EV has completed this many overtakes (0: race the laps)


@dataclass
class LapTimerSettings:
    frame_id: str
    marker_rate: float      # Hz of the rviz text


@dataclass
class TrackPublisherSettings:
    frame_id: str


NODE_SETTINGS: Dict[str, Type] = {
    "predictor_node": PredictorNodeSettings,
    "mpcc_node": MPCCNodeSettings,
    "state_exchange": StateExchangeSettings,
    "estimator_node": EstimatorNodeSettings,
    "ackermann_adapter": AckermannAdapterSettings,
    "race_monitor": RaceMonitorSettings,
    "track_publisher": TrackPublisherSettings,
    "lap_timer": LapTimerSettings,
}

# Private parameters of each node besides its settings (read by the node itself, set by
# dynamic_reconfigure from its cfg/*.cfg) and EXTRA_PRIVATE (diagnostic_updater's).
OTHER_PRIVATE: Dict[str, Sequence[str]] = {
    "predictor_node": ("track", "other", "others"),                           # cfg: predictor (a setting)
    "mpcc_node": ("track", "vehicle", "obstacle_k", "force_failure", "other", "others"),  # cfg: policy (a setting), obstacle_k, force_failure
    "state_exchange": ("car_id", "other", "others"),
    "estimator_node": ("car_id", "config", "track", "child_frame_id", "tracked_frame"),
    "ackermann_adapter": ("vehicle",),
    "race_monitor": ("out", "policy", "predictor", "seed", "track", "ego", "opp",
                     "opponents", "policies"),  # the OVs' names and policies (several OVs)
    "track_publisher": ("track",),
    "lap_timer": ("track",),
}

# The inputs each node checks (its `inputs` section: who may publish each, how fast; ros.input_guard)
NODE_INPUTS: Dict[str, Sequence[str]] = {
    "predictor_node": ("state", "opponent_state", "plan", "opponent_plan"),
    "mpcc_node": ("state", "opponent_prediction", "opponent_plan", "opponent_state"),
    "state_exchange": ("state",),                 # the other car's state
    "estimator_node": ("pose", "imu", "wheel"),   # the sensors (ros.sensors)
}

_UNSET = object()


def merged(default, value):
    """`value` over `default`, mapping by mapping: a private ~inputs/state/publishers replaces that list only."""
    if not (isinstance(default, dict) and isinstance(value, dict)):
        return value
    result = dict(default)
    for key, item in value.items():
        result[key] = merged(default.get(key), item)
    return result


# The node names the launch files give each node type in a car's namespace: the sections of a car's
# config/cars/<car>/nodes.yaml, which launch/estimator.launch loads into the namespace.
CAR_NODES: Dict[str, str] = {
    "estimator": "estimator_node",
    "state_exchange": "state_exchange",
    "lap_timer": "lap_timer",
    "predictor": "predictor_node",
    "mpcc": "mpcc_node",
    "ackermann_adapter": "ackermann_adapter",
}
EXTRA_PRIVATE = ("diagnostic_period",)  # read by diagnostic_updater, allowed in a car's nodes.yaml


def private_parameter_names(parameter_names: Iterable[str], node_name: str) -> List[str]:
    """The names of the private parameters set for node `node_name` (rospy.get_name(), e.g.
    "/ego/mpcc") among all parameter names on the server (rospy.get_param_names(): leaf names,
    so a private dictionary ~faults/ego/... counts once, as "faults")."""
    prefix = node_name.rstrip("/") + "/"
    return sorted({name[len(prefix):].split("/", 1)[0] for name in parameter_names if name.startswith(prefix)})


def node_settings(node: str, get_param: Callable, set_param: Optional[Callable] = None,
                  private_names: Optional[Iterable[str]] = None):
    """The settings dataclass of `node`: the YAML values, each replaced by `get_param("~<key>")`
    (rospy's) where that private parameter is set (a car's nodes.yaml loaded by the launch file,
    or a launch argument). With `set_param` (rospy's) every setting is written back to the
    private namespace, so that `rosparam get` shows what the node runs with.

    `private_names` (see `private_parameter_names`) are the private parameters set for the
    node; one that is neither a field nor in OTHER_PRIVATE/EXTRA_PRIVATE is an InputError
    naming it. Without them (tests, the headless race) no such check is made.
    """
    if node not in NODE_SETTINGS:
        raise InputError("no settings are defined for node %r; known: %s" % (node, sorted(NODE_SETTINGS)))
    path = config_path(NODES_FILE)
    sections = load_yaml(path, "node settings") or {}
    if node not in sections:
        raise InputError("%s has no section %r" % (path, node))
    settings = dataclass_from_dict(NODE_SETTINGS[node], sections[node], "%s: %s" % (path, node), required=True)
    overrides = {}
    for field in dataclasses.fields(settings):
        value = get_param("~" + field.name, _UNSET)
        if value is not _UNSET:
            value = check_value(value, field.type, "private parameter ~%s of %s" % (field.name, node))
            # ~degraded/stop_after overrides one key, ~inputs/state/publishers one list
            overrides[field.name] = merged(getattr(settings, field.name), value)
    if private_names is not None:
        known = {field.name for field in dataclasses.fields(settings)}
        known.update(OTHER_PRIVATE.get(node, ()), EXTRA_PRIVATE)
        unknown = sorted(set(private_names) - known)
        if unknown:
            raise InputError("unknown private parameter(s) %s of %s (misspelled?); known: %s"
                             % (", ".join("~" + name for name in unknown), node, ", ".join(sorted(known))))
    settings = dataclasses.replace(settings, **overrides)
    if set_param is not None:
        for field in dataclasses.fields(settings):
            set_param("~" + field.name, getattr(settings, field.name))
    return settings


def namespace_car_id(namespace: str, default: str = "ego") -> str:
    """The car id a node's namespace names (rospy.get_namespace(): "/ego/" -> "ego"); `default` at the root."""
    return namespace.strip("/") or default
