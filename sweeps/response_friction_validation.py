"""Points of forced-response curves on disks with friction against the time integration
started on the branch (issue 26, item 7), and their stability (the monodromy matrix).

For each disk: a curve of `--points` points (the SOFT laws of tests/helpers.py, H =
`--harmonics` (5), M = `--samples` (512), stability by the monodromy matrix), then at `--checks` points spread along it a plain
IMEX integration (rtol 1e-7) of `--periods` periods from the point's own state (x, ẋ from the
coefficients, the slider by the harmonic balance's march): the 1x of every trunk over its last
period against the curve's (complex), in units of the accuracy allowance (0.1 % of |X|), and
how the state's change from one period to the next decays (its ratio per period over the last
ten periods, against the largest |μ| of the point).

    PYTHONPATH=src python sweeps/response_friction_validation.py [--disk table1|steel24]
        [--harmonics 5] [--samples 512] [--points 40] [--checks 3] [--periods 40]
"""

import argparse
import sys
import time
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)

import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

import bladejax as bj  # noqa: E402
from bladejax._solvers._fourier import project  # noqa: E402
from bladejax._solvers._integrators import integrate_stats  # noqa: E402
from bladejax._studies import _response  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from helpers import SOFT  # noqa: E402

DISKS = {
    "table1": dict(n_blades=4, **SOFT),
    "steel24": dict(n_blades=24, youngs_modulus=2.0e11, density=7850.0, poisson_ratio=0.3,
                    **SOFT),
}
SEEDS = {"table1": 0, "steel24": 3}


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--disk", choices=sorted(DISKS), default="table1")
    p.add_argument("--points", type=int, default=40)
    p.add_argument("--checks", type=int, default=3)
    p.add_argument("--periods", type=int, default=40)
    p.add_argument("--harmonics", type=int, default=5)
    p.add_argument("--samples", type=int, default=512, help="AFT samples per period M")
    p.add_argument("--range", default="250,320", help="excitation Hz, start,end")
    args = p.parse_args()
    if args.periods < 3:
        p.error(f"--periods {args.periods}: allowed 3 or more (the decay needs two changes)")
    disk = bj.Disk(**DISKS[args.disk])
    seed = SEEDS[args.disk]
    hb = bj.HarmonicBalance(harmonics=args.harmonics, samples_per_period=args.samples,
                            slider_substeps=4,
                            continuation=(5.0, 1.58), truncation_check=False)
    span = tuple(float(v) for v in args.range.split(","))
    t = time.perf_counter()
    curve = bj.frequency_response(disk, seed=seed, frequency_range=span, solver=hb,
                                  max_points=args.points)
    print(f"{args.disk}: {curve.n_points} points to {curve.frequency_hz[-1]:.2f} Hz, stop "
          f"{curve.stop!r}, stability {curve.attrs['stability']}, {time.perf_counter() - t:.1f} s;"
          f" largest |mu| {np.abs(curve.multipliers[:, 0]).min():.4f}-"
          f"{np.abs(curve.multipliers[:, 0]).max():.4f}, {int((~curve.stable).sum())} unstable",
          flush=True)
    sweep = _response._lane_sweep(disk, bj.Crack(blade=0, depth=0.0, location=0.0), seed,
                                  follows_speed=False)
    periods, spp = args.periods, 256

    @jax.jit
    def integrate(c, w):
        system, _, ys = _response._orbit(sweep, hb, c, w)
        period = 2 * jnp.pi / w
        ts = period * jnp.arange(1, periods * spp + 1) / spp
        sol = integrate_stats(system, ys[0], 0.0, periods * period, ts, rtol=1e-7,
                              atol=1e-10, max_steps=20_000_000)
        return sol.ys, sol.status, sol.num_steps, ys[0]

    for p in np.linspace(1, curve.n_points - 1, args.checks).astype(int):
        t = time.perf_counter()
        ys, status, steps, y0 = integrate(jnp.asarray(curve.coefficients[p]),
                                          jnp.asarray(curve.frequency[p]))
        ys = np.asarray(ys)  # (periods·spp, 5, N): t = jT/spp, j = 1 …
        # The last period's samples at t = (P − 1)T + jT/spp, j = 0 … spp − 1.
        last = ys[(periods - 1) * spp - 1:periods * spp - 1, 1]
        c = np.asarray(project(jnp.asarray(last), 1))  # every trunk's [a0, a1, b1] (m)
        one_x = c[:, 1] - 1j * c[:, 2]  # complex 1x, x_b ≈ Re(X e^{iωt})
        got = curve.blade_1x[p]
        err = np.abs(one_x - got) / (1e-3 * np.abs(got))
        err_largest = np.abs(one_x - got).max() / (1e-3 * np.abs(got).max())
        ends = ys[spp - 1::spp, :2]  # the state at every period's end
        change = np.abs(np.diff(ends, axis=0)).max(axis=(1, 2))
        n_decay = min(10, change.size - 1)  # the periods the decay ratio is taken over
        print(f"  point {p:3d} {curve.frequency_hz[p]:8.3f} Hz stable {bool(curve.stable[p])}"
              f" |mu| {np.abs(curve.multipliers[p, 0]):.4f}: {periods} periods, status "
              f"{int(status)}, {int(steps)} steps; 1x of the last period against the curve's: "
              f"max {err.max():.3f} allowances (blade {int(err.argmax())}; "
              f"{err_largest:.3f} of the largest blade's), largest |1x| "
              f"{np.abs(got).max() * 1e3:.4f} mm; change per period {change[0]:.2e} m (first) "
              f"→ {change[-1]:.2e} (last), ratio per period over the last {n_decay} "
              f"{(change[-1] / change[-1 - n_decay]) ** (1 / n_decay):.3f}; "
              f"{time.perf_counter() - t:.1f} s",
              flush=True)


if __name__ == "__main__":
    main()
