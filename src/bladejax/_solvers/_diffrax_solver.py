"""Any diffrax solver as a steady-state solver: `DiffraxSolver`, PID step control over the
whole run (`_steady.py` is the interface; `IMEX` and `HarmonicBalance` implement it
themselves).

A diffrax solver is not ours to extend, so `SolveOptions(solver=diffrax.Dopri8())` carries it
in a `DiffraxSolver`, once, when the options are made.
"""

import diffrax as dfx
import equinox as eqx
import jax.numpy as jnp

from .._config import TYPE, register, register_family
from .._model._dynamics import equations_of_motion
from .._status import Status
from ._features import steadiness
from ._steady import AbstractTimeIntegrator, Window, stepper_bytes


def _pid(options, period):
    # dtmin ends a case whose error estimate is NaN (it would shrink the step for ever).
    return dfx.PIDController(rtol=options.rtol, atol=options.atol, dtmin=1e-9 * period,
                             force_dtmin=False)


# Written, and read back, by the diffrax class's name alone ("Tsit5"): its settings are
# diffrax's defaults (what SolveOptions(solver=diffrax.Tsit5()) holds).
@register(encode=lambda s: {TYPE: type(s.solver).__name__})
class DiffraxSolver(AbstractTimeIntegrator):
    """A diffrax solver (`solver`, e.g. `diffrax.Dopri8()`) on the whole equations of motion,
    with PID step control over transient and window alike."""

    solver: dfx.AbstractSolver = eqx.field(static=True)

    def default_tolerances(self):
        return 1e-6, 1e-9  # its step is limited by stability, not by the tolerance

    def working_bytes(self, n_blades, options):
        return stepper_bytes(n_blades)

    def window(self, system, y0, ts, period, options):
        sol = dfx.diffeqsolve(
            dfx.ODETerm(equations_of_motion), self.solver,
            t0=0.0, t1=ts[-1], dt0=period / options.samples_per_period, y0=y0, args=system,
            # Only the displacements are kept: the features need nothing else.
            saveat=dfx.SaveAt(subs=[dfx.SubSaveAt(ts=ts, fn=lambda t, y, args: y[:2]),
                                    dfx.SubSaveAt(t1=True)]),
            stepsize_controller=_pid(options, period), max_steps=options.max_steps,
            throw=False,
        )
        ys, end = sol.ys[0], sol.ys[1][-1]
        finite = jnp.all(jnp.isfinite(ys))
        status = jnp.where(
            sol.result == dfx.RESULTS.successful,
            jnp.where(finite, Status.OK, Status.NON_FINITE),
            jnp.where(sol.result == dfx.RESULTS.max_steps_reached, Status.MAX_STEPS,
                      jnp.where(finite, Status.SOLVER_FAILED, Status.NON_FINITE)))
        nan = jnp.full((), jnp.nan, ys.dtype)
        return Window(ys, status, sol.stats["num_accepted_steps"], end,
                      steadiness(ys[:, 1], options.window_periods), nan, nan,
                      jnp.asarray(options.rtol, ys.dtype))


def _named(name: str):
    cls = getattr(dfx, name, None)
    if (isinstance(cls, type) and issubclass(cls, dfx.AbstractSolver)
            and not name.startswith("Abstract")):
        return lambda: DiffraxSolver(cls())
    return None


register_family(DiffraxSolver, _named, "a diffrax solver class name such as Tsit5 or Dopri8")
