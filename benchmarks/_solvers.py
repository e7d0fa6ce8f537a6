"""What the benchmarks time on the jax side: the library through its public API, and plain diffrax.

- `run_library`: `bladejax.run_cases` (the engine of `bladejax.sweep`) on the standard crack for
  a list of mistuning seeds, with a `bladejax.SolveOptions` (`standard_options`: the standard
  case's sizes, the library's default solver `bladejax.IMEX()` unless told otherwise) and the
  library's own choice of devices (every core, `LocalDevices()`) or `LocalDevices(n)`.
- `diffrax_solve`/`batched`: a baseline outside the library — plain diffrax Tsit5 with PI step
  control on the public `bladejax.equations_of_motion`, jit(vmap) over cases on one device.

Features of anything that is not a `run_cases` result are `bladejax.harmonics` of x_b.
"""

import dataclasses

import diffrax
import jax
import jax.numpy as jnp
import numpy as np

import bladejax as bj

from _numpy_model import N_TRANSIENT, N_WINDOW, SAMPLES_PER_PERIOD

# Tolerances (rtol; atol = 1e-3·rtol, i.e. rtol relative to a 1 mm displacement) found by
# archive/scan_tolerances.py to be the loosest meeting the accuracy check of issue 5 (LOG.md).
TSIT5_RTOL = 1e-4
ATOL_PER_RTOL = 1e-3
STANDARD_CRACK = dict(depth=1.3e-3, location=0.065, blade=0)


def standard_options(transient_periods=N_TRANSIENT, window_periods=N_WINDOW,
                     samples_per_period=SAMPLES_PER_PERIOD, **kw):
    """`bladejax.SolveOptions` of the standard case (kw: solver, rtol, atol, max_steps)."""
    return bj.SolveOptions(transient_periods, window_periods, samples_per_period, **kw)


def run_library(disk, seeds, options, *, chunk_size=None, devices=None):
    """`bladejax.run_cases` on the standard crack for each seed: a `bladejax.Features` (numpy)
    with a leading case axis. One chunk of all the cases unless `chunk_size` is given."""
    seeds = np.asarray(seeds)
    b = seeds.size
    return bj.run_cases(disk, depths=np.full(b, STANDARD_CRACK["depth"]),
                        locations=np.full(b, STANDARD_CRACK["location"]), seeds=seeds,
                        blades=np.full(b, STANDARD_CRACK["blade"]), options=options,
                        run=bj.Run(chunk_size=b if chunk_size is None else chunk_size,
                                   progress=False, executor=bj.LocalDevices(devices)))


@dataclasses.dataclass(frozen=True)
class Tsit5Options:
    rtol: float = TSIT5_RTOL
    atol: float | None = None
    pcoeff: float = 0.4  # PI control; the I-controller (0, 1) stalls at loose rtol
    icoeff: float = 0.3
    max_steps: int = 1_000_000


def diffrax_solve(system, ts, options=Tsit5Options()):
    """One case from rest with diffrax Tsit5 + PIDController: (x_b (M, N), steps, status)."""
    atol = options.rtol * ATOL_PER_RTOL if options.atol is None else options.atol
    term = diffrax.ODETerm(lambda t, y, args: bj.equations_of_motion(t, y, args))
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


def batched(solve, ts, options, n_window=N_WINDOW):
    """jit(vmap(solve)) over a batched system: (features (B,N,5), steps (B,), status (B,))."""
    def one(system):
        xb, steps, status = solve(system, ts, options)
        return bj.harmonics(xb, n_window), steps, status

    return jax.jit(jax.vmap(one))
