"""The one interface every steady-state solver implements itself (as diffrax's solvers
implement `AbstractSolver`): `PeriodicIMEX`, `IMEX`, `HarmonicBalance`, and `DiffraxSolver`, which
carries any diffrax solver (`_diffrax_solver.py`).

A solver owns everything that depends on its kind: its default tolerances, the window solve of one case and, for a time integration, the
state at the end of the window (warm starts) with the window (`Window`). Callers call these
methods; none asks which kind of solver it holds.
"""

import abc
from typing import NamedTuple

import equinox as eqx
from jaxtyping import Array


class Window(NamedTuple):
    """What a solver's `window` gives for one case.

    - `ys`: the window of [x_t, x_b] (m) at the window's times, (time, 2, N).
    - `status`: a `Status` code; `num_steps`: accepted steps (Newton iterations for the
      harmonic balance).
    - `end_state`: the state (5, N) at a whole number of periods past the start, on the
      window's orbit (what a warm start starts from); NaN where a solver has none.
    - `steadiness`: how far the window is from the steady state (dimensionless, 0 steady):
      for `PeriodicIMEX` the implied distance of the window's features from the orbit's, in
      units of their allowance × 1e-3 (≤ 5e-4 certified), or r/(1 − ρ̂) where the map never
      converged; the change of the largest 1x between the window's halves for the others.
    - `orbit_residual`: the period-map residual r (`PeriodicIMEX`; NaN for the others).
    - `contraction`: the period map's estimated contraction ρ̂ (`PeriodicIMEX`; NaN for the
      others, and where it could not be measured).
    - `window_rtol`: the relative tolerance the window was integrated at (`PeriodicIMEX`'s
      after its noise guard's tightenings; NaN for the harmonic balance).
    """

    ys: Array
    status: Array
    num_steps: Array
    end_state: Array
    steadiness: Array
    orbit_residual: Array
    contraction: Array
    window_rtol: Array


class AbstractSteadyStateSolver(eqx.Module):
    """A way to the steady window of one case (`SolveOptions.solver`)."""

    @abc.abstractmethod
    def default_tolerances(self) -> tuple[float, float]:
        """(rtol, atol) of `SolveOptions` when it is given None (atol in m and m/s)."""

    @abc.abstractmethod
    def working_bytes(self, n_blades: int, options) -> int:
        """A lower bound of the bytes one case's solve holds besides its saved window (float64;
        the memory check of `_solve.case_bytes`, before anything is allocated)."""

    def check_options(self, options) -> None:
        """Host-side checks of the `options` (SolveOptions) against this solver's settings,
        before any solve (SolveOptions.__check_init__): none unless a solver needs them."""

    def claimed_harmonics(self) -> int:
        """How many of the features' harmonics 1x…5x this solver's results report (the rest
        are NaN): all five for a time integration (`HarmonicBalance.claimed_harmonics`)."""
        return 5

    @abc.abstractmethod
    def window(self, system, y0, ts, period: float, options) -> Window:
        """The `Window` of one case at the times `ts` (s), from `y0` at t = 0; `options` the
        `SolveOptions` (static). Vmappable over `system` and `y0`."""


class AbstractTimeIntegrator(AbstractSteadyStateSolver):
    """A steady-state solver that integrates the equations of motion in time: its `Window`'s
    `end_state` is a state on the window's orbit, which a warm start starts from."""


def stepper_bytes(n_blades: int) -> int:
    """The state (5, N) and a 6-stage additive Runge-Kutta step's explicit and implicit stage
    values of it (KenCarp4; an explicit method holds as many): 13 copies of 5N float64."""
    return 13 * 5 * n_blades * 8
