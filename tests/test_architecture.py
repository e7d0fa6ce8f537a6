"""The package's layering: no import cycles, not even through imports inside functions; data
flows one way, in the order docs/architecture.md lists the modules; every module
imports in a fresh interpreter."""

import ast
import re
import subprocess
import sys
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "src" / "bladejax"
ARCHITECTURE = Path(__file__).resolve().parents[1] / "docs" / "architecture.md"
# Every module by its dotted name inside the package ("_version", "_model._disk", "cli"); the
# layer packages' own __init__ files hold a docstring only (test below).
MODULES = sorted(".".join(p.relative_to(PACKAGE).with_suffix("").parts)
                 for p in PACKAGE.rglob("*.py") if p.name != "__init__.py")
LAYERS = sorted(p.parent.name for p in PACKAGE.glob("*/__init__.py"))


def _path(name: str) -> Path:
    return PACKAGE.joinpath(*name.split(".")).with_suffix(".py")


def _imports(name: str) -> set[str]:
    """The package modules that module `name` imports anywhere in its body (module level,
    functions, methods), by relative imports (`from . import x`, `from .._model._disk import
    y`) or absolute ones (`import bladejax.x`, `from bladejax._engine import _batch`);
    "__init__" for the package itself."""
    here = name.split(".")[:-1]
    out = set()

    def add(parts: list[str], names: list[str]):
        dotted = ".".join(parts)
        if dotted in MODULES:
            out.add(dotted)
            return
        inside = [f"{dotted}.{n}" if dotted else n for n in names]
        found = [m for m in inside if m in MODULES]
        out.update(found)
        if not found and not dotted:
            out.add("__init__")

    for node in ast.walk(ast.parse(_path(name).read_text())):
        if isinstance(node, ast.ImportFrom):
            module = (node.module or "").split(".") if node.module else []
            names = [a.name for a in node.names]
            if node.level >= 1:
                base = here[:len(here) - (node.level - 1)] if node.level > 1 else here
                add(base + module, names)
            elif module and module[0] == "bladejax":
                add(module[1:], names)
        elif isinstance(node, ast.Import):
            for alias in node.names:
                parts = alias.name.split(".")
                if parts[0] == "bladejax":
                    add(parts[1:], [])
    out.discard(name)
    return out


GRAPH = {name: _imports(name) for name in MODULES}


def _cycle(graph: dict) -> list[str] | None:
    """One import cycle of `graph` (a list of modules, the first repeated at the end), or None."""
    state = {}

    def visit(node, path):
        state[node] = "open"
        for nxt in sorted(graph.get(node, ())):
            if state.get(nxt) == "open":
                return path[path.index(nxt):] + [nxt]
            if nxt not in state:
                found = visit(nxt, path + [nxt])
                if found:
                    return found
        state[node] = "done"
        return None

    for start in sorted(graph):
        if start not in state:
            found = visit(start, [start])
            if found:
                return found
    return None


def test_the_cycle_finder_finds_cycles():
    assert _cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]
    assert _cycle({"a": {"b", "c"}, "b": {"c"}, "c": set()}) is None


def test_no_module_imports_the_package_itself():
    assert not [name for name, deps in GRAPH.items() if "__init__" in deps]


def test_no_import_cycles():
    cycle = _cycle(GRAPH)
    assert cycle is None, "import cycle: " + " -> ".join(cycle)


def _architecture_order() -> list[str]:
    """The modules in the order docs/architecture.md lists them."""
    return [m.replace("/", ".") for m in
            re.findall(r"^- `([\w/]+)\.py`", ARCHITECTURE.read_text(), flags=re.M)]


def test_the_architecture_section_lists_every_module_once():
    order = _architecture_order()
    assert sorted(order) == MODULES, (sorted(set(MODULES) - set(order)),
                                      sorted(set(order) - set(MODULES)))


def test_each_layer_is_one_package_listed_in_one_stretch():
    """The layers are packages (`_model/`, `_solvers/`, ...) whose modules the architecture
    page lists together, so the listed order of modules is also an order of the layers: a
    layer imports only from the layers above it and the top-level basics."""
    order = _architecture_order()
    runs = [m.split(".")[0] for m in order if "." in m]
    stretches = [p for i, p in enumerate(runs) if i == 0 or runs[i - 1] != p]
    assert sorted(stretches) == LAYERS, stretches
    for layer in LAYERS:
        init = ast.parse((PACKAGE / layer / "__init__.py").read_text())
        assert len(init.body) == 1 and isinstance(init.body[0], ast.Expr), layer  # a docstring


def test_data_flows_one_way_in_the_listed_order():
    """Every module imports only modules listed before it (so none imports one above it)."""
    order = _architecture_order()
    rank = {name: i for i, name in enumerate(order)}
    upward = sorted(f"{name} imports {dep}" for name, deps in GRAPH.items() for dep in deps
                    if dep in rank and rank[dep] > rank[name])
    assert not upward, upward


@pytest.mark.parametrize("name", ["cli"])
def test_the_command_line_imports_in_a_fresh_interpreter(name):
    """The top module (which imports all the others) in a fresh interpreter."""
    proc = subprocess.run([sys.executable, "-c", f"import bladejax.{name}"],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr


@pytest.mark.slow
@pytest.mark.parametrize("name", MODULES)
def test_every_module_imports_in_a_fresh_interpreter(name):
    proc = subprocess.run([sys.executable, "-c", f"import bladejax.{name}"],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr


def _private_imports(name: str) -> list[str]:
    """The private modules of jax, equinox or diffrax (a dotted part starting with "_") that
    module `name` imports anywhere in its body."""
    found = []
    for node in ast.walk(ast.parse(_path(name).read_text())):
        if isinstance(node, ast.ImportFrom) and node.level == 0:
            paths = [f"{node.module}.{a.name}" for a in node.names]
        elif isinstance(node, ast.Import):
            paths = [a.name for a in node.names]
        else:
            continue
        found += [p for p in paths if p.split(".")[0] in ("jax", "jaxlib", "equinox", "diffrax")
                  and any(part.startswith("_") for part in p.split(".")[1:])]
    return found


def test_no_private_jax_or_equinox_internals():
    """Public configuration only (issue 23): the one exception is equinox's runtime-check mode
    while a chunk program is traced for export, which has no public switch
    (`_exported._runtime_checks_as_nan` says why)."""
    found = {name: p for name in MODULES if (p := _private_imports(name))}
    assert found == {"_engine._exported": ["equinox._errors"]}, found


def _magic_status_codes(name: str, source: str | None = None) -> list[str]:
    """Places in module `name` (or in `source`) where a status is compared with, or chosen among, integer
    literals instead of `Status` members: `status == 0`, `status = jnp.where(c, 0, 2)`."""
    def literal(node):
        return (isinstance(node, ast.Constant) and type(node.value) is int) or (
            isinstance(node, ast.UnaryOp) and literal(node.operand))

    def about_status(node):
        return any("status" in (getattr(n, "id", "") or getattr(n, "attr", "")).lower()
                   for n in ast.walk(node) if isinstance(n, (ast.Name, ast.Attribute)))

    found = []
    source = _path(name).read_text() if source is None else source
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Compare):
            sides = [node.left, *node.comparators]
            if any(literal(s) for s in sides) and any(about_status(s) for s in sides):
                found.append(f"{name}.py:{node.lineno}")
        elif isinstance(node, ast.Assign) and any(about_status(t) for t in node.targets):
            for call in ast.walk(node.value):
                if (isinstance(call, ast.Call) and getattr(call.func, "attr", "") == "where"
                        and any(literal(a) for a in call.args[1:])):
                    found.append(f"{name}.py:{call.lineno}")
    return found


def test_status_codes_are_named_never_magic_integers():
    """Every module writes and reads per-case statuses through `Status` (_status.py)."""
    assert _magic_status_codes("x", "ok = (out.status == 0)\n") == ["x.py:1"]
    assert _magic_status_codes("x", "status = jnp.where(a, 0, jnp.where(b, 1, 3))\n") == [
        "x.py:1", "x.py:1"]
    assert _magic_status_codes("x", "status = jnp.where(a, Status.OK, s)\nn = x == 0\n") == []
    found = [place for name in MODULES for place in _magic_status_codes(name)]
    assert not found, found


def test_the_status_codes_keep_their_values():
    """Results files store statuses as integers: a renumbered code would misread every file
    written before it, so the values are pinned here, and the message table follows them."""
    import bladejax

    assert {s.name: int(s) for s in bladejax.Status} == {
        "OK": 0, "MAX_STEPS": 1, "NON_FINITE": 2, "SOLVER_FAILED": 3, "UNWRITTEN_SAMPLE": 4,
        "NOT_CONVERGED": 5, "TRUNCATED": 6, "NOT_CERTIFIED": 7, "GROWING": 8}
    assert bladejax.STATUS_MESSAGES == {int(s): s.message for s in bladejax.Status}
    assert bladejax.Status(2).message.startswith("non-finite")
    # Only _status.py holds the table: no module imports _solve (or any other) to get it.
    assert [name for name in MODULES if "STATUS_MESSAGES = " in
            _path(name).read_text()] == ["_status"]


def _solver_type_lookups(source: str) -> list[int]:
    """Lines where `type(<...solver...>)` is used other than for its `__name__` (a message or
    a file attribute): a lookup of a solver's kind by its class."""
    tree = ast.parse(source)
    parents = {child: node for node in ast.walk(tree) for child in ast.iter_child_nodes(node)}
    return [node.lineno for node in ast.walk(tree)
            if isinstance(node, ast.Call) and getattr(node.func, "id", "") == "type"
            and node.args and "solver" in ast.unparse(node.args[0]).lower()
            and not (isinstance(parents.get(node), ast.Attribute)
                     and parents[node].attr == "__name__")]


def test_solvers_implement_one_interface_themselves():
    """No adapter table and no `type()` lookup (issue 23, item 3): IMEX, HarmonicBalance and
    the carrier of diffrax solvers implement `AbstractSteadyStateSolver`; only the time
    integrations have an end state (no method that only raises)."""
    import diffrax

    import bladejax
    from bladejax._solvers._diffrax_solver import DiffraxSolver

    assert _solver_type_lookups("k = _METHODS.get(type(solver), D)\nn = type(solver).__name__\n") \
        == [1]
    found = {name: lines for name in MODULES
             if (lines := _solver_type_lookups(_path(name).read_text()))}
    assert not found, found
    carried = bladejax.SolveOptions(solver=diffrax.Tsit5()).solver
    assert carried == DiffraxSolver(diffrax.Tsit5())
    for solver in (bladejax.IMEX(), carried):
        assert isinstance(solver, bladejax.AbstractTimeIntegrator)
    hb = bladejax.HarmonicBalance()
    assert isinstance(hb, bladejax.AbstractSteadyStateSolver)
    assert not isinstance(hb, bladejax.AbstractTimeIntegrator) and not hasattr(hb, "end_state")
