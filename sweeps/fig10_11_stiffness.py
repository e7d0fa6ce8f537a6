"""Paper Fig 10–11: the stiffness of the cracked blade trunk.

Fig 10: k(t) of blade 1 (index 0) over three excitation periods — intact k_i, fully open k_c and
the breathing k(t) of the paper's force-synchronous cosine law — for a = 1.3 mm, l_c = 65 mm
(mistuning seed 0, σ = 0.01).
Fig 11: the open-crack stiffness k_c/k_r of the tuned rotating blade against the location l_c
(from the tip) for several depths, and against the depth a for several locations; dashed lines
show the `crack_base="static"` choice (crack flexibility added to the static bending stiffness,
centrifugal stiffening kept).

No time integration: this takes a few seconds. Size: Fig 11 on a 1 mm × 0.05 mm grid
(l_c 0–95 mm, a 0–2.0 mm; --quick: 5 mm × 0.1 mm). Output: fig10_stiffness_time.png,
fig11_stiffness_vs_crack.png, stiffness.nc (xarray), findings.json.

    python sweeps/fig10_11_stiffness.py [--quick] [--out DIR] [--docs docs/figures]
"""

import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import _common as C  # noqa: E402  (enables float64)
import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402
import xarray as xr  # noqa: E402

import bladejax  # noqa: E402

MM = C.MM


def open_stiffness_grid(disk, locations, depths, k):
    """k_c (N/m) on the grid (location, depth) for a blade of stiffness k (N/m)."""
    def one(loc, depth):
        crack = bladejax.Crack(blade=0, depth=depth, location=loc)
        return bladejax.open_crack_stiffness(disk, crack, k)

    f = jax.vmap(jax.vmap(one, in_axes=(None, 0)), in_axes=(0, None))
    return np.asarray(f(jnp.asarray(locations), jnp.asarray(depths)))


def nonlinearity(x, y):
    """Largest distance of a curve from its end-to-end chord, over its total drop (-)."""
    chord = y[0] + (y[-1] - y[0]) * (x - x[0]) / (x[-1] - x[0])
    return float(np.max(np.abs(y - chord)) / abs(y[-1] - y[0]))


def compute(quick: bool = False) -> tuple[xr.Dataset, dict]:
    disk = bladejax.Disk()
    seed = 0
    crack = bladejax.Crack(blade=0, depth=C.KEY_DEPTH, location=C.KEY_LOCATION)
    system = bladejax.assemble(disk, crack, seed)
    period = disk.period
    t = np.linspace(0.0, 3 * period, 181 if quick else 601)
    k_t = np.asarray(jax.vmap(lambda tt: bladejax.breathing_stiffness(tt, system))(jnp.asarray(t)))
    k_intact = np.asarray(bladejax.mistuned_stiffness(disk, seed))
    k_open = np.asarray(system.open_stiffness)
    k_r = float(bladejax.rotating_stiffness(disk))

    step_l, step_a = (5.0, 0.1) if quick else (1.0, 0.05)
    locations = np.arange(0.0, 95.0 + 1e-9, step_l) * MM
    depths = np.arange(0.0, 2.0 + 1e-9, step_a) * MM
    kc_rot = open_stiffness_grid(disk, locations, depths, k_r) / k_r
    kc_static = open_stiffness_grid(bladejax.Disk(crack_base="static"), locations, depths,
                                    k_r) / k_r

    ds = xr.Dataset(
        {
            "k_breathing": (("time", "blade"), k_t, {"units": "N/m",
                            "long_name": "trunk stiffness k_i(t), cosine breathing law"}),
            "k_intact": (("blade",), k_intact, {"units": "N/m", "long_name": "intact k_i"}),
            "k_open": (("blade",), k_open, {"units": "N/m", "long_name": "open-crack k_c"}),
            "kc_ratio": (("location", "depth"), kc_rot, {"units": "1",
                         "long_name": "k_c/k_r, crack_base='rotating' (default)"}),
            "kc_ratio_static": (("location", "depth"), kc_static, {"units": "1",
                                "long_name": "k_c/k_r, crack_base='static'"}),
        },
        coords={"time": ("time", t, {"units": "s"}), "blade": np.arange(disk.n_blades),
                "location": ("location", locations, {"units": "m",
                             "long_name": "crack distance from the tip l_c"}),
                "depth": ("depth", depths, {"units": "m", "long_name": "crack depth a"})},
        attrs={"k_r": k_r, "seed": seed, "crack_depth": C.KEY_DEPTH,
               "crack_location": C.KEY_LOCATION, "crack_blade": 0},
    )

    kb = k_t[:, 0]
    i65 = C.index_of(locations, C.KEY_LOCATION)
    i13 = C.index_of(depths, C.KEY_DEPTH)
    vs_l = kc_rot[:, i13]
    vs_a = kc_rot[i65, :]
    findings = {
        "k_intact_blade0": float(k_intact[0]), "k_open_blade0": float(k_open[0]), "k_r": k_r,
        "breathing_min": float(kb.min()), "breathing_max": float(kb.max()),
        "breathing_within_bounds": bool(kb.min() >= k_open[0] * (1 - 1e-12)
                                        and kb.max() <= k_intact[0] * (1 + 1e-12)),
        "breathing_reaches_both": bool(np.isclose(kb.min(), k_open[0], rtol=1e-4)
                                       and np.isclose(kb.max(), k_intact[0], rtol=1e-4)),
        "other_blades_constant": bool(np.allclose(k_t[:, 1:], k_intact[None, 1:], rtol=1e-14)),
        "kc_ratio_65mm_1p3mm": float(kc_rot[i65, i13]),
        "kc_ratio_65mm_1p3mm_static": float(kc_static[i65, i13]),
        "kc_decreasing_in_location": bool(np.all(np.diff(vs_l) < 0)),
        "kc_decreasing_in_depth": bool(np.all(np.diff(vs_a) < 0)),
        "kc_decreasing_everywhere": bool(np.all(np.diff(kc_rot[1:, :], axis=1) < 0)
                                         and np.all(np.diff(kc_rot[:, 1:], axis=0) < 0)),
        "nonlinearity_vs_location": nonlinearity(locations, vs_l),
        "nonlinearity_vs_depth": nonlinearity(depths, vs_a),
        "kc_ratio_95mm_2mm": float(kc_rot[-1, -1]),
        "kc_ratio_5mm_0p1mm": float(open_stiffness_grid(disk, [5 * MM], [0.1 * MM], k_r)[0, 0]
                                    / k_r),
    }
    return ds, findings


def plot(ds: xr.Dataset, out: Path, docs=None) -> list[Path]:
    plt = C.plt
    t_ms = ds.time.values * 1e3
    kb = ds.k_breathing.values[:, 0] / 1e3
    ki = float(ds.k_intact[0]) / 1e3
    kc = float(ds.k_open[0]) / 1e3
    fig, ax = plt.subplots(figsize=(6.5, 3.4))
    ax.plot(t_ms, np.full_like(t_ms, ki), color="C0", lw=1.6, label="intact trunk $k_i$")
    ax.plot(t_ms, np.full_like(t_ms, kc), color="C2", lw=1.6, ls="--", label="open crack $k_c$")
    ax.plot(t_ms, kb, color="C3", lw=1.6, label="breathing crack $k_i(t)$")
    ax.set_xlabel("time (ms)")
    ax.set_ylabel("stiffness of trunk 1 (kN/m)")
    ax.set_title(f"Fig 10: a = {ds.crack_depth / MM:.1f} mm, $l_c$ = {ds.crack_location / MM:.0f} "
                 f"mm, seed {ds.seed}", fontsize=10)
    ax.legend(fontsize=8, loc="lower right")
    ax.grid(alpha=0.3)
    p1 = C.save_figure(fig, out / "fig10_stiffness_time.png", docs)

    fig, (a1, a2) = plt.subplots(1, 2, figsize=(10, 3.6), sharey=True)
    loc_mm = ds.location.values / MM
    dep_mm = ds.depth.values / MM
    for i, a in enumerate([0.5, 1.0, 1.3, 2.0]):
        j = int(np.argmin(np.abs(dep_mm - a)))
        a1.plot(loc_mm, ds.kc_ratio.values[:, j], color=f"C{i}", label=f"a = {dep_mm[j]:.2f} mm")
        a1.plot(loc_mm, ds.kc_ratio_static.values[:, j], color=f"C{i}", ls=":", lw=1)
    for i, loc in enumerate([25, 45, 65, 95]):
        j = int(np.argmin(np.abs(loc_mm - loc)))
        a2.plot(dep_mm, ds.kc_ratio.values[j, :], color=f"C{i}", label=f"$l_c$ = {loc_mm[j]:.0f} mm")
        a2.plot(dep_mm, ds.kc_ratio_static.values[j, :], color=f"C{i}", ls=":", lw=1)
    a1.set_xlabel("crack distance from the tip $l_c$ (mm)")
    a2.set_xlabel("crack depth a (mm)")
    a1.set_ylabel("$k_c / k_r$")
    for ax in (a1, a2):
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    fig.suptitle("Fig 11: open-crack stiffness (solid: crack_base='rotating', dotted: 'static')",
                 fontsize=10)
    p2 = C.save_figure(fig, out / "fig11_stiffness_vs_crack.png", docs)
    return [p1, p2]


def main(argv=None) -> dict:
    args = C.parser("fig10_11", __doc__.splitlines()[0]).parse_args(argv)
    t0 = time.perf_counter()
    ds, findings = compute(args.quick)
    args.out.mkdir(parents=True, exist_ok=True)
    ds.to_netcdf(args.out / "stiffness.nc")
    figures = plot(ds, args.out, args.docs)
    findings["runtime_s"] = time.perf_counter() - t0
    findings["figures"] = [str(p) for p in figures]
    C.write_json(findings, args.out / "findings.json")
    for k, v in findings.items():
        print(f"{k}: {v}")
    return findings


if __name__ == "__main__":
    main()
