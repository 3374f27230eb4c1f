"""The experiment's tables as markdown, made from results.json's content alone.

report.md (`report.write_report`) and the README's results section (`results_section`) are both
made by these functions from the same results, so the two cannot disagree. A cell is a value and
its bootstrap interval, `0.011 [0.008, 0.015]`; a comparison is the difference of the compared
entry minus the other one, its interval and the Wilcoxon p-value, and says when the interval
includes no difference.
"""
import math
from typing import Dict, List, Optional, Sequence

#: Table I of the paper (hardware races), for the side-by-side.
PAPER_TABLE = {
    "nmpc": {"mse_lon": "0.178 ± 0.11", "mse_lat": "0.217 ± 0.14", "overtaking": 0.85, "minor": 0.30, "major": 0.10,
             "time_ms": 12},
    "cav": {"mse_lon": "0.746 ± 0.307", "mse_lat": "0.584 ± 0.35", "overtaking": 0.55, "minor": 0.45, "major": 0.30,
            "time_ms": 6},
    "dnn": {"mse_lon": "0.839 ± 0.12", "mse_lat": "0.377 ± 0.15", "overtaking": 0.65, "minor": 0.85, "major": 0.25,
            "time_ms": 39},
    "gpr": {"mse_lon": "0.290 ± 0.15", "mse_lat": "0.219 ± 0.14", "overtaking": 0.35, "minor": 0.40, "major": 0.55,
            "time_ms": 84},
    "dkl": {"mse_lon": "0.256 ± 0.193", "mse_lat": "0.261 ± 0.17", "overtaking": 0.65, "minor": 0.50, "major": 0.30,
            "time_ms": 97},
    "kmdkl": {"mse_lon": "0.244 ± 0.09", "mse_lat": "0.139 ± 0.08", "overtaking": 0.95, "minor": 0.30, "major": 0.00,
              "time_ms": 98},
}
DISPLAY_NAMES = {"nmpc": "NMPC(GT)", "cav": "CAV", "dnn": "DNN", "gpr": "GPR", "dkl": "DKL", "kmdkl": "KM-DKL"}
METRIC_NAMES = {
    "overtaking_rate": "overtaking rate", "minor_collision_rate": "minor collisions per race",
    "major_collision_rate": "major collision rate", "mse_lon": "closed-loop longitudinal MSE (m²)",
    "mse_lat": "closed-loop lateral MSE (m²)", "mse_lon_last": "open-loop longitudinal MSE at step 12 (m²)",
    "mse_lat_last": "open-loop lateral MSE at step 12 (m²)", "nll_last": "open-loop mean NLL at step 12",
    "coverage_1sigma_last": "open-loop 1σ coverage at step 12", "coverage_2sigma_last": "open-loop 2σ coverage at step 12",
    "nll_band": "mean NLL in the band", "coverage_2sigma_band": "2σ coverage in the band",
}


def display(label: str) -> str:
    return DISPLAY_NAMES.get(label, label)


def labels(results: dict, study: str = "table") -> List[str]:
    config = results["config"]
    entries = config["predictors"] if study == "table" else config["unseen"]["predictors"]
    return [entry["label"] for entry in entries if entry["label"] in results[study]]


def open_loop_labels(results: dict, data: dict) -> List[str]:
    """The open-loop entries (Table I's, then the variants) that `data` has."""
    config = results["config"]
    entries = config["predictors"] + config["open_loop"].get("variants", [])
    return [entry["label"] for entry in entries if entry["label"] in data]


def _finite(value) -> bool:
    return value is not None and isinstance(value, (int, float)) and math.isfinite(value)


def number(value, digits: int = 3) -> str:
    return "%.*f" % (digits, value) if _finite(value) else "n/a"


def cell(interval: Optional[dict], digits: int = 3) -> str:
    """`value [low, high]` of an interval dict (stats.interval)."""
    if not interval or not _finite(interval.get("value")):
        return "n/a"
    return "%s [%s, %s]" % (number(interval["value"], digits), number(interval["low"], digits),
                            number(interval["high"], digits))


def p_value(value) -> str:
    if not _finite(value):
        return "n/a"
    return "< 0.001" if value < 0.001 else "%.3f" % value


def includes_zero(comparison: dict) -> bool:
    return not (_finite(comparison.get("low")) and (comparison["low"] > 0.0 or comparison["high"] < 0.0))


def reading(comparison: dict, alpha: float = 0.05) -> str:
    """What a paired comparison supports: a difference only where its interval excludes zero and
    the signed-rank test agrees (p < alpha)."""
    name = display(comparison["compare"])
    if includes_zero(comparison):
        return "no difference shown: the interval includes 0"
    word = "lower" if comparison["difference"] < 0 else "higher"
    if not (_finite(comparison.get("p")) and comparison["p"] < alpha):
        return "not conclusive: the interval excludes 0 but the signed-rank test does not (p %s)" % p_value(
            comparison.get("p"))
    return "%s %s" % (name, word)


def _markdown(header: Sequence[str], rows: Sequence[Sequence[str]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(row) + " |" for row in rows]
    return "\n".join(lines)


# ---------------------------------------------------------------------- open loop
def open_loop_markdown(results: dict, group: str = "trained", window: str = "band") -> str:
    """The accuracy table: every entry on the same windows of the common logs."""
    data = results["open_loop"]["groups"][group][window]["predictors"]
    names = open_loop_labels(results, data)
    rows = [
        ("Longitudinal MSE at step 12 (m²)", lambda r: cell(r["mse_lon"][-1], 4)),
        ("Lateral MSE at step 12 (m²)", lambda r: cell(r["mse_lat"][-1], 4)),
        ("Mean NLL at step 12", lambda r: cell(r["nll_last"], 2)),
        ("Median NLL at step 12", lambda r: cell(r["nll_last_median"], 2)),
        ("1σ coverage at step 12 (nominal 0.39)", lambda r: cell(r["coverage_1sigma_last"], 2)),
        ("2σ coverage at step 12 (nominal 0.86)", lambda r: cell(r["coverage_2sigma_last"], 2)),
        ("Windows scored", lambda r: str(r["windows"])),
    ]
    return _markdown([""] + [display(n) for n in names], [[label] + [f(data[n]) for n in names] for label, f in rows])


def open_loop_steps_markdown(results: dict, group: str = "trained", window: str = "band") -> str:
    """Longitudinal / lateral MSE (m²) at every step 1..12 on the common windows."""
    data = results["open_loop"]["groups"][group][window]["predictors"]
    names = open_loop_labels(results, data)
    steps = len(data[names[0]]["mse_lon"]) if names else 0
    rows = [["%d (%.1f s)" % (h + 1, 0.1 * (h + 1))]
            + ["%s / %s" % (number(data[n]["mse_lon"][h]["value"], 4), number(data[n]["mse_lat"][h]["value"], 4))
               for n in names] for h in range(steps)]
    return _markdown(["step"] + [display(n) for n in names], rows)


def open_loop_window_line(results: dict, group: str = "trained", window: str = "band") -> str:
    data = results["open_loop"]["groups"][group]
    return ("%d windows on %d common logs, the same for every predictor"
            % (data[window]["windows"], data["logs"]))


# ---------------------------------------------------------------------- closed loop
def table_markdown(results: dict) -> str:
    """Table I in closed loop: outcomes, and each entry's errors on its own races (labelled so)."""
    table = results["table"]
    names = labels(results)
    rows = [
        ("Overtaking rate", lambda r: cell(r["overtaking_rate"], 2)),
        ("Minor collisions per race", lambda r: cell(r["minor_collision_rate"], 2)),
        ("Major collision rate", lambda r: cell(r["major_collision_rate"], 2)),
        ("Closed-loop longitudinal MSE (m²)", lambda r: cell(r["mse_lon"], 4)),
        ("Closed-loop lateral MSE (m²)", lambda r: cell(r["mse_lat"], 4)),
        ("Closed-loop 2σ coverage at step 12", lambda r: cell(r["coverage_2sigma_last"], 2)),
        ("Mean prediction time (ms, this machine)", lambda r: cell(r.get("prediction_time_mean_ms"), 1)),
        ("Races (with the EV in the band)", lambda r: "%d (%d)" % (r["races"], r["races_with_band"])),
    ]
    return _markdown([""] + [display(n) for n in names], [[label] + [f(table[n]) for n in names] for label, f in rows])


def counts_markdown(results: dict) -> str:
    """How many predictions each entry had scored under the one rule (closed loop)."""
    table = results["table"]
    names = labels(results)
    rows = [("Predictions made", "predictions"), ("Scored (t >= %s s, horizon inside the race)"
                                                  % number(results["scoring"]["start_s"], 1), "scored"),
            ("of which CAV stand-ins", "stand_ins"), ("in the band", "band_predictions")]
    return _markdown([""] + [display(n) for n in names], [[label] + [str(table[n][key]) for n in names]
                                                          for label, key in rows])


def by_policy_markdown(results: dict) -> str:
    table = results["table"]
    names = labels(results)
    policies = sorted({p for n in names for p in table[n]["by_policy"]})
    rows = [["%s: overtaking rate" % policy] + [cell(table[n]["by_policy"].get(policy, {}).get("overtaking_rate"), 2)
                                                for n in names] for policy in policies]
    return _markdown([""] + [display(n) for n in names], rows)


# ---------------------------------------------------------------------- unseen policy
def unseen_markdown(results: dict) -> str:
    unseen = results["unseen"]
    names = labels(results, "unseen")
    rows = []
    for window, title in (("band", "in the band"), ("all", "all predictions")):
        rows += [
            ("Mean NLL, %s" % title, lambda r, w=window: cell(r[w]["nll_mean"], 2)),
            ("Median NLL, %s" % title, lambda r, w=window: cell(r[w]["nll_median"], 2)),
            ("1σ / 2σ coverage, %s" % title, lambda r, w=window: "%s / %s" % (cell(r[w]["coverage_1sigma_last"], 2),
                                                                               cell(r[w]["coverage_2sigma_last"], 2))),
            ("Predictions, %s" % title, lambda r, w=window: str(r[w]["predictions"])),
        ]
    return _markdown([""] + [display(n) for n in names], [[label] + [f(unseen[n]) for n in names] for label, f in rows])


# ---------------------------------------------------------------------- comparisons
def comparison_rows(results: dict) -> List[dict]:
    """Every paired comparison of results.json as flat rows: study, against, metric, the numbers."""
    compare = results["statistics"]["compare"]
    rows = []
    open_loop = results.get("open_loop") or {}
    trained = open_loop.get("groups", {}).get("trained", {}).get("band", {}).get("comparisons", {})
    for other, metrics in trained.items():
        for metric, value in metrics.items():
            rows.append(dict(value, study="open loop (trained policies, band)", compare=compare, other=other,
                             metric=metric))
    for study, title in (("table", "closed loop (Table I races)"), ("unseen", "unseen policy (closed loop)")):
        for other, metrics in results["comparisons"].get(study, {}).items():
            for metric, value in metrics.items():
                rows.append(dict(value, study=title, compare=compare, other=other, metric=metric))
    return rows


def comparisons_markdown(results: dict) -> str:
    rows = []
    for row in comparison_rows(results):
        digits = 2 if "rate" in row["metric"] or "coverage" in row["metric"] or "nll" in row["metric"] else 4
        verdict = reading(row, 1.0 - results["statistics"]["confidence"])
        rows.append([row["study"], "%s − %s" % (display(row["compare"]), display(row["other"])),
                     METRIC_NAMES.get(row["metric"], row["metric"]),
                     cell({"value": row["difference"], "low": row["low"], "high": row["high"]}, digits),
                     p_value(row["p"]), str(row["n"]), verdict])
    return _markdown(["study", "pair", "metric", "difference [95 % interval]", "Wilcoxon p", "pairs", "reading"], rows)


def paper_table_markdown(names: Sequence[str]) -> str:
    names = [n for n in names if n in PAPER_TABLE]
    rows = [("Longitudinal MSE", "mse_lon"), ("Lateral MSE", "mse_lat"), ("Overtaking rate", "overtaking"),
            ("Collision rate (minor)", "minor"), ("Collision rate (major)", "major"),
            ("Average computation time (ms)", "time_ms")]
    return _markdown([""] + [DISPLAY_NAMES[n] for n in names],
                     [[label] + [str(PAPER_TABLE[n][key]) for n in names] for label, key in rows])


def run_line(results: dict) -> str:
    run = results.get("run") or {}
    if not run:
        return ""
    return ("%d races run in this invocation in %.1f min with %s: %s races/minute"
            % (run.get("races_run", 0), run.get("wall_minutes", float("nan")), run.get("executor", "?"),
               number(run.get("races_per_minute"), 2)))


def describe(results: dict) -> Dict[str, str]:
    """Short facts of a results file for headings."""
    config = results["config"]
    return {"profile": results["profile"], "mode": results["mode"], "races": str(len(results["races"])),
            "per_policy": str(config["races_per_policy"]), "laps": str(config["laps"]),
            "date": str(results.get("date", "?")), "commit": str(results.get("commit", "?"))}
