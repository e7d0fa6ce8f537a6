"""Shared helpers of the physics tests: a plain diffrax integration of the right-hand side, FFT
harmonics over a steady window (MODEL.md §7), exact references (the linear limit's
frequency-domain solve, the harmonic balance of a breathing crack in the linear limit, the crack
flexibility by quadrature) and tip timing written by hand (passage times by brute force, least
squares in numpy).

These helpers use only `bladejax.equations_of_motion`, the mistuned stiffnesses of
`bladejax.assemble`, numpy/scipy and diffrax, so the tests do not depend on the library's own
solve / feature / sensor code.
"""

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

import bladejax

_SOLVERS = {"tsit5": diffrax.Tsit5, "dopri8": diffrax.Dopri8, "dopri5": diffrax.Dopri5}


def count_calls(monkeypatch, owner, name: str) -> dict:
    """Replace `owner.name` by a wrapper that counts its calls (`counts["n"]`) and calls it."""
    real = getattr(owner, name)
    counts = {"n": 0}

    def counting(*args, **kwargs):
        counts["n"] += 1
        return real(*args, **kwargs)

    monkeypatch.setattr(owner, name, counting)
    return counts


def zero_state(system):
    """The disk at rest, shape (5, N)."""
    return jnp.zeros((5, system.n_blades), dtype=system.blade_stiffness.dtype)


def solve(rhs, system, y0, t0, t1, save_ts, rtol=1e-8, atol=1e-12, solver="tsit5",
          max_steps=20_000_000, dt0=1e-6):
    """Pure (jittable, vmappable) diffrax solve of `rhs(t, y, system)`; returns
    (states at `save_ts`, number of accepted steps, diffrax result code)."""
    term = diffrax.ODETerm(lambda t, y, args: rhs(t, y, args))
    sol = diffrax.diffeqsolve(
        term,
        _SOLVERS[solver](),
        t0=t0,
        t1=t1,
        dt0=dt0,
        y0=y0,
        args=system,
        saveat=diffrax.SaveAt(ts=save_ts),
        stepsize_controller=diffrax.PIDController(rtol=rtol, atol=atol),
        max_steps=max_steps,
    )
    return sol.ys, sol.stats["num_steps"], sol.result


_solve_jit = eqx.filter_jit(solve)


def integrate(system, t_end, save_ts, y0=None, *, t0=0.0, rtol=1e-8, atol=1e-12, solver="tsit5",
              max_steps=20_000_000, rhs=None, dt0=1e-6, return_steps=False):
    """Integrate `rhs` (default `bladejax.equations_of_motion`) from `t0` to `t_end`.

    **Arguments:**

    - `system`: a `BladedDiskSystem` (passed as `args`).
    - `t_end`: final time (s).
    - `save_ts`: times (s) at which the state is returned, shape (M,).
    - `y0`: initial state (default: at rest), any pytree the `rhs` accepts.
    - `rtol`, `atol`: PID controller tolerances; `solver`: "tsit5", "dopri5" or "dopri8".
    - `rhs`: right-hand side `rhs(t, y, system)`; default the library's equations of motion.

    **Returns:** the states at `save_ts` (leading axis M); with `return_steps` also the number of
    accepted steps. Raises RuntimeError if the solve did not succeed.
    """
    if rhs is None:
        rhs = bladejax.equations_of_motion
    if y0 is None:
        y0 = zero_state(system)
    dtype = system.blade_stiffness.dtype
    ys, steps, result = _solve_jit(
        rhs, system, y0, jnp.asarray(t0, dtype), jnp.asarray(t_end, dtype),
        jnp.asarray(save_ts, dtype), rtol, atol, solver, max_steps, dt0,
    )
    if result != diffrax.RESULTS.successful:
        raise RuntimeError(f"integration failed: {result}")
    return (ys, int(steps)) if return_steps else ys


def window_times(period, n_transient, n_window, samples_per_period):
    """Uniform sample times of a steady window: `n_window` whole periods starting at the end of
    `n_transient` periods, `samples_per_period` samples each, right end excluded (FFT-ready).

    The window starts at a whole number of periods, so phases of harmonics are those of the
    absolute time (e^{ikωt0} = 1)."""
    m = n_window * samples_per_period
    return n_transient * period + period * np.arange(m) / samples_per_period


def harmonics(signal, n_periods, k):
    """Complex single-sided amplitude of the k-th harmonic of `signal` (last axis: uniform samples
    over exactly `n_periods` excitation periods, right end excluded), via numpy's FFT.

    With x(t) = Σ_k Re(X_k e^{ikω(t − t_start)}), returns X_k (X_0 is the mean). `k` may be an
    int or a sequence (then the harmonics are stacked on a new last axis)."""
    x = np.asarray(signal)
    m = x.shape[-1]
    spectrum = np.fft.rfft(x, axis=-1) / m
    ks = np.atleast_1d(np.asarray(k, dtype=int))
    out = spectrum[..., ks * n_periods]
    out = np.where(ks == 0, out, 2.0 * out)
    return out[..., 0] if np.ndim(k) == 0 else out


def amplitude(signal):
    """Vibration amplitude (max − min)/2 along the last axis (MODEL.md §7)."""
    x = np.asarray(signal)
    return 0.5 * (x.max(axis=-1) - x.min(axis=-1))


def _blade_matrices(disk, seed):
    """(system, ω (rad/s), k_t (N/m), 2×2 mass (kg) and damping (N·s/m) of one blade's tenon and
    trunk) from the closed-form blade mass 33/140·ρWHL and damping 2ζ√(k_r m_b) (MODEL.md §1–2);
    only the mistuned trunk stiffnesses come from the library's assembly (`system`)."""
    import math

    system = bladejax.assemble(disk, None, seed=seed)
    omega = 2 * math.pi * disk.engine_order * disk.rpm / 60
    m_t, c_t, k_t = disk.tenon_mass, disk.tenon_damping, disk.tenon_stiffness
    m_b = 33 / 140 * disk.density * disk.width * disk.thickness * disk.length
    c_b = 2 * disk.damping_ratio * math.sqrt(float(bladejax.rotating_stiffness(disk)) * m_b)
    mass = np.diag([m_t, m_b])
    damping = np.array([[c_t + c_b, -c_b], [-c_b, c_b]])
    return system, omega, k_t, mass, damping


def linear_steady_state(disk, seed):
    """Exact steady response of the linear-limit disk (no tenon friction, open gaps, no shroud,
    no crack): per blade, the complex 1x amplitudes (tenon, trunk) of (−ω²M + iωC + K)X = F,
    shape (N, 2), m. Built from the closed-form blade mass and damping (MODEL.md §1–2), not
    from the library's assembly; only the mistuned trunk stiffnesses are taken from it."""
    system, omega, k_t, mass, damping = _blade_matrices(disk, seed)
    out = []
    for i in range(disk.n_blades):
        k = float(system.blade_stiffness[i])
        stiffness = np.array([[k_t + k, -k], [-k, k]])
        force = np.array([0.0, disk.force_amplitude
                          * np.exp(2j * np.pi * disk.engine_order * i / disk.n_blades)])
        out.append(np.linalg.solve(-omega**2 * mass + 1j * omega * damping + stiffness, force))
    return np.array(out)


LINEAR = dict(tenon_friction=0.0, gap_left=1.0, gap_right=1.0, shroud_stiffness=0.0)

#: The softer contact regularisation of the tests of the numerical machinery (solvers, output,
#: batching, checkpoints, executors, the harmonic balance's algebra): the library's defaults
#: until 2026-12 (tenon slip velocity 1e-3 m/s, Jenkins exponent 50). Its small harmonics are
#: up to 11-22 % from the converged model (docs/regularisation.md), which a test of the machinery
#: does not care about, and it is 50x less stiff, so an explicit reference solve (Dopri8,
#: Tsit5) stays affordable and a solve takes 1/5 of the steps. Tests of the model's features at
#: the defaults use `bladejax.Disk()` itself (test_regularisation.py, test_reproduction.py).
SOFT = dict(tenon_law=bladejax.MacroslipFriction(slip_velocity=1e-3),
            shroud_law=bladejax.JenkinsElement(exponent=50.0))


def crack_flexibility_reference(disk, crack):
    """ΔC = c_θ(a)·l_c² (m/N, MODEL.md §3) by scipy quadrature of Tada's pure-bending F(γ)
    (Tada, Paris & Irwin), written here independently of `bladejax._model._crack`."""
    import math

    from scipy.integrate import quad

    def tada(g):
        g = math.pi * g / 2
        return math.sqrt(math.tan(g) / g) * (0.923 + 0.199 * (1 - math.sin(g)) ** 4) / math.cos(g)

    gamma = crack.depth / disk.thickness
    integral = quad(lambda s: s * tada(s) ** 2 if s > 0 else 0.0, 0.0, gamma, epsabs=0.0,
                    epsrel=1e-13, limit=400)[0]
    c_theta = (72 * math.pi * (1 - disk.poisson_ratio**2)
               / (disk.youngs_modulus * disk.width * disk.thickness**2) * integral)
    return c_theta * crack.location**2


def breathing_steady_state(disk, crack, seed, n_harmonics=12):
    """Exact periodic response of the cracked blade of the linear-limit disk (LINEAR: no tenon
    friction, open gaps, no shroud, so every blade is on its own) under the cosine breathing law
    k(t) = k_i − ½(k_i − k_c)(1 − cos(ωt + φ)), φ = 2πE0·i/N (MODEL.md §3), by harmonic
    balance of the linear time-periodic 2-DOF blade: the harmonics −H … H of
    M ẍ + C ẋ + K(t) x = F(t), coupled through k(t)'s e^{±iωt} terms (a block-tridiagonal
    solve). k_c = 1/(1/k_i + ΔC) with ΔC by `crack_flexibility_reference`; k_i, the mistuned
    trunk stiffness, is taken from the library's assembly.

    **Returns** `(n, X)`: harmonic orders −H … H and X (2H+1, 2) complex, so that
    [x_t, x_b](t) = Σ_n X_n e^{inωt} (m)."""
    import math

    system, omega, k_t, mass, damping = _blade_matrices(disk, seed)
    bending = np.array([[1.0, -1.0], [-1.0, 1.0]])  # k(t) acts on x_b − x_t
    k_i = float(system.blade_stiffness[crack.blade])
    dk = k_i - 1.0 / (1.0 / k_i + crack_flexibility_reference(disk, crack))
    phi = 2 * math.pi * disk.engine_order * crack.blade / disk.n_blades
    k_mean = np.array([[k_t, 0.0], [0.0, 0.0]]) + (k_i - dk / 2) * bending
    orders = np.arange(-n_harmonics, n_harmonics + 1)
    size = 2 * orders.size
    a = np.zeros((size, size), complex)
    f = np.zeros(size, complex)
    for row, n in enumerate(orders):
        block = slice(2 * row, 2 * row + 2)
        a[block, block] = -(n * omega) ** 2 * mass + 1j * n * omega * damping + k_mean
        if row > 0:  # (Δk/4)e^{iφ}·e^{iωt} times X_{n−1} e^{i(n−1)ωt}
            a[block, 2 * row - 2:2 * row] = dk / 4 * np.exp(1j * phi) * bending
        if row < orders.size - 1:
            a[block, 2 * row + 2:2 * row + 4] = dk / 4 * np.exp(-1j * phi) * bending
        if abs(n) == 1:  # f0 cos(ωt + φ) on the trunk
            f[2 * row + 1] = 0.5 * disk.force_amplitude * np.exp(1j * n * phi)
    return orders, np.linalg.solve(a, f).reshape(orders.size, 2)


def tip_timing_passages(n_blades, probes, period, engine_order, t_start, window_periods):
    """Every passage of blade i under probe p, found by brute force: blade i sits at
    2πi/N + Ω·t, Ω = 2π/(E0·T), so it is under θ_p whenever Ω·t = θ_p − 2πi/N + 2πk; keep the
    first window_periods // E0 of them at or after t_start (one per revolution)."""
    omega = 2 * np.pi / (engine_order * period)
    n_rev = window_periods // engine_order
    k = np.arange(-50, 200)
    out = np.empty((n_blades, len(probes), n_rev))
    for i in range(n_blades):
        for p, theta in enumerate(probes):
            t = (theta - 2 * np.pi * i / n_blades + 2 * np.pi * k) / omega
            out[i, p] = np.sort(t[t >= t_start])[:n_rev]
    return out


def harmonics_lstsq(times, values, period, n_harmonics=5):
    """Harmonic amplitudes √(a_h² + b_h²) by numpy least squares on [1, cos hψ, sin hψ]."""
    psi = 2 * np.pi * np.ravel(times) / period
    cols = [np.ones_like(psi)]
    for h in range(1, n_harmonics + 1):
        cols += [np.cos(h * psi), np.sin(h * psi)]
    coef = np.linalg.lstsq(np.stack(cols, axis=1), np.ravel(values), rcond=None)[0]
    return np.hypot(coef[1::2], coef[2::2])


def tip_timing_by_hand(window, period, window_periods, probes, engine_order, t_start,
                       noise=None):
    """What tip-timing probes read from a simulated window, written from the sensor's
    documented model (MODEL.md §7, `_measurement.py`): the window's T-periodic part (the mean
    over its periods) evaluated at each brute-force passage time by trigonometric
    interpolation of its DFT (phase measured from the window's first sample), plus `noise`
    (same shape as the passages) if given. Returns (times, samples), each (blades, probes,
    revolutions)."""
    window = np.asarray(window)
    n_time, n_blades = window.shape
    spp = n_time // window_periods
    times = tip_timing_passages(n_blades, probes, period, engine_order, t_start, window_periods)
    folded = window.reshape(window_periods, spp, n_blades).mean(axis=0)
    coeffs = np.fft.rfft(folded, axis=0) / spp  # (K, blades)
    k = np.arange(coeffs.shape[0])
    weights = np.where((k == 0) | (2 * k == spp), 1.0, 2.0)
    psi = 2 * np.pi * (times - t_start) / period  # (blades, probes, revolutions)
    samples = np.real(np.einsum("bprk,kb->bpr", np.exp(1j * psi[..., None] * k),
                                weights[:, None] * coeffs))
    return times, samples if noise is None else samples + np.asarray(noise)


def den_hartog_steady_state(disk, seed, blade):
    """Exact periodic steady state of one blade of a disk whose blades are decoupled (gaps
    open, no shroud, no crack; MODEL.md §6 with F_L = F_R = P = 0): a 2-DOF linear blade
    (tenon + trunk) with Coulomb friction μ_t N_t sgn(ẋ_t) on the tenon, under
    F_i = f0 cos(ωt + φ_i), φ_i = 2πE0·i/N. Den Hartog's construction for continuous slip:

    - half-wave symmetry x(t + T/2) = −x(t), so the friction is a square wave of amplitude
      μN that switches sign where ẋ_t = 0; τ is the instant it turns positive;
    - the state is z = z_h + z_s: z_h the linear response to the harmonic force (complex
      4×4 solve), z_s the response to the square wave, exact by matrix exponentials of the
      first-order system ż = A z + b on each half period (`scipy.linalg.expm` of the
      augmented matrix [[A, b], [0, 0]]), with z_s(τ + T/2) = −z_s(τ) solved exactly;
    - τ is the root (scipy brentq) of ẋ_t(τ) = 0 where ẋ_t rises through zero.

    The mass m_b = 33/140·ρWHL and damping c_b = 2ζ√(k_r m_b) are the closed forms of
    MODEL.md §2; only the blade's mistuned trunk stiffness k_i comes from the library's
    assembly. Raises AssertionError if the construction does not hold (the tenon would stick:
    ẋ_t changes sign inside a half period, or the net force at a reversal does not exceed μN).

    **Returns** a function `state(t)` (t in s, any shape) giving [x_t, x_b, ẋ_t, ẋ_b] (m, m/s)
    with a leading axis of 4, and the dict `info` with `tau` (s), `limit` μN (N) and
    `min_slip_velocity`: the smallest |ẋ_t| (m/s) at least T/100 away from a reversal.
    """
    import math

    from scipy.linalg import expm
    from scipy.optimize import brentq

    system, omega, k_t, mass, damping = _blade_matrices(disk, seed)
    k = float(system.blade_stiffness[blade])
    stiffness = np.array([[k_t + k, -k], [-k, k]])
    minv = np.linalg.inv(mass)
    a = np.block([[np.zeros((2, 2)), np.eye(2)], [-minv @ stiffness, -minv @ damping]])
    limit = disk.tenon_friction * disk.tenon_normal_load
    period = 2 * math.pi / omega
    phase = 2 * math.pi * disk.engine_order * blade / disk.n_blades
    # z_h = Re(Z e^{i(ωt + φ)}), (iω − A) Z = [0, 0, 0, f0/m_b]
    z_h = np.linalg.solve(1j * omega * np.eye(4) - a,
                          np.array([0, 0, 0, disk.force_amplitude / mass[1, 1]], complex))
    # friction −μN·s on the tenon: on the half period where s = +1, ż = A z + b
    b = np.array([0.0, 0.0, -limit / mass[0, 0], 0.0])

    aug = np.zeros((5, 5))
    aug[:4, :4], aug[:4, 4] = a, b
    half = expm(aug * period / 2)  # [[e^{AT/2}, ∫₀^{T/2} e^{As} ds·b], [0, 1]]
    z0 = np.linalg.solve(np.eye(4) + half[:4, :4], -half[:4, 4])  # z_s(T/2) = −z_s(0)
    # Inside a half period z_s(u) = e^{Au}(z0 + A⁻¹b) − A⁻¹b, evaluated for many u at once by
    # the eigenvectors of A (4 distinct eigenvalues: two damped modes).
    lam, vec = np.linalg.eig(a)
    particular = np.linalg.solve(a, b)
    modal = np.linalg.solve(vec, z0 + particular)

    def flow(u):
        return np.real(vec @ (modal[:, None] * np.exp(lam[:, None] * u))) - particular[:, None]

    assert np.allclose(flow(np.array([period / 2]))[:, 0], -z0, rtol=1e-9,
                       atol=1e-9 * np.abs(z0).max())

    def harmonic(t):
        return np.real(z_h[:, None] * np.exp(1j * (omega * np.ravel(t) + phase)))

    # ẋ_t(τ) = Re(iωZ e^{i(ωτ+φ)})[2] + z_s(0)[2] = 0: a shifted cosine of τ, two roots a
    # period; the one where the motion is consistent (checked below) is Den Hartog's τ.
    v = lambda t: harmonic(t)[2, 0] + z0[2]  # noqa: E731
    grid = np.linspace(0.0, period, 257)
    values = np.array([v(t) for t in grid])
    rising = np.nonzero((values[:-1] < 0) & (values[1:] >= 0))[0]
    assert rising.size == 1, ("|ẋ_t| of the square wave's response exceeds the harmonic "
                              "response's: no continuous slip")
    tau = brentq(v, grid[rising[0]], grid[rising[0] + 1], xtol=1e-16, rtol=1e-15)

    def friction_part(t):
        u = np.mod(np.ravel(t) - tau, period)
        first = u < period / 2
        return np.where(first, 1.0, -1.0) * flow(np.where(first, u, u - period / 2))

    def state(t):
        t = np.asarray(t, dtype=float)
        return (harmonic(t) + friction_part(t)).reshape((4,) + t.shape)

    # No sticking: ẋ_t > 0 inside (τ, τ + T/2) and < 0 inside the other half, and at the
    # reversal τ the net force on the tenon other than friction exceeds μN (it starts moving
    # the other way instead of sticking).
    u = np.linspace(0.0, period, 2001)[1:-1]
    u = u[np.abs(u - period / 2) > 1e-9 * period]
    vt = state(tau + u)[2]
    assert np.all(np.where(u < period / 2, vt > 0, vt < 0)), "the tenon velocity changes sign"
    z_tau = state(tau)
    net = -(stiffness[0] @ z_tau[:2] + damping[0] @ z_tau[2:])  # F on the tenon but friction
    assert net > limit, f"the tenon would stick at reversal: net force {net} <= μN = {limit}"
    away = (np.minimum(u % (period / 2), period / 2 - u % (period / 2)) > period / 100)
    return state, dict(tau=tau, limit=limit, min_slip_velocity=float(np.abs(vt[away]).min()))
