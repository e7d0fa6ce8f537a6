"""The code shown to users: every Python block of the README and of the site's pages names only
what bladejax has, with keywords its functions take (default run; nothing solved; the site's
blocks are fragments, `disk` and `...` standing for the reader's own); the README's example
runs as written (slow: the standard case, a 16-case sweep and a 150-case Monte Carlo study)."""

import ast
import inspect
import re
import subprocess
import sys
from pathlib import Path

import pytest

import bladejax

README = Path(__file__).resolve().parents[1] / "README.md"


DOCS = sorted((README.parent / "docs").rglob("*.md"))


def _python_blocks(path=README):
    return re.findall(r"```python\n(.*?)```", path.read_text(), flags=re.S)


def test_readme_has_one_python_example_of_at_most_a_dozen_lines():
    (block,) = _python_blocks()
    assert len(block.strip().splitlines()) <= 12


def _checked_calls(block: str) -> int:
    """Check every `bj.name(...)` call of `block` (and every `bj.name`); return their count."""
    checked = 0
    for node in ast.walk(ast.parse(block)):
        if (isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name)
                and node.value.id == "bj"):
            assert hasattr(bladejax, node.attr), f"bladejax has no {node.attr!r}"
        if not (isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute)
                and isinstance(node.func.value, ast.Name) and node.func.value.id == "bj"):
            continue
        function = getattr(bladejax, node.func.attr)  # AttributeError: a name bladejax lacks
        parameters = inspect.signature(function).parameters
        allowed = set(parameters)
        if any(p.kind is p.VAR_KEYWORD for p in parameters.values()):
            # the entry points' **solve: the SolveOptions fields as keyword shortcuts
            allowed |= set(inspect.signature(bladejax.SolveOptions).parameters)
        for keyword in node.keywords:
            assert keyword.arg in allowed, (node.func.attr, keyword.arg)
        checked += 1
    return checked


def test_readme_example_calls_what_bladejax_has_with_its_keywords():
    (block,) = _python_blocks()
    assert _checked_calls(block) >= 5  # Disk, Crack, simulate, sweep, montecarlo, sensors


def test_every_python_block_of_the_site_calls_what_bladejax_has():
    blocks = {path.name: _python_blocks(path) for path in DOCS}
    assert sum(map(len, blocks.values())) >= 8
    for name, found in blocks.items():
        for block in found:
            _checked_calls(block)  # parses (a block that is not Python fails here too)


@pytest.mark.slow  # the example at its real sizes: minutes on 2 cores
def test_readme_example_runs(tmp_path):
    (block,) = _python_blocks()
    proc = subprocess.run([sys.executable, "-c", block], cwd=tmp_path, capture_output=True,
                          text=True, timeout=3600)
    assert proc.returncode == 0, proc.stderr
    assert (tmp_path / "sweep.nc").exists()
