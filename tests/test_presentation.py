"""What a person reads: blade numbers 1 … N in summaries and figures (the Python API and array
axes index blades 0 … N−1), a colour of its own for every blade, results that display in a
notebook, and a quiet import.

The results here are made by hand (no solve): these tests check formatting, not physics.
"""

import subprocess
import sys

import matplotlib
import numpy as np
import pytest

import bladejax as bj
from bladejax._io import _plots

N = 12


def _features(lead, amplitude, status):
    """Features with leading axes `lead`: 1x = the amplitude, 2x = 1e-6 of it."""
    harmonics = np.zeros(lead + (N, 5))
    harmonics[..., 0], harmonics[..., 1] = amplitude, 1e-6 * amplitude
    return bj.Features(amplitude=amplitude, harmonics=harmonics,
                       tenon_amplitude=np.zeros(lead + (N,)),
                       tenon_harmonics=np.zeros(lead + (N, 5)),
                       spectrum=np.zeros(lead + (N, 7)), steadiness=np.zeros(lead),
                       status=status, num_steps=np.zeros(lead, dtype=int),
                       orbit_residual=np.full(lead, np.nan), contraction=np.full(lead, np.nan), window_rtol=np.full(lead, np.nan),
                       end_state=np.zeros(lead + (5, N)))


def _sweep_result(crack_blade=4, changed_blade=4, failed=False):
    """A 1 × 2 × 1 sweep whose largest amplitude change is on index `changed_blade`; the second
    location's case failed (status 1) if `failed`."""
    ref_amp = np.full((1, N), 1e-3)
    amp = np.full((1, 2, 1, N), 1e-3)
    amp[..., changed_blade] += 1e-4
    status = np.array([[[0], [1 if failed else 0]]])
    return bj.SweepResult(depths=np.array([1e-3]), locations=np.array([0.035, 0.065]),
                          seeds=np.array([0]), crack_blade=crack_blade,
                          cracked=_features((1, 2, 1), amp, status),
                          reference=_features((1,), ref_amp, np.zeros(1, dtype=int)),
                          disk=bj.Disk(), options=bj.SolveOptions())


def test_sweep_summary_numbers_blades_from_one():
    result = _sweep_result(crack_blade=4, changed_blade=4, failed=True)
    assert result.located_by_amplitude[0, 0, 0] == 4  # the API: index 4 …
    lines = result.summary().splitlines()
    ok_row, failed_row = lines[1].split(), lines[2].split()
    assert ok_row[6] == "5*" and ok_row[7] == "5*", lines[1]  # … is blade 5, the cracked one
    assert failed_row[6] == "-" and failed_row[7] == "-", lines[2]  # a failed case locates none
    assert "* = the cracked blade 5, index 4 in Python" in lines[-1]
    # a blade other than the cracked one: its number, no star
    other = _sweep_result(crack_blade=4, changed_blade=0).summary().splitlines()[1].split()
    assert other[6] == "1", other


def test_blade_colours_are_all_different():
    for n in (1, 2, 10, 11, 12, 20, 21, 24, 40):
        colours = _plots.blade_colors(n)
        assert len(colours) == n
        rgb = np.round(np.array([c[:3] for c in colours]), 3)
        assert len({tuple(c) for c in rgb}) == n, n
    # the default cycle repeats after 10 blades: this palette does not
    twelve = _plots.blade_colors(12)
    assert twelve[1] != twelve[11] and twelve[0] != twelve[10]


def test_feature_curves_label_and_colour_each_blade():
    """Every blade's curve: label 'blade k' with k = index + 1, the cracked one marked, and no
    two curves in one colour."""
    result = _sweep_result(crack_blade=4)
    fig = _plots.feature_curves_figure(result, along="location")
    lines = [(ln.get_label(), matplotlib.colors.to_rgba(ln.get_color()))
             for ln in fig.axes[0].get_lines()]
    labels = [label for label, _ in lines]
    assert labels == [f"blade {k}" + (" (cracked)" if k == 5 else "") for k in range(1, N + 1)]
    assert len({colour for _, colour in lines}) == N


def test_results_display_as_html_in_a_notebook():
    result = _sweep_result()
    html = result._repr_html_()
    assert "<pre" in html and "* = the cracked blade 5" in html  # the summary …
    assert "xarray" in html.lower() and "delta_amplitude" in html  # … and the Dataset's view


def test_import_is_quiet():
    """`import bladejax` with every warning an error, in a fresh process."""
    proc = subprocess.run([sys.executable, "-W", "error", "-c", "import bladejax"],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0 and proc.stderr == "", proc.stderr


_NOTEBOOK_CELLS = [
    # 1: import under the inline backend, every warning shown
    "import warnings; warnings.simplefilter('always')\n"
    "%matplotlib inline\n"
    "import matplotlib\nimport bladejax as bj",
    # 2: a result displays as HTML (made by hand, as above: no solve)
    "import sys; sys.path.insert(0, {tests!r})\n"
    "from test_presentation import _sweep_result\nresult = _sweep_result()\nresult",
    # 3: the progress bar of a study is the notebook widget
    "from bladejax._engine._batch import _progress\nbar = _progress(3, True)\n"
    "bar.close()",
    # 4: a figure leaves the notebook's backend alone
    "from bladejax._io import _plots\nbefore = matplotlib.get_backend()\n"
    "_plots.amplitudes_figure(result).savefig({png!r})\n"
    "print(before, '->', matplotlib.get_backend())",
]


@pytest.fixture(scope="module")
def notebook_cells(tmp_path_factory):
    """The cells above, run once in a fresh Jupyter kernel, with their outputs."""
    tmp_path = tmp_path_factory.mktemp("notebook")
    nbformat = pytest.importorskip("nbformat")
    nbclient = pytest.importorskip("nbclient")
    pytest.importorskip("ipykernel")
    tests = str(__import__("pathlib").Path(__file__).parent)
    nb = nbformat.v4.new_notebook(cells=[
        nbformat.v4.new_code_cell(c.format(tests=tests, png=str(tmp_path / "a.png")))
        for c in _NOTEBOOK_CELLS])
    nbclient.NotebookClient(nb, timeout=300, kernel_name="python3").execute()
    return nb.cells


@pytest.mark.slow
def test_in_a_notebook(notebook_cells):
    """In a Jupyter kernel: a quiet import, results shown as HTML, a widget progress bar (slow:
    it starts a kernel). The figures' backend is checked by the test below."""
    cells = notebook_cells
    assert cells[0].outputs == [], cells[0].outputs  # no warning, no output at all on import
    shown = [o for o in cells[1].outputs if o.output_type == "execute_result"]
    assert shown and "* = the cracked blade 5" in shown[0]["data"]["text/html"]
    widgets = [o for o in cells[2].outputs if o.output_type == "display_data"
               and "application/vnd.jupyter.widget-view+json" in o["data"]]
    assert len(widgets) == 1, cells[2].outputs  # the bar is a widget (needs ipywidgets) …
    assert "bladejax" in widgets[0]["data"]["text/plain"]  # … not text on stderr
    assert not [o for c in cells for o in c.outputs if o.get("name") == "stderr"]


@pytest.mark.slow
def test_figures_leave_the_notebook_backend_alone(notebook_cells):
    before, after = notebook_cells[3].outputs[0]["text"].strip().split(" -> ")
    # matplotlib names it "inline" or "module://matplotlib_inline.backend_inline" by version
    assert before == after and "inline" in before, (before, after)
