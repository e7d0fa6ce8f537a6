"""The documentation site (mkdocs.yml, docs/): it builds with `mkdocs build --strict` without
running the tutorials, and its API reference holds every public name of bladejax.

The build takes a few seconds (no notebook is executed; `BLADEJAX_DOCS_EXECUTE=true mkdocs
build` runs the tutorials, a separate command: docs/index.md). Without mkdocs installed
(`pip install -e ".[dev]"` brings it) the build tests are skipped with that reason.
"""

import ast
import importlib.util
import inspect
import os
import re
import subprocess
import sys
import time
from pathlib import Path

import pytest

import bladejax

ROOT = Path(__file__).resolve().parent.parent
API = ROOT / "docs" / "api"
HAVE_MKDOCS = all(importlib.util.find_spec(m) is not None
                  for m in ("mkdocs", "material", "mkdocstrings_handlers.python", "mkdocs_jupyter"))
needs_mkdocs = pytest.mark.skipif(not HAVE_MKDOCS, reason="mkdocs, mkdocs-material, "
                                  "mkdocstrings[python] or mkdocs-jupyter is not installed "
                                  "(pip install -e '.[dev]')")


def public_names() -> set[str]:
    """Every public name of `bladejax`: what `__init__.py` binds without a leading underscore
    (modules aside), and the names its module `__getattr__` loads on first use."""
    names = {n for n, v in vars(bladejax).items()
             if not n.startswith("_") and not inspect.ismodule(v)}
    tree = ast.parse(Path(bladejax.__file__).read_text())
    for node in ast.walk(tree):
        if isinstance(node, ast.FunctionDef) and node.name == "__getattr__":
            for cmp in ast.walk(node):
                if isinstance(cmp, ast.Compare) and isinstance(cmp.left, ast.Name):
                    names |= {c.value for c in cmp.comparators
                              if isinstance(c, ast.Constant) and isinstance(c.value, str)}
    return names


def documented_names() -> dict[str, str]:
    """Public name → the reference page whose `:::` directive documents it: `::: bladejax.X`,
    or a private path with `heading: "bladejax.X"` (a lazily loaded name)."""
    found = {}
    for page in sorted(API.glob("*.md")):
        text = page.read_text()
        for m in re.finditer(r"^::: (bladejax\.[\w.]+)((?:\n    .*)*)", text, re.M):
            target, options = m.groups()
            heading = re.search(r'heading:\s*"(bladejax\.\w+)"', options)
            name = (heading.group(1) if heading else target).split(".", 1)[1]
            found[name] = page.name
    return found


def test_every_public_name_is_in_the_reference():
    public, documented = public_names(), documented_names()
    assert len(public) > 60 and "local_cluster" in public  # the lazily loaded one is counted
    missing = sorted(public - set(documented))
    assert not missing, f"public names missing from docs/api/*.md: {missing}"
    extra = sorted(set(documented) - public)
    assert not extra, f"docs/api/*.md documents names bladejax does not export: {extra}"


@pytest.fixture(scope="module")
def built_site(tmp_path_factory):
    """`mkdocs build --strict` into a temporary folder, tutorials not executed."""
    if not HAVE_MKDOCS:
        pytest.skip("mkdocs is not installed (pip install -e '.[dev]')")
    site = tmp_path_factory.mktemp("site")
    env = {**os.environ, "BLADEJAX_DOCS_EXECUTE": "false", "NO_MKDOCS_2_WARNING": "1",
           # the site documents this checkout's bladejax, whichever one is installed
           "PYTHONPATH": os.pathsep.join([str(ROOT / "src"), os.environ.get("PYTHONPATH", "")])}
    t0 = time.perf_counter()
    proc = subprocess.run([sys.executable, "-m", "mkdocs", "build", "--strict", "-d", str(site)],
                          cwd=ROOT, env=env, capture_output=True, text=True, timeout=300)
    elapsed = time.perf_counter() - t0
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-6000:]
    print(f"\nmkdocs build --strict: {elapsed:.1f} s")
    return site, proc.stdout + proc.stderr


@needs_mkdocs
def test_site_builds_strict_without_running_the_tutorials(built_site):
    site, log = built_site
    assert "execute=False" in log and "execute=True" not in log
    for page in ("index.html", "getting-started/index.html", "model/index.html",
                 "performance/index.html", "reproduction/index.html", "studies/index.html",
                 "verification/index.html", "regularisation/index.html",
                 "tutorials/standard_case/index.html", "api/studies/index.html"):
        assert (site / page).is_file(), page
    # the tutorials are on the site as code, not run: no output cell
    tutorial = (site / "tutorials" / "pod_study" / "index.html").read_text()
    code_cells = re.findall(r'class="jp-Cell jp-CodeCell([^"]*)"', tutorial)
    assert "bj.montecarlo" in tutorial and len(code_cells) >= 4
    assert all("jp-mod-noOutputs" in c for c in code_cells), code_cells
    # figures linked from REPRODUCTION.md (repository paths) resolve on the site
    reproduction = (site / "reproduction" / "index.html").read_text()
    assert 'src="../figures/fig10_stiffness_time.png"' in reproduction
    assert (site / "figures" / "fig10_stiffness_time.png").is_file()
    # equations are marked for MathJax
    assert 'class="arithmatex"' in (site / "model" / "index.html").read_text()


@needs_mkdocs
def test_every_public_name_is_rendered_from_its_docstring(built_site):
    site, _ = built_site
    html = "".join(p.read_text() for p in (site / "api").glob("*/index.html"))
    ids = set(re.findall(r'id="bladejax\.([\w.]+)"', html))
    rendered = {i.rsplit(".", 1)[-1] for i in ids}
    missing = sorted(public_names() - rendered)
    assert not missing, f"public names not rendered on the API pages: {missing}"
    # rendered from the docstring: a sentence of sweep's docstring is on its page
    assert "Solve the grid crack depth" in (site / "api" / "studies" / "index.html").read_text()


def _hooks():
    spec = importlib.util.spec_from_file_location("docs_hooks", ROOT / "docs" / "_hooks.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@needs_mkdocs
def test_links_of_pages_outside_docs_are_rewritten_for_the_site():
    rewrite = _hooks().rewrite_links
    files = {"figures/a.png", "regularisation.md", "reproduction.md", "model.md"}
    text = ("![f](docs/figures/a.png) see [the laws](docs/regularisation.md#the-defaults), "
            "[`sweeps/robustness.py`](sweeps/robustness.py), [the model](MODEL.md), "
            "[gone](docs/no-such-page.md) and "
            "[web](https://example.org)\n```\n[code](docs/x.md)\n```\n")
    out = rewrite(text, "reproduction.md", files)
    assert "![f](figures/a.png)" in out
    assert "[the laws](regularisation.md#the-defaults)" in out
    # a repository file not on the site: named, not linked
    assert "`sweeps/robustness.py`" in out and "](sweeps/robustness.py)" not in out
    assert "[gone](docs/no-such-page.md)" in out  # a link to nothing: left for --strict
    assert "[the model](model.md)" in out and "[web](https://example.org)" in out
    assert "[code](docs/x.md)" in out  # code blocks are left alone
    # from a page in a subfolder of docs/
    out = rewrite("[m](../../MODEL.md) [r](../regularisation.md)", "how-to/x.md", files)
    assert out == "[m](../model.md) [r](../regularisation.md)"
