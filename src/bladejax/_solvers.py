"""How each kind of solver runs one case: `IMEX`, `HarmonicBalance`, or any diffrax solver.

`SolveOptions.solver` is one of those three kinds; `method_of(solver)` wraps it once in the
final subclass of `AbstractMethod` for its kind, and everything that depends on the kind
(default tolerances, checks, the settings a results file records, the window solve, the end
state of a warm start) is an abstract method of that one object, not an `isinstance` branch
at each use.
"""

import abc
import dataclasses

import diffrax as dfx
import equinox as eqx
import jax.numpy as jnp
import numpy as np

from ._dynamics import equations_of_motion
from ._harmonic import HarmonicBalance, periodic_window, solve_periodic
from ._integrators import IMEX
from ._status import Status
from ._validate import boolean


class AbstractMethod(eqx.Module):
    """A solver of one kind, with what the solve needs to know about that kind."""

    solver: eqx.Module = eqx.field(static=True)

    @abc.abstractmethod
    def default_tolerances(self) -> tuple[float, float]:
        """(rtol, atol) when the options give None."""

    @abc.abstractmethod
    def check(self) -> None:
        """Host-side checks of the solver's settings not made by the solver itself."""

    @abc.abstractmethod
    def settings(self) -> dict:
        """The solver's own fields as flat `solver.<name>` attributes for a results file."""

    @abc.abstractmethod
    def window(self, system, y0, ts, period: float, options):
        """(window of [x_t, x_b] (m) at the times `ts`, status, steps) of one case."""

    @abc.abstractmethod
    def end_state(self, system, y0, period: float, options):
        """(state at the end of the window, status) of one case (warm starts)."""


def _flat_fields(solver) -> dict:
    # netCDF has no boolean attributes: flags are written as 0/1; tuples (the harmonic
    # balance's continuation factors) as comma-separated text, "" when empty.
    return {f"solver.{f.name}": (int(v) if isinstance(v, bool) else
                                 ",".join(map(repr, v)) if isinstance(v, tuple) else v)
            for f in dataclasses.fields(solver) for v in [getattr(solver, f.name)]}


def _pid(options, period):
    # dtmin ends a case whose error estimate is NaN (it would shrink the step for ever).
    return dfx.PIDController(rtol=options.rtol, atol=options.atol, dtmin=1e-9 * period,
                             force_dtmin=False)


class IMEXMethod(AbstractMethod):
    """`IMEX`: the stiff tenon friction implicit (`_integrators.py`)."""

    def default_tolerances(self):
        # Window tolerances of the default laws (slip velocity 2e-5 m/s): at 1e-3 the 1.3 mm
        # crack's small harmonics missed the accuracy criterion 3.6x; 3e-4 (with the transient
        # at 1e-3) meets it at 0.36 of the allowance (5e-4: 0.83; docs/regularisation.md).
        return 3e-4, 3e-7

    def check(self):
        # IMEX checks its numbers itself (_integrators.py); its flag is checked here, so that
        # IMEX(implicit_slider="no") cannot reach a solve as a truthy string.
        boolean("IMEX.implicit_slider", self.solver.implicit_slider)

    def settings(self):
        return _flat_fields(self.solver)

    def window(self, system, y0, ts, period, options):
        out = self.solver.steady_window(system, y0, ts, rtol=options.rtol, atol=options.atol,
                                        max_steps=options.max_steps)
        return out.ys, out.status, out.num_accepted

    def end_state(self, system, y0, period, options):
        t_window = options.transient_periods * period
        t_end = (options.transient_periods + options.window_periods) * period
        out = self.solver.steady_window(
            system, y0, jnp.asarray([t_window, t_end], y0.dtype), rtol=options.rtol,
            atol=options.atol, max_steps=options.max_steps, save_rows=(0, 1, 2, 3, 4))
        return out.ys[-1], out.status


class HarmonicMethod(AbstractMethod):
    """`HarmonicBalance`: the periodic steady state directly (issue 13; `_harmonic.py`)."""

    def default_tolerances(self):
        return 1e-6, 1e-9

    def check(self):
        pass

    def settings(self):
        return _flat_fields(self.solver)

    def window(self, system, y0, ts, period, options):
        """The window synthesised from the harmonic balance solution, at the window's times
        (`y0` and `ts` unused). The window starts after whole periods, so sample j has the
        phase 2π·(j mod spp)/spp; its FFT harmonics are the solution's own as long as the
        window resolves them (spp > 2H)."""
        hb = self.solver
        if options.samples_per_period <= 2 * hb.harmonics:
            raise ValueError(f"samples_per_period = {options.samples_per_period} cannot hold "
                             f"the {hb.harmonics} harmonics of the harmonic balance: allowed > "
                             f"{2 * hb.harmonics}.")
        spp = options.samples_per_period
        j = np.arange(options.window_periods * spp) % spp
        phases = jnp.asarray(2.0 * np.pi * j / spp, dtype=system.blade_stiffness.dtype)
        solution = solve_periodic(system, hb)
        return periodic_window(solution, phases), solution.status, solution.iterations

    def end_state(self, system, y0, period, options):
        raise ValueError("warm_start needs a time integration: the harmonic balance has no "
                         "transient; allowed warm_start=None with HarmonicBalance.")


class DiffraxMethod(AbstractMethod):
    """Any diffrax solver, with PID step control over the whole run."""

    def default_tolerances(self):
        return 1e-6, 1e-9

    def check(self):
        pass

    def settings(self):
        return {}

    def window(self, system, y0, ts, period, options):
        sol = dfx.diffeqsolve(
            dfx.ODETerm(equations_of_motion), self.solver,
            t0=0.0, t1=ts[-1], dt0=period / options.samples_per_period, y0=y0, args=system,
            # Only the displacements are kept: the features need nothing else.
            saveat=dfx.SaveAt(ts=ts, fn=lambda t, y, args: y[:2]),
            stepsize_controller=_pid(options, period), max_steps=options.max_steps,
            throw=False,
        )
        ys = sol.ys
        finite = jnp.all(jnp.isfinite(ys))
        status = jnp.where(
            sol.result == dfx.RESULTS.successful,
            jnp.where(finite, Status.OK, Status.NON_FINITE),
            jnp.where(sol.result == dfx.RESULTS.max_steps_reached, Status.MAX_STEPS,
                      jnp.where(finite, Status.SOLVER_FAILED, Status.NON_FINITE)))
        return ys, status, sol.stats["num_accepted_steps"]

    def end_state(self, system, y0, period, options):
        t_end = (options.transient_periods + options.window_periods) * period
        sol = dfx.diffeqsolve(
            dfx.ODETerm(equations_of_motion), self.solver, t0=0.0, t1=t_end,
            dt0=period / options.samples_per_period, y0=y0, args=system,
            saveat=dfx.SaveAt(t1=True), stepsize_controller=_pid(options, period),
            max_steps=options.max_steps, throw=False)
        return sol.ys[-1], jnp.where(sol.result == dfx.RESULTS.successful, Status.OK,
                                     Status.SOLVER_FAILED)


_METHODS = {IMEX: IMEXMethod, HarmonicBalance: HarmonicMethod}


def method_of(solver) -> AbstractMethod:
    """The method object of `solver` (an `IMEX`, a `HarmonicBalance` or a diffrax solver): the
    one place that tells the kinds apart (by exact class; both of ours are final)."""
    return _METHODS.get(type(solver), DiffraxMethod)(solver)
