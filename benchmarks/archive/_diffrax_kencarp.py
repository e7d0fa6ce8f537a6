"""Baseline of benchmarks/bench_diffrax_imex.py: the tenon-friction-implicit KenCarp4 solve driven by
`diffrax.diffeqsolve` (issue 11), measured against the library's hand-written IMEX loop.

`diffrax.KenCarp4` integrates `MultiTerm(explicit, implicit)`, the library's own split of the
equations of motion (`bladejax.explicit_rhs`, `bladejax.implicit_rhs`, whose sum is
`equations_of_motion`): the stiff part f_I is the tenon friction alone, −F_t(v_t)/m_t in the
v_t row, and f_E everything else.
Each implicit stage is solved in f-space by `DiagonalNewton`: the Jacobian of the stage relation
is diagonal here (tenon i's friction depends on v_t,i alone; the other rows of the implicit term
are zero), so one `jax.jvp` with a vector of ones gives it exactly, and a Newton step is an
elementwise division — no linear algebra, no Jacobian kept between stages.

The transient and the window are two legs of `diffeqsolve` with their own `PIDController`
tolerances (the hand-written loop switches tolerance at the window start in one loop).
"""

from collections.abc import Callable
from typing import NamedTuple

import diffrax as dfx
import equinox as eqx
import jax
import jax.numpy as jnp
import optimistix as optx
from jaxtyping import Array, PyTree, Scalar

from bladejax import BladedDiskSystem, explicit_rhs, implicit_rhs


class SteadyWindow(NamedTuple):
    """Saved rows at the save times (M, rows, N), status (0 ok, 1 max steps, 2 non-finite,
    3 other), accepted steps, attempted steps."""

    ys: Array
    status: Array
    num_accepted: Array
    num_steps: Array


class _NewtonState(eqx.Module):
    diffsize: Scalar
    step: Array
    result: optx.RESULTS


class DiagonalNewton(optx.AbstractRootFinder):
    """Newton's method for a root problem whose Jacobian is diagonal (elementwise).

    The diagonal is `jax.jvp` of the function with a vector of ones — exact only when each
    output depends on the matching input alone, as for the stage relation of the tenon friction.
    Stops when the last correction, scaled by `atol + rtol·|y|`, is below `kappa` (RMS norm).
    """

    rtol: float
    atol: float
    norm: Callable[[PyTree], Scalar] = optx.rms_norm
    kappa: float = 1e-2

    def init(self, fn, y, args, options, f_struct, aux_struct, tags):
        del fn, args, f_struct, aux_struct, tags
        if "init_state" in options:  # diffrax precomputes a "Jacobian" state: none is needed
            return options["init_state"]
        dtype = jnp.result_type(*jax.tree.leaves(y))
        return _NewtonState(jnp.array(jnp.inf, dtype), jnp.array(0), optx.RESULTS.successful)

    def step(self, fn, y, args, options, state, tags):
        del options, tags
        ones = jax.tree.map(jnp.ones_like, y)
        (fx, aux), (dfx_, _) = jax.jvp(lambda z: fn(z, args), (y,), (ones,))
        diff = jax.tree.map(lambda a, b: a / b, fx, dfx_)
        new_y = jax.tree.map(lambda a, b: a - b, y, diff)
        scale = jax.tree.map(lambda a: self.atol + self.rtol * jnp.abs(a), new_y)
        diffsize = self.norm(jax.tree.map(lambda a, b: a / b, diff, scale))
        return new_y, _NewtonState(diffsize, state.step + 1, state.result), aux

    def terminate(self, fn, y, args, options, state, tags):
        del fn, y, args, options, tags
        finite = jnp.isfinite(state.diffsize)
        done = (state.step >= 1) & ((state.diffsize < self.kappa) | ~finite)
        # A non-successful result stops the iteration at once: report one only when done.
        result = optx.RESULTS.where(done & ~finite, optx.RESULTS.nonlinear_divergence,
                                    optx.RESULTS.successful)
        return done, result

    def postprocess(self, fn, y, aux, args, options, state, tags, result):
        return y, aux, {}


def _status(result, ys):
    finite = jnp.all(jnp.isfinite(ys))
    return jnp.where(
        result == dfx.RESULTS.successful, jnp.where(finite, 0, 2),
        jnp.where(result == dfx.RESULTS.max_steps_reached, 1, jnp.where(finite, 3, 2)))


class DiffraxIMEX(eqx.Module):
    """KenCarp4 through `diffrax.diffeqsolve`, tenon friction implicit (see the module doc)."""

    transient_rtol: float = eqx.field(default=1e-3, static=True)
    root_find_max_steps: int = eqx.field(default=10, static=True)
    pcoeff: float = eqx.field(default=0.4, static=True)
    icoeff: float = eqx.field(default=0.3, static=True)
    forward_mode: bool = eqx.field(default=False, static=True)

    def steady_window(self, system: BladedDiskSystem, y0, save_ts, *, rtol, atol, max_steps,
                      save_rows=(0, 1)):
        terms = dfx.MultiTerm(dfx.ODETerm(explicit_rhs), dfx.ODETerm(implicit_rhs))
        solver = dfx.KenCarp4(root_finder=dfx.with_stepsize_controller_tols(DiagonalNewton)(),
                              root_find_max_steps=self.root_find_max_steps)
        save_ts = jnp.asarray(save_ts, jnp.asarray(y0).dtype)
        t_window = save_ts[0]
        # ForwardMode: a plain while loop (no checkpointing for reverse mode).
        adjoint = dfx.ForwardMode() if self.forward_mode else dfx.RecursiveCheckpointAdjoint()

        def controller(r, a):
            return dfx.PIDController(rtol=r, atol=a, pcoeff=self.pcoeff, icoeff=self.icoeff)

        transient = dfx.diffeqsolve(
            terms, solver, 0.0, t_window, None, y0, args=system,
            saveat=dfx.SaveAt(t1=True),
            stepsize_controller=controller(self.transient_rtol,
                                           atol * (self.transient_rtol / rtol)),
            max_steps=max_steps, throw=False, adjoint=adjoint)
        y_window = transient.ys[-1]
        rows = jnp.asarray(save_rows)
        window = dfx.diffeqsolve(
            terms, solver, t_window, save_ts[-1], None, y_window, args=system,
            saveat=dfx.SaveAt(ts=save_ts, fn=lambda t, y, s: y[rows]),
            stepsize_controller=controller(rtol, atol), max_steps=max_steps, throw=False,
            adjoint=adjoint)
        status = jnp.maximum(_status(transient.result, transient.ys),
                             _status(window.result, window.ys))
        accepted = (transient.stats["num_accepted_steps"] + window.stats["num_accepted_steps"])
        steps = transient.stats["num_steps"] + window.stats["num_steps"]
        return SteadyWindow(window.ys, status, accepted, steps)


# ----------------------------------------------------------------------------------------------
# The hand-written loop that was the library's IMEX until 2026-12-17 (commit 796a14c), read from
# git so that it can be measured in the same run as the library's diffrax-driven solver that
# replaced it (attempts 2 and 3 of LOG.md, now `bladejax._solvers._integrators.FrictionKenCarp4`).

HANDWRITTEN_COMMIT = "796a14c"


def handwritten_imex():
    """`IMEX()` of the hand-written loop at `HANDWRITTEN_COMMIT`, imported as a module of the
    installed package (its relative imports resolve to today's `_dynamics`, `_validate`)."""
    import importlib.util
    import subprocess
    import sys
    from pathlib import Path

    import bladejax

    root = Path(__file__).resolve().parents[2]
    source = subprocess.run(
        ["git", "-C", str(root), "show", f"{HANDWRITTEN_COMMIT}:src/bladejax/_integrators.py"],
        check=True, capture_output=True, text=True).stdout
    name = "bladejax._integrators_handwritten"
    spec = importlib.util.spec_from_loader(name, loader=None,
                                           origin=f"{HANDWRITTEN_COMMIT}:_integrators.py")
    module = importlib.util.module_from_spec(spec)
    module.__package__ = bladejax.__name__
    sys.modules[name] = module
    exec(compile(source, spec.origin, "exec"), module.__dict__)
    return module.IMEX()
