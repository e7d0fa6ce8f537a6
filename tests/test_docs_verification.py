"""docs/verification.md lists every test of tests/test_*.py, one line each, under its file, with
the laws it runs at and `[slow]` exactly where pytest's slow mark is (issue 22 point 5).

Pure text and `ast`: nothing is imported from the tests or the package, nothing is solved.
"""

import ast
import functools
import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DOC = ROOT / "docs" / "verification.md"
TEST_FILES = sorted((ROOT / "tests").glob("test_*.py"))
#: The tags of the doc's legend: the laws a check runs at.
LAWS = re.compile(r"\[(default|SOFT|LINEAR|no laws|laws:)")
#: A test's entry: a bullet that starts with the test's name.
ENTRY = re.compile(r"^- `(test_\w+)`")
#: A file's heading: a line that starts with the file's name.
HEADING = re.compile(r"^`(test_\w+\.py)`")


def _slow_marks(tree: ast.Module) -> dict[str, str]:
    """Every test function of a module: "all" (marked slow), "some" (a parametrisation is) or
    "none"."""
    module_slow = any(
        isinstance(node, ast.Assign) and any(getattr(t, "id", None) == "pytestmark"
                                             for t in node.targets)
        and "pytest.mark.slow" in ast.unparse(node.value) for node in tree.body)
    out = {}
    for node in tree.body:
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)) and node.name.startswith(
                "test_"):
            decorators = [ast.unparse(d) for d in node.decorator_list]
            if module_slow or "pytest.mark.slow" in decorators:
                out[node.name] = "all"
            elif any("marks=pytest.mark.slow" in d for d in decorators):
                out[node.name] = "some"
            else:
                out[node.name] = "none"
    return out


@functools.lru_cache(maxsize=None)
def _tests() -> dict[tuple[str, str], str]:
    return {(path.name, name): slow for path in TEST_FILES
            for name, slow in _slow_marks(ast.parse(path.read_text())).items()}


@functools.lru_cache(maxsize=None)
def _entries() -> dict[tuple[str, str], list[str]]:
    """(file heading above it, test name) → the entry lines of the doc."""
    out, heading = {}, None
    for line in DOC.read_text().splitlines():
        if m := HEADING.match(line):
            heading = m.group(1)
        elif line.startswith("#"):
            heading = None
        if m := ENTRY.match(line):
            out.setdefault((heading, m.group(1)), []).append(line)
    return out


def test_the_slow_mark_reader_reads_both_kinds_of_mark():
    tree = ast.parse(
        "import pytest\n"
        "@pytest.mark.slow\ndef test_a(): pass\n"
        "@pytest.mark.parametrize('x', [1, pytest.param(2, marks=pytest.mark.slow)])\n"
        "def test_b(x): pass\n"
        "def test_c(): pass\ndef helper(): pass\n")
    assert _slow_marks(tree) == {"test_a": "all", "test_b": "some", "test_c": "none"}
    module = ast.parse("import pytest\npytestmark = pytest.mark.slow\ndef test_d(): pass\n")
    assert _slow_marks(module) == {"test_d": "all"}


def test_every_test_has_one_entry_under_its_file():
    tests, entries = _tests(), _entries()
    assert len(tests) > 200  # the reader found the suite
    problems = {
        "not in docs/verification.md (or not under their file)":
            sorted(f"{f}::{n}" for f, n in tests if (f, n) not in entries),
        "more than one entry": sorted(f"{f}::{n}" for (f, n), lines in entries.items()
                                      if len(lines) > 1),
        "entries for tests that do not exist (or under another file)":
            sorted(f"{f}::{n}" for f, n in entries if (f, n) not in tests)}
    assert not any(problems.values()), {k: v for k, v in problems.items() if v}


def test_every_entry_names_its_laws_and_its_slow_mark():
    tests, entries = _tests(), _entries()
    for key, lines in entries.items():
        line = lines[0]
        tags = re.sub(r"`[^`]*`", "``", line)  # the tags, not code spans that quote them
        assert LAWS.search(tags), f"no laws tag ([default], [SOFT], ...): {line}"
        slow = tests.get(key, "none")
        if slow == "all":
            assert "[slow]" in tags, f"marked slow, not [slow] in the doc: {line}"
        elif slow == "some":
            assert "[slow:" in tags, f"a parametrisation is slow, no [slow: …]: {line}"
        else:
            assert "[slow" not in tags, f"[slow] in the doc, not marked slow: {line}"


def test_every_test_file_has_a_heading():
    headings = {m.group(1) for line in DOC.read_text().splitlines()
                if (m := HEADING.match(line))}
    assert headings == {p.name for p in TEST_FILES}, (
        sorted({p.name for p in TEST_FILES} - headings), sorted(headings - {
            p.name for p in TEST_FILES}))
