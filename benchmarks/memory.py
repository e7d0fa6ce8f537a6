"""Memory of a large sweep (issue 5): a 10,000-case `bladejax.sweep` of the standard case in chunks.

The grid is depths × locations × seeds (10 × 10 × cases/100 by default, plus one uncracked
reference per seed), the standard case's sizes (50 + 16 periods, 256 samples per period), default
SolveOptions (IMEX), with checkpoints, then saved as netCDF — the whole path a user runs. Printed:
the process's peak resident memory (ru_maxrss, and VmRSS sampled every 0.5 s to show it does not
grow with the number of chunks), the time and cases per second. (XLA's memory analysis of one
chunk's program, printed by earlier versions, needs the library's private chunk program; it is
not measured here.)

    python benchmarks/memory.py                           # 10,000 cases, chunks of 256
    python benchmarks/memory.py --cases 400 --quick       # smoke run (2 + 2 periods)

Devices: the library's default (every core, exposed by `import bladejax`), or --jax-devices n
(passed as `run=Run(executor=LocalDevices(n))` to `bladejax.sweep`).
"""

import argparse
import json
import os
import resource
import sys
import tempfile
import threading
import time


def _parse():
    p = argparse.ArgumentParser(description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--cases", type=int, default=10_000, help="cracked cases (a multiple of 100)")
    p.add_argument("--chunk-size", type=int, default=256)
    p.add_argument("--jax-devices", type=int, default=None)
    p.add_argument("--quick", action="store_true", help="2 + 2 periods at 64 samples/period")
    p.add_argument("--limit-gb", type=float, default=4.0, help="the budget checked (GB)")
    p.add_argument("--json", default=None)
    return p.parse_args()


ARGS = _parse() if __name__ == "__main__" else None

import bladejax  # noqa: E402  (first: it exposes every core as a jax device)
import jax  # noqa: E402

jax.config.update("jax_enable_x64", True)
jax.config.update("jax_platforms", "cpu")
import numpy as np  # noqa: E402


def _rss_bytes():
    with open("/proc/self/status") as fh:
        for line in fh:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) * 1024
    return 0


class Sampler(threading.Thread):
    """VmRSS every `every` seconds: (seconds since start, bytes)."""

    def __init__(self, every=0.5):
        super().__init__(daemon=True)
        self.every, self.samples, self.stop = every, [], threading.Event()
        self.start_time = time.perf_counter()

    def run(self):
        while not self.stop.is_set():
            self.samples.append((time.perf_counter() - self.start_time, _rss_bytes()))
            time.sleep(self.every)


def main():
    args = ARGS
    if args.cases % 100:
        raise SystemExit(f"--cases = {args.cases}: allowed multiples of 100.")
    disk = bladejax.Disk()
    sizes = (dict(transient_periods=2, window_periods=2, samples_per_period=64) if args.quick
             else dict(transient_periods=50, window_periods=16, samples_per_period=256))
    depths = np.linspace(0.2e-3, 2.0e-3, 10)
    locations = np.linspace(0.015, 0.095, 10)
    seeds = np.arange(args.cases // 100)
    devices = jax.local_devices()[: args.jax_devices]
    n_total = args.cases + seeds.size
    print(f"bladejax memory benchmark {time.strftime('%Y-%m-%d %H:%M:%S')}: {args.cases} cracked "
          f"+ {seeds.size} reference cases, chunks of {args.chunk_size}, {len(devices)} "
          f"device(s), sizes {sizes}", flush=True)
    rss_start = _rss_bytes()
    sampler = Sampler()
    sampler.start()
    start = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        result = bladejax.sweep(disk, depths=depths, locations=locations, seeds=seeds,
                                run=bladejax.Run(
                                    chunk_size=args.chunk_size, progress=True,
                                    executor=bladejax.LocalDevices(args.jax_devices),
                                    checkpoint=bladejax.Checkpoint(os.path.join(tmp, "c"))),
                                **sizes)
        seconds = time.perf_counter() - start
        result.save(os.path.join(tmp, "sweep.nc"))
        file_mb = os.path.getsize(os.path.join(tmp, "sweep.nc")) / 1e6
    sampler.stop.set()
    sampler.join()
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
    rss = np.array([b for _, b in sampler.samples], float)
    n = len(rss)
    q1, q4 = (rss[: max(n // 4, 1)].max(), rss[-max(n // 4, 1):].max()) if n else (0, 0)
    failed = int(np.sum(np.asarray(result.status) != 0))
    row = dict(cases=n_total, chunk_size=args.chunk_size, devices=len(devices),
               seconds=seconds, cases_per_s=n_total / seconds, peak_rss_gb=peak / 1e9,
               rss_before_gb=rss_start / 1e9, rss_first_quarter_gb=q1 / 1e9,
               rss_last_quarter_gb=q4 / 1e9,
               results_file_mb=file_mb, failed=failed, sizes=sizes)
    print(f"{n_total} cases in {seconds:.1f} s ({n_total / seconds:.2f} cases/s), failed {failed}")
    print(f"peak RSS {peak / 1e9:.3f} GB (before the sweep {rss_start / 1e9:.3f} GB; max over the "
          f"first quarter {q1 / 1e9:.3f} GB, last quarter {q4 / 1e9:.3f} GB); results file "
          f"{file_mb:.1f} MB")
    verdict = "PASS" if peak <= args.limit_gb * 1e9 else "FAIL"
    print(f"{verdict}: peak RSS {peak / 1e9:.3f} GB vs the {args.limit_gb:g} GB budget")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(row, fh, indent=1)
    return 0 if verdict == "PASS" else 1


if __name__ == "__main__":
    sys.exit(main())
