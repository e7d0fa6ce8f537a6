"""Paper Fig 12–15: vibration amplitudes of the blade trunks and their changes due to the crack.

One sweep of the default (Table 1) disk, mistuning seed 0 (σ = 0.01, standing for the lost
Table 2), crack in blade 1 (index 0), on the grid depth × location:
full 10 depths (0.1–2.0 mm) × 10 locations (5–95 mm from the tip) = 100 cracked cases + 1
uncracked reference (~3–6 min on 2 cores); --quick 3 × 3 + 1 (a = 0.5, 1.3, 2.0 mm; l_c = 25, 65,
95 mm). The paper's one-dimensional curves are the slices a = 1.3 mm (against l_c) and
l_c = 65 mm (against a); the full grid also maps where the cracked trunk becomes the largest.

Fig 12: amplitude of every trunk against l_c and a. Fig 13: amplitudes without crack.
Fig 14: amplitudes per trunk with the crack, and the rank of trunk 1 over the grid.
Fig 15: change in amplitude (cracked − uncracked) per trunk, and its margin over the grid.
Output: fig12…fig15 PNGs, sweep.nc (SweepResult.save), findings.json.

    python sweeps/fig12_15_amplitudes.py [--quick] [--out DIR] [--cache DIR] [--docs DIR]
"""

import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import _common as C  # noqa: E402  (enables float64)
import matplotlib  # noqa: E402
import numpy as np  # noqa: E402

MM = C.MM


def slices(result):
    """Indices of the paper's slices: (depth index of a = 1.3 mm, location index of 65 mm)."""
    return C.index_of(result.depths, C.KEY_DEPTH), C.index_of(result.locations, C.KEY_LOCATION)


def first_where(x, flags):
    """Smallest x from which `flags` stays True to the end of the axis (None if never)."""
    flags = np.asarray(flags, bool)
    for i in range(len(flags)):
        if flags[i:].all():
            return float(x[i])
    return None


def findings(result) -> dict:
    n = result.disk.n_blades
    amp = np.asarray(result.amplitude)[:, :, 0]          # (D, L, N)
    ref = np.asarray(result.reference.amplitude)[0]      # (N,)
    delta = result.delta_amplitude[:, :, 0]              # (D, L, N)
    di, li = slices(result)
    a_mm, l_mm = result.depths / MM, result.locations / MM
    largest = np.argmax(amp, axis=-1) == 0               # (D, L)
    rank = np.array([[C.rank_of(amp[d, l]) for l in range(amp.shape[1])]
                     for d in range(amp.shape[0])])
    other = np.abs(np.delete(delta, 0, axis=-1)).max(axis=-1)
    margin = np.abs(delta[..., 0]) / other               # > 1: cracked trunk has largest change
    # Trend of the other trunks: share of monotone curves, and their largest |change| relative to
    # the cracked trunk's change, along the paper's two slices.
    def monotone(y):
        d = np.diff(y)
        return bool(np.all(d > 0) or np.all(d < 0))

    others_mono_l = [monotone(amp[di, :, b]) for b in range(1, n)]
    others_mono_a = [monotone(amp[:, li, b]) for b in range(1, n)]
    return {
        "grid_depths_mm": a_mm, "grid_locations_mm": l_mm, "seed": int(result.seeds[0]),
        "all_ok": bool(result.ok.all()),
        "max_steadiness": float(np.nanmax(np.asarray(result.steadiness))),
        # Fig 12
        "fig12_cracked_amp_increasing_vs_location": bool(np.all(np.diff(amp[di, :, 0]) > 0)),
        "fig12_cracked_amp_increasing_vs_depth": bool(np.all(np.diff(amp[:, li, 0]) > 0)),
        "fig12_cracked_amp_increasing_whole_grid": bool(
            np.all(np.diff(amp[:, :, 0], axis=0) > 0) and np.all(np.diff(amp[:, :, 0], axis=1) > 0)),
        "fig12_cracked_amp_range_vs_location_mm": [float(amp[di, 0, 0] / MM),
                                                   float(amp[di, -1, 0] / MM)],
        "fig12_cracked_amp_range_vs_depth_mm": [float(amp[0, li, 0] / MM),
                                                float(amp[-1, li, 0] / MM)],
        "fig12_others_monotone_share_vs_location": float(np.mean(others_mono_l)),
        "fig12_others_monotone_share_vs_depth": float(np.mean(others_mono_a)),
        "fig12_others_max_change_over_cracked_vs_location": float(
            np.abs(amp[di, :, 1:] - amp[di, :1, 1:]).max()
            / abs(amp[di, -1, 0] - amp[di, 0, 0])),
        "fig12_others_max_change_over_cracked_vs_depth": float(
            np.abs(amp[:, li, 1:] - amp[:1, li, 1:]).max()
            / abs(amp[-1, li, 0] - amp[0, li, 0])),
        # Fig 13
        "fig13_reference_amp_mm": ref / MM,
        "fig13_spread_percent": float(100 * (ref.max() - ref.min()) / ref.mean()),
        "fig13_max_over_median": float(ref.max() / np.median(ref)),
        "fig13_largest_blade_1based": int(np.argmax(ref)) + 1,
        "fig13_rank_of_blade1": C.rank_of(ref),
        # Fig 14
        "fig14_rank_of_blade1_vs_location": rank[di],
        "fig14_rank_of_blade1_vs_depth": rank[:, li],
        "fig14_largest_from_location_mm": first_where(l_mm, largest[di]),
        "fig14_largest_from_depth_mm": first_where(a_mm, largest[:, li]),
        "fig14_largest_share_of_grid": float(largest.mean()),
        "fig14_rank_grid": rank,
        # Fig 15
        "fig15_located_share_of_grid": float(np.mean(result.located_by_amplitude[:, :, 0] == 0)),
        "fig15_margin_min": float(np.nanmin(margin)),
        "fig15_margin_at_key": float(margin[di, li]),
        "fig15_margin_grid": margin,
        "fig15_delta_cracked_at_key_um": float(delta[di, li, 0] / 1e-6),
        "fig15_delta_max_other_at_key_um": float(other[di, li] / 1e-6),
    }


def _bar_rank_title(values, label):
    return f"{label} (trunk 1 rank {C.rank_of(values)} of {len(values)})"


def plot(result, out: Path, docs=None) -> list[Path]:
    plt = C.plt
    n = result.disk.n_blades
    amp = np.asarray(result.amplitude)[:, :, 0] / MM
    ref = np.asarray(result.reference.amplitude)[0] / MM
    delta = result.delta_amplitude[:, :, 0] / 1e-6
    di, li = slices(result)
    a_mm, l_mm = result.depths / MM, result.locations / MM
    styles = C.blade_colors(n)
    paths = []

    # Fig 12: amplitude of every trunk against l_c and a.
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(11, 4), sharey=True)
    for b in range(n):
        a1.plot(l_mm, amp[di, :, b], **styles[b], label=f"trunk {b + 1}")
        a2.plot(a_mm, amp[:, li, b], **styles[b])
    a1.set_xlabel(f"crack distance from the tip $l_c$ (mm), a = {a_mm[di]:.1f} mm")
    a2.set_xlabel(f"crack depth a (mm), $l_c$ = {l_mm[li]:.0f} mm")
    a1.set_ylabel("vibration amplitude (mm)")
    a1.legend(fontsize=6, ncol=3)
    for ax in (a1, a2):
        ax.grid(alpha=0.3)
    fig.suptitle("Fig 12: amplitudes of the trunks (red: cracked trunk 1), seed "
                 f"{int(result.seeds[0])}", fontsize=10)
    paths.append(C.save_figure(fig, out / "fig12_amplitude_vs_crack.png", docs))

    # Fig 13: amplitudes without crack.
    fig, ax = plt.subplots(figsize=(6, 3.4))
    blades = np.arange(1, n + 1)
    ax.bar(blades, ref, color=["C3" if b == 0 else "C0" for b in range(n)])
    ax.set_ylim(ref.min() - 0.3 * (ref.max() - ref.min()), ref.max() + 0.3 * (ref.max() - ref.min()))
    ax.set_xticks(blades)
    ax.set_xlabel("blade trunk")
    ax.set_ylabel("amplitude (mm)")
    ax.set_title(_bar_rank_title(ref, f"Fig 13: no crack, seed {int(result.seeds[0])}"),
                 fontsize=10)
    ax.grid(alpha=0.3, axis="y")
    paths.append(C.save_figure(fig, out / "fig13_amplitude_uncracked.png", docs))

    # Fig 14 / 15: per trunk, one line per crack; plus maps over the grid.
    for fig_no, values, ylabel, name in (
            (14, amp, "amplitude (mm)", "fig14_amplitude_per_blade.png"),
            (15, delta, "change in amplitude (µm)", "fig15_delta_amplitude.png")):
        fig, axes = plt.subplots(1, 3, figsize=(15, 3.8),
                                 gridspec_kw={"width_ratios": [1, 1, 0.85]})
        cm = plt.get_cmap("viridis")
        for j in range(len(l_mm)):
            axes[0].plot(blades, values[di, j], ".-", color=cm(j / max(len(l_mm) - 1, 1)),
                         lw=1, label=f"{l_mm[j]:.0f} mm")
        for i in range(len(a_mm)):
            axes[1].plot(blades, values[i, li], ".-", color=cm(i / max(len(a_mm) - 1, 1)),
                         lw=1, label=f"{a_mm[i]:.1f} mm")
        if fig_no == 14:
            for ax in axes[:2]:
                ax.plot(blades, ref, "k--", lw=1, label="no crack")
        else:
            for ax in axes[:2]:
                ax.axhline(0, color="k", lw=0.6)
        axes[0].set_title(f"against $l_c$, a = {a_mm[di]:.1f} mm", fontsize=9)
        axes[1].set_title(f"against a, $l_c$ = {l_mm[li]:.0f} mm", fontsize=9)
        for ax in axes[:2]:
            ax.set_xticks(blades)
            ax.set_xlabel("blade trunk")
            ax.set_ylabel(ylabel)
            ax.grid(alpha=0.3)
            ax.legend(fontsize=6, ncol=2)
        if fig_no == 14:
            rank = np.array([[C.rank_of(amp[d, l]) for l in range(len(l_mm))]
                             for d in range(len(a_mm))])
            im = axes[2].imshow(rank, origin="lower", cmap="RdYlGn_r", vmin=1, vmax=n,
                                aspect="auto")
            for d in range(len(a_mm)):
                for l_ in range(len(l_mm)):
                    axes[2].text(l_, d, str(rank[d, l_]), ha="center", va="center", fontsize=6)
            axes[2].set_title("rank of trunk 1's amplitude (1 = largest)", fontsize=9)
        else:
            other = np.abs(np.delete(delta, 0, axis=-1)).max(axis=-1)
            margin = np.abs(delta[..., 0]) / other
            im = axes[2].imshow(margin, origin="lower", cmap="viridis", aspect="auto",
                                norm=matplotlib.colors.LogNorm())
            for d in range(len(a_mm)):
                for l_ in range(len(l_mm)):
                    axes[2].text(l_, d, f"{margin[d, l_]:.1f}", ha="center", va="center",
                                 fontsize=5, color="w")
            axes[2].set_title("|Δ trunk 1| / max |Δ other trunks| (log scale)", fontsize=9)
        fig.colorbar(im, ax=axes[2])
        axes[2].set_xticks(range(len(l_mm)), [f"{v:.0f}" for v in l_mm], fontsize=7)
        axes[2].set_yticks(range(len(a_mm)), [f"{v:.1f}" for v in a_mm], fontsize=7)
        axes[2].set_xlabel("$l_c$ (mm)")
        axes[2].set_ylabel("a (mm)")
        fig.suptitle(f"Fig {fig_no}: " + ("amplitudes per trunk with the crack" if fig_no == 14
                                          else "change in amplitude (cracked − uncracked)")
                     + f", seed {int(result.seeds[0])}", fontsize=10)
        paths.append(C.save_figure(fig, out / name, docs))
    return paths


def main(argv=None) -> dict:
    args = C.parser("fig12_15", __doc__.splitlines()[0]).parse_args(argv)
    result, wall = C.grid_sweep(args.quick, args.cache, progress=not args.no_progress,
                                solver=args.solver)
    t0 = time.perf_counter()
    args.out.mkdir(parents=True, exist_ok=True)
    result.save(args.out / "sweep.nc")
    out = findings(result)
    out["figures"] = [str(p) for p in plot(result, args.out, args.docs)]
    out["sweep_wall_s"] = wall
    out["post_s"] = time.perf_counter() - t0
    out["n_cases"] = int(result.depths.size * result.locations.size * result.seeds.size
                         + result.seeds.size)
    C.write_json(out, args.out / "findings.json")
    print(result.summary())
    C.print_findings(out)
    return out


if __name__ == "__main__":
    main()
