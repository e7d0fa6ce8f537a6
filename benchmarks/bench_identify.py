"""Seconds per identification (issue 27), beside the one-time precompute of its surrogate.

    python benchmarks/bench_identify.py [--sweep FOLDER/surrogate_sweep.nc] [--repeats 20]

The precompute is the surrogate's sweep (n_seeds × n_nodes time integrations) and its fit. With
`--sweep` (the file of `sweeps/identify_data.py`: `crack_surrogate`'s defaults, 96 seeds × 10
nodes at the default SolveOptions) the sweep's cost is not rerun: its cases are counted and
the seconds per case of the same sweep are measured on `--cases` of its cases here (default
8, one chunk, compiled first). Without it, a small surrogate (4 + 3 small-loss nodes × 39
seeds, the fewest the default full error model takes, at 6 + 2 periods of 64 samples) is
solved and timed whole. Each identification is compiled by a first call, then timed
`--repeats` times (median): `identify_crack` at the default 40 × 40 grid and at 20 × 20, and
`identify_mistuning`. The load (`os.getloadavg`) is printed beside the numbers: the 2 cores
are shared, so only rows of one run are compared.
"""

import argparse
import os
import time

import jax

jax.config.update("jax_enable_x64", True)
import numpy as np  # noqa: E402

import bladejax as bj  # noqa: E402

SMALL = dict(transient_periods=6, window_periods=2, samples_per_period=64)


def load():
    return "load %.1f" % os.getloadavg()[0]


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--sweep")
    p.add_argument("--repeats", type=int, default=20)
    p.add_argument("--cases", type=int, default=8)
    args = p.parse_args()
    disk = bj.Disk()
    rows = []
    if args.sweep:
        result = bj.load(args.sweep)
        n_cases = result.seeds.size * (1 + result.depths.size)
        cases = dict(depths=np.full(args.cases, result.depths[-1]),
                     locations=np.full(args.cases, result.locations[0]),
                     seeds=np.arange(args.cases), blades=np.zeros(args.cases, int))
        bj.run_cases(disk, **cases, options=result.options,
                     run=bj.Run(chunk_size=args.cases, progress=False))  # compile
        t = time.perf_counter()
        bj.run_cases(disk, **cases, options=result.options,
                     run=bj.Run(chunk_size=args.cases, progress=False))
        per_case = (time.perf_counter() - t) / args.cases
        rows.append(("precompute: sweep (estimated from per-case time)", n_cases * per_case,
                     f"{n_cases} cases x {per_case:.3g} s, {load()}"))
        t = time.perf_counter()
        s = bj.fit_surrogate(result)
        rows.append(("precompute: fit_surrogate", time.perf_counter() - t, load()))
    else:
        t = time.perf_counter()
        s = bj.crack_surrogate(disk, n_nodes=4, n_seeds=39,
                               run=bj.Run(chunk_size=4, progress=False),
                               **SMALL)
        rows.append(("precompute: crack_surrogate (273 small cases, with compile)",
                     time.perf_counter() - t, load()))
    dk = 0.01 * np.random.default_rng(0).normal(size=disk.n_blades)
    base = np.asarray(s.predict(0, 0.0, dk))
    cur = np.asarray(s.predict(5, 0.5 * s.max_flexibility, dk))
    base, cur = (base[0], base[1:].T), (cur[0], cur[1:].T)
    for name, call in (
            ("identify_crack, grid 40 x 40", lambda: bj.identify_crack(disk, base, cur,
                                                                      surrogate=s)),
            ("identify_crack, grid 20 x 20", lambda: bj.identify_crack(
                disk, base, cur, surrogate=s, grid=(20, 20))),
            ("identify_mistuning", lambda: bj.identify_mistuning(disk, base, surrogate=s))):
        t = time.perf_counter()
        call()
        first = time.perf_counter() - t
        times = []
        for _ in range(args.repeats):
            t = time.perf_counter()
            call()
            times.append(time.perf_counter() - t)
        rows.append((name, float(np.median(times)), f"first call (compile) {first:.1f} s, "
                     f"{load()}"))
    print("\n| step | seconds | notes |\n|---|---|---|")
    ident = rows[-3][1]
    for name, sec, note in rows:
        print(f"| {name} | {sec:.4g} | {note}; {sec / ident:.3g}x one identification |")


if __name__ == "__main__":
    main()
