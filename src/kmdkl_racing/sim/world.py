"""The physics of the cars on the track: one `World`, stepped by the headless race and the ROS sim node.

Every physics step (`WorldConfig.dt`) the world integrates each car's vehicle model under
its zero-order-held command, resolves contacts between footprints (`sim.collision`),
projects every car onto the track (Frenet state, unwrapped progress, laps, track bounds)
and keeps a list of contact episodes.

Laps: a car's `progress` is its unwrapped centreline progress, continuous across the lap
line (s = 0); it has completed `laps` laps once it has advanced that many track lengths
past its starting progress, so cars starting at different places race equal distances.
Progress grows by the change of the projected s each step, but never by more than a car on
the track could make in that step (speed x dt / (1 - |curvature|max x W/2)): a car far
off the track near an arc's centre, where the Frenet projection is singular and s jumps,
gains nothing by cutting across (its progress then trails its s by the jump).

Track bounds: a car is off the track while its centre of gravity is farther than half the
track width from the centreline (|e_lat| > W/2, the paper's X_track).

Contact episodes: consecutive contacts of the same two cars, less than `contact_gap` s
apart, are ONE episode (counted once however many physics steps it spans). Every episode is
a collision, classified as exactly one of:

- **major**, if any of these holds:
    (a) the approach speed along the contact normal exceeds `major_normal_speed` (m/s) at
        any contact of the episode (a crash, not a nudge);
    (b) the penetration depth exceeds `major_depth` (m) at any contact;
    (c) within `major_window` s after the episode's first contact, a car of the pair that
        was on the track at that contact gets more than `major_off_track` m beyond the track
        edge, or a car whose |e_psi| was at most `major_heading_error` rad at that contact
        exceeds it (pushed off or spun round);
- **minor** otherwise (any other contact, touching included).
"""
import itertools
from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import Dict, List, Optional, Sequence, Tuple

import numpy as np

from ..config_files import dataclass_from_dict, load_yaml
from ..errors import InputError, TruthLeak
from ..paths import config_path
from ..track import Track
from ..vehicle import NX, VehicleModel, VehicleParams
from .collision import footprint_contact, resolve_contact


@dataclass(frozen=True)
class WorldConfig:
    """Physics step, contact response and the major-collision thresholds: config/sim.yaml
    `world`, where each is explained (every key required there)."""

    dt: float                   # s, physics step
    substeps: int               # RK4 substeps per physics step
    restitution: float          # normal restitution of a car-to-car contact
    contact_gap: float          # s without contact that separates two episodes
    major_normal_speed: float   # m/s
    major_depth: float          # m
    major_off_track: float      # m beyond the track edge
    major_heading_error: float  # rad
    major_window: float         # s

    @classmethod
    def from_yaml(cls, path=None) -> "WorldConfig":
        """The `world` section of config/sim.yaml (or of the simulator YAML at `path`)."""
        path = path or config_path("sim.yaml")
        data = load_yaml(path, "simulator config")
        return cls.from_dict(data.get("world") if isinstance(data, dict) else None, "%s: world" % path)

    @classmethod
    def from_dict(cls, data: Optional[dict], where: str = "world") -> "WorldConfig":
        config = dataclass_from_dict(cls, data, where, required=True)
        config.check(where)
        return config

    def check(self, where: str) -> None:
        """Raise InputError (naming `where`) for settings no world can run with."""
        if self.dt <= 0.0 or self.substeps < 1:
            raise InputError("%s: dt must be positive and substeps >= 1" % where)
        if not 0.0 <= self.restitution <= 1.0:
            raise InputError("%s: restitution must lie in [0, 1], got %r" % (where, self.restitution))


@dataclass
class ContactEpisode:
    """One collision between two cars: consecutive contacts less than `contact_gap` apart."""

    cars: Tuple[str, str]
    start_time: float
    point: np.ndarray                 # (2,) where it first happened
    last_time: float
    max_normal_speed: float
    max_depth: float
    reasons: List[str] = field(default_factory=list)
    on_track_at_start: Dict[str, bool] = field(default_factory=dict)
    heading_ok_at_start: Dict[str, bool] = field(default_factory=dict)

    @property
    def major(self) -> bool:
        """Major once any criterion of the module docstring held; `reasons` names each one once."""
        return bool(self.reasons)

    @property
    def severity(self) -> str:
        return "major" if self.major else "minor"

    def add_reason(self, reason: str) -> None:
        if reason not in self.reasons:
            self.reasons.append(reason)

    def to_dict(self) -> dict:
        return {"cars": list(self.cars), "time": self.start_time, "end_time": self.last_time,
                "x": float(self.point[0]), "y": float(self.point[1]), "severity": self.severity,
                "reasons": list(self.reasons), "max_normal_speed": self.max_normal_speed,
                "max_depth": self.max_depth}


class _Car:
    """Mutable per-car bookkeeping of the world."""

    def __init__(self, state: np.ndarray, frenet: np.ndarray, start_progress: float):
        self.state = state
        self.command = np.zeros(2)
        self.frenet = frenet
        self.progress = start_progress
        self.start_progress = start_progress
        self.left_track = False


class _Sealed(dict):
    """What `World.sealed` puts in place of the cars and episodes: every read raises TruthLeak."""

    def __init__(self, who: str):
        super().__init__()
        self.who = who

    def _leak(self, *_args, **_kwargs):
        raise TruthLeak("%s read the true state of the world" % self.who)

    __getitem__ = __iter__ = __len__ = __contains__ = get = items = keys = values = _leak


class World:
    """Cars on a track, stepped together at the physics step with zero-order-hold commands."""

    def __init__(self, track: Track, params: VehicleParams, config: Optional[WorldConfig] = None,
                 process_noise=None):
        """`config` None: the world settings of config/sim.yaml; `process_noise`: optional
        `sim.plant.ProcessNoise` added to the velocities every step."""
        self.track = track
        self.params = params
        self.config = config = config or WorldConfig.from_yaml()
        self.process_noise = process_noise
        self.model = VehicleModel(params, dt=config.dt, substeps=config.substeps)
        sharpest = max(abs(segment.curvature) for segment in track.segments)
        self._progress_gain = 1.0 / (1.0 - sharpest * track.width / 2.0)
        self.time = 0.0
        self.steps = 0
        self.episodes: List[ContactEpisode] = []
        self._cars: Dict[str, _Car] = {}

    # ------------------------------------------------------------------ set-up
    def reset(self, states: Dict[str, Sequence[float]], time: float = 0.0,
              progress: Optional[Dict[str, float]] = None) -> None:
        """Place the cars (name -> state (6,)); `progress` optionally sets their unwrapped progress.

        Raises ValueError when two footprints overlap or a car is off the track, because a
        race cannot start like that.
        """
        self.time = float(time)
        self.steps = 0
        self.episodes = []
        self._cars = {}
        for name, state in states.items():
            state = np.array(state, dtype=float).reshape(NX)
            frenet = self._project(state[None, :], None)[0]
            start = frenet[0] if progress is None else float(progress[name])
            if abs(self.track.gap(start, frenet[0])) > 1e-6:
                raise ValueError("progress %.3f of car %s does not match its position s=%.3f"
                                 % (start, name, frenet[0]))
            self._cars[name] = _Car(state, frenet, start)
            if abs(frenet[1]) > self.track.width / 2.0:
                raise ValueError("car %s starts off the track (e_lat %.3f m)" % (name, frenet[1]))
        for a, b in self._pairs():
            if footprint_contact(self._cars[a].state, self._cars[b].state,
                                 self.params.length, self.params.width) is not None:
                raise ValueError("cars %s and %s start with overlapping footprints" % (a, b))

    @contextmanager
    def sealed(self, who: str):
        """While inside, any read of a car's true state or of the contacts raises TruthLeak: what
        runs there (a car's software) sees only what its senses gave it. The clock stays readable."""
        cars, episodes = self._cars, self.episodes
        self._cars = self.episodes = _Sealed(who)
        try:
            yield
        finally:
            self._cars, self.episodes = cars, episodes

    @property
    def names(self) -> List[str]:
        return list(self._cars)

    def _pairs(self):
        return itertools.combinations(self._cars, 2)

    # ------------------------------------------------------------------ per-car views
    def set_command(self, name: str, command) -> None:
        """Hold `command` [F_xx, delta] (saturated to the actuator limits) until the next call."""
        self._cars[name].command = self.model.clip_control(command)

    def state(self, name: str) -> np.ndarray:
        return self._cars[name].state.copy()

    def command(self, name: str) -> np.ndarray:
        return self._cars[name].command.copy()

    def frenet(self, name: str) -> np.ndarray:
        """[s, e_lat, e_psi, v_lon] with s in [0, lap)."""
        return self._cars[name].frenet.copy()

    def progress(self, name: str) -> float:
        """Unwrapped progress (m), continuous across the lap line."""
        return self._cars[name].progress

    def laps(self, name: str) -> int:
        """Completed laps since the car's start."""
        car = self._cars[name]
        return max(int(np.floor((car.progress - car.start_progress) / self.track.length + 1e-9)), 0)

    def off_track(self, name: str) -> bool:
        return bool(abs(self._cars[name].frenet[1]) > self.track.width / 2.0)

    def left_track(self, name: str) -> bool:
        """Whether the car has been off the track at any physics step since the reset."""
        return self._cars[name].left_track

    def has_major_collision(self) -> bool:
        return any(episode.major for episode in self.episodes)

    # ------------------------------------------------------------------ stepping
    def step(self) -> None:
        """Advance every car by one physics step."""
        names = self.names
        states = np.stack([self._cars[n].state for n in names])
        commands = np.stack([self._cars[n].command for n in names])
        stepped = self.model.step_batch(states, commands)
        if self.process_noise is not None:
            stepped = stepped + self.process_noise.velocity_increments(len(names), self.config.dt)
        for name, state in zip(names, stepped):
            self._cars[name].state = state
        self.steps += 1
        self.time += self.config.dt
        touched = []
        for a, b in self._pairs():
            contact = footprint_contact(self._cars[a].state, self._cars[b].state,
                                        self.params.length, self.params.width)
            if contact is not None:
                self._cars[a].state, self._cars[b].state = resolve_contact(
                    self._cars[a].state, self._cars[b].state, contact, self.params, self.config.restitution)
                touched.append(((a, b), contact))
        self._update_frenet()
        for cars, contact in touched:
            self._record_contact(cars, contact)
        self._assess_open_episodes()

    def advance(self, duration: float) -> None:
        """Step until `duration` s more have passed (rounded to whole physics steps)."""
        for _ in range(int(round(duration / self.config.dt))):
            self.step()

    def _project(self, states: np.ndarray, near_s: Optional[np.ndarray]) -> np.ndarray:
        s, e_lat, e_psi = self.track.to_frenet(states[:, 0], states[:, 1], states[:, 2], near_s=near_s)
        return np.column_stack([s, e_lat, e_psi, states[:, 3]])

    def _update_frenet(self) -> None:
        names = self.names
        states = np.stack([self._cars[n].state for n in names])
        previous = np.array([self._cars[n].frenet[0] for n in names])
        for name, frenet, s_before in zip(names, self._project(states, previous), previous):
            car = self._cars[name]
            limit = self._progress_gain * (np.hypot(car.state[3], car.state[4]) + 0.1) * self.config.dt
            car.progress += float(np.clip(self.track.gap(frenet[0], s_before), -limit, limit))
            car.frenet = frenet
            car.left_track = car.left_track or self.off_track(name)

    # ------------------------------------------------------------------ contact episodes
    def _record_contact(self, cars: Tuple[str, str], contact) -> None:
        episode = next((e for e in reversed(self.episodes) if e.cars == cars), None)
        if episode is None or self.time - episode.last_time > self.config.contact_gap + 1e-9:
            episode = ContactEpisode(
                cars, self.time, contact.point.copy(), self.time, 0.0, 0.0,
                on_track_at_start={n: not self.off_track(n) for n in cars},
                heading_ok_at_start={n: bool(abs(self._cars[n].frenet[2]) <= self.config.major_heading_error)
                                     for n in cars})
            self.episodes.append(episode)
        episode.last_time = self.time
        episode.max_normal_speed = max(episode.max_normal_speed, contact.normal_speed)
        episode.max_depth = max(episode.max_depth, contact.depth)
        if contact.normal_speed > self.config.major_normal_speed:
            episode.add_reason("approach speed above %.2f m/s" % self.config.major_normal_speed)
        if contact.depth > self.config.major_depth:
            episode.add_reason("penetration above %.3f m" % self.config.major_depth)

    def _assess_open_episodes(self) -> None:
        for episode in self.episodes:
            if self.time - episode.start_time > self.config.major_window + 1e-9:
                continue
            for name in episode.cars:
                beyond_edge = abs(self._cars[name].frenet[1]) - self.track.width / 2.0
                if episode.on_track_at_start[name] and beyond_edge > self.config.major_off_track:
                    episode.add_reason("%s pushed off the track" % name)
                heading_error = abs(self._cars[name].frenet[2])
                if episode.heading_ok_at_start[name] and heading_error > self.config.major_heading_error:
                    episode.add_reason("%s spun round" % name)
