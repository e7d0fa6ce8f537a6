"""CPU benchmark of the standard case of issue 5: bladejax against scipy and a numba loop.

Standard case: default Disk() (12 blades), Crack(blade=0, depth=1.3e-3, location=0.065),
mistuning seeds 0…B−1, from rest, 50 periods of transient then a 16-period window sampled at
256 per period; features = FFT amplitudes of every blade's x_b at 1x…5x. Every method solves
the same regularised model (bladejax.equations_of_motion; _numpy_model.py for scipy/numba) and is
checked against the cached DOP853 rtol 1e-11 reference (_reference.py) on the seeds that have one:
each blade's 1x–5x within max(0.1 % of itself, 1e-5 of the blade's 1x).

Methods (rows); the library only through its public API (`import bladejax`):
  bladejax   the library as a user calls it: bladejax.run_cases (the engine of bladejax.sweep)
             on the B cases in one chunk, default SolveOptions (IMEX), on the devices the
             library picks (every core: `import bladejax` exposes each as a jax device);
             --jax-devices n passes LocalDevices(n) instead; its steps are accepted steps
  bladejax-1dev  the same with LocalDevices(1) (one core)
  tsit5      a baseline outside the library: plain diffrax, jit(vmap(diffrax Tsit5 + PID)) over
             cases on bladejax.equations_of_motion, one device (_solvers.diffrax_solve)
  numba      numba njit(parallel) Dormand–Prince 5(4) loop, one case per prange iteration
  numba-1t   the same on one thread
  numba-imex numba njit(parallel) port of the library's KenCarp4 IMEX loop (_numba_imex.py:
             tenon friction implicit, the library's tolerances, transient switch and
             controller), one case per prange iteration: the strongest baseline for the
             stiff default laws, where the explicit loop is stability-limited
  numba-imex-1t  the same on one thread (batches up to --numba-1t-max-batch)
  rk45, dop853  scipy.integrate.solve_ivp in a Python loop over cases (numpy RHS); timed on
             --scipy-cases cases and extrapolated per case (its cost is linear in cases)

    python benchmarks/bench_cpu.py                      # batch sizes 1,32,256
    python benchmarks/bench_cpu.py --batch-sizes 1,32 --methods bladejax,numba
    python benchmarks/bench_cpu.py --quick              # tiny smoke run (short horizon)
    python benchmarks/bench_cpu.py --quick --methods numba-imex   # smallest: one cheap row

The table's this/… column divides by the numba-imex row of the same batch size when that
row ran, else by the numba row. Times are the minimum over --repeats runs (the machine is
shared). Steps are attempted steps (accepted + rejected) per case, except the bladejax rows
(accepted); scipy's are nfev/stages. Memory per case: jax from XLA's
compiled memory analysis (arguments + outputs + temporaries, / B); numba from the arrays it
allocates (outputs + per-case work arrays); scipy from tracemalloc's peak for one case.
"""

import argparse
import datetime
import json
import os
import platform
import sys
import time
import tracemalloc

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)


def _parse():
    p = argparse.ArgumentParser(description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--batch-sizes", default="1,32,256")
    p.add_argument("--methods",
                   default="bladejax,bladejax-1dev,tsit5,numba,numba-1t,numba-imex,numba-imex-1t,"
                           "rk45,dop853")
    p.add_argument("--quick", action="store_true",
                   help="smoke run: batch 1,2, 2 periods transient + 2 periods window, "
                        "reference = numba DP5 at rtol 1e-10 (not independent)")
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--repeat-budget", type=float, default=240.0,
                   help="stop repeating a row once its timed runs took this long (s)")
    p.add_argument("--scipy-cases", type=int, default=2)
    p.add_argument("--numba-1t-max-batch", type=int, default=32)
    p.add_argument("--jax-devices", type=int, default=None,
                   help="LocalDevices(n) of the bladejax row (default: the library's, every core)")
    p.add_argument("--json", default=None, help="write the rows to this file")
    p.add_argument("--clock", choices=("wall", "cpu"), default="wall",
                   help="time runs by wall clock (default) or by this process's CPU time "
                        "(all threads; compile times stay wall)")
    args = p.parse_args()
    global CLOCK
    CLOCK = time.process_time if args.clock == "cpu" else time.perf_counter
    return args


ARGS = _parse() if __name__ == "__main__" else None

import bladejax  # noqa: E402  (first: it exposes every core as a jax device)
import jax  # noqa: E402

jax.config.update("jax_enable_x64", True)
jax.config.update("jax_platforms", "cpu")
import jax.numpy as jnp  # noqa: E402
import numba  # noqa: E402
import numpy as np  # noqa: E402

import _numba_imex  # noqa: E402
import _numpy_model as nm  # noqa: E402
import _reference  # noqa: E402
import _solvers  # noqa: E402
from _table import print_table  # noqa: E402

NUMBA_RTOL = 1e-3  # loosest passing (archive/scan_tolerances.py); atol = 1e-3·rtol
SCIPY_RTOL = {"RK45": 1e-3, "DOP853": 1e-2}  # loosest passing (archive/scan_tolerances.py)
SCIPY_STAGES = {"RK45": 6, "DOP853": 12}


CLOCK = time.perf_counter  # `--clock cpu`: time.process_time


def timed(fn, repeats, budget):
    """Run fn() until `repeats` runs or `budget` seconds; (min seconds, last result, runs).
    Seconds of `CLOCK`: wall time, or with `--clock cpu` this process's CPU time (all its
    threads: the work a run costs, which a machine shared with other jobs distorts less)."""
    best, spent, runs, out = np.inf, 0.0, 0, None
    while runs < repeats and (runs == 0 or spent < budget):
        start = CLOCK()
        out = fn()
        dt = CLOCK() - start
        best, spent, runs = min(best, dt), spent + dt, runs + 1
    return best, out, runs


def accuracy(feats, seeds, refs):
    """(PASS/FAIL/n-a, worst error/allowed) over the cases that have a reference."""
    if not refs:
        return "n/a", float("nan")
    res = [nm.check_features(feats[i], refs[s]) for i, s in enumerate(seeds) if s in refs]
    if not res:
        return "n/a", float("nan")
    return ("PASS" if all(r[0] for r in res) else "FAIL"), max(r[1] for r in res)


def jax_memory(compiled, batch):
    ma = compiled.memory_analysis()
    if ma is None:
        return float("nan")
    total = ma.argument_size_in_bytes + ma.output_size_in_bytes + ma.temp_size_in_bytes
    return total / batch


def main():
    args = ARGS
    disk = bladejax.Disk()
    if args.quick:
        batch_sizes = [1, 2]
        n_tr, n_win = 2, 2
        args.repeats = min(args.repeats, 2)
        args.scipy_cases = 1
    else:
        batch_sizes = [int(b) for b in args.batch_sizes.split(",")]
        n_tr, n_win = nm.N_TRANSIENT, nm.N_WINDOW
    methods = args.methods.split(",")
    ts_np = nm.standard_times(disk.period, n_tr, n_win)
    ts = jnp.asarray(ts_np)
    bmax = max(batch_sizes)
    system_all, rows_all = nm.cases(np.arange(bmax), disk)  # bladejax.assemble per seed

    # References: cached DOP853 (standard case), or numba at rtol 1e-10 for --quick.
    if args.quick:
        xr, *_ = nm.solve_numba(rows_all[:2], ts_np, rtol=1e-10, atol=1e-13, n_window=n_win)
        rf = nm.features_from_xb(xr, n_win)
        refs = {0: rf[0], 1: rf[1]}
        ref_label = "numba DP5 rtol 1e-10 (quick mode; not independent)"
    else:
        cached = [s for s in _reference.cached_seeds(upto=bmax)]
        refs = dict(zip(cached, _reference.load(cached, compute=False))) if cached else {}
        ref_label = (f"scipy DOP853 rtol {_reference.RTOL:g} atol {_reference.ATOL:g}, "
                     f"seeds {cached}")

    print("bladejax CPU benchmark", datetime.datetime.now().isoformat(timespec="seconds"))
    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
          f"load {os.getloadavg()}; "
          f"jax {jax.__version__} devices {len(jax.devices())}, numba {numba.__version__} "
          f"threads {numba.config.NUMBA_NUM_THREADS}; clock {args.clock}")
    print(f"case: {n_tr} periods transient + {n_win} window, {ts_np.size} samples; "
          f"reference: {ref_label}")
    library_options = _solvers.standard_options(n_tr, n_win)
    if args.quick:  # a 2-period "transient" has not decayed: IMEX at one tolerance
        library_options = _solvers.standard_options(
            n_tr, n_win, solver=bladejax.IMEX(transient_rtol=library_options.rtol))
    imex = library_options.solver
    print(f"tolerances: bladejax {type(imex).__name__} transient {imex.transient_rtol:g} / window "
          f"{library_options.rtol:g}, atol {library_options.atol:g}; tsit5 rtol "
          f"{_solvers.TSIT5_RTOL:g}; numba rtol {NUMBA_RTOL:g}; numba-imex as bladejax; "
          f"scipy rtol {SCIPY_RTOL} "
          f"(atol = 1e-3·rtol)", flush=True)
    print(f"model: the library's defaults in this checkout (tenon slip velocity "
          f"{disk.tenon_law.slip_velocity:g} m/s, Jenkins exponent {disk.shroud_law.exponent:g}, "
          f"gap smoothing {disk.gap_law.smoothing:g} m)", flush=True)

    rows = []  # dicts: method, batch, s_case, steps, us_step, compile, acc, worst, mem, note
    kept = {}  # (method, batch): features, to check again against references cached meanwhile

    def add(**row):
        rows.append(row)
        print(f"  {row['method']:13s} B={row['batch']:<5d} {row['s_case']:10.4f} s/case  "
              f"{row['steps']:9.0f} steps  {row['us_step']:7.2f} us/case-step  "
              f"compile {row['compile']:6.1f} s  {row['acc']} (worst {row['worst']:.3g})  "
              f"mem {row['mem'] / 1e6:7.3f} MB/case  {row.get('note', '')}  load "
              f"{os.getloadavg()[0]:.2f}", flush=True)

    # ---------------------------------------------------------------- numba
    kernels = {}
    if "numba" in methods or "numba-1t" in methods:
        kernels["numba"] = nm
    n = disk.n_blades
    all_threads = numba.config.NUMBA_NUM_THREADS
    for key, module in kernels.items():
        start = time.perf_counter()
        module.solve_numba(rows_all[:1], ts_np[:4] * 1e-3 + 1e-7)
        numba_compile = time.perf_counter() - start
        for b in batch_sizes:
            rb = rows_all[:b]
            variants = [("numba", all_threads)] if "numba" in methods else []
            if "numba-1t" in methods and b <= args.numba_1t_max_batch:
                variants.append(("numba-1t", 1))
            for name, threads in variants:
                numba.set_num_threads(threads)
                best, out, runs = timed(
                    lambda: module.solve_numba(rb, ts_np, rtol=NUMBA_RTOL,
                                               atol=NUMBA_RTOL * _solvers.ATOL_PER_RTOL,
                                               n_window=n_win), args.repeats, args.repeat_budget)
                xb, _, acc_, rej, status = out
                feats = nm.features_from_xb(xb, n_win)
                steps = float(np.mean(acc_ + rej))
                verdict, worst = accuracy(feats, range(b), refs)
                kept[(name, b)] = feats
                mem = ts_np.size * n * 8 + 3 * 8 + 12 * 5 * n * 8 + 2 * n * 8
                add(method=name, batch=b, s_case=best / b, steps=steps,
                    us_step=best / b / steps * 1e6, compile=numba_compile, acc=verdict,
                    worst=worst, mem=mem, note=f"{threads} thread(s), {runs} runs"
                    + ("" if not np.any(status) else f", status {np.unique(status)}"))
            numba.set_num_threads(all_threads)

    # ---------------------------------------------------------------- numba IMEX
    # At the library's own tolerances and IMEX settings (library_options: in --quick one
    # tolerance throughout, as the library row): the same algorithm, so nearly the same steps
    # (within 0.03 % on the standard case: rounding differs, archive/check_numba_imex.py).
    imex_variants = [(name, threads) for name, threads in
                     (("numba-imex", all_threads), ("numba-imex-1t", 1)) if name in methods]
    if imex_variants:
        def solve_imex(rb):
            return _numba_imex.solve_numba_imex(
                rb, ts_np, rtol=library_options.rtol, atol=library_options.atol,
                transient_rtol=imex.transient_rtol, newton_iterations=imex.newton_iterations,
                max_steps=library_options.max_steps)

        start = time.perf_counter()
        _numba_imex.solve_numba_imex(rows_all[:1], ts_np[:4] * 1e-3 + 1e-7)
        imex_compile = time.perf_counter() - start
        for b in batch_sizes:
            rb = rows_all[:b]
            for name, threads in imex_variants:
                if threads == 1 and b > args.numba_1t_max_batch:
                    continue
                numba.set_num_threads(threads)
                best, out, runs = timed(lambda: solve_imex(rb), args.repeats,
                                        args.repeat_budget)
                xb, _, acc_, rej, status = out
                feats = nm.features_from_xb(xb, n_win)
                steps = float(np.mean(acc_ + rej))
                verdict, worst = accuracy(feats, range(b), refs)
                kept[(name, b)] = feats
                # outputs (x_b, stats) + per-case work arrays: 5 state-sized vectors, the
                # 6 stages' f_E (6·5N) and f_I (6·N), 4 N-vectors, 2·6 stage coefficients,
                # the constants (15 + 4N).
                mem = (ts_np.size * n * 8 + 3 * 8 + (5 + 6) * 5 * n * 8 + 6 * n * 8
                       + 4 * n * 8 + 12 * 8 + (15 + 4 * n) * 8)
                add(method=name, batch=b, s_case=best / b, steps=steps,
                    us_step=best / b / steps * 1e6, compile=imex_compile, acc=verdict,
                    worst=worst, mem=mem, note=f"{threads} thread(s), {runs} runs"
                    + ("" if not np.any(status) else f", status {np.unique(status)}"))
        numba.set_num_threads(all_threads)

    # ---------------------------------------------------------------- plain diffrax (baseline)
    if "tsit5" in methods:
        for b in batch_sizes:
            sysb = jax.tree.map(lambda a: a[:b], system_all)
            fn = _solvers.batched(_solvers.diffrax_solve, ts, _solvers.Tsit5Options(),
                                  n_window=n_win)
            start = time.perf_counter()
            compiled = fn.lower(sysb).compile()
            compile_s = time.perf_counter() - start
            best, out, runs = timed(lambda: jax.block_until_ready(compiled(sysb)),
                                    args.repeats, args.repeat_budget)
            feats, steps, status = (np.asarray(x) for x in out)
            verdict, worst = accuracy(feats, range(b), refs)
            kept[("tsit5", b)] = feats
            add(method="tsit5", batch=b, s_case=best / b, steps=float(steps.mean()),
                us_step=best / b / steps.mean() * 1e6, compile=compile_s, acc=verdict,
                worst=worst, mem=jax_memory(compiled, b), note=f"{runs} runs"
                + ("" if not np.any(status) else f", status!=0 in {int(np.sum(status > 0))}"))

    # ---------------------------------------------------------------- bladejax.run_cases
    lib_rows = [(m, d) for m, d in (("bladejax", args.jax_devices), ("bladejax-1dev", 1))
                if m in methods]
    for b in batch_sizes:
        for name, devices in lib_rows:
            def run():
                return _solvers.run_library(disk, np.arange(b), library_options,
                                            devices=devices)

            start = time.perf_counter()
            run()  # compiles (or loads from the library's compile cache)
            first = time.perf_counter() - start
            best, out, runs = timed(run, args.repeats, args.repeat_budget)
            feats = np.asarray(out.harmonics)
            steps = np.asarray(out.num_steps, float)
            verdict, worst = accuracy(feats, range(b), refs)
            kept[(name, b)] = feats
            ndev = len(jax.local_devices()) if devices is None else devices
            add(method=name, batch=b, s_case=best / b, steps=float(steps.mean()),
                us_step=best / b / steps.mean() * 1e6, compile=first - best, acc=verdict,
                worst=worst, mem=float("nan"),
                note=f"run_cases on {ndev} device(s), {runs} runs; compile = first call − best"
                + ("" if not np.any(out.status) else
                   f", status!=0 in {int(np.sum(np.asarray(out.status) > 0))}"))

    # ---------------------------------------------------------------- scipy
    for method in ("RK45", "DOP853"):
        if method.lower() not in methods:
            continue
        k = min(args.scipy_cases, bmax)
        rtol = SCIPY_RTOL[method]
        per_case, steps, feats = [], [], []
        for c in range(k):
            start = time.perf_counter()
            xb, nfev, _ = nm.solve_scipy(rows_all[c], ts_np, method, rtol,
                                         rtol * _solvers.ATOL_PER_RTOL)
            per_case.append(time.perf_counter() - start)
            steps.append(nfev / SCIPY_STAGES[method])
            feats.append(nm.features_from_xb(xb, n_win))
        verdict, worst = accuracy(feats, range(k), refs)
        for b in batch_sizes:
            kept[(method.lower(), b)] = feats
        # Memory: tracemalloc peak of one case (same save times, a 1-period horizon).
        tracemalloc.start()
        nm.solve_scipy(rows_all[0], np.linspace(0, disk.period, ts_np.size), method, rtol,
                       rtol * _solvers.ATOL_PER_RTOL)
        mem = tracemalloc.get_traced_memory()[1]
        tracemalloc.stop()
        s_case = float(np.mean(per_case))
        for b in batch_sizes:
            add(method=method.lower(), batch=b, s_case=s_case, steps=float(np.mean(steps)),
                us_step=s_case / np.mean(steps) * 1e6, compile=0.0, acc=verdict, worst=worst,
                mem=mem, note=(f"timed on {k} case(s), 1 run each; per-case time "
                               f"extrapolated to B={b}" if b > k else f"{k} case(s), 1 run"))

    if not args.quick:  # references computed while this ran (_reference.py) count too
        cached = _reference.cached_seeds(upto=bmax)
        if set(cached) - set(refs):
            refs = dict(zip(cached, _reference.load(cached, compute=False)))
            ref_label = (f"scipy DOP853 rtol {_reference.RTOL:g} atol {_reference.ATOL:g}, "
                         f"seeds {cached}")
            print(f"accuracy re-checked against the references now cached: {ref_label}")
            for r in rows:
                if (r["method"], r["batch"]) in kept:
                    f = kept[(r["method"], r["batch"])]
                    r["acc"], r["worst"] = accuracy(f, range(len(f)), refs)
    # Ratios against the strongest baseline that ran: with the stiff default laws the numba
    # IMEX (the explicit loop is stability-limited to millions of steps per case).
    print_table(rows, baseline="numba-imex" if any(r["method"] == "numba-imex" for r in rows)
                else "numba")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(dict(rows=rows, argv=sys.argv, date=datetime.datetime.now().isoformat(),
                           reference=ref_label), fh, indent=1, default=float)


if __name__ == "__main__":
    main()
