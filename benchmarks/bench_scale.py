"""Scale benchmark: cases/s of `bladejax.run_cases` in process and on a Dask LocalCluster.

Rows (same run, same cases; every row compiles first, then the rows are timed in turn for
--repeats rounds and each keeps its minimum):
  in-process, 1 device        run_cases(run=Run(executor=LocalDevices(1)))
  in-process, all devices     run_cases() (bladejax's default: one CPU device per core)
  LocalCluster W x D          run_cases(run=Run(executor=DaskExecutor(local_cluster(W, D))))
and the executor's per-chunk overhead, two ways:
  round trip                  a no-op task given one chunk's arguments (Disk, cases, options)
                              and returning a chunk's Features: submit → result, per task
  1 worker − in process       (LocalCluster 1 x 1 time − in-process 1-device time) / chunks

Cases: Disk() (the default laws, printed in the header), cracks 1.3 mm at 65 mm in blade 0,
mistuning seeds 0..N−1. Default size reduced
to fit a shared 2-core machine (--transient 10 --window 4 --samples 64); --standard for the
standard case (50 + 16 periods, 256 samples per period).

    python benchmarks/bench_scale.py --cases 64 --chunk 16
    python benchmarks/bench_scale.py --standard --cases 32 --chunk 16 --repeats 1
"""

import argparse
import dataclasses
import os
import time

import numpy as np


def _parse():
    p = argparse.ArgumentParser(description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--cases", type=int, default=64)
    p.add_argument("--chunk", type=int, default=16)
    p.add_argument("--repeats", type=int, default=2)
    p.add_argument("--transient", type=int, default=10)
    p.add_argument("--window", type=int, default=4)
    p.add_argument("--samples", type=int, default=64)
    p.add_argument("--standard", action="store_true", help="50 + 16 periods, 256 samples")
    p.add_argument("--clusters", default="1x1,1xall,2x1",
                   help="LocalCluster rows, WORKERSxDEVICES (all = every core / workers)")
    p.add_argument("--round-trips", type=int, default=20)
    return p.parse_args()


def _noop_chunk(disk, chunk, options, features):
    """What a chunk task costs without the solve: its arguments in, a Features out."""
    return features


def main():
    args = _parse()
    import jax

    jax.config.update("jax_enable_x64", True)
    import bladejax as bj

    if args.standard:
        args.transient, args.window, args.samples = 50, 16, 256
    options = bj.SolveOptions(args.transient, args.window, args.samples)
    disk = bj.Disk()
    n = args.cases
    cases = dict(depths=np.full(n, 1.3e-3), locations=np.full(n, 0.065), seeds=np.arange(n),
                 blades=np.zeros(n, int))
    cores = len(os.sched_getaffinity(0))  # the cores bladejax exposes as devices
    n_chunks = -(-n // args.chunk)
    print(f"bladejax scale benchmark {time.strftime('%Y-%m-%d %H:%M:%S')}; {cores} cores, "
          f"{len(jax.local_devices())} local devices; {n} cases in {n_chunks} chunks of "
          f"{args.chunk}; {args.transient} + {args.window} periods, {args.samples}/period; "
          f"load {os.getloadavg()}", flush=True)
    # The laws of the numbers (the library's defaults at this commit; they change the steps),
    # every field shown (a Module's repr leaves out the fields at their defaults).
    print("laws: " + ", ".join(f"{name} {_fields(getattr(disk, name))}" for name in (
        "tenon_law", "gap_law", "shroud_law", "breathing_law"))
          + f"; solver {_fields(options.solver)}, rtol {options.rtol:g}, atol {options.atol:g}",
          flush=True)

    def call(**kw):
        start = time.perf_counter()
        out = bj.run_cases(disk, options=options, **cases,
                           run=bj.Run(chunk_size=args.chunk, progress=False, **kw))
        return time.perf_counter() - start, out

    # Every row first compiles (and each cluster starts), then the rows are timed in turn,
    # round after round, and each keeps its minimum: on a shared machine the load drifts
    # faster than a row runs, and interleaving gives every row the same chances.
    rows = {"in-process, 1 device": dict(executor=bj.LocalDevices(1)),
            f"in-process, {len(jax.local_devices())} devices": {}}
    devices_of = {"in-process, 1 device": 1,
                  f"in-process, {len(jax.local_devices())} devices": len(jax.local_devices())}
    clients = []
    for spec in args.clusters.split(","):
        w, d = spec.split("x")
        w = int(w)
        d = max(1, cores // w) if d == "all" else int(d)
        start = time.perf_counter()
        client = bj.local_cluster(w, devices_per_worker=d)
        client.wait_for_workers(w)
        print(f"  LocalCluster {w} x {d}: started in {time.perf_counter() - start:.1f} s",
              flush=True)
        clients.append(client)
        rows[f"LocalCluster {w} x {d} device(s)"] = dict(executor=bj.DaskExecutor(client))
        devices_of[f"LocalCluster {w} x {d} device(s)"] = d
    first, best, results = {}, {}, {}
    try:
        for name, kw in rows.items():
            first[name], results[name] = call(**kw)
            print(f"  {name:28s} first call {first[name]:7.1f} s", flush=True)
        for r in range(args.repeats):
            for name, kw in rows.items():
                t, out = call(**kw)
                best[name] = min(best.get(name, np.inf), t)
                print(f"  round {r + 1}: {name:28s} {n / t:8.3f} cases/s  load "
                      f"{os.getloadavg()[0]:.2f}", flush=True)
        names = list(rows)
        for name in names[2:]:
            same = next((k for k in names[:2] if devices_of[k] == devices_of[name]), None)
            print(f"    {name}: identical to in-process on {devices_of[name]} device(s): "
                  f"{_identical(results[name], results[same]) if same else 'n/a'}", flush=True)
        overhead = {}
        one = next((c for c, name in zip(clients, names[2:]) if name.startswith(
            "LocalCluster 1 x 1 ")), None)
        if one is not None:
            overhead["diff"] = (best["LocalCluster 1 x 1 device(s)"] - best[names[0]]) / n_chunks
            # Round trip of a chunk's payload without the solve: the first chunk's cases
            # (arrays of chunk length, as run_cases ships them) and its Features.
            chunk = {"index": np.arange(args.chunk), "n": args.chunk,
                     **{k: v[: args.chunk] for k, v in cases.items()}}
            piece = jax.tree.map(lambda a: a[: args.chunk], results[names[0]])
            one.submit(_noop_chunk, disk, chunk, options, piece, pure=False).result()
            start = time.perf_counter()
            for _ in range(args.round_trips):
                one.submit(_noop_chunk, disk, chunk, options, piece, pure=False).result()
            overhead["round_trip"] = (time.perf_counter() - start) / args.round_trips
    finally:
        for client in clients:
            cluster = client.cluster
            client.close()
            cluster.close()
    rows = [(name, best[name], first[name]) for name in names]
    in_all = best[names[1]]

    print(f"\n| row | cases/s | s/case | vs in-process 1 device | vs in-process "
          f"{devices_of[names[1]]} devices | first call s |")
    print("|---|---|---|---|---|---|")
    for name, t, t_first in rows:
        print(f"| {name} | {n / t:.3f} | {t / n:.4f} | {rows[0][1] / t:.2f}x | "
              f"{in_all / t:.2f}x | {t_first:.1f} |")
    if overhead:
        print(f"\nper-chunk executor overhead: round trip of a no-op chunk task "
              f"{overhead['round_trip'] * 1e3:.1f} ms; (LocalCluster 1x1 − in-process 1 device)"
              f" / {n_chunks} chunks = {overhead['diff'] * 1e3:.0f} ms")
    print(f"load at the end {os.getloadavg()}")


def _fields(module) -> str:
    return f"{type(module).__name__}(" + ", ".join(
        f"{f.name}={getattr(module, f.name)!r}" for f in dataclasses.fields(module)) + ")"


def _identical(a, b):
    if b is None:
        return "n/a"
    return all(np.array_equal(np.asarray(getattr(a, k)), np.asarray(getattr(b, k)))
               for k in ("amplitude", "harmonics", "spectrum", "num_steps"))


if __name__ == "__main__":
    main()
