"""What the nodes' diagnostics carry besides their own health: the release, and the control loop's counts.

Every node's updater is `stamp_release`d: each status it publishes has the key "release" with the
package's version (`kmdkl_racing.release.VERSION`), so `rostopic echo /diagnostics` or
rqt_robot_monitor on the base station shows which release every node of both cars runs.

mpcc_node adds one key per solver outcome ("solves converged": "17") and per control-loop mode
("periods fresh": "230") to its status, so that whoever listens on /diagnostics (the race monitor
writing the ROS race's result.json, an operator) gets the same counts as a headless race's result.
"""
from typing import Dict, Iterable, Optional, Tuple

from ..release import VERSION

SOLVES_KEY, PERIODS_KEY, BACKEND_KEY = "solves", "periods", "backend"
RELEASE_KEY = "release"


def stamp_release(updater, release: str = VERSION):
    """`updater` (a diagnostic_updater.Updater), each status it publishes from now on carrying
    RELEASE_KEY: `release` (its task statuses, its start-up and broadcast ones alike); returned."""
    publish = updater.publish

    def publish_with_release(message):
        for status in message if isinstance(message, list) else [message]:
            status.add(RELEASE_KEY, release)
        publish(message)

    updater.publish = publish_with_release
    return updater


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
