"""How robust are the paper's key findings to the model's [choice]s and to the mistuning draw?

Findings, each per crack (a, l_c) and mistuning seed, crack in blade 1 (index 0):

- F1  2x appears: the detection indicator (largest 2x/1x over the trunks) exceeds 2 × the same
      disk's uncracked indicator (`SweepResult.detected`).
- F2  the cracked trunk has the largest |change in amplitude| (`located_by_amplitude == 0`).
- F3  the cracked trunk has the largest |change in the 1x peak| (`located_by_1x == 0`).
- F4  the cracked trunk's amplitude grows with depth (strictly, over every depth at l_c = 65 mm)
      and with location (l_c = 65 mm above 15 mm, at every depth); one verdict per seed.
- F5  (Fig 14) the cracked trunk has the largest absolute amplitude of all trunks.
- F6  (Fig 19b, the paper says NO) the cracked trunk has the largest |change in 2x|.

Variants (one [choice] changed from the default each): shroud law MemorylessFriction instead of
JenkinsElement; ResponseBreathing instead of CosineBreathing; crack_base "static" instead of
"rotating"; gaps δ1 = δ2 = 1e-6 and 2e-5 m instead of 5e-6; tenon MacroslipFriction
slip_velocity 3e-4 instead of 1e-3 m/s; JenkinsElement exponent 200 instead of 50.

Cracks: a ∈ {0.2, 0.5, 1.3} mm × l_c ∈ {15, 65} mm from the tip (the key cases are 0.5 and
1.3 mm at 65 mm; 0.2 mm at 15 mm is the shallow, near-tip case where findings may fail).
Seeds: 20 (0–19) for the default variant, 5 (0–4) for each other variant.
Cost (full): 20·7 + 7·5·7 = 385 cases. Measured 58 min wall on 2 cores shared with other jobs
(load 4–8): default 140 cases 463 s, MemorylessFriction 541 s and slip 3e-4 454 s (~4× and ~3×
the steps of a default case), the other variants 115–170 s each, and JenkinsElement(exponent=200)
1427 s, because 8 of its 35 cases stall at the solver's max_steps (see REPRODUCTION.md).
Every variant is checkpointed under --cache, so a rerun only loads. --quick: default and ResponseBreathing, seeds 0–1, a ∈ {0.5, 1.3} mm
× l_c ∈ {15, 65} mm (20 cases, ~1 min).
Uniqueness check (full run): for the default and MemorylessFriction variants, the uncracked
disk of seeds 0–2 is solved again from rest with trunk 1 displaced by 1 µm (12 solves, a few
minutes): a unique steady state gives the same amplitudes; several coexisting steady states
give changes as large as a crack's, which is what breaks localisation under MemorylessFriction.
Output: <variant>.nc per variant (SweepResult.save), robustness.json, robustness.md (the table),
robustness.png.

    python sweeps/robustness.py [--quick] [--out DIR] [--cache DIR] [--docs DIR]
        [--variants default,memoryless,...] [--seeds-default 20] [--seeds-variant 5]
"""

import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import _common as C  # noqa: E402  (enables float64)
import numpy as np  # noqa: E402

import bladejax  # noqa: E402

MM = C.MM

VARIANTS = {
    "default": ("defaults (Jenkins n=50, cosine breathing, rotating base, gaps 5e-6 m, "
                "slip velocity 1e-3 m/s)", {}),
    "memoryless": ("shroud_law = MemorylessFriction()",
                   {"shroud_law": bladejax.MemorylessFriction()}),
    "response": ("breathing_law = ResponseBreathing()",
                 {"breathing_law": bladejax.ResponseBreathing()}),
    "static_base": ('crack_base = "static"', {"crack_base": "static"}),
    "gap_1e-6": ("gap_left = gap_right = 1e-6 m", {"gap_left": 1e-6, "gap_right": 1e-6}),
    "gap_2e-5": ("gap_left = gap_right = 2e-5 m", {"gap_left": 2e-5, "gap_right": 2e-5}),
    "slip_3e-4": ("tenon_law = MacroslipFriction(slip_velocity=3e-4)",
                  {"tenon_law": bladejax.MacroslipFriction(slip_velocity=3e-4)}),
    "jenkins_200": ("shroud_law = JenkinsElement(exponent=200)",
                    {"shroud_law": bladejax.JenkinsElement(exponent=200.0)}),
}

FULL_DEPTHS = np.array([0.2, 0.5, 1.3]) * MM
FULL_LOCATIONS = np.array([15, 65]) * MM
QUICK_DEPTHS = np.array([0.5, 1.3]) * MM
QUICK_LOCATIONS = np.array([15, 65]) * MM
FINDINGS = ("F1", "F2", "F3", "F4", "F5", "F6")


def evaluate(result) -> dict:
    """Per-finding booleans: F1–F3, F5, F6 of shape (D, L, S); F4 of shape (S,)."""
    amp = np.asarray(result.amplitude)                      # (D, L, S, N)
    cracked = amp[..., 0]
    li = C.index_of(result.locations, 65 * MM)
    lo = C.index_of(result.locations, 15 * MM)
    grows_depth = np.all(np.diff(cracked[:, li, :], axis=0) > 0, axis=0)     # (S,)
    grows_loc = np.all(cracked[:, li, :] > cracked[:, lo, :], axis=0)        # (S,)
    d2x = np.abs(result.delta_harmonics[..., 1])
    return {
        "F1": result.detected,
        "F2": result.located_by_amplitude == 0,
        "F3": result.located_by_1x == 0,
        "F4": grows_depth & grows_loc,
        "F4_depth": grows_depth,
        "F4_location": grows_loc,
        "F5": np.argmax(amp, axis=-1) == 0,
        "F6": np.argmax(np.nan_to_num(d2x, nan=-1), axis=-1) == 0,
        "ok": result.ok,
    }


def numbers(result) -> dict:
    """Medians over seeds of the quantities behind the findings, per crack (D, L)."""
    delta = np.abs(result.delta_amplitude)
    d1x = np.abs(result.delta_harmonics[..., 0])
    ref = np.asarray(result.reference.amplitude)              # (S, N)
    ind_ratio = result.detection_indicator / result.reference_indicator[None, None, :]
    return {
        "indicator_over_reference": np.nanmedian(ind_ratio, axis=2),
        "indicator_over_reference_min": np.nanmin(ind_ratio, axis=2),
        "amp_margin": np.nanmedian(delta[..., 0] / np.delete(delta, 0, -1).max(-1), axis=2),
        "amp_margin_min": np.nanmin(delta[..., 0] / np.delete(delta, 0, -1).max(-1), axis=2),
        "1x_margin": np.nanmedian(d1x[..., 0] / np.delete(d1x, 0, -1).max(-1), axis=2),
        "1x_margin_min": np.nanmin(d1x[..., 0] / np.delete(d1x, 0, -1).max(-1), axis=2),
        "reference_indicator_median": float(np.median(result.reference_indicator)),
        # Fig 13 across seeds: mistuning spread of the uncracked amplitudes, rank of trunk 1.
        "reference_spread_percent": 100 * (ref.max(-1) - ref.min(-1)) / ref.mean(-1),
        "reference_max_over_median": ref.max(-1) / np.median(ref, axis=-1),
        "reference_rank_blade1": [C.rank_of(r) for r in ref],
        "max_steadiness": float(np.nanmax(np.asarray(result.steadiness))),
        "mean_steps": float(np.mean(np.asarray(result.num_steps))),
    }


def initial_state_sensitivity(disk, seeds, cache, tag, perturbation=1e-6) -> dict:
    """Is the steady state unique? Solve the uncracked disk from rest and from rest with trunk 1
    displaced by `perturbation` (m); return the largest change of any trunk's amplitude (m) per
    seed. A unique, attracting steady state gives a change at the solver's noise level (nm)."""
    path = None if cache is None else Path(cache) / f"sensitivity-{tag}-{len(seeds)}.npz"
    if path is not None and path.exists():
        with np.load(path) as data:
            return {"seeds": data["seeds"], "max_change": data["max_change"],
                    "wall_s": float(data["wall_s"])}
    t0 = time.perf_counter()
    changes = []
    for seed in seeds:
        y0 = np.zeros((5, disk.n_blades))
        base = bladejax.simulate(disk, None, seed=int(seed), y0=y0)
        y0[1, 0] = perturbation
        kicked = bladejax.simulate(disk, None, seed=int(seed), y0=y0)
        changes.append(float(np.max(np.abs(np.asarray(kicked.amplitude)
                                           - np.asarray(base.amplitude)))))
    out = {"seeds": np.asarray(seeds), "max_change": np.asarray(changes),
           "wall_s": time.perf_counter() - t0}
    if path is not None:
        path.parent.mkdir(parents=True, exist_ok=True)
        np.savez(path, **out)
    return out


def share(x, ok=None) -> float:
    """Share of True in `x`, over the entries where `ok` (NaN if none)."""
    x = np.asarray(x, bool)
    ok = np.ones_like(x) if ok is None else np.broadcast_to(np.asarray(ok, bool), x.shape)
    return float(x[ok].mean()) if ok.any() else float("nan")


def shares_per_crack(values, ok) -> np.ndarray:
    """Share over seeds (last axis) per crack (D, L), counting solved cases only."""
    v = np.where(ok, np.asarray(values, float), np.nan)
    with np.errstate(invalid="ignore"):
        return np.nanmean(v, axis=-1)


def _crack_order(depths, locations):
    """Cracks from the largest, root-most to the shallowest, nearest the tip."""
    return [(d, l_) for l_ in reversed(range(len(locations))) for d in reversed(range(len(depths)))]


def table(report, depths, locations) -> str:
    """Markdown table: per variant, the share of seeds where F1/F2/F3 hold per crack, and F4–F6."""
    cases = _crack_order(depths, locations)
    head = ["variant", "seeds", "failed"]
    head += [f"a={depths[d] / MM:.1f}, l_c={locations[l_] / MM:.0f}: F1/F2/F3" for d, l_ in cases]
    d0, l0 = cases[0]
    head += ["F4", f"F5 ({depths[d0] / MM:.1f}/{locations[l0] / MM:.0f})", "F6 (all)"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for name, rep in report.items():
        sh = rep["share"]
        row = [name, str(rep["n_seeds"]), str(rep["n_failed"])]
        row += ["/".join(f"{sh[f][d][l_]:.2f}" for f in ("F1", "F2", "F3")) for d, l_ in cases]
        row += [f"{sh['F4']:.2f}", f"{sh['F5'][d0][l0]:.2f}", f"{sh['F6_all']:.2f}"]
        lines.append("| " + " | ".join(row) + " |")
    return "\n".join(lines)


def numbers_table(report, depths, locations) -> str:
    """Markdown table of the margins behind F1–F3: median (min) over seeds, per variant, crack."""
    lines = ["| variant | a (mm) | l_c (mm) | 2x indicator / uncracked | Δamp margin | Δ1x margin |",
             "|---|---|---|---|---|---|"]
    for name, rep in report.items():
        nb = rep["numbers"]
        for d, l_ in _crack_order(depths, locations):
            cells = [f"{np.asarray(nb[k])[d, l_]:.3g} ({np.asarray(nb[k + '_min'])[d, l_]:.3g})"
                     for k in ("indicator_over_reference", "amp_margin", "1x_margin")]
            lines.append(f"| {name} | {depths[d] / MM:.1f} | {locations[l_] / MM:.0f} | "
                         + " | ".join(cells) + " |")
    return "\n".join(lines)


def plot(report, depths, locations, out, docs=None):
    plt = C.plt
    cases = [(d, l_) for l_ in range(len(locations)) for d in range(len(depths))]
    cols = [f"{f}\n{depths[d] / MM:.1f}/{locations[l_] / MM:.0f}" for f in ("F1", "F2", "F3", "F5")
            for d, l_ in cases] + ["F4"]
    names = list(report)
    grid = np.array([[report[n]["share"][f][d][l_] for f in ("F1", "F2", "F3", "F5")
                      for d, l_ in cases] + [report[n]["share"]["F4"]] for n in names])
    fig, ax = plt.subplots(figsize=(1.0 + 0.55 * len(cols), 0.9 + 0.42 * len(names)))
    im = ax.imshow(grid, cmap="RdYlGn", vmin=0, vmax=1, aspect="auto")
    for i in range(grid.shape[0]):
        for j in range(grid.shape[1]):
            ax.text(j, i, f"{grid[i, j]:.2f}", ha="center", va="center", fontsize=6)
    ax.set_xticks(range(len(cols)), cols, fontsize=6)
    ax.set_yticks(range(len(names)), [f"{n} ({report[n]['n_seeds']})" for n in names],
                  fontsize=7)
    fig.colorbar(im, ax=ax, label="share of seeds where the finding holds")
    ax.set_title("Robustness of the findings (columns: finding, a mm / $l_c$ mm)", fontsize=9)
    return C.save_figure(fig, out / "robustness.png", docs)


def main(argv=None) -> dict:
    p = C.parser("robustness", __doc__.splitlines()[0])
    p.add_argument("--variants", default=None, help="comma-separated subset of " + ",".join(VARIANTS))
    p.add_argument("--seeds-default", type=int, default=None, help="seeds of the default variant")
    p.add_argument("--seeds-variant", type=int, default=None, help="seeds of each other variant")
    p.add_argument("--no-sensitivity", action="store_true",
                   help="skip the check of the steady state's uniqueness (full run only)")
    args = p.parse_args(argv)
    if args.quick:
        names = ["default", "response"]
        n_def, n_var = 2, 2
        depths, locations = QUICK_DEPTHS, QUICK_LOCATIONS
    else:
        names = list(VARIANTS)
        n_def, n_var = 20, 5
        depths, locations = FULL_DEPTHS, FULL_LOCATIONS
    if args.variants:
        names = args.variants.split(",")
    n_def = args.seeds_default or n_def
    n_var = args.seeds_variant or n_var
    args.out.mkdir(parents=True, exist_ok=True)
    report = {}
    t_all = time.perf_counter()
    for name in names:
        description, kwargs = VARIANTS[name]
        disk = bladejax.Disk(**kwargs)
        seeds = np.arange(n_def if name == "default" else n_var)
        n_cases = len(depths) * len(locations) * len(seeds) + len(seeds)
        result, wall = C.cached_sweep(disk, depths=depths, locations=locations, seeds=seeds,
                                      cache=args.cache, tag=f"robust-{name}",
                                      progress=not args.no_progress,
                                      chunk_size=min(n_cases, 20),
                                      **C.solver_option(args.solver))
        result.save(args.out / f"{name}.nc")
        ev = evaluate(result)
        ok = ev["ok"]                                       # (D, L, S), case and reference
        solved = np.asarray(result.status) == 0             # F4, F5 need no reference
        seed_ok = solved.all(axis=(0, 1))                   # (S,) for F4
        shares = {f: shares_per_crack(ev[f], solved if f == "F5" else ok)
                  for f in ("F1", "F2", "F3", "F5", "F6")}
        n_failed = int((np.asarray(result.status) != 0).sum()
                       + (np.asarray(result.reference.status) != 0).sum())
        report[name] = {
            "description": description, "n_seeds": int(len(seeds)), "n_cases": n_cases,
            "n_failed": n_failed, "wall_s": wall, "all_ok": bool(ok.all()),
            "status_counts": {int(k): int(v) for k, v in zip(*np.unique(np.concatenate([
                np.asarray(result.status).ravel(), np.asarray(result.reference.status)]),
                return_counts=True))},
            "share": {**shares,
                      "F4": share(ev["F4"], seed_ok), "F4_depth": share(ev["F4_depth"], seed_ok),
                      "F4_location": share(ev["F4_location"], seed_ok),
                      "F6_all": share(ev["F6"], ok)},
            "numbers": numbers(result),
        }
        print(f"[{name}] {n_cases} cases ({n_failed} failed) in {wall:.0f} s; "
              + ", ".join(f"{f} {share(ev[f], seed_ok if f == 'F4' else ok):.2f}"
                          for f in FINDINGS), flush=True)
    sensitivity = {}
    if not args.quick and not args.no_sensitivity:
        for name in [n for n in ("default", "memoryless") if n in names]:
            sens = initial_state_sensitivity(bladejax.Disk(**VARIANTS[name][1]),
                                             np.arange(min(n_var, 3)), args.cache, name)
            sensitivity[name] = sens
            print(f"[{name}] steady state after a 1 µm initial kick of trunk 1: largest change "
                  f"of any amplitude per seed (µm) {np.round(sens['max_change'] / 1e-6, 4)}",
                  flush=True)
    md = table(report, depths, locations) + "\n\n" + numbers_table(report, depths, locations)
    legend = ("First table: per crack (a, l_c in mm from the tip), the share of seeds where F1/F2/"
              "F3 hold, over the solved cases (failed: cases with solver status != 0, left out). "
              "F4: share of seeds whose cracked-trunk amplitude grows with depth (at 65 mm) and "
              "with location (15 → 65 mm, every depth). F5 at the deepest, root-most crack. F6 "
              "over all cracks and seeds. Second table: median (min) over seeds of the detection "
              "indicator over the uncracked one (F1 needs > 2), and of |Δ| of the cracked trunk "
              "over the largest |Δ| of the others, for amplitude (F2) and 1x (F3) (> 1 holds).")
    for name, sens in sensitivity.items():
        legend += (f"\n\nUniqueness of the steady state ({name}): a 1 µm initial displacement of "
                   "trunk 1 changes the uncracked steady amplitudes by up to "
                   + ", ".join(f"{v / 1e-6:.3g}" for v in sens["max_change"])
                   + f" µm (seeds {', '.join(str(int(s)) for s in sens['seeds'])}).")
    (args.out / "robustness.md").write_text(md + "\n\n" + legend + "\n")
    fig_path = plot(report, depths, locations, args.out, args.docs)
    total = time.perf_counter() - t_all
    C.write_json({"depths_mm": depths / MM, "locations_mm": locations / MM, "variants": report,
                  "sensitivity": sensitivity,
                  "total_wall_s": total, "figure": str(fig_path)}, args.out / "robustness.json")
    print(md)
    print(legend)
    print(f"total wall {total:.0f} s")
    return {"report": report, "depths": depths, "locations": locations, "total_wall_s": total,
            "table": md}


if __name__ == "__main__":
    main()
