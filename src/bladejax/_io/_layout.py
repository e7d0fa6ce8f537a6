"""The one layout of a results Dataset, shared by sweeps and Monte Carlo studies and their
files: every derived variable's axes, units and long name, declared once, here.

A study has named groups of leading axes:

- `case`: the cracked cases, (depth, location, seed) in a sweep and (sensor, depth, location,
  realisation) in a Monte Carlo study;
- `reference`: the uncracked disk of each seed, (seed) and (sensor, realisation);
- Monte Carlo only: `healthy` (sensor, healthy), `rate` (sensor, depth, location) and `sensor`.

Raw features are stored under their `Features` names for the cracked cases and with a prefix
for the uncracked ones (`reference_`, `reference_repeat_`, `healthy_`; `_netcdf.features_dataset`).
A derived variable below has one name, meaning and unit in every result that has it: the
result's attribute of that name (`result.delta_amplitude`) is the variable
(`ds["delta_amplitude"]`).
The one name whose meaning depends on the study is `detected`: a sweep has one criterion, the
per-disk one; a Monte Carlo study calls that one `detected_per_disk` and its `detected` is the
population criterion. Its long name in the file says which.
"""

from typing import NamedTuple

import numpy as np


class Variable(NamedTuple):
    axes: str  # the group of leading axes (see the module docstring)
    trailing: tuple[str, ...]  # the variable's own axes after them
    units: str
    long_name: str


_PER_DISK = "per-disk criterion: 2x indicator above detection_factor x own uncracked (1 = yes)"

#: Derived variables that every study's result has, with one meaning.
SHARED = {
    "delta_amplitude": Variable("case", ("blade",), "m",
                                "cracked minus uncracked blade amplitude"),
    "detection_indicator": Variable("case", (), "1", "largest 2x/1x ratio over blades"),
    "reference_indicator": Variable("reference", (), "1",
                                    "largest 2x/1x ratio over blades, uncracked reference"),
    "located_by_amplitude": Variable("case", (), "1",
                                     "blade with largest |change in amplitude| (-1 failed)"),
    "located_by_1x": Variable("case", (), "1", "blade with largest |change in 1x| (-1 failed)"),
}

SWEEP = {
    **SHARED,
    "delta_harmonics": Variable("case", ("blade", "harmonic"), "m",
                                "cracked minus uncracked harmonic amplitude"),
    "detected": Variable("case", (), "1", _PER_DISK),
}

MONTECARLO = {
    **SHARED,
    "delta_1x": Variable("case", ("blade",), "m", "cracked minus uncracked 1x amplitude"),
    "reference_repeat_indicator": Variable(
        "reference", (), "1", "largest 2x/1x ratio, second inspection of the uncracked reference"),
    "healthy_indicator": Variable("healthy", (), "1",
                                  "largest 2x/1x ratio over blades, hold-out uncracked disk"),
    # the attribute is `thresholds` (`threshold` is the study's given one, or None)
    "threshold": Variable("sensor", (), "1", "population threshold of the 2x indicator"),
    "detected": Variable("case", (), "1",
                         "population criterion: indicator above threshold (1 = yes)"),
    "detected_per_disk": Variable("case", (), "1", _PER_DISK),
    "n_ok": Variable("rate", (), "1", "realisations solved"),
    "detection_rate": Variable("rate", (), "1", "population criterion detection rate"),
    "detection_rate_per_disk": Variable("rate", (), "1", "per-disk criterion detection rate"),
    "localisation_rate_amplitude": Variable(
        "rate", (), "1", "fraction located on the cracked blade by change in amplitude"),
    "localisation_rate_1x": Variable("rate", (), "1",
                                     "fraction located on the cracked blade by change in 1x"),
    "false_alarm_in_sample": Variable(
        "sensor", (), "1",
        "references above the threshold (= target by construction if set from them)"),
    "false_alarm_loo": Variable(
        "sensor", (), "1",
        "leave-one-out false-alarm rate of the population criterion on the references"),
    "false_alarm_healthy": Variable(
        "sensor", (), "1",
        "false-alarm rate of the population criterion on the hold-out healthy disks"),
    "false_alarm_per_disk": Variable(
        "sensor", (), "1",
        "false-alarm rate of the per-disk criterion (second inspection of the references)"),
}


def derived(ds, table: dict, values: dict, axes: dict):
    """`ds` with every variable of `table` added from `values` (by name; booleans as int8, the
    netCDF convention), on the study's `axes` (group name → dims)."""
    import xarray as xr

    for name, var in table.items():
        value = np.asarray(values[name])
        if value.dtype == bool:
            value = value.astype(np.int8)
        ds[name] = xr.DataArray(value, dims=axes[var.axes] + var.trailing,
                                attrs={"units": var.units, "long_name": var.long_name})
    return ds
