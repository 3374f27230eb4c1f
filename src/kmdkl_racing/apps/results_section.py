"""`kmdkl-racing results-section`: the README's results section, generated from a results.json.

The section lies between the markers `<!-- results:begin -->` and `<!-- results:end -->` of the
README and is made by the same table functions as report.md (`tables`), from the committed
results.json of the run it cites, so its numbers are that file's. The paired comparisons are one
compact table (`tables.comparison_matrix_markdown`: metric x other entry, difference [interval]
and the deciding p, bold where shown) under a caption that says which test and correction made
that file's p-values (`tables.comparison_method`): an older results.json without the record is
labelled Wilcoxon on per-unit ratios, uncorrected. Every comparison with its reading: report.md.

    kmdkl-racing results-section --results results/results.json              # rewrite README.md's section
    kmdkl-racing results-section --results results/results.json --check      # exit 1 if it is not current
    kmdkl-racing results-section --results results/results.json --ideal results/ideal/results.json
"""
import json
import sys
from pathlib import Path
from typing import Optional

from ..errors import InputError
from ..paths import package_root
from . import tables

BEGIN, END = "<!-- results:begin -->", "<!-- results:end -->"


def load_results(path) -> dict:
    try:
        results = json.loads(Path(path).read_text())
    except (OSError, ValueError) as error:
        raise InputError("cannot read results %s: %s" % (path, error))
    for key in ("protocol_version", "config", "table", "comparisons", "statistics"):
        if key not in results:
            raise InputError("%s is not a results.json of `kmdkl-racing evaluate` (no %r)" % (path, key))
    return results


def _relative(path, readme) -> str:
    try:
        return str(Path(path).resolve().relative_to(Path(readme).resolve().parent))
    except ValueError:
        return str(path)


def section(results: dict, source: str, ideal: Optional[dict] = None, ideal_source: Optional[str] = None) -> str:
    """The README's results section (without the markers)."""
    facts = tables.describe(results)
    config = results["config"]
    run = results.get("run") or {}
    text = ["### Results (%s, commit %s, %s profile; generated from `%s`)" % (facts["date"], facts["commit"],
                                                                           facts["profile"], source), "",
            "%s races (%s per policy and predictor, %s laps). Every cell: mean with its %d %% bootstrap interval over"
            " races; `kmdkl-racing results-section` wrote this section from the results file, `report.md` beside it"
            " has every table and figure." % (facts["races"], facts["per_policy"], facts["laps"],
                                              int(round(100 * results["statistics"]["confidence"]))), ""]
    if results.get("open_loop"):
        text += ["**Prediction accuracy, open loop on common logs** (trained policies, EV close behind: %s):"
                 % tables.open_loop_window_line(results), "", tables.open_loop_markdown(results), ""]
    text += ["**Table I in closed loop** (each predictor's own races; its errors are closed-loop):", "",
             tables.table_markdown(results), ""]
    if results.get("unseen"):
        text += ["**Unseen (%s) policy**, closed loop:" % config["unseen"]["policy"], "",
                 tables.unseen_markdown(results), ""]
    if tables.comparison_rows(results):
        recorded = tables.statistics_method(results["statistics"])["recorded"]
        legend = ("†: the interval and the adjusted p disagree (report.md gives the reason and the raw p of each)"
                  if recorded else "†: the interval and the p-value disagree, as two statistics can (report.md"
                  " lists every comparison)")
        text += ["**Paired comparisons**: %s Bold: shown; %s." % (tables.comparison_method(results), legend), "",
                 tables.comparison_matrix_markdown(results), ""]
    if ideal is not None:
        text += ["**Ideal profile** (true states, no delays; `%s`), Table I in closed loop:" % ideal_source, "",
                 tables.table_markdown(ideal), ""]
        if ideal.get("open_loop"):
            text += ["Open loop, %s:" % tables.open_loop_window_line(ideal), "", tables.open_loop_markdown(ideal), ""]
    if run.get("races_per_minute"):
        text += [tables.run_line(results) + ".", ""]
    return "\n".join(text).rstrip() + "\n"


def current_section(readme_text: str) -> Optional[str]:
    if BEGIN not in readme_text or END not in readme_text:
        return None
    return readme_text.split(BEGIN, 1)[1].split(END, 1)[0].strip("\n") + "\n"


def replace_section(readme_text: str, body: str) -> str:
    if BEGIN not in readme_text or END not in readme_text:
        raise InputError("the README has no %s ... %s markers for the results section" % (BEGIN, END))
    before, rest = readme_text.split(BEGIN, 1)
    _, after = rest.split(END, 1)
    return before + BEGIN + "\n" + body + END + after


def add_arguments(parser) -> None:
    parser.add_argument("--results", required=True, help="results.json of the run the README cites")
    parser.add_argument("--ideal", help="results.json of the same protocol with --profile ideal (a second table)")
    parser.add_argument("--readme", help="the README to update (default: the package's README.md)")
    parser.add_argument("--check", action="store_true", help="only check that the section is current (exit 1 if not)")
    parser.add_argument("--print", action="store_true", help="print the section instead of writing it")


def run(args) -> int:
    readme = Path(args.readme) if args.readme else package_root() / "README.md"
    results = load_results(args.results)
    ideal = load_results(args.ideal) if args.ideal else None
    body = section(results, _relative(args.results, readme), ideal,
                   _relative(args.ideal, readme) if args.ideal else None)
    if args.print:
        sys.stdout.write(body)
        return 0
    try:
        text = readme.read_text()
    except OSError as error:
        raise InputError("cannot read %s: %s" % (readme, error))
    if args.check:
        if current_section(text) != body:
            print("%s: the results section is not the one %s gives; run `kmdkl-racing results-section --results %s`"
                  % (readme, args.results, args.results))
            return 1
        print("%s: the results section matches %s" % (readme, args.results))
        return 0
    readme.write_text(replace_section(text, body))
    print("wrote the results section of %s from %s" % (readme, args.results))
    return 0
