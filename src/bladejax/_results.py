"""Results at the boundary: labelled xarray Datasets, netCDF/zarr files, text summaries."""

import dataclasses
import os
from pathlib import Path

import numpy as np

from . import _breathing, _contact
from ._disk import Disk
from ._features import N_HARMONICS, Features
from ._files import atomic_write, writable_folder
from ._solve import STATUS_MESSAGES, SolveOptions

_LAW_FIELDS = ("tenon_law", "gap_law", "shroud_law", "breathing_law")
_LAW_CLASSES = {cls.__name__: cls for cls in (
    _contact.MacroslipFriction, _contact.UnilateralSpring, _contact.JenkinsElement,
    _contact.MemorylessFriction, _breathing.CosineBreathing, _breathing.ResponseBreathing)}

_UNITS = {"amplitude": "m", "harmonics": "m", "tenon_amplitude": "m", "tenon_harmonics": "m",
          "spectrum": "m", "steadiness": "1", "status": "1", "num_steps": "1"}
_LONG = {
    "amplitude": "blade trunk vibration amplitude (max-min)/2",
    "harmonics": "blade trunk single-sided harmonic amplitude",
    "tenon_amplitude": "tenon vibration amplitude (max-min)/2",
    "tenon_harmonics": "tenon single-sided harmonic amplitude",
    "spectrum": "blade trunk single-sided amplitude spectrum",
    "steadiness": "relative change of 1x between the window halves",
    "status": "solver status: " + "; ".join(f"{k} {v}" for k, v in STATUS_MESSAGES.items()),
    "num_steps": "accepted solver steps",
}


def disk_attributes(disk: Disk) -> dict:
    """Every Disk parameter as a flat netCDF-safe attribute dict (laws by class and fields)."""
    attrs = {}
    for field in dataclasses.fields(disk):
        value = getattr(disk, field.name)
        if field.name in _LAW_FIELDS:
            attrs[f"disk.{field.name}"] = type(value).__name__
            for sub in dataclasses.fields(value):
                attrs[f"disk.{field.name}.{sub.name}"] = float(getattr(value, sub.name))
        elif isinstance(value, bool):
            attrs[f"disk.{field.name}"] = int(value)
        elif isinstance(value, str):
            attrs[f"disk.{field.name}"] = value
        else:
            attrs[f"disk.{field.name}"] = np.asarray(value).item()
    return attrs


def disk_from_attributes(attrs: dict) -> Disk:
    """Rebuild the Disk written by `disk_attributes`."""
    kwargs = {}
    for field in dataclasses.fields(Disk):
        key = f"disk.{field.name}"
        if key not in attrs:
            continue
        if field.name in _LAW_FIELDS:
            cls = _LAW_CLASSES[str(attrs[key])]
            sub = {f.name: float(attrs[f"{key}.{f.name}"]) for f in dataclasses.fields(cls)}
            kwargs[field.name] = cls(**sub)
        elif field.name in ("n_blades", "engine_order"):
            kwargs[field.name] = int(attrs[key])
        elif field.name == "spin_softening":
            kwargs[field.name] = bool(attrs[key])
        elif field.name == "crack_base":
            kwargs[field.name] = str(attrs[key])
        else:
            kwargs[field.name] = float(attrs[key])
    return Disk(**kwargs)


def features_dataset(features: Features, dims: tuple[str, ...], coords: dict, window_periods: int):
    """Features with leading `dims` as an xarray Dataset (blade, harmonic, order labelled)."""
    import xarray as xr

    data = {}
    for name in Features.__dataclass_fields__:
        arr = np.asarray(getattr(features, name))
        extra = {"amplitude": ("blade",), "tenon_amplitude": ("blade",),
                 "harmonics": ("blade", "harmonic"), "tenon_harmonics": ("blade", "harmonic"),
                 "spectrum": ("blade", "order")}.get(name, ())
        data[name] = xr.DataArray(arr, dims=dims + extra,
                                  attrs={"units": _UNITS[name], "long_name": _LONG[name]})
    n_blades = np.asarray(features.amplitude).shape[-1]
    n_bins = np.asarray(features.spectrum).shape[-1]
    coords = dict(coords)
    coords["blade"] = np.arange(n_blades)
    coords["harmonic"] = np.arange(1, N_HARMONICS + 1)
    coords["order"] = np.arange(n_bins) / window_periods
    return xr.Dataset(data, coords=coords)


def sweep_to_xarray(result):
    """SweepResult → Dataset: cracked features, `reference_*`, `delta_*`, indicators."""
    import xarray as xr

    coords = {"depth": result.depths, "location": result.locations, "seed": result.seeds}
    wp = result.options.window_periods
    ds = features_dataset(result.cracked, ("depth", "location", "seed"), coords, wp)
    ref = features_dataset(result.reference, ("seed",), {"seed": result.seeds}, wp)
    ds = ds.merge(ref.rename({k: f"reference_{k}" for k in ref.data_vars}))
    dims = ("depth", "location", "seed")
    ds["delta_amplitude"] = xr.DataArray(result.delta_amplitude, dims=dims + ("blade",), attrs={
        "units": "m", "long_name": "cracked minus uncracked blade amplitude"})
    ds["delta_harmonics"] = xr.DataArray(
        result.delta_harmonics, dims=dims + ("blade", "harmonic"),
        attrs={"units": "m", "long_name": "cracked minus uncracked harmonic amplitude"})
    ds["detection_indicator"] = xr.DataArray(result.detection_indicator, dims=dims, attrs={
        "units": "1", "long_name": "largest 2x/1x ratio over blades"})
    ds["reference_indicator"] = xr.DataArray(result.reference_indicator, dims=("seed",), attrs={
        "units": "1", "long_name": "largest 2x/1x ratio over blades, uncracked"})
    ds["detected"] = xr.DataArray(result.detected.astype(np.int8), dims=dims, attrs={
        "units": "1", "long_name": "2x indicator above detection_factor x uncracked (1 = yes)"})
    ds["located_by_amplitude"] = xr.DataArray(result.located_by_amplitude, dims=dims, attrs={
        "units": "1", "long_name": "blade with largest |change in amplitude| (-1 failed)"})
    ds["located_by_1x"] = xr.DataArray(result.located_by_1x, dims=dims, attrs={
        "units": "1", "long_name": "blade with largest |change in 1x| (-1 failed)"})
    ds["depth"].attrs.update(units="m", long_name="crack depth a")
    ds["location"].attrs.update(units="m", long_name="crack distance from blade tip l_c")
    ds["order"].attrs.update(units="1", long_name="frequency / excitation frequency")
    ds.attrs.update(disk_attributes(result.disk))
    ds.attrs.update({f"options.{k}": v for k, v in result.options.attributes().items()})
    ds.attrs.update({"crack_blade": result.crack_blade,
                     "detection_factor": result.detection_factor,
                     "kind": "bladejax.SweepResult", "model": "bladejax MODEL.md"})
    return ds


def save_dataset(ds, path: str | os.PathLike) -> Path:
    """Write a Dataset to netCDF (any suffix but `.zarr`) or zarr; returns the path.

    The file is written under a temporary name in the same folder and renamed over `path`
    (`_files.atomic_write`): an interrupted save or a full disk (a clear OSError) never replaces
    a good results file with half of one. The folder must be writable (checked first).
    """
    path = Path(path)
    writable_folder(path.parent, "results folder")
    if path.suffix == ".zarr":
        return atomic_write(path, lambda tmp: ds.to_zarr(tmp, mode="w"), "results")
    return atomic_write(path, lambda tmp: ds.to_netcdf(tmp, engine="netcdf4"), "results")


def load(path: str | os.PathLike):
    """Read a results file written by `SweepResult.save` (or `MonteCarloResult.save`) back."""
    import xarray as xr

    from ._sweep import SweepResult

    path = Path(path)
    ds = xr.open_zarr(path) if path.suffix == ".zarr" else xr.load_dataset(path, engine="netcdf4")
    if ds.attrs.get("kind") == "bladejax.MonteCarloResult":
        from ._montecarlo import load_montecarlo

        return load_montecarlo(path)
    if ds.attrs.get("kind") != "bladejax.SweepResult":
        raise ValueError(f"{str(path)!r} is not a bladejax sweep results file.")
    names = Features.__dataclass_fields__
    cracked = Features(**{k: ds[k].values for k in names})
    reference = Features(**{k: ds[f"reference_{k}"].values for k in names})

    opt = {k[len("options."):]: v for k, v in ds.attrs.items() if k.startswith("options.")}
    options = SolveOptions.from_attributes(opt)
    return SweepResult(depths=ds["depth"].values, locations=ds["location"].values,
                       seeds=ds["seed"].values, crack_blade=int(ds.attrs["crack_blade"]),
                       cracked=cracked, reference=reference,
                       disk=disk_from_attributes(ds.attrs), options=options,
                       detection_factor=float(ds.attrs["detection_factor"]))


def summary_table(result) -> str:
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
                st = int(status[i, j, k]) or int(ref_status[k])
                mark = lambda b: f"{b:d}{'*' if b == blade else ' '}"  # noqa: E731
                lines.append(
                    f"{d * 1e3:8.2f} {loc * 1e3:7.1f} {int(s):5d} {ind[i, j, k]:9.2e} "
                    f"{ref[k]:10.2e} {('yes' if det[i, j, k] else 'no'):>8} "
                    f"{mark(int(la[i, j, k])):>6} {mark(int(l1[i, j, k])):>5} "
                    f"{'ok' if st == 0 else STATUS_MESSAGES[st]:<6}")
    lines.append(f"(* = the cracked blade, index {blade}; detection: 2x/1x above "
                 f"{result.detection_factor:g} x the uncracked disk's)")
    return "\n".join(lines)
