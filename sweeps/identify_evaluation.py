"""The identification study (STUDIES.md §2, issue 27): every disk of `identify_data.py`'s
FOLDER identified per sensor, against the largest-change rule; a table and figures.

    python sweeps/identify_data.py FOLDER        # the solves (once)
    python sweeps/identify_evaluation.py FOLDER  # this: identifications, table, figures

Per sensor and disk: the baseline is the reference (draw 0) and the current reading the
cracked disk (draw 0); for false identifications, the current reading is the reference's second
reading (draw 1, new noise). Writes FOLDER/evaluation.txt, FOLDER/evaluation.npz and
FOLDER/identify_*.png.
"""

import argparse
import time
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)
import numpy as np  # noqa: E402

import bladejax as bj  # noqa: E402
from bladejax._studies._identify import MODEL_ERRORS  # noqa: E402
from bladejax._studies._surrogate import flexibility  # noqa: E402
from bladejax._io._plots import _figure  # noqa: E402

SENSORS = (bj.ExactSensor(), bj.WhiteNoise(5e-6), bj.TipTiming.equally_spaced(12, std=5e-6))
BINS = (0.0, 0.01, 0.05, 0.15, 1.0)  # stiffness loss 1 − k_c/k_j of the truth


def main():
    p = argparse.ArgumentParser()
    p.add_argument("folder")
    p.add_argument("--features", default="1x")
    p.add_argument("--limit", type=int, default=None, help="first N disks only")
    p.add_argument("--model-error", default="full", choices=MODEL_ERRORS,
                   help="identify_crack(model_error=...): the surrogate's error in the two "
                   "readings independent, correlated pair by pair, or its full covariance")
    p.add_argument("--surrogate", default=None, help="a surrogate sweep file other than "
                   "FOLDER/surrogate_sweep.nc")
    args = p.parse_args()
    folder = Path(args.folder)
    features = tuple(args.features.split(","))
    tag = "_".join(features) + ("" if args.model_error == "full" else "_" + args.model_error)
    if args.surrogate is not None:
        tag += "_" + Path(args.surrogate).stem
    disk = bj.Disk()
    t = time.perf_counter()
    s = bj.fit_surrogate(bj.load(args.surrogate or folder / "surrogate_sweep.nc"))
    fit_s = time.perf_counter() - t
    d = np.load(folder / "disks.npz")
    n = d["seeds"].size if args.limit is None else args.limit
    amp, harm, status = d["amplitude"], d["harmonics"], d["status"]
    n_all = d["seeds"].size
    ok = (status[:n_all, 0, 0] == 0) & (status[n_all:, 0, 0] == 0)
    dc = flexibility(disk, d["depths"], d["locations"])
    k = np.asarray(bj.mistuned_stiffness(disk, 0))  # replaced per disk below
    rows, lines = {}, []
    times = []
    for si, sensor in enumerate(SENSORS):
        rec = {key: [] for key in ("verdict", "p_true", "p_none", "loss", "loss_lo", "loss_hi",
                                   "dc_lo", "dc_hi", "depth", "depth_lo", "depth_hi", "loc",
                                   "loc_lo", "loc_hi", "largest", "argmax", "false_id",
                                   "p_none_healthy", "true_loss", "blade", "ok")}
        for r in range(n):
            if not ok[r]:
                continue
            base = (amp[r, si, 0], harm[r, si, 0])
            cur = (amp[n_all + r, si, 0], harm[n_all + r, si, 0])
            again = (amp[r, si, 1], harm[r, si, 1])
            t = time.perf_counter()
            res = bj.identify_crack(disk, base, cur, surrogate=s, sensor=sensor,
                                    features=features, model_error=args.model_error)
            times.append(time.perf_counter() - t)
            healthy = bj.identify_crack(disk, base, again, surrogate=s, sensor=sensor,
                                        features=features, model_error=args.model_error)
            b = int(d["blades"][r])
            kb = float(bj.mistuned_stiffness(disk, int(d["seeds"][r]))[b])
            rec["true_loss"].append(dc[r] * kb / (1 + dc[r] * kb))
            rec["blade"].append(b)
            rec["verdict"].append(res.verdict)
            rec["argmax"].append(res.map_blade)
            rec["p_true"].append(res.blade_probability[b])
            rec["p_none"].append(res.no_crack_probability)
            rec["loss"].append(res.stiffness_loss[0])
            rec["loss_lo"].append(res.stiffness_loss[1])
            rec["loss_hi"].append(res.stiffness_loss[2])
            rec["dc_lo"].append(res.flexibility[1])
            rec["dc_hi"].append(res.flexibility[2])
            rec["depth"].append(res.depth[0])
            rec["depth_lo"].append(res.depth[1])
            rec["depth_hi"].append(res.depth[2])
            rec["loc"].append(res.location[0])
            rec["loc_lo"].append(res.location[1])
            rec["loc_hi"].append(res.location[2])
            rec["largest"].append(int(np.argmax(np.abs(cur[1][:, 0] - base[1][:, 0]))))
            rec["false_id"].append(healthy.verdict >= 0)
            rec["p_none_healthy"].append(healthy.no_crack_probability)
        rec = {key: np.asarray(v) for key, v in rec.items()}
        rows[sensor.label] = rec
        idx = np.flatnonzero(ok[:n])
        tl, blade = rec["true_loss"], rec["blade"]
        m = len(tl)
        right = rec["verdict"] == blade
        lines.append(f"## {sensor.label} ({m} disks; features {', '.join(features)})")
        lines.append(f"correct blade (verdict of N + 1 hypotheses): {right.mean():.3f}; "
                     f"most probable blade: {(rec['argmax'] == blade).mean():.3f}; "
                     f"largest change in 1x: {(rec['largest'] == blade).mean():.3f}; "
                     f"'no crack' verdicts: {(rec['verdict'] < 0).mean():.3f}")
        lines.append("| true stiffness loss | disks | verdict right | most probable blade | "
                     "largest change in 1x | no crack said |")
        lines.append("|---|---|---|---|---|---|")
        for lo, hi in zip(BINS[:-1], BINS[1:]):
            sel = (tl >= lo) & (tl < hi)
            if sel.any():
                lines.append(f"| {100 * lo:g}–{100 * hi:g} % | {sel.sum()} | "
                             f"{right[sel].mean():.2f} | {(rec['argmax'] == blade)[sel].mean():.2f}"
                             f" | {(rec['largest'] == blade)[sel].mean():.2f} | "
                             f"{(rec['verdict'] < 0)[sel].mean():.2f} |")
        dcs = dc[idx]
        cover_dc = (rec["dc_lo"] <= dcs) & (dcs <= rec["dc_hi"])
        cover_a = (rec["depth_lo"] <= d["depths"][idx]) & (d["depths"][idx] <= rec["depth_hi"])
        cover_l = ((rec["loc_lo"] <= d["locations"][idx])
                   & (d["locations"][idx] <= rec["loc_hi"]))
        sig = tl >= 0.01
        lines.append(f"90 % interval coverage (given a crack), all disks: ΔC {cover_dc.mean():.3f},"
                     f" depth {cover_a.mean():.3f}, location {cover_l.mean():.3f}; disks with "
                     f"loss >= 1 % ({sig.sum()}): ΔC {cover_dc[sig].mean():.3f}, depth "
                     f"{cover_a[sig].mean():.3f}, location {cover_l[sig].mean():.3f}")
        err = rec["loss"] - tl
        lines.append(f"stiffness loss error (median estimate − truth), loss >= 1 %: median |err| "
                     f"{100 * np.median(np.abs(err[sig])):.3g} % points, 90th percentile "
                     f"{100 * np.quantile(np.abs(err[sig]), 0.9):.3g}; width of the 90 % "
                     f"interval: median {100 * np.median((rec['loss_hi'] - rec['loss_lo'])[sig]):.3g}"
                     " % points")
        lines.append(f"depth error: median |err| {1e3 * np.median(np.abs(rec['depth'] - d['depths'][idx])):.3g} mm"
                     f" (interval width median {1e3 * np.median(rec['depth_hi'] - rec['depth_lo']):.3g} mm);"
                     f" location: median |err| {1e3 * np.median(np.abs(rec['loc'] - d['locations'][idx])):.3g} mm"
                     f" (width {1e3 * np.median(rec['loc_hi'] - rec['loc_lo']):.3g} mm)")
        lines.append(f"false identifications on the uncracked disks read twice: "
                     f"{rec['false_id'].mean():.3f} ({rec['false_id'].sum()} of {m}); "
                     f"median P(no crack) there {np.median(rec['p_none_healthy']):.3f}")
        lines.append("")
    lines.append(f"surrogate fit {fit_s:.1f} s; identification: median {np.median(times):.3f} s"
                 f" ({len(times)} runs)")
    text = "\n".join(lines)
    print(text)
    (folder / f"evaluation_{tag}.txt").write_text(text + "\n")
    np.savez(folder / f"evaluation_{tag}.npz",
             **{f"{lab}/{k}": v for lab, rec in rows.items() for k, v in rec.items()})
    fig = _figure(figsize=(4.2 * len(rows), 3.6))
    axes = fig.subplots(1, len(rows), squeeze=False, sharey=True)
    for ax, (lab, rec) in zip(axes[0], rows.items()):
        tl = 100 * rec["true_loss"]
        ax.errorbar(tl, 100 * rec["loss"], yerr=[100 * (rec["loss"] - rec["loss_lo"]),
                                                 100 * (rec["loss_hi"] - rec["loss"])],
                    fmt="o", ms=2.5, lw=0.6, alpha=0.7)
        ax.plot([0, tl.max()], [0, tl.max()], "k:", lw=0.8)
        wrong = rec["verdict"] != rec["blade"]
        ax.plot(tl[wrong], 100 * rec["loss"][wrong], "rx", ms=4, label="blade not named")
        ax.set_xlabel("true stiffness loss (%)")
        ax.set_title(lab, fontsize=9)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    axes[0, 0].set_ylabel("identified (median, 90 % interval) (%)")
    fig.savefig(folder / f"identify_loss_{tag}.png", dpi=120, bbox_inches="tight")


if __name__ == "__main__":
    main()
