"""The definition of one race (`RaceConfig`: config/sim.yaml's settings and the race's own
choices) and its seeded starting grid (`starting_states`).

Start (seeded by `RaceConfig.seed`, independent of policy and predictor, so every predictor
meets the same grids): the OV anywhere on the lap, the EV a random centreline gap behind it,
each at its own random lateral offset, aligned with the track, moving at a random moderate
speed with the yaw rate of its path; grids whose footprints overlap are redrawn. With several
OVs (`RaceConfig.opponents`) each further OV starts a random gap ahead of the one before, drawn
after the first two cars' numbers, so a one-opponent grid is the one it always was: the EV
starts last.

End: after the EV has completed `laps` laps, at the first major collision (when
`stop_on_major`), or at the time limit (`laps * time_limit_per_lap` simulated seconds, or
`max_duration` if that is shorter: a short race for tests and smoke runs).
"""
from dataclasses import asdict, dataclass, field, fields, replace
from pathlib import Path
from typing import Any, Dict, List, NamedTuple, Optional, Tuple

import numpy as np

from ..config_files import dataclass_from_dict, load_yaml
from ..control.config import BACKENDS
from ..control.policies import load_policy
from ..errors import InputError
from ..paths import config_path
from ..prediction.registry import predictor_names
from ..sim.collision import footprint_contact
from ..sim.world import WorldConfig
from ..track import Track
from ..vehicle import VehicleParams
from ..vehicle_state import EV, opponent_names
from .profiles import SimulationProfile, profile_named, profiles_from_dict

MAX_START_DRAWS = 100
DEFAULT_PREDICTION_RADIUS = 6.0  # m along the track (a third of the shipped 18 m lap)


def in_prediction_range(track: Track, own_s: float, other_s: Optional[float], radius: float) -> bool:
    """Whether the EV predicts and plans against another car: within `radius` m along the track,
    ahead or behind (its own progress `own_s`, the other's newest received `other_s`); one of
    unknown position (None) counts as in range, so that the EV's loop treats it as unseen. The
    headless race and the ROS nodes decide by this one rule."""
    return other_s is None or abs(float(track.gap(other_s, own_s))) <= radius


class InputAge(NamedTuple):
    """How old the inputs of one prediction are: `lost` (the reason no prediction is made: one of the
    two states older than `lost_after`) or `stale` (the reason CAV stands in: older than
    `state_timeout`), each None when it does not apply."""

    lost: Optional[str]
    stale: Optional[str]


def input_age(now: float, own_stamp: float, other_stamp: float, state_timeout: float, lost_after: float) -> InputAge:
    """The age rule of a prediction of another car from the own state and its state at `now`; the
    headless race and predictor_node decide by this one rule (`session.opponent_predictions`)."""
    ages = {"own": now - own_stamp, "opponent": now - other_stamp}
    oldest = max(ages, key=ages.get)
    if ages[oldest] > lost_after:
        return InputAge("%s state lost (%.1f s old): not predicting" % (oldest, ages[oldest]), None)
    return InputAge(None, "%s state %.2f s old" % (oldest, ages[oldest]) if ages[oldest] > state_timeout else None)


#: m, s_own - s_other: another car this close behind, where a blocking or yielding driver's term acts
#: (every shipped policy's blocking range is at most 4 m) and the obstacle constraints switch on (4 m)
CLOSE_BEHIND = (0.0, 4.0)


def close_behind(track: Track, own_s: float, other_s: Optional[float]) -> bool:
    """Whether another car (its newest known progress `other_s`; None: unknown) is `CLOSE_BEHIND` a car
    at `own_s`. The headless race, the ROS opponent and the switch scores decide by this one rule."""
    if other_s is None:
        return False
    gap = float(track.gap(own_s, other_s))
    return CLOSE_BEHIND[0] <= gap <= CLOSE_BEHIND[1]


@dataclass(frozen=True)
class StartConfig:
    """Ranges [low, high] of the uniformly drawn starting grid (config/sim.yaml `start`, every key required)."""

    gap: Tuple[float, float]
    lateral: Tuple[float, float]
    speed: Tuple[float, float]

    def check(self, where: str) -> None:
        """Raise InputError (naming `where`) for a range whose low end is above its high end."""
        for f in fields(self):
            low, high = getattr(self, f.name)
            if low > high:
                raise InputError("%s: %s must be [low, high] with low <= high, got %r" % (where, f.name, [low, high]))


@dataclass(frozen=True)
class RaceSettings:
    """config/sim.yaml `race` (every key required there; the module docstring explains them)."""

    laps: int
    stop_on_major: bool
    time_limit_per_lap: float
    control_rate: float
    prediction_rate: float
    overtake_hold: float
    ego_mpcc: str
    solver_time_limit: Optional[float]
    profile: str


@dataclass(frozen=True)
class SimulatorFile:
    """config/sim.yaml: the world's physics, the race settings, the starting grid and the
    simulation profiles (`session.profiles.profiles_from_dict` reads them)."""

    world: WorldConfig
    race: RaceSettings
    start: StartConfig
    profiles: Dict[str, Any]


@dataclass(frozen=True)
class OODReaction:
    """How the EV reacts while its prediction's out-of-distribution flag is up (a race choice,
    `RaceConfig.ood_reaction`; `prediction.calibration`): its MPCC keeps `k_sigma` standard
    deviations around the OV instead of its file's, and/or drives at most `speed_limit` m/s
    while the OV is within `near` m of centreline ahead or behind. None: no change (the default:
    no reaction, as config/experiment_ood.yaml chose). The MPCC file's numbers come back when the
    flag drops."""

    k_sigma: Optional[float] = None
    speed_limit: Optional[float] = None
    near: float = 3.0

    @property
    def active(self) -> bool:
        return self.k_sigma is not None or self.speed_limit is not None

    def check(self) -> None:
        for name in ("k_sigma", "speed_limit"):
            value = getattr(self, name)
            if value is not None and (isinstance(value, bool) or not isinstance(value, (int, float)) or value <= 0.0):
                raise InputError("ood_reaction.%s must be a positive number or null, got %r" % (name, value))
        if not self.near > 0.0:
            raise InputError("ood_reaction.near must be positive, got %r" % self.near)

    def applied(self, config, near: bool):
        """The EV's MPCC config while reacting (`near`: the OV is within `near` m)."""
        if self.k_sigma is not None:
            config = replace(config, obstacle=replace(config.obstacle, k_sigma=float(self.k_sigma)))
        if self.speed_limit is not None and near:
            config = replace(config, speed_limit=min(float(self.speed_limit), config.speed_limit))
        return config


@dataclass(frozen=True)
class PolicySwitch:
    """The OV changes policy mid-race: from `at` simulated seconds after the start it drives
    `policy` (a shipped name or a policy file), with that policy's driver drawn for the race's seed
    as at the start; with `when_close`, at the first control period from then on with another car
    `CLOSE_BEHIND` it (as the OV sees it), so that the switch meets the situation in which the drivers
    differ. Its MPCC must have the first policy's structure (horizon, dt, substeps, disks, back end):
    the running controller takes the new numbers (`MPCCController.config`)."""

    at: float
    policy: str
    when_close: bool = False

    FORM = "POLICY@SECONDS[+close]"

    @classmethod
    def parse(cls, text: str) -> "PolicySwitch":
        """`POLICY@SECONDS` or `POLICY@SECONDS+close`, e.g. `cooperative@20` (the form of `race --switch`)."""
        policy, separator, at = str(text).rpartition("@")
        if not separator or not policy:
            raise InputError("a policy switch is %s (e.g. cooperative@20, cooperative@10+close), got %r"
                             % (cls.FORM, text))
        at, plus, trigger = at.partition("+")
        if plus and trigger != "close":
            raise InputError("a policy switch is %s: the only trigger after '+' is 'close', got %r"
                             % (cls.FORM, trigger))
        try:
            seconds = float(at)
        except ValueError:
            raise InputError("a policy switch is %s: %r is not a number of seconds" % (cls.FORM, at)) from None
        return cls(seconds, policy, bool(plus))

    @classmethod
    def parse_list(cls, text: str) -> Tuple["PolicySwitch", ...]:
        """`POLICY@SECONDS[+close][,...]` (mpcc_node's `switch` setting), checked, in time order."""
        switches = sorted((cls.parse(part.strip()) for part in str(text or "").split(",") if part.strip()),
                          key=lambda switch: switch.at)
        for switch in switches:
            switch.check()
        return tuple(switches)

    def __str__(self) -> str:
        return "%s@%g%s" % (self.policy, self.at, "+close" if self.when_close else "")

    def due(self, elapsed: float, close: Optional[bool]) -> bool:
        """Whether the switch happens now, `elapsed` s after the start, `close`: whether another car is
        `CLOSE_BEHIND` the OV (None: not known yet this period, so only a timed switch can be due)."""
        if elapsed < self.at - 1e-9:
            return False
        return not self.when_close or bool(close)

    def check(self) -> None:
        if isinstance(self.at, bool) or not isinstance(self.at, (int, float)) or not 0.0 < self.at < float("inf"):
            raise InputError("policy switch %s: the time must be a positive number of seconds" % (self,))
        load_policy(self.policy)


@dataclass(frozen=True)
class RaceConfig(RaceSettings):
    """Everything that defines one race; picklable, so a process pool can take it.

    The settings of config/sim.yaml (`RaceSettings`, `world`, `start`, and `simulation`: the
    profile that `profile` names) and the race's own choices, which no YAML sets, so they keep
    defaults here (those of `kmdkl-racing race`): the OV's policy (a shipped name or a policy
    file, see `control.policies`), the EV's predictor, the seed of the grid, max_duration (s, a
    cap for short runs; None: no cap), track_path (None: the shipped track), predictor_options
    (e.g. {"calibration": "none"}), ood_reaction (`OODReaction`; default: none), backend (both cars'
    MPCC solver back end, `control.config.BACKENDS`; None: their MPCC files' own), switches (the
    OV's policy switches, `PolicySwitch`, in time order; none by default; with several OVs the
    first one's).

    More than one OV: `opponents` gives every OV's policy in grid order (empty: the one OV of
    `policy`; when given, `policy` is its first, which `from_yaml` fills in). The OVs are named
    `vehicle_state.opponent_names`: `ov`, `ov2`, `ov3`, ... The EV predicts an OV only while it is
    within `prediction_radius` m along the track (ahead or behind, by the EV's own estimate and the
    OV's newest received state; default DEFAULT_PREDICTION_RADIUS); its MPCC plans against those
    predictions. A race with one OV predicts it wherever it is, as the head-to-head race always has.
    """

    world: WorldConfig
    start: StartConfig
    simulation: SimulationProfile
    policy: str = "aggressive"
    predictor: str = "cav"
    seed: int = 0
    max_duration: Optional[float] = None
    track_path: Optional[str] = None
    predictor_options: Dict = field(default_factory=dict)
    ood_reaction: OODReaction = field(default_factory=OODReaction)
    backend: Optional[str] = None
    switches: Tuple[PolicySwitch, ...] = ()
    opponents: Tuple[str, ...] = ()
    prediction_radius: float = DEFAULT_PREDICTION_RADIUS

    @classmethod
    def from_yaml(cls, path=None, **choices) -> "RaceConfig":
        """The settings of config/sim.yaml (or `path`) with the race's `choices`, which may also
        override the settings (e.g. laps, or `profile`: one of the file's `profiles`)."""
        path = Path(path) if path else config_path("sim.yaml")
        sim = dataclass_from_dict(SimulatorFile, load_yaml(path, "simulator config"), str(path), required=True)
        sim.world.check("%s: world" % path)
        sim.start.check("%s: start" % path)
        profiles = profiles_from_dict(sim.profiles, "%s: profiles" % path)
        values = dict({f.name: getattr(sim.race, f.name) for f in fields(RaceSettings)}, world=sim.world,
                      start=sim.start)
        values.update(choices)
        if values.get("opponents"):
            values["opponents"] = tuple(values["opponents"])
            values.setdefault("policy", values["opponents"][0])
        config = cls(simulation=profile_named(profiles, values["profile"], path), **values)
        config.validate()
        return config

    def validate(self) -> None:
        """Raise InputError for settings no race can run with (a bad policy file included)."""
        for policy in self.policies:
            load_policy(policy)
        if self.opponents and self.opponents[0] != self.policy:
            raise InputError("policy %r is not the first of the opponents %s: give the OVs' policies once, in "
                             "opponents" % (self.policy, ", ".join(self.opponents)))
        radius = self.prediction_radius
        if isinstance(radius, bool) or not isinstance(radius, (int, float)) or not radius > 0.0:
            raise InputError("prediction_radius must be a positive number of metres, got %r" % (radius,))
        if self.predictor not in predictor_names():
            raise InputError("unknown predictor %r; choose one of %s" % (self.predictor, ", ".join(predictor_names())))
        if self.laps < 1:
            raise InputError("laps must be at least 1, got %r" % self.laps)
        self.ood_reaction.check()
        for switch in self.switches:
            switch.check()
        times = [switch.at for switch in self.switches]
        if times != sorted(times) or len(set(times)) != len(times):
            raise InputError("policy switches must be in time order, one per time, got %s"
                             % ", ".join(str(switch) for switch in self.switches))
        if self.backend is not None and self.backend not in BACKENDS:
            raise InputError("unknown MPCC back end %r; choose one of %s" % (self.backend, ", ".join(BACKENDS)))
        for name in ("max_duration", "solver_time_limit"):
            value = getattr(self, name)
            if value is not None and (isinstance(value, bool) or not isinstance(value, (int, float)) or value <= 0.0):
                raise InputError("%s must be a positive number of seconds or null, got %r" % (name, value))
        physics_per_control = 1.0 / (self.control_rate * self.world.dt)
        controls_per_prediction = self.control_rate / self.prediction_rate
        for what, ratio in (("the control period / physics step", physics_per_control),
                            ("the prediction period / control period", controls_per_prediction)):
            if ratio < 1.0 - 1e-9 or abs(ratio - round(ratio)) > 1e-6:
                raise InputError("%s must be a whole number, got %.4f (control_rate %g Hz, prediction_rate "
                                 "%g Hz, physics dt %g s)" % (what, ratio, self.control_rate,
                                                              self.prediction_rate, self.world.dt))

    @property
    def policies(self) -> Tuple[str, ...]:
        """Every OV's policy, in grid order."""
        return tuple(self.opponents) or (self.policy,)

    @property
    def time_limit(self) -> float:
        """Simulated seconds after which the race stops: laps x time_limit_per_lap, or max_duration if sooner."""
        limit = self.laps * self.time_limit_per_lap
        return limit if self.max_duration is None else min(limit, self.max_duration)

    @property
    def physics_per_control(self) -> int:
        return int(round(1.0 / (self.control_rate * self.world.dt)))

    @property
    def controls_per_prediction(self) -> int:
        return int(round(self.control_rate / self.prediction_rate))

    def to_dict(self) -> dict:
        return asdict(self)


def starting_states(track: Track, start: StartConfig, rng: np.random.Generator, params: VehicleParams,
                    opponents: int = 1) -> Tuple[Dict[str, np.ndarray], Dict[str, float]]:
    """A random grid of the EV and `opponents` OVs: car states and unwrapped progress (the EV's
    behind the first OV's, each further OV ahead of the one before)."""
    names: List[str] = [EV, *opponent_names(opponents)]
    for _ in range(MAX_START_DRAWS):
        s_ov = rng.uniform(0.0, track.length)
        gap = rng.uniform(*start.gap)
        lateral = list(rng.uniform(*start.lateral, size=2))
        speed = list(rng.uniform(*start.speed, size=2))
        progress = {EV: s_ov - gap, names[1]: s_ov}
        for ahead, name in zip(names[1:], names[2:]):
            progress[name] = progress[ahead] + rng.uniform(*start.gap)
            lateral.append(rng.uniform(*start.lateral))
            speed.append(rng.uniform(*start.speed))
        if progress[names[-1]] - progress[EV] >= track.length - start.gap[0]:
            continue
        states = {}
        for index, name in enumerate(names):
            s = track.wrap(progress[name])
            x, y, psi = track.to_cartesian(s, lateral[index], 0.0)
            curvature = float(track.curvature(s))
            yaw_rate = speed[index] * curvature / (1.0 - curvature * lateral[index])
            states[name] = np.array([float(x), float(y), float(psi), speed[index], 0.0, yaw_rate])
        if all(footprint_contact(states[a], states[b], params.length, params.width) is None
               for i, a in enumerate(names) for b in names[i + 1:]):
            return states, progress
    raise InputError("no starting grid without overlapping cars in %d draws; widen start.gap" % MAX_START_DRAWS)


