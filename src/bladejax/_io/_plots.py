"""Figures (matplotlib): the paper's kinds from a SweepResult, and the POD, rate and ROC curves
of a MonteCarloResult; `plot_sweep` / `plot_montecarlo` save them as PNG files.

Every figure is a `matplotlib.figure.Figure` made directly, never through pyplot: no backend
is chosen or switched (a notebook keeps its own), no figure is registered in pyplot's global
list (nothing to close), and PNG files are written by the Agg canvas that `savefig` picks for
the format, on servers and in CI alike.

Blades are labelled 1 … N on the figures, as in the paper; in code they are 0 … N−1. Every
blade has a colour of its own (`blade_colors`), the same on every figure.
"""

import os
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from .._readings._statistics import CRITERIA
from ._summary import mm

if TYPE_CHECKING:  # matplotlib is imported on the first figure, not with bladejax
    from matplotlib.figure import Figure


def _figure(**kwargs) -> "Figure":
    from matplotlib.figure import Figure

    return Figure(**kwargs)


def blade_colors(n: int) -> list:
    """One RGBA colour per blade, no two alike: matplotlib's default cycle repeats after 10, so
    with 12 blades blades 2 and 12 were drawn in the same blue. Up to 20 blades: the 10 tab10
    hues, then their light tab20 partners (neighbouring blades differ in hue); more: a cyclic
    colormap sampled `n` times."""
    from matplotlib import colormaps

    if n <= 20:
        tab20 = colormaps["tab20"].colors
        return [(*tab20[i], 1.0) for i in [*range(0, 20, 2), *range(1, 20, 2)][:n]]
    return [colormaps["hsv"](k / n) for k in range(n)]


def _save(figures: dict, folder, prefix: str = "") -> list[Path]:
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    paths = []
    for name, fig in figures.items():
        paths.append(folder / f"{prefix}{name}.png")
        fig.savefig(paths[-1], dpi=120, bbox_inches="tight")
    return paths


def spectra_figure(result, *, depth_index: int = -1, location_index: int = -1,
                   seed_index: int = 0) -> "Figure":
    """Spectra of every blade trunk without and with the crack (paper Fig 16–17)."""
    idx = (depth_index, location_index, seed_index)
    n = result.disk.n_blades
    orders = np.arange(np.asarray(result.spectrum).shape[-1]) / result.options.window_periods
    cols = 4
    rows = int(np.ceil(n / cols))
    fig = _figure(figsize=(3.2 * cols, 2.2 * rows))
    axes = fig.subplots(rows, cols, sharex=True, squeeze=False)
    ref = np.asarray(result.reference.spectrum)[seed_index]
    cracked = np.asarray(result.spectrum)[idx]
    for b in range(n):
        ax = axes.flat[b]
        ax.semilogy(orders[1:], ref[b, 1:] * 1e3, lw=0.9, label="no crack")
        ax.semilogy(orders[1:], cracked[b, 1:] * 1e3, lw=0.9, label="breathing crack")
        ax.set_title(f"blade {b + 1}" + (" (cracked)" if b == result.crack_blade else ""),
                     fontsize=9)
        ax.set_ylim(1e-6, None)
        ax.grid(alpha=0.3)
    for ax in axes.flat[n:]:
        ax.axis("off")
    for ax in axes[-1]:
        ax.set_xlabel("frequency / excitation frequency")
    for ax in axes[:, 0]:
        ax.set_ylabel("amplitude (mm)")
    axes.flat[0].legend(fontsize=7)
    d = result.depths[idx[0]] * 1e3
    loc = result.locations[idx[1]] * 1e3
    fig.suptitle(f"Blade trunk spectra, crack a = {d:.2f} mm at l_c = {loc:.0f} mm from the tip, "
                 f"seed {int(result.seeds[seed_index])}")
    return fig


def amplitudes_figure(result, *, depth_index: int = -1, location_index: int = -1,
                      seed_index: int = 0) -> "Figure":
    """Bars per blade: amplitude without/with crack and its change (paper Fig 13–15)."""
    idx = (depth_index, location_index, seed_index)
    n = result.disk.n_blades
    blades = np.arange(1, n + 1)
    ref = np.asarray(result.reference.amplitude)[seed_index] * 1e3
    cracked = np.asarray(result.amplitude)[idx] * 1e3
    delta = result.delta_amplitude[idx] * 1e3
    d1x = result.delta_harmonics[idx][:, 0] * 1e3
    fig = _figure(figsize=(11, 3.6))
    ax1, ax2 = fig.subplots(1, 2)
    ax1.bar(blades - 0.2, ref, 0.4, label="no crack")
    ax1.bar(blades + 0.2, cracked, 0.4, label="breathing crack")
    shown = np.concatenate([ref, cracked])
    shown = shown[np.isfinite(shown)]  # a failed case has NaN features: nothing to scale to
    if shown.size:
        ax1.set_ylim(0.9 * shown.min(), 1.05 * shown.max())
    ax1.set_ylabel("amplitude (mm)")
    ax1.legend(fontsize=8)
    colors = blade_colors(n)
    # each blade in its own colour; the cracked blade's bars outlined in black
    edges = [1.5 if b == result.crack_blade else 0.0 for b in range(n)]
    ax2.bar(blades - 0.2, delta, 0.4, color=colors, edgecolor="k", linewidth=edges,
            label="Δ amplitude")
    ax2.bar(blades + 0.2, d1x, 0.4, color=[(*c[:3], 0.5) for c in colors], edgecolor="k",
            linewidth=edges, label="Δ 1x peak (light)")
    ax2.axhline(0, color="k", lw=0.6)
    ax2.set_ylabel("change (mm)")
    ax2.legend(fontsize=8)
    for ax in (ax1, ax2):
        ax.set_xlabel("blade")
        ax.set_xticks(blades)
        ax.grid(alpha=0.3, axis="y")
    d = result.depths[idx[0]] * 1e3
    loc = result.locations[idx[1]] * 1e3
    fig.suptitle(f"Crack in blade {result.crack_blade + 1}: a = {d:.2f} mm, l_c = {loc:.0f} mm, "
                 f"seed {int(result.seeds[seed_index])} (black outline: cracked blade)")
    return fig


def feature_curves_figure(result, *, along: str = "depth", index: int = -1,
                          seed_index: int = 0, feature: str = "delta_amplitude") -> "Figure":
    """A feature of every blade against crack depth or location (paper Fig 12, 14, 15, 18–20).

    `along` is "depth" (at location `index`) or "location" (at depth `index`); `feature` one of
    "amplitude", "delta_amplitude", "harmonic1".."harmonic5", "delta_harmonic1".."5".
    """
    if along not in ("depth", "location"):
        raise ValueError(f"along = {along!r}: allowed 'depth' or 'location'.")
    values, label = _feature_values(result, feature)
    values = values[:, :, seed_index]  # (depth, location, blade)
    if along == "depth":
        x, y = result.depths * 1e3, values[:, index]
        xlabel = f"crack depth a (mm), l_c = {result.locations[index] * 1e3:.0f} mm"
    else:
        x, y = result.locations * 1e3, values[index]
        xlabel = f"crack distance from tip l_c (mm), a = {result.depths[index] * 1e3:.2f} mm"
    fig = _figure(figsize=(6.5, 4))
    ax = fig.subplots()
    colors = blade_colors(result.disk.n_blades)
    for b in range(result.disk.n_blades):
        cracked = b == result.crack_blade
        ax.plot(x, y[:, b] * 1e3, "o-" if cracked else ".-", lw=2.2 if cracked else 0.8,
                color=colors[b], label=f"blade {b + 1}" + (" (cracked)" if cracked else ""))
    ax.set_xlabel(xlabel)
    ax.set_ylabel(label + " (mm)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=6, ncol=3)
    return fig


def _feature_values(result, feature: str):
    if feature == "amplitude":
        return np.asarray(result.amplitude), "amplitude"
    if feature == "delta_amplitude":
        return result.delta_amplitude, "change in amplitude"
    for prefix, source, label in (("delta_harmonic", result.delta_harmonics, "change in {k}x peak"),
                                  ("harmonic", np.asarray(result.harmonics), "{k}x peak")):
        if feature.startswith(prefix) and feature[len(prefix):].isdigit():
            k = int(feature[len(prefix):])
            if 1 <= k <= source.shape[-1]:
                return source[..., k - 1], label.format(k=k)
    raise ValueError(f"feature = {feature!r}: allowed amplitude, delta_amplitude, harmonic1..5, "
                     "delta_harmonic1..5.")


def sweep_figures(result) -> dict[str, "Figure"]:
    """The standard figures of a sweep, by name: "spectra", "amplitudes" and, along each axis
    with several values, "<feature>_vs_<depth|location>"."""
    figures = {"spectra": spectra_figure(result), "amplitudes": amplitudes_figure(result)}
    for along, size in (("depth", result.depths.size), ("location", result.locations.size)):
        if size > 1:
            for feature in ("amplitude", "delta_amplitude", "delta_harmonic1", "delta_harmonic2"):
                figures[f"{feature}_vs_{along}"] = feature_curves_figure(
                    result, along=along, feature=feature)
    return figures


def plot_sweep(result, folder: str | os.PathLike) -> list[Path]:
    """The standard set of figures of a sweep (`sweep_figures`), as PNG files in `folder`."""
    return _save(sweep_figures(result), folder)


def plot_montecarlo(res, folder: str | os.PathLike, *,
                    prefix: str = "montecarlo_") -> list[Path]:
    """The figures of a study (`montecarlo_figures`), as PNG files `<prefix><name>.png`."""
    return _save(montecarlo_figures(res), folder, prefix)


def montecarlo_figures(res) -> dict[str, "Figure"]:
    """The figures of a study, by name: "pod" (POD curves with the 95% lower band and the hit
    rates), "rates_depth" (detection and localisation rates vs depth), "rates_location" (vs
    location, if several) and "roc" (ROC curves of the 2x indicator)."""
    figures = {}
    order = np.argsort(np.asarray(res.depths))  # curves by depth, whatever the input order
    depths_mm = np.asarray(res.depths)[order] * 1e3
    locs = np.asarray(res.locations)
    n_s = len(res.sensors)
    from matplotlib import colormaps, rcParams

    colors = rcParams["axes.prop_cycle"].by_key()["color"]
    fits = res.pod_fits()

    # POD curves
    fig = figures["pod"] = _figure(figsize=(5.2 * len(CRITERIA), 3.8))
    axes = fig.subplots(1, len(CRITERIA), squeeze=False)
    a_grid = np.geomspace(depths_mm.min() * 0.5, min(depths_mm.max() * 1.5,
                                                     res.disk.thickness * 1e3 * 0.99), 200) * 1e-3
    for c_i, c in enumerate(CRITERIA):
        ax = axes[0, c_i]
        for s in range(n_s):
            for j in range(locs.size):
                col = colors[(s * locs.size + j) % len(colors)]
                name = res.sensor_labels[s] + (f", {locs[j] * 1e3:.0f} mm" if locs.size > 1 else "")
                rate = (res.detection_rate if c == "population"
                        else res.detection_rate_per_disk)[s, order, j]
                # dots side by side (the sensors share depths): a small shift per curve
                shift = 1.0 + 0.012 * (s * locs.size + j - 0.5 * (n_s * locs.size - 1))
                ax.plot(depths_mm * shift, rate, "o", color=col, ms=4)
                fit = fits[(s, c, j)]
                if isinstance(fit, str):
                    ax.plot([], [], "o", color=col, label=f"{name} (no fit)")
                    continue
                ax.plot(a_grid * 1e3, fit.pod(a_grid), "-", color=col,
                        label=f"{name}: a90 {fit.a90 * 1e3:.2f}, a90/95 "
                              f"{mm(fit.a90_95).replace(' mm', '')} mm")
                ax.plot(a_grid * 1e3, fit.pod_lower(a_grid), "--", color=col, lw=0.8)
        ax.axhline(0.9, color="0.5", lw=0.6, ls=":")
        ax.set_xlabel("crack depth a (mm)")
        ax.set_ylabel("probability of detection")
        ax.set_ylim(-0.03, 1.03)
        ax.set_title(f"POD, {c.replace('_', '-')} criterion (dots: rates; --: 95% lower)",
                     fontsize=9)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="lower right")

    # rates vs depth (and location)
    rates = (("detection (population)", res.detection_rate),
             ("detection (per disk)", res.detection_rate_per_disk),
             ("located by amplitude", res.localisation_rate_amplitude),
             ("located by 1x", res.localisation_rate_1x))
    fig = figures["rates_depth"] = _figure(figsize=(4.6 * n_s, 3.6))
    axes = fig.subplots(1, n_s, squeeze=False, sharey=True)
    for s in range(n_s):
        ax = axes[0, s]
        for k, (name, arr) in enumerate(rates):
            for j in range(locs.size):
                ax.plot(depths_mm, arr[s, order, j], marker="os^v"[k], ms=4, color=colors[k],
                        ls=["-", "--", ":", "-."][j % 4],
                        label=name + (f", {locs[j] * 1e3:.0f} mm" if locs.size > 1 else ""))
        ax.set_title(res.sensor_labels[s], fontsize=9)
        ax.set_xlabel("crack depth a (mm)")
        ax.set_ylim(-0.03, 1.03)
        ax.grid(alpha=0.3)
    axes[0, 0].set_ylabel("rate over realisations")
    axes[0, 0].legend(fontsize=7)
    if locs.size > 1:
        fig = figures["rates_location"] = _figure(figsize=(4.6 * n_s, 3.6))
        axes = fig.subplots(1, n_s, squeeze=False, sharey=True)
        for s in range(n_s):
            ax = axes[0, s]
            for k, (name, arr) in enumerate(rates):
                for i in range(depths_mm.size):
                    ax.plot(locs * 1e3, arr[s, order[i], :], marker="os^v"[k], ms=4,
                            color=colors[k], alpha=0.4 + 0.6 * (i + 1) / depths_mm.size,
                            label=name if i == depths_mm.size - 1 else None)
            ax.set_title(res.sensor_labels[s] + " (darker = deeper)", fontsize=9)
            ax.set_xlabel("crack distance from tip l_c (mm)")
            ax.set_ylim(-0.03, 1.03)
            ax.grid(alpha=0.3)
        axes[0, 0].set_ylabel("rate over realisations")
        axes[0, 0].legend(fontsize=7)

    # ROC
    roc = res.roc()
    fig = figures["roc"] = _figure(figsize=(4.0 * n_s, 3.8))
    axes = fig.subplots(1, n_s, squeeze=False)
    cmap = colormaps["viridis"]
    for s in range(n_s):
        ax = axes[0, s]
        for j in range(locs.size):
            for i in range(depths_mm.size):
                ax.plot(roc["false_positive_rate"][s], roc["true_positive_rate"][s, order[i], j],
                        color=cmap(i / max(depths_mm.size - 1, 1)), lw=1.0,
                        ls=["-", "--", ":", "-."][j % 4],
                        label=f"{depths_mm[i]:.2f} mm" + (f", {locs[j] * 1e3:.0f} mm"
                                                          if locs.size > 1 else "")
                        + f" (AUC {roc['auc'][s, order[i], j]:.2f})")
        ax.plot([0, 1], [0, 1], color="0.6", lw=0.6, ls=":")
        ax.axvline(res.false_alarm_target, color="0.5", lw=0.6, ls="--")
        ax.set_xlabel("false-alarm rate (uncracked disks)")
        ax.set_ylabel("detection rate")
        ax.set_title(f"ROC of the 2x indicator, {res.sensor_labels[s]}", fontsize=9)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=6, loc="lower right")
    return figures


def _runs(mask: np.ndarray) -> list[slice]:
    """Maximal runs of equal values of a boolean array, as slices overlapping by one point (so a
    dashed unstable stretch and the solid stable one meet)."""
    edges = np.flatnonzero(np.diff(mask.astype(int))) + 1
    starts = np.concatenate([[0], edges])
    ends = np.concatenate([edges + 1, [mask.size]])
    return [slice(int(a), int(min(b, mask.size))) for a, b in zip(starts, ends)]


def response_figure(curves: dict, *, blades=None) -> "Figure":
    """Amplitude against excitation frequency, every blade in its colour, one line style per
    curve (first solid-thin, second thick, e.g. healthy and cracked), unstable stretches
    dashed; a fold is a black dot (issue 26). `curves`: label → `FrequencyResponse`."""
    fig = _figure(figsize=(9, 4.8))
    ax = fig.subplots()
    first = next(iter(curves.values()))
    n = first.amplitude.shape[1]
    colors = blade_colors(n)
    widths = (0.9, 2.0, 1.4, 0.6)
    for c_idx, (label, curve) in enumerate(curves.items()):
        f, amp = curve.frequency_hz, curve.amplitude * 1e3
        # solid where stable or where no stability was computed (multipliers NaN)
        stable = np.asarray(curve.stable, bool) | np.isnan(curve.multipliers[:, 0].real)
        for b in range(n) if blades is None else blades:
            for run in _runs(stable):
                ax.plot(f[run], amp[run, b], color=colors[b], lw=widths[c_idx % len(widths)],
                        ls="-" if stable[run.start] else "--")
        folds = np.flatnonzero(curve.fold)
        if folds.size:
            ax.plot(f[folds], amp[folds].max(axis=1), "ko", ms=3)
        ax.plot([], [], color="0.3", lw=widths[c_idx % len(widths)],
                label=f"{label} ({curve.stop}, {curve.n_points} points)")
    for b in range(n) if blades is None else blades:
        ax.plot([], [], color=colors[b], lw=3, label=f"blade {b + 1}")
    ax.plot([], [], color="0.3", ls="--", label="unstable (Floquet)")
    ax.set_xlabel("excitation frequency (Hz)")
    ax.set_ylabel("trunk amplitude (max − min)/2 (mm)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, ncol=2)
    sweep = "speed (k_r(Ω) re-assembled)" if first.sweep == "rpm" else "frequency at fixed rpm"
    fig.suptitle(f"Forced response by harmonic balance continuation, {sweep}")
    return fig


def plot_response(curves: dict, folder: str | os.PathLike) -> list[Path]:
    """Save `response_figure(curves)` as response.png in `folder`."""
    return _save({"response": response_figure(curves)}, folder)
