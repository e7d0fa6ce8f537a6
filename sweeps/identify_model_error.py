"""Is the crack surrogate's stated error right? (STUDIES.md §2, issue 27.) Its prediction of
every disk of `identify_data.py`'s FOLDER at the disk's true mistuning, blade and ΔC, against
the solve, in units of the stated error (`model_std`); exact sensor, 1x.

    python sweeps/identify_data.py FOLDER            # the solves (once)
    python sweeps/identify_model_error.py FOLDER     # this

Prints, for the cracked and the uncracked reading and for their change (what identification
judges): the RMS of error / stated error (1 if the statement is right), the change's error
taken as independent between the two readings (`identify_crack(model_error="independent")`)
and as correlated pair by pair (`model_corr`, `model_error="pairwise"`); the change's
error's correlation between the two readings per blade, by stiffness loss; and its correlation
between blades, which neither of the two models holds (the default `model_error="full"` does:
`CrackSurrogate.covariance`).
"""

import argparse
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)
import numpy as np  # noqa: E402

import bladejax as bj  # noqa: E402
from bladejax._studies._surrogate import flexibility  # noqa: E402

BINS = (0.0, 0.01, 0.05, 0.15, 1.0)  # stiffness loss 1 − k_c/k_j of the truth


def rms(z):
    return float(np.sqrt(np.mean(np.square(z))))


def main():
    p = argparse.ArgumentParser()
    p.add_argument("folder")
    folder = Path(p.parse_args().folder)
    disk = bj.Disk()
    s = bj.fit_surrogate(bj.load(folder / "surrogate_sweep.nc"))
    d = np.load(folder / "disks.npz")
    n = d["seeds"].size  # cases 0 … n−1 the uncracked references, n … 2n−1 the cracked disks
    dc = flexibility(disk, d["depths"], d["locations"])
    _, _, s0 = s.at(0.0)
    rows = {k: [] for k in ("zc", "zr", "zi", "zp", "ec", "er", "change", "loss")}
    for r in range(n):
        if d["status"][r, 0, 0] != 0 or d["status"][n + r, 0, 0] != 0:
            continue
        dk = np.asarray(bj.mistuning_factors(disk, int(d["seeds"][r])))
        b = int(d["blades"][r])
        pc, pr = (np.asarray(s.predict(b, x, dk))[1] for x in (dc[r], 0.0))
        _, _, sc = s.at(dc[r])
        sc, sr = np.roll(np.asarray(sc)[1], b), np.roll(np.asarray(s0)[1], b)
        rho = np.roll(np.asarray(s.correlation(dc[r]))[1], b)
        ar, ac = d["harmonics"][r, 0, 0, :, 0], d["harmonics"][n + r, 0, 0, :, 0]
        ec, er = ac - pc, ar - pr
        rows["zc"].append(ec / sc)
        rows["zr"].append(er / sr)
        rows["zi"].append((ec - er) / np.sqrt(sc**2 + sr**2))
        rows["zp"].append((ec - er) / np.sqrt(sc**2 + sr**2 - 2 * rho * sc * sr))
        # relative to the cracked blade (index 0 = the cracked one)
        rows["ec"].append(np.roll(ec / sc, -b))
        rows["er"].append(np.roll(er / sr, -b))
        rows["change"].append(np.roll(ec - er, -b))
        rows["loss"].append(float(s.loss_of(dc[r])))
    v = {k: np.asarray(x) for k, x in rows.items()}
    print(f"{v['loss'].size} disks x {disk.n_blades} blades, exact sensor, 1x; "
          "RMS of error / stated error:")
    print(f"  cracked reading {rms(v['zc']):.3f}, uncracked reading {rms(v['zr']):.3f}")
    print(f"  their change: {rms(v['zi']):.3f} taken as independent, {rms(v['zp']):.3f} "
          "correlated pair by pair")
    print("| stiffness loss | disks | RMS change, independent | RMS change, correlated | "
          "correlation of the two readings' errors: cracked blade, neighbours, farthest |")
    print("|---|---|---|---|---|")
    for lo, hi in zip(BINS[:-1], BINS[1:]):
        m = (v["loss"] >= lo) & (v["loss"] < hi)
        emp = [np.corrcoef(v["ec"][m, j], v["er"][m, j])[0, 1] for j in range(disk.n_blades)]
        far = disk.n_blades // 2
        print(f"| {100 * lo:g}–{100 * hi:g} % | {m.sum()} | {rms(v['zi'][m]):.3f} | "
              f"{rms(v['zp'][m]):.3f} | {emp[0]:.3f}, {emp[1]:.3f} / {emp[-1]:.3f}, "
              f"{emp[far]:.3f} |")
    m = v["loss"] >= 0.01
    corr = np.corrcoef(v["change"][m].T)
    off = corr[~np.eye(disk.n_blades, dtype=bool)]
    print(f"change's error between blades (loss >= 1 %, {m.sum()} disks): mean |correlation| "
          f"{np.mean(np.abs(off)):.2f}; cracked blade with each blade: "
          + " ".join(f"{x:+.2f}" for x in corr[0]))


if __name__ == "__main__":
    main()
