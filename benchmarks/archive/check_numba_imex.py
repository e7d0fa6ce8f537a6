"""Check the numba IMEX baseline (`_numba_imex.py`) against the library it ports, and time both.

1. The split: f_E + f_I of the numba IMEX equals `_numpy_model._rhs` (the explicit kernel's
   right-hand side) on random states, relative to each row's largest entry.
2. The standard case (default Disk, Crack 1.3 mm at 65 mm on blade 0, seed 0, `--transient`
   + `--window` periods at 256 samples per period): every blade's 1x–5x of the numba IMEX
   against `bladejax.simulate(disk, crack, seed=0)` (the library's default solve), worst
   error over the allowance max(0.1 % of itself, 1e-5 of the blade's 1x); the step counts of
   both (the library's attempted steps from the public `bladejax.IMEX().steady_window`, which
   is what `simulate` runs).
3. Times (min of `--repeats`, load average printed beside each): one case (numba `imex_batch`
   of 1 case; library `bladejax.simulate`, which solves a pair of copies, and the jitted
   `bladejax.IMEX().steady_window` of the case alone), and `--batch` cases on all numba
   threads against `bladejax.run_cases` (the library's own devices) on the same seeds; µs
   per case-step = seconds per case / attempted steps per case (the library's run_cases
   reports accepted steps only: its µs per accepted step is printed too).

    python benchmarks/check_numba_imex.py [--transient 50] [--window 16] [--batch 8]
                                          [--repeats 2] [--no-batch]
    python benchmarks/check_numba_imex.py --explicit-rounds 3 --only-explicit   # DP5 vs IMEX
    python benchmarks/check_numba_imex.py --no-batch --repeats 1 --explicit-rounds 1 --tight 1e-7

Keep it small on a shared machine: the defaults are the standard case and 8 cases.
"""

import argparse
import os
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.dirname(HERE))  # benchmarks/: the shared _*.py modules

import bladejax as bj  # noqa: E402  (first: it exposes every core as a jax device)
import jax  # noqa: E402

jax.config.update("jax_enable_x64", True)
import jax.numpy as jnp  # noqa: E402
import numba  # noqa: E402
import numpy as np  # noqa: E402

import _numba_imex as ni  # noqa: E402
import _numpy_model as nm  # noqa: E402
import _solvers  # noqa: E402

NUMBA_RTOL = 1e-3  # bench_cpu.NUMBA_RTOL (not imported: bench_cpu configures jax on import)


def load():
    return "load %.2f %.2f %.2f" % os.getloadavg()


def timed(fn, repeats):
    best, out = np.inf, None
    for _ in range(repeats):
        start = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - start)
    return best, out


def split_check(row, n, n_states=50, seed=0):
    """Largest |f_E + f_I − f| / max|f row| over rows and random states; v_t spans the stick
    (|v| ~ v_s) and slip regimes so that both branches of the one-exp tanh are exercised."""
    rng = np.random.default_rng(seed)
    c, ki, dk, cph, sph = nm._constants(row, n)
    iex = int(c[nm.C_EX])
    g, s = np.empty(n), np.empty(n)
    scale = np.array([1e-5, 1e-4, 1e-3, 1e-1, 1e-5])[:, None]
    worst = 0.0
    for _ in range(n_states):
        y = rng.standard_normal((5, n)) * scale
        y[2] *= rng.choice([1e-2, 1e-1, 1.0], n)
        y = y.ravel()
        t = rng.uniform(0.0, 0.01)
        full, fe, fi = np.empty(5 * n), np.empty(5 * n), np.empty(n)
        nm._rhs(t, y, n, c, ki, dk, cph, sph, iex, full, g, s)
        ni._rhs_explicit(t, y, n, c, ki, dk, cph, sph, iex, fe, g, s)
        ni._rhs_implicit(y, n, c, fi)
        fe[2 * n:3 * n] += fi
        diff = np.abs(fe - full).reshape(5, n).max(1)
        ref = np.abs(full).reshape(5, n).max(1)
        rel = np.where(ref > 0, diff / np.where(ref > 0, ref, 1.0), diff)  # a zero row: absolute
        worst = max(worst, float(np.max(rel)))
    return worst


def explicit_vs_imex(row, ts, options, window, rounds):
    """The explicit DP5 kernel (at bench_cpu's NUMBA_RTOL) and the IMEX on one case, runs
    interleaved so that a change of the shared machine's load hits both."""
    def dp5():
        return nm.solve_numba(row, ts, rtol=NUMBA_RTOL, atol=NUMBA_RTOL * _solvers.ATOL_PER_RTOL)

    def imex():
        return ni.solve_numba_imex(row, ts, options.rtol, options.atol,
                                   options.solver.transient_rtol,
                                   options.solver.newton_iterations, options.max_steps)

    nm.solve_numba(row, ts[:4] * 1e-3 + 1e-7)
    ni.solve_numba_imex(row, ts[:4] * 1e-3 + 1e-7)
    times = {"dp5": [], "imex": []}
    outs = {}
    for r in range(rounds):
        for name, fn in (("dp5", dp5), ("imex", imex)):
            start = time.perf_counter()
            outs[name] = fn()
            times[name].append(time.perf_counter() - start)
            steps = int(outs[name][2][0] + outs[name][3][0])
            print(f"   round {r} {name:4s} {times[name][-1]:8.3f} s  {steps:8d} steps  "
                  f"{times[name][-1] / steps * 1e6:6.2f} us/step  ({load()})", flush=True)
    f_dp5 = nm.features_from_xb(outs["dp5"][0][0], window)
    f_imex = nm.features_from_xb(outs["imex"][0][0], window)
    ratio = [a / b for a, b in zip(times["dp5"], times["imex"])]
    print(f"   explicit DP5 rtol {NUMBA_RTOL:g} / IMEX, s per case: min {min(times['dp5']):.3f} / "
          f"{min(times['imex']):.3f} = {min(times['dp5']) / min(times['imex']):.1f}x; per "
          f"round {', '.join(f'{x:.1f}' for x in ratio)}; features DP5 vs IMEX: worst "
          f"{nm.check_features(f_dp5, f_imex)[1]:.3g} of the allowance; status "
          f"{int(outs['dp5'][4][0])}, {int(outs['imex'][4][0])}", flush=True)
    return {f"numba DP5 rtol {NUMBA_RTOL:g}": f_dp5, "numba IMEX (default tolerances)": f_imex}


def tight_check(row, ts, window, rtol, feats):
    """Every feature set in `feats` against a numba IMEX solve at `rtol` throughout (transient
    too; atol = 1e-3·rtol): an error estimate of each at its tolerance (not an independent
    reference: the same model and method, the tolerance far tighter; the library's default
    tolerances were chosen against an rtol-1e-7 IMEX solve, docs/regularisation.md)."""
    start = time.perf_counter()
    xb, _, acc, rej, status = ni.solve_numba_imex(row, ts, rtol, rtol * _solvers.ATOL_PER_RTOL,
                                                  transient_rtol=rtol, max_steps=50_000_000)
    ref = nm.features_from_xb(xb, window)[0]
    print(f"5. against a numba IMEX solve at rtol {rtol:g} (transient too), atol "
          f"{rtol * _solvers.ATOL_PER_RTOL:g}: {int(acc[0])} accepted / "
          f"{int(acc[0] + rej[0])} attempted steps, status {int(status[0])}, "
          f"{time.perf_counter() - start:.1f} s ({load()})")
    for name, f in feats.items():
        print(f"   {name:40s} worst |Δ|/allowance {nm.check_features(f, ref)[1]:.3g}",
              flush=True)


def main():
    p = argparse.ArgumentParser(description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--transient", type=int, default=nm.N_TRANSIENT)
    p.add_argument("--window", type=int, default=nm.N_WINDOW)
    p.add_argument("--batch", type=int, default=8)
    p.add_argument("--repeats", type=int, default=2)
    p.add_argument("--no-batch", action="store_true", help="skip the batch timing")
    p.add_argument("--explicit-rounds", type=int, default=0,
                   help="also time the explicit numba DP5 (bench_cpu's rtol) against the IMEX "
                        "on seed 0, interleaved, this many rounds (each DP5 run takes ~25 s)")
    p.add_argument("--only-explicit", action="store_true",
                   help="with --explicit-rounds: skip the library and the batch")
    p.add_argument("--tight", type=float, default=None,
                   help="also compare every feature set with a numba IMEX solve at this rtol "
                        "(e.g. 1e-7)")
    args = p.parse_args()

    disk = bj.Disk()
    crack = bj.Crack(**_solvers.STANDARD_CRACK)
    options = _solvers.standard_options(args.transient, args.window)
    ts = nm.standard_times(disk.period, args.transient, args.window)
    seeds = np.arange(max(args.batch, 1))
    system, rows = nm.cases(seeds, disk, crack)
    n = disk.n_blades
    print(f"numba {numba.__version__}, {numba.config.NUMBA_NUM_THREADS} threads; jax "
          f"{jax.__version__}, {len(jax.devices())} devices; {os.cpu_count()} cores; {load()}")
    print(f"case: {args.transient} + {args.window} periods, {ts.size} samples; laws: slip "
          f"velocity {disk.tenon_law.slip_velocity:g} m/s, Jenkins exponent "
          f"{disk.shroud_law.exponent:g}; IMEX transient rtol {options.solver.transient_rtol:g}"
          f", window rtol {options.rtol:g}, atol {options.atol:g}, Newton iterations "
          f"{options.solver.newton_iterations}, implicit slider "
          f"{options.solver.implicit_slider}", flush=True)

    print(f"1. split: max |f_E + f_I − f| / max|f row| = {split_check(rows[0], n):.3g} "
          f"(50 random states)", flush=True)

    feats = {}  # seed 0's features by solver, for --tight
    if args.explicit_rounds:
        feats.update(explicit_vs_imex(rows[:1], ts, options, args.window, args.explicit_rounds))
        if args.only_explicit:
            if args.tight:
                tight_check(rows[:1], ts, args.window, args.tight, feats)
            return

    # ---- 2. accuracy and steps, seed 0
    start = time.perf_counter()
    ni.solve_numba_imex(rows[:1], ts[:4] * 1e-3 + 1e-7)
    print(f"   numba compile (or cache load) {time.perf_counter() - start:.1f} s", flush=True)
    t_numba, out = timed(lambda: ni.solve_numba_imex(rows[:1], ts, options.rtol, options.atol,
                                                     options.solver.transient_rtol,
                                                     options.solver.newton_iterations,
                                                     options.max_steps), args.repeats)
    xb, _, acc, rej, status = out
    load_numba = load()
    feat_numba = nm.features_from_xb(xb, args.window)[0]
    steps_numba = int(acc[0] + rej[0])

    start = time.perf_counter()
    res = bj.simulate(disk, crack, seed=0, options=options)
    first = time.perf_counter() - start
    t_lib, res = timed(lambda: jax.block_until_ready(
        bj.simulate(disk, crack, seed=0, options=options).features), args.repeats)
    load_lib = load()
    res = bj.simulate(disk, crack, seed=0, options=options)
    feat_lib = np.asarray(res.features.harmonics)
    feats["numba IMEX (default tolerances)"] = feat_numba
    feats["bladejax.simulate (default)"] = feat_lib
    one = jax.tree.map(lambda a: a[0], system)
    sw_fn = jax.jit(lambda s: options.solver.steady_window(
        s, jnp.zeros((5, n)), jnp.asarray(ts), rtol=options.rtol, atol=options.atol,
        max_steps=options.max_steps, save_rows=(1,)))
    sw = jax.block_until_ready(sw_fn(one))
    # One case alone, unbatched (simulate solves a pair of copies, see _solve._simulate_jit).
    t_sw, _ = timed(lambda: jax.block_until_ready(sw_fn(one)), args.repeats)
    load_sw = load()
    lib_acc, lib_steps = int(sw.num_accepted), int(sw.num_steps)
    ok, worst = nm.check_features(feat_numba, feat_lib)
    _, worst_sw = nm.check_features(nm.features_from_xb(np.asarray(sw.ys)[:, 0], args.window),
                                    feat_lib)
    print("2. seed 0, numba IMEX vs bladejax.simulate:")
    print(f"   features: worst |Δ|/allowance = {worst:.3g} ({'PASS' if ok else 'FAIL'}); "
          f"steady_window's own features vs simulate's: {worst_sw:.3g}")
    print(f"   numba IMEX: {int(acc[0])} accepted, {steps_numba} attempted "
          f"({int(rej[0])} rejected), status {int(status[0])}")
    print(f"   bladejax:   {lib_acc} accepted, {lib_steps} attempted "
          f"({lib_steps - lib_acc} rejected), status {int(sw.status)}; simulate's num_steps "
          f"{int(res.features.num_steps)}")
    print("3. one case (min of %d):" % args.repeats)
    print(f"   numba IMEX   {t_numba:8.3f} s  {t_numba / steps_numba * 1e6:7.2f} us/step  "
          f"({load_numba})")
    print(f"   bj.simulate  {t_lib:8.3f} s  {t_lib / lib_steps * 1e6:7.2f} us/step  "
          f"({load_lib}; first call {first:.1f} s; a batch of 2 copies)")
    print(f"   jit(IMEX().steady_window) one case  {t_sw:8.3f} s  "
          f"{t_sw / lib_steps * 1e6:7.2f} us/step  ({load_sw})", flush=True)

    if args.tight:
        tight_check(rows[:1], ts, args.window, args.tight, feats)
    if args.no_batch:
        return
    # ---- batch: numba prange on all threads vs run_cases on the library's devices
    b = args.batch
    t_nb, out = timed(lambda: ni.solve_numba_imex(rows[:b], ts, options.rtol, options.atol,
                                                  options.solver.transient_rtol,
                                                  options.solver.newton_iterations,
                                                  options.max_steps), args.repeats)
    load_nb = load()
    xb, _, acc, rej, status = out
    steps_nb = float(np.mean(acc + rej))
    start = time.perf_counter()
    _solvers.run_library(disk, seeds[:b], options)
    first = time.perf_counter() - start
    t_lb, lib = timed(lambda: _solvers.run_library(disk, seeds[:b], options), args.repeats)
    load_lb = load()
    lib_acc = float(np.mean(np.asarray(lib.num_steps)))
    fn = nm.features_from_xb(xb, args.window)
    worst_b = max(nm.check_features(fn[k], np.asarray(lib.harmonics)[k])[1] for k in range(b))
    print(f"4. batch of {b} (seeds 0..{b - 1}), min of {args.repeats}; features numba vs "
          f"run_cases: worst {worst_b:.3g}; status numba {np.unique(status)}, library "
          f"{np.unique(np.asarray(lib.status))}")
    print(f"   numba IMEX ({numba.get_num_threads()} threads)  {t_nb:8.3f} s  "
          f"{t_nb / b:7.3f} s/case  {np.mean(acc):.0f} acc / {steps_nb:.0f} att steps/case  "
          f"{t_nb / b / steps_nb * 1e6:7.2f} us/case-step  ({load_nb})")
    print(f"   run_cases ({len(jax.devices())} devices)  {t_lb:8.3f} s  {t_lb / b:7.3f} s/case"
          f"  {lib_acc:.0f} acc steps/case  {t_lb / b / lib_acc * 1e6:7.2f} us/case-acc-step"
          f"  ({load_lb}; first call {first:.1f} s)", flush=True)


if __name__ == "__main__":
    main()
