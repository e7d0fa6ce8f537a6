"""A numba port of the library's KenCarp4 IMEX loop: the strongest baseline for the stiff model.

With the default contact laws (tenon slip velocity 2e-5 m/s, Jenkins exponent 400) a sticking
tenon's friction is a damper of rate μN/(v_s·m_t) ≈ 2e7 1/s, so the explicit Dormand–Prince
loop of `_numpy_model.py` is stability-limited to millions of steps per case. A numba user
facing a stiff problem would write an IMEX method; this is the library's own
(`bladejax._solvers._integrators.integrate_stats` as `bladejax.IMEX().steady_window` calls it, read
from there, not imported, but for its tableau): the additive Kennedy–Carpenter ARK4(3)6L[2]SA
tableau (`_integrators.KENCARP4`, diffrax's `KenCarp4`), the tenon friction −F_t(v_t)/m_t implicit (a
scalar Newton per tenon and stage, safeguarded by the bracket |F_t| ≤ μN, a fixed number of
iterations, the step rejected if the last correction exceeds the tolerance), everything else
explicit (the shroud slider too: the library's default `implicit_slider=False`), PI control
(pcoeff 0.4, icoeff 0.3, safety 0.9, factor in [0.2, 10], error order 4), Hairer's starting
step, the RMS norm of err/(atol + rtol·max(|y_n|, |y_n+1|)), FSAL, cubic Hermite output with
at most 2 save points per step, and the transient/window tolerance switch at save_ts[0].

Written as the explicit kernel (LOG.md 2026-12-17): nopython, `_numpy_model.FASTMATH`
(no nnan/ninf, so a non-finite step is still caught), the one-exp tanh, every gap and shroud
force once, no allocation in the step loop, one case per `prange` iteration. Differences from
the jax loop that change no result: f_E and f_I at the new state are evaluated only for an
accepted step (jax's branch-free loop evaluates them on every attempt), and only x_b is
interpolated (its derivative is the state's v_b row, so the Hermite needs no f).
"""

import math

import numba
import numpy as np

import _numpy_model as nm
from bladejax._solvers._integrators import KENCARP4
from _numpy_model import (C_CB, C_CT, C_EX, C_F0, C_GAP, C_ILS, C_IMB, C_IMT, C_ISM, C_IVS,
                          C_KGS, C_KS, C_KT, C_LT, C_OM, FASTMATH, NS, SOFTPLUS_CUT, _constants,
                          _ipow, _tanh)


def _kencarp4():
    """(a_explicit, a_implicit, b, b_error, c, γ) of diffrax's KenCarp4 as float64 arrays: the
    tableau the library integrates with (`_integrators.KENCARP4`, read from diffrax), so both
    loops take the same steps; the first stage is explicit."""
    t = KENCARP4
    return (np.asarray(t.a_explicit, float), np.asarray(t.a_implicit, float),
            np.asarray(t.b, float), np.asarray(t.b_error, float), np.asarray(t.c, float),
            float(t.gamma))


# Module globals: numba freezes them into the kernel as constants.
AE, AI, B, BE, CN, GAMMA = _kencarp4()
S = B.shape[0]
ORDER = 4  # of the solution; the embedded one is 3, so the local error ~ h^4 (k_exp)
PCOEFF, ICOEFF, SAFETY, FACTORMIN, FACTORMAX = 0.4, 0.3, 0.9, 0.2, 10.0
BETA1, BETA2 = (PCOEFF + ICOEFF) / ORDER, PCOEFF / ORDER
SAVES_PER_STEP = 2
TRANSIENT_RTOL = 1e-3  # bladejax.IMEX() defaults
NEWTON_ITERATIONS = 3
WINDOW_RTOL, WINDOW_ATOL = 3e-4, 3e-7  # bladejax.SolveOptions() defaults for IMEX


@numba.njit(fastmath=FASTMATH, cache=True, inline="always")
def _rhs_explicit(t, y, n, c, ki, dk, cph, sph, iex, out, gap_force, shroud):
    """f_E: `_numpy_model._rhs` without the tenon friction (the one stiff term). A copy rather
    than a call of `_rhs` with μN = 0, which would still pay the tanh (the costliest part of a
    right-hand side); archive/check_numba_imex.py checks f_E + f_I against `_rhs`."""
    kgs, gap, ism, ks = c[C_KGS], c[C_GAP], c[C_ISM], c[C_KS]
    wt = c[C_OM] * t
    cw = math.cos(wt)
    sw = math.sin(wt)
    for i in range(n):
        im = i - 1 if i > 0 else n - 1
        ip = i + 1 if i < n - 1 else 0
        u = (y[im] - y[i] - gap) * ism
        if u > SOFTPLUS_CUT:
            gap_force[i] = kgs * u
        elif u < -SOFTPLUS_CUT:
            gap_force[i] = 0.0
        else:
            gap_force[i] = kgs * (max(u, 0.0) + math.log1p(math.exp(-abs(u))))
        shroud[i] = ks * (y[n + i] - y[n + ip] - y[4 * n + i])
    ct, kt, cb, f0 = c[C_CT], c[C_KT], c[C_CB], c[C_F0]
    ils, imt, imb, ex = c[C_ILS], c[C_IMT], c[C_IMB], c[C_EX]
    for i in range(n):
        im = i - 1 if i > 0 else n - 1
        ip = i + 1 if i < n - 1 else 0
        xt = y[i]
        xb = y[n + i]
        vt = y[2 * n + i]
        vb = y[3 * n + i]
        cos_force = cw * cph[i] - sw * sph[i]
        k = ki[i] - dk[i] * (1.0 - cos_force)
        trunk = k * (xb - xt) + cb * (vb - vt)
        p_i = shroud[i]
        out[i] = vt
        out[n + i] = vb
        out[2 * n + i] = (trunk - (ct * vt + kt * xt) + gap_force[i] - gap_force[ip]) * imt
        out[3 * n + i] = (f0 * cos_force - trunk - p_i + shroud[im]) * imb
        dd = vb - y[3 * n + ip]
        if p_i > 0.0:
            rate = dd if dd > 0.0 else 0.0
        elif p_i < 0.0:
            rate = dd if dd < 0.0 else 0.0
        else:
            rate = 0.5 * dd
        if rate == 0.0:
            out[4 * n + i] = 0.0
        else:
            r = min(abs(p_i) * ils, 1.0)
            out[4 * n + i] = (_ipow(r, iex) if iex >= 0 else r**ex) * rate


@numba.njit(fastmath=FASTMATH, cache=True, inline="always")
def _rhs_implicit(y, n, c, out):
    """f_I in the v_t row (the only nonzero one): −μN·tanh(v_t/v_s)/m_t; out has n entries."""
    lt, ivs, imt = c[C_LT], c[C_IVS], c[C_IMT]
    for i in range(n):
        out[i] = -lt * _tanh(y[2 * n + i] * ivs) * imt


@numba.njit(fastmath=FASTMATH, cache=True)
def imex_case(p, n, save_ts, rtol, atol, transient_rtol, newton_iterations, max_steps, out_xb):
    """One case from rest at t = 0 through the transient (to save_ts[0], at transient_rtol and
    atol·transient_rtol/rtol) and the window (to save_ts[-1], at rtol, atol); fills out_xb
    (M, N) with x_b at save_ts (NaN where never reached).

    Returns (accepted steps, attempted steps, status: 0 ok, 1 max_steps, 2 non-finite,
    4 a save point unwritten), as the library's `integrate_stats`.
    """
    dim = 5 * n
    c, ki, dk, cph, sph = _constants(p, n)
    ex = c[C_EX]
    iex = int(ex) if ex == math.floor(ex) and 0.0 <= ex <= 1024.0 else -1
    lt, ivs, imt = c[C_LT], c[C_IVS], c[C_IMT]
    vt0 = 2 * n  # offset of the v_t row
    gap_force = np.empty(n)
    shroud = np.empty(n)
    y = np.zeros(dim)
    y_new = np.empty(dim)
    stage = np.empty(dim)
    f1 = np.empty(dim)
    fe = np.empty((S, dim))  # f_E at the stages; fe[0] = f_E(y_n) (FSAL)
    fi = np.empty((S, n))  # f_I (v_t row) at the stages
    fe_new = np.empty(dim)
    fi_new = np.empty(n)
    base_s = np.empty(n)
    coef_e = np.empty(S)
    coef_i = np.empty(S)
    m = save_ts.shape[0]
    for k in range(m):
        for i in range(n):
            out_xb[k, i] = np.nan  # a save point the loop never reached cannot pass as data
    t0 = 0.0
    t_end = save_ts[m - 1]
    t_switch = save_ts[0]
    rtol_t, atol_t = transient_rtol, atol * (transient_rtol / rtol)

    _rhs_explicit(t0, y, n, c, ki, dk, cph, sph, iex, fe[0], gap_force, shroud)
    _rhs_implicit(y, n, c, fi[0])

    # Hairer, Nørsett & Wanner's starting step (Solving ODEs I, II.4), at the tolerances of t0.
    rt, at = (rtol_t, atol_t) if t0 < t_switch else (rtol, atol)
    d0 = 0.0
    d1 = 0.0
    for k in range(dim):
        f0k = fe[0, k] + (fi[0, k - vt0] if vt0 <= k < vt0 + n else 0.0)
        sc = at + rt * abs(y[k])
        d0 += (y[k] / sc) ** 2
        d1 += (f0k / sc) ** 2
        stage[k] = f0k  # f(y0), kept for d2
    d0 = math.sqrt(d0 / dim)
    d1 = math.sqrt(d1 / dim)
    h0 = 1e-6 if (d0 < 1e-5 or d1 < 1e-5) else 0.01 * d0 / d1
    for k in range(dim):
        y_new[k] = y[k] + h0 * stage[k]
    _rhs_explicit(t0 + h0, y_new, n, c, ki, dk, cph, sph, iex, f1, gap_force, shroud)
    _rhs_implicit(y_new, n, c, fi_new)
    for i in range(n):
        f1[vt0 + i] += fi_new[i]
    d2 = 0.0
    for k in range(dim):
        sc = at + rt * abs(y[k])
        d2 += ((f1[k] - stage[k]) / sc) ** 2
    d2 = math.sqrt(d2 / dim) / h0
    dmax = max(d1, d2)
    h1 = max(1e-6, h0 * 1e-3) if dmax <= 1e-15 else (0.01 / dmax) ** (1.0 / (ORDER + 1))
    h = min(100.0 * h0, h1)
    if not (math.isfinite(h) and h > 0.0):
        h = 1e-6
    h = min(h, t_end - t0)
    hmax = t_end - t0

    t = t0
    err_prev = 1.0
    idx = 0
    while idx < m and save_ts[idx] <= t0:  # save points at t0 take y0
        for i in range(n):
            out_xb[idx, i] = y[n + i]
        idx += 1
    n_steps = 0
    n_acc = 0
    status = 0
    while t < t_end and n_steps < max_steps and status == 0:
        # At most SAVES_PER_STEP save points per step: t + h ≤ save_ts[idx + K − 1].
        h_proposed = h
        cap_idx = idx + SAVES_PER_STEP - 1
        if cap_idx < m:
            h = min(h, save_ts[cap_idx] - t)
        in_transient = t < t_switch
        rt, at = (rtol_t, atol_t) if in_transient else (rtol, atol)
        land = in_transient and t + h >= t_switch
        if land:
            h = t_switch - t
        last = t + h >= t_end
        if last:
            h = t_end - t
        hg = h * GAMMA
        a = hg * imt  # v = base + hg·(−F_t(v)/m_t) ⇔ v − base + a·F_t(v) = 0
        newton_err = 0.0
        for i in range(1, S):
            for j in range(i):
                coef_e[j] = h * AE[i, j]
                coef_i[j] = h * AI[i, j]
            # Explicit rows of the stage; the v_t row's known part adds the implicit terms.
            for k in range(dim):
                acc = y[k]
                for j in range(i):
                    acc += coef_e[j] * fe[j, k]
                stage[k] = acc
            for q in range(n):
                acc = stage[vt0 + q]
                for j in range(i):
                    acc += coef_i[j] * fi[j, q]
                base_s[q] = acc
            # Per-tenon bracketed Newton (as _newton_friction): |F_t| ≤ μN brackets the root.
            for q in range(n):
                base = base_s[q]
                lo = base - a * lt
                hi = base + a * lt
                v = min(max(base + hg * fi[i - 1, q], lo), hi)
                dv = 0.0
                for _ in range(newton_iterations):
                    th = _tanh(v * ivs)
                    g = v - base + a * (lt * th)
                    if g < 0.0:
                        lo = v
                    if g > 0.0:
                        hi = v
                    v_newton = v - g / (1.0 + a * (lt * ivs * (1.0 - th * th)))
                    v_next = v_newton if lo <= v_newton <= hi else 0.5 * (lo + hi)
                    dv = v_next - v
                    v = v_next
                    # A zero correction is a fixed point: the remaining iterations would
                    # repeat it, so stopping gives the library's fixed count bit for bit
                    # (checked on 10 + 4 periods). Stopping on a small nonzero correction
                    # would not: the last correction enters the PI controller's error.
                    if dv == 0.0:
                        break
                stage[vt0 + q] = v
                newton_err = max(newton_err, abs(dv) / (at + rt * abs(v)))
                fi[i, q] = (v - base) / hg  # = f_I(stage) at the solution
            _rhs_explicit(t + CN[i] * h, stage, n, c, ki, dk, cph, sph, iex, fe[i], gap_force,
                          shroud)
        # Solution and embedded error; the v_t row adds the implicit terms.
        err = 0.0
        all_finite = True
        for k in range(dim):
            yk = y[k]
            dy = 0.0
            ek = 0.0
            for j in range(S):
                dy += B[j] * fe[j, k]
                ek += BE[j] * fe[j, k]
            if vt0 <= k < vt0 + n:
                q = k - vt0
                for j in range(S):
                    dy += B[j] * fi[j, q]
                    ek += BE[j] * fi[j, q]
            yn = yk + h * dy
            y_new[k] = yn
            all_finite = all_finite and math.isfinite(yn)
            sc = at + rt * max(abs(yk), abs(yn))
            err += (h * ek / sc) ** 2
        err = math.sqrt(err / dim)
        finite = math.isfinite(err) and all_finite and math.isfinite(newton_err)
        accept = finite and err <= 1.0 and newton_err <= 1.0
        t_new = t_end if last else (t_switch if land else t + h)

        # PI control (Gustafsson; as diffrax.PIDController): h·safety·err^−β1·err_prev^β2.
        safe_err = max(err, newton_err) if finite else math.inf
        inv = 1.0 / max(safe_err, 1e-10)
        if accept:
            factor = SAFETY * inv**BETA1 * err_prev**BETA2
        else:
            factor = min(SAFETY * inv ** (1.0 / ORDER), 0.9)
        factor = min(max(factor, FACTORMIN), FACTORMAX) if finite else FACTORMIN
        # After a step shortened to land on a save point, do not shrink below the proposal.
        if accept and h < h_proposed:
            h_next = max(h * factor, h_proposed)
        else:
            h_next = h * factor
        h_next = min(h_next, hmax)
        h_tiny = h <= 1e-14 * max(abs(t), 1.0) or not math.isfinite(h)
        if not finite and h_tiny:
            status = 2
        n_steps += 1

        if accept:
            # FSAL: f at the new state is the next step's first stage (only for an accepted
            # step, where the jax loop evaluates it on every attempt).
            _rhs_explicit(t_new, y_new, n, c, ki, dk, cph, sph, iex, fe_new, gap_force, shroud)
            _rhs_implicit(y_new, n, c, fi_new)
            # Cubic Hermite output of x_b for the save points in (t, t_new]; dx_b/dt = v_b.
            for kk in range(SAVES_PER_STEP):
                j = idx + kk
                if j < m and save_ts[j] <= t_new:
                    th = (save_ts[j] - t) / h
                    th2 = th * th
                    th3 = th2 * th
                    h00 = 2.0 * th3 - 3.0 * th2 + 1.0
                    h10 = (th3 - 2.0 * th2 + th) * h
                    h01 = 3.0 * th2 - 2.0 * th3
                    h11 = (th3 - th2) * h
                    for q in range(n):
                        out_xb[j, q] = (h00 * y[n + q] + h10 * y[3 * n + q]
                                        + h01 * y_new[n + q] + h11 * y_new[3 * n + q])
            for kk in range(SAVES_PER_STEP):
                if idx < m and save_ts[idx] <= t_new:
                    idx += 1
            for k in range(dim):
                y[k] = y_new[k]
                fe[0, k] = fe_new[k]
            for q in range(n):
                fi[0, q] = fi_new[q]
            t = t_new
            err_prev = max(safe_err, 1e-4)
            n_acc += 1
        h = h_next
    if status == 0 and t < t_end:
        status = 1
    if status == 0 and idx < m:
        status = 4
    return n_acc, n_steps, status


@numba.njit(fastmath=FASTMATH, parallel=True, cache=True)
def imex_batch(params, n, save_ts, rtol, atol, transient_rtol, newton_iterations, max_steps):
    """Every case (one per prange iteration): x_b at save_ts (B, M, N), (accepted, attempted,
    status) per case (B, 3)."""
    b = params.shape[0]
    xb = np.empty((b, save_ts.shape[0], n))
    stats = np.zeros((b, 3), dtype=np.int64)
    for k in numba.prange(b):
        acc, steps, st = imex_case(params[k], n, save_ts, rtol, atol, transient_rtol,
                                   newton_iterations, max_steps, xb[k])
        stats[k, 0] = acc
        stats[k, 1] = steps
        stats[k, 2] = st
    return xb, stats


def solve_numba_imex(params, save_ts, rtol=WINDOW_RTOL, atol=WINDOW_ATOL,
                     transient_rtol=TRANSIENT_RTOL, newton_iterations=NEWTON_ITERATIONS,
                     max_steps=2_000_000):
    """Numba IMEX over a batch, as `_numpy_model.solve_numba` returns:
    (x_b (B, M, N), None, accepted (B,), rejected (B,), status (B,)).

    save_ts[0] is the end of the transient (the tolerance switch), save_ts[-1] the end; the
    defaults are those of `bladejax.SolveOptions()` with `bladejax.IMEX()`."""
    params = np.ascontiguousarray(params, dtype=np.float64)
    n = (params.shape[1] - NS) // 4
    xb, stats = imex_batch(params, n, np.asarray(save_ts, dtype=np.float64), float(rtol),
                           float(atol), float(transient_rtol), int(newton_iterations),
                           int(max_steps))
    return xb, None, stats[:, 0], stats[:, 1] - stats[:, 0], stats[:, 2]


__all__ = ["imex_case", "imex_batch", "solve_numba_imex", "nm"]
