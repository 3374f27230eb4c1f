"""The control loop's counts in mpcc_node's diagnostics, and reading them back (race_monitor).

mpcc_node adds one key per solver outcome ("solves converged": "17") and per control-loop mode
("periods fresh": "230") to its status, so that whoever listens on /diagnostics (the race monitor
writing the ROS race's result.json, an operator) gets the same counts as a headless race's result.
"""
from typing import Dict, Iterable, Optional, Tuple

SOLVES_KEY, PERIODS_KEY, BACKEND_KEY = "solves", "periods", "backend"


def loop_counts(values: Iterable[Tuple[str, str]]) -> Optional[Dict[str, dict]]:
    """{"supervisor": mode -> periods, "solver": outcome -> solves, "backend", "solves"} from a
    status's (key, value) pairs; None when they hold no such counts (not an mpcc_node status)."""
    supervisor, solver, backend = {}, {}, None
    for key, value in values:
        name, _, item = key.partition(" ")
        if name == BACKEND_KEY and not item:
            backend = value
        elif item and name in (SOLVES_KEY, PERIODS_KEY):
            try:
                count = int(value)
            except ValueError:
                continue
            (solver if name == SOLVES_KEY else supervisor)[item] = count
    if not solver and not supervisor:
        return None
    return {"supervisor": supervisor, "solver": dict(solver, backend=backend, solves=sum(solver.values()))}
