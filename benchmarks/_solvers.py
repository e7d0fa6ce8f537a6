"""The bladejax solves that the benchmarks time (one case each; batched with `batched`).

Each takes one assembled system and the save times and returns x_b at the save times, the number
of steps and a status code: `diffrax_solve` (plain diffrax Tsit5, the alternative), `imex_solve`
(the library's IMEX steady-window solve: one adaptive loop whose tolerance switches at
the window's start, x_b only) and `library_solve` (`solve_window` as `sweep`
calls it, with the shipped defaults).
"""

import dataclasses

import diffrax
import jax
import jax.numpy as jnp
import numpy as np

import bladejax

from _numpy_model import HARMONICS, N_WINDOW

# Tolerances (rtol; atol = 1e-3·rtol, i.e. rtol relative to a 1 mm displacement) found by
# scan_tolerances.py to be the loosest meeting the accuracy check of issue 5 (RESULTS.md).
TSIT5_RTOL = 1e-4
IMEX_TRANSIENT_RTOL = 1e-2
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
    newton_iterations: int = 3
    implicit_slider: bool = False


def imex_solve(system, ts, options=ImexOptions()):
    """One case from rest with the library's IMEX steady-state solve (`bladejax.IMEX.steady_window`,
    KenCarp4), saving x_b only: (x_b (M, N), attempted steps, status)."""
    y0 = jnp.zeros((5, system.n_blades), system.blade_stiffness.dtype)
    imex = bladejax.IMEX(transient_rtol=options.transient_rtol,
                         newton_iterations=options.newton_iterations,
                         implicit_slider=options.implicit_slider)
    out = imex.steady_window(system, y0, ts, rtol=options.window_rtol,
                             atol=options.window_rtol * ATOL_PER_RTOL,
                             max_steps=options.max_steps, save_rows=(1,))
    return out.ys[:, 0], out.num_steps, out.status


@dataclasses.dataclass(frozen=True)
class LibraryOptions:
    solver: object = None  # bladejax.SolveOptions defaults: IMEX, rtol 1e-3, atol 1e-6
    rtol: float | None = None
    atol: float | None = None


def solve_options(ts, options=LibraryOptions()):
    """The bladejax.SolveOptions of the standard case's save times `ts` (concrete)."""
    from bladejax import SolveOptions

    period = bladejax.Disk().period
    ts = np.asarray(jax.device_get(ts))
    spp = int(round(period / (ts[1] - ts[0])))
    return SolveOptions(transient_periods=int(round(ts[0] / period)),
                        window_periods=int(round(len(ts) / spp)), samples_per_period=spp,
                        solver=options.solver, rtol=options.rtol, atol=options.atol)


def library_solve(system, ts, options=LibraryOptions()):
    """One case with the library's own solve as shipped (`bladejax._solve.solve_window`, which
    keeps x_t and x_b): (x_b (M, N), accepted steps, status)."""
    from bladejax._solve import solve_window

    if isinstance(ts, jax.core.Tracer):
        raise ValueError("library_solve needs concrete save times (closed over, not traced)")
    y0 = jnp.zeros((5, system.n_blades), system.blade_stiffness.dtype)
    ys, status, steps = solve_window(system, y0, bladejax.Disk().period, solve_options(ts, options))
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
