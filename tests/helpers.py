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


def linear_steady_state(disk, seed):
    """Exact steady response of the linear-limit disk (no tenon friction, open gaps, no shroud,
    no crack): per blade, the complex 1x amplitudes (tenon, trunk) of (−ω²M + iωC + K)X = F,
    shape (N, 2), m. Built from the closed-form blade mass and damping (MODEL.md §1–2), not
    from the library's assembly; only the mistuned trunk stiffnesses are taken from it."""
    import math

    system = bladejax.assemble(disk, None, seed=seed)
    omega = 2 * math.pi * disk.engine_order * disk.rpm / 60
    m_t, c_t, k_t = disk.tenon_mass, disk.tenon_damping, disk.tenon_stiffness
    m_b = 33 / 140 * disk.density * disk.width * disk.thickness * disk.length
    c_b = 2 * disk.damping_ratio * math.sqrt(float(bladejax.rotating_stiffness(disk)) * m_b)
    mass = np.diag([m_t, m_b])
    damping = np.array([[c_t + c_b, -c_b], [-c_b, c_b]])
    out = []
    for i in range(disk.n_blades):
        k = float(system.blade_stiffness[i])
        stiffness = np.array([[k_t + k, -k], [-k, k]])
        force = np.array([0.0, disk.force_amplitude
                          * np.exp(2j * np.pi * disk.engine_order * i / disk.n_blades)])
        out.append(np.linalg.solve(-omega**2 * mass + 1j * omega * damping + stiffness, force))
    return np.array(out)


LINEAR = dict(tenon_friction=0.0, gap_left=1.0, gap_right=1.0, shroud_stiffness=0.0)
