"""Results at the file boundary: labelled xarray Datasets of Features, the configuration (Disk,
SolveOptions) as flat netCDF attributes and back, atomic netCDF/zarr writes (used by
`_results.py` for every result)."""

import os
from pathlib import Path

import numpy as np

from .._config import flatten, from_dict, to_dict, unflatten
from .._model._dynamics import STATE_ROWS
from .._solvers._features import N_HARMONICS, Features
from .._files import atomic_write, writable_folder
from .._status import STATUS_MESSAGES

_UNITS = {"amplitude": "m", "harmonics": "m", "tenon_amplitude": "m", "tenon_harmonics": "m",
          "spectrum": "m", "steadiness": "1", "orbit_residual": "1",
          "contraction": "1", "window_rtol": "1", "status": "1",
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
    "window_rtol": ("relative tolerance of the window's integration (PeriodicIMEX's after its "
                    "noise guard's tightenings; NaN for the harmonic balance)"),
    "status": "solver status: " + "; ".join(f"{k} {v}" for k, v in STATUS_MESSAGES.items()),
    "num_steps": "accepted solver steps",
    "end_state": "state on the window's orbit at a whole number of periods (warm starts)",
}


def config_attributes(obj, prefix: str) -> dict:
    """A configuration object (the Disk, the SolveOptions) as the flat netCDF attributes
    `prefix.<field>` of a results file (`_config.flatten` of `_config.to_dict`)."""
    return flatten(to_dict(obj), prefix)


def config_from_attributes(attrs: dict, prefix: str, cls: type):
    """The `cls` object (Disk, SolveOptions) that `config_attributes` wrote under `prefix`."""
    return from_dict(unflatten(attrs, prefix, cls.__name__), cls, where=f"{prefix} attributes")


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
