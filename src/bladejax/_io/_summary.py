"""Plain-text summaries of every kind of result (`SweepResult.summary`,
`MonteCarloResult.summary`): read the results' stored arrays, compute nothing new.

Blades are numbered 1 … N here, as in the paper and on the figures (`_plots.py`); the Python API
and the array axes index them 0 … N−1, so blade k here is index k − 1 there."""

import numpy as np

from .._status import Status
from .._config import name_of
from .._readings._statistics import CRITERIA


def sweep_summary(result) -> str:
    """Per case: depth, location, seed, 2x indicator vs reference, detected, located blades."""
    lines = [f"{'depth mm':>8} {'loc mm':>7} {'seed':>5} {'2x/1x':>9} {'ref 2x/1x':>10} "
             f"{'detected':>8} {'by amp':>6} {'by 1x':>5} {'status':<6}"]
    ind, ref = result.detection_indicator, result.reference_indicator
    det, la, l1 = result.detected, result.located_by_amplitude, result.located_by_1x
    status = np.asarray(result.cracked.status)
    ref_status = np.asarray(result.reference.status)
    blade = result.crack_blade
    for i, d in enumerate(result.depths):
        for j, loc in enumerate(result.locations):
            for k, s in enumerate(result.seeds):
                st = Status(int(status[i, j, k]) or int(ref_status[k]))
                # blade number 1 … N as on the figures; "-" where a failed case located none
                mark = lambda b: (  # noqa: E731
                    "- " if b < 0 else f"{b + 1:d}{'*' if b == blade else ' '}")
                lines.append(
                    f"{d * 1e3:8.2f} {loc * 1e3:7.1f} {int(s):5d} {ind[i, j, k]:9.2e} "
                    f"{ref[k]:10.2e} {('yes' if det[i, j, k] else 'no'):>8} "
                    f"{mark(int(la[i, j, k])):>6} {mark(int(l1[i, j, k])):>5} "
                    f"{'ok' if st == Status.OK else st.message:<6}")
    lines.append(f"(blades numbered 1-{result.disk.n_blades} as on the figures; * = the cracked "
                 f"blade {blade + 1}, index {blade} in Python; detection: 2x/1x above "
                 f"{result.detection_factor:g} x the uncracked disk's)")
    if result.warm_start is not None:
        lines.append(f"(cracked cases warm-started: {result.warm_start} transient periods from "
                     "their seed's uncracked steady state)")
    return "\n".join(lines)


def _pct(x) -> str:
    return "   n/a" if not np.isfinite(x) else f"{100 * x:5.1f}%"


def mm(x) -> str:
    return "n/a" if not np.isfinite(x) else ("inf" if np.isinf(x) else f"{x * 1e3:.3f} mm")


def montecarlo_summary(res) -> str:
    n_r = res.n_realisations
    n_h = np.asarray(res.healthy_seeds).size
    seeds = np.asarray(res.seeds)
    blades = (f"random blade per realisation (blade_seed {res.blade_seed})" if res.random_blade
              else f"crack in blade {int(np.asarray(res.blades)[0]) + 1} (index "
                   f"{int(np.asarray(res.blades)[0])} in Python)")
    lines = [f"Monte Carlo study: {n_r} mistuning realisations (seeds {seeds.min()}-{seeds.max()}"
             f", sigma = {res.disk.mistuning_std:g}), {blades}, {res.disk.n_blades} blades; "
             f"{n_h} hold-out healthy disks; noise_seed {res.noise_seed}; "
             f"{res.n_failed} failed solves.",
             f"Solve: {res.options.transient_periods} transient + {res.options.window_periods} "
             f"window periods, {res.options.samples_per_period} samples/period."]
    thr = res.thresholds
    fa_in, fa_loo = res.false_alarm_in_sample, res.false_alarm_loo
    fa_h, fa_pd = res.false_alarm_healthy, res.false_alarm_per_disk
    pod = res.pod_table()
    auc = res.roc()["auc"]
    for s, label in enumerate(res.sensor_labels):
        lines.append("")
        lines.append(f"== sensor: {label}")
        how = ("given" if res.threshold is not None else
               f"{res.threshold_quantile:g} quantile of the {int(res.reference_ok[s].sum())} "
               "uncracked references")
        lines.append(f"population threshold: 2x/1x > {thr[s]:.4g} ({how})")
        lines.append(f"false alarms, population: in-sample {_pct(fa_in[s]).strip()}"
                     + (" (= target by construction)" if res.threshold is None else "")
                     + f", leave-one-out {_pct(fa_loo[s]).strip()}, hold-out "
                     + (f"{_pct(fa_h[s]).strip()} of {n_h}" if n_h else "n/a")
                     + f"; per-disk criterion ({res.detection_factor:g}x own): "
                     f"{_pct(fa_pd[s]).strip()} (second inspection of the references)")
        lines.append(f"{'loc mm':>7} {'depth mm':>8} {'n':>5} {'detect':>7} {'det/disk':>8} "
                     f"{'loc amp':>7} {'loc 1x':>7} {'AUC':>6}")
        for j, loc in enumerate(np.asarray(res.locations)):
            for i in np.argsort(np.asarray(res.depths)):  # the table by depth
                dep = np.asarray(res.depths)[i]
                lines.append(
                    f"{loc * 1e3:7.1f} {dep * 1e3:8.3f} {int(res.n_ok[s, i, j]):5d} "
                    f"{_pct(res.detection_rate[s, i, j]):>7} "
                    f"{_pct(res.detection_rate_per_disk[s, i, j]):>8} "
                    f"{_pct(res.localisation_rate_amplitude[s, i, j]):>7} "
                    f"{_pct(res.localisation_rate_1x[s, i, j]):>7} {auc[s, i, j]:6.3f}")
        for c_i, c in enumerate(CRITERIA):
            for j, loc in enumerate(np.asarray(res.locations)):
                msg = pod["message"][s, c_i, j]
                head = f"POD ({name_of(res.pod_link)}, {c} criterion) at {loc * 1e3:.0f} mm: "
                if msg != "ok":
                    lines.append(head + f"no fit ({msg})")
                else:
                    lines.append(head + f"a50 = {mm(pod['a50'][s, c_i, j])}, a90 = "
                                 f"{mm(pod['a90'][s, c_i, j])}, a90/95 = "
                                 f"{mm(pod['a90_95'][s, c_i, j])} "
                                 f"({pod['n_hits'][s, c_i, j]}/{pod['n_inspections'][s, c_i, j]}"
                                 " hits)")
    return "\n".join(lines)
