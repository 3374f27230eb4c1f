"""The package's layers: each imports only from the layers below it, and no package imports
another in a circle (imports inside functions included). The layout is the documentation's
architecture page (docs/architecture.md); a new top-level module or package has to be given a layer here. The ROS nodes
in scripts/ sit beside `ros` and `session`: they may import those and everything below, never
the applications (`apps`, `cli`)."""
import ast
from pathlib import Path
from typing import Dict, List, Set, Tuple

import pytest

PACKAGE = "kmdkl_racing"
REPOSITORY = Path(__file__).resolve().parents[2]
SOURCE = REPOSITORY / "src" / PACKAGE
SCRIPTS = REPOSITORY / "scripts"

# Lowest first. A unit is a top-level module (base) or a subpackage of kmdkl_racing.
LAYERS: List[Tuple[str, Set[str]]] = [
    ("base", {"errors", "paths", "timing", "config_files", "track", "vehicle", "vehicle_state",
              "measurements", "trajectory", "metrics", "registry", "laps", "versions", "realtime", "release"}),
    ("generated", {"msg", "cfg"}),   # catkin's generated messages and dynamic_reconfigure types
    ("sim", {"sim"}),
    ("data", {"data"}),
    ("rooms", {"estimation", "prediction", "control"}),
    ("ros", {"ros"}),
    ("session", {"session"}),
    ("apps", {"apps"}),
    ("cli", {"cli"}),
]
# Units of one layer that may import each other (the base modules); the rooms may not.
SHARED_LAYERS = {"base"}
NODES_MAY_NOT_IMPORT = {"apps", "cli"}  # the layers above the nodes


def unit_of(relative: Path) -> str:
    """kmdkl_racing/<unit>.py or kmdkl_racing/<unit>/...: the unit a source file belongs to."""
    return relative.parts[0][:-3] if len(relative.parts) == 1 else relative.parts[0]


def imported_units(path: Path, root: Path) -> Set[str]:
    """The kmdkl_racing units that one file imports, at any depth of its syntax tree (a file
    outside the package, a node script, has no relative imports)."""
    relative = path.relative_to(root)
    package = [PACKAGE] + list(relative.parts[:-1])
    units = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.ImportFrom):
            base = package[: len(package) - node.level + 1] if node.level else []
            module = ".".join(base + ([node.module] if node.module else []))
            names = [module] if node.module else [module + "." + alias.name for alias in node.names]
        elif isinstance(node, ast.Import):
            names = [alias.name for alias in node.names]
        else:
            continue
        for name in names:
            parts = name.split(".")
            if parts[0] == PACKAGE and len(parts) > 1:
                units.add(parts[1])
    return units


def import_graph(root: Path) -> Dict[str, Dict[str, Set[str]]]:
    """unit -> imported unit -> the files (relative to root) that import it."""
    graph: Dict[str, Dict[str, Set[str]]] = {}
    for path in sorted(root.rglob("*.py")):
        relative = path.relative_to(root)
        if relative.name == "__init__.py" and len(relative.parts) == 1:
            continue
        unit = unit_of(relative)
        edges = graph.setdefault(unit, {})
        for other in imported_units(path, root) - {unit}:
            edges.setdefault(other, set()).add(str(relative))
    return graph


def _cycles(graph: Dict[str, Dict[str, Set[str]]]) -> List[Tuple[str, str]]:
    def reachable(start):
        seen, todo = set(), [start]
        while todo:
            for nxt in graph.get(todo.pop(), {}):
                if nxt not in seen:
                    seen.add(nxt)
                    todo.append(nxt)
        return seen
    return sorted({tuple(sorted((a, b))) for a in graph for b in graph[a] if a in reachable(b)})


def layer_violations(root: Path, layers=LAYERS, shared=SHARED_LAYERS) -> List[str]:
    """Every import that goes up a layer, across rooms of one layer, or forms a cycle, and every
    unit with no layer; empty when the tree keeps its layers."""
    rank = {unit: (index, name) for index, (name, units) in enumerate(layers) for unit in units}
    graph = import_graph(root)
    problems = ["%s has no layer: add it to LAYERS" % unit for unit in sorted(graph) if unit not in rank]
    for unit, edges in sorted(graph.items()):
        for other, files in sorted(edges.items()):
            if unit not in rank or other not in rank:
                continue
            (mine, layer), (theirs, _) = rank[unit], rank[other]
            if theirs > mine or (theirs == mine and layer not in shared):
                problems.append("%s imports %s (%s): %s" % (unit, other, "up a layer" if theirs > mine
                                                           else "another room of its layer", ", ".join(sorted(files))))
    problems += ["%s and %s import each other" % pair for pair in _cycles(graph)]
    return problems


def test_the_package_keeps_its_layers():
    assert layer_violations(SOURCE) == []


def node_violations(scripts: Path) -> List[str]:
    """Every import of a layer above the nodes by a Python file in `scripts`."""
    problems = []
    for path in sorted(scripts.iterdir()):
        if not path.is_file() or not path.read_text(errors="replace").startswith("#!/usr/bin/env python3"):
            continue
        for unit in sorted(imported_units(path, scripts) & NODES_MAY_NOT_IMPORT):
            problems.append("node %s imports %s" % (path.name, unit))
    return problems


def test_no_node_imports_the_applications():
    assert node_violations(SCRIPTS) == []


def test_a_node_that_imports_the_applications_is_found(tmp_path):
    (tmp_path / "good_node").write_text("#!/usr/bin/env python3\nfrom kmdkl_racing.session.profiles import x\n")
    (tmp_path / "bad_node").write_text("#!/usr/bin/env python3\ndef main():\n    from kmdkl_racing.apps.race import Racer\n")
    (tmp_path / "notes.txt").write_text("from kmdkl_racing.apps import race\n")
    assert node_violations(tmp_path) == ["node bad_node imports apps"]


def test_every_unit_has_a_layer():
    units = {unit_of(path.relative_to(SOURCE)) for path in SOURCE.rglob("*.py")} - {"__init__"}
    assert units <= {unit for _, layer in LAYERS for unit in layer}


def _tree(tmp_path, files: Dict[str, str]) -> Path:
    root = tmp_path / PACKAGE
    for name, text in files.items():
        path = root / name
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text)
    return root


LEGAL = {
    "__init__.py": "",
    "track.py": "from .errors import InputError\n",
    "errors.py": "",
    "sim/__init__.py": "",
    "sim/world.py": "from ..track import Track\n",
    "control/__init__.py": "",
    "control/mpcc.py": "from ..sim.world import World\nfrom . import cost\n",
    "control/cost.py": "import numpy\n",
    "apps/__init__.py": "",
    "apps/race.py": "from ..control.mpcc import MPCC\nimport kmdkl_racing.prediction.base\n",
    "prediction/__init__.py": "",
    "prediction/base.py": "from kmdkl_racing.track import Track\n",
}


def test_a_synthetic_tree_that_keeps_its_layers_passes(tmp_path):
    assert layer_violations(_tree(tmp_path, LEGAL)) == []


@pytest.mark.parametrize("name, text, expected", [
    # a lazy upward import inside a function
    ("sim/world.py", "def race():\n    from ..apps.race import run\n", "sim imports apps (up a layer): sim/world.py"),
    # one room using another's internals
    ("control/cost.py", "from kmdkl_racing.prediction import base\n",
     "control imports prediction (another room of its layer): control/cost.py"),
    # a base module reaching up into a package
    ("track.py", "import kmdkl_racing.sim.world\n", "track imports sim (up a layer): track.py"),
])
def test_an_upward_import_is_found(tmp_path, name, text, expected):
    problems = layer_violations(_tree(tmp_path, dict(LEGAL, **{name: text})))
    assert expected in problems
    assert any("import each other" in problem for problem in problems) == (name != "control/cost.py")


def test_a_cycle_between_base_modules_is_found(tmp_path):
    problems = layer_violations(_tree(tmp_path, dict(LEGAL, **{"errors.py": "from .track import Track\n"})))
    assert problems == ["errors and track import each other"]


def test_a_module_without_a_layer_is_found(tmp_path):
    problems = layer_violations(_tree(tmp_path, dict(LEGAL, **{"gadgets/__init__.py": "",
                                                              "gadgets/x.py": "from ..track import Track\n"})))
    assert problems == ["gadgets has no layer: add it to LAYERS"]
