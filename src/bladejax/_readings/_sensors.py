"""Sensor models: how a simulated displacement window is read before its features are taken
(MODEL.md §7): the exact displacements (`ExactSensor`), white measurement noise (`WhiteNoise`),
or blade tip timing (`TipTiming`, each blade seen once per revolution by each probe).

`SensorPanel` is the measurement a Monte Carlo study hands to `run_cases`: every sensor reads
every window, twice with independent noise (draw 0: the measurement; draw 1: a second
inspection, on which the per-disk criterion's false alarms are measured).
"""

import abc

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._config import TYPE, from_dict, register
from .._engine._batch import AbstractMeasurement
from .._model._disk import Disk
from .._solvers._features import (
    N_HARMONICS,
    SPECTRUM_ORDERS,
    Features,
    amplitude as _amplitude,
    harmonics as _harmonics,
    spectrum as _spectrum,
)
from ._measurement import (
    add_white_noise,
    check_probe_layout,
    tip_timing_harmonics,
    tip_timing_samples,
)
from .._engine._solve import SolveOptions
from .._validate import host_float, host_int, integer, real, real_array

N_DRAWS = 2  # draw 0: the measurement; draw 1: a second inspection (per-disk false alarms)


class AbstractSensor(eqx.Module):
    """A sensor model: how a displacement window is read before its features are taken.

    Subclasses implement `measure` (jittable, vmappable), `label`, and `check`, which runs on the
    host before a study. All fields are static (hashable): a sensor is part of a study's fingerprint.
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

    @abc.abstractmethod
    def check(self, disk: Disk, options: SolveOptions) -> None:
        """Host-side check of the sensor against a study (raise ValueError if unusable)."""
        raise NotImplementedError


def _window_features(blade, tenon, window_periods):
    return (_amplitude(blade), _harmonics(blade, window_periods), _amplitude(tenon),
            _harmonics(tenon, window_periods),
            jnp.moveaxis(_spectrum(blade, window_periods), 0, -1))


@register(aliases=("exact",))
class ExactSensor(AbstractSensor):
    """The exact simulated displacements, every sample (the features of `simulate`)."""

    def measure(self, blade, tenon, key, *, period, options, engine_order):
        return _window_features(blade, tenon, options.window_periods)

    def check(self, disk, options):
        pass  # reads any window

    @property
    def label(self) -> str:
        return "exact"


@register(aliases=("white_noise",))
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

    def check(self, disk, options):
        pass  # reads any window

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


#: Tip-timing probes: casings carry a few to a few dozen; 1000 refuses a typo (10**12 probes
#: would be allocated by `equally_spaced` before any check could see them).
MAX_PROBES = 1000


@register(aliases=("tip_timing",))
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
        if len(self.probe_angles) > MAX_PROBES:
            raise ValueError(f"TipTiming.probe_angles has {len(self.probe_angles)} probes: "
                             f"allowed 1 to {MAX_PROBES} (casings carry a few dozen at most).")
        real("TipTiming.std", self.std, "m", low=0.0)
        # the 2x indicator needs 2 harmonics; the features hold 5
        integer("TipTiming.n_harmonics", self.n_harmonics, low=2, high=N_HARMONICS)

    @classmethod
    def equally_spaced(cls, n_probes: int, *, std: float = 0.0,
                       n_harmonics: int = N_HARMONICS) -> "TipTiming":
        """`n_probes` probes at 2π·p/n_probes (rad)."""
        integer("n_probes", n_probes, low=1, high=MAX_PROBES,
                why="casings carry a few dozen at most")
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


def sensor_from_table(table: dict) -> AbstractSensor:
    """A sensor from a TOML-style table (`_config.from_dict`: `type` = "exact",
    "white_noise", "tip_timing" or a class name, then its fields); tip timing also takes
    `probes` = a number of equally spaced probes instead of `probe_angles` (rad)."""
    table = dict(table)
    if "probes" in table and table.get(TYPE) in ("tip_timing", "TipTiming"):
        if "probe_angles" in table:
            raise ValueError("tip_timing sensor: give probes or probe_angles, not both.")
        table["probe_angles"] = TipTiming.equally_spaced(table.pop("probes")).probe_angles
    return from_dict(table, AbstractSensor, where="sensor")


def as_sensors(sensors) -> tuple:
    """The `sensors` argument of a study as a tuple of sensors: None → (exact,); a number →
    white noise of that std (m); a sensor; a TOML-style dict (`sensor_from_table`); or a
    sequence of them."""
    items = sensors if isinstance(sensors, (list, tuple)) else [sensors]
    out = []
    for item in items:
        if item is None:
            out.append(ExactSensor())
        elif isinstance(item, AbstractSensor):
            out.append(item)
        elif isinstance(item, (int, float, np.floating, np.integer)) and not isinstance(item, bool):
            out.append(ExactSensor() if float(item) == 0.0 else WhiteNoise(float(item)))
        elif isinstance(item, dict):
            out.append(sensor_from_table(item))
        else:
            raise TypeError(f"sensors = {item!r} ({type(item).__name__}) has the wrong type: "
                            "allowed None, a std (m), a sensor (ExactSensor, WhiteNoise, "
                            "TipTiming) or a sequence of them.")
    if not out:
        raise ValueError("sensors = []: give at least one sensor; allowed None (the exact "
                         "displacements), a std (m), a sensor or a sequence of them.")
    labels = [s.label for s in out]
    if len(set(labels)) != len(labels):
        raise ValueError(f"sensors: the sensors must differ; got {labels} (allowed: each sensor "
                         "once).")
    return tuple(out)


class SensorPanel(AbstractMeasurement):
    """The measurement given to `run_cases`: every sensor reads every window, `draws` times.

    The features come back with leading axes (sensor, draw). Draw d of sensor s uses the key
    fold_in(fold_in(case key, s), d). `steadiness`, `orbit_residual`, `contraction`,
    `window_rtol`, `status` and `num_steps` describe the solve and are the same for every
    sensor and draw.
    """

    sensors: tuple = eqx.field(static=True)
    engine_order: int = eqx.field(default=1, static=True)
    draws: int = eqx.field(default=N_DRAWS, static=True)

    def features(self, blade, tenon, key, *, period, options, report) -> Features:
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
            **{k: jnp.broadcast_to(v, lead + jnp.shape(v)) for k, v in report.items()})
