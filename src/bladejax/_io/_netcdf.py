"""Results at the file boundary: labelled xarray Datasets of Features, the Disk as flat netCDF
attributes and back, atomic netCDF/zarr writes (used by `_results.py` for every result)."""

import dataclasses
import os
from pathlib import Path

import numpy as np

from .._model import _breathing, _contact
from .._model._disk import Disk
from .._model._dynamics import STATE_ROWS
from .._solvers._features import N_HARMONICS, Features
from .._files import atomic_write, writable_folder
from .._status import STATUS_MESSAGES

LAW_FIELDS = ("tenon_law", "gap_law", "shroud_law", "breathing_law")
LAW_CLASSES = {cls.__name__: cls for cls in (
    _contact.MacroslipFriction, _contact.UnilateralSpring, _contact.JenkinsElement,
    _contact.MemorylessFriction, _breathing.CosineBreathing, _breathing.ResponseBreathing)}

_UNITS = {"amplitude": "m", "harmonics": "m", "tenon_amplitude": "m", "tenon_harmonics": "m",
          "spectrum": "m", "steadiness": "1", "orbit_residual": "1",
          "contraction": "1", "status": "1",
          "end_state": "m (rows x_t, x_b, w), m/s (rows v_t, v_b)", "num_steps": "1"}
_LONG = {
    "amplitude": "blade trunk vibration amplitude (max-min)/2",
    "harmonics": "blade trunk single-sided harmonic amplitude",
    "tenon_amplitude": "tenon vibration amplitude (max-min)/2",
    "tenon_harmonics": "tenon single-sided harmonic amplitude",
    "spectrum": "blade trunk single-sided amplitude spectrum",
    "steadiness": ("distance from the steady state: the window's implied distance from the "
                   "orbit in allowances x 1e-3, or residual / (1 - contraction) where the map "
                   "never converged (PeriodicIMEX), else the relative change of 1x between "
                   "the window halves"),
    "orbit_residual": "period-map residual max|phi(y) - y| / size, per state row (PeriodicIMEX)",
    "contraction": "estimated contraction of the period map per period (PeriodicIMEX)",
    "status": "solver status: " + "; ".join(f"{k} {v}" for k, v in STATUS_MESSAGES.items()),
    "num_steps": "accepted solver steps",
    "end_state": "state on the window's orbit at a whole number of periods (warm starts)",
}


def disk_attributes(disk: Disk) -> dict:
    """Every Disk parameter as a flat netCDF-safe attribute dict (laws by class and fields)."""
    attrs = {}
    for field in dataclasses.fields(disk):
        value = getattr(disk, field.name)
        if field.name in LAW_FIELDS:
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
        if field.name in LAW_FIELDS:
            cls = LAW_CLASSES[str(attrs[key])]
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
                 "spectrum": ("blade", "order"),
                 "end_state": ("state_row", "blade")}.get(name, ())
        data[name] = xr.DataArray(arr, dims=dims + extra,
                                  attrs={"units": _UNITS[name], "long_name": _LONG[name]})
    n_blades = np.asarray(features.amplitude).shape[-1]
    n_bins = np.asarray(features.spectrum).shape[-1]
    coords = dict(coords)
    coords["blade"] = np.arange(n_blades)
    coords["state_row"] = list(STATE_ROWS)
    coords["harmonic"] = np.arange(1, N_HARMONICS + 1)
    coords["order"] = np.arange(n_bins) / window_periods
    return xr.Dataset(data, coords=coords)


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


def open_dataset(path: Path):
    """The Dataset of a netCDF (any suffix but `.zarr`) or zarr file."""
    import xarray as xr

    return xr.open_zarr(path) if path.suffix == ".zarr" else xr.load_dataset(path, engine="netcdf4")
