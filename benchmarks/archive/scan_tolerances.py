"""Find the loosest tolerance at which each method meets the accuracy check of issue 5.

For each method and rtol (atol = 1e-3·rtol) it solves the standard case for the seeds that have a
cached reference (benchmarks/.cache, see _reference.py) and prints pass/fail, the worst
error/allowed ratio and the steps. The results are in LOG.md; bench_cpu.py uses them.

    python benchmarks/scan_tolerances.py [--methods tsit5,imex,numba,rk45,dop853] [--seeds 0,1,2,3]
"""

import argparse
import os
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.dirname(HERE))  # benchmarks/: the shared _*.py modules

import bladejax  # noqa: E402  (first: it exposes every core as a jax device)
import jax  # noqa: E402

jax.config.update("jax_enable_x64", True)
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

import _numpy_model as nm  # noqa: E402
import _reference  # noqa: E402
import _solvers  # noqa: E402


def report(name, label, feats, refs, steps, status, seconds):
    res = [nm.check_features(f, r) for f, r in zip(feats, refs)]
    ok = all(r[0] for r in res) and not np.any(np.asarray(status))
    worst = max(r[1] for r in res)
    print(f"{name:8s} {label:34s} {'PASS' if ok else 'FAIL'}  worst {worst:8.3g}  "
          f"steps/case {np.mean(steps):9.0f}  status {np.asarray(status).tolist()}  "
          f"{seconds:.1f} s", flush=True)
    return ok


def main():
    p = argparse.ArgumentParser(description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--methods", default="tsit5,imex,numba,rk45,dop853")
    p.add_argument("--seeds", default="0,1,2,3")
    p.add_argument("--scipy-seeds", default="0")
    args = p.parse_args()
    methods = args.methods.split(",")
    seeds = [int(s) for s in args.seeds.split(",")]
    refs = _reference.load(seeds, compute=False)
    system, rows = nm.cases(np.array(seeds))
    ts_np = nm.standard_times(bladejax.Disk().period)
    ts = jnp.asarray(ts_np)

    if "tsit5" in methods:
        for rtol in (1e-3, 3e-4, 1e-4, 1e-5):
            f = _solvers.batched(_solvers.diffrax_solve, ts,
                                 _solvers.Tsit5Options(rtol=rtol, max_steps=400_000))
            start = time.perf_counter()
            feats, steps, status = jax.block_until_ready(f(system))
            report("tsit5", f"rtol {rtol:g}", np.asarray(feats), refs, steps, status,
                   time.perf_counter() - start)
    if "imex" in methods:  # the library's solver, through bladejax.run_cases (accepted steps)
        grid = [(r1, r2) for r1 in (3e-2, 1e-2) for r2 in (3e-3, 2e-3, 1.5e-3, 1e-3)]
        grid += [(1e-1, 1.5e-3), (r := 3e-3, r), (2e-3, 2e-3), (1e-3, 1e-3)]
        for r1, r2 in grid:
            options = _solvers.standard_options(solver=bladejax.IMEX(transient_rtol=r1),
                                                rtol=r2, atol=r2 * _solvers.ATOL_PER_RTOL)
            start = time.perf_counter()
            out = _solvers.run_library(bladejax.Disk(), seeds, options)
            report("imex", f"transient {r1:g} window {r2:g}", np.asarray(out.harmonics), refs,
                   out.num_steps, out.status, time.perf_counter() - start)
    if "numba" in methods:
        nm.solve_numba(rows[:1], ts_np[:3] * 1e-3 + 1e-6)  # compile
        for rtol in (1e-2, 1e-3, 1e-4, 1e-5):
            start = time.perf_counter()
            xb, _, acc, rej, status = nm.solve_numba(rows, ts_np, rtol=rtol,
                                                     atol=rtol * _solvers.ATOL_PER_RTOL)
            report("numba", f"rtol {rtol:g}", nm.features_from_xb(xb), refs, acc + rej, status,
                   time.perf_counter() - start)
    sseeds = [int(s) for s in args.scipy_seeds.split(",")]
    for method in ("RK45", "DOP853"):
        if method.lower() not in methods:
            continue
        for rtol in (1e-2, 1e-3, 1e-4):
            start = time.perf_counter()
            out = [nm.solve_scipy(rows[seeds.index(s)], ts_np, method, rtol,
                                  rtol * _solvers.ATOL_PER_RTOL) for s in sseeds]
            feats = [nm.features_from_xb(o[0]) for o in out]
            report(method, f"rtol {rtol:g}", feats, refs[[seeds.index(s) for s in sseeds]],
                   [o[2] for o in out], [0] * len(out), time.perf_counter() - start)


if __name__ == "__main__":
    main()
