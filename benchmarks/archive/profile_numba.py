"""Profile of the numba Dormand–Prince baseline: the kernel in `_numpy_model.py` against an earlier
version of it (read from git, default commit ef6281b), in one run, on the same cases.

For each kernel and thread count: the minimum and the spread of --repeats timed runs (runs of
the kernels interleaved, so a change of the machine's load hits both), µs per case-step
(attempted steps), accepted/rejected steps; then the largest difference of their features, and
of the current right-hand side from the numpy one (`make_rhs`) and from
`bladejax.equations_of_motion` on random states.

    python benchmarks/profile_numba.py [--batch 8] [--repeats 5] [--old-commit ef6281b]
"""

import argparse
import importlib.util
import os
import subprocess
import sys
import tempfile
import time

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.dirname(HERE))  # benchmarks/: the shared _*.py modules

import jax  # noqa: E402

jax.config.update("jax_enable_x64", True)
import jax.numpy as jnp  # noqa: E402
import numba  # noqa: E402
import numpy as np  # noqa: E402

import bladejax as bj  # noqa: E402
import _numpy_model as nm  # noqa: E402


def old_kernel(commit):
    """`_numpy_model` as of `commit`, imported under another name (its own numba cache)."""
    text = subprocess.run(["git", "-C", HERE, "show", f"{commit}:benchmarks/_numpy_model.py"],
                          capture_output=True, text=True, check=True).stdout
    folder = tempfile.mkdtemp(prefix="numba_old_")
    path = os.path.join(folder, "_numpy_model_old.py")
    with open(path, "w") as fh:
        fh.write(text)
    spec = importlib.util.spec_from_file_location("_numpy_model_old", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def rhs_check(rows, system, n_states=20, seed=0):
    """Largest relative difference of the numba RHS from make_rhs and equations_of_motion."""
    rng = np.random.default_rng(seed)
    n = (rows.shape[1] - nm.NS) // 4
    row = rows[0]
    one = jax.tree.map(lambda a: a[0], system)
    c, ki, dk, cph, sph = nm._constants(row, n)
    ex = c[nm.C_EX]
    iex = int(ex) if ex == np.floor(ex) else -1
    worst_np = worst_bj = 0.0
    scale = np.array([1e-5, 1e-4, 1e-2, 1e-1, 1e-5])[:, None]
    for _ in range(n_states):
        y = (rng.standard_normal((5, n)) * scale).ravel()
        t = rng.uniform(0, 1.0)
        out = np.empty(5 * n)
        nm._rhs(t, y, n, c, ki, dk, cph, sph, iex, out, np.empty(n), np.empty(n))
        ref_np = nm.make_rhs(row)(t, y)
        ref_bj = np.asarray(bj.equations_of_motion(t, jnp.asarray(y.reshape(5, n)), one)).ravel()
        den = np.abs(ref_np).reshape(5, n).max(axis=1, keepdims=True).repeat(n, 1).ravel()
        worst_np = max(worst_np, float(np.max(np.abs(out - ref_np) / den)))
        worst_bj = max(worst_bj, float(np.max(np.abs(out - ref_bj) / den)))
    return worst_np, worst_bj


def main():
    p = argparse.ArgumentParser(description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--batch", type=int, default=8)
    p.add_argument("--repeats", type=int, default=5)
    p.add_argument("--threads", default=f"1,{numba.config.NUMBA_NUM_THREADS}")
    p.add_argument("--old-commit", default="ef6281b")
    p.add_argument("--transient", type=int, default=nm.N_TRANSIENT)
    p.add_argument("--window", type=int, default=nm.N_WINDOW)
    p.add_argument("--rtol", type=float, default=1e-3)
    args = p.parse_args()
    disk = bj.Disk()
    ts = nm.standard_times(disk.period, args.transient, args.window)
    system, rows = nm.cases(np.arange(args.batch), disk)
    old = old_kernel(args.old_commit)
    kernels = {f"old ({args.old_commit})": old, "current": nm}
    for mod in kernels.values():  # compile
        mod.solve_numba(rows[:1], ts[:4] * 1e-3 + 1e-7)
    print(f"numba profile {time.strftime('%Y-%m-%d %H:%M:%S')}; B = {args.batch}, "
          f"{args.transient} + {args.window} periods, rtol {args.rtol:g}; numba "
          f"{numba.__version__}, threading layer {numba.threading_layer()}; load "
          f"{os.getloadavg()}", flush=True)
    results = {}
    for threads in map(int, args.threads.split(",")):
        numba.set_num_threads(threads)
        times = {k: [] for k in kernels}
        for _ in range(args.repeats):
            for name, mod in kernels.items():
                start = time.perf_counter()
                out = mod.solve_numba(rows, ts, rtol=args.rtol, atol=args.rtol * 1e-3,
                                      n_window=args.window)
                times[name].append(time.perf_counter() - start)
                results[name] = out
        for name in kernels:
            _, _, acc, rej, status = results[name]
            steps = float(np.mean(acc + rej))
            t = np.array(times[name]) / args.batch / steps * 1e6
            print(f"  {threads} thread(s)  {name:18s} µs/case-step min {t.min():6.3f}  "
                  f"median {np.median(t):6.3f}  max {t.max():6.3f}  (spread "
                  f"{(t.max() / t.min() - 1) * 100:4.0f} %)  steps/case {steps:.0f} "
                  f"(accepted {np.mean(acc):.0f}, rejected {np.mean(rej):.0f})  status "
                  f"{np.unique(status).tolist()}  load {os.getloadavg()[0]:.2f}", flush=True)
        base = np.min(times[f"old ({args.old_commit})"])
        print(f"  {threads} thread(s)  old/current (min over runs): "
              f"{base / np.min(times['current']):.2f}x", flush=True)
    xb_old, xb_new = results[f"old ({args.old_commit})"][0], results["current"][0]
    f_old = np.asarray(bj.harmonics(np.moveaxis(xb_old, 0, 1), args.window))
    f_new = np.asarray(bj.harmonics(np.moveaxis(xb_new, 0, 1), args.window))
    ok, worst = nm.check_features(f_new, f_old)
    print(f"features current vs old: worst error/allowed {worst:.3g} ({'PASS' if ok else 'FAIL'}"
          f"; the criterion of the accuracy check, old as the reference); max |Δx_b| "
          f"{np.max(np.abs(xb_old - xb_new)):.3g} m")
    grid = np.concatenate([np.linspace(-25, 25, 100001), np.logspace(-12, 1.4, 10000),
                           -np.logspace(-12, 1.4, 10000)])
    tanh_err = max(abs(nm._tanh(x) - np.tanh(x)) for x in grid)
    print(f"_tanh vs numpy tanh on {grid.size} points in [-25, 25]: max |Δ| {tanh_err:.2g}")
    w_np, w_bj = rhs_check(rows, system)
    print(f"RHS on 20 random states, max |Δ| / row scale: vs make_rhs {w_np:.2g}, vs "
          f"bladejax.equations_of_motion {w_bj:.2g}")


if __name__ == "__main__":
    main()
