"""The bladejax solves that the benchmarks time (one case each; batched with `batched`).

`diffrax_solve` is the single place to swap for `bladejax.sweep` once it exists: it takes one
assembled system and the save times and returns x_b at the save times, the number of steps and a
status code. `imex_solve` does the same with `bladejax._integrators.integrate` (the IMEX lever).
"""

import dataclasses

import diffrax
import jax
import jax.numpy as jnp
import numpy as np

import bladejax
from bladejax import _integrators

from _numpy_model import HARMONICS, N_WINDOW

# Tolerances (rtol; atol = 1e-3·rtol, i.e. rtol relative to a 1 mm displacement) found by
# scan_tolerances.py to be the loosest meeting the accuracy check of issue 5 (RESULTS.md).
TSIT5_RTOL = 1e-4
IMEX_TRANSIENT_RTOL = 3e-2
IMEX_WINDOW_RTOL = 1e-3
ATOL_PER_RTOL = 1e-3


@dataclasses.dataclass(frozen=True)
class Tsit5Options:
    rtol: float = TSIT5_RTOL
    atol: float | None = None
    pcoeff: float = 0.4  # PI control; the default I-controller (0, 1) stalls at loose rtol
    icoeff: float = 0.3
    max_steps: int = 1_000_000


def diffrax_solve(system, ts, options=Tsit5Options()):
    """One case from rest with diffrax Tsit5 + PIDController: (x_b (M, N), steps, status)."""
    atol = options.rtol * ATOL_PER_RTOL if options.atol is None else options.atol
    term = diffrax.ODETerm(lambda t, y, args: bladejax.equations_of_motion(t, y, args))
    y0 = jnp.zeros((5, system.n_blades), system.blade_stiffness.dtype)
    sol = diffrax.diffeqsolve(
        term, diffrax.Tsit5(), 0.0, ts[-1], 1e-6, y0, args=system,
        saveat=diffrax.SaveAt(ts=ts, fn=lambda t, y, args: y[1]),
        stepsize_controller=diffrax.PIDController(rtol=options.rtol, atol=atol,
                                                  pcoeff=options.pcoeff,
                                                  icoeff=options.icoeff),
        max_steps=options.max_steps, throw=False)
    status = jnp.where(sol.result == diffrax.RESULTS.successful, 0, 1)
    return sol.ys, sol.stats["num_steps"], status


@dataclasses.dataclass(frozen=True)
class ImexOptions:
    transient_rtol: float = IMEX_TRANSIENT_RTOL  # up to the first save point
    window_rtol: float = IMEX_WINDOW_RTOL  # over the window of save points
    max_steps: int = 500_000
    transient_newton_iterations: int = 4
    window_newton_iterations: int = 3  # as accurate as 4 in the window, with the same steps
    # The Jenkins slider is stiff (≈ 4e4 1/s while slipping): implicit in the transient, where
    # the loose tolerance gives long steps; explicit in the window, whose steps are short enough.
    transient_implicit_slider: bool = True
    window_implicit_slider: bool = False


def imex_solve(system, ts, options=ImexOptions()):
    """One case from rest with `_integrators.integrate` (KenCarp4 IMEX), in two legs: the
    transient to ts[0] at a loose tolerance (its errors decay; only the steady state is
    measured), then the window at the tolerance the features need. (x_b (M, N), steps, status)."""
    y0 = jnp.zeros((5, system.n_blades), system.blade_stiffness.dtype)
    kw = dict(max_steps=options.max_steps, save_rows=(1,))
    r1, r2 = options.transient_rtol, options.window_rtol
    _, y1, n1, s1 = _integrators.integrate(
        system, y0, 0.0, ts[0], ts[:1], rtol=r1, atol=r1 * ATOL_PER_RTOL,
        implicit_slider=options.transient_implicit_slider,
        newton_iterations=options.transient_newton_iterations, **kw)
    ys, _, n2, s2 = _integrators.integrate(
        system, y1, ts[0], ts[-1], ts, rtol=r2, atol=r2 * ATOL_PER_RTOL,
        implicit_slider=options.window_implicit_slider,
        newton_iterations=options.window_newton_iterations, **kw)
    return ys[:, 0], n1 + n2, jnp.maximum(s1, s2)


@dataclasses.dataclass(frozen=True)
class LibraryOptions:
    rtol: float = 1e-6  # bladejax.SolveOptions defaults
    atol: float = 1e-9


def library_solve(system, ts, options=LibraryOptions()):
    """One case with the library's own solve (`bladejax._solve.solve_window`, diffrax Tsit5 with
    the shipped defaults), for comparison: (x_b (M, N), accepted steps, status)."""
    from bladejax._solve import SolveOptions, solve_window

    period = bladejax.Disk().period
    ts = np.asarray(jax.device_get(ts)) if not isinstance(ts, jax.core.Tracer) else None
    if ts is None:
        raise ValueError("library_solve needs concrete save times (closed over, not traced)")
    spp = int(round(period / (ts[1] - ts[0])))
    opts = SolveOptions(transient_periods=int(round(ts[0] / period)),
                        window_periods=int(round(len(ts) / spp)), samples_per_period=spp,
                        rtol=options.rtol, atol=options.atol)
    y0 = jnp.zeros((5, system.n_blades), system.blade_stiffness.dtype)
    ys, status, steps = solve_window(system, y0, period, opts)
    return ys[:, 1], steps, status


def features(xb, n_window=N_WINDOW):
    """Single-sided FFT amplitudes at 1x…5x of x_b (M, N) over an n_window-period window (N, 5)."""
    m = xb.shape[0]
    spec = jnp.abs(jnp.fft.rfft(xb, axis=0)) * (2.0 / m)
    return spec[np.array(HARMONICS) * n_window].T


def _one(solve, ts, options, n_window, keep_xb=False):
    def one(system):
        xb, steps, status = solve(system, ts, options)
        out = (features(xb, n_window), steps, status)
        return out + (xb,) if keep_xb else out

    return one


def batched(solve, ts, options, keep_xb=False, n_window=N_WINDOW):
    """jit(vmap(solve)) over a batched system: (features (B,N,5), steps (B,), status (B,)
    [, x_b])."""
    return jax.jit(jax.vmap(_one(solve, ts, options, n_window, keep_xb)))


def sharded(solve, ts, options, devices, n_window=N_WINDOW):
    """Like `batched`, with the batch split over several (host) devices by shard_map: each device
    runs its own vmapped loop. The batch must divide by len(devices)."""
    from jax.sharding import Mesh, PartitionSpec as P

    mesh = Mesh(np.asarray(devices), ("cases",))
    inner = jax.vmap(_one(solve, ts, options, n_window))
    return jax.jit(jax.shard_map(inner, mesh=mesh, in_specs=P("cases"),
                                 out_specs=P("cases"), check_vma=False))
