"""race.png: the track, both cars' paths, and where collisions and overtakes happened."""
from pathlib import Path
from typing import Dict

import numpy as np

from ..track import Track
from .result import RaceResult


def plot_race(track: Track, log: Dict[str, np.ndarray], result: RaceResult, path) -> Path:
    """Draw one race from its log (see `apps.race`) into a PNG at `path` (matplotlib, Agg)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figure, axes = plt.subplots(figsize=(7.5, 7.0), dpi=110)
    lines = track.boundaries()
    axes.plot(*lines["left"].T, color="black", linewidth=1.2)
    axes.plot(*lines["right"].T, color="black", linewidth=1.2)
    axes.plot(*lines["center"].T, color="0.7", linewidth=0.8, linestyle="--")
    for key, colour, label in (("ev_state", "tab:blue", "EV"), ("ov_state", "tab:red", "OV (%s)" % result.policy)):
        states = log[key]
        if len(states):
            axes.plot(states[:, 0], states[:, 1], color=colour, linewidth=1.0, label=label)
            axes.plot(states[0, 0], states[0, 1], marker="o", color=colour, markersize=6, linestyle="none")
    major = log["collision_major"]
    for mask, marker, label in ((~major, "x", "minor collision"), (major, "X", "major collision")):
        points = log["collision_xy"][mask]
        if len(points):
            axes.plot(points[:, 0], points[:, 1], marker=marker, color="darkorange" if marker == "x" else "purple",
                      markersize=10, markeredgewidth=2, linestyle="none", label=label)
    if len(log["overtake_xy"]):
        axes.plot(log["overtake_xy"][:, 0], log["overtake_xy"][:, 1], marker="*", color="green", markersize=14,
                  linestyle="none", label="overtake")
    axes.set_aspect("equal")
    axes.set_xlabel("x (m)")
    axes.set_ylabel("y (m)")
    axes.set_title("%s vs %s OV, seed %d: %d lap(s), %d overtake(s), %d minor / %d major collision(s), %s"
                   % (result.predictor, result.policy, result.seed, result.laps_completed,
                      result.overtakes, result.collisions_minor, result.collisions_major,
                      result.end_reason), fontsize=8)
    axes.legend(loc="best", fontsize=8)
    figure.tight_layout()
    path = Path(path)
    figure.savefig(path)
    plt.close(figure)
    return path
