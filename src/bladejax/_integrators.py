"""A per-case IMEX integrator for the disk's equations of motion (MODEL.md §5–6).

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
control. The friction Newton is safeguarded by the bracket that |F_t| ≤ μN gives. Output at
`save_ts` is by cubic Hermite interpolation over each step (at most `saves_per_step` save points
per step), written in place also under vmap (equinox's buffered while loop).

Use (`IMEX.steady_window`, the library's default solve): for steady-state features, integrate
the transient at a looser tolerance (rtol 1e-3) and the window at the features' tolerance (rtol
3e-4) in one loop; with the default laws ≈ 140k steps for the standard case, where an explicit
method is limited by the friction's stiffness to millions (benchmarks/RESULTS.md,
docs/regularisation.md).

`integrate` is pure, jittable and vmappable over `system`, `y0` and the times.
"""

from typing import NamedTuple

import diffrax as dfx
import equinox as eqx
import equinox.internal as eqxi
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float, Int

from ._dynamics import BladedDiskSystem, explicit_rhs, implicit_rhs, shroud_kinematics
from ._validate import boolean, host_bool, host_float, host_int, integer, real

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
    a reduction may depend on how XLA lays out the batch)."""
    sq = x * x
    acc = sq[0]
    for r in range(1, sq.shape[0]):
        acc = acc + sq[r]
    while acc.shape[0] > 1:
        half = acc.shape[0] // 2
        folded = acc[:half] + acc[half:2 * half]
        acc = folded if acc.shape[0] % 2 == 0 else jnp.concatenate([folded, acc[2 * half:]])
    return jnp.sqrt(acc[0] / x.size)


def integrate_stats(system: BladedDiskSystem, y0, t0, t_end, save_ts, *, rtol, atol,
                    max_steps, dt0=None, dtmax=None, tableau: ARKTableau = KENCARP4,
                    implicit_slider: bool = True, newton_iterations: int = 4,
                    save_rows=None, saves_per_step: int = 2, pcoeff: float = 0.4,
                    icoeff: float = 0.3, safety: float = 0.9, factormin: float = 0.2,
                    factormax: float = 10.0, transient_end=None, transient_rtol=None,
                    transient_atol=None) -> Solution:
    """`integrate` with its statistics (see there); returns a `Solution`."""
    y0 = jnp.asarray(y0)
    dtype = y0.dtype
    t0 = jnp.asarray(t0, dtype)
    t_end = jnp.asarray(t_end, dtype)
    save_ts = jnp.asarray(save_ts, dtype)
    rows = tuple(range(y0.shape[0])) if save_rows is None else tuple(save_rows)
    rows_idx = np.asarray(rows)
    n_save = save_ts.shape[0]
    # Tolerances: (rtol_t, atol_t) before `transient_end`, (rtol_w, atol_w) from then on.
    atol_w = jnp.broadcast_to(jnp.asarray(atol, dtype), y0.shape)
    rtol_w = jnp.broadcast_to(jnp.asarray(rtol, dtype), y0.shape)
    if transient_end is None:
        transient_end, transient_rtol, transient_atol = t0, rtol, atol
    t_switch = jnp.asarray(transient_end, dtype)
    atol_t = jnp.broadcast_to(jnp.asarray(transient_atol, dtype), y0.shape)
    rtol_t = jnp.broadcast_to(jnp.asarray(transient_rtol, dtype), y0.shape)
    atol = jnp.where(t0 < t_switch, atol_t, atol_w)
    rtol = jnp.where(t0 < t_switch, rtol_t, rtol_w)
    tab = tableau
    s = len(tab.b)
    ae, ai = np.asarray(tab.a_explicit), np.asarray(tab.a_implicit)
    b, be, c = np.asarray(tab.b), np.asarray(tab.b_error), np.asarray(tab.c)
    k_exp = tab.order  # local error of the embedded (order − 1) solution ~ h^order
    beta1, beta2 = (pcoeff + icoeff) / k_exp, pcoeff / k_exp

    fe = lambda t, y: explicit_rhs(t, y, system, implicit_slider)  # noqa: E731
    # Only the stiff rows of f_I are carried (the others are zero): v_t, and w if implicit.
    stiff = (VT, W) if implicit_slider else (VT,)
    fi = lambda y: implicit_rhs(None, y, system, implicit_slider)[np.asarray(stiff)]  # noqa: E731

    def add_rows(a, rows_val):  # a (5, N) + the stiff rows
        for r, row in enumerate(stiff):
            a = a.at[row].add(rows_val[r])
        return a

    def scale(ya, yb, atol=atol, rtol=rtol):
        return atol + rtol * jnp.maximum(jnp.abs(ya), jnp.abs(yb))

    fe0, fi0 = fe(t0, y0), fi(y0)
    if dt0 is None:
        # Hairer, Nørsett & Wanner's starting step (Solving ODEs I, II.4), one extra evaluation.
        f0 = add_rows(fe0, fi0)
        sc = scale(y0, y0)
        d0, d1 = _rms(y0 / sc), _rms(f0 / sc)
        h0 = jnp.where((d0 < 1e-5) | (d1 < 1e-5), 1e-6, 0.01 * d0 / d1)
        y1 = y0 + h0 * f0
        f1 = add_rows(fe(t0 + h0, y1), fi(y1))
        d2 = _rms((f1 - f0) / sc) / h0
        h1 = jnp.where(jnp.maximum(d1, d2) <= 1e-15, jnp.maximum(1e-6, h0 * 1e-3),
                       (0.01 / jnp.maximum(d1, d2)) ** (1.0 / (tab.order + 1)))
        dt0 = jnp.minimum(100 * h0, h1)
    dt0 = jnp.asarray(dt0, dtype)
    dt0 = jnp.minimum(jnp.where(jnp.isfinite(dt0) & (dt0 > 0), dt0, 1e-6), t_end - t0)
    hmax = (t_end - t0) if dtmax is None else jnp.asarray(dtmax, dtype)

    # Save points at or before t0 take y0; `idx` is the first save point still to come.
    before = save_ts <= t0
    # Unwritten save points stay NaN, so one the loop never reached cannot pass as a number.
    ys = jnp.where(before[:, None, None], y0[rows_idx][None], jnp.full((), jnp.nan, dtype))
    ys = jnp.broadcast_to(ys, (n_save, len(rows)) + y0.shape[1:])
    idx0 = jnp.sum(before).astype(jnp.int32)
    K = saves_per_step

    def step(carry):
        (t, h, y, fe_n, fi_n, err_prev, idx, ys, n_steps, n_acc, status) = carry
        # At most K save points per step: t + h ≤ save_ts[idx + K − 1].
        cap_idx = idx + K - 1
        cap = save_ts[jnp.minimum(cap_idx, n_save - 1)] - t
        h_proposed = h
        h = jnp.where(cap_idx < n_save, jnp.minimum(h, cap), h)
        in_transient = t < t_switch
        atol = jnp.where(in_transient, atol_t, atol_w)
        rtol = jnp.where(in_transient, rtol_t, rtol_w)
        land = in_transient & (t + h >= t_switch)
        h = jnp.where(land, t_switch - t, h)
        last = t + h >= t_end
        h = jnp.where(last, t_end - t, h)
        hg = h * tab.gamma
        ke, ki = [fe_n], [fi_n]
        newton_err = jnp.zeros((), dtype)
        for i in range(1, s):
            base = y  # the explicit rows of the stage
            base_s = y[np.asarray(stiff)]  # the known part of the stiff rows
            for j in range(i):
                if ae[i, j] != 0.0:
                    base = base + (h * ae[i, j]) * ke[j]
                    base_s = base_s + (h * ae[i, j]) * ke[j][np.asarray(stiff)]
                if ai[i, j] != 0.0:
                    base_s = base_s + (h * ai[i, j]) * ki[j]
            guess = base_s + hg * ki[i - 1]
            v, dv = _newton_friction(base_s[0], guess[0], hg, system, newton_iterations)
            stage = base.at[VT].set(v)
            newton_err = jnp.maximum(newton_err, jnp.max(
                jnp.abs(dv) / (atol[VT] + rtol[VT] * jnp.abs(v))))
            solved = [v]
            if implicit_slider:
                w, dw = _newton_slider(stage, base_s[1], guess[1], hg, system, newton_iterations)
                stage = stage.at[W].set(w)
                newton_err = jnp.maximum(newton_err, jnp.max(
                    jnp.abs(dw) / (atol[W] + rtol[W] * jnp.abs(w))))
                solved.append(w)
            ki.append((jnp.stack(solved) - base_s) / hg)  # = f_I(stage) at the solution
            ke.append(fe(t + c[i] * h, stage))
        y_new, y_err = y, jnp.zeros_like(y)
        y_new_s, y_err_s = jnp.zeros_like(ki[0]), jnp.zeros_like(ki[0])
        for j in range(s):
            if b[j] != 0.0:
                y_new = y_new + (h * b[j]) * ke[j]
                y_new_s = y_new_s + (h * b[j]) * ki[j]
            if be[j] != 0.0:
                y_err = y_err + (h * be[j]) * ke[j]
                y_err_s = y_err_s + (h * be[j]) * ki[j]
        y_new = add_rows(y_new, y_new_s)
        y_err = add_rows(y_err, y_err_s)
        err = _rms(y_err / scale(y, y_new, atol, rtol))
        finite = jnp.isfinite(err) & jnp.all(jnp.isfinite(y_new)) & jnp.isfinite(newton_err)
        accept = finite & (err <= 1.0) & (newton_err <= 1.0)
        t_new = jnp.where(last, t_end, jnp.where(land, t_switch, t + h))
        fe_new, fi_new = fe(t_new, y_new), fi(y_new)

        # PI control (Gustafsson; as diffrax.PIDController): h·safety·err^−β1·err_prev^β2.
        safe_err = jnp.where(finite, jnp.maximum(err, newton_err), jnp.inf)
        inv = 1.0 / jnp.maximum(safe_err, 1e-10)
        factor_ok = safety * inv**beta1 * err_prev**beta2
        factor_rej = safety * inv ** (1.0 / k_exp)
        factor = jnp.where(accept, factor_ok, jnp.minimum(factor_rej, 0.9))
        factor = jnp.where(finite, jnp.clip(factor, factormin, factormax), factormin)
        # After a step shortened to land on a save point, do not shrink below the proposal.
        h_next = jnp.where(accept & (h < h_proposed), jnp.maximum(h * factor, h_proposed),
                           h * factor)
        h_next = jnp.minimum(h_next, hmax)

        # Cubic Hermite output for the save points in (t, t_new].
        f_a = add_rows(fe_n, fi_n)[rows_idx]
        f_b = add_rows(fe_new, fi_new)[rows_idx]
        y_a, y_b = y[rows_idx], y_new[rows_idx]

        # The save points of this step are idx, idx + 1, ... counted from the step's first one
        # (counting from an idx already advanced would skip every second point and leave the
        # last one unwritten).
        n_due = jnp.zeros_like(idx)
        for k in range(K):
            j = idx + k
            due = accept & (j < n_save) & (save_ts[jnp.minimum(j, n_save - 1)] <= t_new)
            th = (save_ts[jnp.minimum(j, n_save - 1)] - t) / h
            th2, th3 = th * th, th * th * th
            val = ((2 * th3 - 3 * th2 + 1) * y_a + (th3 - 2 * th2 + th) * h * f_a
                   + (3 * th2 - 2 * th3) * y_b + (th3 - th2) * h * f_b)
            ys = ys.at[jnp.minimum(j, n_save - 1)].set(val, pred=due)
            n_due = n_due + due.astype(idx.dtype)
        idx = idx + n_due

        h_tiny = (h <= 1e-14 * jnp.maximum(jnp.abs(t), 1.0)) | ~jnp.isfinite(h)
        status = jnp.where(~finite & h_tiny, 2, status)
        sel = lambda a_new, a_old: jnp.where(accept, a_new, a_old)  # noqa: E731
        return (sel(t_new, t), h_next, sel(y_new, y), sel(fe_new, fe_n), sel(fi_new, fi_n),
                sel(jnp.maximum(safe_err, 1e-4), err_prev), idx, ys, n_steps + 1,
                n_acc + accept.astype(n_acc.dtype), status)

    def cond(carry):
        t, n_steps, status = carry[0], carry[8], carry[10]
        return (t < t_end) & (n_steps < max_steps) & (status == 0)

    carry = (t0, dt0, y0, fe0, fi0, jnp.ones((), dtype), idx0, ys, jnp.asarray(0),
             jnp.asarray(0), jnp.asarray(0))
    # equinox's while loop makes the writes to `ys` in place, also under vmap (a plain
    # lax.while_loop copies the whole output buffer on every step once batched).
    (t, _, y, _, _, _, idx, ys, n_steps, n_acc, status) = eqxi.while_loop(
        cond, step, carry, buffers=lambda carry: carry[7], kind="lax")
    status = jnp.where((status == 0) & (t < t_end), 1, status)
    # Reaching t_end with a save point unwritten is a defect of the loop, never a result.
    status = jnp.where((status == 0) & (idx < n_save), 4, status)
    return Solution(ys, y, n_steps, status, n_acc, n_steps - n_acc)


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
    - `**options`: `tableau` (KENCARP4, the only one), `implicit_slider` (True),
      `newton_iterations` (4), `save_rows` (rows of the state to save; default all five, e.g.
      `(1,)` for x_b alone, which makes `ys` (M, 1, N)), `saves_per_step` (2; steps are cut
      to end on a save point rather than pass more), `dt0` (default: Hairer's starting step),
      `dtmax`, and the PI controller's `pcoeff` (0.4), `icoeff` (0.3), `safety` (0.9),
      `factormin` (0.2), `factormax` (10); `transient_end` (s), `transient_rtol`,
      `transient_atol`: other tolerances before `transient_end`, where a step then ends
      exactly (default: none).

    **Returns:** `(ys, y_final, num_steps, status)`: the state at `save_ts` (M, 5, N); the state
    at the end (5, N); the number of steps taken (accepted plus rejected, as diffrax's
    `num_steps`); a status code, 0 success, 1 `max_steps` reached, 2 non-finite values,
    4 a save point left unwritten (a defect of the loop; those samples are NaN).
    """
    sol = integrate_stats(system, y0, t0, t_end, save_ts, rtol=rtol, atol=atol,
                          max_steps=max_steps, **options)
    return sol.ys, sol.y_final, sol.num_steps, sol.status


class SteadyWindow(NamedTuple):
    """Output of `IMEX.steady_window`: states at the save times (M, rows, N), status (0 ok,
    1 max_steps, 2 non-finite), accepted steps, attempted steps (accepted + rejected)."""

    ys: Array
    status: Array
    num_accepted: Array
    num_steps: Array


class IMEX(eqx.Module):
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

    **Arguments** (all static):

    - `transient_rtol`: relative tolerance of the transient, in (0, 1). Default 1e-3.
    - `newton_iterations`: Newton iterations per implicit stage (≥ 1); a step whose last
      correction exceeds the tolerance is rejected, so too few cost steps, not accuracy.
    - `implicit_slider`: treat the shroud slider rate implicitly too (the tenon friction
      always is).
    """

    # Converters: numpy scalars become Python numbers (hashable static fields, one repr in
    # every checkpoint fingerprint); other types are left for __check_init__ to refuse.
    transient_rtol: float = eqx.field(default=1e-3, static=True, converter=host_float)
    newton_iterations: int = eqx.field(default=3, static=True, converter=host_int)
    implicit_slider: bool = eqx.field(default=False, static=True, converter=host_bool)

    def __check_init__(self):
        real("IMEX.transient_rtol", self.transient_rtol, low=0.0, high=1.0, low_open=True,
             high_open=True)
        integer("IMEX.newton_iterations", self.newton_iterations, low=1)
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
        return SteadyWindow(sol.ys, sol.status, sol.num_accepted, sol.num_steps)
