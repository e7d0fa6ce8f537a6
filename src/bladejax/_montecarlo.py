"""Monte Carlo mistuning studies: detection, false alarms, localisation and POD (MODEL.md §7).

A study solves, for every crack depth × crack location, `n_seeds` mistuning realisations of the
disk (realisation r has the mistuning seed `base_seed + r` and the cracked blade `crack_blade`,
or a blade drawn by a seeded generator with `random_blade=True`), each against the uncracked disk
of the same realisation, and optionally `n_healthy` more uncracked disks (fresh seeds) that are
never used to set a threshold. Every case goes through one batched, resumable solve
(`run_cases`), and every window is read through one or more sensor models before the features
are taken: the exact displacements (`ExactSensor`), white measurement noise (`WhiteNoise`), or
blade tip timing (`TipTiming`, each blade seen once per revolution by each probe). The sensors
see the same simulated disks (one solve, several readings), so their comparison is paired.

Every case's sensor readings are drawn twice with independent noise (draws 0 and 1). Draw 0 is
"the" measurement; draw 1 of each uncracked reference is a second inspection of the same
healthy disk, on which the per-disk criterion's false-alarm rate is measured.

Statistics (all measured, none assumed):

- 2x indicator: the largest 2x/1x ratio over the blades (`detection_indicator`).
- Population criterion: flagged when the indicator exceeds a threshold set from the healthy
  population, the (1 − `false_alarm_target`) quantile of the references' indicators (or given).
  Its false-alarm rate is reported three ways: in-sample (equal to the target by construction,
  reported only as a check), leave-one-out over the references (each reference against the
  threshold of the others: an honest estimate), and on the `n_healthy` hold-out disks.
- Per-disk criterion: flagged when the indicator exceeds `detection_factor` × the same disk's
  uncracked indicator (as `SweepResult.detected`); false alarms from the second inspection.
- Localisation: the blade with the largest |change in amplitude|, or in 1x, is the cracked one.
- POD vs depth per location and criterion: hit/miss per (depth, realisation), fitted by
  `fit_pod` (log-logistic by default, MIL-HDBK-1823A) giving a50, a90 and a90/95; a fit that is
  not defined (all hits, all misses, separated data) gives NaN and a message, never an error.
- ROC of the 2x indicator: cracked cases of each (depth, location) against all uncracked ones.
"""

import abc
import dataclasses
import json
import os
import sys
import time
import tomllib
from pathlib import Path

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ._batch import run_cases
from ._disk import Crack, Disk, _host_bound
from ._features import (
    N_HARMONICS,
    SPECTRUM_ORDERS,
    Features,
    amplitude as _amplitude,
    harmonics as _harmonics,
    spectrum as _spectrum,
    steadiness as _steadiness,
)
from ._measurement import (
    add_white_noise,
    check_probe_layout,
    tip_timing_harmonics,
    tip_timing_samples,
)
from ._pod import AbstractPODLink, LogLogisticLink, LogNormalLink, fit_pod
from ._solve import SolveOptions
from ._validate import boolean, host_float, host_int, instance, integer, real, real_array

_FIELDS = tuple(Features.__dataclass_fields__)
CRITERIA = ("population", "per_disk")
N_DRAWS = 2  # draw 0: the measurement; draw 1: a second inspection (per-disk false alarms)
ROC_POINTS = 201


# --------------------------------------------------------------------------------------------
# Sensor models
# --------------------------------------------------------------------------------------------


class AbstractSensor(eqx.Module):
    """A sensor model: how a displacement window is read before its features are taken.

    Subclasses implement `measure` (jittable, vmappable) and `label`; `check` runs on the host
    before a study. All fields are static (hashable): a sensor is part of a study's fingerprint.
    """

    @abc.abstractmethod
    def measure(self, blade, tenon, key, *, period: float, options: SolveOptions,
                engine_order: int):
        """Read the windows `blade`, `tenon` (time, N) (m) with noise from `key`.

        **Returns** `(amplitude (N,), harmonics (N, 5), tenon_amplitude (N,),
        tenon_harmonics (N, 5), spectrum (N, bins))` in m; NaN for what the sensor cannot see.
        """
        raise NotImplementedError

    @property
    @abc.abstractmethod
    def label(self) -> str:
        """A short name for tables and figures."""
        raise NotImplementedError

    def check(self, disk: Disk, options: SolveOptions) -> None:
        """Host-side check of the sensor against a study (raise ValueError if unusable)."""


def _window_features(blade, tenon, window_periods):
    return (_amplitude(blade), _harmonics(blade, window_periods), _amplitude(tenon),
            _harmonics(tenon, window_periods),
            jnp.moveaxis(_spectrum(blade, window_periods), 0, -1))


class ExactSensor(AbstractSensor):
    """The exact simulated displacements, every sample (the features of `simulate`)."""

    def measure(self, blade, tenon, key, *, period, options, engine_order):
        return _window_features(blade, tenon, options.window_periods)

    @property
    def label(self) -> str:
        return "exact"


class WhiteNoise(AbstractSensor):
    """Gaussian white measurement noise on every sample of the displacement windows.

    **Arguments:** `std`: noise standard deviation on the blade trunk signals (m), ≥ 0;
    `tenon_std`: the same on the tenon signals (m); None (default) = `std`.
    """

    std: float = eqx.field(static=True, converter=host_float)
    tenon_std: float | None = eqx.field(default=None, static=True, converter=host_float)

    def __check_init__(self):
        real("WhiteNoise.std", self.std, "m", low=0.0)
        if self.tenon_std is not None:
            real("WhiteNoise.tenon_std", self.tenon_std, "m", low=0.0)

    def measure(self, blade, tenon, key, *, period, options, engine_order):
        k_blade, k_tenon = jax.random.split(key)
        tenon_std = self.std if self.tenon_std is None else self.tenon_std
        return _window_features(add_white_noise(blade, self.std, k_blade),
                                add_white_noise(tenon, tenon_std, k_tenon),
                                options.window_periods)

    @property
    def label(self) -> str:
        return f"white noise {self.std * 1e6:g} um"


def _angles(value):
    """Probe angles as a hashable tuple of floats (a static field); a value that is not a
    sequence of finite real numbers is left as given, for `__check_init__` to refuse by name
    (converting first would turn "1.0" or True into an angle)."""
    try:
        return tuple(float(a) for a in real_array("TipTiming.probe_angles", value, "rad"))
    except (TypeError, ValueError):
        return value


class TipTiming(AbstractSensor):
    """Blade tip timing: fixed probes in the casing see each blade once per revolution.

    The blade trunk window is sampled at the passages of every blade under every probe
    (`tip_timing_samples`), white noise of `std` is added to every passage, and the features are
    the amplitude (max − min)/2 of each blade's samples and the harmonics 1x … `n_harmonics`x by
    least squares (`tip_timing_harmonics`); harmonics above `n_harmonics`, the spectrum and the
    tenon features are not measured (NaN).

    **Arguments:** `probe_angles`: casing angles of the probes (rad), a non-empty 1-D sequence
    or array of finite numbers (one number is refused: write `[0.0]`); `std`: noise per passage
    (m), ≥ 0; `n_harmonics`: harmonics fitted, 2 … 5 (the 2x indicator needs 2; 2H + 1 distinct
    sample phases are needed, i.e. 5 probes for 2 harmonics and 11 for 5 at engine order 1).
    `TipTiming.equally_spaced(n_probes, ...)` spaces the probes evenly round the casing.
    """

    probe_angles: tuple = eqx.field(static=True, converter=_angles)
    std: float = eqx.field(default=0.0, static=True, converter=host_float)
    n_harmonics: int = eqx.field(default=N_HARMONICS, static=True, converter=host_int)

    def __check_init__(self):
        real_array("TipTiming.probe_angles", self.probe_angles, "rad")
        real("TipTiming.std", self.std, "m", low=0.0)
        # the 2x indicator needs 2 harmonics; the features hold 5
        integer("TipTiming.n_harmonics", self.n_harmonics, low=2, high=N_HARMONICS)

    @classmethod
    def equally_spaced(cls, n_probes: int, *, std: float = 0.0,
                       n_harmonics: int = N_HARMONICS) -> "TipTiming":
        """`n_probes` probes at 2π·p/n_probes (rad)."""
        integer("n_probes", n_probes, low=1)
        return cls(probe_angles=2.0 * np.pi * np.arange(int(n_probes)) / int(n_probes), std=std,
                   n_harmonics=n_harmonics)

    def check(self, disk, options):
        try:
            check_probe_layout(np.asarray(self.probe_angles), engine_order=disk.engine_order,
                               n_harmonics=self.n_harmonics)
        except ValueError as err:
            raise ValueError(f"TipTiming with probe_angles = {self.probe_angles} cannot give "
                             f"the features: {err}") from None
        if options.window_periods < disk.engine_order:
            raise ValueError(f"TipTiming needs a window of at least one revolution: "
                             f"window_periods = {options.window_periods} < engine_order = "
                             f"{disk.engine_order}.")

    def measure(self, blade, tenon, key, *, period, options, engine_order):
        times, samples = tip_timing_samples(
            blade, period=period, window_periods=options.window_periods,
            probe_angles=jnp.asarray(self.probe_angles, dtype=blade.dtype),
            engine_order=engine_order, t_start=options.transient_periods * period)
        samples = add_white_noise(samples, self.std, key)  # one draw per passage
        amp = 0.5 * (jnp.max(samples, axis=(1, 2)) - jnp.min(samples, axis=(1, 2)))
        fitted = tip_timing_harmonics(times, samples, period=period,
                                      n_harmonics=self.n_harmonics)
        n = blade.shape[1]
        harm = jnp.full((n, N_HARMONICS), jnp.nan, blade.dtype).at[:, : self.n_harmonics].set(
            fitted)
        nan = jnp.full((n,), jnp.nan, blade.dtype)
        spec = jnp.full((n, SPECTRUM_ORDERS * options.window_periods + 1), jnp.nan, blade.dtype)
        return amp, harm, nan, jnp.full((n, N_HARMONICS), jnp.nan, blade.dtype), spec

    @property
    def label(self) -> str:
        return f"tip timing {len(self.probe_angles)} probes {self.std * 1e6:g} um"


_SENSOR_TYPES = {"exact": ExactSensor, "white_noise": WhiteNoise, "tip_timing": TipTiming}
_SENSOR_CLASSES = {cls.__name__: cls for cls in _SENSOR_TYPES.values()}


def sensor_to_dict(sensor: AbstractSensor) -> dict:
    """A sensor as a JSON-safe dict (`type` = class name, then its fields)."""
    out = {"type": type(sensor).__name__}
    for f in dataclasses.fields(sensor):
        value = getattr(sensor, f.name)
        out[f.name] = list(value) if isinstance(value, tuple) else value
    return out


def sensor_from_dict(spec: dict) -> AbstractSensor:
    """Rebuild a sensor from `sensor_to_dict`, or from a TOML table: `type` is a class name or
    one of "exact", "white_noise", "tip_timing"; tip timing also takes `probes` = a number of
    equally spaced probes instead of `probe_angles` (rad)."""
    spec = dict(spec)
    kind = spec.pop("type", None)
    cls = (_SENSOR_TYPES.get(kind) or _SENSOR_CLASSES.get(kind)) if isinstance(kind, str) else None
    if cls is None:
        raise ValueError(f"sensor type = {kind!r}: allowed "
                         f"{', '.join(list(_SENSOR_TYPES) + list(_SENSOR_CLASSES))}.")
    names = {f.name for f in dataclasses.fields(cls)} | ({"probes"} if cls is TipTiming else set())
    unknown = set(spec) - names
    if unknown:
        raise ValueError(f"sensor {kind!r} has no field(s) {sorted(unknown)}; allowed "
                         f"{sorted(names)}.")
    if cls is TipTiming and "probes" in spec:
        if "probe_angles" in spec:
            raise ValueError("tip_timing sensor: give probes or probe_angles, not both.")
        return TipTiming.equally_spaced(spec.pop("probes"), **spec)
    return cls(**spec)


def _as_sensors(noise) -> tuple:
    """None → (exact,); a number → white noise of that std (m); a sensor; or a sequence."""
    items = noise if isinstance(noise, (list, tuple)) else [noise]
    out = []
    for item in items:
        if item is None:
            out.append(ExactSensor())
        elif isinstance(item, AbstractSensor):
            out.append(item)
        elif isinstance(item, (int, float, np.floating, np.integer)) and not isinstance(item, bool):
            out.append(ExactSensor() if float(item) == 0.0 else WhiteNoise(float(item)))
        elif isinstance(item, dict):
            out.append(sensor_from_dict(item))
        else:
            raise TypeError(f"noise = {item!r} ({type(item).__name__}) has the wrong type: "
                            "allowed None, a std (m), a sensor (ExactSensor, WhiteNoise, "
                            "TipTiming) or a sequence of them.")
    if not out:
        raise ValueError("noise = []: give at least one sensor; allowed None (the exact "
                         "displacements), a std (m), a sensor or a sequence of them.")
    labels = [s.label for s in out]
    if len(set(labels)) != len(labels):
        raise ValueError(f"noise: the sensors must differ; got {labels} (allowed: each sensor "
                         "once).")
    return tuple(out)


class SensorPanel(eqx.Module):
    """The measurement given to `run_cases`: every sensor reads every window, `draws` times.

    The features come back with leading axes (sensor, draw). Draw d of sensor s uses the key
    fold_in(fold_in(case key, s), d). `steadiness`, `status` and `num_steps` describe the solve
    (steadiness from the exact blade window) and are the same for every sensor and draw.
    """

    sensors: tuple = eqx.field(static=True)
    engine_order: int = eqx.field(default=1, static=True)
    draws: int = eqx.field(default=N_DRAWS, static=True)

    def features(self, blade, tenon, key, *, period, options, status, num_steps) -> Features:
        readings = []
        for s, sensor in enumerate(self.sensors):
            k_sensor = jax.random.fold_in(key, s)
            keys = jax.vmap(lambda d: jax.random.fold_in(k_sensor, d))(
                jnp.arange(self.draws, dtype=jnp.uint32))
            readings.append(jax.vmap(lambda k: sensor.measure(
                blade, tenon, k, period=period, options=options,
                engine_order=self.engine_order))(keys))
        amp, harm, tamp, tharm, spec = jax.tree.map(lambda *xs: jnp.stack(xs), *readings)
        lead = (len(self.sensors), self.draws)
        return Features(
            amplitude=amp, harmonics=harm, tenon_amplitude=tamp, tenon_harmonics=tharm,
            spectrum=spec,
            steadiness=jnp.broadcast_to(_steadiness(blade, options.window_periods), lead),
            status=jnp.broadcast_to(status, lead), num_steps=jnp.broadcast_to(num_steps, lead))


# --------------------------------------------------------------------------------------------
# The result
# --------------------------------------------------------------------------------------------


def _indicator(harm):
    harm = np.asarray(harm, dtype=float)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.max(harm[..., 1] / harm[..., 0], axis=-1)


def _argmax_or_missing(values):
    bad = ~np.all(np.isfinite(values), axis=-1)
    return np.where(bad, -1, np.argmax(np.nan_to_num(values, nan=-np.inf), axis=-1))


def _rate(flags, ok, axis=-1):
    flags = np.asarray(flags, bool) & ok
    n = ok.sum(axis=axis)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(n > 0, flags.sum(axis=axis) / np.maximum(n, 1), np.nan)


def _link_name(link: AbstractPODLink) -> str:
    return {"LogLogisticLink": "log-logistic", "LogNormalLink": "log-normal"}.get(
        type(link).__name__, type(link).__name__)


def _link_from_name(name) -> AbstractPODLink:
    table = {"log-logistic": LogLogisticLink, "logit": LogLogisticLink,
             "LogLogisticLink": LogLogisticLink, "log-normal": LogNormalLink,
             "probit": LogNormalLink, "LogNormalLink": LogNormalLink}
    if name not in table:
        raise ValueError(f"pod_link = {name!r}: allowed log-logistic (logit) or log-normal "
                         "(probit).")
    return table[name]()


class MonteCarloResult(eqx.Module):
    """Raw per-case features of a Monte Carlo study and the statistics derived from them.

    Arrays (numpy): `cracked` Features with leading axes (sensor, depth, location, realisation);
    `reference` (sensor, realisation) and `reference_repeat` (the second inspection of the same
    uncracked disks, draw 1) (sensor, realisation); `healthy` (sensor, healthy) for the hold-out
    uncracked disks. `depths`, `locations` (m); `seeds` (mistuning seed per realisation),
    `blades` (cracked blade per realisation), `healthy_seeds`. Lengths in metres.

    Statistics are methods/properties computed from these on the host; `to_xarray()` gathers all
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

    # ---- shapes and masks ------------------------------------------------------------------

    @property
    def sensor_labels(self) -> list[str]:
        return [s.label for s in self.sensors]

    @property
    def n_realisations(self) -> int:
        return int(np.asarray(self.seeds).size)

    @property
    def ok(self) -> np.ndarray:
        """Cracked case and its reference both solved, (sensor, depth, location, realisation)."""
        return ((np.asarray(self.cracked.status) == 0)
                & (np.asarray(self.reference.status) == 0)[:, None, None, :])

    @property
    def reference_ok(self) -> np.ndarray:
        return np.asarray(self.reference.status) == 0

    @property
    def healthy_ok(self) -> np.ndarray:
        return np.asarray(self.healthy.status) == 0

    @property
    def n_failed(self) -> int:
        """Cases whose solve failed (status ≠ 0), counted once over the sensors."""
        return int((np.asarray(self.cracked.status)[0] != 0).sum()
                   + (np.asarray(self.reference.status)[0] != 0).sum()
                   + (np.asarray(self.healthy.status)[0] != 0).sum())

    # ---- indicators and criteria -----------------------------------------------------------

    @property
    def indicator(self) -> np.ndarray:
        """2x indicator of the cracked cases (-), (sensor, depth, location, realisation)."""
        return np.where(self.ok, _indicator(self.cracked.harmonics), np.nan)

    @property
    def reference_indicator(self) -> np.ndarray:
        """2x indicator of the uncracked references (-), (sensor, realisation)."""
        return np.where(self.reference_ok, _indicator(self.reference.harmonics), np.nan)

    @property
    def reference_repeat_indicator(self) -> np.ndarray:
        """2x indicator of the second inspection of the references (-), (sensor, realisation)."""
        return np.where(self.reference_ok, _indicator(self.reference_repeat.harmonics), np.nan)

    @property
    def healthy_indicator(self) -> np.ndarray:
        """2x indicator of the hold-out uncracked disks (-), (sensor, healthy)."""
        return np.where(self.healthy_ok, _indicator(self.healthy.harmonics), np.nan)

    @property
    def threshold_quantile(self) -> float:
        return 1.0 - self.false_alarm_target

    @property
    def thresholds(self) -> np.ndarray:
        """Population threshold of the 2x indicator per sensor (-): given, or the
        (1 − false_alarm_target) quantile of the references' indicators."""
        if self.threshold is not None:
            return np.asarray(self.threshold, dtype=float)
        out = []
        for vals in self.reference_indicator:
            vals = vals[np.isfinite(vals)]
            out.append(np.quantile(vals, self.threshold_quantile) if vals.size else np.nan)
        return np.asarray(out)

    @property
    def detected(self) -> np.ndarray:
        """Population criterion: indicator > the sensor's threshold, (sensor, depth, location,
        realisation); False where the case failed (see `ok`)."""
        return self.indicator > self.thresholds[:, None, None, None]

    @property
    def detected_per_disk(self) -> np.ndarray:
        """Per-disk criterion: indicator > detection_factor × the same disk's uncracked
        indicator, (sensor, depth, location, realisation)."""
        return self.indicator > self.detection_factor * self.reference_indicator[:, None, None, :]

    def detected_by(self, criterion: str) -> np.ndarray:
        if criterion not in CRITERIA:
            raise ValueError(f"criterion = {criterion!r}: allowed {CRITERIA}.")
        return self.detected if criterion == "population" else self.detected_per_disk

    # ---- false alarms (always measured on uncracked cases) ---------------------------------

    @property
    def false_alarm_in_sample(self) -> np.ndarray:
        """Fraction of references above the threshold, per sensor. With a threshold set from
        these references it equals the target by construction: a check, not an estimate."""
        return _rate(self.reference_indicator > self.thresholds[:, None], self.reference_ok)

    @property
    def false_alarm_loo(self) -> np.ndarray:
        """Leave-one-out false-alarm rate of the population criterion, per sensor: each reference
        against the threshold set from the other references (a given threshold: in-sample)."""
        if self.threshold is not None:
            return self.false_alarm_in_sample
        out = []
        for vals in self.reference_indicator:
            vals = vals[np.isfinite(vals)]
            if vals.size < 2:
                out.append(np.nan)
                continue
            flags = [vals[i] > np.quantile(np.delete(vals, i), self.threshold_quantile)
                     for i in range(vals.size)]
            out.append(float(np.mean(flags)))
        return np.asarray(out)

    @property
    def false_alarm_healthy(self) -> np.ndarray:
        """False-alarm rate of the population criterion on the hold-out healthy disks (never
        used for the threshold), per sensor; NaN without hold-out disks."""
        if np.asarray(self.healthy_seeds).size == 0:
            return np.full(len(self.sensors), np.nan)
        return _rate(self.healthy_indicator > self.thresholds[:, None], self.healthy_ok)

    @property
    def false_alarm_per_disk(self) -> np.ndarray:
        """False-alarm rate of the per-disk criterion, per sensor: a second inspection of each
        uncracked reference (independent noise) against its first. Exactly 0 for a noise-free
        sensor (the solve is deterministic)."""
        flags = self.reference_repeat_indicator > self.detection_factor * self.reference_indicator
        return _rate(flags, self.reference_ok)

    # ---- rates per (sensor, depth, location) -----------------------------------------------

    @property
    def detection_rate(self) -> np.ndarray:
        """Population criterion, (sensor, depth, location)."""
        return _rate(self.detected, self.ok)

    @property
    def detection_rate_per_disk(self) -> np.ndarray:
        """Per-disk criterion, (sensor, depth, location)."""
        return _rate(self.detected_per_disk, self.ok)

    @property
    def delta_amplitude(self) -> np.ndarray:
        """Cracked minus uncracked amplitude (m), (sensor, depth, location, realisation, N)."""
        d = np.asarray(self.cracked.amplitude) - np.asarray(self.reference.amplitude)[:, None, None]
        return np.where(self.ok[..., None], d, np.nan)

    @property
    def delta_1x(self) -> np.ndarray:
        """Cracked minus uncracked 1x (m), (sensor, depth, location, realisation, N)."""
        c = np.asarray(self.cracked.harmonics)[..., 0]
        r = np.asarray(self.reference.harmonics)[..., 0][:, None, None]
        return np.where(self.ok[..., None], c - r, np.nan)

    @property
    def located_by_amplitude(self) -> np.ndarray:
        """Blade with the largest |change in amplitude| (−1 failed), (sensor, depth, location,
        realisation)."""
        return _argmax_or_missing(np.abs(self.delta_amplitude))

    @property
    def located_by_1x(self) -> np.ndarray:
        """Blade with the largest |change in 1x| (−1 failed)."""
        return _argmax_or_missing(np.abs(self.delta_1x))

    @property
    def localisation_rate_amplitude(self) -> np.ndarray:
        """Fraction located on the cracked blade by amplitude, (sensor, depth, location)."""
        return _rate(self.located_by_amplitude == np.asarray(self.blades), self.ok)

    @property
    def localisation_rate_1x(self) -> np.ndarray:
        """Fraction located on the cracked blade by 1x, (sensor, depth, location)."""
        return _rate(self.located_by_1x == np.asarray(self.blades), self.ok)

    @property
    def n_ok(self) -> np.ndarray:
        """Realisations that solved, (sensor, depth, location)."""
        return self.ok.sum(axis=-1)

    # ---- POD -------------------------------------------------------------------------------

    def pod_fits(self) -> dict:
        """POD fits per (sensor index, criterion, location index): a `PODFit`, or the message
        of why the data do not define one (str)."""
        out = {}
        depths = np.asarray(self.depths, dtype=float)
        for c in CRITERIA:
            hits_all = self.detected_by(c)
            for s in range(len(self.sensors)):
                for j in range(np.asarray(self.locations).size):
                    ok = self.ok[s, :, j, :]
                    sizes = np.broadcast_to(depths[:, None], ok.shape)[ok]
                    hits = hits_all[s, :, j, :][ok]
                    try:
                        out[(s, c, j)] = fit_pod(sizes, hits, link=self.pod_link)
                    except (ValueError, RuntimeError) as err:
                        out[(s, c, j)] = str(err) or type(err).__name__
        return out

    def pod_table(self) -> dict:
        """POD numbers as arrays (sensor, criterion, location): a50, a90, a90_95 (m), mu (ln m),
        sigma (-), n_inspections, n_hits, and message ("ok" or why the fit is undefined)."""
        shape = (len(self.sensors), len(CRITERIA), np.asarray(self.locations).size)
        table = {k: np.full(shape, np.nan) for k in ("a50", "a90", "a90_95", "mu", "sigma")}
        table["n_inspections"] = np.zeros(shape, np.int64)
        table["n_hits"] = np.zeros(shape, np.int64)
        table["message"] = np.full(shape, "ok", dtype=object)
        for (s, c, j), fit in self.pod_fits().items():
            i = (s, CRITERIA.index(c), j)
            ok = self.ok[s, :, j, :]
            table["n_inspections"][i] = int(ok.sum())
            table["n_hits"][i] = int((self.detected_by(c)[s, :, j, :] & ok).sum())
            if isinstance(fit, str):
                table["message"][i] = fit
                continue
            table["a50"][i], table["a90"][i] = fit.a50, fit.a90
            table["a90_95"][i] = fit.a90_95
            table["mu"][i], table["sigma"][i] = fit.mu, fit.sigma
        return table

    # ---- ROC -------------------------------------------------------------------------------

    @property
    def uncracked_indicator(self) -> list[np.ndarray]:
        """Per sensor, the finite indicators of every uncracked case (references + hold-out)."""
        out = []
        for s in range(len(self.sensors)):
            vals = np.concatenate([self.reference_indicator[s], self.healthy_indicator[s]])
            out.append(vals[np.isfinite(vals)])
        return out

    def roc(self, n_points: int = ROC_POINTS) -> dict:
        """ROC of the 2x indicator: the threshold swept over quantiles of the pooled indicators.

        **Returns** dict of arrays: `threshold` (sensor, point); `false_positive_rate`
        (sensor, point) on all uncracked cases; `true_positive_rate` (sensor, depth, location,
        point); `auc` (sensor, depth, location), the exact Mann–Whitney area
        P(cracked > uncracked) + P(equal)/2.
        """
        n_s, n_d, n_l = self.indicator.shape[:3]
        thr = np.full((n_s, n_points + 1), np.nan)
        fpr = np.full((n_s, n_points + 1), np.nan)
        tpr = np.full((n_s, n_d, n_l, n_points + 1), np.nan)
        auc = np.full((n_s, n_d, n_l), np.nan)
        for s in range(n_s):
            neg = self.uncracked_indicator[s]
            pos_all = self.indicator[s]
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
        return {"threshold": thr, "false_positive_rate": fpr, "true_positive_rate": tpr,
                "auc": auc}

    # ---- output ----------------------------------------------------------------------------

    def to_xarray(self):
        """A labelled xarray Dataset: raw features, indicators, criteria, rates, false alarms,
        POD numbers and ROC curves (dims sensor, depth, location, realisation, healthy, …)."""
        return _to_xarray(self)

    def save(self, path: str | os.PathLike) -> Path:
        """Write the study to netCDF (`.nc`) or zarr (`.zarr`, needs zarr); returns the path."""
        from ._results import save_dataset

        return save_dataset(self.to_xarray(), path)

    def summary(self) -> str:
        """A plain-text table: rates per sensor, location and depth; false alarms; POD."""
        return _summary(self)

    def plot(self, folder: str | os.PathLike) -> list[Path]:
        """POD curves, rates vs depth (and location), ROC curves as PNG files in `folder`."""
        return plot_montecarlo(self, folder)


# --------------------------------------------------------------------------------------------
# The study
# --------------------------------------------------------------------------------------------


def montecarlo(disk: Disk, *, depths, locations, n_seeds: int, noise=None, base_seed: int = 0,
               crack_blade: int = 0, random_blade: bool = False, blade_seed: int = 0,
               n_healthy: int = 0, noise_seed: int = 0, false_alarm_target: float = 0.05,
               threshold=None, detection_factor: float = 2.0, pod_link="log-logistic",
               chunk_size: int = 64, progress: bool = True,
               checkpoint_dir: str | os.PathLike | None = None, recompute_stale: bool = False,
               transient_periods: int = 50,
               window_periods: int = 16, samples_per_period: int = 256, solver=None,
               rtol: float | None = None, atol: float | None = None,
               max_steps: int = 2_000_000, devices=None, executor=None) -> MonteCarloResult:
    """A Monte Carlo mistuning study of crack detection, localisation and POD.

    **Arguments:**

    - `disk`: the Disk (its `mistuning_std` sets the spread of the realisations).
    - `depths`: crack depths a (m), each in (0, H). `locations`: distances l_c of the crack from
      the blade tip (m), in [0, L].
    - `n_seeds`: mistuning realisations (≥ 2); realisation r uses the seed `base_seed + r`.
    - `noise`: the sensor(s) reading the windows before the features: None (exact), a std (m) of
      white noise, an `ExactSensor`/`WhiteNoise`/`TipTiming`, or a sequence of them (all read
      the same solved disks). References and hold-out disks are read the same way.
    - `crack_blade`: the cracked blade of every realisation; or `random_blade=True`: drawn per
      realisation from `numpy.random.default_rng(blade_seed)` (recorded in `blades`).
    - `n_healthy`: extra uncracked disks (seeds `base_seed + n_seeds + j`) on which the
      population threshold's false-alarm rate is measured out of sample.
    - `noise_seed`: case i's noise key is `fold_in(PRNGKey(noise_seed), i)` (i its index in the
      study's flat case list), so chunking and resuming do not change the noise.
    - `false_alarm_target`: the threshold is the (1 − target) quantile of the references'
      2x indicators; or `threshold`: a given value (one, or one per sensor).
    - `detection_factor`: factor of the per-disk criterion (as `sweep`).
    - `pod_link`: "log-logistic" (default, MIL-HDBK-1823A) or "log-normal", or an
      `AbstractPODLink`.
    - `chunk_size`, `progress`, `checkpoint_dir`, `recompute_stale`: see `run_cases`
      (resumable with a folder).
    - `devices`, `executor`: where the chunks run (every local device by default; Dask
      workers with an executor): see `run_cases`.
    - The rest: see `SolveOptions`.

    `depths` and `locations` are batches: non-empty 1-D lists, tuples or arrays of numbers.

    **Returns:** a `MonteCarloResult`. Failed solves are reported (status), never raised.
    """

    instance("disk", disk, Disk, "a bladejax.Disk")
    depths = real_array("depths", depths, "m", low=0.0, low_open=True,
                        high=_host_bound(disk.thickness), high_open=True, entry="Crack.depth")
    locations = real_array("locations", locations, "m", low=0.0, high=_host_bound(disk.length),
                           entry="Crack.location")
    n_seeds = int(integer("n_seeds", n_seeds, low=2))
    n_healthy = int(integer("n_healthy", n_healthy, low=0))
    base_seed = int(integer("base_seed", base_seed, low=0))
    noise_seed = int(integer("noise_seed", noise_seed, low=0))
    blade_seed = int(integer("blade_seed", blade_seed, low=0))
    boolean("random_blade", random_blade)
    if not random_blade:
        integer("crack_blade", crack_blade, low=0)
        Crack(blade=crack_blade).validate(disk)
    real("false_alarm_target", false_alarm_target, low=0.0, high=1.0, low_open=True,
         high_open=True)
    real("detection_factor", detection_factor, low=0.0, low_open=True)
    if isinstance(pod_link, str):
        link = _link_from_name(pod_link)
    else:
        link = instance("pod_link", pod_link, AbstractPODLink,
                        "'log-logistic', 'log-normal' or an AbstractPODLink")
    sensors = _as_sensors(noise)
    if threshold is not None:
        if isinstance(threshold, (list, tuple, np.ndarray, jax.Array)):
            values = real_array("threshold", threshold)
            if values.size not in (1, len(sensors)):
                raise ValueError(f"threshold = {threshold!r} has {values.size} values: allowed "
                                 f"one, or one per sensor ({len(sensors)}).")
        else:
            values = np.asarray([real("threshold", threshold)], dtype=float)
        threshold = tuple(float(t) for t in np.broadcast_to(values, (len(sensors),)))
    # chunk_size, progress and checkpoint_dir are checked by run_cases before any solve.
    options = SolveOptions(transient_periods, window_periods, samples_per_period, solver, rtol,
                           atol, max_steps)
    for sensor in sensors:
        sensor.check(disk, options)

    seeds = base_seed + np.arange(n_seeds, dtype=np.int64)
    healthy_seeds = base_seed + n_seeds + np.arange(n_healthy, dtype=np.int64)
    if random_blade:
        blades = np.random.default_rng(blade_seed).integers(0, disk.n_blades, size=n_seeds)
    else:
        blades = np.full(n_seeds, int(crack_blade))
    blades = blades.astype(np.int64)

    # Flat case list: references, hold-out healthy disks, then cracked (depth, location, r).
    n_d, n_l = depths.size, locations.size
    d, l_, r = np.meshgrid(depths, locations, np.arange(n_seeds), indexing="ij")
    all_depth = np.concatenate([np.zeros(n_seeds + n_healthy), d.ravel()])
    all_loc = np.concatenate([np.zeros(n_seeds + n_healthy), l_.ravel()])
    all_seed = np.concatenate([seeds, healthy_seeds, seeds[r.ravel()]])
    all_blade = np.concatenate([blades, np.zeros(n_healthy, np.int64), blades[r.ravel()]])
    panel = SensorPanel(sensors=sensors, engine_order=int(disk.engine_order))
    feats = run_cases(disk, depths=all_depth, locations=all_loc, seeds=all_seed,
                      blades=all_blade, options=options, chunk_size=chunk_size,
                      progress=progress, checkpoint_dir=checkpoint_dir, measurement=panel,
                      measurement_seed=noise_seed, recompute_stale=recompute_stale,
                      devices=devices, executor=executor)  # scale hook

    # feats leaves: (case, sensor, draw, ...). Move the sensor axis first.
    def part(lo, hi, draw, shape):
        out = {}
        for k in _FIELDS:
            a = np.asarray(getattr(feats, k))[lo:hi, :, draw]
            a = np.moveaxis(a, 1, 0)
            out[k] = a.reshape((len(sensors),) + shape + a.shape[2:])
        return Features(**out)

    n_ref_h = n_seeds + n_healthy
    return MonteCarloResult(
        depths=depths, locations=locations, seeds=seeds, blades=blades,
        healthy_seeds=healthy_seeds,
        cracked=part(n_ref_h, None, 0, (n_d, n_l, n_seeds)),
        reference=part(0, n_seeds, 0, (n_seeds,)),
        reference_repeat=part(0, n_seeds, 1, (n_seeds,)),
        healthy=part(n_seeds, n_ref_h, 0, (n_healthy,)),
        disk=disk, sensors=sensors, options=options,
        false_alarm_target=float(false_alarm_target), threshold=threshold,
        detection_factor=float(detection_factor), pod_link=link, random_blade=bool(random_blade),
        base_seed=base_seed, blade_seed=blade_seed, noise_seed=noise_seed)


# --------------------------------------------------------------------------------------------
# xarray / files
# --------------------------------------------------------------------------------------------


def _to_xarray(res: MonteCarloResult):
    import xarray as xr

    from ._results import disk_attributes, features_dataset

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

    def put(name, value, dims, units, long_name):
        ds[name] = xr.DataArray(np.asarray(value), dims=dims,
                                attrs={"units": units, "long_name": long_name})

    put("indicator", res.indicator, case, "1", "largest 2x/1x ratio over blades")
    put("reference_indicator", res.reference_indicator, ("sensor", "realisation"), "1",
        "largest 2x/1x ratio over blades, uncracked reference")
    put("reference_repeat_indicator", res.reference_repeat_indicator, ("sensor", "realisation"),
        "1", "largest 2x/1x ratio, second inspection of the uncracked reference")
    put("healthy_indicator", res.healthy_indicator, ("sensor", "healthy"), "1",
        "largest 2x/1x ratio over blades, hold-out uncracked disk")
    put("threshold", res.thresholds, ("sensor",), "1",
        "population threshold of the 2x indicator" + (
            " (given)" if res.threshold is not None else
            f" ({res.threshold_quantile:g} quantile of the references)"))
    put("detected", res.detected.astype(np.int8), case, "1",
        "population criterion: indicator above threshold (1 = yes)")
    put("detected_per_disk", res.detected_per_disk.astype(np.int8), case, "1",
        f"per-disk criterion: indicator above {res.detection_factor:g} x own uncracked")
    put("located_by_amplitude", res.located_by_amplitude, case, "1",
        "blade with largest |change in amplitude| (-1 failed)")
    put("located_by_1x", res.located_by_1x, case, "1",
        "blade with largest |change in 1x| (-1 failed)")
    put("n_ok", res.n_ok, rate, "1", "realisations solved")
    put("detection_rate", res.detection_rate, rate, "1", "population criterion detection rate")
    put("detection_rate_per_disk", res.detection_rate_per_disk, rate, "1",
        "per-disk criterion detection rate")
    put("localisation_rate_amplitude", res.localisation_rate_amplitude, rate, "1",
        "fraction located on the cracked blade by change in amplitude")
    put("localisation_rate_1x", res.localisation_rate_1x, rate, "1",
        "fraction located on the cracked blade by change in 1x")
    put("false_alarm_in_sample", res.false_alarm_in_sample, ("sensor",), "1",
        "references above the threshold (= target by construction if set from them)")
    put("false_alarm_loo", res.false_alarm_loo, ("sensor",), "1",
        "leave-one-out false-alarm rate of the population criterion on the references")
    put("false_alarm_healthy", res.false_alarm_healthy, ("sensor",), "1",
        "false-alarm rate of the population criterion on the hold-out healthy disks")
    put("false_alarm_per_disk", res.false_alarm_per_disk, ("sensor",), "1",
        "false-alarm rate of the per-disk criterion (second inspection of the references)")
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
    ds.attrs.update(disk_attributes(res.disk))
    ds.attrs.update({f"options.{k}": v for k, v in res.options.attributes().items()})
    ds.attrs.update({
        "kind": "bladejax.MonteCarloResult", "model": "bladejax MODEL.md",
        "sensors": json.dumps([sensor_to_dict(s) for s in res.sensors]),
        "false_alarm_target": res.false_alarm_target,
        "threshold": json.dumps(None if res.threshold is None else list(res.threshold)),
        "detection_factor": res.detection_factor, "pod_link": _link_name(res.pod_link),
        "random_blade": int(res.random_blade), "base_seed": res.base_seed,
        "blade_seed": res.blade_seed, "noise_seed": res.noise_seed,
    })
    return ds


def load_montecarlo(path: str | os.PathLike) -> MonteCarloResult:
    """Read a file written by `MonteCarloResult.save` back into a MonteCarloResult (the
    statistics are recomputed from the stored raw features)."""
    import xarray as xr

    from ._results import disk_from_attributes

    path = Path(path)
    ds = xr.open_zarr(path) if path.suffix == ".zarr" else xr.load_dataset(path, engine="netcdf4")
    if ds.attrs.get("kind") != "bladejax.MonteCarloResult":
        raise ValueError(f"{str(path)!r} is not a bladejax Monte Carlo results file.")

    def feats(prefix):
        return Features(**{k: ds[prefix + k].values for k in _FIELDS})

    opt = {k[len("options."):]: v for k, v in ds.attrs.items() if k.startswith("options.")}
    options = SolveOptions.from_attributes(opt)
    threshold = json.loads(ds.attrs["threshold"])
    return MonteCarloResult(
        depths=ds["depth"].values, locations=ds["location"].values, seeds=ds["seed"].values,
        blades=ds["cracked_blade"].values, healthy_seeds=ds["healthy_seed"].values,
        cracked=feats(""), reference=feats("reference_"),
        reference_repeat=feats("reference_repeat_"), healthy=feats("healthy_"),
        disk=disk_from_attributes(ds.attrs),
        sensors=tuple(sensor_from_dict(s) for s in json.loads(ds.attrs["sensors"])),
        options=options, false_alarm_target=float(ds.attrs["false_alarm_target"]),
        threshold=None if threshold is None else tuple(threshold),
        detection_factor=float(ds.attrs["detection_factor"]),
        pod_link=_link_from_name(str(ds.attrs["pod_link"])),
        random_blade=bool(int(ds.attrs["random_blade"])), base_seed=int(ds.attrs["base_seed"]),
        blade_seed=int(ds.attrs["blade_seed"]), noise_seed=int(ds.attrs["noise_seed"]))


# --------------------------------------------------------------------------------------------
# Summary
# --------------------------------------------------------------------------------------------


def _pct(x) -> str:
    return "   n/a" if not np.isfinite(x) else f"{100 * x:5.1f}%"


def _mm(x) -> str:
    return "n/a" if not np.isfinite(x) else ("inf" if np.isinf(x) else f"{x * 1e3:.3f} mm")


def _summary(res: MonteCarloResult) -> str:
    n_r = res.n_realisations
    n_h = np.asarray(res.healthy_seeds).size
    seeds = np.asarray(res.seeds)
    blades = (f"random blade per realisation (blade_seed {res.blade_seed})" if res.random_blade
              else f"crack in blade {int(np.asarray(res.blades)[0])}")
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
                head = f"POD ({_link_name(res.pod_link)}, {c} criterion) at {loc * 1e3:.0f} mm: "
                if msg != "ok":
                    lines.append(head + f"no fit ({msg})")
                else:
                    lines.append(head + f"a50 = {_mm(pod['a50'][s, c_i, j])}, a90 = "
                                 f"{_mm(pod['a90'][s, c_i, j])}, a90/95 = "
                                 f"{_mm(pod['a90_95'][s, c_i, j])} "
                                 f"({pod['n_hits'][s, c_i, j]}/{pod['n_inspections'][s, c_i, j]}"
                                 " hits)")
    return "\n".join(lines)


# --------------------------------------------------------------------------------------------
# Figures
# --------------------------------------------------------------------------------------------


def plot_montecarlo(res: MonteCarloResult, folder: str | os.PathLike, *,
                    prefix: str = "montecarlo_") -> list[Path]:
    """PNG figures: POD curves with the 95% lower band and the hit rates; detection and
    localisation rates vs depth (and vs location if several); ROC curves of the 2x indicator."""
    from ._plots import _pyplot, _save

    plt = _pyplot()
    folder = Path(folder)
    paths = []
    order = np.argsort(np.asarray(res.depths))  # curves by depth, whatever the input order
    depths_mm = np.asarray(res.depths)[order] * 1e3
    locs = np.asarray(res.locations)
    n_s = len(res.sensors)
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    fits = res.pod_fits()

    # POD curves
    fig, axes = plt.subplots(1, len(CRITERIA), figsize=(5.2 * len(CRITERIA), 3.8), squeeze=False)
    a_grid = np.geomspace(depths_mm.min() * 0.5, min(depths_mm.max() * 1.5,
                                                     res.disk.thickness * 1e3 * 0.99), 200) * 1e-3
    for c_i, c in enumerate(CRITERIA):
        ax = axes[0, c_i]
        for s in range(n_s):
            for j in range(locs.size):
                col = colors[(s * locs.size + j) % len(colors)]
                name = res.sensor_labels[s] + (f", {locs[j] * 1e3:.0f} mm" if locs.size > 1 else "")
                rate = (res.detection_rate if c == "population"
                        else res.detection_rate_per_disk)[s, order, j]
                # dots side by side (the sensors share depths): a small shift per curve
                shift = 1.0 + 0.012 * (s * locs.size + j - 0.5 * (n_s * locs.size - 1))
                ax.plot(depths_mm * shift, rate, "o", color=col, ms=4)
                fit = fits[(s, c, j)]
                if isinstance(fit, str):
                    ax.plot([], [], "o", color=col, label=f"{name} (no fit)")
                    continue
                ax.plot(a_grid * 1e3, fit.pod(a_grid), "-", color=col,
                        label=f"{name}: a90 {fit.a90 * 1e3:.2f}, a90/95 "
                              f"{_mm(fit.a90_95).replace(' mm', '')} mm")
                ax.plot(a_grid * 1e3, fit.pod_lower(a_grid), "--", color=col, lw=0.8)
        ax.axhline(0.9, color="0.5", lw=0.6, ls=":")
        ax.set_xlabel("crack depth a (mm)")
        ax.set_ylabel("probability of detection")
        ax.set_ylim(-0.03, 1.03)
        ax.set_title(f"POD, {c.replace('_', '-')} criterion (dots: rates; --: 95% lower)",
                     fontsize=9)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="lower right")
    paths.append(_save(fig, folder / f"{prefix}pod.png"))

    # rates vs depth (and location)
    rates = (("detection (population)", res.detection_rate),
             ("detection (per disk)", res.detection_rate_per_disk),
             ("located by amplitude", res.localisation_rate_amplitude),
             ("located by 1x", res.localisation_rate_1x))
    fig, axes = plt.subplots(1, n_s, figsize=(4.6 * n_s, 3.6), squeeze=False, sharey=True)
    for s in range(n_s):
        ax = axes[0, s]
        for k, (name, arr) in enumerate(rates):
            for j in range(locs.size):
                ax.plot(depths_mm, arr[s, order, j], marker="os^v"[k], ms=4, color=colors[k],
                        ls=["-", "--", ":", "-."][j % 4],
                        label=name + (f", {locs[j] * 1e3:.0f} mm" if locs.size > 1 else ""))
        ax.set_title(res.sensor_labels[s], fontsize=9)
        ax.set_xlabel("crack depth a (mm)")
        ax.set_ylim(-0.03, 1.03)
        ax.grid(alpha=0.3)
    axes[0, 0].set_ylabel("rate over realisations")
    axes[0, 0].legend(fontsize=7)
    paths.append(_save(fig, folder / f"{prefix}rates_depth.png"))
    if locs.size > 1:
        fig, axes = plt.subplots(1, n_s, figsize=(4.6 * n_s, 3.6), squeeze=False, sharey=True)
        for s in range(n_s):
            ax = axes[0, s]
            for k, (name, arr) in enumerate(rates):
                for i in range(depths_mm.size):
                    ax.plot(locs * 1e3, arr[s, order[i], :], marker="os^v"[k], ms=4,
                            color=colors[k], alpha=0.4 + 0.6 * (i + 1) / depths_mm.size,
                            label=name if i == depths_mm.size - 1 else None)
            ax.set_title(res.sensor_labels[s] + " (darker = deeper)", fontsize=9)
            ax.set_xlabel("crack distance from tip l_c (mm)")
            ax.set_ylim(-0.03, 1.03)
            ax.grid(alpha=0.3)
        axes[0, 0].set_ylabel("rate over realisations")
        axes[0, 0].legend(fontsize=7)
        paths.append(_save(fig, folder / f"{prefix}rates_location.png"))

    # ROC
    roc = res.roc()
    fig, axes = plt.subplots(1, n_s, figsize=(4.0 * n_s, 3.8), squeeze=False)
    cmap = plt.get_cmap("viridis")
    for s in range(n_s):
        ax = axes[0, s]
        for j in range(locs.size):
            for i in range(depths_mm.size):
                ax.plot(roc["false_positive_rate"][s], roc["true_positive_rate"][s, order[i], j],
                        color=cmap(i / max(depths_mm.size - 1, 1)), lw=1.0,
                        ls=["-", "--", ":", "-."][j % 4],
                        label=f"{depths_mm[i]:.2f} mm" + (f", {locs[j] * 1e3:.0f} mm"
                                                          if locs.size > 1 else "")
                        + f" (AUC {roc['auc'][s, order[i], j]:.2f})")
        ax.plot([0, 1], [0, 1], color="0.6", lw=0.6, ls=":")
        ax.axvline(res.false_alarm_target, color="0.5", lw=0.6, ls="--")
        ax.set_xlabel("false-alarm rate (uncracked disks)")
        ax.set_ylabel("detection rate")
        ax.set_title(f"ROC of the 2x indicator, {res.sensor_labels[s]}", fontsize=9)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=6, loc="lower right")
    paths.append(_save(fig, folder / f"{prefix}roc.png"))
    return paths


# --------------------------------------------------------------------------------------------
# Command line
# --------------------------------------------------------------------------------------------

_STUDY_KEYS = {"depths", "locations", "n_seeds", "base_seed", "crack_blade", "random_blade",
               "blade_seed", "n_healthy", "noise_seed", "false_alarm_target", "threshold",
               "detection_factor", "pod_link", "chunk_size", "checkpoint_dir"}
_SOLVE_KEYS = {"transient_periods", "window_periods", "samples_per_period", "solver", "rtol",
               "atol", "max_steps"}


def add_cli_parser(sub) -> None:
    """Add the `montecarlo` subcommand to the `bladejax` argparse subparsers."""
    p = sub.add_parser(
        "montecarlo", help="run a Monte Carlo mistuning study described in a TOML file "
                           "(see sweeps/montecarlo.toml)",
        description="Run the Monte Carlo study of a TOML file: tables [disk] (Disk fields, SI), "
                    "[montecarlo] (depths and locations in m, n_seeds, base_seed, crack_blade or "
                    "random_blade + blade_seed, n_healthy, noise_seed, false_alarm_target or "
                    "threshold, detection_factor, pod_link, chunk_size, checkpoint_dir), "
                    "[[sensors]] (type = exact | white_noise (std m) | tip_timing (probes or "
                    "probe_angles, std, n_harmonics)), [solve] and [output] folder. Writes "
                    "results.nc, summary.txt and figures into the output folder. Rerun the same "
                    "command to resume an interrupted study (with checkpoint_dir).")
    p.add_argument("config", type=Path, help="the TOML file")
    p.add_argument("--out", type=Path, help="output folder (default: [output] folder of the "
                   "config, else ./bladejax-output/<config name>)")
    p.add_argument("--chunk-size", type=int, help="cases per vmapped solve (overrides config)")
    p.add_argument("--no-progress", action="store_true", help="hide the progress bar")
    p.add_argument("--recompute-stale", action="store_true", help="solve again, in the same "
                   "checkpoint_dir, the chunks that other code (another bladejax version or "
                   "source) wrote there (default: refuse such a folder)")


def config_kwargs(config: dict, source: str = "config") -> tuple[Disk, dict]:
    """(disk, keyword arguments of `montecarlo`) from a parsed TOML config."""
    from .cli import disk_from_table, solver_from_name, table_of

    unknown = set(config) - {"disk", "montecarlo", "sensors", "solve", "output"}
    if unknown:
        raise ValueError(f"{source}: unknown tables {sorted(unknown)}; allowed disk, montecarlo, "
                         "sensors, solve, output.")
    disk = disk_from_table(table_of(config, "disk", source))
    study = table_of(config, "montecarlo", source)
    bad = set(study) - _STUDY_KEYS
    if bad or not {"depths", "locations", "n_seeds"} <= set(study):
        raise ValueError(f"{source}: [montecarlo] needs depths and locations (m) and n_seeds and "
                         f"may have {sorted(_STUDY_KEYS)}; got {sorted(study)}.")
    solve = table_of(config, "solve", source)
    if set(solve) - _SOLVE_KEYS:
        raise ValueError(f"{source}: [solve] has unknown keys {sorted(set(solve) - _SOLVE_KEYS)};"
                         f" allowed {sorted(_SOLVE_KEYS)}.")
    if "solver" in solve:
        solve["solver"] = solver_from_name(solve["solver"])
    sensors = config.get("sensors")
    if sensors is not None:
        if (not isinstance(sensors, list) or not sensors
                or not all(isinstance(t, dict) for t in sensors)):
            raise TypeError(f"{source}: sensors = {sensors!r} has the wrong type: allowed an "
                            "array of tables [[sensors]].")
        study["noise"] = [sensor_from_dict(t) for t in sensors]
    return disk, {**study, **solve}


def run_cli(args) -> int:
    """The `bladejax montecarlo CONFIG.toml` command; returns the exit code."""
    config = tomllib.loads(Path(args.config).read_text())
    disk, kwargs = config_kwargs(config, str(args.config))
    if getattr(args, "chunk_size", None) is not None:
        kwargs["chunk_size"] = args.chunk_size
    if getattr(args, "recompute_stale", False):
        kwargs["recompute_stale"] = True
    from .cli import output_folder

    out = output_folder(config, args, str(args.config))  # writable, checked before the solve
    t0 = time.perf_counter()
    result = montecarlo(disk, progress=not args.no_progress, **kwargs,
                        **getattr(args, "scale", {}))  # scale hook: devices, executor
    elapsed = time.perf_counter() - t0
    result.save(out / "results.nc")
    figures = plot_montecarlo(result, out / "figures")
    table = result.summary()
    (out / "summary.txt").write_text(table + "\n")
    print(table)
    n_cases = (result.n_realisations * (1 + np.asarray(result.depths).size
                                        * np.asarray(result.locations).size)
               + np.asarray(result.healthy_seeds).size)
    print(f"\n{n_cases} cases solved in {elapsed:.1f} s; {result.n_failed} failed. "
          f"Results: {out / 'results.nc'}; figures: {len(figures)} PNG in {out / 'figures'}.",
          file=sys.stdout)
    return 1 if result.n_failed else 0
