"""Shared helpers of the physics tests: a plain diffrax integration of the right-hand side and
FFT harmonics over a steady window (MODEL.md §7).

These helpers use only `bladejax.equations_of_motion` and diffrax, so the tests do not depend on the
library's own solve / feature code.
"""

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

import bladejax

_SOLVERS = {"tsit5": diffrax.Tsit5, "dopri8": diffrax.Dopri8, "dopri5": diffrax.Dopri5}


def zero_state(system):
    """The disk at rest, shape (5, N)."""
    return jnp.zeros((5, system.n_blades), dtype=system.blade_stiffness.dtype)


def solve(rhs, system, y0, t0, t1, save_ts, rtol=1e-8, atol=1e-12, solver="tsit5",
          max_steps=20_000_000, dt0=1e-6):
    """Pure (jittable, vmappable) diffrax solve of `rhs(t, y, system)`; returns
    (states at `save_ts`, number of accepted steps, diffrax result code)."""
    term = diffrax.ODETerm(lambda t, y, args: rhs(t, y, args))
    sol = diffrax.diffeqsolve(
        term,
        _SOLVERS[solver](),
        t0=t0,
        t1=t1,
        dt0=dt0,
        y0=y0,
        args=system,
        saveat=diffrax.SaveAt(ts=save_ts),
        stepsize_controller=diffrax.PIDController(rtol=rtol, atol=atol),
        max_steps=max_steps,
    )
    return sol.ys, sol.stats["num_steps"], sol.result


_solve_jit = eqx.filter_jit(solve)


def integrate(system, t_end, save_ts, y0=None, *, t0=0.0, rtol=1e-8, atol=1e-12, solver="tsit5",
              max_steps=20_000_000, rhs=None, dt0=1e-6, return_steps=False):
    """Integrate `rhs` (default `bladejax.equations_of_motion`) from `t0` to `t_end`.

    **Arguments:**

    - `system`: a `BladedDiskSystem` (passed as `args`).
    - `t_end`: final time (s).
    - `save_ts`: times (s) at which the state is returned, shape (M,).
    - `y0`: initial state (default: at rest), any pytree the `rhs` accepts.
    - `rtol`, `atol`: PID controller tolerances; `solver`: "tsit5", "dopri5" or "dopri8".
    - `rhs`: right-hand side `rhs(t, y, system)`; default the library's equations of motion.

    **Returns:** the states at `save_ts` (leading axis M); with `return_steps` also the number of
    accepted steps. Raises RuntimeError if the solve did not succeed.
    """
    if rhs is None:
        rhs = bladejax.equations_of_motion
    if y0 is None:
        y0 = zero_state(system)
    dtype = system.blade_stiffness.dtype
    ys, steps, result = _solve_jit(
        rhs, system, y0, jnp.asarray(t0, dtype), jnp.asarray(t_end, dtype),
        jnp.asarray(save_ts, dtype), rtol, atol, solver, max_steps, dt0,
    )
    if result != diffrax.RESULTS.successful:
        raise RuntimeError(f"integration failed: {result}")
    return (ys, int(steps)) if return_steps else ys


def window_times(period, n_transient, n_window, samples_per_period):
    """Uniform sample times of a steady window: `n_window` whole periods starting at the end of
    `n_transient` periods, `samples_per_period` samples each, right end excluded (FFT-ready).

    The window starts at a whole number of periods, so phases of harmonics are those of the
    absolute time (e^{ikωt0} = 1)."""
    m = n_window * samples_per_period
    return n_transient * period + period * np.arange(m) / samples_per_period


def harmonics(signal, n_periods, k):
    """Complex single-sided amplitude of the k-th harmonic of `signal` (last axis: uniform samples
    over exactly `n_periods` excitation periods, right end excluded), via numpy's FFT.

    With x(t) = Σ_k Re(X_k e^{ikω(t − t_start)}), returns X_k (X_0 is the mean). `k` may be an
    int or a sequence (then the harmonics are stacked on a new last axis)."""
    x = np.asarray(signal)
    m = x.shape[-1]
    spectrum = np.fft.rfft(x, axis=-1) / m
    ks = np.atleast_1d(np.asarray(k, dtype=int))
    out = spectrum[..., ks * n_periods]
    out = np.where(ks == 0, out, 2.0 * out)
    return out[..., 0] if np.ndim(k) == 0 else out


def amplitude(signal):
    """Vibration amplitude (max − min)/2 along the last axis (MODEL.md §7)."""
    x = np.asarray(signal)
    return 0.5 * (x.max(axis=-1) - x.min(axis=-1))
