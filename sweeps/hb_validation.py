"""Harmonic balance against the time integration on a grid of cases (issue 13), table in
docs/harmonic_balance.md.

Grid: 4 disks (shroud law Jenkins / memoryless × breathing law cosine / response) × 5 cases
(uncracked seed 0; cracks a = 1.3 mm at l_c = 65 mm seeds 0 and 1, 0.8 mm at 45 mm and 1.8 mm
at 80 mm seed 0), crack in blade 0 = 20 cases. Reference: `simulate(..., solver=Dopri8(),
rtol=1e-10, atol=1e-13)` (50 transient + 16 window periods), cached as one npz per case in
`--cache` (1–4 min each on one core). Criterion (issue 13): every blade's 1x–5x within
max(0.1 % of itself, 1e-5 of that blade's 1x); the table gives, per harmonic, the worst
|HB − TI| / allowance over the blades (≤ 1 passes).

    python sweeps/hb_validation.py [--cache DIR] [--harmonics 30] [--out docs/harmonic_balance_grid.md]

The grid above is of the soft laws (`--soft`: tests/helpers.SOFT, which Dopri8 integrates).
At the default laws (2026-12-17) the reference is the tight IMEX solve of
tests/test_accuracy.py (rtol 1e-7, atol 1e-10, transient 1e-5), and `--study` runs the
truncation study of docs/harmonic_balance.md on the uncracked disk and the standard crack:

    python sweeps/hb_validation.py --study 10:8192,20:8192,30:8192 [--cache DIR]

one cold `solve_periodic` per (H, M) and case, with its truncation check; printed per case:
status, evaluations, seconds (compile apart), the worst |HB − ref| / allowance per harmonic
and the check's estimate of it.
"""

import argparse
import itertools
import os
import time
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)

import diffrax  # noqa: E402
import numpy as np  # noqa: E402

import bladejax as bj  # noqa: E402

CASES = [(None, None, 0), (1.3e-3, 0.065, 0), (0.8e-3, 0.045, 0), (1.8e-3, 0.080, 0),
         (1.3e-3, 0.065, 1)]
LAWS = {"jenkins": bj.JenkinsElement, "memoryless": bj.MemorylessFriction,
        "cosine": bj.CosineBreathing, "response": bj.ResponseBreathing}


SOFT = dict(tenon_law=bj.MacroslipFriction(slip_velocity=1e-3),
            shroud_law=bj.JenkinsElement(exponent=50.0))  # as tests/helpers.SOFT


def disk_of(shroud, breathing, soft=True):
    laws = dict(SOFT) if soft else {}
    if shroud != "jenkins" or not soft:
        laws["shroud_law"] = LAWS[shroud]()
    return bj.Disk(breathing_law=LAWS[breathing](), **laws)


def default_reference(cache, name, crack):
    """Trunk harmonics (N, 5) of the tight IMEX solve at the default laws, cached."""
    path = Path(cache) / f"imex_tight_default_{name}.npz"
    if not path.exists():
        t = time.time()
        r = bj.simulate(bj.Disk(), crack, seed=0, solver=bj.IMEX(transient_rtol=1e-5),
                        rtol=1e-7, atol=1e-10)
        np.savez(path, h=np.asarray(r.harmonics), status=int(r.status),
                 steps=int(r.num_steps), steadiness=float(r.steadiness),
                 seconds=time.time() - t)
    with np.load(path) as data:
        return data["h"]


def study(cache, plan):
    """The truncation study at the default laws (module docstring)."""
    cases = {"uncracked": None, "crack 1.3 mm at 65 mm": bj.Crack(blade=0, depth=1.3e-3,
                                                                  location=0.065)}
    print("| case | H | M | status | evaluations | s (run) | s (compile) | worst err/allowance "
          "1x 2x 3x 4x 5x | check's estimate | load (1 min) |")
    for name, crack in cases.items():
        ref = default_reference(cache, name.split()[0], crack)
        allowance = np.maximum(1e-3 * ref, 1e-5 * ref[:, :1])
        system = bj.assemble(bj.Disk(), crack, 0)
        for h, m in plan:
            hb = bj.HarmonicBalance(harmonics=h, samples_per_period=m)
            t = time.time()
            solve = jax.jit(lambda s: bj.solve_periodic(s, hb)).lower(system).compile()
            compile_s = time.time() - t
            t = time.time()
            sol = jax.block_until_ready(solve(system))
            run_s = time.time() - t
            c = np.asarray(sol.coefficients)[1]
            amp = np.hypot(c[:, 1:6], c[:, h + 1:h + 6])
            ratio = (np.abs(amp - ref) / allowance).max(axis=0)
            print(f"| {name} | {h} | {m} | {int(sol.status)} | {int(sol.iterations)} | "
                  f"{run_s:.0f} | {compile_s:.0f} | " + " ".join(f"{r:.3g}" for r in ratio)
                  + f" | {float(sol.truncation):.3g} | {os.getloadavg()[0]:.1f} |", flush=True)


def reference(cache, shroud, breathing, depth, location, seed):
    """Dopri8 harmonics (N, 5) and amplitudes (N,) of one case, cached."""
    path = Path(cache) / f"{shroud}_{breathing}_{depth}_{location}_{seed}.npz"
    if not path.exists():
        crack = None if depth is None else bj.Crack(blade=0, depth=depth, location=location)
        t = time.time()
        r = bj.simulate(disk_of(shroud, breathing), crack, seed=seed, solver=diffrax.Dopri8(),
                        rtol=1e-10, atol=1e-13)
        np.savez(path, xb=np.asarray(r.blade_displacement), xt=np.asarray(r.tenon_displacement),
                 h=np.asarray(r.harmonics), amp=np.asarray(r.amplitude), status=int(r.status),
                 steadiness=float(r.steadiness), seconds=time.time() - t)
    with np.load(path) as data:
        return data["h"], data["amp"], float(data["steadiness"]), int(data["status"])


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--cache", default="bladejax-output/hb_validation")
    p.add_argument("--harmonics", type=int, default=bj.HarmonicBalance().harmonics)
    p.add_argument("--out", default="docs/harmonic_balance_grid.md")
    p.add_argument("--shroud", nargs="+", default=["jenkins", "memoryless"])
    p.add_argument("--breathing", nargs="+", default=["cosine", "response"])
    p.add_argument("--study", default=None, help="H:M,H:M,... truncation study at the default "
                   "laws (instead of the grid)")
    args = p.parse_args()
    os.makedirs(args.cache, exist_ok=True)
    if args.study:
        study(args.cache, [tuple(map(int, x.split(":"))) for x in args.study.split(",")])
        return
    hb = bj.HarmonicBalance(harmonics=args.harmonics)  # at the soft laws
    options = bj.SolveOptions(solver=hb)
    rows = []
    for shroud, breathing in itertools.product(args.shroud, args.breathing):
        disk = disk_of(shroud, breathing)
        t = time.time()
        feats = bj.run_cases(disk, depths=[0.0 if d is None else d for d, _, _ in CASES],
                             locations=[0.0 if l is None else l for _, l, _ in CASES],
                             seeds=[s for _, _, s in CASES], blades=[0] * len(CASES),
                             options=options,
                             run=bj.Run(chunk_size=len(CASES), progress=False))
        seconds = time.time() - t
        for i, (depth, location, seed) in enumerate(CASES):
            ref_h, ref_amp, steady, ref_status = reference(args.cache, shroud, breathing, depth,
                                                           location, seed)
            hb_h = np.asarray(feats.harmonics[i])
            allowance = np.maximum(1e-3 * ref_h, 1e-5 * ref_h[:, :1])
            ratio = (np.abs(hb_h - ref_h) / allowance).max(axis=0)
            amp_ratio = np.asarray(feats.amplitude[i]) / ref_amp
            rows.append((shroud, breathing, depth, location, seed, int(feats.status[i]),
                         int(feats.num_steps[i]), ratio, amp_ratio, ref_status, steady))
            print(rows[-1][:7], np.round(ratio, 3), f"amp ratio {amp_ratio.min():.5f}–"
                  f"{amp_ratio.max():.5f}", flush=True)
        print(f"{shroud}/{breathing}: {seconds:.0f} s for {len(CASES)} HB cases (with compile)",
              flush=True)
    lines = [f"| shroud | breathing | a (mm) | l_c (mm) | seed | HB status | HB iterations | "
             f"worst err/allowance 1x 2x 3x 4x 5x | pass | HB/TI amplitude (min–max over blades) |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for shroud, breathing, d, l, s, st, it, ratio, amp, _, _ in rows:
        depth = "—" if d is None else f"{d * 1e3:g}"
        location = "—" if l is None else f"{l * 1e3:g}"
        lines.append(f"| {shroud} | {breathing} | {depth} | {location} | {s} | {st} | {it} | "
                     + " ".join(f"{r:.3g}" for r in ratio)
                     + f" | {'yes' if st == 0 and ratio.max() <= 1 else 'no'} | "
                     f"{amp.min():.5f}–{amp.max():.5f} |")
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(
        f"<!-- written by sweeps/hb_validation.py --harmonics {args.harmonics} -->\n"
        + "\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
