"""The headless race: `Racer` builds what a race needs once per process and races through the
session (`session.race.RaceSession`), whose docstring says how a race runs.

One Racer per process: a parallel runner makes one in each worker so that the MPCC solvers are
compiled or loaded, and the predictors' models read, once per process, not once per race. A race
with several OVs has a controller per car with an obstacle slot per other car (at most K) and a
predictor per OV (each recalibrates on its own), kept apart from the head-to-head race's.
"""
import json
from dataclasses import replace
from pathlib import Path
from typing import Dict

from ..control import MPCCConfig, MPCCController
from ..control.policies import load_policy, policy_file
from ..errors import InputError
from ..paths import config_path, default_track_path
from ..prediction.online import GuardedPredictor
from ..prediction.registry import create_predictor
from ..session.config import RaceConfig
from ..session.race import CarParts, LoopSettings, RaceOutcome, RaceSession
from ..track import Track
from ..vehicle import VehicleParams
from ..vehicle_state import EV, opponent_names


class Racer:
    """Runs races, keeping the track, controllers and predictors it built for the next race."""

    def __init__(self):
        self._built: Dict[tuple, object] = {}

    def _get(self, key: tuple, build):
        if key not in self._built:
            self._built[key] = build()
        return self._built[key]

    @staticmethod
    def _track_path(config: RaceConfig) -> str:
        return config.track_path or str(default_track_path())

    def track(self, config: RaceConfig) -> Track:
        path = self._track_path(config)
        return self._get(("track", path), lambda: Track.from_yaml(path))

    def _params(self) -> VehicleParams:
        return self._get(("vehicle",), VehicleParams.from_yaml)

    def _nominal(self, config: RaceConfig, path: Path, read) -> MPCCConfig:
        """The MPCC config of the file at `path` (`read()` checks and reads it) on the race's back end
        and solver time limit."""
        def nominal():
            mpcc = read()
            if config.backend is not None:
                mpcc = mpcc.with_backend(config.backend)
            if config.solver_time_limit is not None:
                mpcc = replace(mpcc, solver=replace(mpcc.solver, max_wall_time=float(config.solver_time_limit)))
            return mpcc

        return self._get(("nominal", str(path.resolve()), config.backend, config.solver_time_limit), nominal)

    def _car(self, config: RaceConfig, name: str, role: str, path: Path, read) -> CarParts:
        """The parts of car `name` from the MPCC file at `path`, which `read()` checks and reads, for a
        race of `config.policies` OVs (a controller for as many other cars)."""
        track = self.track(config)
        others = len(config.policies)
        key = ("mpcc", name, self._track_path(config), str(path.resolve()), config.backend, config.solver_time_limit,
               others)
        config_of_file = self._nominal(config, path, read)
        controller = self._get(key, lambda: MPCCController(track, self._params(), config_of_file, opponents=others))
        return CarParts(name, role, controller, config_of_file)

    def _switch_configs(self, config: RaceConfig, ov: CarParts) -> Dict[str, MPCCConfig]:
        """The MPCC config of every policy the OV switches to; InputError for one whose structure the
        running controller cannot take."""
        configs = {}
        for switch in config.switches:
            mpcc = self._nominal(config, policy_file(switch.policy), lambda p=switch.policy: load_policy(p))
            if (mpcc.structure_key() != ov.nominal.structure_key()
                    or mpcc.solver.solver_settings() != ov.nominal.solver.solver_settings()):
                raise InputError("policy switch %s: its MPCC's structure or solver settings differ from %s's; a "
                                 "switch changes numbers only (weights, limits, blocking)" % (switch, config.policy))
            configs[switch.policy] = mpcc
        return configs

    def _predictor(self, config: RaceConfig, opponent: int = 0) -> GuardedPredictor:
        """The EV's predictor of OV number `opponent` (each OV its own, with its own recalibration)."""
        track = self.track(config)
        options = json.dumps(config.predictor_options, sort_keys=True, default=str)
        key = ("predictor", self._track_path(config), config.predictor, options) + ((opponent,) if opponent else ())
        return self._get(key, lambda: GuardedPredictor(create_predictor(config.predictor, track,
                                                                        config.predictor_options), track))

    def session(self, config: RaceConfig) -> RaceSession:
        """A session of `config`'s race on this Racer's parts (not yet reset)."""
        config.validate()
        track = self.track(config)
        ego_path = config_path(config.ego_mpcc)
        cars = [self._car(config, EV, "ego", ego_path, lambda: MPCCConfig.from_yaml(ego_path))]
        for name, policy in zip(opponent_names(len(config.policies)), config.policies):
            cars.append(self._car(config, name, "opponent", policy_file(policy), lambda p=policy: load_policy(p)))
        cars[1].switches = self._switch_configs(config, cars[1])
        cav = self._get(("ov_view", self._track_path(config)), lambda: create_predictor("cav", track, {}))
        predictors = [self._predictor(config, index) for index in range(len(config.policies))]
        return RaceSession(config, track, self._params(), cars, predictors, cav,
                           self._get(("loop settings",), LoopSettings.from_nodes_yaml))

    def run(self, config: RaceConfig) -> RaceOutcome:
        session = self.session(config)
        session.reset()
        return session.run()
