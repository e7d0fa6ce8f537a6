"""Crack mechanics and breathing (MODEL.md §3) against closed forms and scipy quadrature."""

import math

import jax.numpy as jnp
import numpy as np
import pytest
from scipy.integrate import quad

import bladejax

DISK = bladejax.Disk()


def tada_reference(gamma):
    """Tada's pure-bending SEN geometry function (Tada, Paris & Irwin, handbook p. 2.13–2.14)."""
    g = np.pi * np.asarray(gamma, dtype=float) / 2
    return np.sqrt(np.tan(g) / g) * (0.923 + 0.199 * (1 - np.sin(g)) ** 4) / np.cos(g)


def compliance_reference(disk, depth):
    gamma = depth / disk.thickness
    integral = quad(lambda s: s * tada_reference(s) ** 2 if s > 0 else 0.0, 0.0, gamma,
                    epsabs=0.0, epsrel=1e-13, limit=400)[0]
    nu = disk.poisson_ratio
    return 72 * math.pi * (1 - nu**2) / (disk.youngs_modulus * disk.width * disk.thickness**2) * integral


# --- Tada's F(γ) -----------------------------------------------------------------------------

def test_tada_matches_closed_formula():
    gamma = np.linspace(0.01, 0.95, 95)
    np.testing.assert_allclose(np.asarray(bladejax.tada_factor(gamma)), tada_reference(gamma),
                               rtol=1e-13)


def test_tada_shallow_crack_limit():
    # F(0) = 0.923 + 0.199 = 1.122, the edge-crack factor of a semi-infinite plate.
    assert float(bladejax.tada_factor(0.0)) == pytest.approx(1.122, abs=1e-12)
    assert float(bladejax.tada_factor(1e-6)) == pytest.approx(1.122, abs=1e-3)
    assert np.isfinite(float(bladejax.tada_factor(0.0)))


def test_tada_values():
    # Tada's formula (handbook, pure bending) evaluated by hand to 4 digits (F(0.5) = 1.4752).
    table = {0.1: 1.0408, 0.2: 1.0355, 0.3: 1.0978, 0.4: 1.2345, 0.5: 1.4752, 0.6: 1.8982}
    for gamma, value in table.items():
        assert float(bladejax.tada_factor(gamma)) == pytest.approx(value, abs=1e-4)
    # Dowling (Mechanical Behavior of Materials, Fig. 8.13): K ≈ 1.12·S√(πa) "within 10%" for
    # a/b ≤ 0.4 (it reaches 10.2% at 0.4 exactly).
    gamma = np.linspace(0.0, 0.4, 41)
    assert np.all(np.abs(np.asarray(bladejax.tada_factor(gamma)) / 1.12 - 1) < 0.105)
    # F dips below 1.122 then rises without bound: minimum near γ ≈ 0.17.
    gamma = np.linspace(0.0, 0.9, 901)
    f = np.asarray(bladejax.tada_factor(gamma))
    assert 0.12 < gamma[np.argmin(f)] < 0.22 and f[-1] > 3.0


def test_tada_deep_crack_limit():
    # Benthem & Koiter deep-crack limit of pure bending: K = 3.975 M/(B (b − a)^{3/2}), i.e.
    # F·6√π·(1 − γ)^{3/2}·√γ → 3.975 (Tada's formula holds it within 0.1%).
    for gamma in (0.95, 0.99, 0.999):
        f = float(bladejax.tada_factor(gamma))
        assert f * 6 * math.sqrt(math.pi) * (1 - gamma) ** 1.5 * math.sqrt(gamma) == pytest.approx(
            3.975, rel=2e-3)


# --- compliance and flexibility --------------------------------------------------------------

@pytest.mark.parametrize("gamma", [0.05, 0.2, 0.52, 0.8, 0.95])
def test_crack_compliance_matches_quadrature(gamma):
    depth = gamma * DISK.thickness
    assert float(bladejax.crack_compliance(DISK, depth)) == pytest.approx(
        compliance_reference(DISK, depth), rel=1e-9)


def test_crack_compliance_very_deep_crack():
    depth = 0.999 * DISK.thickness  # valid input: 0 ≤ a < H
    assert float(bladejax.crack_compliance(DISK, depth)) == pytest.approx(
        compliance_reference(DISK, depth), rel=1e-6)


def test_crack_compliance_zero_depth():
    assert float(bladejax.crack_compliance(DISK, 0.0)) == 0.0


def test_flexibility_and_open_stiffness_at_reference_crack():
    crack = bladejax.Crack(depth=1.3e-3, location=0.065)
    dc_ref = compliance_reference(DISK, 1.3e-3) * 0.065**2
    dc = float(bladejax.crack_flexibility(DISK, crack))
    assert dc == pytest.approx(dc_ref, rel=1e-9)
    assert dc == pytest.approx(8.63e-6, rel=2e-3)  # MODEL.md §3
    k_r = float(bladejax.rotating_stiffness(DISK))
    k_c = float(bladejax.open_crack_stiffness(DISK, crack, k_r))
    assert k_c == pytest.approx(1.0 / (1.0 / k_r + dc_ref), rel=1e-9)
    assert k_c / k_r == pytest.approx(0.833, abs=1e-3)


def test_open_stiffness_uses_each_blades_mistuned_stiffness():
    crack = bladejax.Crack(blade=4)
    system = bladejax.assemble(DISK, crack, seed=2)
    k = np.asarray(system.blade_stiffness)
    k_open = np.asarray(system.open_stiffness)
    dc_ref = compliance_reference(DISK, crack.depth) * crack.location**2
    assert k_open[4] == pytest.approx(1.0 / (1.0 / k[4] + dc_ref), rel=1e-9)
    others = np.arange(DISK.n_blades) != 4
    np.testing.assert_array_equal(k_open[others], k[others])


def test_flexibility_grows_with_location_and_depth():
    locations = np.linspace(0.005, DISK.length, 20)
    depths = np.linspace(0.1e-3, 2.3e-3, 20)
    by_location = [float(bladejax.crack_flexibility(DISK, bladejax.Crack(location=l)))
                   for l in locations]
    by_depth = [float(bladejax.crack_flexibility(DISK, bladejax.Crack(depth=a))) for a in depths]
    assert np.all(np.diff(by_location) > 0)
    assert np.all(np.diff(by_depth) > 0)
    # ... nonlinearly (MODEL.md §8, Fig. 10–11): ΔC ∝ l_c², and convex in a.
    np.testing.assert_allclose(np.asarray(by_location) / locations**2,
                               by_location[0] / locations[0] ** 2, rtol=1e-12)
    assert np.all(np.diff(by_depth, 2) > 0)


@pytest.mark.parametrize("crack", [bladejax.Crack(depth=0.0), bladejax.Crack(location=0.0)],
                         ids=["zero-depth", "at-tip"])
def test_harmless_crack_keeps_intact_stiffness(crack):
    system = bladejax.assemble(DISK, crack, seed=1)
    np.testing.assert_allclose(np.asarray(system.open_stiffness), np.asarray(system.blade_stiffness),
                               rtol=1e-15)


def test_static_crack_base():
    static = bladejax.Disk(crack_base="static")
    crack = bladejax.Crack()
    k_i = float(bladejax.rotating_stiffness(DISK)) * 1.013
    k_rot = float(bladejax.open_crack_stiffness(DISK, crack, k_i))
    k_sta = float(bladejax.open_crack_stiffness(static, crack, k_i))
    assert k_rot < k_sta < k_i
    assert (k_sta - k_rot) > 0.05 * (k_i - k_rot)
    # Independent reference of the documented "static" choice: the flexibility is added to the
    # bending stiffness k_0 only, the centrifugal part ξ·m_b·Ω² is kept, scaled by k_i/k_r.
    k0 = 3 * DISK.youngs_modulus * DISK.width * DISK.thickness**3 / 12 / DISK.length**3
    k_r = float(bladejax.rotating_stiffness(DISK))
    dc = compliance_reference(DISK, crack.depth) * crack.location**2
    assert k_sta == pytest.approx(k_i / k_r * (1 / (1 / k0 + dc) + (k_r - k0)), rel=1e-9)


# --- breathing -------------------------------------------------------------------------------

def test_cosine_breathing_between_intact_and_open():
    crack = bladejax.Crack(blade=0)
    system = bladejax.assemble(DISK, crack, seed=0)
    k_i = np.asarray(system.blade_stiffness)
    k_c = np.asarray(system.open_stiffness)
    assert k_c[0] < k_i[0]
    period = DISK.period
    # F_0 = +f0 at t = 0: closed; F_0 = −f0 at t = T/2: fully open.
    assert float(bladejax.breathing_stiffness(0.0, system)[0]) == pytest.approx(k_i[0], rel=1e-14)
    assert float(bladejax.breathing_stiffness(period / 2, system)[0]) == pytest.approx(k_c[0],
                                                                                       rel=1e-14)
    # The whole law, for every blade, against k_i − ½(k_i − k_c)(1 − cos(ωt + φ_i)).
    omega = 2 * np.pi * DISK.engine_order * DISK.rpm / 60
    phi = 2 * np.pi * DISK.engine_order * np.arange(DISK.n_blades) / DISK.n_blades
    for t in np.linspace(0.0, 2 * period, 37):
        expected = k_i - 0.5 * (k_i - k_c) * (1 - np.cos(omega * t + phi))
        np.testing.assert_allclose(np.asarray(bladejax.breathing_stiffness(t, system)), expected,
                                   rtol=1e-13)


def test_cosine_breathing_follows_the_cracked_blades_force():
    crack = bladejax.Crack(blade=3)
    system = bladejax.assemble(DISK, crack, seed=0)
    omega = DISK.excitation_frequency
    phi3 = 2 * np.pi * DISK.engine_order * 3 / DISK.n_blades
    t_closed = (2 * np.pi - phi3) / omega  # ωt + φ_3 = 2π: F_3 = +f0
    t_open = t_closed + DISK.period / 2
    assert float(bladejax.breathing_stiffness(t_closed, system)[3]) == pytest.approx(
        float(system.blade_stiffness[3]), rel=1e-12)
    assert float(bladejax.breathing_stiffness(t_open, system)[3]) == pytest.approx(
        float(system.open_stiffness[3]), rel=1e-12)


def test_response_breathing():
    law = bladejax.ResponseBreathing(deflection_scale=1e-5)
    disk = bladejax.Disk(breathing_law=law)
    system = bladejax.assemble(disk, bladejax.Crack(blade=0), seed=0)
    k_i = float(system.blade_stiffness[0])
    k_c = float(system.open_stiffness[0])
    n = disk.n_blades

    def state(bending):
        y = np.zeros((5, n))
        y[0] = 2e-5  # tenon displaced: the law must read x_b − x_t, not x_b
        y[1] = y[0] + bending
        return jnp.asarray(y)

    for t in (0.0, 0.3 * disk.period, 0.5 * disk.period):  # independent of the force phase
        assert float(bladejax.breathing_stiffness(t, system, state(-1e-3))[0]) == pytest.approx(
            k_c, rel=1e-12)
        assert float(bladejax.breathing_stiffness(t, system, state(+1e-3))[0]) == pytest.approx(
            k_i, rel=1e-12)
    # Half open at zero bending (smoothed switch), monotone in between.
    assert float(bladejax.breathing_stiffness(0.0, system, state(0.0))[0]) == pytest.approx(
        0.5 * (k_i + k_c), rel=1e-12)
    bendings = np.linspace(-1e-4, 1e-4, 41)
    ks = [float(bladejax.breathing_stiffness(0.0, system, state(b))[0]) for b in bendings]
    assert np.all(np.diff(ks) > 0)


@pytest.mark.parametrize("law", [bladejax.CosineBreathing(), bladejax.ResponseBreathing()],
                         ids=["cosine", "response"])
def test_breathing_stays_between_open_and_intact(law):
    disk = bladejax.Disk(breathing_law=law)
    system = bladejax.assemble(disk, bladejax.Crack(blade=5, depth=2.0e-3), seed=3)
    k_i = np.asarray(system.blade_stiffness)
    k_c = np.asarray(system.open_stiffness)
    rng = np.random.default_rng(0)
    span = 0.0
    for _ in range(50):
        y = jnp.asarray(rng.normal(size=(5, disk.n_blades)) * 1e-4)
        t = rng.uniform(0, 3 * disk.period)
        k = np.asarray(bladejax.breathing_stiffness(t, system, y))
        assert np.all(k >= k_c * (1 - 1e-14)) and np.all(k <= k_i * (1 + 1e-14))
        span = max(span, (k_i[5] - k[5]) / (k_i[5] - k_c[5]))
        # Intact blades do not breathe.
        np.testing.assert_allclose(np.delete(k, 5), np.delete(k_i, 5), rtol=1e-15)
    assert span > 0.9  # it really opens
