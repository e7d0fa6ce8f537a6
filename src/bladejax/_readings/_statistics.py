"""The statistics of a Monte Carlo study, computed once from its raw features (MODEL.md §7).

All measured, none assumed; everything on the host in numpy (float64):

- 2x indicator: the largest 2x/1x ratio over the blades (`_study.indicator`).
- Population criterion: flagged when the indicator exceeds a threshold set from the healthy
  population, the (1 − `false_alarm_target`) quantile of the references' indicators (or given).
  Its false-alarm rate is reported three ways: in-sample (equal to the target by construction,
  reported only as a check), leave-one-out over the references (each reference against the
  threshold of the others: an honest estimate), and on the hold-out healthy disks.
- Per-disk criterion: flagged when the indicator exceeds `detection_factor` × the same disk's
  uncracked indicator (as `SweepResult.detected`); false alarms from the second inspection.
- Localisation: the blade with the largest |change in amplitude|, or in 1x, is the cracked one.
- POD vs depth per location and criterion: hit/miss per (depth, realisation), fitted by
  `fit_pod` (log-logistic by default, MIL-HDBK-1823A) giving a50, a90 and a90/95; a fit that is
  not defined (all hits, all misses, separated data) gives its message, never an error.
- ROC of the 2x indicator: cracked cases of each (depth, location) against all uncracked ones.
"""

import dataclasses

import numpy as np

from ._pod import AbstractPODLink, fit_pod
from .._status import Status
from ._study import indicator, located, masked, rate

CRITERIA = ("population", "per_disk")
ROC_POINTS = 201

def population_thresholds(reference_indicator, quantile: float) -> np.ndarray:
    """Per sensor, the `quantile` of the finite reference indicators (NaN if there are none)."""
    out = []
    for vals in reference_indicator:
        vals = vals[np.isfinite(vals)]
        out.append(np.quantile(vals, quantile) if vals.size else np.nan)
    return np.asarray(out)


def leave_one_out_rate(values, quantile: float) -> float:
    """Fraction of `values` above the `quantile` of the others (NaN for fewer than 2 values).

    The threshold of value i is `np.quantile(np.delete(values, i), quantile)`, which reads only
    the two order statistics of the other values next to the quantile's position k: it is the
    same for every i whose rank is below k − 3 and for every i whose rank is above k + 3. Those
    two thresholds and the (at most) seven in between are each computed exactly as written
    above, so the rate is bit for bit the O(n²) loop's in O(n log n).
    """
    values = np.asarray(values)
    n = values.size
    if n < 2:
        return np.nan
    rank = np.empty(n, np.int64)
    rank[np.argsort(values, kind="stable")] = np.arange(n)
    k = int(np.floor((n - 2) * quantile))  # position in the n − 1 other values
    lo, hi = max(k - 3, 0), min(k + 3, n - 1)
    # rank class: 0 = below lo, 1 + (r − lo) = each rank in [lo, hi], last = above hi
    classes = np.where(rank < lo, 0, np.where(rank > hi, hi - lo + 2, 1 + rank - lo))
    thresholds = np.empty(hi - lo + 3)
    for c in range(hi - lo + 3):
        members = np.nonzero(classes == c)[0]
        if members.size:  # any member: they all leave the same two order statistics
            thresholds[c] = np.quantile(np.delete(values, members[0]), quantile)
    flags = values > thresholds[classes]
    return float(np.mean(flags))


def pod_fits(depths, ok, detected: dict, link: AbstractPODLink) -> dict:
    """POD fits per (sensor index, criterion, location index): a `PODFit`, or the message of why
    the data do not define one (str). `detected[criterion]` and `ok`: (sensor, depth, location,
    realisation)."""
    out = {}
    depths = np.asarray(depths, dtype=float)
    for c in CRITERIA:
        for s in range(ok.shape[0]):
            for j in range(ok.shape[2]):
                ok_sj = ok[s, :, j, :]
                sizes = np.broadcast_to(depths[:, None], ok_sj.shape)[ok_sj]
                hits = detected[c][s, :, j, :][ok_sj]
                try:
                    out[(s, c, j)] = fit_pod(sizes, hits, link=link)
                except (ValueError, RuntimeError) as err:
                    out[(s, c, j)] = str(err) or type(err).__name__
    return out


def pod_table(fits: dict, ok, detected: dict) -> dict:
    """POD numbers as arrays (sensor, criterion, location): a50, a90, a90_95 (m), mu (ln m),
    sigma (-), n_inspections, n_hits, and message ("ok" or why the fit is undefined)."""
    shape = (ok.shape[0], len(CRITERIA), ok.shape[2])
    table = {k: np.full(shape, np.nan) for k in ("a50", "a90", "a90_95", "mu", "sigma")}
    table["n_inspections"] = np.zeros(shape, np.int64)
    table["n_hits"] = np.zeros(shape, np.int64)
    table["message"] = np.full(shape, "ok", dtype=object)
    for (s, c, j), fit in fits.items():
        i = (s, CRITERIA.index(c), j)
        ok_sj = ok[s, :, j, :]
        table["n_inspections"][i] = int(ok_sj.sum())
        table["n_hits"][i] = int((detected[c][s, :, j, :] & ok_sj).sum())
        if isinstance(fit, str):
            table["message"][i] = fit
            continue
        table["a50"][i], table["a90"][i] = fit.a50, fit.a90
        table["a90_95"][i] = fit.a90_95
        table["mu"][i], table["sigma"][i] = fit.mu, fit.sigma
    return table


def roc(cracked_indicator, uncracked: list, n_points: int = ROC_POINTS) -> dict:
    """ROC of the 2x indicator: the threshold swept over quantiles of the pooled indicators.

    `cracked_indicator` (sensor, depth, location, realisation); `uncracked`: per sensor, the
    finite indicators of every uncracked case. **Returns** dict of arrays: `threshold` (sensor,
    point); `false_positive_rate` (sensor, point) on all uncracked cases; `true_positive_rate`
    (sensor, depth, location, point); `auc` (sensor, depth, location), the exact Mann–Whitney
    area P(cracked > uncracked) + P(equal)/2.
    """
    n_s, n_d, n_l = cracked_indicator.shape[:3]
    thr = np.full((n_s, n_points + 1), np.nan)
    fpr = np.full((n_s, n_points + 1), np.nan)
    tpr = np.full((n_s, n_d, n_l, n_points + 1), np.nan)
    auc = np.full((n_s, n_d, n_l), np.nan)
    for s in range(n_s):
        neg = uncracked[s]
        pos_all = cracked_indicator[s]
        pooled = np.concatenate([neg, pos_all[np.isfinite(pos_all)]])
        if pooled.size == 0 or neg.size == 0:
            continue
        grid = np.quantile(pooled, np.linspace(0.0, 1.0, n_points))
        thr[s] = np.concatenate([[-np.inf], grid])
        fpr[s] = (neg[None, :] > thr[s][:, None]).mean(axis=1)
        for i in range(n_d):
            for j in range(n_l):
                pos = pos_all[i, j][np.isfinite(pos_all[i, j])]
                if pos.size == 0:
                    continue
                tpr[s, i, j] = (pos[None, :] > thr[s][:, None]).mean(axis=1)
                auc[s, i, j] = (np.mean(pos[:, None] > neg[None, :])
                                + 0.5 * np.mean(pos[:, None] == neg[None, :]))
    return {"threshold": thr, "false_positive_rate": fpr, "true_positive_rate": tpr, "auc": auc}


@dataclasses.dataclass(frozen=True, eq=False)
class MonteCarloStatistics:
    """Every statistic of a study (numpy; leading axes as `MonteCarloResult` documents them).

    A plain frozen dataclass, not a pytree: a result holds it as one opaque value, computed
    once from the result's raw features (`statistics`).
    """

    ok: np.ndarray
    reference_ok: np.ndarray
    healthy_ok: np.ndarray
    detection_indicator: np.ndarray
    reference_indicator: np.ndarray
    reference_repeat_indicator: np.ndarray
    healthy_indicator: np.ndarray
    thresholds: np.ndarray
    detected: np.ndarray
    detected_per_disk: np.ndarray
    false_alarm_in_sample: np.ndarray
    false_alarm_loo: np.ndarray
    false_alarm_healthy: np.ndarray
    false_alarm_per_disk: np.ndarray
    detection_rate: np.ndarray
    detection_rate_per_disk: np.ndarray
    delta_amplitude: np.ndarray
    delta_1x: np.ndarray
    located_by_amplitude: np.ndarray
    located_by_1x: np.ndarray
    localisation_rate_amplitude: np.ndarray
    localisation_rate_1x: np.ndarray
    n_ok: np.ndarray
    uncracked_indicator: list
    fits: dict
    pod: dict
    roc_curves: dict


def statistics(*, cracked, reference, reference_repeat, healthy, blades, depths,
               n_healthy: int, false_alarm_target: float, threshold, detection_factor: float,
               pod_link: AbstractPODLink) -> MonteCarloStatistics:
    """Every statistic of a study from its raw Features (leading axes: sensor, then depth,
    location, realisation / realisation / healthy)."""
    n_sensors = np.asarray(reference.status).shape[0]
    ok = ((np.asarray(cracked.status) == Status.OK)
          & (np.asarray(reference.status) == Status.OK)[:, None, None, :])
    reference_ok = np.asarray(reference.status) == Status.OK
    healthy_ok = np.asarray(healthy.status) == Status.OK
    ind = np.where(ok, indicator(cracked.harmonics), np.nan)
    ref_ind = np.where(reference_ok, indicator(reference.harmonics), np.nan)
    repeat_ind = np.where(reference_ok, indicator(reference_repeat.harmonics), np.nan)
    healthy_ind = np.where(healthy_ok, indicator(healthy.harmonics), np.nan)
    quantile = 1.0 - false_alarm_target
    thresholds = (np.asarray(threshold, dtype=float) if threshold is not None
                  else population_thresholds(ref_ind, quantile))
    detected = ind > thresholds[:, None, None, None]
    detected_per_disk = ind > detection_factor * ref_ind[:, None, None, :]
    fa_in = rate(ref_ind > thresholds[:, None], reference_ok)
    if threshold is not None:
        fa_loo = fa_in
    else:
        fa_loo = np.asarray([leave_one_out_rate(v[np.isfinite(v)], quantile) for v in ref_ind])
    fa_healthy = (np.full(n_sensors, np.nan) if n_healthy == 0
                  else rate(healthy_ind > thresholds[:, None], healthy_ok))
    fa_per_disk = rate(repeat_ind > detection_factor * ref_ind, reference_ok)
    delta_amplitude = masked(np.asarray(cracked.amplitude)
                             - np.asarray(reference.amplitude)[:, None, None], ok)
    delta_1x = masked(np.asarray(cracked.harmonics)[..., 0]
                      - np.asarray(reference.harmonics)[..., 0][:, None, None], ok)
    by_amplitude, by_1x = located(delta_amplitude), located(delta_1x)
    uncracked = []
    for s in range(n_sensors):
        vals = np.concatenate([ref_ind[s], healthy_ind[s]])
        uncracked.append(vals[np.isfinite(vals)])
    by_criterion = {"population": detected, "per_disk": detected_per_disk}
    fits = pod_fits(depths, ok, by_criterion, pod_link)
    return MonteCarloStatistics(
        ok=ok, reference_ok=reference_ok, healthy_ok=healthy_ok, detection_indicator=ind,
        reference_indicator=ref_ind, reference_repeat_indicator=repeat_ind,
        healthy_indicator=healthy_ind, thresholds=thresholds, detected=detected,
        detected_per_disk=detected_per_disk, false_alarm_in_sample=fa_in,
        false_alarm_loo=fa_loo, false_alarm_healthy=fa_healthy,
        false_alarm_per_disk=fa_per_disk, detection_rate=rate(detected, ok),
        detection_rate_per_disk=rate(detected_per_disk, ok), delta_amplitude=delta_amplitude,
        delta_1x=delta_1x, located_by_amplitude=by_amplitude, located_by_1x=by_1x,
        localisation_rate_amplitude=rate(by_amplitude == np.asarray(blades), ok),
        localisation_rate_1x=rate(by_1x == np.asarray(blades), ok), n_ok=ok.sum(axis=-1),
        uncracked_indicator=uncracked, fits=fits, pod=pod_table(fits, ok, by_criterion),
        roc_curves=roc(ind, uncracked))
