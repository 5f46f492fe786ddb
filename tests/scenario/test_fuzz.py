"""Property tests: whatever a scenario document holds, validation either returns a Scenario
or raises ScenarioError (one line per problem, prefixed with the source). Never anything
else: no pydantic ValidationError, KeyError, TypeError, ZeroDivisionError, OSError ...

Inputs: random TOML documents whose keys mix the model's real key names with random
strings; random one-key mutations of the shipped template (replace a value, delete a key,
add a key); TOML-looking text and raw bytes straight to the file loader.
"""

import copy
import math
import tempfile
import tomllib
import typing
from importlib import resources
from pathlib import Path

import pytest
import tomli_w
from hypothesis import event, given, settings
from hypothesis import strategies as st
from hypothesis.errors import InvalidArgument
from pydantic import BaseModel

from ddmr.analysis.run import resolved_toml
from ddmr.control import REGISTRY
from ddmr.scenario import Scenario, ScenarioError, load_scenario, validate_data
from ddmr.scenario.model import FIGURES
from ddmr.sim.engine import SIGNAL_UNITS

TEMPLATE_TEXT = (resources.files("ddmr") / "scenarios" / "paper_nominal_pid.toml").read_text()
TEMPLATE = tomllib.loads(TEMPLATE_TEXT)

FUZZ = settings(max_examples=300, deadline=None, derandomize=True, database=None)


# ---------------------------------------------------------------- names from the model

def _models_in(annotation):
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        yield annotation
    for arg in typing.get_args(annotation):
        yield from _models_in(arg)


def _literals_in(annotation):
    if typing.get_origin(annotation) is typing.Literal:
        yield from typing.get_args(annotation)
    for arg in typing.get_args(annotation):
        yield from _literals_in(arg)


def _collect(model, keys, sections, literals, prefix=""):
    for name, field in model.model_fields.items():
        keys.add(name)
        literals.update(v for v in _literals_in(field.annotation) if isinstance(v, str))
        for sub in _models_in(field.annotation):
            sections.add(prefix + name)
            _collect(sub, keys, sections, literals, prefix + name + ".")


KEYS, SECTIONS, LITERALS = set(), set(), set()
_collect(Scenario, KEYS, SECTIONS, LITERALS)
KEYS, SECTIONS = sorted(KEYS), sorted(SECTIONS)
WORDS = sorted(LITERALS | set(SIGNAL_UNITS) | set(FIGURES) | set(REGISTRY) | {"damped_pi.py:DampedPI"})


def test_the_name_pools_are_the_real_ones():
    assert {"kp", "kd", "ki", "chassis_mass_kg", "counts_per_rev", "points_m", "file",
            "control_delay_samples", "max_acceleration", "velocity_loop"} <= set(KEYS)
    assert {"controller.pid.angular", "disturbances.limits.linear.x", "trajectory",
            "disturbances.payload", "disturbances.encoder"} <= set(SECTIONS)
    assert {"waypoints", "circle", "smc", "voltage", "torque", "continuous", "rk4", "all"} <= set(WORDS)


# ---------------------------------------------------------------- strategies

keys = st.one_of(st.sampled_from(KEYS), st.sampled_from(KEYS).map(lambda k: k + "x"),
                 st.text(max_size=12))
numbers = st.one_of(
    st.integers(), st.integers(-3, 3),
    st.floats(),                                        # includes nan, inf, -inf, subnormals
    st.sampled_from([0.0, -0.0, 1.0, 1e-3, 0.5, 1e308, -1e308, 5e-324, math.inf, -math.inf, math.nan]))
scalars = st.one_of(numbers, st.booleans(), st.text(max_size=20), st.sampled_from(WORDS))
values = st.recursive(
    scalars,
    lambda inner: st.one_of(st.lists(inner, max_size=4), st.dictionaries(keys, inner, max_size=4)),
    max_leaves=12)


def _nest(dotted: str, table: dict) -> dict:
    out = table
    for part in reversed(dotted.split(".")):
        out = {part: out}
    return out


def _merge(a: dict, b: dict) -> dict:
    for k, v in b.items():
        if isinstance(v, dict) and isinstance(a.get(k), dict):
            _merge(a[k], v)
        else:
            a[k] = v
    return a


@st.composite
def documents(draw):
    """A TOML document: some real sections filled with (mostly) real keys, plus random stuff."""
    doc = draw(st.dictionaries(keys, values, max_size=4))
    for section in draw(st.lists(st.sampled_from(SECTIONS), max_size=5)):
        table = draw(st.dictionaries(keys, values, max_size=5))
        if section == "trajectory" and draw(st.booleans()):
            table["kind"] = draw(st.sampled_from(["sine_then_line", "line", "circle", "figure_eight", "waypoints"]))
        if section == "disturbances.payload":
            table = [table]
        _merge(doc, _nest(section, table))
    return doc


def _paths(node, prefix=()):
    """Every key path in a parsed document (tables, leaves, array-of-table entries)."""
    if isinstance(node, dict):
        for k, v in node.items():
            yield prefix + (k,)
            yield from _paths(v, prefix + (k,))
    elif isinstance(node, list):
        for i, v in enumerate(node):
            if isinstance(v, dict):
                yield from _paths(v, prefix + (i,))


def _tables(node, prefix=()):
    if isinstance(node, dict):
        yield prefix
        for k, v in node.items():
            yield from _tables(v, prefix + (k,))
    elif isinstance(node, list):
        for i, v in enumerate(node):
            yield from _tables(v, prefix + (i,))


def _at(doc, path):
    for p in path:
        doc = doc[p]
    return doc


TEMPLATE_PATHS = list(_paths(TEMPLATE))
TEMPLATE_TABLES = list(_tables(TEMPLATE))


@st.composite
def mutations(draw):
    doc = copy.deepcopy(TEMPLATE)
    for _ in range(draw(st.integers(1, 3))):
        op = draw(st.sampled_from(["replace", "replace", "delete", "add"]))
        if op == "add":
            path = draw(st.sampled_from(TEMPLATE_TABLES))
            table = _at(doc, path) if _exists(doc, path) else None
            if isinstance(table, dict):
                table[draw(keys)] = draw(values)
            continue
        path = draw(st.sampled_from(TEMPLATE_PATHS))
        if not _exists(doc, path):
            continue
        parent = _at(doc, path[:-1])
        if op == "delete":
            del parent[path[-1]]
        elif isinstance(parent[path[-1]], (int, float)) and not isinstance(parent[path[-1]], bool):
            parent[path[-1]] = draw(st.one_of(numbers, numbers, values))   # mostly a number for a number
        else:
            parent[path[-1]] = draw(values)
    return doc


def _exists(doc, path):
    try:
        _at(doc, path)
        return True
    except (KeyError, IndexError, TypeError):
        return False


# ---------------------------------------------------------------- the property

EMPTY_DIR = Path(tempfile.mkdtemp(prefix="ddmr-fuzz-"))    # base_dir: no waypoint file exists


def _event(text):
    try:
        event(text)
    except InvalidArgument:            # called outside a @given test
        pass


def check_validates_or_scenario_error(data, source="fuzz", base_dir=EMPTY_DIR):
    try:
        scenario = validate_data(data, source=source, base_dir=base_dir)
    except ScenarioError as exc:
        assert exc.problems, "a ScenarioError must name its problems"
        for line in exc.problems:
            assert isinstance(line, str) and line.startswith(f"{source}: "), line
        _event("ScenarioError")
        return None
    assert isinstance(scenario, Scenario)
    _event("valid")
    # a valid scenario survives its own resolved form (what `ddmr run` writes)
    again = validate_data(tomllib.loads(resolved_toml(scenario)), source="resolved", base_dir=base_dir)
    assert again == scenario
    return scenario


@FUZZ
@given(documents())
def test_random_documents(doc):
    text = tomli_w.dumps(doc)
    check_validates_or_scenario_error(tomllib.loads(text))


@FUZZ
@given(mutations())
def test_mutations_of_the_shipped_scenario(doc):
    text = tomli_w.dumps(doc)
    check_validates_or_scenario_error(tomllib.loads(text))


EDGE_NUMBERS = st.sampled_from([0, 0.0, -0.0, 5e-324, 2.2250738585072014e-308, 1e-300, 1e-20, 1e20,
                                1e308, -1e308, -1, 2, math.nan, math.inf, -math.inf,
                                2**63 - 1, 2**63, -(2**63), 10**30])
NUMERIC_PATHS = [p for p in TEMPLATE_PATHS if isinstance(_at(TEMPLATE, p), (int, float))
                 and not isinstance(_at(TEMPLATE, p), bool)]


@st.composite
def edge_numbers(draw):
    """The template with a few numbers (gains, masses, periods ...) set to edge values."""
    doc = copy.deepcopy(TEMPLATE)
    if draw(st.booleans()):       # also through the sampled-mode checks
        doc["simulation"]["mode"] = "sampled"
    for path in draw(st.lists(st.sampled_from(NUMERIC_PATHS), min_size=1, max_size=4, unique=True)):
        _at(doc, path[:-1])[path[-1]] = draw(EDGE_NUMBERS)
    return doc


@FUZZ
@given(edge_numbers())
def test_edge_numbers_in_the_shipped_scenario(doc):
    check_validates_or_scenario_error(tomllib.loads(tomli_w.dumps(doc)))


def test_the_mutation_strategy_reaches_valid_and_invalid_scenarios():
    # not vacuous: the template itself is valid, and a one-value mutation can keep it valid
    assert check_validates_or_scenario_error(TEMPLATE) is not None
    doc = copy.deepcopy(TEMPLATE)
    doc["controller"]["pid"]["kp"] = 50.0
    assert check_validates_or_scenario_error(doc).controller.pid.kp == 50.0
    doc["controller"]["pid"]["kp"] = math.nan
    assert check_validates_or_scenario_error(doc) is None


# ---------------------------------------------------------------- straight to the loader

LINES = st.one_of(
    st.sampled_from([f"[{s}]" for s in SECTIONS] + ["[[disturbances.payload]]", "[trajectory]",
                                                     'kind = "waypoints"', 'file = "x.csv"']),
    st.builds(lambda k, v: f"{k} = {v}", st.sampled_from(KEYS),
              st.sampled_from(["1", "-1", "0", "1.5", "nan", "inf", "-inf", '"x"', "true", "[1, 2]",
                               "[[0, 0], [1, 1]]", "{a = 1}", '"all"', '"smc"', '"torque"', "1e400"])),
    st.text(max_size=30))

_FILES = Path(tempfile.mkdtemp(prefix="ddmr-fuzz-files-"))


def _load_only_scenario_error(path: Path):
    try:
        load_scenario(path)
    except ScenarioError as exc:
        assert exc.problems and all(p.startswith(f"{path}: ") for p in exc.problems), exc.problems


@FUZZ
@given(st.lists(LINES, max_size=12).map("\n".join))
def test_toml_looking_text_to_the_file_loader(text):
    path = _FILES / "text.toml"
    path.write_text(text, encoding="utf-8", errors="surrogatepass")
    _load_only_scenario_error(path)


@FUZZ
@given(st.one_of(st.binary(max_size=200), st.text(max_size=200).map(lambda t: t.encode("utf-8", "surrogatepass"))))
def test_random_bytes_to_the_file_loader(data):
    path = _FILES / "bytes.toml"
    path.write_bytes(data)
    _load_only_scenario_error(path)


@pytest.fixture(autouse=True, scope="module")
def _cleanup():
    yield
    import shutil
    shutil.rmtree(EMPTY_DIR, ignore_errors=True)
    shutil.rmtree(_FILES, ignore_errors=True)
