"""The library's hand-written IMEX loop against the same KenCarp4 method driven by
`diffrax.diffeqsolve` (benchmarks/_diffrax_kencarp.py), in one run (issue 11).

Each method solves `--batch` cases (seeds 0…B−1, the standard crack) vmapped in one jitted call,
timed on the second call; accuracy is the worst harmonic error of seed 0 over the allowance
max(0.1 % of itself, 1e-5 of the blade's 1x) against an rtol-1e-10 Dopri8 solve (≤ 1 passes).

    python benchmarks/bench_diffrax_imex.py [--batch 16] [--full]
"""

import argparse
import os
import sys
import time
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)

import diffrax as dfx  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

import bladejax as bj  # noqa: E402

sys.path.insert(0, str(Path(__file__).parent))
from _diffrax_kencarp import DiffraxIMEX  # noqa: E402


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--batch", type=int, default=16)
    p.add_argument("--full", action="store_true", help="standard size (50 + 16 periods, 256)")
    args = p.parse_args()
    sizes = (dict(transient_periods=50, window_periods=16, samples_per_period=256) if args.full
             else dict(transient_periods=10, window_periods=4, samples_per_period=128))
    disk = bj.Disk()
    ts = jnp.asarray(bj.SolveOptions(**sizes).window_times(float(disk.period)))
    ref = np.asarray(bj.simulate(disk, bj.Crack(), seed=0, solver=dfx.Dopri8(), rtol=1e-10,
                                 atol=1e-13, **sizes).harmonics)
    allowed = np.maximum(1e-3 * ref, 1e-5 * ref[:, :1])

    def make(solver):
        def one(seed):
            system = bj.assemble(disk, bj.Crack(), seed)
            out = solver.steady_window(system, jnp.zeros((5, disk.n_blades)), ts, rtol=1e-3,
                                       atol=1e-6, max_steps=2_000_000)
            return out.ys, out.status, out.num_steps
        return jax.jit(jax.vmap(one))

    def harmonics(ys):
        xb = np.asarray(ys)[:, 1]
        spec = np.abs(np.fft.rfft(xb, axis=0)) * 2 / xb.shape[0]
        return spec[np.arange(1, 6) * sizes["window_periods"]].T

    print(f"load average {os.getloadavg()[0]:.1f}, {os.cpu_count()} cores, batch {args.batch}")
    print("| method | ms per case | steps per case | µs per case-step | error/allowed | status |")
    print("|---|---|---|---|---|---|")
    base = None
    for name, solver in [("hand-written IMEX (library)", bj.IMEX()),
                         ("diffrax KenCarp4 + DiagonalNewton", DiffraxIMEX()),
                         ("  + ForwardMode adjoint", DiffraxIMEX(forward_mode=True)),
                         ("  + root_find_max_steps=3", DiffraxIMEX(forward_mode=True,
                                                                   root_find_max_steps=3))]:
        f = make(solver)
        seeds = jnp.arange(args.batch)
        jax.block_until_ready(f(seeds))
        t = time.perf_counter()
        ys, status, steps = jax.block_until_ready(f(seeds))
        per_case = (time.perf_counter() - t) / args.batch
        base = per_case if base is None else base
        err = np.max(np.abs(harmonics(ys[0]) - ref) / allowed)
        print(f"| {name} | {per_case * 1e3:.0f} ({per_case / base:.2f}×) | "
              f"{np.mean(steps):.0f} | {per_case / np.mean(steps) * 1e6:.1f} | {err:.2f} | "
              f"{int(np.max(status))} |", flush=True)


if __name__ == "__main__":
    main()
