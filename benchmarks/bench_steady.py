"""Cost of a steady state: `PeriodicIMEX` beside the plain `IMEX` transient (the default,
50 + 16 periods), on the public path (`run_cases`, default laws, options and devices), in
one run.

Cases: the standard crack (blade 0, 1.3 mm at 65 mm) over mistuning seeds 0…B−1, cold (from
rest); then warm (a `sweep` with `warm_start=50`: each cracked case from its seed's uncracked
orbit). Prints steps and seconds per case (the second call of each, compiled), and the
period-map iterations' share.

    python benchmarks/bench_steady.py [--batch 32] [--batch 256]
"""

import argparse
import os
import time

import jax

jax.config.update("jax_enable_x64", True)

import numpy as np  # noqa: E402

import bladejax as bj  # noqa: E402
from bladejax._engine._batch import run_cases  # noqa: E402

DISK = bj.Disk()


def timed(fn):
    fn()  # compile (and the persistent cache)
    start = time.perf_counter()
    out = fn()
    return out, time.perf_counter() - start


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--batch", type=int, action="append")
    args = parser.parse_args()
    for batch in args.batch or [32]:
        seeds = np.arange(batch)
        cases = dict(depths=np.full(batch, 1.3e-3), locations=np.full(batch, 0.065),
                     seeds=seeds, blades=np.zeros(batch, int))
        print(f"batch {batch} (standard crack, seeds 0-{batch - 1}), load {os.getloadavg()}")
        rows = {}
        for label, options in (("PeriodicIMEX cold", bj.SolveOptions(solver=bj.PeriodicIMEX())),
                               ("IMEX 50+16 cold", bj.SolveOptions(solver=bj.IMEX()))):
            f, seconds = timed(lambda: run_cases(DISK, **cases, options=options,
                                                 run=bj.Run(chunk_size=batch, progress=False)))
            rows[label] = (f, seconds)
            steps = np.asarray(f.num_steps)
            print(f"  {label:20s} status 0: {np.sum(np.asarray(f.status) == 0)}/{batch}  steps "
                  f"median {np.median(steps):8.0f} max {steps.max():8d}  "
                  f"{seconds / batch:6.3f} s/case", flush=True)
        for label, options in (("PeriodicIMEX warm", bj.SolveOptions(solver=bj.PeriodicIMEX())),):
            s, seconds = timed(lambda: bj.sweep(DISK, depths=[1.3e-3], locations=[0.065],
                                                seeds=seeds, warm_start=50, options=options,
                                                run=bj.Run(chunk_size=batch, progress=False)))
            steps = np.asarray(s.cracked.num_steps).ravel()
            print(f"  {label:20s} status 0: {np.sum(np.asarray(s.cracked.status) == 0)}/{batch}"
                  f"  steps median {np.median(steps):8.0f} max {steps.max():8d} (cracked cases; "
                  f"the sweep, references included: {seconds / batch:6.3f} s per seed)",
                  flush=True)
        new, old = rows["PeriodicIMEX cold"], rows["IMEX 50+16 cold"]
        print(f"  ratio steps {np.median(np.asarray(old[0].num_steps)) / np.median(np.asarray(new[0].num_steps)):.2f}x fewer, "
              f"time {old[1] / new[1]:.2f}x faster (cold, same run)")


if __name__ == "__main__":
    main()
