"""Every number of the experiment's report, with its interval: results.json's content.

- `table`: Table I in closed loop, per entry over its races of both trained policies (each race
  scored by `scoring.analyse_race`, the same window for every entry): outcomes (overtaking,
  minor and major collision rates), the closed-loop errors in the band, NLL and coverage, the
  prediction time; every cell a mean over races with its bootstrap interval (`stats`);
- `open_loop`: the accuracy table, every entry replayed on the same common logs and identical
  windows (`open_loop_study`): per group of logs (`trained`: the trained policies; then per
  policy) and window set (`band`, `all`): the window count and per entry the longitudinal and
  lateral MSE at every step, the last-step NLL (mean and median) and 1-/2-sigma coverage;
- `unseen`: the unseen-policy study in closed loop, in the band with the cooperative term active
  (the headline) and over all scored predictions;
- `suite`: the unseen-opponent suite, per entry and opponent (`suite_cells`);
- `multi`: more than one opponent, per entry and grid (`multi_cells`): the EV's clean finishes,
  positions gained, overtakes and collisions per race, and per OV the EV's step-12 coverage of it
  (scored by the one rule on that OV's view of the log, `session.race.opponent_log`);
- `comparisons`: `statistics.compare` against every other entry on the same seeds / logs
  (`stats.paired`: difference, bootstrap interval, sign-flip p), each with its Holm-adjusted
  p-value `p_holm` within its family (`holm_family`) and the family's name;
- `races`: per race its result and scores (no per-prediction arrays).

Timing numbers (prediction and solve times, wall times, races per minute) depend on the machine
and its load; `MACHINE_DEPENDENT` names them, `comparable` drops them.
"""
from typing import Dict, List, Optional, Sequence

import numpy as np

from ..control.policies import policy_name
from ..session.race import opponent_log
from ..session.result import RaceResult
from ..track import Track
from ..vehicle_state import EV
from .experiment import MULTI, OPEN_LOOP, PROTOCOL_VERSION, SUITE, TABLE, UNSEEN, ExperimentConfig, RaceJob, \
    config_summary, load_race
from .scoring import UNSCORED, analyse_race, band_mask, blocking_of, race_scalars
from .stats import CORRECTION, PAIRED_TEST, Bootstrap, SignFlip, holm, interval, median_interval, paired

#: keys of results.json whose values depend on the machine and its load, not on the races
MACHINE_DEPENDENT = ("date", "commit", "run", "wall_time_s", "solve_time_ms", "ov_solve_time_ms",
                     "prediction_time_ms", "missed_periods", "prediction_time_mean_ms", "prediction_time_p99_ms",
                     "generation_wall_time_s")
TABLE_METRICS = ("overtaking_rate", "minor_collision_rate", "major_collision_rate", "mse_lon", "mse_lat")
OPEN_LOOP_WINDOWS = ("band", "all")
#: the multi-opponent study's per-race outcomes (`multi_outcomes`), each a cell and a paired comparison
MULTI_METRICS = ("clean_finish_rate", "position_gain_rate", "positions_gained", "overtakes_per_race",
                 "minor_collisions_per_race", "major_collisions_per_race")


def comparable(value):
    """`value` (results.json's content) without the MACHINE_DEPENDENT keys, at any depth."""
    if isinstance(value, dict):
        return {k: comparable(v) for k, v in value.items() if k not in MACHINE_DEPENDENT}
    if isinstance(value, list):
        return [comparable(v) for v in value]
    return value


def bootstrap_of(config: ExperimentConfig) -> Bootstrap:
    s = config.statistics
    return Bootstrap(confidence=s.confidence, resamples=s.resamples, seed=s.seed)


def sign_flip_of(config: ExperimentConfig) -> SignFlip:
    return SignFlip(seed=config.statistics.seed)


def holm_family(comparisons: Dict[str, Dict[str, dict]], family: str, families: Dict[str, int]) -> dict:
    """Adds the Holm-adjusted p-value (`p_holm`) and the family's name to every comparison of one
    family (one table's comparisons: {other: {metric: paired(...)}}), and the family's size (the
    comparisons with a p-value) to `families`. Returns `comparisons`."""
    entries = [value for metrics in comparisons.values() for value in metrics.values()]
    for value, adjusted in zip(entries, holm([value["p"] for value in entries])):
        value.update(p_holm=adjusted, family=family)
    families[family] = int(sum(1 for value in entries if np.isfinite(value["p"])))
    return comparisons


# ---------------------------------------------------------------------- closed loop
def analyse_jobs(config: ExperimentConfig, jobs: Sequence[RaceJob], out, track: Track, dt: float):
    """Per race: (record for results.json, the analysis with its arrays and `race`, its RaceResult)."""
    records = []
    for job in jobs:
        result, log = load_race(job, out)
        blocking = blocking_of(result, job.policy) if job.study == UNSEEN else None
        analysis = analyse_race(track, log, dt, config.scoring.start_s, config.scoring.proximity, blocking)
        analysis["race"] = result
        record = {"study": job.study, "label": job.label, "predictor": job.predictor, "policy": job.opponent_name,
                  "index": job.index, "seed": job.seed, "directory": str(job.directory(out).relative_to(out)),
                  "result": result.to_dict(collisions=False),
                  "collisions": result.collisions, "scores": race_scalars(analysis)}
        if job.study == MULTI:  # every OV scored by the same rule, on the log as if it were the only one
            analysis["opponents"] = [analyse_race(track, opponent_log(log, opponent.car), dt, config.scoring.start_s,
                                                  config.scoring.proximity) for opponent in result.opponents]
            record["opponent_scores"] = [dict(race_scalars(scores), car=opponent.car, policy=opponent.policy)
                                         for opponent, scores in zip(result.opponents, analysis["opponents"])]
        records.append((record, analysis))
    return records


def _outcomes(pairs) -> Dict[str, np.ndarray]:
    """Per race (record, analysis) of `pairs`: Table I's per-race values."""
    races = [a["race"] for _, a in pairs]
    return {
        "overtaking_rate": np.array([float(race.overtakes > 0) for race in races]),
        "minor_collision_rate": np.array([float(race.collisions_minor) for race in races]),
        "major_collision_rate": np.array([float(race.collisions_major > 0) for race in races]),
        "mse_lon": np.array([_num(r["scores"]["mse_lon"]) for r, _ in pairs]),
        "mse_lat": np.array([_num(r["scores"]["mse_lat"]) for r, _ in pairs]),
    }


def _num(value) -> float:
    return float("nan") if value is None else float(value)


def table_cells(pairs, bootstrap: Bootstrap) -> dict:
    """Table I's cells of one entry from its races (record, analysis)."""
    records = [r for r, _ in pairs]
    analyses = [a for _, a in pairs]
    strata = [r["policy"] for r in records]
    values = _outcomes(pairs)
    cells = {metric: interval(values[metric], strata=strata, bootstrap=bootstrap) for metric in TABLE_METRICS}
    scored = np.array([a["scored"] for a in analyses], dtype=float)
    nll_sum = np.array([float(np.sum(a["nll"])) for a in analyses])
    inside = {k: np.array([float(a["inside_%d" % k][:, -1].sum()) for a in analyses]) for k in (1, 2)}
    cells.update(
        nll_last=interval(nll_sum, scored, strata, bootstrap),
        coverage_1sigma_last=interval(inside[1], scored, strata, bootstrap),
        coverage_2sigma_last=interval(inside[2], scored, strata, bootstrap),
        prediction_time_mean_ms=interval([_num(r["scores"]["prediction_time_mean_ms"]) for r in records],
                                         strata=strata, bootstrap=bootstrap),
    )
    times = np.concatenate([a["prediction_times_ms"] for a in analyses]) if analyses else np.zeros(0)
    steps = analyses[0]["inside_1"].shape[1] if analyses else 0
    valid = sum(a["inside_1"].shape[0] for a in analyses)
    coverage = {("%dsigma" % k): ([float(sum(a["inside_%d" % k][:, h].sum() for a in analyses) / valid)
                                   for h in range(steps)] if valid else []) for k in (1, 2)}
    by_policy = {}
    for policy in sorted(set(strata)):
        mine = [(r, a) for r, a in pairs if r["policy"] == policy]
        outcome = _outcomes(mine)
        by_policy[policy] = {metric: interval(outcome[metric], bootstrap=bootstrap)
                             for metric in ("overtaking_rate", "minor_collision_rate", "major_collision_rate")}
    unscored = [r["scores"]["band_unscored"] for r in records
                if r["scores"]["band"] > 0 and not (np.isfinite(_num(r["scores"]["mse_lon"]))
                                                    and np.isfinite(_num(r["scores"]["mse_lat"])))]
    cells.update(
        races_band_unscored=len(unscored),
        band_unscored_reasons={reason: int(sum(1 for u in unscored if u.get(reason, 0) > 0)) for reason in UNSCORED},
        races=len(records), predictions=int(sum(a["predictions"] for a in analyses)),
        scored=int(scored.sum()), stand_ins=int(sum(a["stand_ins"] for a in analyses)),
        band_predictions=int(sum(a["band"] for a in analyses)),
        races_with_band=int(sum(1 for a in analyses if a["band"] > 0)),
        prediction_time_p99_ms=float(np.percentile(times, 99)) if times.size else float("nan"),
        coverage=coverage, by_policy=by_policy,
        ev_left_track_rate=float(np.mean([bool(a["race"].ev_left_track) for a in analyses])),
        laps_completed_mean=float(np.mean([a["race"].laps_completed for a in analyses])),
    )
    return cells


def unseen_cells(pairs, bootstrap: Bootstrap) -> dict:
    """The unseen-policy study of one entry: NLL and coverage in the band (cooperative term active)
    and over every scored prediction."""
    analyses = [a for _, a in pairs]
    cells = {"races": len(pairs)}
    for window in ("band", "all"):
        masks = [a["in_band"] if window == "band" else np.ones(len(a["nll"]), bool) for a in analyses]
        count = np.array([float(m.sum()) for m in masks])
        nll = [a["nll"][m] for a, m in zip(analyses, masks)]
        cells[window] = {
            "predictions": int(count.sum()),
            "races_with_predictions": int(np.sum(count > 0)),
            "nll_mean": interval([float(v.sum()) for v in nll], count, bootstrap=bootstrap),
            "nll_median": median_interval(nll, bootstrap=bootstrap),
            "coverage_1sigma_last": interval([float(a["inside_1"][m, -1].sum()) for a, m in zip(analyses, masks)],
                                             count, bootstrap=bootstrap),
            "coverage_2sigma_last": interval([float(a["inside_2"][m, -1].sum()) for a, m in zip(analyses, masks)],
                                             count, bootstrap=bootstrap),
        }
    return cells


def suite_cells(pairs, bootstrap: Bootstrap) -> dict:
    """One entry against one opponent of the suite: NLL and coverage in the band and over all
    scored predictions (`unseen_cells`), the race outcomes, and per policy switch how soon the
    OOD flag rose (`RaceResult.policy_switches`)."""
    cells = unseen_cells(pairs, bootstrap)
    outcomes = _outcomes(pairs)
    cells.update({metric: interval(outcomes[metric], bootstrap=bootstrap)
                  for metric in ("overtaking_rate", "minor_collision_rate", "major_collision_rate")})
    switches = [switch for _, a in pairs for switch in a["race"].policy_switches]
    if switches:
        raised = [switch["ood_flag_after_s"] for switch in switches if switch["ood_flag_after_s"] is not None]
        cells["switches"] = {"count": len(switches), "flagged": len(raised),
                             "flagged_within_0_5_s": int(sum(1 for delay in raised if delay <= 0.5 + 1e-9)),
                             "delay_median_s": float(np.median(raised)) if raised else None}
        if all("ev_close_after_s" in switch for switch in switches):  # results written before it lack the key
            close = [switch for switch in switches if switch["ev_close_after_s"] is not None]
            cells["switches"].update(ev_close=len(close), flagged_within_0_5_s_of_close=int(sum(
                1 for switch in close if switch["ood_flag_after_close_s"] is not None
                and switch["ood_flag_after_close_s"] <= 0.5 + 1e-9)))
    return cells


def start_position(race: RaceResult) -> int:
    """The EV's place on the grid (1: ahead of every OV), from the cars' progress at the start."""
    own = race.start[EV]["progress"]
    return 1 + sum(int(race.start[opponent.car]["progress"] > own) for opponent in race.opponents)


def multi_outcomes(pairs) -> Dict[str, np.ndarray]:
    """Per race of the multi-opponent study: a clean finish (the EV's laps completed and no major
    collision in the race: one between OVs also ends it), a position gained (the EV's place at the
    end ahead of its place on the grid), the positions gained, the EV's overtakes, and the EV's own
    minor and major collisions (with any OV)."""
    races = [a["race"] for _, a in pairs]
    gained = np.array([float(start_position(race) - race.ev_final_position) for race in races])
    return {
        "clean_finish_rate": np.array([float(race.laps_completed >= race.laps and race.collisions_major == 0)
                                       for race in races]),
        "position_gain_rate": (gained > 0).astype(float),
        "positions_gained": gained,
        "overtakes_per_race": np.array([float(race.overtakes) for race in races]),
        "minor_collisions_per_race": np.array([float(sum(o.collisions_minor for o in race.opponents))
                                               for race in races]),
        "major_collisions_per_race": np.array([float(sum(o.collisions_major for o in race.opponents))
                                               for race in races]),
    }


def multi_cells(pairs, bootstrap: Bootstrap) -> dict:
    """One entry on one grid of the multi-opponent study: the per-race outcomes (`multi_outcomes`),
    the races a collision between OVs ended, and per OV (grid order) the EV's overtakes of it and
    collisions with it per race and its step-12 1-/2-sigma coverage of that OV, pooled over the
    scored predictions of every race."""
    outcomes = multi_outcomes(pairs)
    races = [a["race"] for _, a in pairs]
    cells = {metric: interval(outcomes[metric], bootstrap=bootstrap) for metric in MULTI_METRICS}
    cells.update(races=len(pairs), races_ended_by_ov_collision=int(sum(
        1 for race in races if race.end_reason == "major_collision"
        and not any(e["severity"] == "major" and EV in e["cars"] for e in race.collisions))))
    opponents = []
    for index, first in enumerate(races[0].opponents if races else []):
        theirs = [race.opponents[index] for race in races]
        scores = [a["opponents"][index] for _, a in pairs]
        scored = np.array([float(s["scored"]) for s in scores])
        opponents.append({
            "car": first.car, "policy": first.policy,
            "overtaken_per_race": interval([float(o.overtaken) for o in theirs], bootstrap=bootstrap),
            "minor_collisions_per_race": interval([float(o.collisions_minor) for o in theirs], bootstrap=bootstrap),
            "major_collisions_per_race": interval([float(o.collisions_major) for o in theirs], bootstrap=bootstrap),
            "coverage_1sigma_last": interval([float(s["inside_1"][:, -1].sum()) for s in scores], scored,
                                             bootstrap=bootstrap),
            "coverage_2sigma_last": interval([float(s["inside_2"][:, -1].sum()) for s in scores], scored,
                                             bootstrap=bootstrap),
            "predictions": int(sum(s["predictions"] for s in scores)), "scored": int(scored.sum()),
            "races_with_predictions": int(np.sum(scored > 0)),
        })
    cells["opponents"] = opponents
    return cells


def _multi_metric(metric):
    def arrays(mine, theirs):
        return multi_outcomes(mine)[metric], multi_outcomes(theirs)[metric], None, None
    return arrays


def multi_comparisons(study_pairs: Dict[str, list], compare: str, bootstrap: Bootstrap, sign_flip: SignFlip,
                      families: Dict[str, int]) -> dict:
    """`compare` against every other entry of the multi-opponent study on the same grids and seeds
    (strata: the grids), every outcome of `multi_outcomes`: one Holm family of its own."""
    return holm_family(_paired_races(study_pairs, compare, {m: _multi_metric(m) for m in MULTI_METRICS}, bootstrap,
                                     sign_flip), MULTI, families)


def _paired_races(study_pairs: Dict[str, list], compare: str, metric_arrays, bootstrap: Bootstrap,
                  sign_flip: SignFlip) -> dict:
    """`compare` against every other label on the races both ran (same policy and seed)."""
    if compare not in study_pairs:
        return {}
    keyed = {label: {(r["policy"], r["seed"]): (r, a) for r, a in pairs} for label, pairs in study_pairs.items()}
    out = {}
    for other in study_pairs:
        if other == compare:
            continue
        units = sorted(set(keyed[compare]) & set(keyed[other]))
        strata = [policy for policy, _ in units]
        mine = [keyed[compare][u] for u in units]
        theirs = [keyed[other][u] for u in units]
        out[other] = {metric: paired(*function(mine, theirs), strata=strata, bootstrap=bootstrap,
                                     sign_flip=sign_flip)
                      for metric, function in metric_arrays.items()}
    return out


def _table_metric(metric):
    def arrays(mine, theirs):
        a = _outcomes(mine)[metric]
        b = _outcomes(theirs)[metric]
        return a, b, None, None
    return arrays


def _unseen_metric(key):
    def arrays(mine, theirs):
        def parts(pairs):
            if key == "nll":
                return (np.array([float(a["nll"][a["in_band"]].sum()) for _, a in pairs]),
                        np.array([float(a["in_band"].sum()) for _, a in pairs]))
            k = int(key[-1])
            return (np.array([float(a["inside_%d" % k][a["in_band"], -1].sum()) for _, a in pairs]),
                    np.array([float(a["in_band"].sum()) for _, a in pairs]))
        (num_a, den_a), (num_b, den_b) = parts(mine), parts(theirs)
        return num_a, num_b, den_a, den_b
    return arrays


# ---------------------------------------------------------------------- open loop
def open_loop_units(config: ExperimentConfig, sources: Sequence[RaceJob], replays: Dict[str, dict],
                    results: Dict[str, RaceResult]) -> List[dict]:
    """Per common log: its policy, the scored windows' masks (band / all) and per label the scores
    (`replays` and `results` keyed by the race's directory relative to the output)."""
    unseen_name = policy_name(config.unseen.policy)
    units = []
    labels = [entry.label for entry in config.open_loop_entries]
    for source in sources:
        key = str(source.directory("."))
        arrays = replays[key]
        t, gap = arrays["t"], arrays["gap"]
        scored = t >= config.scoring.start_s - 1e-9  # the replayed ticks hold their horizon inside the race
        name = policy_name(source.policy)
        blocking = blocking_of(results[key], source.policy) if name == unseen_name else None
        band = scored & band_mask(gap, config.scoring.proximity, blocking)
        units.append({"source": source, "policy": name, "masks": {"band": band, "all": scored},
                      "scores": {label: {key: arrays["%s__%s" % (label, key)] for key in
                                         ("lon_error", "lat_error", "nll", "inside_1", "inside_2")}
                                 for label in labels}})
    return units


def _open_loop_group(units: Sequence[dict], labels: Sequence[str], compare: str, bootstrap: Bootstrap,
                     sign_flip: SignFlip, name: str, families: Dict[str, int]) -> dict:
    strata = [u["policy"] for u in units]
    group = {"logs": len(units)}
    for window in OPEN_LOOP_WINDOWS:
        masks = [u["masks"][window] for u in units]
        count = np.array([float(m.sum()) for m in masks])
        per_label = {}
        sums = {}
        for label in labels:
            scores = [u["scores"][label] for u in units]
            steps = scores[0]["lon_error"].shape[1] if scores and scores[0]["lon_error"].ndim == 2 else 12

            def per_log(key, transform, step):
                return np.array([float(transform(s[key][m, step]).sum()) if m.any() else 0.0
                                 for s, m in zip(scores, masks)])

            square = np.square
            ident = lambda v: v.astype(float)
            lon = [per_log("lon_error", square, h) for h in range(steps)]
            lat = [per_log("lat_error", square, h) for h in range(steps)]
            nll = per_log("nll", ident, -1)
            in1, in2 = per_log("inside_1", ident, -1), per_log("inside_2", ident, -1)
            sums[label] = {"mse_lon_last": lon[-1], "mse_lat_last": lat[-1], "nll_last": nll,
                           "coverage_1sigma_last": in1, "coverage_2sigma_last": in2}
            per_label[label] = {
                "mse_lon": [interval(v, count, strata, bootstrap) for v in lon],
                "mse_lat": [interval(v, count, strata, bootstrap) for v in lat],
                "nll_last": interval(nll, count, strata, bootstrap),
                "nll_last_median": median_interval([s["nll"][m, -1] for s, m in zip(scores, masks)], strata,
                                                   bootstrap),
                "coverage_1sigma_last": interval(in1, count, strata, bootstrap),
                "coverage_2sigma_last": interval(in2, count, strata, bootstrap),
                "coverage": {"%dsigma" % k: [float(sum(s["inside_%d" % k][m, h].sum() for s, m in zip(scores, masks))
                                                   / max(count.sum(), 1.0)) for h in range(steps)] for k in (1, 2)},
                "windows": int(count.sum()),
            }
        comparisons = {}
        if compare in sums:
            for other in labels:
                if other != compare:
                    comparisons[other] = {metric: paired(sums[compare][metric], sums[other][metric], count, count,
                                                         strata, bootstrap, sign_flip) for metric in sums[compare]}
        group[window] = {"windows": int(count.sum()), "predictors": per_label,
                         "comparisons": holm_family(comparisons, "open_loop.%s.%s" % (name, window), families)}
    return group


def open_loop_summary(config: ExperimentConfig, units: Sequence[dict], bootstrap: Bootstrap, sign_flip: SignFlip,
                      families: Dict[str, int]) -> dict:
    """The open-loop study's groups; each (group, window) table's comparisons are one Holm family
    (its size into `families`)."""
    labels = [entry.label for entry in config.open_loop_entries]
    compare = config.statistics.compare
    trained = {policy_name(p) for p in config.policies}
    groups = {"trained": [u for u in units if u["policy"] in trained]}
    for policy in sorted({u["policy"] for u in units}):
        groups[policy] = [u for u in units if u["policy"] == policy]
    return {"reference": config.open_loop.reference,
            "logs": [{"directory": str(u["source"].directory(".")), "policy": u["policy"],
                      "windows_band": int(u["masks"]["band"].sum()), "windows_all": int(u["masks"]["all"].sum())}
                     for u in units],
            "groups": {name: _open_loop_group(members, labels, compare, bootstrap, sign_flip, name, families)
                       for name, members in groups.items() if members}}


# ---------------------------------------------------------------------- all of it
def summarise(config: ExperimentConfig, jobs: Sequence[RaceJob], out, track: Track, dt: float,
              sources: Optional[Sequence[RaceJob]] = None, replays: Optional[Dict[str, dict]] = None):
    """results.json's content, and what the figures need besides it (per-prediction arrays).
    `replays`: the open-loop scores of the common logs `sources`, keyed by the race's directory
    relative to `out`."""
    bootstrap, sign_flip = bootstrap_of(config), sign_flip_of(config)
    families: Dict[str, int] = {}  # the Holm families' sizes, filled as their comparisons are made
    analysed = analyse_jobs(config, jobs, out, track, dt)
    by_study: Dict[str, Dict[str, list]] = {TABLE: {}, UNSEEN: {}, SUITE: {}, MULTI: {}, OPEN_LOOP: {}}
    for (record, analysis), job in zip(analysed, jobs):
        by_study[job.study].setdefault(job.label, []).append((record, analysis))
    compare = config.statistics.compare
    summary = {
        "protocol_version": PROTOCOL_VERSION, "mode": config.mode, "profile": config.profile,
        "config": config_summary(config), "dt": dt,
        "scoring": {"start_s": config.scoring.start_s, "proximity": list(config.scoring.proximity)},
        "statistics": {"confidence": config.statistics.confidence, "resamples": config.statistics.resamples,
                       "seed": config.statistics.seed, "compare": compare, "paired_test": PAIRED_TEST,
                       "permutations": sign_flip.permutations, "correction": CORRECTION, "families": families},
        "races": [record for record, _ in analysed],
        "table": {entry.label: table_cells(by_study[TABLE][entry.label], bootstrap)
                  for entry in config.predictors if entry.label in by_study[TABLE]},
        "unseen": {entry.label: unseen_cells(by_study[UNSEEN][entry.label], bootstrap)
                   for entry in config.unseen.predictors if entry.label in by_study[UNSEEN]},
        "comparisons": {
            TABLE: holm_family(_paired_races(by_study[TABLE], compare, {m: _table_metric(m) for m in TABLE_METRICS},
                                             bootstrap, sign_flip), TABLE, families),
            UNSEEN: holm_family(_paired_races(by_study[UNSEEN], compare,
                                              {"nll_band": _unseen_metric("nll"),
                                               "coverage_2sigma_band": _unseen_metric("in2")},
                                              bootstrap, sign_flip), UNSEEN, families),
        },
        "open_loop": {},
    }
    if by_study[SUITE]:
        summary["suite"] = {entry.label: {opponent.label: suite_cells(
            [(r, a) for r, a in by_study[SUITE][entry.label] if r["policy"] == opponent.label], bootstrap)
            for opponent in config.suite.opponents}
            for entry in config.suite.predictors if entry.label in by_study[SUITE]}
        summary["comparisons"][SUITE] = holm_family(
            _paired_races(by_study[SUITE], compare, {"nll_band": _unseen_metric("nll"),
                                                     "coverage_2sigma_band": _unseen_metric("in2")},
                          bootstrap, sign_flip), SUITE, families)
    if by_study[MULTI]:
        summary["multi"] = {entry.label: {grid.label: multi_cells(
            [(r, a) for r, a in by_study[MULTI][entry.label] if r["policy"] == grid.label], bootstrap)
            for grid in config.multi.grids}
            for entry in config.multi.predictors if entry.label in by_study[MULTI]}
        summary["comparisons"][MULTI] = multi_comparisons(by_study[MULTI], compare, bootstrap, sign_flip, families)
    if sources and replays:
        results = {str(job.directory(".")): analysis["race"] for (_, analysis), job in zip(analysed, jobs)}
        units = open_loop_units(config, sources, replays, results)
        summary["open_loop"] = open_loop_summary(config, units, bootstrap, sign_flip, families)
    extras = {"unseen_nll": {label: [a["nll"][a["in_band"]] for _, a in pairs]
                             for label, pairs in by_study[UNSEEN].items()}}
    return summary, extras
