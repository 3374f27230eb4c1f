"""result.json of a race: its schema version and the one-line summary every command prints.

Schema 2 (this engine): every car driven through its control loop; per car (`ev`, `ov`) the
`supervisor` counts of control periods in each mode (`session.control_loop.MODES`) and the
`solver` counts of every solve's outcome (`control.SOLVER_OUTCOMES`, summing to `solves`) with the
`backend`; `predictions_lost`: prediction periods without a prediction (an input older than
predictor_node's lost_after). A result without `schema_version` is schema 1 (the race loop that
called the MPCC directly).
"""
from ..control import SOLVER_OUTCOMES
from .control_loop import MODES

SCHEMA_VERSION = 2


def schema_version(result: dict) -> int:
    return int(result.get("schema_version", 1))


def loop_lines(result: dict) -> list:
    """Per car, its control loop's periods in each mode and its solves by outcome (none for schema 1)."""
    lines = []
    for car, label in (("ev", "EV"), ("ov", "OV")):
        modes, solver = result.get("supervisor", {}).get(car), result.get("solver", {}).get(car)
        if not modes or not solver:
            continue
        lines.append("%s loop: %s periods; %s solves: %s" % (
            label, ", ".join("%s %d" % (mode, modes[mode]) for mode in MODES if modes.get(mode)),
            solver.get("backend"), ", ".join("%s %d" % (outcome, solver[outcome]) for outcome in SOLVER_OUTCOMES
                                             if solver.get(outcome))))
    return lines


def summary_line(result: dict) -> str:
    """One line: who raced whom, laps, overtakes, collisions, the EV's solve times and solver
    outcomes, and the step-12 coverage where predictions were scored."""
    solve = result["solve_time_ms"]
    line = ("%s vs %s OV (seed %d): %d/%d laps in %.1f s (%s), %d overtake(s), %d minor / %d major collision(s), "
            "EV left track: %s, EV solve p50/p99/max %.1f/%.1f/%.1f ms"
            % (result["predictor"], result["policy"], result["seed"], result["laps_completed"], result["laps"],
               result["duration_s"], result["end_reason"], result["overtakes"], result["collisions_minor"],
               result["collisions_major"], result["ev_left_track"], solve["p50"] or 0.0, solve["p99"] or 0.0,
               solve["max"] or 0.0))
    solver = result.get("solver", {}).get("ev")
    if solver:
        line += " (%s: %s)" % (solver["backend"], ", ".join("%d %s" % (solver[key], key) for key in SOLVER_OUTCOMES
                                                           if solver.get(key)))
    if result.get("prediction_coverage_2sigma") is not None:
        line += ("; step-12 coverage 1/2-sigma %.2f/%.2f (nominal 0.39/0.86, calibration %s)"
                 % (result["prediction_coverage_1sigma"], result["prediction_coverage_2sigma"],
                    result["prediction_calibration"]["mode"]))
    return line
