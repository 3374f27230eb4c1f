"""The experiment's tables as markdown, made from results.json's content alone.

report.md (`report.write_report`) and the README's results section (`results_section`) are both
made by these functions from the same results, so the two cannot disagree. A cell is a value and
its bootstrap interval, `0.011 [0.008, 0.015]`; a comparison is the difference of the compared
entry minus the other one, its interval and p-value, read by `reading`.

A results file is read by the method that made it (`statistics_method`): one that records
`statistics.paired_test` has sign-flip p-values of the interval's own difference and their Holm
adjustment within each table (`p_holm`, which decides "shown"); an older one has Wilcoxon
signed-rank p-values of the per-unit ratios (another statistic than the interval's ratio of sums),
uncorrected, and is labelled so. Races (and common logs) left out of a cell because their score is
not finite are counted beside it (`band_races_without_mse`, `open_loop_note`), with the reason
where the file records one.
"""
import math
from typing import Dict, List, Optional, Sequence

from ..session.result import RaceResult
from .scoring import UNSCORED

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
    "clean_finish_rate": "laps completed without a major collision", "position_gain_rate": "races gaining a position",
    "positions_gained": "positions gained per race", "overtakes_per_race": "overtakes per race",
    "minor_collisions_per_race": "EV minor collisions per race",
    "major_collisions_per_race": "EV major collisions per race",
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


def statistics_method(statistics: dict) -> dict:
    """How a results file's paired p-values were made, from its `statistics` record: `recorded`
    (the sign-flip test and Holm, `p_key` "p_holm") or not (an older file: Wilcoxon signed-rank on
    the per-unit ratios, uncorrected, `p_key` "p"); `alpha` = 1 - confidence."""
    alpha = 1.0 - statistics["confidence"]
    if "paired_test" in statistics:
        return {"recorded": True, "p_key": "p_holm", "alpha": alpha, "permutations": statistics["permutations"],
                "families": statistics.get("families", {})}
    return {"recorded": False, "p_key": "p", "alpha": alpha, "families": {}}


def reading(comparison: dict, statistics: dict) -> str:
    """What a paired comparison supports: a difference only where its interval excludes zero and
    the deciding p-value (Holm-adjusted, or an older file's uncorrected Wilcoxon p) is below
    alpha; where the two disagree, both and the reason."""
    method = statistics_method(statistics)
    alpha = method["alpha"]
    p = comparison.get(method["p_key"])
    rejects = _finite(p) and p < alpha
    excludes = not includes_zero(comparison)
    if excludes and rejects:
        return "%s %s" % (display(comparison["compare"]), "lower" if comparison["difference"] < 0 else "higher")
    if not method["recorded"]:
        if excludes:
            return ("not conclusive: the interval (ratio of sums) excludes 0 but the Wilcoxon test, on the per-unit"
                    " ratios (another statistic), does not (p %s)" % p_value(p))
        if rejects:
            return ("not conclusive: the Wilcoxon test, on the per-unit ratios (another statistic), has p %s but the"
                    " interval (ratio of sums) includes 0" % p_value(p))
        return "no difference shown: the interval includes 0"
    raw = comparison.get("p")
    if excludes and _finite(raw) and raw < alpha:
        return ("not shown after the correction: the interval (%d %%, per comparison) excludes 0 and p %s, but the"
                " Holm-adjusted p over its table's %s comparisons is %s"
                % (round(100 * statistics["confidence"]), p_value(raw),
                   method["families"].get(comparison.get("family"), "?"), p_value(p)))
    if excludes and _finite(comparison.get("n")) and 2.0 / 2.0 ** comparison["n"] >= alpha:
        return ("not conclusive: the interval excludes 0 but with %d pairs the sign-flip test cannot give p below"
                " %s (the identity and the full swap reach |D|; p %s): too few units, whose bootstrap interval is"
                " too narrow" % (comparison["n"], p_value(2.0 / 2.0 ** comparison["n"]), p_value(raw)))
    if excludes:
        return ("not conclusive: the interval excludes 0 but the sign-flip test of the same difference does not"
                " reject (p %s): the percentile bootstrap and the test disagree near the edge" % p_value(raw))
    if rejects:
        return ("not conclusive: the test rejects (Holm-adjusted p %s) but the interval includes 0: the percentile"
                " bootstrap and the test disagree near the edge" % p_value(p))
    return "no difference shown: the interval includes 0"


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
    table = _markdown([""] + [display(n) for n in names], [[label] + [f(data[n]) for n in names] for label, f in rows])
    note = open_loop_note(results, group, window)
    return table + ("\n\n" + note if note else "")


def open_loop_note(results: dict, group: str = "trained", window: str = "band") -> str:
    """The common logs left out of the accuracy table's cells (a non-finite per-log sum: some window
    of the log has no finite score), per cell; empty when there are none."""
    data = results["open_loop"]["groups"][group]
    logs = data["logs"]
    cells = (("longitudinal MSE", lambda r: r["mse_lon"][-1]), ("lateral MSE", lambda r: r["mse_lat"][-1]),
             ("mean NLL", lambda r: r["nll_last"]), ("1σ coverage", lambda r: r["coverage_1sigma_last"]),
             ("2σ coverage", lambda r: r["coverage_2sigma_last"]))
    predictors = data[window]["predictors"]
    names = open_loop_labels(results, predictors)
    missing = []
    for title, get in cells:
        counts = {n: logs - get(predictors[n])["n"] for n in names}
        if any(counts.values()):
            if len(set(counts.values())) == 1:
                missing.append("%s: %d for every predictor" % (title, counts[names[0]]))
            else:
                missing.append("%s: %s" % (title, ", ".join("%s %d" % (display(n), c) for n, c in counts.items() if c)))
    if not missing:
        return ""
    return ("Logs left out of the step-12 cells, of %d (a window of theirs has no finite score there; their windows"
            " are still counted in \"Windows scored\"): %s." % (logs, "; ".join(missing)))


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
        ("Band races without an MSE (left out of the MSE cells)", lambda r: str(band_races_without_mse(r))),
    ]
    text = _markdown([""] + [display(n) for n in names], [[label] + [f(table[n]) for n in names] for label, f in rows])
    note = unscored_note(results)
    return text + ("\n\n" + note if note else "")


def band_races_without_mse(cells: dict) -> int:
    """An entry's races with band predictions but no MSE (not in its MSE cells): counted by the
    summary, or in an older file the band races the MSE cells lack."""
    if "races_band_unscored" in cells:
        return int(cells["races_band_unscored"])
    return int(cells["races_with_band"] - min(cells["mse_lon"]["n"], cells["mse_lat"]["n"]))


def unscored_note(results: dict) -> str:
    """Why band races have no MSE (empty when none): the reasons the file records, or for an older
    file the cause found since."""
    table = results["table"]
    names = labels(results)
    counts = {n: band_races_without_mse(table[n]) for n in names}
    if not any(counts.values()):
        return ""
    listed = ", ".join("%s %d" % (display(n), c) for n, c in counts.items() if c)
    if all("band_unscored_reasons" in table[n] for n in names):
        reasons = {}
        for n in names:
            for reason, races in table[n]["band_unscored_reasons"].items():
                reasons[reason] = reasons.get(reason, 0) + races
        why = "; ".join("%s in %d race(s)" % (UNSCORED.get(reason, reason), races)
                        for reason, races in reasons.items() if races)
        return ("Band races without an MSE (%s): a band prediction without a finite last-step error (%s); each"
                " such race is left out of its entry's MSE cells." % (listed, why))
    return ("Band races without an MSE (%s): null in this results file and left out of the MSE cells. The file"
            " predates the recorded reason; the cause, reproduced by rerunning two such races (realistic CAV"
            " passive_29, ideal NMPC(GT) aggressive_02): the race's last band prediction had its horizon end about"
            " 1e-13 s past the log's last row (the times are"
            " sums of floats), inside the scoring window's 1e-9 s tolerance but not inside the truth look-up, whose"
            " NaN made the race's MSE NaN. Scoring now clips the look-up to the log's end." % listed)


def counts_markdown(results: dict) -> str:
    """How many predictions each entry had scored under the one rule (closed loop)."""
    table = results["table"]
    names = labels(results)
    rows = [("Predictions made", "predictions"), ("Scored (t >= %s s, horizon inside the race)"
                                                  % number(results["scoring"]["start_s"], 1), "scored"),
            ("of which CAV stand-ins", "stand_ins"), ("in the band", "band_predictions")]
    return _markdown([""] + [display(n) for n in names], [[label] + [str(table[n][key]) for n in names]
                                                          for label, key in rows])


def control_loops_markdown(results: dict, study: str = "table") -> str:
    """Per entry of `study`, the cars' control loops summed over its races: the EV's and the OV's
    solves by outcome and control periods by mode (result.json `solver`, `supervisor`; "" for a run
    made before they were recorded, schema 1)."""
    from ..control import SOLVER_OUTCOMES
    from ..session.control_loop import MODES

    races = [(race["label"], RaceResult.from_record(race)) for race in results["races"] if race["study"] == study]
    races = [(label, race) for label, race in races if race.solver]
    if not races:
        return ""
    rows = []
    for name in labels(results, study):
        mine = [race for label, race in races if label == name]
        for car in ("ev", "ov"):
            solver = {key: sum(r.solver[car][key] for r in mine) for key in SOLVER_OUTCOMES}
            modes = {key: sum(r.supervisor[car][key] for r in mine) for key in MODES}
            rows.append([display(name), car.upper(), str(sum(solver.values()))]
                        + [str(solver[key]) for key in SOLVER_OUTCOMES] + [str(modes[key]) for key in MODES])
    return _markdown(["entry", "car", "solves"] + list(SOLVER_OUTCOMES) + ["periods %s" % key for key in MODES], rows)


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


def suite_markdown(results: dict) -> str:
    """The unseen-opponent suite: per opponent (rows) and entry (columns), the step-12 coverage in the
    band (the target) and over all predictions, the mean NLL in the band, and the race outcomes; a
    switching opponent adds how soon the OOD flag rose."""
    suite = results.get("suite") or {}
    if not suite:  # (a results file made before the suite has no `suite` in its config either)
        return ""
    names = [entry["label"] for entry in results["config"]["suite"]["predictors"] if entry["label"] in suite]
    if not names:
        return ""
    opponents = [opponent["label"] for opponent in results["config"]["suite"]["opponents"]]
    rows = []
    for opponent in opponents:
        mine = {name: suite[name].get(opponent) for name in names}
        if not any(mine.values()):
            continue

        def row(title, f):
            rows.append(["%s: %s" % (opponent, title)] + [f(mine[name]) if mine[name] else "n/a" for name in names])

        row("1σ / 2σ coverage in the band (nominal 0.39 / 0.86)",
            lambda r: "%s / %s" % (cell(r["band"]["coverage_1sigma_last"], 2), cell(r["band"]["coverage_2sigma_last"], 2)))
        row("1σ / 2σ coverage, all predictions",
            lambda r: "%s / %s" % (cell(r["all"]["coverage_1sigma_last"], 2), cell(r["all"]["coverage_2sigma_last"], 2)))
        row("mean NLL in the band", lambda r: cell(r["band"]["nll_mean"], 2))
        row("predictions in the band", lambda r: str(r["band"]["predictions"]))
        row("overtaking rate / major collision rate",
            lambda r: "%s / %s" % (cell(r["overtaking_rate"], 2), cell(r["major_collision_rate"], 2)))
        if any(r and r.get("switches") for r in mine.values()):
            row("policy switches: OOD flag within 0.5 s / ever",
                lambda r: "%d / %d of %d" % (r["switches"]["flagged_within_0_5_s"], r["switches"]["flagged"],
                                            r["switches"]["count"]) if r.get("switches") else "n/a")
        if any(r and (r.get("switches") or {}).get("ev_close") is not None for r in mine.values()):
            row("policy switches: the EV within 4 m behind after it / OOD flag within 0.5 s of that",
                lambda r: "%d of %d / %d" % (r["switches"]["ev_close"], r["switches"]["count"],
                                             r["switches"]["flagged_within_0_5_s_of_close"])
                if (r.get("switches") or {}).get("ev_close") is not None else "n/a")
    return _markdown([""] + [display(n) for n in names], rows)


def multi_markdown(results: dict) -> str:
    """More than one opponent: per grid (rows) and entry (columns), the EV's clean finishes, position
    gains, overtakes and collisions per race, and per OV its step-12 coverage by the EV's predictions
    of it; "" for a results file without the study."""
    multi = results.get("multi") or {}
    study = results["config"].get("multi") or {}
    names = [entry["label"] for entry in study.get("predictors", []) if entry["label"] in multi]
    if not names:
        return ""
    rows = []
    for grid in [grid["label"] for grid in study["grids"]]:
        mine = {name: multi[name].get(grid) for name in names}
        mine = {name: cells if cells and cells["races"] else None for name, cells in mine.items()}
        if not any(mine.values()):
            continue

        def row(title, f):
            rows.append(["%s: %s" % (grid, title)] + [f(mine[name]) if mine[name] else "n/a" for name in names])

        row("laps completed, no major collision", lambda r: cell(r["clean_finish_rate"], 2))
        row("gained >= 1 position", lambda r: cell(r["position_gain_rate"], 2))
        row("positions gained per race", lambda r: cell(r["positions_gained"], 2))
        row("overtakes per race", lambda r: cell(r["overtakes_per_race"], 2))
        row("EV minor / major collisions per race", lambda r: "%s / %s" % (cell(r["minor_collisions_per_race"], 2),
                                                                          cell(r["major_collisions_per_race"], 2)))
        first = next(cells for cells in mine.values() if cells)
        for index, opponent in enumerate(first["opponents"]):
            row("%s (%s): 1σ / 2σ coverage at step 12 (nominal 0.39 / 0.86)" % (opponent["car"], opponent["policy"]),
                lambda r, i=index: "%s / %s" % (cell(r["opponents"][i]["coverage_1sigma_last"], 2),
                                                cell(r["opponents"][i]["coverage_2sigma_last"], 2)))
            row("%s (%s): overtaken per race" % (opponent["car"], opponent["policy"]),
                lambda r, i=index: cell(r["opponents"][i]["overtaken_per_race"], 2))
            row("%s (%s): EV minor / major collisions with it per race" % (opponent["car"], opponent["policy"]),
                lambda r, i=index: "%s / %s" % (cell(r["opponents"][i]["minor_collisions_per_race"], 2),
                                                cell(r["opponents"][i]["major_collisions_per_race"], 2)))
        row("races (ended by a collision between OVs)",
            lambda r: "%d (%d)" % (r["races"], r["races_ended_by_ov_collision"]))
    return _markdown([""] + [display(n) for n in names], rows)


# ---------------------------------------------------------------------- comparisons
#: the comparison tables shown (report.md, README) and their Holm families' names in results.json
SHOWN_FAMILIES = (("open_loop.trained.band", "open loop (trained policies, band)", "open loop"),
                  ("table", "closed loop (Table I races)", "Table I"),
                  ("unseen", "unseen policy (closed loop)", "unseen"),
                  ("suite", "unseen-opponent suite (closed loop)", "suite"),
                  ("multi", "more than one opponent (closed loop)", "multi"))


def comparison_family(results: dict, family: str) -> dict:
    """One Holm family's comparisons ({other: {metric: ...}}) by its name in results.json."""
    if family.startswith("open_loop."):
        _, group, window = family.split(".")
        open_loop = results.get("open_loop") or {}
        return open_loop.get("groups", {}).get(group, {}).get(window, {}).get("comparisons", {})
    return results["comparisons"].get(family, {})


def comparison_rows(results: dict) -> List[dict]:
    """Every shown paired comparison of results.json as flat rows: study (and its short name),
    against, metric, the numbers."""
    compare = results["statistics"]["compare"]
    rows = []
    order = list(METRIC_NAMES)
    for family, title, short in SHOWN_FAMILIES:
        for other, metrics in comparison_family(results, family).items():
            for metric in sorted(metrics, key=lambda m: (order.index(m) if m in order else len(order), m)):
                rows.append(dict(metrics[metric], study=title, short=short, compare=compare, other=other,
                                 metric=metric))
    return rows


def metric_digits(metric: str) -> int:
    return 2 if "rate" in metric or "coverage" in metric or "nll" in metric else 4


def comparison_method(results: dict) -> str:
    """What the comparisons' numbers are, by the method that made the file (`statistics_method`)."""
    statistics = results["statistics"]
    method = statistics_method(statistics)
    confidence = int(round(100 * statistics["confidence"]))
    head = ("%s minus each other entry on the same units (the same seeds in closed loop, the same windows of the"
            " common logs in open loop): the difference of their ratios of sums (means over races, pooled over"
            " windows) and its paired %d %% bootstrap interval, per comparison" % (display(statistics["compare"]),
                                                                                    confidence))
    if method["recorded"]:
        sizes = "; ".join("%s %d" % (short, method["families"][family])
                          for family, _, short in SHOWN_FAMILIES if family in method["families"])
        return ("%s. p: sign-flip permutation test of that same difference on the same units (each unit's two"
                " entries swapped at random, R = %d swaps, seeded; p = (1 + #{|D*| >= |D|}) / (1 + R)), raw and"
                " Holm-adjusted within each table's family of comparisons (%s; every other open-loop table of"
                " results.json is a family of its own). Shown: Holm-adjusted p < %s and the interval excludes 0;"
                " where the two disagree the reading says why." % (head, method["permutations"], sizes,
                                                                   number(method["alpha"], 2)))
    return ("%s. This results file predates the recorded method: its p-values are the Wilcoxon signed-rank test on"
            " the per-race (per-log) ratios, another statistic than the interval's ratio of sums, and uncorrected"
            " for the %d comparisons listed (no multiplicity correction). Read here as a difference where the"
            " interval excludes 0 and p < %s; where the two disagree the reading says so."
            % (head, len(comparison_rows(results)), number(method["alpha"], 2)))


def comparisons_markdown(results: dict) -> str:
    """Every shown comparison with its raw (and adjusted) p and reading (report.md)."""
    statistics = results["statistics"]
    recorded = statistics_method(statistics)["recorded"]
    rows = []
    for row in comparison_rows(results):
        interval = {"value": row["difference"], "low": row["low"], "high": row["high"]}
        numbers = [cell(interval, metric_digits(row["metric"])), p_value(row["p"])]
        numbers += [p_value(row.get("p_holm"))] if recorded else []
        rows.append([row["study"], "%s − %s" % (display(row["compare"]), display(row["other"])),
                     METRIC_NAMES.get(row["metric"], row["metric"])] + numbers
                    + [str(row["n"]), reading(row, statistics)])
    tests = (["sign-flip p", "Holm-adjusted p"] if recorded else ["Wilcoxon p (per-unit ratios, uncorrected)"])
    return _markdown(["study", "pair", "metric", "difference [95 % interval]"] + tests + ["pairs", "reading"], rows)


def comparison_matrix_markdown(results: dict) -> str:
    """The shown comparisons in one table, metric x other entry: `difference [interval], p` with
    the deciding p (Holm-adjusted, or an older file's uncorrected Wilcoxon p); bold where shown,
    † where the interval and the p-value disagree (report.md gives the reason)."""
    statistics = results["statistics"]
    p_key = statistics_method(statistics)["p_key"]
    rows = comparison_rows(results)
    config = results["config"]
    order = [e["label"] for e in config["predictors"] + config.get("open_loop", {}).get("variants", [])]
    others = [label for label in order if any(row["other"] == label for row in rows)]
    others += [label for label in dict.fromkeys(row["other"] for row in rows) if label not in others]
    lines = {}
    for row in rows:
        text = "%s, p %s" % (cell({"value": row["difference"], "low": row["low"], "high": row["high"]},
                                  metric_digits(row["metric"])), p_value(row.get(p_key)))
        verdict = reading(row, statistics)
        if verdict.startswith("not "):  # not conclusive, or not shown after the correction
            text += " †"
        elif not verdict.startswith("no difference"):
            text = "**%s**" % text
        lines.setdefault((row["short"], row["metric"]), {})[row["other"]] = text
    header = ["", "metric: %s minus" % display(statistics["compare"])] + [display(other) for other in others]
    return _markdown(header, [[short, METRIC_NAMES.get(metric, metric)] + [cells.get(other, "") for other in others]
                              for (short, metric), cells in lines.items()])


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
