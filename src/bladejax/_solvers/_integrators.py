"""The IMEX integrator of the disk's equations of motion (MODEL.md §5–6), a diffrax solver.

The explicit step of the disk is limited by stability, not accuracy: the regularised tenon friction
μN·tanh(v/v_s) acts, while a tenon sticks, as a viscous damper of rate μN/(v_s·m_t) ≈ 3.7e5 1/s,
and the regularised Jenkins slider ẇ = |P/P_l|^n·ḋ relaxes at a rate n·k_s·|ḋ|/P_l ≈ 4e4 1/s while
it slips. An explicit Runge–Kutta method must take steps below ≈ 3/rate (Tsit5: ≈ 85k steps for
the 66 periods of the standard case, at any rtol from 1e-3 to 1e-5). Both stiff terms are
*diagonal*: the friction of tenon i depends on v_t,i only, the slider rate of shroud i on w_i
(given the displacements and velocities, which the explicit part already knows). So an additive
Runge–Kutta (IMEX) method treats them implicitly at the cost of a scalar Newton solve per tenon
(and per shroud) and per stage; the step is then set by accuracy.

The method is Kennedy & Carpenter's ARK4(3)6L[2]SA ("KenCarp4", Appl. Numer. Math. 44 (2003)
139–181; the tableau of `diffrax.KenCarp4`): an explicit RK for the non-stiff forces, an L-stable,
stiffly accurate ESDIRK for the stiff ones, an embedded 3rd-order error estimate and PI step-size
control. The friction Newton is safeguarded by the bracket that |F_t| ≤ μN gives.

`FrictionKenCarp4` is that method as a `diffrax.AbstractAdaptiveSolver`, so `diffrax.diffeqsolve`
drives it: diffrax's `PIDController` (here with a fixed-order RMS norm, so each case of a vmapped
batch steps as when solved alone), `SaveAt` with the solver's cubic Hermite dense output,
diffrax's result codes and adjoints. Until 2026-12-17 this module held its own loop (PI control,
Hermite output, equinox's buffered while loop); the two were measured against each other in one
run (benchmarks/archive/bench_diffrax_imex.py, LOG.md): at batch 256 the diffrax-driven solve took
0.97× the loop's time per case, both within the accuracy criterion (0.41 and 0.46 of it), so it
stayed and the loop was deleted (readable at git commit 796a14c).

Use (`IMEX.steady_window`, the library's default solve): for steady-state features, integrate
the transient at a looser tolerance (rtol 1e-3) and the window at the features' tolerance (rtol
3e-4) in one `diffeqsolve` (`_TwoTolerances`: a step lands on the window's start); with the
default laws ≈ 150k steps for the standard case, where an explicit method is limited by the
friction's stiffness to millions (benchmarks/LOG.md, docs/regularisation.md).

`integrate` is pure, jittable and vmappable over `system`, `y0` and the times.
"""

import functools
from typing import NamedTuple

import diffrax as dfx
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float, Int

from .._model._dynamics import (BladedDiskSystem, excitation, explicit_rhs, implicit_rhs,
                        shroud_kinematics)
from .._status import Status
from ._features import steadiness
from .._config import register
from ._steady import AbstractTimeIntegrator, Window, stepper_bytes
from .._validate import boolean, host_bool, host_float, host_int, integer, real

XT, XB, VT, VB, W = range(5)  # rows of the state (see _dynamics.STATE_ROWS)


class ARKTableau(NamedTuple):
    """An additive Runge–Kutta pair: explicit `a_explicit`, ESDIRK `a_implicit` (diagonal γ,
    first stage explicit), common weights `b`, error weights `b_error` (b − b̂), nodes `c`;
    `order` of the solution, the embedded one being `order − 1`. Entries are Python floats."""

    a_explicit: tuple
    a_implicit: tuple
    b: tuple
    b_error: tuple
    c: tuple
    gamma: float
    order: int


def _from_diffrax(method, order: int) -> ARKTableau:
    """The additive tableau of a diffrax Kennedy–Carpenter method, read from diffrax itself
    (its explicit and ESDIRK Butcher tableaux share b, b̂ and c), as Python floats."""
    explicit, implicit = method.tableau.tableaus
    s = len(explicit.b_sol)
    ae, ai = np.zeros((s, s)), np.zeros((s, s))
    for i in range(1, s):
        ae[i, :i] = explicit.a_lower[i - 1]
        ai[i, :i] = implicit.a_lower[i - 1]
        ai[i, i] = implicit.a_diagonal[i]
    rows = lambda a: tuple(tuple(float(x) for x in row) for row in a)  # noqa: E731
    flat = lambda v: tuple(float(x) for x in v)  # noqa: E731
    return ARKTableau(rows(ae), rows(ai), flat(explicit.b_sol), flat(explicit.b_error),
                      (0.0,) + flat(explicit.c), float(implicit.a_diagonal[1]), order)


#: Kennedy & Carpenter ARK4(3)6L[2]SA (`diffrax.KenCarp4`): 6 stages, order 4(3).
KENCARP4 = _from_diffrax(dfx.KenCarp4, 4)


def _newton_friction(base, guess, hg, system, iterations):
    """Solve v = base + hg·(−F_t(v)/m_t) per tenon: safeguarded Newton in the bracket that the
    friction bound |F_t| ≤ μN gives. Returns (v, size of the last Newton correction)."""
    # Optimised HLO (2026-12-19, jax 0.10.2, CPU): each iteration is four loop fusions, tanh,
    # lo, hi and the new v; the tanh is its own fusion, read by the three others, so nothing
    # is recomputed per element. Four, not one, because XLA's CPU backend makes no
    # multi-output fusions: each array an iteration carries (v, lo, hi) is one op.
    # Measured 2026-12-20 (issue 25): carrying (v, lo, hi) as ONE stacked array behind an
    # optimisation barrier makes each iteration one fusion (3 per stage instead of 11, 91 ops
    # per step instead of ~125), but that fusion evaluates every row on its own, the tanh 3
    # times per lane: 450 against 167 ns CPU per case and call (benchmarks/LOG.md). On
    # this backend the op count and the arithmetic pull against each other; kept: this form.
    a = hg / system.tenon_mass
    limit = system.tenon_limit
    lo, hi = base - a * limit, base + a * limit
    v = jnp.clip(guess, lo, hi)
    step = jnp.zeros_like(v)
    for _ in range(iterations):
        force, dforce = jax.jvp(lambda x: system.tenon_law.force(x, limit), (v,),
                                (jnp.ones_like(v),))
        g = v - base + a * force
        lo = jnp.where(g < 0, v, lo)
        hi = jnp.where(g > 0, v, hi)
        v_newton = v - g / (1.0 + a * dforce)
        v_new = jnp.where((v_newton >= lo) & (v_newton <= hi), v_newton, 0.5 * (lo + hi))
        step = v_new - v
        v = v_new
    return v, step


def _newton_slider(y, base, guess, hg, system, iterations):
    """Solve w = base + hg·ẇ(d, ḋ, w) per shroud contact, d and ḋ from the stage `y` (Newton;
    for the Jenkins element g(w) is increasing and concave, so Newton converges monotonically
    after its first step). Returns (w, size of the last Newton correction)."""
    d, d_dot = shroud_kinematics(y)
    w = guess
    step = jnp.zeros_like(w)
    for _ in range(iterations):
        r, dr = system.shroud_law.slider_rate(d, d_dot, w, system.shroud_stiffness,
                                              system.shroud_limit)
        g = w - base - hg * r
        den = 1.0 - hg * dr
        step = -g / jnp.where(jnp.abs(den) > 1e-12, den, 1.0)
        w = w + step
    return w, step


# ----------------------------------------------------------------------------------------------


class Solution(NamedTuple):
    """Output of `integrate_stats`: `integrate`'s four results plus the accepted/rejected split."""

    ys: Array
    y_final: Array
    num_steps: Array
    status: Array
    num_accepted: Array
    num_rejected: Array


def _rms(x):
    """Root mean square of a (rows, N) array, by elementwise adds in a fixed order (the order of
    a reduction may depend on how XLA lays out the batch; this one does not, so each case of a
    vmapped batch steps exactly as when solved alone)."""
    sq = x * x
    acc = sq[0]
    for r in range(1, sq.shape[0]):
        acc = acc + sq[r]
    while acc.shape[0] > 1:
        half = acc.shape[0] // 2
        folded = acc[:half] + acc[half:2 * half]
        acc = folded if acc.shape[0] % 2 == 0 else jnp.concatenate([folded, acc[2 * half:]])
    return jnp.sqrt(acc[0] / x.size)


class FrictionKenCarp4(dfx.AbstractAdaptiveSolver):
    """KenCarp4 with the tenon friction (and optionally the shroud slider) implicit: a diffrax
    solver, driven by `diffrax.diffeqsolve` (issue 11: one solve path, diffrax's step control,
    dense output, result codes and adjoints).

    `terms` must be `MultiTerm(ODETerm(explicit_rhs), ODETerm(implicit_rhs))` (`_dynamics`) and
    `args` the `BladedDiskSystem`; the step calls `explicit_rhs` itself, with the cos ωt and
    sin ωt of all its stages computed at once (one XLA op per step, not one per stage). The stages are those of `diffrax.KenCarp4`'s tableau, but each
    implicit stage is solved by the scalar Newton of the friction law itself (`_newton_friction`,
    `_newton_slider`: a fixed number of iterations, no root-finder loop, no Jacobian), and a
    stage whose last Newton correction exceeds `atol + rtol·|v|` makes the step's error
    infinite, so the step is rejected and shortened (diffrax's convention for an implicit step
    that did not converge). First-same-as-last: f at the step's end is the next step's first
    stage and the slope of the cubic Hermite dense output.
    """

    rtol: ArrayLike
    atol: ArrayLike
    newton_iterations: int = eqx.field(default=3, static=True)
    implicit_slider: bool = eqx.field(default=False, static=True)
    # Before `t_switch` (the transient) the Newton's test uses these, as the step control does.
    transient_rtol: ArrayLike | None = None
    transient_atol: ArrayLike | None = None
    t_switch: ArrayLike | None = None

    term_structure = dfx.MultiTerm[tuple[dfx.AbstractTerm, dfx.AbstractTerm]]
    interpolation_cls = dfx.ThirdOrderHermitePolynomialInterpolation.from_k

    def order(self, terms):
        return KENCARP4.order

    def _stiff(self):
        return (VT, W) if self.implicit_slider else (VT,)

    def init(self, terms, t0, t1, y0, args):
        return self._split(terms, t0, y0, args)

    def _split(self, terms, t, y, args, trig=None):  # (f_E, the stiff rows of f_I)
        explicit, implicit = terms.terms
        fe = (explicit.vf(t, y, args) if trig is None
              else explicit_rhs(t, y, args, self.implicit_slider, trig))
        return fe, implicit.vf(t, y, args)[np.asarray(self._stiff())]

    def func(self, terms, t0, y0, args):
        fe, fi = self._split(terms, t0, y0, args)
        return _add_rows(fe, fi, self._stiff())

    def step(self, terms, t0, t1, y0, args, solver_state, made_jump):
        del made_jump  # the right-hand side has no jumps: FSAL is always valid
        system, tab, stiff = args, KENCARP4, self._stiff()
        rows = np.asarray(stiff)
        ae, ai = np.asarray(tab.a_explicit), np.asarray(tab.a_implicit)
        b, be, c = np.asarray(tab.b), np.asarray(tab.b_error), np.asarray(tab.c)
        rtol = jnp.broadcast_to(jnp.asarray(self.rtol, y0.dtype), y0.shape)
        atol = jnp.broadcast_to(jnp.asarray(self.atol, y0.dtype), y0.shape)
        if self.t_switch is not None:
            before = t0 < self.t_switch
            rtol = jnp.where(before, self.transient_rtol, rtol)
            atol = jnp.where(before, self.transient_atol, atol)
        h = t1 - t0
        hg = h * tab.gamma
        fe0, fi0 = solver_state
        ke, ki = [fe0], [fi0]
        # cos ωt and sin ωt of every stage and of t1 in one fusion (`_dynamics.excitation`):
        # one op per step, not one per evaluation of f_E. f_E is `explicit_rhs` (the terms'
        # first, see the class docstring), called with them.
        # (A select, not a concatenate: XLA's CPU backend fused no concatenate into the stack.)
        last = np.arange(len(c)) == len(c) - 1
        times = jnp.where(last, t1, t0 + np.append(c[1:], 0.0) * h)
        trig = excitation(system.frequency, times)
        ratios = []  # |last Newton correction| / tolerance, per stage and solved row
        for i in range(1, len(b)):
            base = y0  # the explicit rows of the stage
            base_s = y0[rows]  # the known part of the stiff rows
            for j in range(i):
                if ae[i, j] != 0.0:
                    base = base + (h * ae[i, j]) * ke[j]
                    base_s = base_s + (h * ae[i, j]) * ke[j][rows]
                if ai[i, j] != 0.0:
                    base_s = base_s + (h * ai[i, j]) * ki[j]
            guess = base_s + hg * ki[i - 1]
            v, dv = _newton_friction(base_s[0], guess[0], hg, system, self.newton_iterations)
            stage = base.at[VT].set(v)
            ratios.append(jnp.abs(dv) / (atol[VT] + rtol[VT] * jnp.abs(v)))
            solved = [v]
            if self.implicit_slider:
                w, dw = _newton_slider(stage, base_s[1], guess[1], hg, system,
                                       self.newton_iterations)
                stage = stage.at[W].set(w)
                ratios.append(jnp.abs(dw) / (atol[W] + rtol[W] * jnp.abs(w)))
                solved.append(w)
            ki.append((jnp.stack(solved) - base_s) / hg)  # = f_I(stage) at the solution
            ke.append(explicit_rhs(t0 + c[i] * h, stage, system, self.implicit_slider,
                                   trig[:, i - 1]))
        y1, y_err = y0, jnp.zeros_like(y0)
        y1_s, y_err_s = jnp.zeros_like(ki[0]), jnp.zeros_like(ki[0])
        for j in range(len(b)):
            if b[j] != 0.0:
                y1 = y1 + (h * b[j]) * ke[j]
                y1_s = y1_s + (h * b[j]) * ki[j]
            if be[j] != 0.0:
                y_err = y_err + (h * be[j]) * ke[j]
                y_err_s = y_err_s + (h * be[j]) * ki[j]
        y1 = _add_rows(y1, y1_s, stiff)
        y_err = _add_rows(y_err, y_err_s, stiff)
        # An implicit stage that did not converge: reject the step (and shrink it). One
        # reduction over every stage's ratios, not one per stage (a max is exact in any order).
        newton_err = jnp.max(functools.reduce(jnp.maximum, ratios))
        y_err = jnp.where(newton_err <= 1.0, y_err, jnp.inf)
        fe1, fi1 = self._split(terms, t1, y1, system, trig[:, -1])
        k = jnp.stack([h * _add_rows(fe0, fi0, stiff), h * _add_rows(fe1, fi1, stiff)])
        return y1, y_err, dict(y0=y0, y1=y1, k=k), (fe1, fi1), dfx.RESULTS.successful


def _add_rows(a, stiff_rows, stiff):  # a (5, N) + the stiff rows
    for r, row in enumerate(stiff):
        a = a.at[row].add(stiff_rows[r])
    return a


def _nextafter(x):
    # What diffrax's clip uses (`equinox.internal.nextafter`, private: tests/test_architecture.py),
    # the same operations: the next float up, with 0 going to the smallest normal.
    return jnp.where(x == 0, jnp.finfo(x.dtype).tiny, jnp.nextafter(x, jnp.inf))


class _TwoTolerances(dfx.AbstractAdaptiveStepSizeController):
    """diffrax's PI controller with one tolerance pair and largest step before `t_switch` and
    another from then on; `pid` carries the second. A step lands on `t_switch`: the clipping of
    `diffrax.ClipStepSizeController(step_ts=[t_switch])`, written out for its single time.

    Why not that controller: it finds the next of its `step_ts` by two `while` loops (a search
    up and one down from a hint), which run in every step, at least their conditions: 6 of the
    step's 106.6 XLA ops (2026-12-20, benchmarks/ops_per_step.py). For one time the search is
    a comparison; the same operations as diffrax's otherwise, so the same steps.
    """

    pid: dfx.PIDController
    transient_rtol: ArrayLike
    transient_atol: ArrayLike
    t_switch: ArrayLike
    transient_dtmax: ArrayLike
    # Forward-mode derivatives at the step sequence taken (`integrate_stats(tangents=True)`):
    # the step times carry no tangent, so a jvp is the derivative of the discrete map with its
    # steps held, not of the step-size control's decisions.
    hold_steps: bool = eqx.field(default=False, static=True)

    @property
    def rtol(self):
        return self.pid.rtol

    @property
    def atol(self):
        return self.pid.atol

    @property
    def norm(self):
        return self.pid.norm

    def _at(self, t):
        before = t < self.t_switch
        return eqx.tree_at(lambda c: (c.rtol, c.atol, c.dtmax), self.pid,
                           (jnp.where(before, self.transient_rtol, self.pid.rtol),
                            jnp.where(before, self.transient_atol, self.pid.atol),
                            jnp.where(before, self.transient_dtmax, self.pid.dtmax)))

    def wrap(self, direction):
        return self

    def _clip(self, t_from, t1):
        # diffrax `_clip_t`: the end of a step starting at `t_from` is at most the first of
        # `step_ts` strictly after `t_from`.
        return jnp.where(self.t_switch > t_from, jnp.minimum(self.t_switch, t1), t1)

    def _held(self, tree):
        return jax.lax.stop_gradient(tree) if self.hold_steps else tree

    def init(self, terms, t0, t1, y0, dt0, args, func, error_order):
        t1, state = self._at(t0).init(terms, t0, t1, y0, dt0, args, func, error_order)
        return self._held((self._clip(t0, t1), state))

    def adapt_step_size(self, t0, t1, y0, y1_candidate, args, y_error, error_order,
                        controller_state):
        keep, next_t0, next_t1, made_jump, state, result = self._at(t0).adapt_step_size(
            t0, t1, y0, y1_candidate, args, y_error, error_order, controller_state)
        # As diffrax's `ClipStepSizeController.adapt_step_size` with `step_ts`: `next_t0`
        # bumped past `t_switch` (`_bump_next_t0`) for the search only, then the clip.
        after = _nextafter(next_t0)
        bumped = jnp.where(after == self.t_switch, _nextafter(after), next_t0)
        bumped = jnp.where(next_t0 == self.t_switch, after, bumped)
        next_t0, next_t1, state = self._held((next_t0, self._clip(bumped, next_t1), state))
        return keep, next_t0, next_t1, made_jump, state, result


# The defaults of `IMEX` and of the functions below, in one place, so they cannot drift apart.
NEWTON_ITERATIONS = 3
IMPLICIT_SLIDER = False


def integrate_stats(system: BladedDiskSystem, y0, t0, t_end, save_ts, *, rtol, atol,
                    max_steps, dt0=None, dtmax=None, implicit_slider: bool = IMPLICIT_SLIDER,
                    newton_iterations: int = NEWTON_ITERATIONS, save_rows=None, saves_per_step: int = 2,
                    pcoeff: float = 0.4,
                    icoeff: float = 0.3, safety: float = 0.9, factormin: float = 0.2,
                    factormax: float = 10.0, transient_end=None, transient_rtol=None,
                    transient_atol=None, tangents: bool = False) -> Solution:
    """`integrate` with its statistics (see there); returns a `Solution`. `tangents=True`
    makes it forward-mode differentiable (`jax.jvp`, `jax.jacfwd`: diffrax's `ForwardMode`)
    with the step sequence held: the derivative of the discrete map at the steps taken."""
    y0 = jnp.asarray(y0)
    dtype = y0.dtype
    t0 = jnp.asarray(t0, dtype)
    t_end = jnp.asarray(t_end, dtype)
    save_ts = jnp.asarray(save_ts, dtype)
    rows = np.asarray(tuple(range(y0.shape[0])) if save_rows is None else tuple(save_rows))
    atol_w = jnp.broadcast_to(jnp.asarray(atol, dtype), y0.shape)
    rtol_w = jnp.broadcast_to(jnp.asarray(rtol, dtype), y0.shape)
    if transient_end is None:
        transient_end, transient_rtol, transient_atol = t0, rtol, atol
    t_switch = jnp.asarray(transient_end, dtype)
    # Where save points are due, a step spans at most `saves_per_step` of their intervals: the
    # cubic Hermite dense output is one order below the method, and on smooth stretches (the
    # linear disk) the error control alone lets a step span dozens of samples (measured 4.6e-4
    # of the amplitude at rtol 3e-4 without the cap, 2.8e-5 with it: tests/test_end_to_end.py).
    largest = jnp.asarray(jnp.inf if dtmax is None else dtmax, dtype)
    spacing = (jnp.min(jnp.diff(save_ts)) if save_ts.shape[0] > 1
               else jnp.asarray(jnp.inf, dtype))
    window_dtmax = jnp.minimum(largest, saves_per_step * spacing)
    # A step size collapsing to round-off means a non-finite right-hand side (every trial step
    # is rejected): stop there (Status.NON_FINITE) instead of rejecting until max_steps.
    dtmin = 1e-14 * jnp.maximum(jnp.abs(t_end), 1.0)
    pid = dfx.PIDController(
        rtol=rtol_w, atol=atol_w, pcoeff=pcoeff, icoeff=icoeff, safety=safety,
        factormin=factormin, factormax=factormax, dtmax=window_dtmax, dtmin=dtmin,
        force_dtmin=False, norm=_rms)
    controller = _TwoTolerances(
        pid, jnp.broadcast_to(jnp.asarray(transient_rtol, dtype), y0.shape),
        jnp.broadcast_to(jnp.asarray(transient_atol, dtype), y0.shape), t_switch, largest,
        hold_steps=tangents)
    # Both the step control and the Newton's convergence test use the tolerances of the part
    # (transient or window) a step starts in.
    terms = dfx.MultiTerm(dfx.ODETerm(lambda t, y, s: explicit_rhs(t, y, s, implicit_slider)),
                          dfx.ODETerm(lambda t, y, s: implicit_rhs(t, y, s, implicit_slider)))
    solver = FrictionKenCarp4(rtol_w, atol_w, newton_iterations, implicit_slider,
                              controller.transient_rtol, controller.transient_atol, t_switch)
    sol = dfx.diffeqsolve(
        terms, solver, t0, t_end, dt0, y0, args=system,
        saveat=dfx.SaveAt(subs=[dfx.SubSaveAt(ts=save_ts, fn=lambda t, y, s: y[rows]),
                                dfx.SubSaveAt(t1=True)]),
        stepsize_controller=controller,
        max_steps=max_steps, throw=False,
        **(dict(adjoint=dfx.ForwardMode()) if tangents else {}))
    ys, y_final = sol.ys[0], sol.ys[1][-1]
    # A last step that only closes a round-off sliver before t_end is below dtmin too (steps
    # capped at a whole number of sample spacings can sum to t_end − 1e-17: the linear disk's
    # period map at 256 samples per period), but then the solve is complete: not a collapse.
    complete = (sol.result == dfx.RESULTS.successful) | (
        (sol.result == dfx.RESULTS.dt_min_reached) & (sol.ts[1][-1] >= t_end))
    # Save points the solve never reached stay NaN, so one cannot pass as a number (diffrax
    # leaves them inf, as it does their times).
    # Save points at t0 are y0 and those at t_end the end state itself (not the dense output
    # there, which equals it only to rounding), also when no step was accepted.
    at_start, at_end = (save_ts <= t0)[:, None, None], (save_ts >= t_end)[:, None, None]
    written = jnp.isfinite(sol.ts[0]) | (save_ts <= t0)
    ys = jnp.where(written[:, None, None], ys, jnp.full((), jnp.nan, dtype))
    ys = jnp.where(at_start, y0[rows][None], ys)
    ys = jnp.where(at_end & complete, y_final[rows][None], ys)
    finite = jnp.all(jnp.isfinite(y_final)) & jnp.all(jnp.isfinite(jnp.where(
        written[:, None, None], ys, 0.0)))
    status = jnp.where(
        ~finite | ((sol.result == dfx.RESULTS.dt_min_reached) & ~complete), Status.NON_FINITE,
        jnp.where(complete, Status.OK,
                  jnp.where(sol.result == dfx.RESULTS.max_steps_reached, Status.MAX_STEPS,
                            Status.SOLVER_FAILED)))
    # Reaching t_end with a save point unwritten is a defect, never a result.
    status = jnp.where((status == Status.OK) & ~jnp.all(written), Status.UNWRITTEN_SAMPLE,
                       status)
    n_steps = sol.stats["num_steps"]
    n_acc = sol.stats["num_accepted_steps"]
    return Solution(ys, y_final, n_steps, status.astype(jnp.int32), n_acc, n_steps - n_acc)


def integrate(system: BladedDiskSystem, y0: Float[ArrayLike, "5 blades"], t0: ArrayLike,
              t_end: ArrayLike, save_ts: Float[ArrayLike, " M"], *, rtol: ArrayLike,
              atol: ArrayLike, max_steps: int, **options
              ) -> tuple[Float[Array, "M 5 blades"], Float[Array, "5 blades"], Int[Array, ""],
                         Int[Array, ""]]:
    """Integrate one disk case from `y0` at `t0` to `t_end` with an adaptive IMEX Runge–Kutta
    method (MODEL.md §6); jittable and vmappable (over `system`, `y0` and the times).

    The stiff tenon friction (and Jenkins slider) terms are implicit, scalar per tenon/shroud;
    everything else is explicit (see the module docstring). Save points must be sorted, within
    [t0, t_end].

    **Arguments:**

    - `system`: the case, from `bladejax.assemble`.
    - `y0`: initial state (5, N), rows x_t, x_b, v_t, v_b, w (m, m, m/s, m/s, m).
    - `t0`, `t_end`: start and end time (s).
    - `save_ts`: times (s) at which to return the state, shape (M,).
    - `rtol`, `atol`: tolerances of the error test, RMS over all 5N components of
      err/(atol + rtol·max(|y_n|, |y_n+1|)); `atol` may be an array broadcasting to (5, N).
    - `max_steps`: most steps (accepted plus rejected) before giving up.
    - `**options`: `implicit_slider` (False), `newton_iterations` (3) (both as `IMEX`'s),
      `save_rows` (rows of the state to save; default all five, e.g. `(1,)` for x_b alone,
      which makes `ys` (M, 1, N)), `saves_per_step` (2: where save points are due, a step is at most this
      many of their intervals long), `dt0` (default: diffrax's starting step), `dtmax`, and
      the PI controller's
      `pcoeff` (0.4), `icoeff` (0.3), `safety` (0.9),
      `factormin` (0.2), `factormax` (10); `transient_end` (s), `transient_rtol`,
      `transient_atol`: other tolerances before `transient_end`, where a step then ends
      exactly (default: none).

    **Returns:** `(ys, y_final, num_steps, status)`: the state at `save_ts` (M, 5, N); the state
    at the end (5, N); the number of steps taken (accepted plus rejected, as diffrax's
    `num_steps`); a `Status` code: OK, MAX_STEPS, NON_FINITE, SOLVER_FAILED (another diffrax
    failure) or UNWRITTEN_SAMPLE (a save point left unwritten, a defect; those samples are NaN).
    Save points the solve did not reach are NaN.
    """
    sol = integrate_stats(system, y0, t0, t_end, save_ts, rtol=rtol, atol=atol,
                          max_steps=max_steps, **options)
    return sol.ys, sol.y_final, sol.num_steps, sol.status


class SteadyWindow(NamedTuple):
    """Output of `IMEX.steady_window`: states at the save times (M, rows, N), `Status` code,
    accepted steps, attempted steps (accepted + rejected), the state at the end (5, N)."""

    ys: Array
    status: Array
    num_accepted: Array
    num_steps: Array
    y_final: Array


@register
class IMEX(AbstractTimeIntegrator):
    """The KenCarp4 IMEX integrator of this module as a `SolveOptions.solver` (the default).

    A steady-state solve is one adaptive integration whose tolerance changes at the start of
    the window: the transient runs at the loose `transient_rtol` (its errors decay with the
    transient; only the state it arrives at matters), a step ends exactly at the window's
    start, and the window runs at `SolveOptions.rtol`/`atol`. The transient's atol is
    `SolveOptions.atol` scaled by `transient_rtol / rtol`. The transient's error does not all
    decay: the tenon mode decays at only ~8 1/s, so what the transient leaves reaches the
    window's small harmonics. Measured on the standard case with the default laws (slip
    velocity 2e-5 m/s): transient 1e-3 and window 3e-4 keep every blade's 1x–5x within the
    accuracy criterion (0.1 % or 1e-5 of the blade's 1x) of an rtol-1e-7 IMEX solve (0.36 of
    it on the 1.3 mm crack), where 1e-2 and 1e-3 missed it 3.6× (docs/regularisation.md).

    **Arguments** (`transient_rtol` an input of the compiled program, the others static):

    - `transient_rtol`: relative tolerance of the transient, in (0, 0.1]. Default 1e-3.
    - `newton_iterations`: Newton iterations per implicit stage, in [1, 100] (unrolled in the
      traced program); a step whose last
      correction exceeds the tolerance is rejected, so too few cost steps, not accuracy.
    - `implicit_slider`: treat the shroud slider rate implicitly too (the tenon friction
      always is).
    """

    # Converters: numpy scalars become Python numbers (hashable static fields, one repr in
    # every checkpoint fingerprint); other types are left for __check_init__ to refuse.
    # A value, not structure: an input of the compiled chunk program (`_batch`).
    transient_rtol: float = eqx.field(default=1e-3, converter=host_float)
    newton_iterations: int = eqx.field(default=NEWTON_ITERATIONS, static=True,
                                       converter=host_int)
    implicit_slider: bool = eqx.field(default=IMPLICIT_SLIDER, static=True,
                                      converter=host_bool)

    def __check_init__(self):
        # The bound of every relative tolerance (_solve.MAX_RTOL, issue 22): the transient's
        # error does not all decay (at 1e-2 the window's small harmonics miss the criterion).
        real("IMEX.transient_rtol", self.transient_rtol, low=0.0, high=0.1, low_open=True,
             why="a relative tolerance above 10 % controls no accuracy; the default is 1e-3")
        # Unrolled at trace time (a Python loop per stage): the program grows with the count; the
        # default 3 converges (a step whose last correction is too large is rejected).
        integer("IMEX.newton_iterations", self.newton_iterations, low=1, high=100,
                why="each iteration is one more copy of the Newton update in the program")
        boolean("IMEX.implicit_slider", self.implicit_slider)

    def steady_window(self, system: BladedDiskSystem, y0, save_ts, *, rtol, atol, max_steps,
                      save_rows=(0, 1)) -> SteadyWindow:
        """Integrate from `y0` at t = 0 through the transient to `save_ts[0]` and over the
        window to `save_ts[-1]`, saving the state rows `save_rows` at `save_ts`."""
        save_ts = jnp.asarray(save_ts, jnp.asarray(y0).dtype)
        sol = integrate_stats(
            system, y0, 0.0, save_ts[-1], save_ts, rtol=rtol, atol=atol, max_steps=max_steps,
            implicit_slider=self.implicit_slider, newton_iterations=self.newton_iterations,
            save_rows=save_rows, transient_end=save_ts[0], transient_rtol=self.transient_rtol,
            transient_atol=atol * (self.transient_rtol / rtol))
        return SteadyWindow(sol.ys, sol.status, sol.num_accepted, sol.num_steps, sol.y_final)

    def working_bytes(self, n_blades, options):
        return stepper_bytes(n_blades)

    def default_tolerances(self):
        # Window tolerances of the default laws (slip velocity 2e-5 m/s): at 1e-3 the 1.3 mm
        # crack's small harmonics missed the accuracy criterion 3.6x; 3e-4 (with the transient
        # at 1e-3) meets it at 0.36 of the allowance (5e-4: 0.83; docs/regularisation.md).
        return 3e-4, 3e-7

    def window(self, system, y0, ts, period, options):
        out = self.steady_window(system, y0, ts, rtol=options.rtol, atol=options.atol,
                                 max_steps=options.max_steps)
        # The window ends on a whole period: its end state is a warm start's start.
        return Window(out.ys, out.status, out.num_accepted, out.y_final,
                      steadiness(out.ys[:, 1], options.window_periods),
                      *(jnp.full((), jnp.nan, out.ys.dtype),) * 2,
                      jnp.asarray(options.rtol, out.ys.dtype))
