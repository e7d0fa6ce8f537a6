"""Vibration features of a steady window (MODEL.md §7).

The window holds an integer number of excitation periods sampled uniformly, so the k-th harmonic
k·ω falls exactly on FFT bin k·(number of periods) and no window function is needed.
"""

import equinox as eqx
import jax.numpy as jnp
from jaxtyping import Array, Float, Int

N_HARMONICS = 5  # 1x … 5x
SPECTRUM_ORDERS = 6  # spectra are kept up to 6x for the figures


def amplitude(signal: Float[Array, "time ..."]) -> Float[Array, "..."]:
    """Vibration amplitude (max − min)/2 over the window, along axis 0 (units of the signal)."""
    return 0.5 * (jnp.max(signal, axis=0) - jnp.min(signal, axis=0))


def spectrum(signal: Float[Array, "time ..."], window_periods: int,
             max_order: int = SPECTRUM_ORDERS) -> Float[Array, "bins ..."]:
    """Single-sided amplitude spectrum along axis 0, bins 0 … max_order·window_periods.

    Bin j is the frequency j/window_periods times the excitation frequency; the amplitude of a
    component A·cos(kωt + θ) is A at bin k·window_periods (exactly, for integer periods).
    """
    n = signal.shape[0]
    coeffs = jnp.fft.rfft(signal, axis=0)[: max_order * window_periods + 1]
    scale = jnp.full((coeffs.shape[0],) + (1,) * (signal.ndim - 1), 2.0 / n)
    scale = scale.at[0].set(1.0 / n)  # the mean is not doubled
    return jnp.abs(coeffs) * scale


def harmonics(signal: Float[Array, "time ..."], window_periods: int,
              n_harmonics: int = N_HARMONICS) -> Float[Array, "... harmonics"]:
    """Amplitudes of the harmonics 1x … n_harmonics·x (units of the signal), last axis."""
    spec = spectrum(signal, window_periods, max_order=n_harmonics)
    bins = window_periods * jnp.arange(1, n_harmonics + 1)
    return jnp.moveaxis(spec[bins], 0, -1)


def steadiness(signal: Float[Array, "time blades"], window_periods: int) -> Float[Array, ""]:
    """How far the window is from steady: the largest change of any blade's 1x amplitude between
    the window's two halves, relative to the largest 1x amplitude (dimensionless; 0 is steady).

    Needs an even number of periods (each half holds whole periods); returns NaN otherwise.
    """
    if window_periods % 2:
        return jnp.asarray(jnp.nan)
    half = signal.shape[0] // 2
    first = harmonics(signal[:half], window_periods // 2, 1)[..., 0]
    second = harmonics(signal[half:], window_periods // 2, 1)[..., 0]
    return jnp.max(jnp.abs(second - first)) / jnp.max(harmonics(signal, window_periods, 1))


class Features(eqx.Module):
    """Features of one case (leading batch axes allowed): blades and tenons, MODEL.md §7.

    `amplitude`/`tenon_amplitude` (m), shape (N,); `harmonics`/`tenon_harmonics` (m), shape
    (N, 5) for 1x…5x; `spectrum` (m), shape (N, bins) single-sided up to 6x of the blades;
    `steadiness` (-: the solver's distance from the steady state, `_steady.Window`);
    `orbit_residual` (-) and `contraction` (-) the period map's residual and estimated
    contraction (`PeriodicIMEX`'s certificate; NaN for other solvers); `window_rtol` (-) the
    relative tolerance the window was integrated at (`PeriodicIMEX`'s after its noise guard;
    NaN for the harmonic balance); `status` (a `Status`
    code, 0 ok); `num_steps` accepted solver steps; `end_state` (5, N) the state on the
    window's orbit at a whole number of periods (rows x_t, x_b (m), v_t, v_b (m/s), w (m): a
    warm start's start; NaN for the harmonic balance).
    """

    amplitude: Float[Array, "... blades"]
    harmonics: Float[Array, "... blades harmonics"]
    tenon_amplitude: Float[Array, "... blades"]
    tenon_harmonics: Float[Array, "... blades harmonics"]
    spectrum: Float[Array, "... blades bins"]
    steadiness: Float[Array, "..."]
    orbit_residual: Float[Array, "..."]
    contraction: Float[Array, "..."]
    window_rtol: Float[Array, "..."]
    status: Int[Array, "..."]
    num_steps: Int[Array, "..."]
    end_state: Float[Array, "... 5 blades"]


#: Every field of `Features`: the results read them as attributes (`forwarded`).
FEATURE_NAMES = frozenset(Features.__dataclass_fields__)


def forwarded(result, name: str, holder: str, names: frozenset):
    """`result.<holder>.<name>` for a name in `names`, else Python's own AttributeError: the
    one rule by which a result reads the fields it holds as its attributes (its
    `__getattr__`, which runs only when normal lookup failed, so fields and methods come
    first)."""
    if name in names:
        return getattr(object.__getattribute__(result, holder), name)
    raise AttributeError(f"{type(result).__name__!r} object has no attribute {name!r}")


#: The Features' fields that describe the solve, not the signals (a sensor reads the others).
SOLVE_FIELDS = ("steadiness", "orbit_residual", "contraction", "window_rtol", "status",
                "num_steps", "end_state")


def solve_report(window) -> dict:
    """The Features' solve fields of a `_steady.Window` (a dict of arrays)."""
    return {k: getattr(window, k) for k in SOLVE_FIELDS}


def window_features(blade: Float[Array, "time blades"], tenon: Float[Array, "time blades"],
                    window_periods: int, report: dict) -> Features:
    """Reduce a steady window of trunk and tenon displacements (m) to its Features; `report`
    the solve fields (`solve_report`)."""
    return Features(
        amplitude=amplitude(blade),
        harmonics=harmonics(blade, window_periods),
        tenon_amplitude=amplitude(tenon),
        tenon_harmonics=harmonics(tenon, window_periods),
        spectrum=jnp.moveaxis(spectrum(blade, window_periods), 0, -1),
        **report,
    )


def claimed_only(features: Features, claimed: int, window_periods: int) -> Features:
    """The features with the harmonics a solver does not claim (k > `claimed`, of trunk and
    tenon) NaN, and the spectrum's bins from (claimed + ½)·window_periods up: what a harmonic
    balance result reports (`HarmonicBalance.claimed`). The features unchanged for 5."""
    if claimed >= N_HARMONICS:
        return features
    nan = jnp.asarray(jnp.nan, features.harmonics.dtype)
    first_bin = int((claimed + 0.5) * window_periods)
    return eqx.tree_at(
        lambda f: (f.harmonics, f.tenon_harmonics, f.spectrum), features,
        (features.harmonics.at[..., claimed:].set(nan),
         features.tenon_harmonics.at[..., claimed:].set(nan),
         features.spectrum.at[..., first_bin:].set(nan)))


def detection_indicator(harmonics: Float[Array, "... blades harmonics"]) -> Float[Array, "..."]:
    """The 2x indicator of a disk: the largest 2x/1x ratio over its blades (dimensionless).

    A crack is flagged when this rises above the uncracked disk's own value (MODEL.md §7): the
    healthy disk has a small 2x of its own, so never compare with zero.
    """
    return jnp.max(harmonics[..., 1] / harmonics[..., 0], axis=-1)
