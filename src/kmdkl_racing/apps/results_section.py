"""`kmdkl-racing results-section`: the results page of the documentation, generated from a results.json.

The section lies between the markers `<!-- results:begin -->` and `<!-- results:end -->` of
docs/experiment/results.md and is made by the same table functions as report.md (`tables`), from
the committed results.json of the run it cites, so its numbers are that file's. The README's
headline (between `<!-- headline:begin -->` and `<!-- headline:end -->`: the six Table I
predictors' overtaking and major collision rates and their open-loop lateral error, from the
same file) is written and checked with it. The paired comparisons are one
compact table (`tables.comparison_matrix_markdown`: metric x other entry, difference [interval]
and the deciding p, bold where shown) under a caption that says which test and correction made
that file's p-values (`tables.comparison_method`): an older results.json without the record is
labelled Wilcoxon on per-unit ratios, uncorrected. Every comparison with its reading: report.md.

    kmdkl-racing results-section --results results/results.json              # rewrite the page's section (and the README's headline)
    kmdkl-racing results-section --results results/results.json --check      # exit 1 if either is not current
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
HEADLINE_BEGIN, HEADLINE_END = "<!-- headline:begin -->", "<!-- headline:end -->"
PAGE = Path("docs") / "experiment" / "results.md"   # under the package root
HEADLINE_ROWS = (("Overtaking rate", "table"), ("Major collision rate", "table"),
                 ("Lateral MSE at step 12 (m²)", "open_loop"))


def load_results(path) -> dict:
    try:
        results = json.loads(Path(path).read_text())
    except (OSError, ValueError) as error:
        raise InputError("cannot read results %s: %s" % (path, error))
    for key in ("protocol_version", "config", "table", "comparisons", "statistics"):
        if not isinstance(results, dict) or key not in results:  # a JSON null, list or number is no results.json
            raise InputError("%s is not a results.json of `kmdkl-racing evaluate` (no %r)" % (path, key))
    return results


def _relative(path) -> str:
    """`path` as the page names it: relative to the package root (where it lies inside it)."""
    try:
        return str(Path(path).resolve().relative_to(package_root().resolve()))
    except ValueError:
        return str(path)


def section(results: dict, source: str, ideal: Optional[dict] = None, ideal_source: Optional[str] = None) -> str:
    """The results page's section (without the markers)."""
    facts = tables.describe(results)
    config = results["config"]
    run = results.get("run") or {}
    text = ["## The committed run (%s, commit %s, %s profile; generated from `%s`)" % (
                facts["date"], facts["commit"], facts["profile"], source), "",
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


def headline(results: dict, source: str) -> str:
    """The README's headline: Table I's outcomes and the open-loop lateral error of the Table I
    predictors, rows of the results page's tables (the same cells), and where the rest is."""
    facts = tables.describe(results)
    names = [tables.display(name) for name in tables.labels(results)]
    found = {}
    for study, markdown in (("table", tables.table_markdown(results)),
                            ("open_loop", tables.open_loop_markdown(results) if results.get("open_loop") else "")):
        lines = markdown.splitlines()
        if not lines:
            continue
        header = [cell.strip() for cell in lines[0].strip().strip("|").split("|")]
        for line in lines[2:]:
            cells = [cell.strip() for cell in line.strip().strip("|").split("|")]
            found[(cells[0], study)] = {name: cells[header.index(name)] for name in names if name in header}
    rows = [(title, found[(title, study)]) for title, study in HEADLINE_ROWS if (title, study) in found]
    text = ["%s races of the paper's protocol in simulation (%s profile, commit %s; `%s`, 95 %% bootstrap "
            "intervals; the open-loop error on the common logs with the EV close behind):"
            % (facts["races"], facts["profile"], facts["commit"], source), "",
            "| | %s |" % " | ".join(names), "|---|" + "---|" * len(names)]
    text += ["| %s%s | %s |" % ("Open-loop l" if title.startswith("Lateral") else "", title[1:] if title.startswith(
        "Lateral") else title, " | ".join(cells.get(name, "n/a") for name in names)) for title, cells in rows]
    return "\n".join(text) + "\n"


def current_section(text: str, begin: str = BEGIN, end: str = END) -> Optional[str]:
    if begin not in text or end not in text:
        return None
    return text.split(begin, 1)[1].split(end, 1)[0].strip("\n") + "\n"


def replace_section(text: str, body: str, begin: str = BEGIN, end: str = END, what: str = "the page") -> str:
    if begin not in text or end not in text:
        raise InputError("%s has no %s ... %s markers for the results" % (what, begin, end))
    before, rest = text.split(begin, 1)
    _, after = rest.split(end, 1)
    return before + begin + "\n" + body + end + after


def add_arguments(parser) -> None:
    parser.add_argument("--results", required=True, help="results.json of the run the results page cites")
    parser.add_argument("--ideal", help="results.json of the same protocol with --profile ideal (a second table)")
    parser.add_argument("--page", help="the page to update (default: the package's %s)" % PAGE.as_posix())
    parser.add_argument("--readme", help="the README whose headline to update (default: the package's README.md; "
                        "one without the headline markers is left alone)")
    parser.add_argument("--check", action="store_true", help="only check that the section and the headline are "
                        "current (exit 1 if not)")
    parser.add_argument("--print", action="store_true", help="print the section instead of writing it")


def _read(path: Path) -> str:
    try:
        return path.read_text()
    except OSError as error:
        raise InputError("cannot read %s: %s" % (path, error))


def run(args) -> int:
    page = Path(args.page) if args.page else package_root() / PAGE
    readme = Path(args.readme) if args.readme else package_root() / "README.md"
    results = load_results(args.results)
    ideal = load_results(args.ideal) if args.ideal else None
    body = section(results, _relative(args.results), ideal, _relative(args.ideal) if args.ideal else None)
    if args.print:
        sys.stdout.write(body)
        return 0
    # (file, its text, the markers, what goes between them); the README only where it has the markers
    targets = [(page, _read(page), BEGIN, END, body)]
    readme_text = readme.read_text() if readme.is_file() else ""
    if HEADLINE_BEGIN in readme_text:
        targets.append((readme, readme_text, HEADLINE_BEGIN, HEADLINE_END, headline(results, _relative(args.results))))
    if args.check:
        stale = [path for path, text, begin, end, content in targets if current_section(text, begin, end) != content]
        for path in stale:
            print("%s: the results are not the ones %s gives; run `kmdkl-racing results-section --results %s%s`"
                  % (path, args.results, args.results, " --ideal %s" % args.ideal if args.ideal else ""))
        if not stale:
            print("%s: the results match %s" % (" and ".join(str(t[0]) for t in targets), args.results))
        return 1 if stale else 0
    for path, text, begin, end, content in targets:
        path.write_text(replace_section(text, content, begin, end, str(path)))
        print("wrote the results of %s from %s" % (path, args.results))
    return 0
