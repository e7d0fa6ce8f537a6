"""Shared pieces of the reproduction scripts (sweeps/fig*.py, sweeps/robustness.py).

Paper conventions (MODEL.md, paper §4): the crack is in blade 1 of the paper = index 0 here;
locations l_c are distances from the blade TIP, 5–95 mm; depths a are 0.1–2.0 mm of H = 2.5 mm;
the paper's lost Table 2 of mistuning factors is stood for by seed 0 with σ = 0.01.

Every script enables float64 before computing (importing this module does it), takes `--out`
(default `bladejax-output/reproduction/<figure>`, git-ignored), `--quick` (reduced size, for
tests) and `--cache` (folder of resumable sweep checkpoints, shared by the scripts so that the
Fig 12–15 and Fig 18–20 scripts solve the same grid only once).
"""

import argparse
import json
import shutil
import time
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)

import matplotlib  # noqa: E402

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

import bladejax  # noqa: E402

MM = 1e-3
REPO = Path(__file__).resolve().parents[1]
OUTPUT_ROOT = Path("bladejax-output") / "reproduction"
DEFAULT_CACHE = OUTPUT_ROOT / "_cache"

# The paper's key crack: Fig 14's threshold, l_c = 65 mm from the tip, a = 1.3 mm.
KEY_DEPTH = 1.3 * MM
KEY_LOCATION = 65 * MM

# Full grids of the paper's ranges (location 5–95 mm from the tip, depth 0.1–2.0 mm).
FULL_LOCATIONS = np.array([5, 15, 25, 35, 45, 55, 65, 75, 85, 95]) * MM
FULL_DEPTHS = np.array([0.1, 0.3, 0.5, 0.7, 0.9, 1.1, 1.3, 1.5, 1.7, 2.0]) * MM
# Reduced grids of --quick: still contain the key crack (1.3 mm, 65 mm).
QUICK_LOCATIONS = np.array([25, 65, 95]) * MM
QUICK_DEPTHS = np.array([0.5, 1.3, 2.0]) * MM


def parser(figure: str, description: str) -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(description=description)
    p.add_argument("--out", type=Path, default=OUTPUT_ROOT / figure,
                   help=f"output folder (default {OUTPUT_ROOT / figure})")
    p.add_argument("--quick", action="store_true", help="reduced size (for tests)")
    p.add_argument("--cache", type=Path, default=DEFAULT_CACHE,
                   help=f"folder of resumable sweep checkpoints (default {DEFAULT_CACHE})")
    p.add_argument("--docs", type=Path, default=None,
                   help="also copy the PNG figures into this folder (e.g. docs/figures)")
    p.add_argument("--no-progress", action="store_true", help="hide the progress bar")
    p.add_argument("--solver", default=None, choices=("IMEX", "PeriodicIMEX"),
                   help="how each case is solved (default: the library's, IMEX)")
    return p


def solver_option(name: str | None) -> dict:
    """The `solver=` keyword of a sweep for `--solver` (nothing: the library's default)."""
    return {} if name is None else {"solver": getattr(bladejax, name)()}


def cached_sweep(disk, *, depths, locations, seeds=(0,), cache: Path | None, tag: str,
                 progress: bool = True, chunk_size: int = 16, **kwargs):
    """`bladejax.sweep` with a checkpoint folder keyed by the study's fingerprint.

    The same study asked for by two scripts lands in the same folder, so the second one only
    loads the finished chunks; another study gets a folder of its own (`Checkpoint` replaces
    `{fingerprint}` in the path). Returns (SweepResult, wall seconds).
    """
    depths = np.atleast_1d(np.asarray(depths, float))
    locations = np.atleast_1d(np.asarray(locations, float))
    seeds = np.atleast_1d(np.asarray(seeds, np.int64))
    checkpoint = None if cache is None else bladejax.Checkpoint(
        Path(cache) / f"{tag}-{{fingerprint}}")
    run = bladejax.Run(chunk_size=chunk_size, progress=progress, checkpoint=checkpoint)
    t0 = time.perf_counter()
    result = bladejax.sweep(disk, depths=depths, locations=locations, seeds=seeds, crack_blade=0,
                            run=run, **kwargs)
    return result, time.perf_counter() - t0


def grid_sweep(quick: bool, cache, progress: bool = True, solver: str | None = None):
    """The depth × location grid behind Fig 12–15 and Fig 18–20 (default disk, seed 0).

    Full: 10 depths × 10 locations = 100 cracked cases + 1 reference. Quick: 3 × 3 + 1.
    The paper's one-dimensional curves are the slices a = 1.3 mm (vs l_c) and l_c = 65 mm (vs a).
    """
    depths = QUICK_DEPTHS if quick else FULL_DEPTHS
    locations = QUICK_LOCATIONS if quick else FULL_LOCATIONS
    return cached_sweep(bladejax.Disk(), depths=depths, locations=locations, seeds=[0],
                        cache=cache, tag="grid-quick" if quick else "grid", progress=progress,
                        chunk_size=10 if quick else 17, **solver_option(solver))


def index_of(values, target) -> int:
    i = int(np.argmin(np.abs(np.asarray(values) - target)))
    if not np.isclose(values[i], target):
        raise ValueError(f"{target} not in the grid {values}")
    return i


def save_figure(fig, path: Path, docs: Path | None = None, dpi: int = 100) -> Path:
    """Save a PNG (Agg), and copy it to `docs` if given; returns the path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=dpi, bbox_inches="tight")
    plt.close(fig)
    if docs is not None:
        docs = Path(docs)
        docs.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(path, docs / path.name)
    return path


def write_json(data: dict, path: Path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)

    def convert(v):
        if isinstance(v, dict):
            return {str(k): convert(x) for k, x in v.items()}
        if isinstance(v, (list, tuple)):
            return [convert(x) for x in v]
        if isinstance(v, np.ndarray):
            return convert(v.tolist())
        if isinstance(v, (np.bool_,)):
            return bool(v)
        if isinstance(v, np.integer):
            return int(v)
        if isinstance(v, np.floating):
            return float(v)
        return v

    path.write_text(json.dumps(convert(data), indent=2))
    return path


def blade_colors(n: int, cracked: int = 0):
    """Per-blade line styles: the cracked blade red and thick, the others thin greys/colours."""
    cmap = plt.get_cmap("tab20")
    styles = []
    for b in range(n):
        if b == cracked:
            styles.append(dict(color="C3", lw=2.4, marker="o", ms=4, zorder=5))
        else:
            styles.append(dict(color=cmap((b % 20) / 20), lw=0.9, marker=".", ms=3))
    return styles


def rank_of(values, blade: int = 0) -> int:
    """1-based rank of `blade` in `values` (1 = largest)."""
    order = np.argsort(-np.asarray(values))
    return int(np.nonzero(order == blade)[0][0]) + 1


def print_findings(findings: dict) -> None:
    """Print the scalar and 1-D findings (grids of 2-D are in findings.json only)."""
    for k, v in findings.items():
        if np.ndim(v) < 2:
            print(f"{k}: {v}")


def run_grid_figure(name: str, doc: str, results_file: str, findings, plot, argv=None) -> dict:
    """The main() of a figure script that reads the shared Fig 12–20 grid: solve (or load) the
    grid, save it as `results_file`, compute `findings(result, di, li)`, draw `plot(result, di,
    li, out, docs)`, and write findings.json."""
    args = parser(name, doc.splitlines()[0]).parse_args(argv)
    result, wall = grid_sweep(args.quick, args.cache, progress=not args.no_progress,
                              solver=args.solver)
    t0 = time.perf_counter()
    di = index_of(result.depths, KEY_DEPTH)
    li = index_of(result.locations, KEY_LOCATION)
    args.out.mkdir(parents=True, exist_ok=True)
    result.save(args.out / results_file)
    out = findings(result, di, li)
    out["figures"] = [str(p) for p in plot(result, di, li, args.out, args.docs)]
    out["sweep_wall_s"] = wall
    out["post_s"] = time.perf_counter() - t0
    write_json(out, args.out / "findings.json")
    print_findings(out)
    return out
