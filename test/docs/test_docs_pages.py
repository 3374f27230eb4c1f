"""The documentation site's generated pages (tools/docs_pages.py) are what the code gives, and they
cover what they claim to: every node in scripts/, every key of every config file, every command
and option of `kmdkl-racing`, every launch file and its arguments, every module of the package."""
import importlib.util
import re
import xml.etree.ElementTree as ElementTree
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
TOOL = ROOT / "tools" / "docs_pages.py"


@pytest.fixture(scope="module")
def docs_pages():
    pytest.importorskip("ruamel.yaml", reason="the config reference reads the YAML files' comments")
    spec = importlib.util.spec_from_file_location("docs_pages", TOOL)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="module")
def expected(docs_pages):
    return docs_pages.expected_files()


def test_no_generated_page_is_stale(docs_pages, expected):
    stale = docs_pages.stale_files(expected)
    assert stale == [], "stale documentation, run `python tools/docs_pages.py`: %s" % stale


def test_a_changed_page_or_a_page_no_longer_generated_is_found(docs_pages, expected, tmp_path, monkeypatch):
    already = set(docs_pages.stale_files(expected))  # (empty when the pages are current: the test above)
    page = next(path for path in expected if path.name == "mpcc_node.md")
    files = dict(expected)
    files[page] = files[page] + "\nsomething the code does not say\n"
    assert set(docs_pages.stale_files(files)) - already == {str(page.relative_to(ROOT))}
    del files[page]
    assert set(docs_pages.stale_files(files)) - already == {"%s (no longer generated)" % page.relative_to(ROOT)}


def _text(expected, relative):
    return expected[ROOT / "docs" / relative]


def test_every_node_has_a_page_with_its_settings_topics_and_diagnostics(docs_pages, expected):
    from kmdkl_racing.ros.params import NODE_SETTINGS

    scripts = docs_pages.node_scripts()
    assert {path.name for path in scripts} >= set(NODE_SETTINGS) | {"sim_node", "car_description"}
    for script in scripts:
        page = _text(expected, "reference/nodes/%s.md" % script.name)
        assert page.startswith("# %s\n" % script.name)
        settings = NODE_SETTINGS.get(script.name)
        for field in (settings.__dataclass_fields__ if settings else {}):
            assert "| `~%s` |" % field in page, (script.name, field)
    mpcc = _text(expected, "reference/nodes/mpcc_node.md")
    for topic in ("| `command` | `VehicleCommand` |", "| `plan` | `TrajectoryPrediction` |", "| `state` | `VehicleState` |"):
        assert topic in mpcc
    assert "`solves <outcome>`" in mpcc and "`release`" in mpcc and "`backend`" in mpcc
    assert "| `~rate` | float | `20.0` |" in mpcc  # config/nodes.yaml's value
    assert "| `obstacle_k` | float |" in mpcc  # cfg/MPCCNode.cfg
    estimator = _text(expected, "reference/nodes/estimator_node.md")
    assert "`tracked_pose`" in estimator and "`imu`" in estimator  # the sensors' topics (ros.sensors)


def test_every_key_of_every_config_file_is_in_the_configuration_reference(docs_pages, expected):
    files = docs_pages.config_files()
    assert len(files) >= 20
    for path in files:
        relative = path.relative_to(ROOT / "config").as_posix()
        page = _text(expected, "reference/config/%s.md" % relative[:-5].replace("/", "-"))
        for key in docs_pages.config_keys(path):
            assert "| `%s` |" % key in page, (relative, key)
    mpcc = _text(expected, "reference/config/mpcc_ego.md")
    assert "| `horizon` | int | `12` | N |" in mpcc  # the dataclass's type, the value, the YAML's comment
    assert re.search(r"\| `track_bounds\.hard_margin` \| float or null \| `0\.05` \| m the planned CG", mpcc)
    sim = _text(expected, "reference/config/sim.md")
    assert "| `profiles.realistic.exchange.latency` | [float, float] |" in sim  # SimulationProfile's LinkConfig


def test_every_command_and_option_is_in_the_command_line_reference(expected):
    from kmdkl_racing import cli

    page = _text(expected, "reference/cli.md")
    for name in cli.COMMANDS:
        parser = cli.build_parser([name])
        sub = next(a for a in parser._actions if hasattr(a, "choices") and isinstance(a.choices, dict)).choices[name]
        assert "\n## %s\n" % name in page
        for action in sub._actions:
            for option in action.option_strings:
                if option not in ("-h", "--help"):
                    assert option in page, (name, option)
    assert "| `--policy` | `POLICY` | `passive` |" in page  # demo's default, as argparse has it


def test_every_launch_file_and_argument_is_in_the_launch_reference(expected):
    page = _text(expected, "reference/launch.md")
    for path in sorted((ROOT / "launch").glob("*.launch")):
        assert "\n## %s\n" % path.name in page
        root = ElementTree.parse(str(path)).getroot()
        for arg in root.findall("arg"):
            assert "| `%s` |" % arg.get("name") in page, (path.name, arg.get("name"))


def test_every_module_is_in_the_api_reference_and_the_nav_lists_every_page(docs_pages, expected):
    modules = {module for part in docs_pages.api_modules().values() for module in part}
    sources = {p for p in (ROOT / "src" / "kmdkl_racing").rglob("*.py") if p.name != "__init__.py" or p.parent.name != "kmdkl_racing"}
    assert len(modules) == len([p for p in sources if p.name != "cli.py"])
    text = "".join(_text(expected, "reference/api/%s.md" % part) for part, _ in docs_pages.API_PARTS)
    for module in modules:
        assert "::: %s\n" % module in text
    nav = expected[ROOT / "mkdocs.yml"]
    for path in expected:
        if path.suffix == ".md" and "reference" in path.parts:
            assert path.relative_to(ROOT / "docs").as_posix() in nav, path


def test_the_generated_sections_of_hand_written_pages(docs_pages, expected):
    architecture = expected[ROOT / "docs" / "architecture.md"]
    assert "| 0 | `base` |" in architecture and "`session`" in architecture
    with pytest.raises(SystemExit, match="markers"):
        docs_pages.replace_marked("no markers here", "<!-- a:begin -->\n", "<!-- a:end -->", "x", "page.md")
