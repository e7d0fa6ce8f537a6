"""The results of the studies, and everything at their boundary: `SweepResult` and
`MonteCarloResult` (frozen: the Monte Carlo statistics are computed once, when the result is
made), labelled xarray Datasets, netCDF/zarr files and `load`. Summaries are in `_summary.py`,
figures in `_plots.py`; the studies that fill these results are `_sweep.py` and
`_montecarlo.py`."""

import dataclasses
import json
import os
from pathlib import Path

import equinox as eqx
import numpy as np
from jaxtyping import Array, Float, Int

from .._model._disk import Disk
from .._solvers._features import FEATURE_NAMES, Features, detection_indicator, forwarded
from .._config import TYPE, from_dict, from_name, to_dict
from ._netcdf import (
    config_attributes,
    config_from_attributes,
    features_dataset,
    open_dataset,
    save_dataset,
)
from ._layout import MONTECARLO, SWEEP, derived
from ._plots import montecarlo_figures, plot_montecarlo, sweep_figures
from .._readings._pod import AbstractPODLink, LogLogisticLink
from .._readings._sensors import AbstractSensor
from .._engine._solve import SolveOptions
from .._status import Status
from .._readings._statistics import (
    CRITERIA,
    ROC_POINTS,
    MonteCarloStatistics,
    roc,
    statistics,
)
from .._readings._study import FEATURE_FIELDS, located, masked
from ._summary import montecarlo_summary, sweep_summary

_STATISTIC_NAMES = frozenset(f.name for f in dataclasses.fields(MonteCarloStatistics))


class SweepResult(eqx.Module):
    """Features of a grid of cracked cases and of the uncracked reference of every seed.

    Arrays of the cracked cases have leading axes (depth, location, seed): `amplitude` (…, N),
    `harmonics` (…, N, 5) for 1x…5x, `tenon_amplitude`, `tenon_harmonics`, `spectrum` (…, N,
    bins), `steadiness`, `status`, `num_steps` and the other `Features` fields, each read as an
    attribute of the result (`grid.amplitude` is `grid.cracked.amplitude`). `reference` holds
    the same for the uncracked disk of every seed (leading axis seed). Lengths in metres.
    Failed cases (status ≠ `Status.OK`) give NaN changes; the others are unaffected.
    """

    depths: Float[Array, " depth"]
    locations: Float[Array, " location"]
    seeds: Int[Array, " seed"]
    crack_blade: int = eqx.field(static=True)
    cracked: Features
    reference: Features
    disk: Disk
    options: SolveOptions = eqx.field(static=True)
    detection_factor: float = eqx.field(default=2.0, static=True)
    # None: every case from rest; k: the cracked cases started from their seed's uncracked
    # steady state and ran k transient periods (`sweep(..., warm_start=k)`). Kept with the
    # numbers, since warm-started features differ from `simulate`'s within the criterion only.
    warm_start: int | None = eqx.field(default=None, static=True)

    def __getattr__(self, name):
        # The cracked cases' features read as attributes (`grid.amplitude` is
        # `grid.cracked.amplitude`): one rule for every Features field, not a property each.
        return forwarded(self, name, "cracked", FEATURE_NAMES)

    def __dir__(self):
        return sorted(set(super().__dir__()) | FEATURE_NAMES)

    @property
    def ok(self) -> np.ndarray:
        """True where the cracked case and its reference both solved, shape (depth, location,
        seed)."""
        return ((np.asarray(self.cracked.status) == Status.OK)
                & (np.asarray(self.reference.status) == Status.OK))

    def _change(self, cracked, reference):
        return masked(np.asarray(cracked) - np.asarray(reference)[None, None], self.ok)

    @property
    def delta_amplitude(self) -> np.ndarray:
        """Cracked minus uncracked amplitude per blade (m), shape (depth, location, seed, N)."""
        return self._change(self.cracked.amplitude, self.reference.amplitude)

    @property
    def delta_harmonics(self) -> np.ndarray:
        """Cracked minus uncracked 1x…5x amplitudes (m), shape (depth, location, seed, N, 5)."""
        return self._change(self.cracked.harmonics, self.reference.harmonics)

    @property
    def detection_indicator(self) -> np.ndarray:
        """Largest 2x/1x ratio over the blades of each cracked case (-), (depth, location, seed)."""
        return np.where(self.ok, np.asarray(detection_indicator(self.cracked.harmonics)), np.nan)

    @property
    def reference_indicator(self) -> np.ndarray:
        """Largest 2x/1x ratio over the blades of each uncracked reference (-), shape (seed,)."""
        ok = np.asarray(self.reference.status) == Status.OK
        return np.where(ok, np.asarray(detection_indicator(self.reference.harmonics)), np.nan)

    @property
    def detected(self) -> np.ndarray:
        """Crack flagged: indicator > `detection_factor` × the same disk's uncracked indicator."""
        return self.detection_indicator > self.detection_factor * self.reference_indicator

    @property
    def located_by_amplitude(self) -> np.ndarray:
        """Blade with the largest |change in amplitude|, (depth, location, seed); −1 if failed."""
        return located(self.delta_amplitude)

    @property
    def located_by_1x(self) -> np.ndarray:
        """Blade with the largest |change in the 1x peak|, (depth, location, seed); −1 if failed."""
        return located(self.delta_harmonics[..., 0])

    def to_xarray(self):
        """A labelled xarray Dataset (dims depth, location, seed, blade, harmonic, order)."""
        return sweep_to_xarray(self)

    def save(self, path: str | os.PathLike) -> None:
        """Write the sweep to netCDF (`.nc`) or zarr (`.zarr`, needs zarr)."""
        save_dataset(self.to_xarray(), path)

    def summary(self) -> str:
        """A plain-text table: per case, crack detected? blade located (amplitude, 1x)?"""
        return sweep_summary(self)

    def figures(self) -> dict:
        """The standard figures (`matplotlib.figure.Figure`, by name: "spectra", "amplitudes",
        feature curves along each swept axis); made without pyplot, the backend untouched."""
        return sweep_figures(self)

    def _repr_html_(self) -> str:
        # Jupyter shows this instead of the Module's field-by-field repr (thousands of numbers)
        return _html_view("SweepResult", self.summary(), self.to_xarray())




class MonteCarloResult(eqx.Module):
    """Raw per-case features of a Monte Carlo study and its statistics, computed once.

    Raw arrays (numpy): `cracked` Features with leading axes (sensor, depth, location,
    realisation); `reference` (sensor, realisation) and `reference_repeat` (the second inspection
    of the same uncracked disks, draw 1) (sensor, realisation); `healthy` (sensor, healthy) for
    the hold-out uncracked disks. `depths`, `locations` (m); `seeds` (mistuning seed per
    realisation), `blades` (cracked blade per realisation), `healthy_seeds`. Lengths in metres.

    The statistics (`_statistics.py`) are computed once from these, when the result is made,
    into its `statistics` field, and each reads as an attribute of the result: `ok` (cracked
    case and its reference solved), `reference_ok`, `healthy_ok`, `detection_indicator` (2x/1x,
    cracked cases), `reference_indicator`, `reference_repeat_indicator`, `healthy_indicator`,
    `thresholds`, `detected` (population criterion), `detected_per_disk`,
    `false_alarm_in_sample`, `false_alarm_loo`, `false_alarm_healthy`, `false_alarm_per_disk`,
    `detection_rate`, `detection_rate_per_disk`, `delta_amplitude`, `delta_1x` (m),
    `located_by_amplitude`, `located_by_1x` (−1 failed), `localisation_rate_amplitude`,
    `localisation_rate_1x`, `n_ok`, `uncracked_indicator`; `pod_fits()`, `pod_table()` and
    `roc()` return stored fits and curves. Names shared with `SweepResult` mean the same there
    (`_layout.py`). A changed copy is made with `dataclasses.replace(result, ...)`, which
    computes them again (`eqx.tree_at` would keep the original's). `to_xarray()` gathers all
    of them, `save(path)` writes netCDF/zarr, `load_montecarlo(path)` reads it back.
    """

    depths: np.ndarray
    locations: np.ndarray
    seeds: np.ndarray
    blades: np.ndarray
    healthy_seeds: np.ndarray
    cracked: Features
    reference: Features
    reference_repeat: Features
    healthy: Features
    disk: Disk
    sensors: tuple = eqx.field(static=True)
    options: SolveOptions = eqx.field(static=True)
    false_alarm_target: float = eqx.field(default=0.05, static=True)
    threshold: tuple | None = eqx.field(default=None, static=True)
    detection_factor: float = eqx.field(default=2.0, static=True)
    pod_link: AbstractPODLink = eqx.field(default=LogLogisticLink(), static=True)
    random_blade: bool = eqx.field(default=False, static=True)
    base_seed: int = eqx.field(default=0, static=True)
    blade_seed: int = eqx.field(default=0, static=True)
    noise_seed: int = eqx.field(default=0, static=True)
    statistics: MonteCarloStatistics = eqx.field(init=False)  # from the fields above

    def __init__(self, *, depths, locations, seeds, blades, healthy_seeds, cracked, reference,
                 reference_repeat, healthy, disk, sensors, options,
                 false_alarm_target=0.05, threshold=None, detection_factor=2.0,
                 pod_link=LogLogisticLink(), random_blade=False, base_seed=0, blade_seed=0,
                 noise_seed=0):
        self.depths, self.locations, self.seeds, self.blades = depths, locations, seeds, blades
        self.healthy_seeds = healthy_seeds
        self.cracked, self.reference = cracked, reference
        self.reference_repeat, self.healthy = reference_repeat, healthy
        self.disk, self.sensors, self.options = disk, sensors, options
        self.false_alarm_target, self.threshold = false_alarm_target, threshold
        self.detection_factor, self.pod_link = detection_factor, pod_link
        self.random_blade, self.base_seed = random_blade, base_seed
        self.blade_seed, self.noise_seed = blade_seed, noise_seed
        self.statistics = statistics(
            cracked=cracked, reference=reference, reference_repeat=reference_repeat,
            healthy=healthy, blades=blades, depths=depths,
            n_healthy=int(np.asarray(healthy_seeds).size),
            false_alarm_target=false_alarm_target, threshold=threshold,
            detection_factor=detection_factor, pod_link=pod_link)

    def __getattr__(self, name):
        # Every statistic read as an attribute (`study.detection_rate` is
        # `study.statistics.detection_rate`): one rule, not a property each.
        return forwarded(self, name, "statistics", _STATISTIC_NAMES)

    def __dir__(self):
        return sorted(set(super().__dir__()) | _STATISTIC_NAMES)

    @property
    def sensor_labels(self) -> list[str]:
        return [s.label for s in self.sensors]

    @property
    def n_realisations(self) -> int:
        return int(np.asarray(self.seeds).size)

    @property
    def n_failed(self) -> int:
        """Cases whose solve failed (status ≠ `Status.OK`), counted once over the sensors."""
        return int((np.asarray(self.cracked.status)[0] != Status.OK).sum()
                   + (np.asarray(self.reference.status)[0] != Status.OK).sum()
                   + (np.asarray(self.healthy.status)[0] != Status.OK).sum())

    @property
    def threshold_quantile(self) -> float:
        return 1.0 - self.false_alarm_target

    def detected_by(self, criterion: str) -> np.ndarray:
        if criterion not in CRITERIA:
            raise ValueError(f"criterion = {criterion!r}: allowed {CRITERIA}.")
        return self.detected if criterion == "population" else self.detected_per_disk

    def pod_fits(self) -> dict:
        """POD fits per (sensor index, criterion, location index): a `PODFit`, or the message
        of why the data do not define one (str)."""
        return dict(self.statistics.fits)

    def pod_table(self) -> dict:
        """POD numbers as arrays (sensor, criterion, location): a50, a90, a90_95 (m), mu (ln m),
        sigma (-), n_inspections, n_hits, and message ("ok" or why the fit is undefined)."""
        return dict(self.statistics.pod)

    def roc(self, n_points: int = ROC_POINTS) -> dict:
        """ROC of the 2x indicator (`_statistics.roc`): `threshold` and `false_positive_rate`
        (sensor, point), `true_positive_rate` (sensor, depth, location, point), `auc` (sensor,
        depth, location). Stored for the default `n_points`, computed for another."""
        if n_points == ROC_POINTS:
            return dict(self.statistics.roc_curves)
        return roc(self.detection_indicator, self.uncracked_indicator, n_points)

    def to_xarray(self):
        """A labelled xarray Dataset: raw features, indicators, criteria, rates, false alarms,
        POD numbers and ROC curves (dims sensor, depth, location, realisation, healthy, …)."""
        return montecarlo_to_xarray(self)

    def save(self, path: str | os.PathLike) -> Path:
        """Write the study to netCDF (`.nc`) or zarr (`.zarr`, needs zarr); returns the path."""
        return save_dataset(self.to_xarray(), path)

    def summary(self) -> str:
        """A plain-text table: rates per sensor, location and depth; false alarms; POD."""
        return montecarlo_summary(self)

    def figures(self) -> dict:
        """POD curves, rates vs depth (and location), ROC curves: `matplotlib.figure.Figure`s by
        name ("pod", "rates_depth", "rates_location", "roc"), made without pyplot, so the
        backend (a notebook's, say) is left alone."""
        return montecarlo_figures(self)

    def plot(self, folder: str | os.PathLike) -> list[Path]:
        """The `figures` as PNG files `montecarlo_<name>.png` in `folder`."""
        return plot_montecarlo(self, folder)

    def _repr_html_(self) -> str:
        return _html_view("MonteCarloResult", self.summary(), self.to_xarray())


def _html_view(kind: str, summary: str, dataset) -> str:
    """A result in a notebook: its plain-text summary, then the xarray Dataset's own HTML view
    (folded), so the arrays can be browsed with their dims and units."""
    import html

    return (f"<div><strong>bladejax.{kind}</strong><pre>{html.escape(summary)}</pre>"
            f"<details><summary>as xarray Dataset (<code>.to_xarray()</code>)</summary>"
            f"{dataset._repr_html_()}</details></div>")


def sweep_to_xarray(result):
    """SweepResult → Dataset: cracked features, `reference_*`, `delta_*`, indicators."""
    import xarray as xr

    coords = {"depth": result.depths, "location": result.locations, "seed": result.seeds}
    wp = result.options.window_periods
    ds = features_dataset(result.cracked, ("depth", "location", "seed"), coords, wp)
    ref = features_dataset(result.reference, ("seed",), {"seed": result.seeds}, wp)
    ds = ds.merge(ref.rename({k: f"reference_{k}" for k in ref.data_vars}))
    ds = derived(ds, SWEEP, {name: getattr(result, name) for name in SWEEP},
                 {"case": ("depth", "location", "seed"), "reference": ("seed",)})
    ds["depth"].attrs.update(units="m", long_name="crack depth a")
    ds["location"].attrs.update(units="m", long_name="crack distance from blade tip l_c")
    ds["order"].attrs.update(units="1", long_name="frequency / excitation frequency")
    ds.attrs.update(config_attributes(result.disk, "disk"))
    ds.attrs.update(config_attributes(result.options, "options"))
    ds.attrs.update({"crack_blade": result.crack_blade,
                     "detection_factor": result.detection_factor,
                     # netCDF has no None: -1 = every case from rest
                     "warm_start": -1 if result.warm_start is None else int(result.warm_start),
                     "kind": "bladejax.SweepResult", "model": "bladejax MODEL.md"})
    return ds


def montecarlo_to_xarray(res: MonteCarloResult):
    import xarray as xr

    wp = res.options.window_periods
    n_r = res.n_realisations
    coords = {"sensor": res.sensor_labels, "depth": np.asarray(res.depths),
              "location": np.asarray(res.locations), "realisation": np.arange(n_r)}
    ds = features_dataset(res.cracked, ("sensor", "depth", "location", "realisation"), coords,
                          wp)
    for prefix, feats, dims, extra in (
            ("reference_", res.reference, ("sensor", "realisation"), {}),
            ("reference_repeat_", res.reference_repeat, ("sensor", "realisation"), {}),
            ("healthy_", res.healthy, ("sensor", "healthy"),
             {"healthy": np.arange(np.asarray(res.healthy_seeds).size)})):
        part = features_dataset(feats, dims, {"sensor": res.sensor_labels, **(
            extra or {"realisation": np.arange(n_r)})}, wp)
        ds = ds.merge(part.rename({k: prefix + k for k in part.data_vars}))
    ds = ds.assign_coords(seed=("realisation", np.asarray(res.seeds)),
                          cracked_blade=("realisation", np.asarray(res.blades)),
                          healthy_seed=("healthy", np.asarray(res.healthy_seeds)))
    case = ("sensor", "depth", "location", "realisation")
    rate = ("sensor", "depth", "location")
    values = {name: getattr(res, name) for name in MONTECARLO if name != "threshold"}
    values["threshold"] = res.thresholds
    ds = derived(ds, MONTECARLO, values, {
        "case": case, "reference": ("sensor", "realisation"), "healthy": ("sensor", "healthy"),
        "rate": rate, "sensor": ("sensor",)})
    ds["threshold"].attrs["long_name"] += (
        " (given)" if res.threshold is not None
        else f" ({res.threshold_quantile:g} quantile of the references)")

    def put(name, value, dims, units, long_name):
        ds[name] = xr.DataArray(np.asarray(value), dims=dims,
                                attrs={"units": units, "long_name": long_name})

    pod = res.pod_table()
    pdims = ("sensor", "criterion", "location")
    for k, units, long_name in (("a50", "m", "crack depth detected with probability 0.5"),
                                ("a90", "m", "crack depth detected with probability 0.9"),
                                ("a90_95", "m", "upper 95% confidence bound on a90"),
                                ("mu", "ln(m)", "POD location parameter"),
                                ("sigma", "1", "POD scale parameter"),
                                ("n_inspections", "1", "hit/miss observations"),
                                ("n_hits", "1", "hits")):
        put(f"pod_{k}", pod[k], pdims, units, long_name)
    ds["pod_message"] = xr.DataArray(pod["message"].astype(str), dims=pdims,
                                     attrs={"long_name": "ok, or why the POD fit is undefined"})
    roc = res.roc()
    put("roc_threshold", roc["threshold"], ("sensor", "roc_point"), "1", "ROC threshold")
    put("roc_false_positive_rate", roc["false_positive_rate"], ("sensor", "roc_point"), "1",
        "uncracked cases above the threshold")
    put("roc_true_positive_rate", roc["true_positive_rate"], rate + ("roc_point",), "1",
        "cracked cases above the threshold")
    put("roc_auc", roc["auc"], rate, "1", "area under the ROC curve")
    ds = ds.assign_coords(criterion=list(CRITERIA))
    ds["depth"].attrs.update(units="m", long_name="crack depth a")
    ds["location"].attrs.update(units="m", long_name="crack distance from blade tip l_c")
    ds.attrs.update(config_attributes(res.disk, "disk"))
    ds.attrs.update(config_attributes(res.options, "options"))
    ds.attrs.update({
        "kind": "bladejax.MonteCarloResult", "model": "bladejax MODEL.md",
        "sensors": json.dumps([to_dict(s) for s in res.sensors]),
        "false_alarm_target": res.false_alarm_target,
        "threshold": json.dumps(None if res.threshold is None else list(res.threshold)),
        "detection_factor": res.detection_factor, "pod_link": to_dict(res.pod_link)[TYPE],
        "random_blade": int(res.random_blade), "base_seed": res.base_seed,
        "blade_seed": res.blade_seed, "noise_seed": res.noise_seed,
    })
    return ds




def _options(ds) -> SolveOptions:
    return config_from_attributes(ds.attrs, "options", SolveOptions)


#: Solve-report fields added after results files were first written: a file without them
#: (written by an earlier bladejax) loads with them NaN, "not recorded", as for a solver that
#: reports none.
_LATER_FIELDS = ("orbit_residual", "contraction", "window_rtol", "end_state")


def _features_from(ds, prefix: str = "") -> Features:
    """The Features stored under `prefix` in a results Dataset."""
    out = {}
    for k in FEATURE_FIELDS:
        if prefix + k in ds:
            out[k] = ds[prefix + k].values
        elif k in _LATER_FIELDS:
            shape = ds[prefix + "status"].shape
            if k == "end_state":
                shape = shape + (5, ds[prefix + "amplitude"].shape[-1])
            out[k] = np.full(shape, np.nan)
        else:
            raise ValueError(f"the results file has no variable {prefix + k!r}: it is not a "
                             "whole bladejax results file (written by save()).")
    return Features(**out)


def _sweep_from_dataset(ds) -> SweepResult:
    cracked = _features_from(ds)
    reference = _features_from(ds, "reference_")
    return SweepResult(depths=ds["depth"].values, locations=ds["location"].values,
                       seeds=ds["seed"].values, crack_blade=int(ds.attrs["crack_blade"]),
                       cracked=cracked, reference=reference,
                       disk=config_from_attributes(ds.attrs, "disk", Disk), options=_options(ds),
                       detection_factor=float(ds.attrs["detection_factor"]),
                       warm_start=_warm_start(ds.attrs.get("warm_start", -1)))


def _warm_start(value) -> int | None:
    # files written before the attribute existed hold cases from rest (no warm start then)
    return None if int(value) < 0 else int(value)


def load(path: str | os.PathLike):
    """Read a results file written by `SweepResult.save` (or `MonteCarloResult.save`) back."""
    path = Path(path)
    ds = open_dataset(path)
    if ds.attrs.get("kind") == "bladejax.MonteCarloResult":
        return _montecarlo_from_dataset(ds)
    if ds.attrs.get("kind") != "bladejax.SweepResult":
        raise ValueError(f"{str(path)!r} is not a bladejax sweep results file.")
    return _sweep_from_dataset(ds)


def load_montecarlo(path: str | os.PathLike) -> MonteCarloResult:
    """Read a file written by `MonteCarloResult.save` back into a MonteCarloResult (the
    statistics are recomputed from the stored raw features)."""
    path = Path(path)
    ds = open_dataset(path)
    if ds.attrs.get("kind") != "bladejax.MonteCarloResult":
        raise ValueError(f"{str(path)!r} is not a bladejax Monte Carlo results file.")
    return _montecarlo_from_dataset(ds)


def _montecarlo_from_dataset(ds) -> MonteCarloResult:
    def feats(prefix):
        return _features_from(ds, prefix)

    options = _options(ds)
    threshold = json.loads(ds.attrs["threshold"])
    return MonteCarloResult(
        depths=ds["depth"].values, locations=ds["location"].values, seeds=ds["seed"].values,
        blades=ds["cracked_blade"].values, healthy_seeds=ds["healthy_seed"].values,
        cracked=feats(""), reference=feats("reference_"),
        reference_repeat=feats("reference_repeat_"), healthy=feats("healthy_"),
        disk=config_from_attributes(ds.attrs, "disk", Disk),
        sensors=tuple(from_dict(s, AbstractSensor, where="sensor")
                      for s in json.loads(ds.attrs["sensors"])),
        options=options, false_alarm_target=float(ds.attrs["false_alarm_target"]),
        threshold=None if threshold is None else tuple(threshold),
        detection_factor=float(ds.attrs["detection_factor"]),
        pod_link=from_name(str(ds.attrs["pod_link"]), AbstractPODLink, what="pod_link"),
        random_blade=bool(int(ds.attrs["random_blade"])), base_seed=int(ds.attrs["base_seed"]),
        blade_seed=int(ds.attrs["blade_seed"]), noise_seed=int(ds.attrs["noise_seed"]))
