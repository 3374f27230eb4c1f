#!/usr/bin/env python3
"""Two runs of the same protocol (same seeds, plants and drivers) race by race: what changed.

    python tools/compare_runs.py results/sqp/results.json results/results.json [--study table]

For each predictor of the study (table: the Table I races; unseen: the cooperative OV), the
outcomes of run A and run B on the same races, and A - B with its paired bootstrap interval
(the protocol's own statistics, `apps.stats.paired`) and the Wilcoxon p-value: overtaking rate,
major collisions, EV off the track, and the EV MPCC's solve time p99 per race. Prints a
Markdown table. Races are matched by (study, label, policy, seed); a race in only one run is
left out and counted.
"""
import argparse
import json
import sys
from pathlib import Path

import numpy as np

from kmdkl_racing.apps.stats import Bootstrap, interval, paired

METRICS = (
    ("overtaking rate", lambda result: float(result["overtakes"] > 0)),
    ("major collision rate", lambda result: float(result["collisions_major"] > 0)),
    ("EV off the track", lambda result: float(bool(result["ev_left_track"]))),
    ("EV solve p99 (ms, mean of races)", lambda result: float(result["solve_time_ms"]["p99"])),
)


def _races(path: Path, study: str) -> dict:
    data = json.loads(path.read_text())
    return {(race["study"], race["label"], race["policy"], race["seed"]): race for race in data["races"]
            if race["study"] == study}, data


def _cell(value: dict, digits: int) -> str:
    return "%.*f [%.*f, %.*f]" % (digits, value["value"], digits, value["low"], digits, value["high"])


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("run_a", type=Path, help="results.json of run A")
    parser.add_argument("run_b", type=Path, help="results.json of run B")
    parser.add_argument("--study", default="table", help="the races of this study (table or unseen; default table)")
    args = parser.parse_args(argv)
    for path in (args.run_a, args.run_b):
        if not path.is_file():
            parser.error("no such results file: %s" % path)
    races_a, data_a = _races(args.run_a, args.study)
    races_b, data_b = _races(args.run_b, args.study)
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
            a = np.array([metric(races_a[key]["result"]) for key in keys])
            b = np.array([metric(races_b[key]["result"]) for key in keys])
            digits = 1 if "ms" in name else 2
            difference = paired(a, b, strata=strata, bootstrap=bootstrap)
            print("| %s | %s | %s | %s | %+.*f [%+.*f, %+.*f] | %.3f |" % (
                predictor, name, _cell(interval(a, strata=strata, bootstrap=bootstrap), digits),
                _cell(interval(b, strata=strata, bootstrap=bootstrap), digits), digits, difference["difference"],
                digits, difference["low"], digits, difference["high"], difference["p"]))
    return 0


if __name__ == "__main__":
    sys.exit(main())
