"""Sensor models applied to displacement signals before features are taken (MODEL.md §7).

- `add_white_noise`: Gaussian measurement noise on every sample.
- Blade tip timing (BTT): a probe fixed in the casing sees each blade once per revolution.
  `tip_timing_samples` gives the passage times and the displacements a set of probes would read
  from a steady window; `tip_timing_harmonics` recovers the amplitudes of the engine-order
  harmonics 1x … Hx from those sparse samples by least squares; `tip_timing_observable` and
  `check_probe_layout` say which harmonics a probe layout can see.

Conventions (as `_features.py`): a window is an array of shape (time, blades) holding an integer
number of excitation periods T = 2π/(E0·Ω) sampled uniformly; the disk turns at Ω (rad/s), blade i
sits at angle 2πi/N + Ω·t (rad) in the casing frame, so one revolution lasts E0 excitation periods.
Displacements in m, times in s, angles in rad.

**Sampling and observability.** Blade i passes a probe at angle θ_p at
t = (θ_p − 2πi/N)/Ω + k·2π/Ω, i.e. at the excitation phase ψ = ω·t = E0·(θ_p − 2πi/N) mod 2π —
the same phase on every revolution k. A steady (T-periodic) response is therefore seen at no more
distinct phases per period than there are probes, whatever the number of revolutions (those only
repeat the samples, which averages noise). Fitting the mean and H harmonics needs 2H+1 unknowns;
with at least 2H+1 distinct phases the fit is always well posed (a non-zero trigonometric
polynomial of degree H has at most 2H zeros per period), so H = 5 needs 11 distinct phases. With
fewer, some harmonics alias onto others and are unobservable: `tip_timing_harmonics` returns NaN
for exactly those (e.g. 10 equally spaced phases lose 5x only; 6 lose 1x … 5x, which alias in
pairs). Note that with E0 > 1, probes spaced by 2π/E0 give the same phase: E0 = 2 and 12 equally
spaced probes give only 6 distinct phases.
"""

import functools
import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Bool, Float, PRNGKeyArray

from .._solvers._features import N_HARMONICS
from .._validate import integer


def add_white_noise(signal: Float[Array, "..."], std: ArrayLike, key: PRNGKeyArray) -> Float[Array, "..."]:
    """Add independent Gaussian noise of standard deviation `std` to every sample.

    **Arguments**
    - `signal`: displacements (m), any shape, floating dtype.
    - `std`: noise standard deviation (m), ≥ 0, a scalar or broadcastable to `signal`
      (e.g. shape (blades,) for a (time, blades) window, one sensor per blade).
    - `key`: a `jax.random` key; the same key gives the same noise.

    **Returns** `signal + std·ε`, ε ~ Normal(0, 1) i.i.d., same shape and dtype as `signal`.
    Jittable; a negative `std` is an error (`eqx.error_if`, also under `jit`).
    """
    signal = jnp.asarray(signal)
    if not jnp.issubdtype(signal.dtype, jnp.floating):
        signal = signal.astype(jnp.result_type(float))
    std = jnp.asarray(std, dtype=signal.dtype)
    std = eqx.error_if(std, jnp.any(std < 0), "add_white_noise: std must be >= 0 (m).")
    noise = jax.random.normal(key, signal.shape, dtype=signal.dtype)
    return signal + std * noise


def tip_timing_samples(
    signal: Float[Array, "time blades"],
    *,
    period: float,
    window_periods: int,
    probe_angles: Float[ArrayLike, " probes"],
    engine_order: int = 1,
    t_start: float = 0.0,
) -> tuple[Float[Array, "blades probes revolutions"], Float[Array, "blades probes revolutions"]]:
    """What tip-timing probes read from a steady window: passage times and displacements.

    The window is reduced to its T-periodic part (averaged over its periods, i.e. the spectrum at
    the harmonics k·ω, k < samples_per_period/2), which is evaluated exactly at each passage time
    by trigonometric interpolation: exact for a steady response resolved by the sampling. To model
    sensor noise, apply `add_white_noise` to the returned displacements (one draw per passage).

    **Arguments**
    - `signal`: window of displacements (m), shape (time, blades), `window_periods` whole
      excitation periods sampled uniformly (samples_per_period = time/window_periods ≥ 2).
    - `period`: excitation period T = 2π/(E0·Ω) (s).
    - `window_periods`: number of excitation periods in the window (static int).
    - `probe_angles`: casing angles θ_p of the probes (rad), shape (probes,); P equally spaced
      probes are `2π·arange(P)/P`.
    - `engine_order`: E0 (static int ≥ 1); one revolution lasts E0·T.
    - `t_start`: absolute time of the window's first sample (s), with blade 0 at angle 0 at t = 0;
      for `simulate`'s window it is `transient_periods·T`.

    **Returns** `(times, displacements)`, each of shape (blades, probes, revolutions) with
    revolutions = window_periods // E0: the passages of blade i at probe p inside the window,
    t = (θ_p − 2πi/N)·E0·T/(2π) + k·E0·T (s), and the displacement there (m).
    """
    signal = jnp.asarray(signal)
    if not jnp.issubdtype(signal.dtype, jnp.floating):
        signal = signal.astype(jnp.result_type(float))
    if signal.ndim != 2:
        raise ValueError(f"signal has shape {signal.shape}; allowed (time, blades).")
    window_periods = int(integer("window_periods", window_periods, low=1))
    engine_order = int(integer("engine_order", engine_order, low=1))
    n_time, n_blades = signal.shape
    spp, rem = divmod(n_time, window_periods)
    if rem or spp < 2:
        raise ValueError(
            f"signal has {n_time} samples, not a multiple >= 2 of window_periods = {window_periods}."
        )
    n_rev = window_periods // engine_order
    if n_rev < 1:
        raise ValueError(
            f"window_periods = {window_periods} < engine_order = {engine_order}: the window holds "
            "less than one revolution, so no probe sees every blade."
        )
    probe_angles = jnp.atleast_1d(jnp.asarray(probe_angles, dtype=signal.dtype))
    if probe_angles.ndim != 1:
        raise ValueError(f"probe_angles has shape {probe_angles.shape}; allowed (probes,).")
    return _samples(signal, probe_angles, period, t_start, window_periods, engine_order)


@functools.partial(jax.jit, static_argnums=(4, 5))
def _samples(signal, probe_angles, period, t_start, window_periods, engine_order):
    n_time, n_blades = signal.shape
    spp = n_time // window_periods
    n_rev = window_periods // engine_order
    # Passage times: first passage at or after t_start, then once per revolution.
    t_rev = engine_order * period
    blade_angles = 2.0 * jnp.pi * jnp.arange(n_blades, dtype=signal.dtype) / n_blades
    t0 = (probe_angles[None, :] - blade_angles[:, None]) * t_rev / (2.0 * jnp.pi)
    k0 = jnp.ceil((t_start - t0) / t_rev)
    times = t0[..., None] + (k0[..., None] + jnp.arange(n_rev, dtype=signal.dtype)) * t_rev

    # T-periodic part of the window and its trigonometric interpolation at phase ψ = 2π·t/T.
    folded = jnp.mean(signal.reshape(window_periods, spp, n_blades), axis=0)  # (spp, blades)
    coeffs = jnp.fft.rfft(folded, axis=0) / spp  # (K, blades)
    orders = jnp.arange(coeffs.shape[0])
    weights = jnp.where((orders == 0) | (2 * orders == spp), 1.0, 2.0)
    # ψ is measured from the window's first sample; equal on every revolution (t_rev = E0·T).
    psi = 2.0 * jnp.pi * ((t0 + k0 * t_rev - t_start) / period)  # (blades, probes)
    basis = jnp.exp(1j * orders * psi[..., None])  # (blades, probes, K)
    values = jnp.real(jnp.einsum("bpk,kb->bp", basis, weights[:, None] * coeffs))
    displacements = jnp.broadcast_to(values[..., None], times.shape)
    return times, displacements


def _design(times, period, n_harmonics):
    """Columns [1, cos ψ, sin ψ, …, cos Hψ, sin Hψ] at ψ = 2π·t/T (times flattened)."""
    psi = 2.0 * jnp.pi * (jnp.ravel(times) / period)
    h = jnp.arange(1, n_harmonics + 1, dtype=psi.dtype)
    arg = psi[:, None] * h
    trig = jnp.stack([jnp.cos(arg), jnp.sin(arg)], axis=-1).reshape(psi.shape[0], 2 * n_harmonics)
    return jnp.concatenate([jnp.ones_like(psi)[:, None], trig], axis=1)


def _fit_one(times, values, period, n_harmonics, rcond, tol):
    x = _design(times, period, n_harmonics)
    u, s, vt = jnp.linalg.svd(x, full_matrices=False)
    keep = s > rcond * s[0]
    s_inv = jnp.where(keep, 1.0 / jnp.where(keep, s, 1.0), 0.0)
    coeffs = vt.T @ (s_inv * (u.T @ jnp.ravel(values)))
    # Parameter j is determined by the data iff e_j lies in the row space of x, i.e. the
    # projector onto that space has P_jj = 1; a harmonic needs both its cosine and sine.
    p_diag = jnp.sum(jnp.where(keep[:, None], vt, 0.0) ** 2, axis=0)
    observable = jnp.all(p_diag[1:].reshape(n_harmonics, 2) > 1.0 - tol, axis=-1)
    ab = coeffs[1:].reshape(n_harmonics, 2)
    amplitudes = jnp.sqrt(jnp.sum(ab**2, axis=-1))
    return jnp.where(observable, amplitudes, jnp.nan), observable


def tip_timing_harmonics(
    times: Float[Array, "... probes revolutions"],
    displacements: Float[Array, "... probes revolutions"],
    *,
    period: float,
    n_harmonics: int = N_HARMONICS,
    rcond: float = 1e-8,
) -> Float[Array, "... harmonics"]:
    """Amplitudes of the harmonics 1x … Hx from tip-timing samples, by least squares.

    Fits d(t) = c0 + Σ_h [a_h·cos(hωt) + b_h·sin(hωt)], ω = 2π/T, to each blade's samples and
    returns A_h = √(a_h² + b_h²), the single-sided amplitude (as `_features.harmonics`). Harmonics
    the samples cannot determine (fewer than 2H+1 distinct phases; see the module docstring) are
    NaN; the others are exact for a signal holding only harmonics 0 … H. Jittable.

    **Arguments**
    - `times`: passage times (s), shape (..., probes, revolutions), as from `tip_timing_samples`.
    - `displacements`: the displacements there (m), same shape.
    - `period`: excitation period T (s).
    - `n_harmonics`: H (static int ≥ 1).
    - `rcond`: singular values below `rcond` × the largest count as zero (-).

    **Returns** amplitudes (m), shape (..., H), NaN where unobservable.
    """
    return _fit(times, displacements, period, n_harmonics, rcond)[0]


def tip_timing_observable(
    times: Float[Array, "... probes revolutions"],
    *,
    period: float,
    n_harmonics: int = N_HARMONICS,
    rcond: float = 1e-8,
) -> Bool[Array, "... harmonics"]:
    """Which harmonics 1x … Hx the sample times determine (see `tip_timing_harmonics`). Jittable.

    **Returns** bool, shape (..., H): True where the harmonic is observable.
    """
    return _fit(times, jnp.zeros_like(jnp.asarray(times)), period, n_harmonics, rcond)[1]


def _fit(times, displacements, period, n_harmonics, rcond):
    n_harmonics = int(integer("n_harmonics", n_harmonics, low=1))
    times = jnp.asarray(times)
    displacements = jnp.asarray(displacements)
    if times.shape != displacements.shape or times.ndim < 2:
        raise ValueError(
            f"times {times.shape} and displacements {displacements.shape} must have one shape "
            "(..., probes, revolutions)."
        )
    return _fit_batch(times, displacements, period, n_harmonics, rcond)


@functools.partial(jax.jit, static_argnums=(3,))
def _fit_batch(times, displacements, period, n_harmonics, rcond):
    batch = times.shape[:-2]
    flat_t = times.reshape((-1,) + times.shape[-2:])
    flat_d = displacements.reshape((-1,) + times.shape[-2:])
    fit = jax.vmap(lambda t, d: _fit_one(t, d, period, n_harmonics, rcond, 1e-6))
    amplitudes, observable = fit(flat_t, flat_d)
    return amplitudes.reshape(batch + (n_harmonics,)), observable.reshape(batch + (n_harmonics,))


def check_probe_layout(
    probe_angles: Float[ArrayLike, " probes"],
    *,
    engine_order: int = 1,
    n_harmonics: int = N_HARMONICS,
) -> None:
    """Raise `ValueError` unless tip-timing probes at `probe_angles` (rad) observe 1x … Hx.

    Host-side check of a probe layout before a study. The sample phases of blade i are
    E0·(θ_p − 2πi/N) mod 2π, a shift of blade 0's, so the verdict holds for every blade. The
    message names the unobservable harmonics and the number of distinct phases (2H+1 needed at
    least).
    """
    engine_order = int(integer("engine_order", engine_order, low=1))
    n_harmonics = int(integer("n_harmonics", n_harmonics, low=1))
    angles = np.atleast_1d(np.asarray(probe_angles, dtype=float))
    if angles.ndim != 1 or not np.all(np.isfinite(angles)):
        raise ValueError(f"probe_angles = {probe_angles!r} must be a 1-D array of finite angles (rad).")
    phases = np.sort(np.mod(engine_order * angles, 2.0 * math.pi))
    gaps = np.diff(np.concatenate([phases, phases[:1] + 2.0 * math.pi]))
    n_distinct = max(int(np.sum(gaps > 1e-9)), 1)
    times = jnp.asarray(phases / (2.0 * math.pi))[:, None]  # period 1: times are phases/2π
    observable = np.asarray(tip_timing_observable(times, period=1.0, n_harmonics=n_harmonics))
    if not observable.all():
        lost = ", ".join(f"{h}x" for h in np.flatnonzero(~observable) + 1)
        raise ValueError(
            f"tip timing with {angles.size} probes at engine order {engine_order} samples "
            f"{n_distinct} distinct phases per excitation period: harmonics {lost} are "
            f"unobservable (fitting 1x … {n_harmonics}x needs at least {2 * n_harmonics + 1} "
            "distinct phases; more revolutions do not add phases)."
        )
