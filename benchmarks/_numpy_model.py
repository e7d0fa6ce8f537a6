"""The bladejax regularised model in plain numpy (for scipy) and in numba (a compiled DP5 loop).

Both implement exactly `bladejax.equations_of_motion` with the default laws (MODEL.md §6):
state (5, N) rows x_t, x_b, v_t, v_b, w; tenon friction μN·tanh(v/v_s); gap softplus
k_g·s·logaddexp(u/s, 0); Jenkins shroud slider ẇ = min(|P/P_l|, 1)^n·½(ḋ + |ḋ|·sgn P),
P = k_s(d − w) (the cap at 1 as in JenkinsElement since commit 8957ff1); cosine breathing
k(t) = k_i − ½(k_i − k_c)(1 − cos(ωt + φ_i)).

Per-case parameters come from `bladejax.assemble` (so every baseline integrates the very same
numbers) and are packed into one float64 row per case (`pack`), which the numba kernel reads.
"""

import math

import numba
import numpy as np

# Layout of a packed parameter row: scalars first, then four blocks of N per-blade values.
SCALARS = ("tenon_mass", "tenon_damping", "tenon_stiffness", "coupling_stiffness", "gap",
           "tenon_limit", "shroud_stiffness", "shroud_limit", "blade_mass", "blade_damping",
           "force_amplitude", "frequency", "slip_velocity", "smoothing", "exponent")
(I_MT, I_CT, I_KT, I_KG, I_GAP, I_LT, I_KS, I_LS, I_MB, I_CB, I_F0, I_OM, I_VS, I_SM,
 I_EX) = range(len(SCALARS))
NS = len(SCALARS)

# Standard case of issue 5.
N_TRANSIENT = 50  # periods of transient
N_WINDOW = 16  # periods in the window
SAMPLES_PER_PERIOD = 256
HARMONICS = (1, 2, 3, 4, 5)


def standard_times(period, n_transient=N_TRANSIENT, n_window=N_WINDOW,
                   samples_per_period=SAMPLES_PER_PERIOD):
    """Save times of the standard case: 50T + arange(4096)·T/256 (s)."""
    m = n_window * samples_per_period
    return n_transient * period + np.arange(m) * (period / samples_per_period)


def features_from_xb(xb, n_window=N_WINDOW):
    """1x…5x amplitudes of every blade: xb (..., M, N) -> (..., N, 5) (m), for a window of
    `n_window` whole periods: the library's public `bladejax.harmonics` applied to a baseline's
    x_b (the feature definition is not what a baseline is compared on)."""
    import bladejax

    xb = np.moveaxis(np.asarray(xb), -2, 0)  # time first, as bladejax.harmonics takes it
    return np.asarray(bladejax.harmonics(xb, n_window))


def check_features(feat, ref, rel=1e-3, rel_1x=1e-5):
    """Accuracy criterion of issue 5, per blade and harmonic: |a − a_ref| ≤ max(rel·|a_ref|,
    rel_1x·a_ref,1x(blade)). Returns (ok: bool, worst ratio error/allowed)."""
    feat, ref = np.asarray(feat), np.asarray(ref)
    allowed = np.maximum(rel * np.abs(ref), rel_1x * np.abs(ref[..., :1]))
    ratio = np.abs(feat - ref) / allowed
    return bool(np.all(ratio <= 1.0)), float(np.max(ratio))


def system_arrays(system):
    """The fields of a (possibly batched) BladedDiskSystem as numpy arrays, keyed by name."""
    names = SCALARS[:12] + ("blade_stiffness", "open_stiffness", "cos_phase", "sin_phase")
    out = {name: np.asarray(getattr(system, name), dtype=np.float64)
           for name in names if name not in ("slip_velocity", "smoothing", "exponent")}
    # The laws' values are inputs of the library's programs, so a vmapped assemble batches them
    # too (one per case, all equal here): kept as arrays and broadcast like the other scalars.
    out["slip_velocity"] = np.asarray(system.tenon_law.slip_velocity, dtype=np.float64)
    out["smoothing"] = np.asarray(system.gap_law.smoothing, dtype=np.float64)
    out["exponent"] = np.asarray(system.shroud_law.exponent, dtype=np.float64)
    return out


def pack(system):
    """Packed parameter rows (cases, NS + 4N) of a batched BladedDiskSystem (leading case axis)."""
    a = system_arrays(system)
    k = np.atleast_2d(a["blade_stiffness"])
    b, n = k.shape
    rows = np.empty((b, NS + 4 * n))
    for i, name in enumerate(SCALARS):
        rows[:, i] = np.broadcast_to(a[name], (b,))
    for j, name in enumerate(("blade_stiffness", "open_stiffness", "cos_phase", "sin_phase")):
        rows[:, NS + j * n:NS + (j + 1) * n] = np.broadcast_to(a[name], (b, n))
    return rows


def cases(seeds, disk=None, crack=None):
    """Assemble the standard cracked disk for each mistuning seed: (batched system, packed rows)."""
    import jax
    import jax.numpy as jnp

    import bladejax

    disk = bladejax.Disk() if disk is None else disk
    crack = bladejax.Crack(blade=0, depth=1.3e-3, location=0.065) if crack is None else crack
    system = jax.vmap(lambda s: bladejax.assemble(disk, crack, s))(jnp.asarray(seeds))
    return system, pack(system)


# ----------------------------------------------------------------------------------------------
# numpy right-hand side (scipy baselines)


def make_rhs(row):
    """A numpy `f(t, y_flat)` of one case for scipy.integrate.solve_ivp (y flattened from (5,N))."""
    n = (row.size - NS) // 4
    mt, ct, kt, kg, gap, lt, ks, ls, mb, cb, f0, om, vs, sm, ex = row[:NS]
    ki, kc, cph, sph = (row[NS + j * n:NS + (j + 1) * n] for j in range(4))

    def rhs(t, y):
        xt, xb, vt, vb, w = y.reshape(5, n)
        wt = om * t
        cos_force = math.cos(wt) * cph - math.sin(wt) * sph
        bending = xb - xt
        k = ki - 0.5 * (ki - kc) * (1.0 - cos_force)
        trunk = k * bending + cb * (vb - vt)
        gap_left = kg * sm * np.logaddexp((np.roll(xt, 1) - xt - gap) / sm, 0.0)
        gap_right = np.roll(gap_left, -1)
        friction = lt * np.tanh(vt / vs)
        d = xb - np.roll(xb, -1)
        d_dot = vb - np.roll(vb, -1)
        p = ks * (d - w)
        # |P/μN| capped at 1 (as JenkinsElement: an overshooting trial step cannot explode).
        w_dot = np.minimum(np.abs(p / ls), 1.0) ** ex * 0.5 * (d_dot + np.abs(d_dot) * np.sign(p))
        tenon_acc = (trunk - (ct * vt + kt * xt) + gap_left - gap_right - friction) / mt
        blade_acc = (f0 * cos_force - trunk - p + np.roll(p, 1)) / mb
        return np.concatenate([vt, vb, tenon_acc, blade_acc, w_dot])

    return rhs


def solve_scipy(row, save_ts, method="RK45", rtol=1e-6, atol=1e-9):
    """One case with scipy.integrate.solve_ivp from rest: (x_b at save_ts (M,N), nfev, nsteps)."""
    from scipy.integrate import solve_ivp

    n = (row.size - NS) // 4
    sol = solve_ivp(make_rhs(row), (0.0, float(save_ts[-1])), np.zeros(5 * n), method=method,
                    t_eval=save_ts, rtol=rtol, atol=atol)
    if sol.status != 0:
        raise RuntimeError(sol.message)
    # Number of accepted steps: solve_ivp does not report it; count it from the solver's
    # t history would need dense_output. nfev / stages is the total (accepted + rejected) steps.
    stages = {"RK45": 6, "DOP853": 12, "RK23": 3}.get(method, 1)
    return sol.y.reshape(5, n, -1)[1].T, sol.nfev, sol.nfev / stages


# ----------------------------------------------------------------------------------------------
# numba: Dormand–Prince 5(4) with PI step-size control and 4th-order dense output
#
# Written for speed as a user would (profile in benchmarks/archive/profile_numba.py, LOG.md): the
# right-hand side computes each gap force F_L,i (= F_R,i−1) and each shroud force P_i once, not
# from both sides; tanh is one exp (`_tanh`; libm's tanh spends an expm1, and tanh was 3/4 of the
# right-hand side's time); the Jenkins power |P/μN|^n is a product chain when n is an integer
# (n = 50: 8 multiplications instead of exp·log) and is skipped when the slider cannot move
# (loading rate 0); the softplus skips exp/log1p where they are below float64 round-off
# (|u| > 40); divisions by masses, limits and widths are multiplications by reciprocals taken
# once per case. `fastmath` allows contraction (FMA), reciprocals and reassociation (so that the
# error norm vectorises), not the no-NaN/no-Inf assumptions: non-finite steps are still caught.

FASTMATH = {"contract", "arcp", "reassoc", "nsz"}
SOFTPLUS_CUT = 40.0  # log1p(exp(-40)) = 4e-18: below round-off of max(u, 0) for u > 40, and
# k_g·s·exp(−40) = 1.5e-20 N for u < −40 (the other tenon forces are ≥ 1e-3 N)

# Per-case constants, in the order of `_constants`.
(C_CT, C_KT, C_KGS, C_GAP, C_LT, C_KS, C_ILS, C_CB, C_F0, C_OM, C_IVS, C_ISM, C_IMT, C_IMB,
 C_EX) = range(15)


@numba.njit(fastmath=FASTMATH, cache=True)
def _constants(p, n):
    c = np.empty(15)
    c[C_CT], c[C_KT] = p[I_CT], p[I_KT]
    c[C_KGS] = p[I_KG] * p[I_SM]
    c[C_GAP], c[C_LT], c[C_KS] = p[I_GAP], p[I_LT], p[I_KS]
    c[C_ILS] = 1.0 / p[I_LS]
    c[C_CB], c[C_F0], c[C_OM] = p[I_CB], p[I_F0], p[I_OM]
    c[C_IVS], c[C_ISM] = 1.0 / p[I_VS], 1.0 / p[I_SM]
    c[C_IMT], c[C_IMB] = 1.0 / p[I_MT], 1.0 / p[I_MB]
    c[C_EX] = p[I_EX]
    ki = p[NS:NS + n].copy()
    dk = 0.5 * (p[NS:NS + n] - p[NS + n:NS + 2 * n])  # k(t) = k_i − dk·(1 − cos_force)
    cph = p[NS + 2 * n:NS + 3 * n].copy()
    sph = p[NS + 3 * n:NS + 4 * n].copy()
    return c, ki, dk, cph, sph


@numba.njit(fastmath=FASTMATH, cache=True, inline="always")
def _tanh(x):
    """tanh x = sgn x·(1 − 2/(exp 2|x| + 1)), within 2.3e-16 of math.tanh (absolute; checked by
    archive/profile_numba.py): one exp, where libm's tanh spends an expm1 (2× the time here)."""
    a = abs(x)
    r = 1.0 if a > 19.1 else 1.0 - 2.0 / (math.exp(2.0 * a) + 1.0)  # tanh(19.1) = 1 in float64
    return r if x >= 0.0 else -r


@numba.njit(fastmath=FASTMATH, cache=True, inline="always")
def _ipow(x, m):
    """x**m for an integer m ≥ 0 by repeated squaring."""
    r = 1.0
    while m:
        if m & 1:
            r *= x
        x *= x
        m >>= 1
    return r


@numba.njit(fastmath=FASTMATH, cache=True, inline="always")
def _rhs(t, y, n, c, ki, dk, cph, sph, iex, out, gap_force, shroud):
    kgs, gap, ism, ks = c[C_KGS], c[C_GAP], c[C_ISM], c[C_KS]
    wt = c[C_OM] * t
    cw = math.cos(wt)
    sw = math.sin(wt)
    # Pass 1: F_L,i = k_g·s·softplus((x_t,i−1 − x_t,i − δ)/s) and P_i = k_s(x_b,i − x_b,i+1 − w_i),
    # each once (F_R,i = F_L,i+1; P_i acts on blades i and i+1).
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
    ct, kt, lt, ils, cb, f0 = c[C_CT], c[C_KT], c[C_LT], c[C_ILS], c[C_CB], c[C_F0]
    ivs, imt, imb, ex = c[C_IVS], c[C_IMT], c[C_IMB], c[C_EX]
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
        fr = lt * _tanh(vt * ivs)
        p_i = shroud[i]
        out[i] = vt
        out[n + i] = vb
        out[2 * n + i] = (trunk - (ct * vt + kt * xt) + gap_force[i] - gap_force[ip] - fr) * imt
        out[3 * n + i] = (f0 * cos_force - trunk - p_i + shroud[im]) * imb
        # Jenkins slider: ẇ = min(|P/μN|, 1)^n · ½(ḋ + |ḋ|·sgn P) — the loading rate is ḋ when P
        # and ḋ have one sign, ½ḋ at P = 0, else 0 (then the power is not needed).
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


# Dormand–Prince 5(4) tableau (Hairer, Nørsett & Wanner; dopri5.f), with its dense output.
A21 = 1 / 5
A31, A32 = 3 / 40, 9 / 40
A41, A42, A43 = 44 / 45, -56 / 15, 32 / 9
A51, A52, A53, A54 = 19372 / 6561, -25360 / 2187, 64448 / 6561, -212 / 729
A61, A62, A63, A64, A65 = 9017 / 3168, -355 / 33, 46732 / 5247, 49 / 176, -5103 / 18656
A71, A73, A74, A75, A76 = 35 / 384, 500 / 1113, 125 / 192, -2187 / 6784, 11 / 84
C2, C3, C4, C5 = 1 / 5, 3 / 10, 4 / 5, 8 / 9
E1, E3, E4, E5, E6, E7 = (71 / 57600, -71 / 16695, 71 / 1920, -17253 / 339200, 22 / 525, -1 / 40)
D1, D3, D4 = -12715105075 / 11282082432, 87487479700 / 32700410799, -10690763975 / 1880347072
D5, D6, D7 = 701980252875 / 199316789632, -1453857185 / 822651844, 69997945 / 29380423


@numba.njit(fastmath=FASTMATH, cache=True)
def dopri5_case(p, n, save_ts, rtol, atol, max_steps, out_xb):
    """One case from rest to save_ts[-1]; fills out_xb (M, N) with x_b at save_ts.

    Returns (accepted steps, rejected steps, status: 0 ok, 1 max steps, 2 nonfinite).
    Error norm: RMS of err/(atol + rtol·max(|y0|, |y1|)) over the 5N components. PI control
    (Hairer's dopri5: β = 0.04, exponent 1/5 − 0.75β, safety 0.9, factor clipped to [0.2, 10]).
    """
    dim = 5 * n
    c, ki, dk, cph, sph = _constants(p, n)
    ex = c[C_EX]
    iex = int(ex) if ex == math.floor(ex) and 0.0 <= ex <= 1024.0 else -1
    gap_force = np.empty(n)
    shroud = np.empty(n)
    y = np.zeros(dim)
    y1 = np.empty(dim)
    yt = np.empty(dim)
    k1 = np.empty(dim)
    k2 = np.empty(dim)
    k3 = np.empty(dim)
    k4 = np.empty(dim)
    k5 = np.empty(dim)
    k6 = np.empty(dim)
    k7 = np.empty(dim)
    t = 0.0
    t_end = save_ts[-1]
    m = save_ts.shape[0]
    beta = 0.04
    expo1 = 0.2 - 0.75 * beta
    facold = 1e-4
    h = 1e-6
    _rhs(t, y, n, c, ki, dk, cph, sph, iex, k1, gap_force, shroud)
    accepted = 0
    rejected = 0
    idx = 0
    status = 0
    while t < t_end:
        if accepted + rejected >= max_steps:
            status = 1
            break
        if t + h > t_end:
            h = t_end - t
        for j in range(dim):
            yt[j] = y[j] + h * A21 * k1[j]
        _rhs(t + C2 * h, yt, n, c, ki, dk, cph, sph, iex, k2, gap_force, shroud)
        for j in range(dim):
            yt[j] = y[j] + h * (A31 * k1[j] + A32 * k2[j])
        _rhs(t + C3 * h, yt, n, c, ki, dk, cph, sph, iex, k3, gap_force, shroud)
        for j in range(dim):
            yt[j] = y[j] + h * (A41 * k1[j] + A42 * k2[j] + A43 * k3[j])
        _rhs(t + C4 * h, yt, n, c, ki, dk, cph, sph, iex, k4, gap_force, shroud)
        for j in range(dim):
            yt[j] = y[j] + h * (A51 * k1[j] + A52 * k2[j] + A53 * k3[j] + A54 * k4[j])
        _rhs(t + C5 * h, yt, n, c, ki, dk, cph, sph, iex, k5, gap_force, shroud)
        for j in range(dim):
            yt[j] = y[j] + h * (A61 * k1[j] + A62 * k2[j] + A63 * k3[j] + A64 * k4[j]
                                + A65 * k5[j])
        _rhs(t + h, yt, n, c, ki, dk, cph, sph, iex, k6, gap_force, shroud)
        for j in range(dim):
            y1[j] = y[j] + h * (A71 * k1[j] + A73 * k3[j] + A74 * k4[j] + A75 * k5[j]
                                + A76 * k6[j])
        _rhs(t + h, y1, n, c, ki, dk, cph, sph, iex, k7, gap_force, shroud)
        err = 0.0
        for j in range(dim):
            e = h * (E1 * k1[j] + E3 * k3[j] + E4 * k4[j] + E5 * k5[j] + E6 * k6[j]
                     + E7 * k7[j])
            sc = atol + rtol * max(abs(y[j]), abs(y1[j]))
            err += (e / sc) ** 2
        err = math.sqrt(err / dim)
        if not math.isfinite(err):
            if h < 1e-14:
                status = 2
                break
            h *= 0.2
            rejected += 1
            continue
        fac11 = err**expo1
        fac = fac11 / facold**beta
        fac = min(5.0, max(0.1, fac / 0.9))  # h_new = h / fac, i.e. factor in [0.2, 10]
        if err <= 1.0:
            facold = max(err, 1e-4)
            t_new = t + h
            # Dense output for every save point in (t, t_new] (first one may equal t = 0).
            while idx < m and save_ts[idx] <= t_new:
                theta = (save_ts[idx] - t) / h
                th1 = 1.0 - theta
                for i in range(n):
                    j = n + i
                    ydiff = y1[j] - y[j]
                    bspl = h * k1[j] - ydiff
                    r5 = h * (D1 * k1[j] + D3 * k3[j] + D4 * k4[j] + D5 * k5[j] + D6 * k6[j]
                              + D7 * k7[j])
                    out_xb[idx, i] = y[j] + theta * (ydiff + th1 * (
                        bspl + theta * (ydiff - h * k7[j] - bspl + th1 * r5)))
                idx += 1
            for j in range(dim):
                y[j] = y1[j]
                k1[j] = k7[j]
            t = t_new
            accepted += 1
            h = h / fac
        else:
            h = h / min(5.0, fac11 / 0.9)
            rejected += 1
    return accepted, rejected, status


@numba.njit(fastmath=FASTMATH, parallel=True, cache=True)
def dopri5_batch(params, n, save_ts, rtol, atol, max_steps):
    """Every case (one per prange iteration): x_b at save_ts (B, M, N), steps (B, 3)."""
    b = params.shape[0]
    xb = np.zeros((b, save_ts.shape[0], n))
    stats = np.zeros((b, 3), dtype=np.int64)
    for c in numba.prange(b):
        acc, rej, st = dopri5_case(params[c], n, save_ts, rtol, atol, max_steps, xb[c])
        stats[c, 0] = acc
        stats[c, 1] = rej
        stats[c, 2] = st
    return xb, stats


def solve_numba(params, save_ts, rtol=1e-6, atol=1e-9, max_steps=10_000_000,
                n_window=N_WINDOW):
    """Numba DP5 over a batch: (x_b (B,M,N), None, accepted (B,), rejected (B,), status (B,)).

    The second entry (once the features) is None: the features are `features_from_xb(x_b)`,
    outside the timed solve (they compile a jax FFT per shape)."""
    del n_window
    params = np.ascontiguousarray(params, dtype=np.float64)
    n = (params.shape[1] - NS) // 4
    xb, stats = dopri5_batch(params, n, np.asarray(save_ts, dtype=np.float64), rtol, atol,
                             max_steps)
    return xb, None, stats[:, 0], stats[:, 1], stats[:, 2]
