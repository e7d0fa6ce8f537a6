"""Contact laws (MODEL.md §5): each regularisation tends to the exact (non-smooth) law as its
sharpness grows. The exact laws are written here in numpy, independently of the library."""

import functools
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import bladejax

LIMIT = 5.0  # μN (N)
K_S = 1.0e4  # spring stiffness (N/m)


# --- tenon macroslip friction ----------------------------------------------------------------

def test_macroslip_tends_to_coulomb_away_from_zero():
    v = np.concatenate([-np.logspace(-1.3, 1, 200), np.logspace(-1.3, 1, 200)])  # |v| ≥ 0.05 m/s
    exact = LIMIT * np.sign(v)
    errors = []
    for slip in (1e-1, 3e-2, 1e-2, 5e-3):
        law = bladejax.MacroslipFriction(slip_velocity=slip)
        f = np.asarray(law.force(v, LIMIT))
        assert np.all(np.abs(f) <= LIMIT)
        np.testing.assert_allclose(f, -np.asarray(law.force(-v, LIMIT)), rtol=1e-15)  # odd
        errors.append(np.max(np.abs(f - exact)))
        # Worst case at the smallest |v|: μN(1 − tanh(v_min/slip)).
        assert errors[-1] == pytest.approx(LIMIT * (1 - math.tanh(10**-1.3 / slip)), rel=1e-6,
                                           abs=1e-14)
        np.testing.assert_array_equal(np.asarray(law.exact(v, LIMIT)), exact)
    assert all(b < a for a, b in zip(errors, errors[1:]))
    assert errors[-1] < 1e-7
    assert float(bladejax.MacroslipFriction().force(0.0, LIMIT)) == 0.0


# --- compression-only gap spring --------------------------------------------------------------

def test_unilateral_spring_tends_to_exact_law():
    k = 361392.0
    u = np.concatenate([np.linspace(-2e-5, 2e-5, 4001), [0.0]])
    exact = k * np.maximum(u, 0.0)
    sup = []
    for s in (1e-6, 1e-7, 1e-8, 1e-9):
        law = bladejax.UnilateralSpring(smoothing=s)
        f = np.asarray(law.force(u, k))
        assert np.all(f >= exact * (1 - 1e-14))  # softplus lies above max(u, 0), never < 0
        sup.append(np.max(np.abs(f - exact)))
        assert sup[-1] == pytest.approx(k * s * math.log(2), rel=1e-9)  # attained at u = 0
        np.testing.assert_allclose(np.asarray(law.exact(u, k)), exact, rtol=0, atol=0)
    assert all(b < a for a, b in zip(sup, sup[1:]))
    # Far from the contact point the regularised force is the exact one to round-off.
    law = bladejax.UnilateralSpring(smoothing=1e-8)
    np.testing.assert_allclose(np.asarray(law.force(np.array([-1e-6, 1e-6]), k)),
                               [0.0, k * 1e-6], rtol=1e-12, atol=1e-30)


# --- shroud Jenkins element -------------------------------------------------------------------

AMPLITUDE = 3.0 * LIMIT / K_S  # three times the stick limit of the spring
PERIOD = 0.01
OMEGA = 2 * np.pi / PERIOD
STEPS_PER_PERIOD = 20000


def _times(n_periods=2):
    return np.arange(n_periods * STEPS_PER_PERIOD + 1) * (PERIOD / STEPS_PER_PERIOD)


@functools.partial(jax.jit, static_argnums=0)
def _jenkins_loop(exponent):
    """Fine fixed-step RK4 of the slider ODE ẇ = g(d, ḋ, w) for d(t) = D sin ωt, w(0) = 0;
    returns P(t) on `_times()` (the exponent is a static field of the law: one compile each)."""
    dt = PERIOD / STEPS_PER_PERIOD
    law = bladejax.JenkinsElement(exponent=exponent)

    def rate(t, w):
        d = AMPLITUDE * jnp.sin(OMEGA * t)
        d_dot = AMPLITUDE * OMEGA * jnp.cos(OMEGA * t)
        return law.force(d, d_dot, w, K_S, LIMIT)[1]

    def step(w, t):
        k1 = rate(t, w)
        k2 = rate(t + dt / 2, w + dt / 2 * k1)
        k3 = rate(t + dt / 2, w + dt / 2 * k2)
        k4 = rate(t + dt, w + dt * k3)
        w_new = w + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        return w_new, w_new

    ts = jnp.asarray(_times())
    _, ws = jax.lax.scan(step, jnp.asarray(0.0), ts[:-1])
    ws = jnp.concatenate([jnp.zeros(1), ws])
    d = AMPLITUDE * jnp.sin(OMEGA * ts)
    return K_S * (d - ws)


def _elastic_perfectly_plastic(d, k, limit):
    """Exact Jenkins force on a displacement history, by the incremental return mapping."""
    p = np.empty_like(d)
    p[0] = k * d[0]
    for j in range(1, len(d)):
        p[j] = min(max(p[j - 1] + k * (d[j] - d[j - 1]), -limit), limit)
    return p


def _steady_loop(theta, k, limit, amplitude):
    """Analytic steady hysteresis loop of d = D sin θ (D > μN/k)."""
    d = amplitude * np.sin(theta)
    rising = np.cos(theta) >= 0
    return np.where(rising, np.minimum(-limit + k * (d + amplitude), limit),
                    np.maximum(limit - k * (amplitude - d), -limit))


def test_exact_references_agree():
    ts = _times()
    d = AMPLITUDE * np.sin(OMEGA * ts)
    p = _elastic_perfectly_plastic(d, K_S, LIMIT)
    second = ts >= PERIOD
    np.testing.assert_allclose(p[second], _steady_loop(OMEGA * ts[second], K_S, LIMIT, AMPLITUDE),
                               atol=1e-9 * LIMIT)


def test_jenkins_tends_to_elastic_perfectly_plastic():
    ts = _times()
    d = AMPLITUDE * np.sin(OMEGA * ts)
    exact = _elastic_perfectly_plastic(d, K_S, LIMIT)
    exact_area = 4 * LIMIT * (AMPLITUDE - LIMIT / K_S)  # dissipation per cycle
    second = ts >= PERIOD
    rows = []
    for n in (10.0, 50.0, 200.0, 1000.0):
        p = np.asarray(_jenkins_loop(n))
        # approaches the limit without crossing it (to the RK4 truncation error)
        assert np.max(np.abs(p)) <= LIMIT * (1 + 1e-6), n
        error = np.max(np.abs(p - exact)) / LIMIT
        # Loop area ∮P dd over the steady (second) period, trapezoidal on the fine grid.
        ps, ds = p[second], d[second]
        area = float(np.sum(0.5 * (ps[1:] + ps[:-1]) * np.diff(ds)))
        rows.append((n, error, area / exact_area - 1))
    print("\nJenkins element vs elastic-perfectly-plastic: exponent, max |ΔP|/μN, loop-area error")
    for row in rows:
        print("  %6g  %.3e  %+.3e" % row)
    errors = [r[1] for r in rows]
    area_errors = [abs(r[2]) for r in rows]
    assert all(b < a for a, b in zip(errors, errors[1:]))
    assert all(b < a for a, b in zip(area_errors, area_errors[1:]))
    assert errors[-1] < 0.01 and area_errors[-1] < 0.005


def test_jenkins_sticks_below_the_limit():
    law = bladejax.JenkinsElement(exponent=200.0)
    # Well inside the limit the slider barely moves: ẇ/ḋ = |P/μN|^n.
    p, w_dot = law.force(1e-4, 0.3, 0.0, K_S, LIMIT)  # P = 1 N = 0.2 μN, loading
    assert float(p) == pytest.approx(1.0)
    assert abs(float(w_dot)) < 1e-100
    # Unloading never slips, even at the limit.
    _, w_dot = law.force(LIMIT / K_S, -0.3, 0.0, K_S, LIMIT)
    assert float(w_dot) == 0.0
    # Loading at the limit slips with the drive: ẇ = ḋ.
    _, w_dot = law.force(LIMIT / K_S, 0.3, 0.0, K_S, LIMIT)
    assert float(w_dot) == pytest.approx(0.3, rel=1e-12)


# --- the paper's memoryless shroud law --------------------------------------------------------

def _memoryless_exact(d, d_dot, k, limit):
    stuck = k * d
    return np.where(np.abs(stuck) < limit, stuck, limit * np.sign(d_dot))


def test_memoryless_tends_to_exact_law_away_from_switching_points():
    d = np.linspace(-3 * LIMIT / K_S, 3 * LIMIT / K_S, 601)
    d_dot = np.concatenate([-np.logspace(-1.7, 0, 30), np.logspace(-1.7, 0, 30)])  # |ḋ| ≥ 0.02
    dd, vv = np.meshgrid(d, d_dot, indexing="ij")
    away = np.abs(np.abs(K_S * dd) - LIMIT) > 0.05 * LIMIT
    exact = _memoryless_exact(dd, vv, K_S, LIMIT)
    errors = []
    for sharpness, slip in ((10.0, 1e-2), (50.0, 1e-3), (200.0, 1e-4), (1000.0, 1e-5)):
        law = bladejax.MemorylessFriction(sharpness=sharpness, slip_velocity=slip)
        p, w_dot = law.force(dd, vv, np.zeros_like(dd), K_S, LIMIT)
        assert np.all(np.asarray(w_dot) == 0.0)
        errors.append(np.max(np.abs(np.asarray(p) - exact)[away]) / LIMIT)
    assert all(b < a for a, b in zip(errors, errors[1:]))
    assert errors[-1] < 1e-10


# --- zero friction limits ---------------------------------------------------------------------

@pytest.mark.parametrize("law", [bladejax.JenkinsElement(), bladejax.MemorylessFriction()],
                         ids=["jenkins", "memoryless"])
def test_zero_limit_gives_zero_shroud_force(law):
    rng = np.random.default_rng(1)
    d, d_dot, w = rng.normal(size=(3, 50)) * np.array([[1e-3], [0.5], [1e-3]])
    p, _ = law.force(d, d_dot, w, K_S, 0.0)
    np.testing.assert_array_equal(np.asarray(p), 0.0)
    # And in the assembled disk, for zero friction or zero normal load.
    for disk in (bladejax.Disk(shroud_law=law, shroud_friction=0.0),
                 bladejax.Disk(shroud_law=law, shroud_normal_load=0.0)):
        system = bladejax.assemble(disk, bladejax.Crack(), seed=0)
        y = jnp.asarray(rng.normal(size=(5, disk.n_blades)) * 1e-3)
        f = bladejax.forces(0.001, y, system)
        np.testing.assert_array_equal(np.asarray(f.shroud), 0.0)
        assert np.all(np.isfinite(np.asarray(bladejax.equations_of_motion(0.001, y, system))))


def test_zero_tenon_friction_gives_zero_friction_force():
    system = bladejax.assemble(bladejax.Disk(tenon_friction=0.0), None, seed=0)
    y = jnp.asarray(np.random.default_rng(2).normal(size=(5, 12)) * 1e-2)
    np.testing.assert_array_equal(np.asarray(bladejax.forces(0.0, y, system).tenon_friction), 0.0)


def test_sharp_jenkins_element_caps_an_overshooting_trial_state():
    """A trial step of the integrator can overshoot |P| = μN; |P/μN|^n with the default n = 400
    would then be ~1e70 (at 1.5 μN) and stall the step-size control (the old explicit solver
    collapsed to status 1). The law caps the ratio at 1: past the limit the slider's rate is
    the loading rate ½(ḋ + |ḋ| sgn P) exactly, at most |ḋ|, in `force` and in the fast path
    `slider_rate` alike, whose slope is 0 there. (A solve does not show it: the implicit
    friction Newton of today's IMEX does not stall even without the cap.)"""
    law = bladejax.JenkinsElement()
    stiffness, limit, d_dot = 2.0e6, 10.0, jnp.asarray([-3e-3, 3e-3])
    for overshoot in (1.5, 1.0 + 1e-9, 40.0):
        d = jnp.full(2, overshoot * limit / stiffness)  # P = overshoot · μN > 0
        _, w_dot = law.force(d, d_dot, jnp.zeros(2), stiffness, limit)
        rate, slope = law.slider_rate(d, d_dot, jnp.zeros(2), stiffness, limit)
        loading = 0.5 * (d_dot + jnp.abs(d_dot))  # P > 0: ḋ when loading, 0 when unloading
        np.testing.assert_array_equal(np.asarray(w_dot), np.asarray(loading))
        np.testing.assert_array_equal(np.asarray(rate), np.asarray(loading))
        np.testing.assert_array_equal(np.asarray(slope), 0.0)
