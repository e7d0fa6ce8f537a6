"""Reference solutions of the standard case (issue 5), cached in benchmarks/.cache/.

scipy DOP853 (8th order) at rtol 1e-11, atol 1e-14 with the numpy right-hand side of
`_numpy_model` (the same regularised model as `bladejax.equations_of_motion`). One case takes about
6 minutes (≈ 272k steps, 3.3M evaluations) on one core, so each seed is computed once and cached.

    python benchmarks/_reference.py --seeds 0,1,2,3 [--jobs 2]
"""

import argparse
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
CACHE = os.path.join(HERE, ".cache")
if HERE not in sys.path:
    sys.path.insert(0, HERE)

METHOD, RTOL, ATOL = "DOP853", 1e-11, 1e-14
# Bump when bladejax.equations_of_motion changes (the cache holds solutions of one model).
# v2: JenkinsElement caps |P/μN| at 1 (commit 8957ff1).
MODEL_TAG = "v2"


def _path(seed, method=METHOD, rtol=RTOL, atol=ATOL):
    return os.path.join(CACHE, f"ref_{MODEL_TAG}_{method}_rtol{rtol:g}_atol{atol:g}_"
                               f"seed{int(seed)}.npz")


def _compute(seed, method=METHOD, rtol=RTOL, atol=ATOL):
    import jax

    jax.config.update("jax_enable_x64", True)
    jax.config.update("jax_platforms", "cpu")
    import bladejax
    import _numpy_model as nm

    _, rows = nm.cases(np.array([seed]))
    ts = nm.standard_times(bladejax.Disk().period)
    start = time.perf_counter()
    xb, nfev, nsteps = nm.solve_scipy(rows[0], ts, method, rtol, atol)
    seconds = time.perf_counter() - start
    os.makedirs(CACHE, exist_ok=True)
    tmp = _path(seed, method, rtol, atol) + ".partial.npz"
    np.savez(tmp, xb=xb, features=nm.features_from_xb(xb), nfev=nfev, steps=nsteps,
             seconds=seconds, seed=seed)
    os.replace(tmp, _path(seed, method, rtol, atol))
    return seed, seconds, nsteps


def load(seeds, method=METHOD, rtol=RTOL, atol=ATOL, compute=True, jobs=1):
    """Reference features (len(seeds), N, 5) for the given seeds; computes the missing ones
    (or raises FileNotFoundError when `compute` is False)."""
    missing = [s for s in seeds if not os.path.exists(_path(s, method, rtol, atol))]
    if missing and not compute:
        raise FileNotFoundError(f"no cached reference for seeds {missing}: run "
                                f"python benchmarks/_reference.py --seeds "
                                f"{','.join(map(str, missing))}")
    if missing:
        print(f"computing reference ({method} rtol {rtol:g}) for seeds {missing} "
              f"(~6 min each per core) ...", flush=True)
        if jobs > 1:
            with ProcessPoolExecutor(jobs) as ex:
                for seed, sec, st in ex.map(_compute, missing, *zip(*[(method, rtol, atol)]
                                                                      * len(missing))):
                    print(f"  seed {seed}: {sec:.0f} s, {st:.0f} steps", flush=True)
        else:
            for s in missing:
                seed, sec, st = _compute(s, method, rtol, atol)
                print(f"  seed {seed}: {sec:.0f} s, {st:.0f} steps", flush=True)
    return np.stack([np.load(_path(s, method, rtol, atol))["features"] for s in seeds])


def cached_seeds(method=METHOD, rtol=RTOL, atol=ATOL, upto=1024):
    return [s for s in range(upto) if os.path.exists(_path(s, method, rtol, atol))]


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seeds", default="0,1,2,3")
    parser.add_argument("--jobs", type=int, default=1)
    parser.add_argument("--rtol", type=float, default=RTOL)
    parser.add_argument("--atol", type=float, default=ATOL)
    parser.add_argument("--method", default=METHOD)
    args = parser.parse_args()
    seeds = [int(s) for s in args.seeds.split(",")]
    feats = load(seeds, args.method, args.rtol, args.atol, jobs=args.jobs)
    print(feats.shape)
