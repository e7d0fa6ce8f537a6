"""Warm start: how many transient periods a cracked case needs when it starts from its seed's
uncracked steady state instead of from rest.

Criterion (the accuracy check of benchmarks/LOG.md): every blade's 1x–5x of the cracked
cases within max(0.1 % of itself, 1e-5 of that blade's 1x) of the cold start with 50 transient
periods, on a grid depths × locations × seeds (standard case: 16-period window, 256 samples per
period, default IMEX solver).

    python benchmarks/warm_start.py --periods 0,2,5,10,20
    python benchmarks/warm_start.py --depths-mm 0.5,1.0,1.5 --locations-mm 35,65,85 --seeds 0,1,2
"""

import argparse
import os
import time

import numpy as np


def _floats(text):
    return [float(v) for v in text.split(",")]


def main():
    p = argparse.ArgumentParser(description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--periods", default="0,2,5,10,20")
    p.add_argument("--depths-mm", type=_floats, default=[0.5, 1.0, 1.5])
    p.add_argument("--locations-mm", type=_floats, default=[35.0, 65.0, 85.0])
    p.add_argument("--seeds", default="0,1")
    p.add_argument("--cold", type=int, default=50)
    p.add_argument("--window", type=int, default=16)
    p.add_argument("--samples", type=int, default=256)
    p.add_argument("--chunk", type=int, default=64)
    args = p.parse_args()

    import jax

    jax.config.update("jax_enable_x64", True)
    import bladejax as bj

    grid = dict(depths=np.array(args.depths_mm) * 1e-3,
                locations=np.array(args.locations_mm) * 1e-3,
                seeds=[int(s) for s in args.seeds.split(",")],
                window_periods=args.window, samples_per_period=args.samples,
                run=bj.Run(chunk_size=args.chunk, progress=False))
    disk = bj.Disk()
    print(f"warm start study {time.strftime('%Y-%m-%d %H:%M:%S')}; {len(jax.local_devices())} "
          f"devices; grid {args.depths_mm} mm x {args.locations_mm} mm x seeds {grid['seeds']};"
          f" cold {args.cold} periods; load {os.getloadavg()}", flush=True)
    start = time.perf_counter()
    cold = bj.sweep(disk, transient_periods=args.cold, **grid)
    print(f"cold {args.cold}: {time.perf_counter() - start:.1f} s (with compile), "
          f"status {np.unique(np.asarray(cold.status))}", flush=True)
    def worst(warm, name, per_1x):
        a, b = np.asarray(getattr(warm, name)), np.asarray(getattr(cold, name))
        allowed = 1e-3 * np.abs(b)
        if per_1x:  # (…, N, k): or 1e-5 of that blade's 1x (of the blade or of the tenon)
            one_x = np.asarray(cold.tenon_harmonics if "tenon" in name else cold.harmonics)
            allowed = np.maximum(allowed, 1e-5 * np.abs(one_x[..., :1]))
        return (np.abs(a - b) / allowed).reshape(b.shape[:3] + (-1,)).max(axis=-1)

    steps = float(np.mean(np.asarray(cold.num_steps)))
    print(f"cold cracked cases: {steps:.0f} accepted steps per case")
    print("\n| warm transient periods | worst error / allowed: harmonics | amplitude | tenon "
          "harmonics | spectrum | cases failing (any) | worst case (depth mm, location mm, seed) | "
          "detected / located_by_1x same | accepted steps per cracked case (cold) | "
          "sweep s (with compile) | load |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for k in [int(v) for v in args.periods.split(",")]:
        start = time.perf_counter()
        warm = bj.sweep(disk, transient_periods=args.cold, warm_start=k, **grid)
        dt = time.perf_counter() - start
        np.testing.assert_array_equal(np.asarray(warm.reference.harmonics),
                                      np.asarray(cold.reference.harmonics))
        h, a, t = (worst(warm, "harmonics", True), worst(warm, "amplitude", False),
                   worst(warm, "tenon_harmonics", True))
        sp = worst(warm, "spectrum", True)
        per_case = np.maximum(np.maximum(np.maximum(h, a), t), sp)
        i, j, s = np.unravel_index(np.argmax(per_case), per_case.shape)
        same = (np.array_equal(warm.detected, cold.detected)
                and np.array_equal(warm.located_by_1x, cold.located_by_1x))
        print(f"| {k} | {h.max():.3g} | {a.max():.3g} | {t.max():.3g} | {sp.max():.3g} | "
              f"{int((per_case > 1).sum())} of {per_case.size} "
              f"| ({args.depths_mm[i]}, {args.locations_mm[j]}, {grid['seeds'][s]}) | {same} | "
              f"{np.mean(np.asarray(warm.num_steps)):.0f} ({steps:.0f}) | "
              f"{dt:.1f} | {os.getloadavg()[0]:.1f} |", flush=True)


if __name__ == "__main__":
    main()
