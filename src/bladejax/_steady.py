"""The one interface every steady-state solver implements itself (as diffrax's solvers
implement `AbstractSolver`): `IMEX` and `HarmonicBalance` here, and `DiffraxSolver`, which
carries any diffrax solver (`_solvers.py`).

A solver owns everything that depends on its kind: its default tolerances, the attributes a
results file records for it, the window solve of one case and, for a time integration, the
state at the end of the window (warm starts). Callers call these methods; none asks which
kind of solver it holds.
"""

import abc
import dataclasses

import equinox as eqx


class AbstractSteadyStateSolver(eqx.Module):
    """A way to the steady window of one case (`SolveOptions.solver`)."""

    @abc.abstractmethod
    def default_tolerances(self) -> tuple[float, float]:
        """(rtol, atol) of `SolveOptions` when it is given None (atol in m and m/s)."""

    @abc.abstractmethod
    def attributes(self) -> dict:
        """`{"solver": name, "solver.<field>": value, ...}`: flat netCDF-safe attributes of a
        results file, from which `_solve.solver_named(name, **fields)` rebuilds the solver."""

    @abc.abstractmethod
    def working_bytes(self, n_blades: int, options) -> int:
        """A lower bound of the bytes one case's solve holds besides its saved window (float64;
        the memory check of `_solve.case_bytes`, before anything is allocated)."""

    def check_options(self, options) -> None:
        """Host-side checks of the `options` (SolveOptions) against this solver's settings,
        before any solve (SolveOptions.__check_init__): none unless a solver needs them."""

    @abc.abstractmethod
    def window(self, system, y0, ts, period: float, options):
        """(window of [x_t, x_b] (m) at the times `ts` (s), `Status` code, steps) of one case,
        from `y0` at t = 0; `options` the `SolveOptions` (static). Vmappable over `system`."""


class AbstractTimeIntegrator(AbstractSteadyStateSolver):
    """A steady-state solver that integrates through a transient, and so can hand back the
    state at the end of the window (what a warm start starts from)."""

    @abc.abstractmethod
    def end_state(self, system, y0, period: float, options):
        """(state (5, N) at the end of the window, `Status` code) of one case from `y0`."""


def flat_fields(solver: eqx.Module) -> dict:
    """The solver's fields as flat `solver.<name>` attributes. netCDF has no boolean attributes:
    flags are written as 0/1; tuples (the harmonic balance's continuation factors) as
    comma-separated text, "" when empty."""
    return {f"solver.{f.name}": (int(v) if isinstance(v, bool) else
                                 ",".join(map(repr, v)) if isinstance(v, tuple) else v)
            for f in dataclasses.fields(solver) for v in [getattr(solver, f.name)]}


def stepper_bytes(n_blades: int) -> int:
    """The state (5, N) and a 6-stage additive Runge-Kutta step's explicit and implicit stage
    values of it (KenCarp4; an explicit method holds as many): 13 copies of 5N float64."""
    return 13 * 5 * n_blades * 8
