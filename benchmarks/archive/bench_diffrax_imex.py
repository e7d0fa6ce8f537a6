"""The library's IMEX solver (KenCarp4, tenon friction implicit, a diffrax solver driven by
`diffrax.diffeqsolve`) against the hand-written loop it replaced (read from git) and against
stock `diffrax.KenCarp4` with a root finder (benchmarks/_diffrax_kencarp.py), in one run
(issue 11, point 1).

Each method solves `--batch` cases (seeds 0…B−1, the standard crack, the default laws and
tolerances rtol 3e-4 / atol 3e-7, transient rtol 1e-3) vmapped in one jitted call on one device,
timed after a compiling call (minimum of `--repeats` rounds, the methods interleaved), over a short horizon (`--transient 1
--window 1` periods: the cost per case-step does not depend on it). Accuracy, separately, at
the standard size (50 + 16 periods, 256 samples per period) on seed 0's standard crack, where
the default tolerances were calibrated: the worst harmonic error over the allowance max(0.1 %
of itself, 1e-5 of the blade's 1x) against an IMEX solve at rtol 1e-7 (transient 1e-5; an
explicit reference is out of reach at the default laws; cached in `--reference`), ≤ 1 passes.
(On a short horizon the transient's loose tolerance dominates the error, so it says nothing
about the default solve.)

    python benchmarks/bench_diffrax_imex.py [--batch 256] [--methods all] [--no-accuracy]
"""

import argparse
import os
import sys
import time
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)

import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

import bladejax as bj  # noqa: E402

sys.path.insert(0, str(Path(__file__).parent))  # archive/: _diffrax_kencarp.py
sys.path.insert(0, str(Path(__file__).parents[1]))  # benchmarks/
from _diffrax_kencarp import HANDWRITTEN_COMMIT, DiffraxIMEX, handwritten_imex  # noqa: E402

METHODS = {
    "library": ("library `bj.IMEX()`: `FrictionKenCarp4` through `diffeqsolve`",
                lambda: bj.IMEX()),
    "handwritten": (f"hand-written loop (library until {HANDWRITTEN_COMMIT})", handwritten_imex),
    "stock": ("diffrax `KenCarp4` + `DiagonalNewton` (attempt 1)", lambda: DiffraxIMEX()),
}


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--batch", type=int, default=256)
    p.add_argument("--transient", type=int, default=1)
    p.add_argument("--window", type=int, default=1)
    p.add_argument("--samples", type=int, default=128)
    p.add_argument("--no-accuracy", action="store_true")
    p.add_argument("--reference", default="/tmp/bladejax_bench_imex_reference.npz")
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--methods", default="all", help=f"comma list of {','.join(METHODS)}")
    args = p.parse_args()
    names = list(METHODS) if args.methods == "all" else args.methods.split(",")
    sizes = dict(transient_periods=args.transient, window_periods=args.window,
                 samples_per_period=args.samples)
    disk = bj.Disk()
    options = bj.SolveOptions(**sizes)
    rtol, atol = 3e-4, 3e-7  # the library's defaults for IMEX (SolveOptions' None)
    ts = jnp.asarray(options.window_times(float(disk.period)))

    standard = bj.SolveOptions()
    std_ts = jnp.asarray(standard.window_times(float(disk.period)))

    def harmonics(xb, periods):  # (M, N) → (N, 5)
        spec = np.abs(np.fft.rfft(np.asarray(xb), axis=0)) * 2 / xb.shape[0]
        return spec[np.arange(1, 6) * periods].T

    ref = None
    if not args.no_accuracy:
        if os.path.exists(args.reference):
            ref = np.load(args.reference)["harmonics"]
        else:
            t = time.perf_counter()
            ref = np.asarray(bj.simulate(disk, bj.Crack(), seed=0,
                                         solver=bj.IMEX(transient_rtol=1e-5), rtol=1e-7,
                                         atol=1e-10).harmonics)
            np.savez(args.reference, harmonics=ref)
            print(f"reference (IMEX rtol 1e-7): {time.perf_counter() - t:.0f} s")

    def make(solver, times):
        def one(seed):
            system = bj.assemble(disk, bj.Crack(), seed)
            out = solver.steady_window(system, jnp.zeros((5, disk.n_blades)), times, rtol=rtol,
                                       atol=atol, max_steps=2_000_000)
            return out.ys, out.status, out.num_accepted, out.num_steps
        return jax.jit(jax.vmap(one))

    print(f"load average {os.getloadavg()[0]:.1f}, {os.cpu_count()} cores, batch {args.batch}, "
          f"{args.transient} + {args.window} periods, {args.samples} samples/period")
    print("| method | s per batch | ms per case | vs library | accepted / attempted steps "
          "per case | µs per case-step | error/allowed | status | load |")
    print("|---|---|---|---|---|---|---|---|---|")
    seeds = jnp.arange(args.batch)
    compiled, first = {}, {}
    solvers = {name: METHODS[name][1]() for name in names}
    for name in names:  # compile every method first, then time them in interleaved rounds,
        f = make(solvers[name], ts)  # so that a change of the machine's load hits all alike
        t = time.perf_counter()
        jax.block_until_ready(f(seeds))
        compiled[name], first[name] = f, time.perf_counter() - t
    best = {name: np.inf for name in names}
    for _ in range(args.repeats):
        for name in names:
            t = time.perf_counter()
            out = jax.block_until_ready(compiled[name](seeds))
            best[name] = min(best[name], time.perf_counter() - t)
            compiled[name + "/out"] = out
    base = best[names[0]] / args.batch
    for name in names:
        label, solver = METHODS[name][0], solvers[name]
        ys, status, acc, steps = compiled[name + "/out"]
        per_case = best[name] / args.batch
        err, std_steps = float("nan"), float("nan")
        if ref is not None:
            ys0, _, _, st0 = jax.block_until_ready(make(solver, std_ts)(jnp.arange(1)))
            got = harmonics(ys0[0, :, 1], standard.window_periods)
            err = np.max(np.abs(got - ref) / np.maximum(1e-3 * ref, 1e-5 * ref[:, :1]))
            std_steps = int(st0[0])
        print(f"| {label} | {best[name]:.1f} | {per_case * 1e3:.1f} | {per_case / base:.2f}× | "
              f"{np.mean(acc):.0f} / {np.mean(steps):.0f} | "
              f"{per_case / np.mean(steps) * 1e6:.2f} | {err:.2f} | {int(np.max(status))} | "
              f"{os.getloadavg()[0]:.1f} |  (first call {first[name]:.0f} s; standard size "
              f"{std_steps} steps)", flush=True)

if __name__ == "__main__":
    main()
