"""The fuzz suite's settings and shared strategies (docs/fuzzing.md).

Profiles (HYPOTHESIS_PROFILE picks one; without it `ci` where CI=true, else `dev`):
- `dev`: random examples, the failing ones kept in .hypothesis/ and replayed first next time;
- `ci`: the same number of examples, derandomized (the same examples on every run) and no
  example database, so that CI is deterministic;
- `thorough`: THOROUGH_FACTOR times the examples of every property, random (a long local run);
- `explicit`: only the failing examples kept with @example (the crashes fuzzing found), in seconds.

Every property states its number of examples with `examples(n)`; the profile scales it.
"""
import copy
import math
import os

from hypothesis import HealthCheck, Phase, settings
from hypothesis import strategies as st

THOROUGH_FACTOR = 20
#: ms one example of a cheap property may take (a loaded 2-core machine); slow ones set deadline=None
DEADLINE_MS = 1000

settings.register_profile("dev", deadline=DEADLINE_MS)
settings.register_profile("ci", deadline=DEADLINE_MS, derandomize=True, database=None, print_blob=True)
settings.register_profile("thorough", deadline=DEADLINE_MS)
settings.register_profile("explicit", deadline=None, phases=[Phase.explicit])
PROFILE = os.environ.get("HYPOTHESIS_PROFILE") or ("ci" if os.environ.get("CI", "").lower() in ("1", "true", "yes")
                                                  else "dev")
settings.load_profile(PROFILE)
FACTOR = THOROUGH_FACTOR if PROFILE == "thorough" else 1


def examples(n: int, slow: bool = False, **kwargs) -> settings:
    """The settings of a property with `n` examples (times the profile's factor); `slow`: no deadline
    and no too-slow health check (properties that solve, estimate or read files)."""
    if slow:
        kwargs.setdefault("deadline", None)
        kwargs.setdefault("suppress_health_check", [HealthCheck.too_slow])
    return settings(max_examples=n * FACTOR, **kwargs)


# ---------------------------------------------------------------------- values
#: floats a hostile or broken publisher may send: anything, NaN, infinities and huge values included
any_float = st.floats(allow_nan=True, allow_infinity=True, width=64)
#: values near the physical range, plus the extremes, so that both the checks and the maths are reached
hostile_float = st.one_of(st.floats(-50.0, 50.0), any_float,
                          st.sampled_from([0.0, -0.0, 1e-300, 1e300, -1e300, 1.7976931348623157e308, math.pi]))

# Cheap values for long streams (one integer or one choice per value: a float draw costs ~0.3 ms here,
# and a stream of 40 events draws hundreds): values on a grid of the physical range, and the extremes.
EXTREMES = (0.0, -0.0, 5e-324, 1e-300, 1e6, -1e6, 1e7, 1e150, -1e300, 1e300, 1.7976931348623157e308,
            -1.7976931348623157e308, math.nan, math.inf, -math.inf)


class Times:
    """x -> x * factor (a named callable: hypothesis reads a lambda's source for every new strategy)."""

    def __init__(self, factor: float):
        self.factor = factor

    def __call__(self, value):
        return value * self.factor

    def __repr__(self):
        return "times(%r)" % self.factor


def physical(limit: float = 10.0, resolution: float = 0.01):
    """Values in [-limit, limit] on a grid of `resolution` (one integer draw; shrinks towards 0).
    Build strategies once, at module level: a strategy made inside a composite costs ~1 ms per draw."""
    steps = int(round(limit / resolution))
    return st.integers(-steps, steps).map(Times(resolution))


#: mostly physical, a quarter extremes (NaN, infinities, huge and tiny numbers)
cheap_hostile = st.one_of(physical(), physical(), physical(), st.sampled_from(EXTREMES))


def yaml_scalars():
    """What a YAML scalar becomes under yaml.safe_load."""
    return st.one_of(st.none(), st.booleans(), st.integers(-10 ** 20, 10 ** 20), any_float,
                     st.text(max_size=12))


def yaml_values(max_leaves: int = 12):
    """A YAML document's values: scalars, lists and mappings (keys of any scalar type), nested."""
    return st.recursive(yaml_scalars(),
                        lambda children: st.one_of(st.lists(children, max_size=4),
                                                   st.dictionaries(yaml_scalars(), children, max_size=4)),
                        max_leaves=max_leaves)


# ---------------------------------------------------------------------- mutations of a document
def node_paths(document, path=()):
    """Every place in a document: () is the root, then keys and indices down to the leaves."""
    yield path
    if isinstance(document, dict):
        for key, value in document.items():
            yield from node_paths(value, path + (key,))
    elif isinstance(document, list):
        for index, value in enumerate(document):
            yield from node_paths(value, path + (index,))


def at(document, path):
    for key in path:
        document = document[key]
    return document


def replaced(document, path, value):
    if not path:
        return value
    at(document, path[:-1])[path[-1]] = value
    return document


def retyped(value):
    """The same content in another YAML type: what a typo in a file gives."""
    if isinstance(value, bool):
        return str(value).lower()
    if isinstance(value, (int, float)):
        return [value] if isinstance(value, float) else float(value) + 0.5
    if isinstance(value, str):
        return {value: value}
    if isinstance(value, list):
        return value[0] if value else {}
    if isinstance(value, dict):
        return list(value.values())
    return 0


@st.composite
def mutated(draw, base):
    """A copy of `base` with one to three mutations: a value replaced by a random one or by the same
    value in another type, a key deleted, an unknown key added, a list cut short or made longer."""
    document = copy.deepcopy(base)
    for _ in range(draw(st.integers(1, 3))):
        path = draw(st.sampled_from(list(node_paths(document))))
        node = at(document, path)
        operations = ["replace", "retype"]
        if path:
            operations.append("delete")
        if isinstance(node, dict):
            operations.append("add key")
        if isinstance(node, list):
            operations += ["shorten", "lengthen"]
        operation = draw(st.sampled_from(operations))
        if operation == "replace":
            document = replaced(document, path, draw(yaml_values()))
        elif operation == "retype":
            document = replaced(document, path, retyped(node))
        elif operation == "delete":
            del at(document, path[:-1])[path[-1]]
        elif operation == "add key":
            node[draw(yaml_scalars())] = draw(yaml_values(4))
        elif operation == "shorten":
            del node[draw(st.integers(0, len(node))):]
        else:
            node.extend(draw(st.lists(yaml_values(4), min_size=1, max_size=3)))
    return document
