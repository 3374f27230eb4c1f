"""result.json of a race, typed: `RaceResult`, its schema version and the lines every command prints.

Every reader (the race and demo commands, the plot, the experiment's summary and tables, generate,
race_monitor, tools/compare_runs.py) goes through `RaceResult`: `RaceResult.from_dict` checks a
result.json's keys against the schema (a missing or unknown key is an error naming it), and
`to_dict` writes the same flat JSON every earlier run has, so committed results stay readable.

Schema 2 (this engine): every car driven through its control loop; per car (`ev`, `ov`) the
`supervisor` counts of control periods in each mode (`session.control_loop.MODES`) and the
`solver` counts of every solve's outcome (`control.SOLVER_OUTCOMES`, summing to `solves`) with the
`backend`; `predictions_lost`: prediction periods without a prediction (an input older than
predictor_node's lost_after). A result without `schema_version` is schema 1 (the race loop that
called the MPCC directly): no `supervisor`, `solver` or `predictions_lost`.

Which race wrote which keys: the headless race (`session.race`) all but `rates_hz` and
`real_time_factor`, which only the ROS race (race_monitor) measures; the ROS race has no scores,
`start`, `wall_time_s` or `predictions_lost`; the realism keys (`profile` ... `driver`) are those
of a race that was not ideal; `package_version`, the release that raced, both races since 0.3.0
(an older result.json has none).

The opponents (headless races since the multi-opponent race, issue 28; optional keys, so the schema
stays 2 and every earlier result reads as it did): `opponents`, one `OpponentResult` per OV in grid
order (`car` (`ov`, `ov2`, ...), `policy`, the EV's `collisions_major` and `collisions_minor` with
it and how often it was `overtaken` by the EV, its `laps_completed`, `left_track` and drawn
`driver`, the EV's `predictions` of it, their `predictor_fallbacks` and step-N
`prediction_coverage_1sigma`, `_2sigma` and `prediction_coverage_band_2sigma`), and
`ev_final_position` (1: the EV leads at the end; by unwrapped progress). The totals stay as they
were: `overtakes` and `collisions_*` count every OV's (the collisions between OVs too: a
`collisions` episode names its two cars); `policy`, the `ov_*` keys, the `prediction_*` scores,
`predictions`, `predictor_fallbacks`, `driver` and `policy_switches` are the first OV's (those of
the head-to-head race), `predictions_lost` every OV's; `supervisor`, `solver`, `start` and
`missed_periods` have an entry per car.
"""
import json
from dataclasses import MISSING, asdict, dataclass, field, fields
from pathlib import Path
from typing import Any, Dict, List, Optional

from ..control import SOLVER_OUTCOMES
from .control_loop import MODES

SCHEMA_VERSION = 2

Timing = Dict[str, Optional[float]]  # timing.summary_ms: mean, p50, p99, max in ms (None without any)


@dataclass
class OpponentResult:
    """One OV of a race (result.json `opponents`); every key required."""

    car: str                          # ov, ov2, ov3, ... (vehicle_state.opponent_names)
    policy: str
    collisions_major: int             # the EV's collisions with this car
    collisions_minor: int
    overtaken: int                    # the EV's completed overtakes of this car
    laps_completed: int               # this car's
    left_track: bool
    driver: Optional[Dict[str, float]]   # its drawn driver (None without the profile's driver part)
    predictions: int                  # the EV's predictions of it (none while out of its radius)
    predictor_fallbacks: int
    prediction_coverage_1sigma: Optional[float]   # step N, as the race's (session.scores.prediction_scores)
    prediction_coverage_2sigma: Optional[float]
    prediction_coverage_band_2sigma: Optional[float]

    @classmethod
    def from_dict(cls, data: Any, source: str) -> "OpponentResult":
        """An `opponents` entry; an unknown or missing key is a ValueError naming `source`."""
        if not isinstance(data, dict):
            raise ValueError("%s: an opponents entry is a mapping, not %s" % (source, type(data).__name__))
        names = [f.name for f in fields(cls)]
        unknown = sorted(str(key) for key in set(data) - set(names))
        missing = [name for name in names if name not in data]
        if unknown or missing:
            raise ValueError("%s: opponents entry %s" % (source, "; ".join(
                text for text in ("unknown key(s) %s" % ", ".join(unknown) if unknown else "",
                                  "key(s) missing: %s" % ", ".join(missing) if missing else "") if text)))
        return cls(**data)


@dataclass
class RaceResult:
    """One race's outcome (result.json). The fields without a default every race writes."""

    policy: str
    predictor: str
    seed: int
    laps: int
    end_reason: str                   # laps | major_collision | time_limit | no_start (ROS)
    laps_completed: int               # the EV's
    ov_laps_completed: int
    overtakes: int                    # the EV's completed overtakes (OvertakeDetector)
    overtake_times: List[float]       # s since the start, one per overtake
    collisions_minor: int
    collisions_major: int
    ev_left_track: bool
    ov_left_track: bool
    solve_time_ms: Timing             # the EV's MPCC solves
    ov_solve_time_ms: Timing
    ev_fallback_rate: float           # share of control periods without an accepted solve
    ov_fallback_rate: float
    prediction_time_ms: Timing
    predictions: int
    predictor_fallbacks: int          # predictions made by the CAV stand-in
    duration_s: float                 # simulated time
    schema_version: int = SCHEMA_VERSION
    collisions: List[dict] = field(default_factory=list)   # sim.collision episodes (to_dict)
    supervisor: Dict[str, Dict[str, int]] = field(default_factory=dict)   # car -> mode -> periods
    solver: Dict[str, Dict[str, Any]] = field(default_factory=dict)       # car -> backend and outcome counts
    missed_periods: Optional[Dict[str, dict]] = None       # timing.overruns per computation
    predictions_lost: Optional[int] = None
    predictor_fallback_reasons: Dict[str, int] = field(default_factory=dict)
    wall_time_s: Optional[float] = None
    start: Optional[Dict[str, dict]] = None                # car -> progress and state at the start
    # how well the predictions held the OV (session.scores.prediction_scores)
    prediction_coverage_1sigma: Optional[float] = None
    prediction_coverage_2sigma: Optional[float] = None
    prediction_coverage_band_1sigma: Optional[float] = None   # the same over the predictions made in the band
    prediction_coverage_band_2sigma: Optional[float] = None
    prediction_nll_median: Optional[float] = None
    ood_flag_fraction: Optional[float] = None
    prediction_calibration: Optional[dict] = None
    policy_switches: List[dict] = field(default_factory=list)   # per OV policy switch: t, to, delays (scores.ood_flag_delays)
    ood_reaction: Optional[dict] = None                     # OODReaction's settings and the share reacting
    # a race that was not ideal (session.senses.realism_summary)
    profile: Optional[str] = None
    plant: Optional[dict] = None
    estimation_error: Optional[dict] = None
    exchange: Optional[dict] = None
    actuation: Optional[dict] = None
    driver: Optional[dict] = None
    # the release that raced (kmdkl_racing.release.VERSION; both races write it, results made before 0.3.0 lack it)
    package_version: Optional[str] = None
    # every OV (OpponentResult) and the EV's place at the end (the headless race since issue 28)
    opponents: Optional[List[OpponentResult]] = None   # one per OV, in grid order (OpponentResult)
    ev_final_position: Optional[int] = None            # 1: the EV leads at the end (unwrapped progress)
    # the ROS race (race_monitor)
    runner: Optional[str] = None                            # "roslaunch"
    rates_hz: Optional[Dict[str, Optional[float]]] = None
    real_time_factor: Optional[float] = None

    @classmethod
    def from_dict(cls, data: dict, source: str = "result") -> "RaceResult":
        """A result.json's content; a key the schema does not know or a required one missing is a
        ValueError naming `source`."""
        if not isinstance(data, dict):
            raise ValueError("%s: a race result is a mapping, not %s" % (source, type(data).__name__))
        version = data.get("schema_version", 1)
        if isinstance(version, bool) or not isinstance(version, int):
            raise ValueError("%s: schema_version must be an integer, got %r" % (source, version))
        if version > SCHEMA_VERSION:
            raise ValueError("%s: schema %d is newer than this package's (%d): update kmdkl_racing"
                             % (source, version, SCHEMA_VERSION))
        known = {f.name for f in fields(cls)}
        unknown = sorted(str(key) for key in set(data) - known)  # keys of a dict made in code may be of any type
        if unknown:
            raise ValueError("%s: unknown result key(s) %s" % (source, ", ".join(unknown)))
        missing = sorted(name for name in REQUIRED if name not in data)
        if missing:
            raise ValueError("%s: result key(s) missing: %s" % (source, ", ".join(missing)))
        values = dict(data, schema_version=version)
        if values.get("opponents") is not None:
            if not isinstance(values["opponents"], list):
                raise ValueError("%s: opponents must be a list, not %s" % (source, type(values["opponents"]).__name__))
            values["opponents"] = [entry if isinstance(entry, OpponentResult)
                                   else OpponentResult.from_dict(entry, source) for entry in values["opponents"]]
        return cls(**values)

    @classmethod
    def from_record(cls, record: dict) -> "RaceResult":
        """A race of results.json's `races` (`apps.summary`): its result, with its collisions kept beside it."""
        return cls.from_dict(dict(record["result"], collisions=record.get("collisions", [])),
                             record.get("directory", "results.json race"))

    @classmethod
    def load(cls, path) -> "RaceResult":
        path = Path(path)
        try:
            data = json.loads(path.read_text())
        except (OSError, json.JSONDecodeError) as error:
            raise ValueError("%s: cannot read the race result: %s" % (path, error)) from error
        return cls.from_dict(data, str(path))

    def to_dict(self, collisions: bool = True) -> dict:
        """The JSON content; `collisions=False` leaves the per-episode list out (results.json keeps
        it beside the result)."""
        data = asdict(self)
        if not collisions:
            del data["collisions"]
        return data

    def write(self, path) -> None:
        with open(path, "w") as handle:
            json.dump(self.to_dict(), handle, indent=1, sort_keys=True)

    def loop_lines(self) -> List[str]:
        """Per car, its control loop's periods in each mode and its solves by outcome (none for schema 1)."""
        lines = []
        cars = [("ev", "EV"), ("ov", "OV")] + [(car, car.upper()) for car in self.supervisor if car not in ("ev", "ov")]
        for car, label in cars:
            modes, solver = self.supervisor.get(car), self.solver.get(car)
            if not modes or not solver:
                continue
            lines.append("%s loop: %s periods; %s solves: %s" % (
                label, ", ".join("%s %d" % (mode, modes[mode]) for mode in MODES if modes.get(mode)),
                solver.get("backend"), ", ".join("%s %d" % (outcome, solver[outcome]) for outcome in SOLVER_OUTCOMES
                                                 if solver.get(outcome))))
        return lines

    def summary_line(self) -> str:
        """One line: who raced whom, laps, overtakes, collisions, the EV's solve times and solver
        outcomes, and the step-12 coverage where predictions were scored."""
        solve = self.solve_time_ms
        several = bool(self.opponents) and len(self.opponents) > 1
        rivals = "%s OVs" % ", ".join(entry.policy for entry in self.opponents) if several else "%s OV" % self.policy
        line = ("%s vs %s (seed %d): %d/%d laps in %.1f s (%s), %d overtake(s), %d minor / %d major "
                "collision(s), EV left track: %s, EV solve p50/p99/max %.1f/%.1f/%.1f ms"
                % (self.predictor, rivals, self.seed, self.laps_completed, self.laps, self.duration_s,
                   self.end_reason, self.overtakes, self.collisions_minor, self.collisions_major, self.ev_left_track,
                   solve["p50"] or 0.0, solve["p99"] or 0.0, solve["max"] or 0.0))
        solver = self.solver.get("ev")
        if solver:
            line += " (%s: %s)" % (solver["backend"], ", ".join("%d %s" % (solver[key], key) for key in SOLVER_OUTCOMES
                                                               if solver.get(key)))
        if self.prediction_coverage_2sigma is not None:
            line += ("; step-12 coverage 1/2-sigma %.2f/%.2f (nominal 0.39/0.86, calibration %s)"
                     % (self.prediction_coverage_1sigma, self.prediction_coverage_2sigma,
                        (self.prediction_calibration or {}).get("mode", "none")))
            if self.prediction_coverage_band_2sigma is not None:
                line += ", in the band %.2f/%.2f" % (self.prediction_coverage_band_1sigma,
                                                     self.prediction_coverage_band_2sigma)
        if several:
            line += "; EV finished in position %d of %d; per OV: %s" % (
                self.ev_final_position, len(self.opponents) + 1, ", ".join(
                    "%s (%s) %d overtaken, %d/%d minor/major, %d predictions" % (
                        entry.car, entry.policy, entry.overtaken, entry.collisions_minor, entry.collisions_major,
                        entry.predictions) for entry in self.opponents))
        for switch in self.policy_switches:
            delay = switch["ood_flag_after_s"]
            line += "; OV switched to %s at %.1f s (OOD flag %s)" % (
                switch["to"], switch["t"], "never raised" if delay is None else "after %.1f s" % delay)
        return line


#: the keys every result.json has (the fields without a default)
REQUIRED = tuple(f.name for f in fields(RaceResult) if f.default is MISSING and f.default_factory is MISSING)
