"""Paper Fig 16–17: response spectra of every blade trunk without and with a breathing crack.

Uses the depth × location grid of sweeps/fig12_15_amplitudes.py (default disk, seed 0; loaded
from the shared --cache when that script ran first, else solved here: full 101 cases, ~3–6 min;
--quick 10 cases). Figures are drawn for the key crack a = 1.3 mm at l_c = 65 mm from the tip;
the findings are also evaluated over the whole grid.

Fig 16: spectrum of each trunk without crack. Fig 17: the same with the crack.
fig17_even_harmonics.png: per trunk, 2x/1x and 4x/1x without and with the crack.
Output: the PNGs, spectra.nc (the SweepResult), findings.json.

    python sweeps/fig16_17_spectra.py [--quick] [--out DIR] [--cache DIR] [--docs DIR]
"""

import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import _common as C  # noqa: E402  (enables float64)
import numpy as np  # noqa: E402

MM = C.MM


def findings(result, di, li) -> dict:
    ref = np.asarray(result.reference.harmonics)[0]          # (N, 5)
    cr = np.asarray(result.harmonics)[:, :, 0]                # (D, L, N, 5)
    rel_ref = ref / ref[:, :1]
    rel = cr / cr[..., :1]
    key = rel[di, li]
    rise2 = rel[..., 1] / rel_ref[None, None, :, 1]           # (D, L, N)
    rise4 = rel[..., 3] / rel_ref[None, None, :, 3]
    return {
        "crack_depth_mm": float(result.depths[di] / MM),
        "crack_location_mm": float(result.locations[li] / MM),
        # Fig 16: the uncracked disk
        "fig16_ref_ratio_2x_max": float(rel_ref[:, 1].max()),
        "fig16_ref_ratio_3x_min": float(rel_ref[:, 2].min()),
        "fig16_ref_ratio_4x_max": float(rel_ref[:, 3].max()),
        "fig16_ref_ratio_5x_min": float(rel_ref[:, 4].min()),
        "fig16_odd_over_even_min": float(np.minimum(rel_ref[:, 2], rel_ref[:, 4]).min()
                                         / np.maximum(rel_ref[:, 1], rel_ref[:, 3]).max()),
        # Fig 17: with the key crack
        "fig17_ratio_2x_per_blade": key[:, 1],
        "fig17_ratio_4x_per_blade": key[:, 3],
        "fig17_ratio_3x_per_blade": key[:, 2],
        "fig17_rise_2x_min_over_blades": float(rise2[di, li].min()),
        "fig17_rise_4x_min_over_blades": float(rise4[di, li].min()),
        "fig17_2x_over_4x_min_over_blades": float((key[:, 1] / key[:, 3]).min()),
        "fig17_2x_above_4x_share_of_blades": float(np.mean(key[:, 1] > key[:, 3])),
        "fig17_2x_above_4x_share_of_grid_blades": float(np.mean(rel[..., 1] > rel[..., 3])),
        "fig17_2x_rises_on_every_blade_share_of_grid": float(np.mean(
            (rise2 > 2).all(axis=-1))),
        "fig17_2x_rises_at_all_on_every_blade_share_of_grid": float(np.mean(
            (rise2 > 1).all(axis=-1))),
        "fig17_4x_rises_on_every_blade_share_of_grid": float(np.mean(
            (rise4 > 2).all(axis=-1))),
        "fig17_2x_rises_on_cracked_blade_share_of_grid": float(np.mean(rise2[..., 0] > 2)),
        "fig17_detected_share_of_grid": float(np.mean(result.detected[:, :, 0])),
        "detection_indicator_grid": result.detection_indicator[:, :, 0],
        "reference_indicator": float(result.reference_indicator[0]),
        "rise_2x_min_over_blades_grid": rise2.min(axis=-1),
    }


def plot_panels(orders, spectra, title, path, docs, marks):
    plt = C.plt
    n = spectra.shape[0]
    fig, axes = plt.subplots(3, 4, figsize=(13, 7), sharex=True, sharey=True)
    for b in range(n):
        ax = axes.flat[b]
        ax.semilogy(orders[1:], spectra[b, 1:] / 1e-6, lw=0.8, color="C3" if b == 0 else "C0")
        for k in marks:
            ax.axvline(k, color="0.7", lw=0.5, zorder=0)
        ax.set_title(f"trunk {b + 1}" + (" (cracked)" if b == 0 and "with" in title else ""),
                     fontsize=8)
        ax.set_ylim(1e-3, 3e3)
        ax.set_xticks(range(0, 7))
        ax.grid(alpha=0.2)
    for ax in axes[-1]:
        ax.set_xlabel("frequency / excitation frequency")
    for ax in axes[:, 0]:
        ax.set_ylabel("amplitude (µm)")
    fig.suptitle(title, fontsize=10)
    return C.save_figure(fig, path, docs)


def plot(result, di, li, out: Path, docs=None) -> list[Path]:
    plt = C.plt
    wp = result.options.window_periods
    ref = np.asarray(result.reference.spectrum)[0]
    cr = np.asarray(result.spectrum)[di, li, 0]
    orders = np.arange(ref.shape[-1]) / wp
    a, l_ = result.depths[di] / MM, result.locations[li] / MM
    paths = [
        plot_panels(orders, ref, f"Fig 16: spectra without crack, seed {int(result.seeds[0])}",
                    out / "fig16_spectra_uncracked.png", docs, (1, 3, 5)),
        plot_panels(orders, cr, f"Fig 17: spectra with a breathing crack in trunk 1, a = {a:.1f} "
                    f"mm, $l_c$ = {l_:.0f} mm, seed {int(result.seeds[0])}",
                    out / "fig17_spectra_cracked.png", docs, (1, 2, 3, 4, 5)),
    ]
    h_ref = np.asarray(result.reference.harmonics)[0]
    h_cr = np.asarray(result.harmonics)[di, li, 0]
    blades = np.arange(1, h_ref.shape[0] + 1)
    fig, axes = plt.subplots(1, 2, figsize=(11, 3.6), sharey=True)
    for ax, k in zip(axes, (2, 4)):
        ax.bar(blades - 0.2, h_ref[:, k - 1] / h_ref[:, 0], 0.4, label="no crack", color="0.6")
        ax.bar(blades + 0.2, h_cr[:, k - 1] / h_cr[:, 0], 0.4, label="breathing crack",
               color=["C3" if b == 0 else "C0" for b in range(len(blades))])
        ax.set_yscale("log")
        ax.set_ylim(0.5 * min((h_ref[:, 1:4:2] / h_ref[:, :1]).min(),
                              (h_cr[:, 1:4:2] / h_cr[:, :1]).min()), None)
        ax.set_xticks(blades)
        ax.set_xlabel("blade trunk")
        ax.set_title(f"{k}x / 1x", fontsize=9)
        ax.grid(alpha=0.3, axis="y")
    axes[0].set_ylabel("harmonic / 1x (-)")
    axes[0].legend(fontsize=8)
    fig.suptitle(f"Even harmonics without and with the crack (a = {a:.1f} mm, $l_c$ = {l_:.0f} mm)",
                 fontsize=10)
    paths.append(C.save_figure(fig, out / "fig17_even_harmonics.png", docs))
    return paths


def main(argv=None) -> dict:
    return C.run_grid_figure("fig16_17", __doc__, "spectra.nc", findings, plot, argv)


if __name__ == "__main__":
    main()
