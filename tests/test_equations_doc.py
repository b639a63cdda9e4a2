"""docs/equations.md stays true to the code: every cited function exists,
every cited test exists, and every numbered equation of the paper has a row."""

import ast
import functools
import importlib
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DOC = (ROOT / "docs" / "equations.md").read_text()

#: `bikebot_drake/x/y.py: name, Class.method, ...`
CODE_REF = re.compile(r"`(bikebot_drake/[\w/]+\.py): ([^`]+)`")
#: `tests/test_x.py::test_name`
TEST_REF = re.compile(r"`(tests/test_\w+\.py)::(\w+)`")
#: a row of the numbered-equation table: | (N) | ...
EQ_ROW = re.compile(r"^\| \((\d+)\) \|(.*)$", re.M)


def _code_refs(text):
    refs = []
    for m in CODE_REF.finditer(text):
        names = [n.strip() for n in m.group(2).split(",")]
        refs.extend((m.group(1), n) for n in names)
    return refs


@functools.cache
def _test_names(path: str) -> frozenset:
    tree = ast.parse((ROOT / path).read_text())
    names = set()
    for node in ast.walk(tree):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)) and node.name.startswith("test"):
            names.add(node.name)
    return frozenset(names)


def test_the_page_cites_code_and_tests_at_all():
    # The patterns below must match something, or the other tests pass vacuously.
    assert len(_code_refs(DOC)) > 80
    assert len(TEST_REF.findall(DOC)) > 80


@pytest.mark.parametrize("path,name", sorted(set(_code_refs(DOC))))
def test_cited_function_exists(path, name):
    assert re.fullmatch(r"[A-Za-z_]\w*(\.[A-Za-z_]\w*)?", name), f"{path}: {name!r} is not a name"
    assert (ROOT / path).is_file(), f"{path} does not exist"
    module = importlib.import_module(path[:-3].replace("/", "."))
    obj = module
    for part in name.split("."):
        assert hasattr(obj, part), f"{path}: {name} does not exist"
        obj = getattr(obj, part)


def test_every_cited_test_exists():
    missing = []
    for path, name in set(TEST_REF.findall(DOC)):
        if not (ROOT / path).is_file() or name not in _test_names(path):
            missing.append(f"{path}::{name}")
    assert not missing, f"docs/equations.md cites tests that do not exist: {sorted(missing)}"


def test_every_numbered_equation_has_one_row_with_code_and_a_check_or_says_it_is_not_implemented():
    rows = {}
    for m in EQ_ROW.finditer(DOC):
        n = int(m.group(1))
        assert n not in rows, f"Eq. ({n}) has two rows"
        rows[n] = m.group(2)
    assert sorted(rows) == list(range(1, 32))
    for n, row in rows.items():
        if "not implemented" in row:
            continue
        assert CODE_REF.search(row), f"Eq. ({n}): no `module.py: function` reference"
        assert TEST_REF.search(row), f"Eq. ({n}): no test reference"


def test_linked_docs_exist():
    links = re.findall(r"\]\(([\w.-]+\.md)\)", DOC)
    assert links
    for link in links:
        assert (ROOT / "docs" / link).is_file(), link


def test_the_checker_catches_bad_references():
    # The patterns are the ones the tests above use: a renamed function or test
    # would be found, not skipped.
    bad = "`bikebot_drake/plant/equations.py: roll_accel, no_such_function` `tests/test_plant.py::test_nope`"
    refs = _code_refs(bad)
    assert refs == [
        ("bikebot_drake/plant/equations.py", "roll_accel"),
        ("bikebot_drake/plant/equations.py", "no_such_function"),
    ]
    module = importlib.import_module("bikebot_drake.plant.equations")
    assert hasattr(module, "roll_accel") and not hasattr(module, "no_such_function")
    path, name = TEST_REF.findall(bad)[0]
    assert name not in _test_names(path)
