"""Time per case of the harmonic balance against the default time integration (issue 13).

Both through `bladejax.run_cases` (the engine of `sweep`), the same B cases (crack in blade 0,
depths 0 … 1.8 mm at l_c = 65 mm, seeds 0 … B−1) as one chunk, on the local devices. Each row is
compiled by a first call, then timed once (`block_until_ready` is implied: run_cases returns
numpy arrays). The machine's load (`os.getloadavg`) is printed with every timing: the 2 cores
are shared, so only rows of one run, at a similar load, are compared.

    python benchmarks/bench_hb.py --batch 4 --harmonics 10,20,30 --blades 12,24,48 \
        [--hb-blades-harmonics 20] [--no-imex]

The harmonic balance rows use the defaults of `HarmonicBalance` but for `harmonics` (since
2026-12-17: M = 4096, the continuation to the default laws, and the truncation check, whose
status 6 counts as not converged in the "converged" column: "ok" is status 0).
"""

import argparse
import os
import sys
import time

import jax

jax.config.update("jax_enable_x64", True)

import numpy as np  # noqa: E402

import bladejax as bj  # noqa: E402


def cases(batch):
    depths = np.linspace(0.0, 1.8e-3, batch)
    return dict(depths=depths, locations=np.full(batch, 0.065), seeds=np.arange(batch),
                blades=np.zeros(batch, int))


def timed(disk, options, batch):
    t = time.perf_counter()
    bj.run_cases(disk, **cases(batch), options=options,
                 run=bj.Run(chunk_size=batch, progress=False))
    first = time.perf_counter() - t
    load = os.getloadavg()[0]
    t = time.perf_counter()
    feats = bj.run_cases(disk, **cases(batch), options=options,
                         run=bj.Run(chunk_size=batch, progress=False))
    run = time.perf_counter() - t
    return dict(s_per_case=run / batch, compile_s=first - run, load=load,
                steps=float(np.mean(feats.num_steps)),
                ok=int(np.sum(feats.status == 0)), n=batch)


def row(label, n_blades, r):
    print(f"| {label} | {n_blades} | {r['n']} | {r['s_per_case']:.3g} | {r['steps']:.0f} | "
          f"{r['ok']}/{r['n']} | {r['compile_s']:.0f} | {r['load']:.1f} |", flush=True)


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--batch", type=int, default=4)
    p.add_argument("--harmonics", default="10,20,30")
    p.add_argument("--blades", default="12,24,48")
    p.add_argument("--hb-blades-harmonics", type=int, default=20,
                   help="harmonics of the rows that vary the number of blades")
    p.add_argument("--no-imex", action="store_true")
    args = p.parse_args()
    print(f"devices: {jax.local_devices()}; python {sys.version.split()[0]}, jax {jax.__version__}")
    print("| method | blades | B | s/case | steps or Newton iterations / case | converged | "
          "compile s | load (1 min) |")
    print("|---|---|---|---|---|---|---|---|")
    disk = bj.Disk()
    imex = None
    if not args.no_imex:
        imex = timed(disk, bj.SolveOptions(), args.batch)
        row("IMEX (default time integration)", 12, imex)
    for h in map(int, args.harmonics.split(",")):
        r = timed(disk, bj.SolveOptions(solver=bj.HarmonicBalance(harmonics=h)), args.batch)
        row(f"HarmonicBalance(harmonics={h})", 12, r)
        if imex is not None:
            print(f"|  ↳ time integration / harmonic balance per case: "
                  f"{imex['s_per_case'] / r['s_per_case']:.3g} | | | | | | | |", flush=True)
    for n in (map(int, args.blades.split(",")) if args.blades else ()):  # "" = none
        if n == 12 and str(args.hb_blades_harmonics) in args.harmonics.split(","):
            continue
        r = timed(bj.Disk(n_blades=n),
                  bj.SolveOptions(solver=bj.HarmonicBalance(harmonics=args.hb_blades_harmonics)),
                  args.batch)
        row(f"HarmonicBalance(harmonics={args.hb_blades_harmonics})", n, r)


if __name__ == "__main__":
    main()
