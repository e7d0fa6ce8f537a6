"""Equations of motion of the bladed disk (MODEL.md §4–6), checked against independent references:
an explicit per-blade implementation of §6, conservation laws (action = reaction, energy), the
frequency-domain solution of the linear limit, travelling-wave symmetry of the tuned disk, and
convergence of the features as the friction regularisation is sharpened (MODEL.md §5, §7)."""

import functools
import math

import diffrax
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import bladejax
from _references import STEADY_PERIODS, Stored
from helpers import SOFT, amplitude, harmonics, integrate, solve, window_times, zero_state

N = 12


def test_harmonics_helper():
    """The FFT helper recovers the complex amplitudes of a known multi-harmonic signal."""
    n_periods, samples = 3, 50
    theta = 2 * np.pi * np.arange(n_periods * samples) / samples
    x = 0.7 + 2.0 * np.cos(theta + 0.3) + 0.5 * np.cos(2 * theta - 1.1) + 0.1 * np.sin(5 * theta)
    h = harmonics(np.stack([x, 2 * x]), n_periods, [0, 1, 2, 3, 5])
    expected = np.array([0.7, 2.0 * np.exp(0.3j), 0.5 * np.exp(-1.1j), 0.0,
                         0.1 * np.exp(-0.5j * np.pi)])
    np.testing.assert_allclose(h[0], expected, atol=1e-13)
    np.testing.assert_allclose(h[1], 2 * expected, atol=1e-13)
    assert harmonics(x, n_periods, 1) == pytest.approx(2.0 * np.exp(0.3j), abs=1e-13)
    assert amplitude(np.cos(theta)) == pytest.approx(1.0, abs=1e-12)


# --- an independent right-hand side ----------------------------------------------------------

def _softplus_force(u, k, s):
    return k * s * np.logaddexp(u / s, 0.0)


def reference_rhs(t, y, disk, system):
    """MODEL.md §6 written blade by blade with explicit neighbours (i−1, i+1 mod N), using the
    regularised laws as documented in _contact.py / _breathing.py. Stiffnesses k_i, k_c and the
    beam mass/damping come from their formulas (checked in test_beam.py / test_crack.py)."""
    y = np.asarray(y)
    xt, xb, vt, vb, w = y
    n = disk.n_blades
    m_t, c_t, k_t = disk.tenon_mass, disk.tenon_damping, disk.tenon_stiffness
    m_b = 33 / 140 * disk.density * disk.width * disk.thickness * disk.length
    k_r = float(bladejax.rotating_stiffness(disk))
    c_b = 2 * disk.damping_ratio * math.sqrt(k_r * m_b)
    k_int = np.asarray(system.blade_stiffness)
    k_open = np.asarray(system.open_stiffness)
    omega = 2 * math.pi * disk.engine_order * disk.rpm / 60
    delta = disk.gap_left + disk.gap_right
    mu_t = disk.tenon_friction * disk.tenon_normal_load
    mu_s = disk.shroud_friction * disk.shroud_normal_load
    out = np.zeros_like(y)

    def shroud(i):
        j = (i + 1) % n
        d, d_dot = xb[i] - xb[j], vb[i] - vb[j]
        law = disk.shroud_law
        if isinstance(law, bladejax.JenkinsElement):
            p = disk.shroud_stiffness * (d - w[i])
            w_dot = abs(p / mu_s) ** law.exponent * d_dot if p * d_dot > 0 else 0.0
            return p, w_dot
        stuck = disk.shroud_stiffness * d
        lam = 0.5 * (1 - math.tanh(law.sharpness * (abs(stuck) - mu_s) / mu_s))
        return lam * stuck + (1 - lam) * mu_s * math.tanh(d_dot / law.slip_velocity), 0.0

    for i in range(n):
        left, right = (i - 1) % n, (i + 1) % n
        phase = omega * t + 2 * math.pi * disk.engine_order * i / n
        bending = xb[i] - xt[i]
        if isinstance(disk.breathing_law, bladejax.CosineBreathing):
            k = k_int[i] - 0.5 * (k_int[i] - k_open[i]) * (1 - math.cos(phase))
        else:
            opened = 0.5 * (1 - math.tanh(bending / disk.breathing_law.deflection_scale))
            k = k_int[i] - (k_int[i] - k_open[i]) * opened
        s = disk.gap_law.smoothing
        f_left = _softplus_force(xt[left] - xt[i] - delta, disk.coupling_stiffness, s)
        f_right = _softplus_force(xt[i] - xt[right] - delta, disk.coupling_stiffness, s)
        f_fric = mu_t * math.tanh(vt[i] / disk.tenon_law.slip_velocity)
        p_i, w_dot = shroud(i)
        p_prev, _ = shroud(left)
        trunk = k * bending + c_b * (vb[i] - vt[i])
        out[0, i], out[1, i], out[4, i] = vt[i], vb[i], w_dot
        out[2, i] = (-c_t * vt[i] - k_t * xt[i] + trunk + f_left - f_right - f_fric) / m_t
        out[3, i] = (disk.force_amplitude * math.cos(phase) - trunk - p_i + p_prev) / m_b
    return out


def random_state(rng, disk, scale=1.0):
    """A state with closed and open gaps, sticking and slipping shrouds (all regimes at once)."""
    n = disk.n_blades
    xt = rng.normal(size=n) * 2e-5 * scale
    xb = rng.normal(size=n) * 1.5e-3 * scale
    vt = rng.normal(size=n) * 2e-2 * scale
    vb = rng.normal(size=n) * 0.8 * scale
    limit = disk.shroud_friction * disk.shroud_normal_load
    p = rng.uniform(-1, 1, size=n) * limit
    w = xb - np.roll(xb, -1) - p / disk.shroud_stiffness
    return np.stack([xt, xb, vt, vb, w])


CASES = {
    "default-crack": (bladejax.Disk(), bladejax.Crack(blade=4)),
    "memoryless-response": (bladejax.Disk(shroud_law=bladejax.MemorylessFriction(),
                                          breathing_law=bladejax.ResponseBreathing(),
                                          n_blades=7, engine_order=2), bladejax.Crack(blade=6)),
    "no-crack": (bladejax.Disk(engine_order=3), None),
}


@pytest.mark.parametrize("case", list(CASES))
def test_rhs_matches_independent_implementation(case):
    disk, crack = CASES[case]
    system = bladejax.assemble(disk, crack, seed=5)
    rng = np.random.default_rng(11)
    rhs = jax.jit(bladejax.equations_of_motion)
    for _ in range(10):
        y = random_state(rng, disk)
        t = float(rng.uniform(0, 2 * disk.period))
        got = np.asarray(rhs(t, jnp.asarray(y), system))
        ref = reference_rhs(t, y, disk, system)
        # Row by row (displacements, velocities, accelerations, slider rates differ in scale).
        scale = np.maximum(np.max(np.abs(ref), axis=1, keepdims=True), 1e-300)
        np.testing.assert_allclose(got / scale, ref / scale, rtol=0, atol=1e-11)


# --- action = reaction -----------------------------------------------------------------------

@pytest.mark.parametrize("shroud_law", [bladejax.JenkinsElement(), bladejax.MemorylessFriction()],
                         ids=["jenkins", "memoryless"])
def test_internal_forces_cancel(shroud_law):
    """Σ_i (m_t ẍ_t,i + m_b ẍ_b,i) = Σ_i (F_i − c_t ẋ_t,i − k_t x_t,i − F_t,i): trunk forces, gap
    forces and shroud forces are internal pairs and cancel over the disk."""
    disk = bladejax.Disk(shroud_law=shroud_law)
    system = bladejax.assemble(disk, bladejax.Crack(blade=2), seed=1)
    rng = np.random.default_rng(3)
    omega = disk.excitation_frequency
    phases = 2 * np.pi * disk.engine_order * np.arange(N) / N
    m_b = 33 / 140 * disk.density * disk.width * disk.thickness * disk.length
    closed_gaps = 0
    for _ in range(20):
        y = random_state(rng, disk, scale=rng.uniform(0.3, 3.0))
        t = rng.uniform(0, disk.period)
        acc = np.asarray(bladejax.equations_of_motion(t, jnp.asarray(y), system))
        xt, _, vt, _, _ = y
        external = (disk.force_amplitude * np.cos(omega * t + phases) - disk.tenon_damping * vt
                    - disk.tenon_stiffness * xt - disk.tenon_friction * disk.tenon_normal_load
                    * np.tanh(vt / disk.tenon_law.slip_velocity))
        total = disk.tenon_mass * acc[2] + m_b * acc[3]
        scale = np.sum(np.abs(disk.tenon_mass * acc[2])) + np.sum(np.abs(m_b * acc[3]))
        assert abs(np.sum(total) - np.sum(external)) < 1e-13 * scale
        # The pairs themselves: gap forces F_L − F_R and shroud forces −P_i + P_{i−1} sum to 0.
        f = bladejax.forces(t, jnp.asarray(y), system)
        gap = np.asarray(f.gap_left - f.gap_right)
        shroud = np.asarray(-f.shroud + jnp.roll(f.shroud, 1))
        assert abs(gap.sum()) < 1e-13 * np.sum(np.abs(gap)) + 1e-300
        assert abs(shroud.sum()) < 1e-13 * np.sum(np.abs(shroud))
        closed_gaps += int(np.sum(np.asarray(f.gap_left) > 1.0))
    assert closed_gaps > 0  # the gap forces were really exercised


# --- energy: the right-hand side and power_balance --------------------------------------------

def _cosine_k(t, system, omega, phases):
    k_i, k_c = system.blade_stiffness, system.open_stiffness
    return k_i - 0.5 * (k_i - k_c) * (1 - jnp.cos(omega * t + phases))


def _energy_rates(disk, system, t, y):
    """(dE/dt along the flow, input, dissipation, parametric ½k̇b², dissipation with P·ḋ) with E
    the mechanical energy including the shroud springs; all written here, independently."""
    omega = disk.excitation_frequency
    phases = 2 * jnp.pi * disk.engine_order * jnp.arange(disk.n_blades) / disk.n_blades
    s = system

    def energy(t, y):
        xt, xb, vt, vb, w = y
        k = _cosine_k(t, s, omega, phases)
        d = xb - jnp.roll(xb, -1)
        return jnp.sum(0.5 * s.tenon_mass * vt**2 + 0.5 * s.blade_mass * vb**2
                       + 0.5 * s.tenon_stiffness * xt**2 + 0.5 * k * (xb - xt) ** 2
                       + 0.5 * s.shroud_stiffness * (d - w) ** 2)

    f = bladejax.equations_of_motion(t, y, s)
    de_dt = jax.jvp(energy, (t, y), (jnp.ones_like(t), f))[1]
    xt, xb, vt, vb, w = y
    u = jnp.roll(xt, 1) - xt - s.gap  # gap potential rate Σ F_L·u̇_L
    de_dt = de_dt + jnp.sum(s.coupling_stiffness * disk.gap_law.smoothing
                            * jnp.logaddexp(u / disk.gap_law.smoothing, 0.0)
                            * (jnp.roll(vt, 1) - vt))
    p = s.shroud_stiffness * (xb - jnp.roll(xb, -1) - w)
    friction = s.tenon_limit * jnp.tanh(vt / disk.tenon_law.slip_velocity)
    viscous = s.blade_damping * (vb - vt) ** 2 + s.tenon_damping * vt**2 + friction * vt
    dissipation = jnp.sum(viscous + p * f[4])
    dissipation_pd = jnp.sum(viscous + p * (vb - jnp.roll(vb, -1)))
    power_in = jnp.sum(s.force_amplitude * jnp.cos(omega * t + phases) * vb)
    k_dot = -0.5 * (s.blade_stiffness - s.open_stiffness) * omega * jnp.sin(omega * t + phases)
    parametric = jnp.sum(0.5 * k_dot * (xb - xt) ** 2)
    return jnp.stack([de_dt, power_in, dissipation, parametric, dissipation_pd])


def test_rhs_conserves_energy_instantaneously():
    """dE/dt = input − dissipation + ½Σk̇_i b_i² at arbitrary states (exact identity of §6)."""
    disk = bladejax.Disk()
    system = bladejax.assemble(disk, bladejax.Crack(blade=1, depth=2e-3), seed=4)
    rng = np.random.default_rng(7)
    rates = jax.jit(lambda t, y: _energy_rates(disk, system, t, y))
    largest_parametric = 0.0
    for _ in range(20):
        y = jnp.asarray(random_state(rng, disk))
        t = jnp.asarray(rng.uniform(0, disk.period))
        de_dt, power_in, dissipation, parametric, _ = np.asarray(rates(t, y))
        scale = abs(power_in) + abs(dissipation) + abs(parametric)
        largest_parametric = max(largest_parametric, abs(parametric) / scale)
        assert de_dt == pytest.approx(power_in - dissipation + parametric, abs=1e-11 * scale)
        # Jenkins slider: never a source of energy.
        p = system.shroud_stiffness * (y[1] - jnp.roll(y[1], -1) - y[4])
        assert np.all(np.asarray(p * bladejax.equations_of_motion(t, y, system)[4]) >= 0)
    assert largest_parametric > 1e-3  # the breathing term is resolved ~1e8 times over


def test_power_balance_input_and_dissipation():
    disk = bladejax.Disk()
    system = bladejax.assemble(disk, bladejax.Crack(blade=1, depth=2e-3), seed=4)
    rng = np.random.default_rng(8)
    rates = jax.jit(lambda t, y: _energy_rates(disk, system, t, y))
    balance = jax.jit(bladejax.power_balance)
    for _ in range(10):
        y = jnp.asarray(random_state(rng, disk))
        t = jnp.asarray(rng.uniform(0, disk.period))
        _, power_in, _, parametric, dissipation_pd = np.asarray(rates(t, y))
        lib_in, lib_dis, lib_par = (float(v) for v in balance(t, y, system))
        assert lib_in == pytest.approx(power_in, rel=1e-12, abs=1e-14)
        assert lib_dis == pytest.approx(dissipation_pd, rel=1e-12)
        assert lib_par == pytest.approx(parametric, rel=1e-10)


def test_power_balance_documented_identity():
    disk = bladejax.Disk()
    system = bladejax.assemble(disk, bladejax.Crack(blade=1, depth=2e-3), seed=4)
    rng = np.random.default_rng(9)
    for _ in range(5):
        y = jnp.asarray(random_state(rng, disk))
        t = jnp.asarray(rng.uniform(0, disk.period))
        de_dt, _, dissipation, _, dissipation_pd = np.asarray(_energy_rates(disk, system, t, y))
        # power_balance counts the shroud springs' energy rate in its dissipation (P·ḋ), so its
        # E is the energy without them: dE'/dt = dE/dt − Σ P(ḋ − ẇ).
        de_dt_without_shroud = de_dt - (dissipation_pd - dissipation)
        lib_in, lib_dis, lib_par = (float(v) for v in bladejax.power_balance(t, y, system))
        scale = abs(lib_in) + abs(lib_dis) + abs(lib_par)
        assert de_dt_without_shroud == pytest.approx(lib_in - lib_dis + lib_par, abs=1e-9 * scale)


# --- jit and vmap ----------------------------------------------------------------------------

def test_jit_and_vmap_over_assembled_batch():
    disk = bladejax.Disk(**SOFT)  # a short explicit (Tsit5) integration below
    depths = np.array([0.0, 0.8e-3, 1.3e-3, 2.0e-3])
    seeds = np.array([0, 1, 2, 3])
    blades = np.array([0, 3, 5, 11])
    build = jax.jit(jax.vmap(lambda a, s, b: bladejax.assemble(
        disk, bladejax.Crack(blade=b, depth=a), s)))
    batch = build(jnp.asarray(depths), jnp.asarray(seeds), jnp.asarray(blades))
    loop = [bladejax.assemble(disk, bladejax.Crack(blade=int(b), depth=float(a)), int(s))
            for a, s, b in zip(depths, seeds, blades)]
    for j, system in enumerate(loop):
        for got, want in zip(jax.tree_util.tree_leaves(batch), jax.tree_util.tree_leaves(system)):
            np.testing.assert_allclose(np.asarray(got)[j], np.asarray(want), rtol=1e-14)
    assert len({float(np.asarray(batch.open_stiffness)[j, b]) for j, b in enumerate(blades)}) == 4

    rng = np.random.default_rng(0)
    ys = jnp.asarray(np.stack([random_state(rng, disk) for _ in depths]))
    t = 0.0037
    rhs = jax.jit(jax.vmap(bladejax.equations_of_motion, in_axes=(None, 0, 0)))
    got = np.asarray(rhs(t, ys, batch))
    for j, system in enumerate(loop):
        want = np.asarray(bladejax.equations_of_motion(t, ys[j], system))
        np.testing.assert_allclose(got[j], want, rtol=1e-12, atol=1e-12 * np.abs(want).max())

    # A short vmapped time integration gives the loop's states too.
    period = disk.period
    ts = jnp.linspace(0.25 * period, period, 7)

    def one(system):
        ys, _, result = solve(bladejax.equations_of_motion, system, zero_state(system),
                              jnp.asarray(0.0), ts[-1], ts, rtol=1e-9, atol=1e-12)
        return ys, result

    states, results = jax.jit(jax.vmap(one))(batch)
    assert np.all(np.asarray(results == diffrax.RESULTS.successful))
    for j, system in enumerate(loop):
        want = np.asarray(integrate(system, ts[-1], ts, rtol=1e-9, atol=1e-12))
        error = np.abs(np.asarray(states)[j] - want) / np.abs(want).max(axis=(0, 2), keepdims=True)
        assert error.max() < 1e-6  # equal up to the integration tolerance (step sequences differ)


# --- linear limit ----------------------------------------------------------------------------

def test_linear_limit_matches_frequency_domain():
    """No friction, no shroud, gaps never closing, no crack: each blade is a linear 2-DOF system
    forced at ω; the steady 1x harmonic of the time integration equals (−ω²M + iωC + K)⁻¹F."""
    disk = bladejax.Disk(tenon_friction=0.0, shroud_stiffness=0.0, gap_left=1.0, gap_right=1.0)
    system = bladejax.assemble(disk, None, seed=0)
    n_transient, n_window = 400, 4  # the tenon mode decays at ~8.4 1/s: e^{-8.4·4.8 s} ≈ 3e-18
    ts = window_times(disk.period, n_transient, n_window, 64)
    ys = np.asarray(integrate(system, ts[-1], ts, rtol=1e-10, atol=1e-14, solver="dopri8"))

    omega = 2 * math.pi * disk.engine_order * disk.rpm / 60
    m_t, c_t, k_t = disk.tenon_mass, disk.tenon_damping, disk.tenon_stiffness
    m_b = 33 / 140 * disk.density * disk.width * disk.thickness * disk.length
    c_b = 2 * disk.damping_ratio * math.sqrt(float(bladejax.rotating_stiffness(disk)) * m_b)
    errors, amplitudes = [], []
    for i in range(N):
        k = float(system.blade_stiffness[i])
        mass = np.diag([m_t, m_b])
        damping = np.array([[c_t + c_b, -c_b], [-c_b, c_b]])
        stiffness = np.array([[k_t + k, -k], [-k, k]])
        force = np.array([0.0, disk.force_amplitude * np.exp(2j * np.pi * disk.engine_order * i / N)])
        x_ref = np.linalg.solve(-omega**2 * mass + 1j * omega * damping + stiffness, force)
        x_sim = np.array([harmonics(ys[:, 0, i], n_window, 1), harmonics(ys[:, 1, i], n_window, 1)])
        errors.append(np.abs(x_sim - x_ref) / np.abs(x_ref))
        amplitudes.append(abs(x_ref[1]))
        # Linear: no higher harmonics.
        higher = harmonics(ys[:, 1, i], n_window, [2, 3, 4, 5])
        assert np.max(np.abs(higher)) < 1e-8 * abs(x_ref[1])
    errors = np.array(errors)
    print(f"\nlinear limit: max relative error of complex 1x, tenon {errors[:, 0].max():.2e}, "
          f"trunk {errors[:, 1].max():.2e}")
    assert errors.max() < 1e-4
    # The test is sensitive to mistuning: blade amplitudes differ by far more than the tolerance.
    assert (max(amplitudes) - min(amplitudes)) / max(amplitudes) > 1e-2


# --- travelling-wave symmetry of the tuned disk ----------------------------------------------

def test_tuned_disk_travelling_wave_symmetry():
    """Tuned, uncracked, nonlinear: blade i repeats blade 0 shifted by φ_i = 2πE0·i/N, so
    X_i^k = X_0^k·e^{ikφ_i} for every harmonic k and all amplitudes are equal."""
    disk = bladejax.Disk(mistuning_std=0.0, **SOFT)  # explicit Tsit5: the softer laws
    system = bladejax.assemble(disk, None, seed=0)
    n_window = 4
    # From the tuned disk's state after 80 periods from rest (stored: tests/_references.py),
    # the window of the next 4; the phase shift is a whole sample count.
    start = Stored("tsit5_soft_steady_starts")
    ts = window_times(disk.period, STEADY_PERIODS, n_window, 20 * N)
    ys = np.asarray(integrate(system, ts[-1], ts, y0=jnp.asarray(start.tuned_intact),
                              t0=float(start.t0), rtol=1e-9, atol=1e-12))
    # the stored state is on today's steady orbit: the window's halves agree (a stale state
    # would start a transient here)
    first, last = ys[: ys.shape[0] // 2, 1, 0], ys[ys.shape[0] // 2:, 1, 0]
    assert np.max(np.abs(first - last)) < 1e-6 * np.max(np.abs(first))
    phases = 2 * np.pi * disk.engine_order * np.arange(N) / N
    report = []
    for row, name in ((1, "trunk"), (0, "tenon")):
        x = ys[:, row, :].T
        x1 = abs(harmonics(x[0], n_window, 1))
        for k in (1, 3):
            h = harmonics(x, n_window, k)
            error = np.max(np.abs(h - h[0] * np.exp(1j * k * phases))) / x1
            report.append(f"{name} {k}x {error:.1e}")
            assert abs(h[0]) > 1e-3 * x1  # the harmonic is really there
            assert error < 1e-6
        amp = amplitude(x)
        assert (amp.max() - amp.min()) / amp.max() < 1e-6
    print("\ntuned symmetry, max |X_i - X_0 e^{ikφ_i}|/|X_0^1|: " + ", ".join(report))


# --- energy balance over a steady period -----------------------------------------------------

@pytest.mark.parametrize("crack", [None, bladejax.Crack()], ids=["no-crack", "breathing-crack"])
def test_energy_balance_over_steady_period(crack):
    """Airflow work = dissipation − parametric work (∫½Σk̇b²) over one steady period, from the
    ODE augmented with the integrals of the powers (written in this test) and of power_balance.
    Explicit Tsit5 at rtol 1e-10: on the softer laws (helpers.SOFT), 50x less stiff."""
    disk = bladejax.Disk(**SOFT)
    system = bladejax.assemble(disk, crack, seed=0)
    period = disk.period
    # The state after 80 periods from rest (stored: tests/_references.py; the periodicity
    # check at the end says it is still on today's orbit).
    start = Stored("tsit5_soft_steady_starts")
    t0 = float(start.t0)
    assert t0 == pytest.approx(STEADY_PERIODS * period, rel=1e-15)
    y0 = jnp.asarray(start.mistuned_intact if crack is None else start.mistuned_crack)

    def rhs(t, z, system):
        y, _ = z
        own = _energy_rates(disk, system, t, y)[1:4]
        return (bladejax.equations_of_motion(t, y, system),
                jnp.concatenate([own, jnp.stack(bladejax.power_balance(t, y, system))]))

    t1 = t0 + period
    y1, q = integrate(system, t1, jnp.array([t1]), y0=(y0, jnp.zeros(6)), t0=t0, rhs=rhs,
                      rtol=1e-10, atol=1e-13)
    w_in, w_dis, w_par, lib_in, lib_dis, lib_par = np.asarray(q[0])
    residual = (w_in - (w_dis - w_par)) / w_in
    print(f"\nenergy over one period ({'crack' if crack else 'no crack'}): input {w_in:.6e} J, "
          f"dissipation {w_dis:.6e} J, parametric {w_par:+.3e} J, residual {residual:+.2e}; "
          f"power_balance: in − dis + par = {(lib_in - lib_dis + lib_par) / lib_in:+.2e}, "
          f"in − dis − par = {(lib_in - lib_dis - lib_par) / lib_in:+.2e}")
    assert w_in > 0 and w_dis > 0
    assert abs(residual) < 1e-2  # the brief's criterion
    assert abs(residual) < 1e-5  # what the integration actually reaches (period is steady)
    if crack is None:
        assert w_par == 0.0
    else:
        assert abs(w_par) > 1e-4 * w_in  # the parametric work is resolved by the 1e-5 check
    # power_balance integrates to the same input and dissipation (its shroud term P·ḋ differs
    # from the slider's P·ẇ by a periodic spring-energy rate).
    assert lib_in == pytest.approx(w_in, rel=1e-9)
    assert lib_dis == pytest.approx(w_dis, rel=1e-5)
    assert abs(lib_par) == pytest.approx(abs(w_par), rel=1e-6, abs=1e-15)
    # The state really is periodic: the window was steady.
    y0, y1 = np.asarray(y0), np.asarray(y1[0])
    assert np.max(np.abs(y1 - y0)[1]) < 1e-6 * np.max(np.abs(y0[1]))


# --- convergence of the features as the friction regularisation is sharpened -----------------

@functools.lru_cache(maxsize=None)
def _features(slip_velocity, n_transient=60, n_window=6, samples=120):
    disk = bladejax.Disk(tenon_law=bladejax.MacroslipFriction(slip_velocity=slip_velocity),
                         shroud_law=SOFT["shroud_law"])
    system = bladejax.assemble(disk, bladejax.Crack(), seed=0)
    ts = window_times(disk.period, n_transient, n_window, samples)
    ys, steps = integrate(system, ts[-1], ts, rtol=1e-8, atol=1e-12, return_steps=True)
    xb = np.asarray(ys)[:, 1, :].T
    half = xb.shape[1] // 2
    unsteady = np.max(np.abs(harmonics(xb[:, :half], n_window // 2, 1)
                             - harmonics(xb[:, half:], n_window // 2, 1)))
    return amplitude(xb), np.abs(harmonics(xb, n_window, [1, 2, 3, 4, 5])), unsteady, steps


def _convergence(slip_velocities):
    rows, previous = [], None
    print("\nregularisation convergence, default cracked disk (blade 0 cracked), features of x_b;"
          "\n  Δ = max over blades of |change from the previous row| / max 1x")
    print("  slip_vel   steps    amp_0       1x_0        2x_0       Δamp      Δ1x       Δ2x"
          "       Δ3x       Δ4x       Δ5x")
    for v in slip_velocities:
        amp, h, unsteady, steps = _features(v)
        scale = h[:, 0].max()
        assert unsteady < 1e-4 * scale
        line = f"  {v:8.0e} {steps:7d}  {amp[0]:.6e} {h[0, 0]:.6e} {h[0, 1]:.4e}"
        if previous is not None:
            d_amp = np.max(np.abs(amp - previous[0])) / scale
            d_h = np.max(np.abs(h - previous[1]), axis=0) / scale
            rows.append((d_amp, *d_h))
            line += f"  {d_amp:.2e}" + "".join(f"  {x:.2e}" for x in d_h)
        print(line)
        previous = (amp, h)
    return np.array(rows)


@pytest.mark.slow  # 40 s; run with -m slow together with its finer companion below
def test_features_converge_with_friction_regularisation():
    diffs = _convergence((1e-2, 3e-3, 1e-3))
    d_amp, d_1x = diffs[:, 0], diffs[:, 1]
    assert np.all(np.diff(d_1x) < 0) and np.all(np.diff(d_amp) < 0)
    assert d_1x[-1] < 3e-3  # slip velocity 1e-3 (the default until 2026-12) within 0.3 % of 3e-3
    # The crack's 2x signature is resolved far above the change due to the regularisation.
    _, h, _, _ = _features(1e-3)
    assert h[0, 1] > 10 * diffs[-1, 2] * h[:, 0].max()


@pytest.mark.slow
def test_features_converge_with_friction_regularisation_fine():
    diffs = _convergence((1e-2, 3e-3, 1e-3, 3e-4, 1e-4))
    d_amp, d_1x = diffs[:, 0], diffs[:, 1]
    assert np.all(np.diff(d_1x) < 0) and np.all(np.diff(d_amp) < 0)
    assert d_1x[-1] < 1e-3
