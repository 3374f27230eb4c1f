#!/usr/bin/env python3
"""Two runs of the same protocol (same seeds, plants and drivers) race by race: what changed.

    python tools/compare_runs.py results/sqp/results.json results/results.json [--study table]
    python tools/compare_runs.py out/experiment results/results.json     # a run directory: its races so far

For each predictor of the study (table: the Table I races; unseen: the cooperative OV), the
outcomes of run A and run B on the same races, and A - B with its paired bootstrap interval
(the protocol's own statistics, `apps.stats.paired`) and its sign-flip permutation p-value: overtaking rate,
major collisions, EV off the track, and the EV MPCC's solve time p99 per race. Prints a
Markdown table. Races are matched by (study, label, policy, seed); a race in only one run is
left out and counted. A run directory instead of a results.json reads the result.json of every
race finished in it (a run still going, or one whose summary was not written; without races, its
results.json), and
--write-races FILE saves those as a results-like JSON (commit, races) to keep beside a comparison.
A second table says, per predictor, how many races ended the same in both runs (overtakes, collisions,
end, laps, duration to 0.01 s, EV off the track) and, for the others, what run A's cars' control loops
did (schema 2 results): a solve rejected or failed, the supervisor on a degraded opponent input
(stand-in, held obstacle, planned stop), or neither (only the periods before the first inputs).
"""
import argparse
import json
import sys
from pathlib import Path

import numpy as np

from kmdkl_racing.apps.stats import Bootstrap, interval, paired
from kmdkl_racing.session.result import RaceResult

METRICS = (
    ("overtaking rate", lambda result: float(result.overtakes > 0)),
    ("major collision rate", lambda result: float(result.collisions_major > 0)),
    ("EV off the track", lambda result: float(bool(result.ev_left_track))),
    ("EV solve p99 (ms, mean of races)", lambda result: float(result.solve_time_ms["p99"])),
)


def _run(path: Path) -> dict:
    """A results.json, or the finished races of a run directory in the same shape (a directory
    without races, as committed under results/, is read from its results.json)."""
    result_paths = [] if path.is_file() else sorted(path.glob("races/*/*/*/result.json"))
    if not result_paths:
        summary = path if path.is_file() else path / "results.json"
        return json.loads(summary.read_text()) if summary.is_file() else {"commit": None, "races": []}
    races = []
    for result_path in result_paths:
        study, label = result_path.parts[-4], result_path.parts[-3]
        result = RaceResult.load(result_path)
        races.append({"study": study, "label": label, "policy": result.policy, "seed": result.seed,
                      "directory": str(result_path.parent.relative_to(path)),
                      "result": result.to_dict(collisions=False), "collisions": result.collisions})
    protocol = path / "protocol.json"
    commit = json.loads(protocol.read_text()).get("commit") if protocol.is_file() else None
    return {"commit": commit, "races": races}


def _races(data: dict, study: str) -> dict:
    """(study, label, policy, seed) -> RaceResult of every race of `study`."""
    return {(race["study"], race["label"], race["policy"], race["seed"]): RaceResult.from_record(race)
            for race in data["races"] if race["study"] == study}


def _outcome(result: RaceResult) -> tuple:
    return (result.overtakes, result.collisions_minor, result.collisions_major, result.end_reason,
            result.laps_completed, round(float(result.duration_s), 2), bool(result.ev_left_track))


def _acted(result: RaceResult) -> str:
    """What a changed race's control loops did (schema 2): the judgement, the degraded modes, or neither."""
    if not result.solver:
        return "not recorded (schema 1)"
    cars = ("ev", "ov")
    if any(result.solver[car][key] for car in cars for key in ("rejected", "qp_failed", "fallback")):
        return "a solve rejected or failed"
    if any(result.supervisor[car][key] for car in cars for key in ("stand_in", "held", "stopped")):
        return "a degraded opponent input"
    return "neither (start only)"


def changes_markdown(races_a: dict, races_b: dict, common) -> str:
    """Per predictor: the races that ended the same, and what run A's loops did in the others."""
    kinds = ("a solve rejected or failed", "a degraded opponent input", "neither (start only)", "not recorded (schema 1)")
    lines = ["| predictor | races | same outcome | changed: %s |" % " | ".join(kinds), "|---|---|---|" + "---|" * len(kinds)]
    for predictor in sorted({key[1] for key in common}):
        keys = [key for key in common if key[1] == predictor]
        changed = [races_a[key] for key in keys if _outcome(races_a[key]) != _outcome(races_b[key])]
        counts = [sum(1 for result in changed if _acted(result) == kind) for kind in kinds]
        lines.append("| %s | %d | %d | %s |" % (predictor, len(keys), len(keys) - len(changed),
                                               " | ".join(str(count) for count in counts)))
    return "\n".join(lines)


def _cell(value: dict, digits: int) -> str:
    return "%.*f [%.*f, %.*f]" % (digits, value["value"], digits, value["low"], digits, value["high"])


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("run_a", type=Path, help="results.json or run directory of run A")
    parser.add_argument("run_b", type=Path, help="results.json or run directory of run B")
    parser.add_argument("--study", default="table", help="the races of this study (table or unseen; default table)")
    parser.add_argument("--write-races", type=Path, metavar="FILE", help="save run A's races (results-like JSON)")
    args = parser.parse_args(argv)
    for path in (args.run_a, args.run_b):
        if not path.exists():
            parser.error("no such results file or run directory: %s" % path)
    data_a, data_b = _run(args.run_a), _run(args.run_b)
    if args.write_races:
        args.write_races.write_text(json.dumps({"commit": data_a.get("commit"), "races": data_a["races"]}))
    races_a, races_b = _races(data_a, args.study), _races(data_b, args.study)
    common = sorted(set(races_a) & set(races_b), key=str)
    if not common:
        parser.error("the runs share no race of study %r" % args.study)
    bootstrap = Bootstrap()
    print("A = %s (commit %s), B = %s (commit %s); %d races of study %r in both, %d in only one"
          % (args.run_a, data_a.get("commit"), args.run_b, data_b.get("commit"), len(common), args.study,
             len(set(races_a) ^ set(races_b))))
    print()
    print("| predictor | metric | A | B | A - B [95 %] | p |")
    print("|---|---|---|---|---|---|")
    for predictor in sorted({key[1] for key in common}):
        keys = [key for key in common if key[1] == predictor]
        strata = [key[2] for key in keys]
        for name, metric in METRICS:
            a = np.array([metric(races_a[key]) for key in keys])
            b = np.array([metric(races_b[key]) for key in keys])
            digits = 1 if "ms" in name else 2
            difference = paired(a, b, strata=strata, bootstrap=bootstrap)
            print("| %s | %s | %s | %s | %+.*f [%+.*f, %+.*f] | %.3f |" % (
                predictor, name, _cell(interval(a, strata=strata, bootstrap=bootstrap), digits),
                _cell(interval(b, strata=strata, bootstrap=bootstrap), digits), digits, difference["difference"],
                digits, difference["low"], digits, difference["high"], difference["p"]))
    print()
    print(changes_markdown(races_a, races_b, common))
    return 0


if __name__ == "__main__":
    sys.exit(main())
