"""Residual evaluations per point and points per second of `frequency_response` (issue 26).

First one curve (`frequency_response`), with and without the stability of every point (Hill's
method on the gap laws, the monodromy matrix with friction: `attrs["stability"]`);
then `--batches` curves at once (`frequency_responses`: mistuning seeds 0 … B−1, every step
one vmapped corrector call over the curves), against the same B curves traced one after
another with `frequency_response` (the alternative a user has), for B of `--serial` or fewer.
Each configuration is traced once to compile (a 3-point budget), then timed once with the
full budget. The machine's load (`os.getloadavg`) is printed with every row: the 2 cores are
shared, so only rows of one run are compared.

    python benchmarks/bench_response.py --laws soft --blades 4 --harmonics 5 \
        --samples 128 --range 250,320 [--crack] [--max-points 150] [--batches 1,16,64]
    python benchmarks/bench_response.py --laws default --blades 12 --harmonics 10 \
        --samples 4096 --range 200,330 --max-points 60 --max-iterations 30 \
        --target-iterations 10 --no-stability --batches 1,4 --serial 4

`--laws soft` is tests/helpers.SOFT (tenon slip velocity 1e-3 m/s, Jenkins exponent 50;
at `--samples 128` its residual is a staircase near 260 Hz, where the curve stops; 512 passes);
`--laws default` the Disk() defaults (slip velocity 2e-5 m/s, Jenkins exponent 400), which
need M = 4096 (docs/harmonic_balance.md) and a first point through the regularisation
continuation (minutes per point on 2 shared cores); `--laws gaps` the folding case of
tests/test_response.py (3 blades or more, gaps closing on the tenon mode, no friction).
"""

import argparse
import os
import time

import jax

jax.config.update("jax_enable_x64", True)

import numpy as np  # noqa: E402

import bladejax as bj  # noqa: E402

LAWS = {
    "soft": dict(tenon_law=bj.MacroslipFriction(slip_velocity=1e-3),
                 shroud_law=bj.JenkinsElement(exponent=50.0)),
    "default": {},
    "gaps": dict(tenon_friction=0.0, shroud_stiffness=0.0, force_amplitude=20.0,
                 tenon_damping=1.0, gap_law=bj.UnilateralSpring(smoothing=1e-6)),
}


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--laws", choices=sorted(LAWS), default="soft")
    p.add_argument("--blades", type=int, default=4)
    p.add_argument("--harmonics", type=int, default=5)
    p.add_argument("--samples", type=int, default=128)
    p.add_argument("--range", default="250,320", help="excitation Hz, start,end")
    p.add_argument("--max-points", type=int, default=150)
    p.add_argument("--crack", action="store_true", help="1.3 mm at 65 mm in blade 0")
    p.add_argument("--batches", default="1,16,64", help="curves traced at once, comma list")
    p.add_argument("--serial", type=int, default=16,
                   help="time the one-after-another alternative up to this many curves")
    p.add_argument("--max-iterations", type=int, default=10,
                   help="corrector evaluations per attempt (30 at the default laws)")
    p.add_argument("--target-iterations", type=int, default=4,
                   help="evaluations the step control aims at (10 at the default laws)")
    p.add_argument("--no-stability", action="store_true",
                   help="skip the row with the stability of every point")
    p.add_argument("--batches-only", action="store_true",
                   help="skip the single-curve rows (and their compile) before the batches")
    args = p.parse_args()
    disk = bj.Disk(n_blades=args.blades, **LAWS[args.laws])
    crack = bj.Crack(blade=0, depth=1.3e-3, location=0.065) if args.crack else None
    continuation = (500.0, 158.0, 50.0, 15.8, 5.0, 1.58) if args.laws == "default" else (5.0, 1.58)
    hb = bj.HarmonicBalance(harmonics=args.harmonics, samples_per_period=args.samples,
                            slider_substeps=4 if args.laws == "soft" else 1,
                            continuation=continuation, truncation_check=False)
    span = tuple(float(v) for v in args.range.split(","))
    kwargs = dict(seed=0, frequency_range=span, solver=hb, max_iterations=args.max_iterations,
                  target_iterations=args.target_iterations)
    single = () if args.batches_only else (False,) if args.no_stability else (True, False)
    t = time.perf_counter()
    bj.frequency_response(disk, crack, max_points=3, **kwargs)
    print(f"compile + 3 points: {time.perf_counter() - t:.1f} s (load {os.getloadavg()[0]:.1f})")
    print("| laws | blades | H | M | stability | points | stop | evaluations/point (after the "
          "first) | first point evaluations | s | points/s | folds | unstable | load |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    for stability in single:
        t = time.perf_counter()
        r = bj.frequency_response(disk, crack, max_points=args.max_points, stability=stability,
                                  **kwargs)
        s = time.perf_counter() - t
        print(f"| {args.laws} | {args.blades} | {args.harmonics} | {args.samples} | "
              f"{r.attrs['stability']} | {r.n_points} | {r.stop} | {r.evaluations[1:].mean():.2f} | "
              f"{int(r.evaluations[0])} | {s:.1f} | {r.n_points / s:.2f} | "
              f"{np.round(r.frequency_hz[r.fold], 2).tolist()} | "
              f"{int((~r.stable).sum()) if stability else '-'} | {os.getloadavg()[0]:.1f} |")
    batch_kwargs = dict(frequency_range=span, solver=hb, stability=False,
                        max_iterations=args.max_iterations,
                        target_iterations=args.target_iterations)
    print("\n| curves | traced | points (all curves) | stops | s | points/s | s per curve | "
          "one after another: s, points/s | faster | load |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for b in (int(v) for v in args.batches.split(",")):
        cases = [(crack, q) for q in range(b)]
        bj.frequency_responses(disk, cases, max_points=3, **batch_kwargs)  # compile
        t = time.perf_counter()
        rs = bj.frequency_responses(disk, cases, max_points=args.max_points, **batch_kwargs)
        s = time.perf_counter() - t
        points = sum(r.n_points for r in rs)
        stops = {}
        for r in rs:
            stops[r.stop] = stops.get(r.stop, 0) + 1
        serial, ratio = "-", "-"
        if b <= args.serial:
            t = time.perf_counter()
            one = [bj.frequency_response(disk, c, seed=q, max_points=args.max_points,
                                         **batch_kwargs) for c, q in cases]
            s1 = time.perf_counter() - t
            serial = f"{s1:.1f}, {sum(r.n_points for r in one) / s1:.1f}"
            ratio = f"{s1 / s:.2f}x"
        print(f"| {b} | at once | {points} | {stops} | {s:.1f} | {points / s:.1f} | "
              f"{s / b:.2f} | {serial} | {ratio} | {os.getloadavg()[0]:.1f} |")


if __name__ == "__main__":
    main()
