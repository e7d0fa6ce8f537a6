"""Convergence of every feature in the numerical regularisations of the contact laws (issue 16).

Each run is one `sweep` of seed 0's uncracked disk and two cracks in blade 0 at 65 mm from the
tip (0.25 mm, the POD study's range, and 1.3 mm, the paper's key crack), standard size, at a
solver tolerance (rtol 1e-5, transient 1e-4) well below the changes measured, so that the
table shows the regularisation and not the solver. Every feature is compared with the limit:
amplitude and 1x–5x of every blade (worst blade, each harmonic relative to max(itself, 1e-3 of
the blade's 1x)), the 2x indicator (largest 2x/1x) of the healthy disk (the detection floor) and
of each crack, and the detection verdicts.

Default: the candidate defaults (tenon slip velocity & Jenkins exponent together) against the
limit of both sharpened: Jenkins exponent 800 and the slip velocity extrapolated to 0 from
1e-5 and 5e-6 m/s (first order, Richardson). The gap smoothing is converged at its default
(the one-at-a-time scans). `--scans` adds the one-regularisation-at-a-time scans around the
pre-2026-12 defaults (slip velocity 1e-3 m/s, exponent 50, smoothing 1e-8 m).

    python sweeps/regularisation.py [--scans [--quick]] [--out DIR]

Writes `DIR/regularisation.json` (every feature of every run; resumable) and prints a Markdown
table.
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
#: The defaults until 2026-12, around which the one-at-a-time scans vary one regularisation.
OLD_DEFAULTS = dict(tenon_law=bj.MacroslipFriction(slip_velocity=1e-3),
                    shroud_law=bj.JenkinsElement(exponent=50.0),
                    gap_law=bj.UnilateralSpring(smoothing=1e-8))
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
    grid = bj.sweep(disk, depths=DEPTHS, locations=[LOCATION], seeds=[0],
                    run=bj.Run(progress=False),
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


def richardson(fine, coarse, ratio):
    """First-order Richardson limit of every feature from two runs whose sharpness differs by
    `ratio` (error ∝ slip velocity: limit = fine + (fine − coarse) / (ratio − 1))."""
    out = {}
    for k in ("harmonics", "amplitude", "floor", "indicator"):
        f, c = np.asarray(fine[k]), np.asarray(coarse[k])
        out[k] = (f + (f - c) / (ratio - 1)).tolist()
    out["detected"] = fine["detected"]
    return out


def errors(run, limit):
    """Worst relative errors of `run` against `limit`: each harmonic of each blade relative to
    max(|limit|, 1e-3 × that blade's 1x), amplitude relative to itself, the 2x floor and the 2x
    indicators signed and relative to themselves."""
    h, hl = np.asarray(run["harmonics"]), np.asarray(limit["harmonics"])
    a, al = np.asarray(run["amplitude"]), np.asarray(limit["amplitude"])
    scale = np.maximum(np.abs(hl), 1e-3 * np.abs(hl[..., :1]))
    rel_h = np.abs(h - hl) / scale  # (case, N, 5)
    ind = np.asarray(run["indicator"]) / np.asarray(limit["indicator"]) - 1
    return {"amplitude": float(np.max(np.abs(a - al) / al)),
            **{f"{k + 1}x": float(rel_h[..., k].max()) for k in range(5)},
            "floor": run["floor"] / limit["floor"] - 1,
            **{f"indicator {d * 1e3:g} mm": float(x) for d, x in zip(DEPTHS, ind)},
            "worst": float(max(rel_h.max(), np.max(np.abs(a - al) / al),
                               abs(run["floor"] / limit["floor"] - 1), np.abs(ind).max())),
            "verdicts": run["detected"] == limit["detected"]}


# Candidate defaults: every regularisation at once, against the limit of all of them sharpened
# (Jenkins exponent 800, slip velocity extrapolated from 1e-5 and 5e-6 m/s).
COMBINED = {"candidates": ((3e-5, 200.0), (2e-5, 200.0), (2e-5, 400.0), (2e-5, 800.0)),
            "sharp_exponent": 800.0, "limit_slip": (1e-5, 5e-6)}


def combined_disk(slip_velocity, exponent):
    return bj.Disk(tenon_law=bj.MacroslipFriction(slip_velocity=slip_velocity),
                   shroud_law=bj.JenkinsElement(exponent=exponent))


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--quick", action="store_true",
                   help="with --scans only: the scans at a reduced window, two values each "
                   "(the candidate-defaults table is computed at the standard size only)")
    p.add_argument("--out", type=Path, default=Path("bladejax-output") / "regularisation")
    p.add_argument("--rtol", type=float, default=1e-5)
    p.add_argument("--scans", action="store_true",
                   help="also the one-regularisation-at-a-time scans around the pre-2026-12 "
                   "defaults (2026-12-16 table of docs/regularisation.md; ~1 h on 2 cores)")
    args = p.parse_args()
    sizes = (dict(transient_periods=10, window_periods=4, samples_per_period=128) if args.quick
             else dict(transient_periods=50, window_periods=16, samples_per_period=256))
    args.out.mkdir(parents=True, exist_ok=True)
    store = args.out / "regularisation.json"
    results = json.loads(store.read_text()) if store.exists() else {}

    def run(label, disk):
        key = f"{label};quick={args.quick};rtol={args.rtol}"
        if key not in results:  # resumable: each finished run is kept at once
            results[key] = solve(disk, sizes, args.rtol)
            store.write_text(json.dumps(results))
        r = results[key]
        print(f"{label}: floor {r['floor']:.5e}, indicators {r['indicator']}, "
              f"steps {r['steps']}, {r['seconds']:.1f} s", flush=True)
        return r

    combined_rows = []  # first: the choice of the defaults rests on them
    if not args.quick:
        c = COMBINED
        fine, coarse = (run(f"combined slip={v!r},exponent={c['sharp_exponent']!r}",
                            combined_disk(v, c["sharp_exponent"])) for v in c["limit_slip"][::-1])
        limit = richardson(fine, coarse, c["limit_slip"][0] / c["limit_slip"][1])
        for v, n in c["candidates"]:
            r = run(f"combined slip={v!r},exponent={n!r}", combined_disk(v, n))
            combined_rows.append(("slip velocity & Jenkins exponent", f"{v:g} & {n:g}",
                                  r["steps"][0], errors(r, limit)))
        combined_rows.append(("slip velocity & Jenkins exponent",
                              f"Richardson limit from {c['limit_slip'][0]:g}, "
                              f"{c['limit_slip'][1]:g} & {c['sharp_exponent']:g}", "", limit))
    table = []
    for title, (field, law, name, values) in (SCANS.items() if args.scans else ()):
        values = values[:2] if args.quick else values
        runs = [run(f"{title}={v!r}", bj.Disk(**dict(OLD_DEFAULTS, **{field: law(**{name: v})})))
                for v in values]
        limit = runs[-1]
        rows = list(zip(values[:-1], runs[:-1]))
        label = f"{values[-1]:g} (reference)"
        table += [(title, f"{v:g}", r["steps"][0], errors(r, limit)) for v, r in rows]
        table.append((title, label, "", limit))
    table += combined_rows
    cols = ["amplitude", "1x", "2x", "3x", "4x", "5x"]
    inds = [f"indicator {d * 1e3:g} mm" for d in DEPTHS]
    print("\n| regularisation | value | steps (healthy) | " + " | ".join(cols)
          + " | 2x floor | " + " | ".join(f"2x ind. {d * 1e3:g} mm" for d in DEPTHS)
          + " | worst | verdicts |")
    print("|---" * (len(cols) + len(inds) + 6) + "|")
    for title, value, steps, e in table:
        if "worst" not in e:  # the limit row: its values
            print(f"| {title} | {value} | | " + " | " * (len(cols) - 1)
                  + f" | {e['floor']:.5e} | "
                  + " | ".join(f"{x:.5e}" for x in e["indicator"]) + " | | |")
            continue
        cells = " | ".join(f"{e[k]:.1e}" for k in cols)
        print(f"| {title} | {value} | {steps:,} | {cells} | {100 * e['floor']:+.2f}% | "
              + " | ".join(f"{100 * e[k]:+.2f}%" for k in inds)
              + f" | {100 * e['worst']:.2f}% | {'same' if e['verdicts'] else 'differ'} |")


if __name__ == "__main__":
    main()
