"""Convergence of every feature in each numerical regularisation of the contact laws (issue 16).

For each regularisation (tenon slip velocity, Jenkins exponent, gap smoothing) the others stay at
their defaults and the sharpness is raised in steps; at each value one `sweep` solves seed 0's
uncracked disk and two cracks in blade 0 at 65 mm from the tip (0.25 mm, the POD study's
range, and 1.3 mm, the paper's key crack), at a solver tolerance (rtol 1e-5) well below the
changes measured, so that the table shows the regularisation and not the solver. Every feature
is compared with the sharpest value: amplitude and 1x–5x of every blade (worst blade, relative
to itself and to the blade's 1x), the 2x indicator (largest 2x/1x) of the healthy disk (the
detection floor) and of each crack, and the detection verdict.

    python sweeps/regularisation.py [--quick] [--out DIR]

Writes `DIR/regularisation.json` (every feature of every run) and prints a Markdown table.
"""

import argparse
import json
import time
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)

import numpy as np  # noqa: E402

import bladejax as bj  # noqa: E402

DEPTHS = (0.25e-3, 1.3e-3)
LOCATION = 0.065
SCANS = {
    "tenon slip velocity (m/s)": ("tenon_law", bj.MacroslipFriction, "slip_velocity",
                                  (1e-3, 3e-4, 1e-4, 3e-5, 1e-5)),
    "Jenkins exponent (-)": ("shroud_law", bj.JenkinsElement, "exponent",
                             (50.0, 100.0, 200.0, 400.0)),
    "gap smoothing (m)": ("gap_law", bj.UnilateralSpring, "smoothing",
                          (1e-8, 3e-9, 1e-9, 3e-10)),
}


def solve(disk, sizes, rtol):
    t = time.perf_counter()
    grid = bj.sweep(disk, depths=DEPTHS, locations=[LOCATION], seeds=[0], progress=False,
                    solver=bj.IMEX(transient_rtol=10 * rtol), rtol=rtol, atol=rtol * 1e-3,
                    **sizes)
    seconds = time.perf_counter() - t
    assert np.all(grid.ok), "a case failed"
    ref, crk = grid.reference, grid.cracked
    harmonics = np.concatenate([np.asarray(ref.harmonics), np.asarray(crk.harmonics)[:, 0, 0]])
    amplitude = np.concatenate([np.asarray(ref.amplitude), np.asarray(crk.amplitude)[:, 0, 0]])
    steps = [int(ref.num_steps[0])] + [int(s) for s in np.asarray(crk.num_steps)[:, 0, 0]]
    return {"harmonics": harmonics.tolist(), "amplitude": amplitude.tolist(),  # (case, N[, 5])
            "floor": float(grid.reference_indicator[0]),
            "indicator": np.asarray(grid.detection_indicator)[:, 0, 0].tolist(),
            "detected": np.asarray(grid.detected)[:, 0, 0].tolist(), "steps": steps,
            "seconds": seconds}


def errors(run, limit):
    """Worst relative errors of `run` against `limit` (the sharpest value)."""
    h, hl = np.asarray(run["harmonics"]), np.asarray(limit["harmonics"])
    a, al = np.asarray(run["amplitude"]), np.asarray(limit["amplitude"])
    rel_h = np.abs(h - hl) / np.abs(hl)  # (case, N, 5)
    of_1x = np.abs(h - hl) / np.abs(hl[..., :1])
    return {"amplitude": float(np.max(np.abs(a - al) / al)),
            **{f"{k + 1}x": float(rel_h[..., k].max()) for k in range(5)},
            **{f"{k + 1}x/1x": float(of_1x[..., k].max()) for k in range(1, 5)},
            "floor": abs(run["floor"] / limit["floor"] - 1),
            "indicator": float(np.max(np.abs(np.asarray(run["indicator"])
                                             / np.asarray(limit["indicator"]) - 1))),
            "verdicts": run["detected"] == limit["detected"]}


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--quick", action="store_true", help="reduced window and two values a scan")
    p.add_argument("--out", type=Path, default=Path("bladejax-output") / "regularisation")
    p.add_argument("--rtol", type=float, default=1e-5)
    args = p.parse_args()
    sizes = (dict(transient_periods=10, window_periods=4, samples_per_period=128) if args.quick
             else dict(transient_periods=50, window_periods=16, samples_per_period=256))
    args.out.mkdir(parents=True, exist_ok=True)
    store = args.out / "regularisation.json"
    results = json.loads(store.read_text()) if store.exists() else {}
    for title, (field, law, name, values) in SCANS.items():
        values = values[:2] if args.quick else values
        for v in values:
            key = f"{title}={v!r};quick={args.quick};rtol={args.rtol}"
            if key not in results:  # resumable: each finished value is kept at once
                disk = bj.Disk(**{field: law(**{name: v})})
                results[key] = solve(disk, sizes, args.rtol)
                store.write_text(json.dumps(results))
            r = results[key]
            print(f"{title} = {v:g}: floor {r['floor']:.5e}, indicators {r['indicator']}, "
                  f"steps {r['steps']}, {r['seconds']:.1f} s", flush=True)
    print("\n| regularisation | value | steps (healthy) | amplitude | 1x | 2x | 3x | 4x | 5x "
          "| floor | 2x indicator | verdicts |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")
    for title, (field, law, name, values) in SCANS.items():
        values = values[:2] if args.quick else values
        runs = [results[f"{title}={v!r};quick={args.quick};rtol={args.rtol}"] for v in values]
        for v, r in zip(values, runs):
            e = errors(r, runs[-1])
            cells = " | ".join(f"{e[k]:.1e}" for k in ("amplitude", "1x", "2x", "3x", "4x", "5x",
                                                       "floor", "indicator"))
            print(f"| {title} | {v:g} | {r['steps'][0]} | {cells} | "
                  f"{'same' if e['verdicts'] else 'differ'} |")


if __name__ == "__main__":
    main()
