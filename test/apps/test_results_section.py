"""The results page (docs/experiment/results.md) and the README's headline are generated from a
results.json (`kmdkl-racing results-section`).

data/quick_results.json is a trimmed `kmdkl-racing evaluate --quick` results file (races reduced to
their keys, the open-loop groups to `trained`): the generator must put exactly its numbers into
the section. When the repository holds the cited full run (results/results.json), the page's
section and the README's headline must be the ones generated from it."""
import json
from pathlib import Path

import pytest

from kmdkl_racing.apps import results_section, tables
from kmdkl_racing.cli import main
from kmdkl_racing.errors import InputError
from kmdkl_racing.paths import package_root

EXAMPLE = Path(__file__).parent / "data" / "quick_results.json"


@pytest.fixture(scope="module")
def results():
    return json.loads(EXAMPLE.read_text())


def _row(text, title):
    line = next(line for line in text.splitlines() if line.startswith("| %s |" % title))
    return [cell.strip() for cell in line.strip("|").split("|")][1:]


def test_the_section_holds_the_results_numbers(results):
    text = results_section.section(results, "results/results.json")
    names = tables.labels(results)
    assert _row(text, "")[: len(names)] == [tables.display(n) for n in names]
    overtaking = [tables.cell(results["table"][n]["overtaking_rate"], 2) for n in names]
    assert _row(text, "Overtaking rate") == overtaking
    band = results["open_loop"]["groups"]["trained"]["band"]
    lateral = [tables.cell(band["predictors"][n]["mse_lat"][-1], 4) for n in names]
    assert _row(text, "Lateral MSE at step 12 (m²)") == lateral
    windows = _row(text, "Windows scored")
    assert set(windows) == {str(band["windows"])}  # the same windows for every predictor
    assert "%d windows on %d common logs" % (band["windows"], results["open_loop"]["groups"]["trained"]["logs"]) in text
    unseen = [tables.cell(results["unseen"][n]["band"]["nll_mean"], 2) for n in tables.labels(results, "unseen")]
    assert _row(text, "Mean NLL, in the band") == unseen


def _as_new_method(results, p_values):
    """`results` as if made with the sign-flip test: the method recorded, Holm over each table's
    family, the raw p-values replaced by `p_values(row)`."""
    import copy

    from kmdkl_racing.apps import stats, summary

    made = copy.deepcopy(results)
    made["statistics"].update(paired_test=stats.PAIRED_TEST, permutations=stats.PERMUTATIONS,
                              correction=stats.CORRECTION)
    families = {}
    for family, _, _ in tables.SHOWN_FAMILIES:
        comparisons = tables.comparison_family(made, family)
        for other, metrics in comparisons.items():
            for metric, value in metrics.items():
                value["p"] = p_values(dict(value, other=other, metric=metric))
        summary.holm_family(comparisons, family, families)
    made["statistics"]["families"] = families
    return made


def test_an_old_results_file_is_rendered_with_its_own_method(results):
    """quick_results.json predates the recorded method: Wilcoxon on per-unit ratios, uncorrected."""
    assert "paired_test" not in results["statistics"]
    text = results_section.section(results, "results/results.json")
    assert "Wilcoxon signed-rank test on the per-race (per-log) ratios" in text and "uncorrected" in text
    assert "Holm" not in text
    rows = tables.comparison_rows(results)
    matrix = tables.comparison_matrix_markdown(results)
    assert matrix in text and len(rows) > 0
    for row in rows:  # every comparison has its cell, with the file's own (uncorrected) p
        number = tables.cell({"value": row["difference"], "low": row["low"], "high": row["high"]},
                             tables.metric_digits(row["metric"]))
        assert "%s, p %s" % (number, tables.p_value(row["p"])) in matrix
    assert "- open loop" not in text  # the bullets became the table; report.md keeps the full list
    full = tables.comparisons_markdown(results)
    assert "Wilcoxon p (per-unit ratios, uncorrected)" in full and "Holm" not in full
    assert len([line for line in full.splitlines() if line.startswith("| open loop")]) == \
        len([row for row in rows if row["short"] == "open loop"])


def test_readings_follow_the_method_that_made_the_file():
    old = {"confidence": 0.95}
    new = {"confidence": 0.95, "paired_test": "sign-flip", "permutations": 9999, "families": {"table": 25}}
    made_up = {"compare": "kmdkl", "difference": -0.2, "low": -0.3, "high": -0.1, "p": 0.5, "n": 10,
               "family": "table"}
    # an old file: the uncorrected Wilcoxon p, and the reason when it disagrees with the interval
    assert tables.reading(made_up, old).startswith("not conclusive") and "another statistic" in tables.reading(
        made_up, old)
    assert tables.reading(dict(made_up, p=0.01), old) == "KM-DKL lower"
    assert tables.reading(dict(made_up, high=0.05), old).startswith("no difference shown")
    assert "another statistic" in tables.reading(dict(made_up, high=0.05, p=0.01), old)
    # a new file: the Holm-adjusted p decides
    assert tables.reading(dict(made_up, p=0.001, p_holm=0.02), new) == "KM-DKL lower"
    corrected = tables.reading(dict(made_up, p=0.01, p_holm=0.2), new)
    assert corrected.startswith("not shown after the correction") and "25 comparisons" in corrected
    edge = tables.reading(dict(made_up, p=0.06, p_holm=0.5), new)
    assert edge.startswith("not conclusive") and "near the edge" in edge
    few = tables.reading(dict(made_up, n=4, p=0.12, p_holm=1.0), new)  # 2 of 16 swap patterns reach |D|
    assert "cannot give p below 0.125" in few and "too few units" in few
    assert tables.reading(dict(made_up, high=0.05, p=0.3, p_holm=1.0), new).startswith("no difference shown")
    assert "near the edge" in tables.reading(dict(made_up, high=0.05, p=0.001, p_holm=0.01), new)


def test_a_new_results_file_shows_raw_and_holm_adjusted_p(results):
    made = _as_new_method(results, lambda row: 0.002 if row["other"] == "cav" else 0.5)
    text = results_section.section(made, "results/results.json")
    assert "sign-flip permutation test" in text and "Holm-adjusted within each table" in text
    assert "Wilcoxon" not in text
    families = made["statistics"]["families"]
    assert families["table"] == 25 and families["unseen"] == 3 * 2
    assert "Table I %d" % families["table"] in text
    rows = tables.comparison_rows(made)
    for row in rows:
        m = families[next(f for f, title, _ in tables.SHOWN_FAMILIES if title == row["study"])]
        if row["other"] == "cav":  # the smallest p of its family: times the family's size
            assert row["p_holm"] == pytest.approx(min(1.0, 0.002 * m))
    full = tables.comparisons_markdown(made)
    assert "| sign-flip p | Holm-adjusted p |" in full
    matrix = tables.comparison_matrix_markdown(made)
    for row in rows:
        assert ", p %s" % tables.p_value(row["p_holm"]) in matrix


def test_the_headline_is_rows_of_the_pages_tables(results):
    text = results_section.headline(results, "results/results.json")
    names = [tables.display(n) for n in tables.labels(results)]
    assert text.splitlines()[2] == "| | %s |" % " | ".join(names)
    section = results_section.section(results, "results/results.json")
    for title, shown in (("Overtaking rate", "Overtaking rate"), ("Major collision rate", "Major collision rate"),
                         ("Lateral MSE at step 12 (m²)", "Open-loop lateral MSE at step 12 (m²)")):
        assert _row(text, shown) == [cell for name, cell in zip(_row(section, "")[: len(_row(section, title))],
                                                               _row(section, title)) if name in names]
    assert "%d races" % len(results["races"]) in text and "results/results.json" in text


def test_the_command_writes_and_checks_the_page_and_the_readme(tmp_path, capsys):
    page = tmp_path / "results.md"
    page.write_text("# x\n\nbefore\n%s\nold numbers\n%s\nafter\n" % (results_section.BEGIN, results_section.END))
    readme = tmp_path / "README.md"
    readme.write_text("# r\n%s\nold headline\n%s\nend\n" % (results_section.HEADLINE_BEGIN, results_section.HEADLINE_END))
    arguments = ["results-section", "--results", str(EXAMPLE), "--page", str(page), "--readme", str(readme)]
    assert main(arguments + ["--check"]) == 1
    assert main(arguments) == 0
    text = page.read_text()
    assert "old numbers" not in text and text.startswith("# x\n\nbefore\n") and text.endswith("after\n")
    assert "old headline" not in readme.read_text() and readme.read_text().endswith("end\n")
    assert main(arguments + ["--check"]) == 0
    source = "test/apps/data/quick_results.json"  # named relative to the package root
    assert results_section.current_section(text) == results_section.section(json.loads(EXAMPLE.read_text()), source)
    assert results_section.current_section(readme.read_text(), results_section.HEADLINE_BEGIN,
                                           results_section.HEADLINE_END) == results_section.headline(
        json.loads(EXAMPLE.read_text()), source)
    readme.write_text(readme.read_text().replace("| Overtaking rate |", "| Overtaking rate | 1.00 |"))
    assert main(arguments + ["--check"]) == 1  # a hand-edited headline is stale
    plain_readme = tmp_path / "PLAIN.md"  # a README without the headline markers is left alone
    plain_readme.write_text("# plain\n")
    assert main(["results-section", "--results", str(EXAMPLE), "--page", str(page), "--readme", str(plain_readme)]) == 0
    assert plain_readme.read_text() == "# plain\n"
    no_markers = tmp_path / "plain.md"
    no_markers.write_text("# nothing\n")
    with pytest.raises(SystemExit):
        main(["results-section", "--results", str(EXAMPLE), "--page", str(no_markers), "--readme", str(plain_readme)])
    assert "markers" in capsys.readouterr().err
    with pytest.raises(InputError, match="not a results.json"):
        bad = tmp_path / "bad.json"
        bad.write_text("{}")
        results_section.load_results(bad)


def test_the_results_page_and_the_readme_headline_are_generated_from_the_committed_results():
    committed = package_root() / "results" / "results.json"
    if not committed.is_file():
        pytest.skip("no committed full run yet (results/results.json): the results page is written from it")
    page = (package_root() / results_section.PAGE).read_text()
    ideal = package_root() / "results" / "ideal" / "results.json"
    results = results_section.load_results(committed)
    expected = results_section.section(results, "results/results.json",
                                       results_section.load_results(ideal) if ideal.is_file() else None,
                                       "results/ideal/results.json" if ideal.is_file() else None)
    assert results_section.current_section(page) == expected
    readme = (package_root() / "README.md").read_text()
    assert results_section.BEGIN not in readme  # the section lives on the results page
    assert results_section.current_section(readme, results_section.HEADLINE_BEGIN, results_section.HEADLINE_END) == \
        results_section.headline(results, "results/results.json")
