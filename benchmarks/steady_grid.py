"""`PeriodicIMEX` beside the default `IMEX()` on the paper-reproduction grid (issue 24): the
same sweep solved twice, every verdict compared.

The grid of REPRODUCTION.md (10 depths 0.1–2.0 mm × 10 locations 5–95 mm from the tip, crack
in blade 0, seed 0, the Table 1 disk at its defaults) plus its uncracked reference, solved by
`sweep` with each solver at the library's defaults (`IMEX()`: 50 + 16 periods;
`PeriodicIMEX()`: its own budget of 50 periods, the window repeated to 16). Printed per solver:
status counts, steps and seconds per case; then per case where the two differ: the detection
verdict (2x criterion), the blade located by amplitude and by 1x, and the largest difference
of any blade's 1x–5x or amplitude between the two, in units of the accuracy allowance
(max(0.1 % of |X_k|, 1e-5 of the blade's 1x); 0.1 % of the amplitude).

    python benchmarks/steady_grid.py [--quick] [--json OUT.json]

`--quick` is the 3 × 3 grid of the reproduction scripts' `--quick`.
"""

import argparse
import json
import os
import time

import jax

jax.config.update("jax_enable_x64", True)

import numpy as np  # noqa: E402

import bladejax as bj  # noqa: E402
from _steady_cases import allowance_ratio  # noqa: E402

MM = 1e-3
DEPTHS = np.array([0.1, 0.3, 0.5, 0.7, 0.9, 1.1, 1.3, 1.5, 1.7, 2.0]) * MM
LOCATIONS = np.array([5, 15, 25, 35, 45, 55, 65, 75, 85, 95]) * MM
QUICK_DEPTHS, QUICK_LOCATIONS = np.array([0.5, 1.3, 2.0]) * MM, np.array([25, 65, 95]) * MM


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--quick", action="store_true")
    p.add_argument("--json", default=None, help="write the per-case table here")
    args = p.parse_args()
    depths, locations = (QUICK_DEPTHS, QUICK_LOCATIONS) if args.quick else (DEPTHS, LOCATIONS)
    disk = bj.Disk()
    results = {}
    for name, solver in (("IMEX", bj.IMEX()), ("PeriodicIMEX", bj.PeriodicIMEX())):
        t = time.perf_counter()
        res = bj.sweep(disk, depths=depths, locations=locations, seeds=[0], crack_blade=0,
                       solver=solver, run=bj.Run(progress=False))
        wall = time.perf_counter() - t
        results[name] = res
        status = np.concatenate([np.asarray(res.cracked.status).ravel(),
                                 np.asarray(res.reference.status).ravel()])
        steps = np.concatenate([np.asarray(res.cracked.num_steps).ravel(),
                                np.asarray(res.reference.num_steps).ravel()])
        counts = {int(s): int(np.sum(status == s)) for s in np.unique(status)}
        print(f"{name}: {status.size} solves in {wall:.1f} s incl. compile "
              f"({wall / status.size:.3f} s/case), status {counts}, steps median "
              f"{np.median(steps):,.0f} max {np.max(steps):,.0f} (load "
              f"{os.getloadavg()[0]:.1f})")
    a, b = results["IMEX"], results["PeriodicIMEX"]
    def features(f, *case):  # one case's features, as _steady_cases.allowance_ratio takes them
        return {k: np.asarray(getattr(f, k))[case] for k in ("harmonics", "amplitude")}

    ref_units = max(allowance_ratio(features(b.reference, 0), features(a.reference, 0)))
    print(f"uncracked reference: PeriodicIMEX − IMEX {ref_units:.2f} allowances")
    # (depth, location): the worst 1x–5x and amplitude difference, in allowances of IMEX's
    h, amp = np.moveaxis(np.array(
        [[allowance_ratio(features(b.cracked, i, j, 0), features(a.cracked, i, j, 0))
          for j in range(len(locations))] for i in range(len(depths))]), -1, 0)
    verdicts = {}
    for field in ("detected", "located_by_amplitude", "located_by_1x"):
        verdicts[field] = (np.asarray(getattr(a, field))[..., 0],
                           np.asarray(getattr(b, field))[..., 0])
    rows = []
    changed = 0
    for i, d in enumerate(depths):
        for j, loc in enumerate(locations):
            row = dict(depth_mm=round(d / MM, 3), location_mm=round(loc / MM, 1),
                       harmonics_allowances=float(h[i, j]), amplitude_allowances=float(amp[i, j]),
                       status=(int(np.asarray(a.status)[i, j, 0]),
                               int(np.asarray(b.status)[i, j, 0])),
                       steps=(int(np.asarray(a.num_steps)[i, j, 0]),
                              int(np.asarray(b.num_steps)[i, j, 0])))
            for field, (va, vb) in verdicts.items():
                row[field] = (int(va[i, j]), int(vb[i, j]))
            differs = any(row[f][0] != row[f][1] for f in verdicts)
            changed += differs
            rows.append(row)
            if differs or max(h[i, j], amp[i, j]) > 1.0:
                print(f"  a = {row['depth_mm']} mm, l_c = {row['location_mm']} mm: "
                      + ", ".join(f"{f} {row[f][0]} -> {row[f][1]}" for f in verdicts)
                      + f"; 1x-5x {h[i, j]:.2f}, amplitude {amp[i, j]:.2f} allowances; "
                      f"status {row['status']}")
    print(f"{changed} of {len(rows)} cases change a verdict; differences median "
          f"{np.median(h):.2f} (1x-5x) / {np.median(amp):.2f} (amplitude), max "
          f"{np.max(h):.2f} / {np.max(amp):.2f} allowances")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(rows, f, indent=1)


if __name__ == "__main__":
    main()
