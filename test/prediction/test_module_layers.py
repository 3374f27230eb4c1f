"""The modules of prediction/ import each other without a circle (imports inside functions
included), and the kind specs stay a leaf: `kinds.py` imports no family, no network and no torch
(docs/design/prediction.md#learned-kinds)."""
import ast
from pathlib import Path
from typing import Dict, List, Set

PACKAGE = "kmdkl_racing.prediction"
ROOM = Path(__file__).resolve().parents[2] / "src" / "kmdkl_racing" / "prediction"


def imports(path: Path) -> Set[str]:
    """The dotted names a module of prediction/ imports (relative ones resolved), at any depth."""
    found = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.ImportFrom):
            if node.level:
                base = PACKAGE.split(".")[: len(PACKAGE.split(".")) - node.level + 1]
                module = ".".join(base + ([node.module] if node.module else []))
            else:
                module = node.module or ""
            found.add(module)
            found.update(module + "." + alias.name for alias in node.names)
        elif isinstance(node, ast.Import):
            found.update(alias.name for alias in node.names)
    return found


def room_graph() -> Dict[str, Set[str]]:
    """module -> the modules of the room it imports (the package's face, __init__.py, left out)."""
    modules = {path.stem: path for path in ROOM.glob("*.py") if path.name != "__init__.py"}
    return {name: {other for other in modules if other != name and "%s.%s" % (PACKAGE, other) in imports(path)}
            for name, path in modules.items()}


def circles(graph: Dict[str, Set[str]]) -> List[List[str]]:
    """The strongly connected groups of more than one module."""
    index: Dict[str, int] = {}
    low: Dict[str, int] = {}
    stack: List[str] = []
    found = []

    def visit(module: str) -> None:
        index[module] = low[module] = len(index)
        stack.append(module)
        for other in sorted(graph[module]):
            if other not in index:
                visit(other)
                low[module] = min(low[module], low[other])
            elif other in stack:
                low[module] = min(low[module], index[other])
        if low[module] == index[module]:
            group = []
            while True:
                other = stack.pop()
                group.append(other)
                if other == module:
                    break
            if len(group) > 1:
                found.append(sorted(group))

    for module in sorted(graph):
        if module not in index:
            visit(module)
    return found


def test_the_modules_of_prediction_import_each_other_without_a_circle():
    assert circles(room_graph()) == []


def test_a_circle_is_found():
    assert circles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]


def test_the_kind_specs_are_a_leaf():
    assert room_graph()["kinds"] <= {"settings"}
    assert not any(name == "torch" or name.startswith("torch.") for name in imports(ROOM / "kinds.py"))
