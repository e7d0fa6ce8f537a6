"""Paper Fig 18–20: 1x, 2x, 3x peaks of every blade trunk and their changes due to the crack.

Uses the depth × location grid of sweeps/fig12_15_amplitudes.py (default disk, seed 0; loaded
from the shared --cache when that script ran first, else solved here: full 10 × 10 + 1 cases,
~3–6 min; --quick 3 × 3 + 1).

Fig 18: 1x/2x/3x peaks per trunk against l_c (a = 1.3 mm). Fig 19: their changes (cracked −
uncracked) against l_c. Fig 20: the changes against a (l_c = 65 mm), the paper showing Δ1x.
Findings: the rank of trunk 1 in each absolute peak, and the share of cracks for which trunk 1
has the largest |change| of 1x, 2x, 3x (on the two slices and over the whole grid).
Output: the PNGs, harmonics.nc (the SweepResult), findings.json.

    python sweeps/fig18_20_harmonics.py [--quick] [--out DIR] [--cache DIR] [--docs DIR]
"""

import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import _common as C  # noqa: E402  (enables float64)
import numpy as np  # noqa: E402

MM = C.MM


def findings(result, di, li) -> dict:
    h = np.asarray(result.harmonics)[:, :, 0]             # (D, L, N, 5)
    dh = result.delta_harmonics[:, :, 0]                   # (D, L, N, 5)
    out = {"crack_depth_mm_for_location_slice": float(result.depths[di] / MM),
           "crack_location_mm_for_depth_slice": float(result.locations[li] / MM)}
    for k in (1, 2, 3):
        ranks_l = [C.rank_of(h[di, j, :, k - 1]) for j in range(h.shape[1])]
        ranks_a = [C.rank_of(h[i, li, :, k - 1]) for i in range(h.shape[0])]
        top = np.argmax(np.abs(dh[..., k - 1]), axis=-1) == 0     # (D, L)
        other = np.abs(np.delete(dh[..., k - 1], 0, axis=-1)).max(axis=-1)
        margin = np.abs(dh[..., 0, k - 1]) / other
        out.update({
            f"fig18_rank_blade1_{k}x_vs_location": ranks_l,
            f"fig18_rank_blade1_{k}x_vs_depth": ranks_a,
            f"fig18_blade1_largest_{k}x_share_of_grid": float(np.mean(
                np.argmax(h[..., k - 1], axis=-1) == 0)),
            f"fig19_blade1_largest_delta_{k}x_share_vs_location": float(top[di].mean()),
            f"fig20_blade1_largest_delta_{k}x_share_vs_depth": float(top[:, li].mean()),
            f"blade1_largest_delta_{k}x_share_of_grid": float(top.mean()),
            f"delta_{k}x_margin_min_vs_location": float(margin[di].min()),
            f"delta_{k}x_margin_min_vs_depth": float(margin[:, li].min()),
            f"delta_{k}x_margin_grid": margin,
        })
    out["delta_1x_blade1_positive_share_of_grid"] = float(np.mean(dh[..., 0, 0] > 0))
    out["located_by_1x_share_of_grid"] = float(np.mean(result.located_by_1x[:, :, 0] == 0))
    return out


def _curves(ax, x, y, styles, ylabel, xlabel, scale=1e-6, log=False):
    for b in range(y.shape[-1]):
        (ax.semilogy if log else ax.plot)(x, np.abs(y[:, b]) / scale if log else y[:, b] / scale,
                                          **styles[b], label=f"trunk {b + 1}")
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.grid(alpha=0.3)


def plot(result, di, li, out: Path, docs=None) -> list[Path]:
    plt = C.plt
    n = result.disk.n_blades
    h = np.asarray(result.harmonics)[:, :, 0]
    dh = result.delta_harmonics[:, :, 0]
    a_mm, l_mm = result.depths / MM, result.locations / MM
    styles = C.blade_colors(n)
    xl = f"$l_c$ (mm), a = {a_mm[di]:.1f} mm"
    xa = f"a (mm), $l_c$ = {l_mm[li]:.0f} mm"
    paths = []
    specs = (
        (18, "fig18_peaks_vs_location.png", l_mm, h[di], xl, "{k}x peak (µm)", True,
         "1x/2x/3x peaks per trunk against the crack location"),
        (19, "fig19_delta_peaks_vs_location.png", l_mm, dh[di], xl, "change in {k}x peak (µm)",
         False, "changes in the 1x/2x/3x peaks against the crack location"),
        (20, "fig20_delta_peaks_vs_depth.png", a_mm, dh[:, li], xa, "change in {k}x peak (µm)",
         False, "changes in the 1x/2x/3x peaks against the crack depth"),
    )
    for fig_no, name, x, values, xlabel, ylabel, log, title in specs:
        fig, axes = plt.subplots(1, 3, figsize=(15, 3.9))
        for k, ax in zip((1, 2, 3), axes):
            _curves(ax, x, values[..., k - 1], styles, ylabel.format(k=k), xlabel,
                    log=log and k > 1)
            if not log:
                ax.axhline(0, color="k", lw=0.5)
        axes[0].legend(fontsize=6, ncol=3)
        fig.suptitle(f"Fig {fig_no}: {title} (red: cracked trunk 1), seed {int(result.seeds[0])}",
                     fontsize=10)
        paths.append(C.save_figure(fig, out / name, docs))
    return paths


def main(argv=None) -> dict:
    return C.run_grid_figure("fig18_20", __doc__, "harmonics.nc", findings, plot, argv)


if __name__ == "__main__":
    main()
