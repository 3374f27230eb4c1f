"""race.png: the track, every car's path, where collisions and overtakes happened, and beside it the
moment of the pass: the OV's predicted 1- and 2-sigma ellipses the EV was given, and the EV's plan.

Both races draw it: the headless race from its log (`session.race`), the ROS race (race_monitor)
from what `sim.monitor.RaceMonitor` kept. The moment is the last prediction made at least
MOMENT_LEAD s before the EV's first overtake; in a race without one, the prediction made when the
cars were closest. A log without predictions (or plans) gets the track panel alone.
"""
import math
from pathlib import Path
from typing import Dict, List, Optional, Tuple

import numpy as np

from ..metrics import covariance_ellipse
from ..track import Track
from .result import RaceResult

MOMENT_LEAD = 0.5   # s before the pass: the EV planning its way past the OV's ellipses
FUTURE = 1.2        # s of the OV's true path drawn after the moment (the prediction's horizon)


def _times(log: Dict[str, np.ndarray], car: str) -> np.ndarray:
    """The sample times of a car's states: the headless log's ticks, or the ROS monitor's per-car stamps."""
    return np.asarray(log.get("%s_t" % car, log.get("t", ())), dtype=float)


def _at(times: np.ndarray, states: np.ndarray, t: float) -> Optional[np.ndarray]:
    if not len(times):
        return None
    return states[min(int(np.searchsorted(times, t)), len(times) - 1)]


def race_moment(log: Dict[str, np.ndarray]) -> Optional[dict]:
    """What the EV was given and planned at the moment of its first pass (or when the cars were
    closest): {"t" (the log's clock), "race_t" (s since the race's first sample), "why", "ev", "ov" (states), "mean", "cov", "one_sigma" (per step), "plan" (xy),
    "future" (the OV's true xy over the next FUTURE s)}; None without predictions, plans or states."""
    pred_t = np.asarray(log.get("pred_t", ()), dtype=float)
    ev, ov = np.asarray(log.get("ev_state", ())), np.asarray(log.get("ov_state", ()))
    ev_t, ov_t = _times(log, "ev"), _times(log, "ov")
    if not len(pred_t) or len(ev) < 2 or len(ov) < 2 or len(ev_t) != len(ev) or len(ov_t) != len(ov):
        return None
    passes = np.asarray(log.get("overtake_t", ()), dtype=float)
    if len(passes):
        target, why = float(passes[0]) - MOMENT_LEAD, "%.1f s before the EV passed the OV" % MOMENT_LEAD
    else:
        ov_xy = np.column_stack([np.interp(ev_t, ov_t, ov[:, 0]), np.interp(ev_t, ov_t, ov[:, 1])])
        target, why = float(ev_t[int(np.argmin(np.hypot(*(ev[:, :2] - ov_xy).T)))]), "the cars closest (no pass)"
    k = max(int(np.searchsorted(pred_t, target, side="right")) - 1, 0)
    t = float(pred_t[k])
    if "ev_plan_states" in log:  # the headless log: the plan of the tick the prediction was used at
        plan = np.asarray(log["ev_plan_states"])[min(int(np.searchsorted(np.asarray(log["t"]), t)),
                                                     len(log["t"]) - 1), :, :2]
    elif len(log.get("ev_plan_t", ())):
        i = max(int(np.searchsorted(np.asarray(log["ev_plan_t"]), t, side="right")) - 1, 0)
        plan = np.asarray(log["ev_plan_xy"][i])
    else:
        return None
    scale = log.get("pred_one_sigma_scale")
    one_sigma = np.asarray(scale[k], dtype=float) if scale is not None and len(scale) > k else None
    future = (ov_t >= t) & (ov_t <= t + FUTURE)
    return {"t": t, "race_t": t - float(ev_t[0]), "why": why, "ev": _at(ev_t, ev, t), "ov": _at(ov_t, ov, t),
            "mean": np.asarray(log["pred_xy_mean"][k], dtype=float), "cov": np.asarray(log["pred_xy_cov"][k], dtype=float),
            "one_sigma": one_sigma if one_sigma is not None and len(one_sigma) else
            np.ones(len(log["pred_xy_mean"][k])), "plan": plan, "future": ov[future, :2]}


def _track(axes, track: Track) -> None:
    lines = track.boundaries()
    axes.plot(*lines["left"].T, color="black", linewidth=1.2)
    axes.plot(*lines["right"].T, color="black", linewidth=1.2)
    axes.plot(*lines["center"].T, color="0.7", linewidth=0.8, linestyle="--")


def _moment(axes, track: Track, moment: dict, result: RaceResult) -> None:
    from matplotlib.patches import Ellipse

    _track(axes, track)
    mean, cov, one_sigma = moment["mean"], moment["cov"], moment["one_sigma"]
    for step in range(len(mean)):
        for k, variance, alpha, label in ((2.0, 1.0, 0.12, "predicted OV, 2σ"), (1.0, float(one_sigma[step]), 0.28,
                                                                                  "predicted OV, 1σ")):
            width, height, angle = covariance_ellipse(cov[step] * variance + 1e-9 * np.eye(2), k)
            axes.add_patch(Ellipse(tuple(mean[step]), width, height, angle=math.degrees(angle), color="tab:blue",
                                   alpha=alpha, linewidth=0, label=label if step == 0 else None))
    axes.plot(mean[:, 0], mean[:, 1], color="tab:blue", marker=".", markersize=4, linewidth=1.0,
              label="predicted OV mean (%d steps)" % len(mean))
    if len(moment["future"]):
        axes.plot(moment["future"][:, 0], moment["future"][:, 1], color="tab:red", linewidth=1.5,
                  label="OV, what it then did")
    axes.plot(moment["plan"][:, 0], moment["plan"][:, 1], color="tab:green", marker=".", markersize=4,
              linewidth=1.0, label="EV's plan")
    for state, colour, label in ((moment["ev"], "tab:green", "EV"), (moment["ov"], "tab:red", "OV")):
        axes.plot(state[0], state[1], marker="s", color=colour, markersize=8, linestyle="none", label=label)
    points = np.vstack([mean, moment["plan"], moment["ev"][None, :2], moment["ov"][None, :2]]
                       + ([moment["future"]] if len(moment["future"]) else []))
    low, high = points.min(axis=0) - 0.6, points.max(axis=0) + 0.6
    half = max(high - low) / 2.0
    centre = (low + high) / 2.0
    axes.set_xlim(centre[0] - half, centre[0] + half)
    axes.set_ylim(centre[1] - half, centre[1] + half)
    axes.set_aspect("equal")
    axes.set_xlabel("x (m)")
    axes.set_title("t = %.1f s, %s: what %s predicted and the EV planned" % (moment["race_t"], moment["why"],
                                                                          result.predictor), fontsize=8)
    axes.legend(loc="upper center", bbox_to_anchor=(0.5, -0.07), ncol=4, fontsize=7)


FURTHER_OV_COLOURS = ("tab:purple", "tab:brown", "tab:pink", "tab:olive", "tab:cyan")


def car_paths(result: RaceResult) -> List[Tuple[str, str, str]]:
    """(log key, colour, label) of every car's path: the EV, the OV, then each further OV of a
    multi-opponent race (`result.opponents`) in grid order."""
    paths = [("ev_state", "tab:green", "EV"), ("ov_state", "tab:red", "OV (%s)" % result.policy)]
    for index, opponent in enumerate((result.opponents or [])[1:]):
        paths.append(("%s_state" % opponent.car, FURTHER_OV_COLOURS[index % len(FURTHER_OV_COLOURS)],
                      "%s (%s)" % (opponent.car.upper(), opponent.policy)))
    return paths


def plot_race(track: Track, log: Dict[str, np.ndarray], result: RaceResult, path) -> Path:
    """Draw one race from its log into a PNG at `path` (matplotlib, Agg): the whole race, and beside
    it the moment of the pass where the log has the predictions and plans for it."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    moment = race_moment(log)
    figure, panels = plt.subplots(1, 2 if moment else 1, figsize=(14.5, 7.0) if moment else (7.5, 7.0), dpi=110)
    axes = panels[0] if moment else panels
    _track(axes, track)
    for key, colour, label in car_paths(result):
        states = log.get(key, ())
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
    if moment:
        _moment(panels[1], track, moment, result)
    figure.tight_layout()
    path = Path(path)
    figure.savefig(path)
    plt.close(figure)
    return path
