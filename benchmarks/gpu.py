"""GPU benchmark of the standard case of issue 5 (one prepared script; also runs on a CPU).

Times bladejax on large batches (default 1k, 10k, 100k cases) through its public API:
`bladejax.run_cases` with `run=Run(chunk_size=--chunk)` (one jitted, vmapped solve per chunk, the last
padded, split over the local devices), default SolveOptions (`imex`: bladejax.IMEX) or the
library's explicit route `SolveOptions(solver=diffrax.Tsit5())` at its default tolerances
(`tsit5`). Prints cases per second and the table of bench_cpu.py. The numba DP5 loop (all CPU
threads of the host) is timed on --numba-cases cases and its per-case time is extrapolated, as
the CPU baseline of the ratios.

    python benchmarks/gpu.py                                  # on the GPU machine
    python benchmarks/gpu.py --batch-sizes 8,16 --chunk 8     # CPU smoke test
    python benchmarks/gpu.py --quick                          # tiny horizon smoke test

Accuracy is checked on the seeds with a cached reference (benchmarks/.cache; carry it along to
the device machine), as in bench_cpu.py. --budget-s skips a batch size whose projected time
(from the previous one) would overrun the budget. Memory per case is not measured (XLA's memory
analysis of the chunk program is not part of the public API).
"""

import argparse
import datetime
import json
import os
import subprocess
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)

import bladejax  # noqa: E402  (first: on a CPU it exposes every core as a jax device)
import diffrax  # noqa: E402
import jax  # noqa: E402

jax.config.update("jax_enable_x64", True)
import numba  # noqa: E402
import numpy as np  # noqa: E402

import _numpy_model as nm  # noqa: E402
import _reference  # noqa: E402
import _solvers  # noqa: E402
from _table import print_table  # noqa: E402

METHODS = {"imex": {}, "tsit5": {"solver": diffrax.Tsit5()}}  # SolveOptions keywords


def parse():
    p = argparse.ArgumentParser(description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--batch-sizes", default="1000,10000,100000")
    p.add_argument("--chunk", type=int, default=16384, help="cases per jitted call")
    p.add_argument("--methods", default="imex,tsit5,numba")
    p.add_argument("--numba-cases", type=int, default=256)
    p.add_argument("--quick", action="store_true",
                   help="2 periods transient + 2 window (smoke test; no reference check)")
    p.add_argument("--budget-s", type=float, default=480.0)
    p.add_argument("--json", default=None)
    return p.parse_args()


def device_info():
    info = f"jax {jax.__version__}, devices {jax.devices()}"
    try:
        smi = subprocess.run(["nvidia-smi", "--query-gpu=name,memory.total,driver_version",
                              "--format=csv,noheader"], capture_output=True, text=True,
                             timeout=20)
        if smi.returncode == 0:
            info += f"; nvidia-smi: {smi.stdout.strip()}"
    except (OSError, subprocess.SubprocessError):
        pass
    return info


def main():
    args = parse()
    start_all = time.perf_counter()
    disk = bladejax.Disk()
    n_tr, n_win = (2, 2) if args.quick else (nm.N_TRANSIENT, nm.N_WINDOW)
    ts_np = nm.standard_times(disk.period, n_tr, n_win)
    batch_sizes = [int(b) for b in args.batch_sizes.split(",")]
    methods = args.methods.split(",")
    bmax = max(batch_sizes)
    _, rows_all = nm.cases(np.arange(min(bmax, args.numba_cases)), disk)

    if args.quick:
        refs, ref_label = {}, "none (quick)"
    else:
        cached = _reference.cached_seeds(upto=min(bmax, 64))
        refs = dict(zip(cached, _reference.load(cached, compute=False))) if cached else {}
        ref_label = f"cached DOP853 seeds {cached}" if cached else "none cached"
    print("bladejax GPU benchmark", datetime.datetime.now().isoformat(timespec="seconds"))
    print(device_info())
    print(f"case: {n_tr} + {n_win} periods, {ts_np.size} samples; chunk {args.chunk}; "
          f"reference: {ref_label}", flush=True)

    rows = []

    def add(**row):
        rows.append(row)
        print(f"  {row['method']:6s} B={row['batch']:<7d} {row['s_case'] * 1e3:9.3f} ms/case "
              f"{1 / row['s_case']:10.1f} cases/s  {row['steps']:8.0f} steps  "
              f"{row['us_step']:8.4f} us/case-step  {row['acc']} ({row['worst']:.3g})  "
              f"{row.get('note', '')}", flush=True)

    def accuracy(feats):
        res = [nm.check_features(feats[s], refs[s]) for s in refs if s < len(feats)]
        if not res:
            return "n/a", float("nan")
        return ("PASS" if all(r[0] for r in res) else "FAIL"), max(r[1] for r in res)

    if "numba" in methods:
        k = min(args.numba_cases, bmax)
        nm.solve_numba(rows_all[:1], ts_np[:4] * 1e-3 + 1e-7)
        t0 = time.perf_counter()
        xb, _, acc_, rej, status = nm.solve_numba(rows_all[:k], ts_np, rtol=1e-3, atol=1e-6,
                                                  n_window=n_win)
        dt = time.perf_counter() - t0
        verdict, worst = accuracy(nm.features_from_xb(xb, n_win))
        steps = float(np.mean(acc_ + rej))
        for b in batch_sizes:
            add(method="numba", batch=b, s_case=dt / k, steps=steps, us_step=dt / k / steps * 1e6,
                compile=0.0, acc=verdict, worst=worst, mem=ts_np.size * disk.n_blades * 8,
                note=f"{numba.config.NUMBA_NUM_THREADS} CPU threads, timed on {k} cases, "
                     "extrapolated", per_case_independent=True)

    for name in [m for m in methods if m in METHODS]:
        kw = METHODS[name]
        if args.quick and name == "imex":  # an undecayed 2-period transient: one tolerance
            kw = {"solver": bladejax.IMEX(transient_rtol=1e-3)}
        options = _solvers.standard_options(n_tr, n_win, **kw)
        compiled = set()
        per_case = None
        for b in batch_sizes:
            chunk = min(args.chunk, b)
            left = args.budget_s - (time.perf_counter() - start_all)
            n_chunks = -(-b // chunk)
            if per_case is not None and per_case * n_chunks * chunk > left:
                print(f"  {name:6s} B={b}: skipped, projected {per_case * n_chunks * chunk:.0f} s "
                      f"> {left:.0f} s left of --budget-s", flush=True)
                continue
            compile_s = 0.0
            if chunk not in compiled:  # compile (small sizes: also first-call overheads)
                t0 = time.perf_counter()
                _solvers.run_library(disk, np.arange(chunk), options, chunk_size=chunk)
                compile_s = time.perf_counter() - t0
                compiled.add(chunk)
            t0 = time.perf_counter()
            out = _solvers.run_library(disk, np.arange(b), options, chunk_size=chunk)
            dt = time.perf_counter() - t0
            per_case = dt / (n_chunks * chunk)  # cost per computed case, padding included
            steps, status = np.asarray(out.num_steps), np.asarray(out.status)
            verdict, worst = accuracy(np.asarray(out.harmonics))
            bad = int(np.sum(status != 0))
            add(method=name, batch=b, s_case=dt / b, steps=float(steps.mean()),
                us_step=dt / b / steps.mean() * 1e6, compile=compile_s, acc=verdict, worst=worst,
                mem=float("nan"), note=f"{n_chunks} chunk(s) of {chunk}, {dt:.1f} s; accepted "
                "steps; compile = first chunk-size call" + (f", {bad} cases status != 0" if bad
                                                            else ""))
    print_table(rows)
    print(f"\ntotal {time.perf_counter() - start_all:.0f} s")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(dict(rows=rows, argv=sys.argv, device=device_info()), fh, indent=1,
                      default=float)


if __name__ == "__main__":
    main()
