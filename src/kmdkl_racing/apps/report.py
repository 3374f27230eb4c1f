"""The experiment's outputs: results.json, report.md and its figures (matplotlib, Agg).

report.md is made from results.json's content (`tables`), the figures from the races' logs.
"""
import datetime
import json
import math
import subprocess
from pathlib import Path
from typing import Dict, List, Optional, Sequence

import numpy as np

from ..control.policies import policy_name
from ..paths import package_root
from ..track import Track
from .. import metrics
from . import tables
from .experiment import TABLE, RaceJob, load_race
from .scoring import close_behind, prediction_rows
from .tables import display

COLORS = {"nmpc": "tab:gray", "cav": "tab:brown", "dnn": "tab:purple", "gpr": "tab:green", "dkl": "tab:orange",
          "kmdkl": "tab:blue"}


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def json_ready(value):
    """NaN and infinities become None (JSON has no NaN); numpy scalars become Python numbers."""
    if isinstance(value, dict):
        return {str(k): json_ready(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_ready(v) for v in value]
    if isinstance(value, (np.floating, float)):
        return float(value) if math.isfinite(value) else None
    if isinstance(value, np.integer):
        return int(value)
    if isinstance(value, np.bool_):
        return bool(value)
    return value


def git_commit() -> str:
    try:
        output = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=str(package_root()),
                                stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, timeout=10)
        return output.stdout.decode().strip() or "unknown"
    except (OSError, subprocess.SubprocessError):
        return "unknown"


def _color(label: str, index: int):
    return COLORS.get(label, "C%d" % (index % 10))


def plot_nll(unseen_nll: Dict[str, List[np.ndarray]], policy: str, path: Path) -> Optional[Path]:
    """Histograms of the last-step NLL against the unseen policy in the band (the paper's Fig. 7)."""
    values = {label: np.concatenate(groups) if groups else np.zeros(0) for label, groups in unseen_nll.items()}
    values = {label: v[np.isfinite(v)] for label, v in values.items()}
    values = {label: v for label, v in values.items() if v.size}
    if not values:
        return None
    plt = _pyplot()
    figure, axes = plt.subplots(figsize=(6.5, 4.0), dpi=110)
    # NLLs of overconfident predictors reach thousands: bins equal on a symmetric log axis
    # (linear within +-1) show the well-calibrated peak and the long tails in one figure
    everything = np.concatenate(list(values.values()))
    squash = lambda v: np.sign(v) * np.log10(1.0 + np.abs(v))
    unsquash = lambda u: np.sign(u) * (10.0 ** np.abs(u) - 1.0)
    low, high = squash(everything.min()), squash(everything.max())
    bins = unsquash(np.linspace(low, high if high > low else low + 1.0, 50))
    for index, (label, nll) in enumerate(values.items()):
        axes.hist(nll, bins=bins, histtype="step", linewidth=1.8, color=_color(label, index),
                  weights=np.full(nll.size, 1.0 / nll.size),
                  label="%s (median %.2f, %d)" % (display(label), float(np.median(nll)), nll.size))
    axes.set_xscale("symlog", linthresh=1.0)
    axes.set_xlabel("NLL of the actual OV position at the last prediction step")
    axes.set_ylabel("fraction of the predictions")
    axes.set_title("Unseen (%s) OV policy, in the band with its term active" % policy, fontsize=10)
    axes.legend(fontsize=8)
    figure.tight_layout()
    figure.savefig(path)
    plt.close(figure)
    return path


def plot_calibration(results: dict, path: Path) -> Optional[Path]:
    """Fraction of actual OV positions inside the predicted 1- and 2-sigma ellipses per step: open loop
    on the common logs (band windows of the trained policies) and closed loop (Table I races)."""
    panels = []
    groups = (results.get("open_loop") or {}).get("groups", {})
    if "trained" in groups:
        panels.append(("open loop, common logs (band)", groups["trained"]["band"]["predictors"]))
    if results["table"]:
        panels.append(("closed loop, Table I races (scored)", results["table"]))
    if not panels:
        return None
    plt = _pyplot()
    figure, axes = plt.subplots(1, len(panels), figsize=(5.5 * len(panels), 4.0), dpi=110, squeeze=False)
    for axis, (title, data) in zip(axes[0], panels):
        for index, (label, row) in enumerate(data.items()):
            for k, style in ((1, "-"), (2, "--")):
                coverage = [np.nan if v is None else v for v in row["coverage"]["%dsigma" % k]]
                if coverage:
                    axis.plot(np.arange(1, len(coverage) + 1), coverage, style, color=_color(label, index),
                              label=display(label) if k == 1 else None)
        for k in (1, 2):
            axis.axhline(metrics.NOMINAL_COVERAGE[k], color="black", linewidth=0.8, linestyle=":")
        axis.set_ylim(0, 1.02)
        axis.set_xlabel("prediction step (0.1 s each)")
        axis.set_ylabel("fraction inside the ellipse (solid 1σ, dashed 2σ)")
        axis.set_title("%s (nominal 39%% / 86%% dotted)" % title, fontsize=9)
        axis.legend(fontsize=7, loc="lower right")
    figure.tight_layout()
    figure.savefig(path)
    plt.close(figure)
    return path


def _ellipse(axis, mean, cov, k, color, alpha):
    from matplotlib.patches import Ellipse

    width, height, angle = metrics.covariance_ellipse(np.asarray(cov) + 1e-9 * np.eye(2), k)
    axis.add_patch(Ellipse(mean, width, height, angle=math.degrees(angle), facecolor=color, edgecolor=color,
                           alpha=alpha))


def plot_snapshots(track: Track, jobs: Sequence[RaceJob], out, dt: float, count: int, proximity, start_s: float,
                   path: Path, label: str) -> Optional[Path]:
    """Moments with the EV close behind the OV: plan, prediction ellipses, actual future (Fig. 6)."""
    chosen = []
    policies = sorted({job.policy for job in jobs if job.study == TABLE}, reverse=True)
    ordered = sorted((job for job in jobs if job.study == TABLE and job.label == label),
                     key=lambda job: (job.index, policies.index(job.policy)))  # alternate the policies
    for job in ordered:
        _, log = load_race(job, out)
        if not len(log["pred_t"]):
            continue
        close = close_behind(track, log, proximity, start_s, dt)
        candidates = np.flatnonzero(close)
        if candidates.size:
            chosen.append((job, log, int(candidates[len(candidates) // 2])))
        if len(chosen) >= count:
            break
    if not chosen:
        return None
    plt = _pyplot()
    columns = min(2, len(chosen))
    rows_count = int(math.ceil(len(chosen) / columns))
    figure, axes = plt.subplots(rows_count, columns, figsize=(5.0 * columns, 4.6 * rows_count), dpi=110,
                                squeeze=False)
    lines = track.boundaries()
    for axis, (job, log, k) in zip(axes.ravel(), chosen):
        row = prediction_rows(log)[k]
        t0 = log["pred_t"][k]
        for key in ("left", "right"):
            axis.plot(*lines[key].T, color="black", linewidth=1.0)
        future = (log["t"] >= t0) & (log["t"] <= t0 + log["pred_xy_mean"].shape[1] * dt)
        for k_sigma, alpha in ((2, 0.12), (1, 0.25)):
            for step in range(log["pred_xy_mean"].shape[1]):
                _ellipse(axis, log["pred_xy_mean"][k, step], log["pred_xy_cov"][k, step], k_sigma, "tab:blue", alpha)
        axis.plot(*log["pred_xy_mean"][k].T, ".-", color="tab:blue", linewidth=1, markersize=3, label="predicted OV")
        axis.plot(*log["ov_state"][future, :2].T, color="tab:red", linewidth=1.5, label="actual OV")
        axis.plot(*log["ev_plan_states"][row, :, :2].T, ".-", color="tab:green", linewidth=1, markersize=3,
                  label="EV plan")
        axis.plot(*log["ev_state"][row, :2], "s", color="tab:green", markersize=7)
        axis.plot(*log["ov_state"][row, :2], "s", color="tab:red", markersize=7)
        centre = log["ov_state"][row, :2]
        axis.set_xlim(centre[0] - 2.2, centre[0] + 2.2)
        axis.set_ylim(centre[1] - 2.2, centre[1] + 2.2)
        axis.set_aspect("equal")
        axis.set_title("%s vs %s OV (seed %d), t = %.1f s" % (display(job.label),
                                                              policy_name(job.policy), job.seed, t0), fontsize=9)
        axis.legend(fontsize=7, loc="upper right")
    for axis in axes.ravel()[len(chosen):]:
        axis.set_visible(False)
    figure.tight_layout()
    figure.savefig(path)
    plt.close(figure)
    return path


def report_markdown(results: dict, figures: Dict[str, Optional[Path]]) -> str:
    """report.md from results.json's content (and the names of the figures that were drawn)."""
    facts = tables.describe(results)
    config = results["config"]
    scoring = results["scoring"]
    trained = ", ".join(policy_name(p) for p in config["policies"])
    unseen_policy = policy_name(config["unseen"]["policy"])
    confidence = int(round(100 * results["statistics"]["confidence"]))
    text = [
        "# KM-DKL experiment in simulation (%s profile, %s run)" % (facts["profile"], facts["mode"]), "",
        "Date %s, commit %s, protocol version %d. %d races: every Table I entry %d races of %d lap(s) against each"
        " of %s (race i of every entry from seed %d + i: the same grids, plants and drivers); %d races per entry"
        " against the unseen %s OV; and the common logs of the open-loop table."
        % (results.get("date", "?"), results.get("commit", "?"), results["protocol_version"], len(results["races"]),
           config["races_per_policy"], config["laps"], trained, config["seed"], config["unseen"]["races"],
           unseen_policy), "",
        "Every number is a mean over races (or common logs) with its %d %% bootstrap interval in brackets (%d"
        " resamples, races resampled within each OV policy). Paired comparisons (the last section): %s A rate that"
        " never happened has the interval [0, 0]; with n races it may still be up to about 3/n."
        % (confidence, results["statistics"]["resamples"], tables.comparison_method(results)), "",
        "## Scoring rule", "",
        "One window for every predictor: a prediction is scored when it was made at t >= %s s (10 steps of 0.1 s,"
        " by when every history-based predictor has its full history) and its 1.2 s horizon lies inside the race;"
        " CAV stand-ins the EV drove on inside that window are scored too and counted. Errors are Frenet"
        " (longitudinal: wrapped difference of s; lateral: of e_lat) between the predicted mean at step 12 and the"
        " OV's true state then, in the *band* (%s <= s_ov - s_ev <= %s m, true states); NLL and coverage use the"
        " predicted (x, y) Gaussian of a step against the true position. Per entry in closed loop:"
        % (tables.number(scoring["start_s"], 1), tables.number(scoring["proximity"][0], 1),
           tables.number(scoring["proximity"][1], 1)), "",
        tables.counts_markdown(results), "",
    ]
    if results.get("open_loop"):
        groups = results["open_loop"]["groups"]
        text += ["## Prediction accuracy: open loop on common logs", "",
                 "Every entry predicts on the same recorded races (the %s EV's Table I races and its held-out races"
                 " against %s), from what the EV saw then, at the same ticks; each prediction is scored against"
                 " what the OV then did. Trained policies, band: %s." % (
                     display(results["open_loop"]["reference"]),
                     ", ".join(sorted({log["policy"] for log in results["open_loop"]["logs"]})),
                     tables.open_loop_window_line(results)), ""]
        if "trained" in groups:
            text += [tables.open_loop_markdown(results, "trained", "band"), "",
                     "All scored windows (%s):" % tables.open_loop_window_line(results, "trained", "all"), "",
                     tables.open_loop_markdown(results, "trained", "all"), "",
                     "Longitudinal / lateral MSE (m²) per step, trained policies, band:", "",
                     tables.open_loop_steps_markdown(results, "trained", "band"), ""]
        for group in sorted(g for g in groups if g != "trained"):
            note = " (band with the cooperative term active)" if group == unseen_policy else ""
            text += ["Logs against the %s OV%s: %s." % (group, note, tables.open_loop_window_line(results, group)), "",
                     tables.open_loop_markdown(results, group, "band"), ""]
    text += ["## Table I in closed loop", "",
             "Outcomes of each entry's own races, and the errors of its predictions on the trajectories it produced"
             " itself (closed loop: each column a different set of situations; the accuracy table above compares"
             " them on the same ones). Overtaking rate: fraction of races with an overtake (the EV ahead for at least"
             " 1 s); minor collisions: contacts per race; major collision rate: fraction of races ended by a major"
             " collision (README, simulator section). Prediction times are this machine's, one thread.", "",
             tables.table_markdown(results), "", "Overtaking rate per policy:", "", tables.by_policy_markdown(results),
             ""]
    loops = tables.control_loops_markdown(results)
    if loops:
        text += ["The cars' control loops over each entry's races (the loop mpcc_node runs): solves by outcome"
                 " (converged or capped and passing every bound and constraint of the solve: used; qp_failed,"
                 " rejected, fallback: the fallback plan went out) and control periods by the supervisor's mode"
                 " (fresh: on a fresh opponent input or none needed; unseen: no opponent input yet; stand_in: CAV"
                 " from the opponent's state; held: the last known obstacle; stopped: the planned stop; safe_stop).",
                 "", loops, ""]
    if results["unseen"]:
        text += ["## Unseen (%s) policy" % unseen_policy, "",
                 "Closed-loop NLL and coverage of the last-step position, in the band with the cooperative (yielding)"
                 " term active (the headline: before a pass, where the policy differs from the trained ones) and over"
                 " every scored prediction (after a pass the cooperative OV drives like the aggressive one with nobody"
                 " to block).", "", tables.unseen_markdown(results), ""]
        if figures.get("nll"):
            text += ["![NLL histograms](nll_unseen.png)", ""]
    suite = tables.suite_markdown(results)
    if suite:
        text += ["## Unseen-opponent suite", "",
                 "Closed-loop races against opponents no model was trained on (config/experiment.yaml `suite`;"
                 " held out: nothing is fitted on them): step-12 coverage in the band (0 <= s_ov - s_ev <= 2 m, the"
                 " EV close behind, whatever the OV's blocking term) and over every scored prediction, the mean NLL"
                 " in the band, the outcomes, and for an OV that switches policy mid-race how soon the OOD flag"
                 " rose after the switch.", "", suite, ""]
    multi = tables.multi_markdown(results)
    if multi:
        text += ["## More than one opponent", "",
                 "Closed-loop races of the EV against grids of several OVs (config/experiment.yaml `multi`; race i"
                 " of every entry and grid from the same seed), the EV starting last on the grid. Per race: laps"
                 " completed with no major collision in the race (one between OVs also ends it), at least one"
                 " position gained from the start to the finish (by progress), positions gained, the EV's"
                 " overtakes and its own collisions; per OV, the EV's step-12 1σ / 2σ coverage of it (every"
                 " scored prediction, the one scoring rule on that OV's part of the log), its overtakes of it and"
                 " collisions with it. The EV predicts an OV only within the prediction radius along the track.",
                 "", multi, ""]
    comparisons = tables.comparison_rows(results)
    if comparisons:
        text += ["## Paired comparisons", "", tables.comparison_method(results), "",
                 tables.comparisons_markdown(results), ""]
    text += ["## The paper's Table I (hardware, for comparison)", "",
             tables.paper_table_markdown([e["name"] for e in config["predictors"]]), ""]
    if figures.get("calibration"):
        text += ["## Calibration", "", "![calibration](calibration.png)", ""]
    if figures.get("snapshots"):
        text += ["## Snapshots", "", "![snapshots](snapshots.png)", ""]
    run = tables.run_line(results)
    if run:
        text += [run + ".", ""]
    text += ["Per-race numbers: `results.json`; every race's log, result and plot: `races/`; the open-loop scores:"
             " `open_loop/`."]
    return "\n".join(text) + "\n"


def write_report(summary: dict, extras: dict, config, jobs: Sequence[RaceJob], out, track: Track) -> Path:
    """results.json, the PNGs and report.md in `out`; returns the report's path."""
    out = Path(out)
    summary = dict(summary, date=datetime.date.today().isoformat(), commit=git_commit())
    results = json_ready(summary)
    with open(out / "results.json", "w") as handle:
        json.dump(results, handle, indent=1, sort_keys=True)
    labels = [entry.label for entry in config.predictors]
    snapshot_label = config.statistics.compare if config.statistics.compare in labels else labels[-1]
    figures = {
        "nll": plot_nll(extras.get("unseen_nll", {}), policy_name(config.unseen.policy), out / "nll_unseen.png"),
        "calibration": plot_calibration(results, out / "calibration.png"),
        "snapshots": plot_snapshots(track, jobs, out, summary["dt"], config.snapshots, config.scoring.proximity,
                                    config.scoring.start_s, out / "snapshots.png", snapshot_label),
    }
    path = out / "report.md"
    path.write_text(report_markdown(results, figures))
    return path
