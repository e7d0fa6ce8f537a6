"""The case sets of the steady-state checks (issue 24), with their tight references.

- `random_draws(n)`: disks drawn uniformly over the ranges users sweep (rpm 3000–8000, force
  10–60 N, tenon and shroud normal loads 5–40 N, gaps 2–10 µm, damping ratio 0.005–0.03, crack
  depth 0.3–1.8 mm, location 20–90 mm, seed, cracked blade), from one fixed generator: the
  draws are whatever it gives, none chosen or dropped.
- `named_cases()`: 24 cases chosen to cover the model's branches: both breathing laws, seeds,
  depths up to 1.8 mm, locations 20–90 mm, a 24-blade steel disk, engine order 2, the
  memoryless shroud law, an uncracked disk.

A reference is the plain IMEX integration from rest through 100 periods at rtol 1e-5 and a
16-period window at rtol 1e-7 (atol 1e-10), cached in benchmarks/.cache/ by a hash of the case;
the missing cases of one disk are solved as one vmapped chunk.

    python benchmarks/_steady_cases.py [--set random|named|all] [--limit K]
    python benchmarks/_steady_cases.py --standard   # tests/data/imex_tight_default_laws_seed0.npz
"""

import argparse
import hashlib
import os
import sys
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
CACHE = os.path.join(HERE, ".cache")
MM = 1e-3
REFERENCE = dict(transient_periods=100, window_periods=16, rtol=1e-7, atol=1e-10,
                 max_steps=40_000_000)


def random_draws(n: int = 30, seed: int = 20261219) -> list[dict]:
    """`n` cases, each {"disk": Disk kwargs, "crack": (blade, depth, location), "seed": int}."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        gap = rng.uniform(2e-6, 10e-6)
        disk = dict(rpm=rng.uniform(3000, 8000), force_amplitude=rng.uniform(10, 60),
                    tenon_normal_load=rng.uniform(5, 40), shroud_normal_load=rng.uniform(5, 40),
                    gap_left=gap, gap_right=gap, damping_ratio=rng.uniform(0.005, 0.03))
        crack = (int(rng.integers(12)), rng.uniform(0.3, 1.8) * MM, rng.uniform(20, 90) * MM)
        out.append(dict(disk=disk, crack=crack, seed=int(rng.integers(2**31))))
    return out


def named_cases() -> list[dict]:
    import bladejax as bj

    steel = dict(n_blades=24, youngs_modulus=2.0e11, density=7850.0, poisson_ratio=0.3)
    cases = []
    for depth, location in ((0.0, 0.0), (1.3, 65), (1.8, 20), (0.3, 90), (1.0, 40), (1.8, 80)):
        for law in ("cosine", "response"):
            cases.append(dict(disk={} if law == "cosine" else
                              dict(breathing_law=bj.ResponseBreathing()),
                              crack=(3, depth * MM, location * MM), seed=len(cases)))
    for depth, location, seed in ((1.3, 65, 1), (1.8, 30, 2), (0.6, 50, 3)):
        cases.append(dict(disk=steel, crack=(5, depth * MM, location * MM), seed=seed))
    for depth, location, seed in ((1.3, 65, 4), (1.5, 25, 5), (0.0, 0.0, 6)):
        cases.append(dict(disk=dict(engine_order=2), crack=(1, depth * MM, location * MM),
                          seed=seed))
    for depth, location, seed in ((1.3, 65, 7), (1.8, 45, 8), (0.5, 85, 9)):
        cases.append(dict(disk=dict(shroud_law=bj.MemorylessFriction()),
                          crack=(0, depth * MM, location * MM), seed=seed))
    for seed in (11, 12, 13):
        cases.append(dict(disk={}, crack=(7, 1.3 * MM, 65 * MM), seed=seed))
    return cases


def key(case: dict) -> str:
    return hashlib.sha256(repr(sorted((k, repr(v)) for k, v in case.items())).encode()
                          ).hexdigest()[:16]


def solve(case: dict, options, devices=1):
    """The Features (numpy, one case) of `case` with `options` (a SolveOptions)."""
    return solve_many([case], options, devices)[0]


def solve_many(cases: list[dict], options, devices=1) -> list[dict]:
    """The Features (numpy, one dict per case) of cases that share one disk, solved as one
    vmapped chunk (a batch of lanes costs far less per case than one lane at a time)."""
    import bladejax as bj
    from bladejax._engine._batch import run_cases

    disks = {repr(sorted(c["disk"].items())) for c in cases}
    if len(disks) != 1:
        raise ValueError(f"solve_many needs cases of one disk, got {len(disks)}")
    disk = bj.Disk(**cases[0]["disk"])
    blades, depths, locations = zip(*(c["crack"] for c in cases))
    f = run_cases(disk, depths=list(depths), locations=list(locations),
                  seeds=[c["seed"] for c in cases], blades=list(blades), options=options,
                  run=bj.Run(chunk_size=len(cases), progress=False,
                             executor=bj.LocalDevices(devices)))
    return [{k: np.asarray(getattr(f, k))[i] for k in f.__dataclass_fields__}
            for i in range(len(cases))]


def _cached(case: dict) -> dict | None:
    path = os.path.join(CACHE, f"steady_ref_{key(case)}.npz")
    if os.path.exists(path):
        return dict(np.load(path))
    return None


def reference(case: dict, compute: bool = True) -> dict:
    """The tight reference's Features of `case` (cached)."""
    cached = _cached(case)
    if cached is not None and (int(cached["status"]) == 0 or not compute):
        return cached  # a failed reference is solved again (e.g. with more steps)
    if not compute:
        raise FileNotFoundError(os.path.join(CACHE, f"steady_ref_{key(case)}.npz"))
    return references([case])[0]


def references(cases: list[dict]) -> list[dict]:
    """The tight references of `cases` (cached): the missing ones of each disk solved as one
    vmapped chunk, each written to the cache as soon as its chunk is done."""
    import bladejax as bj

    options = bj.SolveOptions(solver=bj.IMEX(transient_rtol=1e-5), **REFERENCE)
    out = [_cached(c) for c in cases]
    todo = [i for i, o in enumerate(out) if o is None or int(o["status"]) != 0]
    groups: dict[str, list[int]] = {}
    for i in todo:
        groups.setdefault(repr(sorted(cases[i]["disk"].items())), []).append(i)
    os.makedirs(CACHE, exist_ok=True)
    for members in groups.values():
        start = time.perf_counter()
        solved = solve_many([cases[i] for i in members], options)
        seconds = time.perf_counter() - start
        for i, features in zip(members, solved):
            features["seconds"] = seconds / len(members)
            features["batch"] = len(members)
            path = os.path.join(CACHE, f"steady_ref_{key(cases[i])}.npz")
            np.savez(path + ".partial.npz", **features)
            os.replace(path + ".partial.npz", path)
            out[i] = features
            print(f"reference {key(cases[i])} status {int(features['status'])} steps "
                  f"{int(features['num_steps'])} ({len(members)} in one chunk, "
                  f"{seconds:.0f} s)", flush=True)
    return out


def allowance_ratio(features: dict, ref: dict) -> tuple[float, float]:
    """(worst |harmonic error| / allowance over blades and 1x–5x, worst |amplitude error| /
    0.1 % of it): allowance max(0.1 % of |X_k|, 1e-5 of the blade's 1x)."""
    h, rh = np.asarray(features["harmonics"]), np.asarray(ref["harmonics"])
    allow = np.maximum(1e-3 * np.abs(rh), 1e-5 * np.abs(rh[:, :1]))
    a, ra = np.asarray(features["amplitude"]), np.asarray(ref["amplitude"])
    return float(np.max(np.abs(h - rh) / allow)), float(np.max(np.abs(a - ra) / (1e-3 * ra)))


if __name__ == "__main__":
    import jax

    jax.config.update("jax_enable_x64", True)
    parser = argparse.ArgumentParser()
    parser.add_argument("--set", default="all", choices=("random", "named", "all"))
    parser.add_argument("--limit", type=int, default=None)
    parser.add_argument("--standard", action="store_true",
                        help="write the standard crack's and its intact disk's references "
                             "(seed 0) to tests/data/imex_tight_default_laws_seed0.npz")
    args = parser.parse_args()
    if args.standard:
        out = {}
        for name, crack in (("cracked", (0, 1.3 * MM, 65 * MM)), ("uncracked", (0, 0.0, 0.0))):
            ref = reference(dict(disk={}, crack=crack, seed=0))
            out.update({f"{name}_{k}": ref[k] for k in (
                "harmonics", "amplitude", "tenon_harmonics", "tenon_amplitude", "steadiness",
                "num_steps", "status")})
        np.savez_compressed(os.path.join(HERE, "..", "tests", "data",
                                         "imex_tight_default_laws_seed0.npz"), **out)
        sys.exit(0)
    cases = {"random": random_draws(), "named": named_cases()}
    order = (list(zip(*[cases["random"], cases["named"][:24]])) if args.set == "all"
             else [(c,) for c in cases[args.set]])
    todo = [c for pair in order for c in pair][: args.limit]
    # The named cases first: they share five disks, so each disk's cases are one chunk.
    todo.sort(key=lambda c: c not in cases["named"])
    references(todo)
