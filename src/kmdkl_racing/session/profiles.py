"""The simulation profiles (config/sim.yaml `profiles`) and the seeded draws a race makes from them.

`ideal` is the world without uncertainty: every consumer reads the true state, commands act
at once, the plant is the nominal car. `realistic` is what the cars live with, each part
switchable in the YAML:

- `estimation`: each car's MPCC gets its own GTSAM estimate from simulated sensors
  (`session.senses`), and the other car's state arrives through the exchange (latency drawn
  per message, drops), checked like state_exchange;
- `actuation`: a command acts after a fixed dead time, the steering through a servo model
  (`sim.actuation`);
- `plant`: the plant's parameters drawn per race, plus process noise (`sim.plant`), while
  the MPCCs and the predictor keep config/vehicle.yaml;
- `driver`: the opponent's policy parameters drawn per race from the ranges its policy file
  gives (`control`'s driver variation).

Every draw comes from the race's seed, one independent stream per part, so that one seed is
one car wherever it races (the headless race, sim_node, mpcc_node, state_exchange). This
module imports no estimator: the nodes read their profile through it without loading GTSAM.
"""
import dataclasses
import zlib
from dataclasses import dataclass
from typing import Optional

import numpy as np

from ..config_files import dataclass_from_dict, load_yaml
from ..errors import InputError
from ..sim.actuation import ActuationConfig
from ..sim.link import DelayedLink, LinkConfig
from ..sim.plant import PlantVariation, ProcessNoise
from ..sim.world import World


@dataclass(frozen=True)
class EstimationSettings:
    """Whether each car drives on its own estimate; the estimator and sensor files (under config/)."""

    enabled: bool
    estimator: str
    sensors: str


@dataclass(frozen=True)
class DriverSettings:
    """Whether the opponent's policy parameters are drawn per race (ranges in the policy file)."""

    enabled: bool


@dataclass(frozen=True)
class SimulationProfile:
    """One profile of config/sim.yaml `profiles`; a part that is absent is off."""

    estimation: Optional[EstimationSettings] = None
    exchange: Optional[LinkConfig] = None
    actuation: Optional[ActuationConfig] = None
    plant: Optional[PlantVariation] = None
    driver: Optional[DriverSettings] = None

    @classmethod
    def from_dict(cls, data, where: str) -> "SimulationProfile":
        profile = dataclass_from_dict(cls, data, where) if data else cls()  # an absent part is off; a present one complete
        for name in ("exchange", "actuation", "plant"):
            part = getattr(profile, name)
            if part is not None:
                part.check("%s: %s" % (where, name))
        if profile.uses("exchange") and not profile.uses("estimation"):
            raise InputError("%s: exchange needs estimation (the exchanged states are the estimates)" % where)
        return profile

    def uses(self, part: str) -> bool:
        """Whether `part` is present and enabled."""
        settings = getattr(self, part)
        return settings is not None and settings.enabled

    @property
    def ideal(self) -> bool:
        return not any(self.uses(field.name) for field in dataclasses.fields(self))


def profiles_from_dict(data, where: str) -> dict:
    """name -> SimulationProfile of the `profiles` section."""
    if not isinstance(data, dict) or not data:
        raise InputError("%s must map profile names to their parts" % where)
    return {str(name): SimulationProfile.from_dict(part, "%s: %s" % (where, name)) for name, part in data.items()}


def profile_named(profiles: dict, name: str, path) -> SimulationProfile:
    """The profile `name` of a simulator file's `profiles` (see profiles_from_dict)."""
    if name not in profiles:
        raise InputError("%s: unknown simulation profile %r; choose one of %s" % (path, name, ", ".join(profiles)))
    return profiles[name]


def load_profile(name: str, path) -> SimulationProfile:
    """The profile `name` of the simulator YAML at `path` (config/sim.yaml's layout)."""
    data = load_yaml(path, "simulator config")
    profiles = profiles_from_dict(data.get("profiles") if isinstance(data, dict) else None, "%s: profiles" % path)
    return profile_named(profiles, name, path)


def stream_seed(seed: int, stream: int, *key: int) -> int:
    """An independent integer seed per random stream of a race (plant, noise, sensors, links,
    driver), and per `key` within a stream (a car's own link in the ROS race)."""
    return int(np.random.SeedSequence([int(seed), stream, *key]).generate_state(1)[0])


PLANT_STREAM, NOISE_STREAM, SENSOR_STREAM, LINK_STREAM, DRIVER_STREAM = range(1, 6)


def stream_rng(seed: int, stream: int, *key: int) -> np.random.Generator:
    return np.random.default_rng(stream_seed(seed, stream, *key))


def drawn_plant(profile: SimulationProfile, nominal, seed: int):
    """(DrawnPlant, ProcessNoise) of the race `seed` (None, None without the plant part): the one
    draw the headless race and sim_node make, so that one seed is one car wherever it races."""
    if not profile.uses("plant"):
        return None, None
    return (profile.plant.draw(nominal, stream_rng(seed, PLANT_STREAM)),
            ProcessNoise(profile.plant.acceleration_noise, stream_rng(seed, NOISE_STREAM)))


def drawn_world(track, nominal, world_config, profile: SimulationProfile, seed: int):
    """(World, DrawnPlant or None) of race `seed`: the world on the drawn plant with its process noise
    (the nominal car without the plant part), as the headless race and sim_node build it."""
    drawn, noise = drawn_plant(profile, nominal, seed)
    return World(track, nominal if drawn is None else drawn.params, world_config, process_noise=noise), drawn


def drawn_link(profile: SimulationProfile, seed: int, car_id: str) -> Optional[DelayedLink]:
    """The lossy link into car `car_id`'s state_exchange in the ROS race `seed` (None without the
    exchange part): the profile's latency and drop rate, drawn from a stream of its own per car."""
    if not profile.uses("exchange"):
        return None
    return DelayedLink(profile.exchange, stream_rng(seed, LINK_STREAM, zlib.crc32(car_id.encode())))


def drawn_driver(profile: SimulationProfile, policy, seed: int, opponent: int = 0):
    """(MPCC config, drawn values) of the driver of OV number `opponent` (0: the first, the only one
    of a head-to-head race) in race `seed` (the policy's own config and {} without the driver
    part), as the headless race and mpcc_node draw it. The first OV draws from the driver stream
    itself, as before races had several; OV k > 0 from that stream keyed by k."""
    if not profile.uses("driver"):
        return policy, {}
    key = (int(opponent),) if opponent else ()
    return policy.drawn_driver(stream_rng(seed, DRIVER_STREAM, *key))


