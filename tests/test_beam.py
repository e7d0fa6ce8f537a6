"""Blade trunk mechanics (MODEL.md §2) against hand formulas and independent scipy quadrature."""

import math

import jax
import numpy as np
import pytest
from scipy.integrate import quad
from scipy.optimize import brentq

import bladejax

DEFAULT = bladejax.Disk()
OTHER = bladejax.Disk(length=0.12, width=0.03, thickness=0.004, disk_radius=0.35, rpm=3000.0,
                      density=7800.0, youngs_modulus=2.1e11)


def _hand_mass(disk):
    return 33.0 / 140.0 * disk.density * disk.width * disk.thickness * disk.length


def _hand_k0(disk):
    return 3.0 * disk.youngs_modulus * (disk.width * disk.thickness**3 / 12.0) / disk.length**3


def _reference_xi(length, radius):
    """ξ of MODEL.md §2 by scipy quad, βL by brentq on cosh·cos + 1 (independent of the code)."""
    beta_l = brentq(lambda x: math.cosh(x) * math.cos(x) + 1.0, 1.0, 3.0, xtol=1e-15, rtol=1e-15)
    sigma = (math.cosh(beta_l) + math.cos(beta_l)) / (math.sinh(beta_l) + math.sin(beta_l))
    beta = beta_l / length

    def phi(x):
        bx = beta * x
        return math.cosh(bx) - math.cos(bx) - sigma * (math.sinh(bx) - math.sin(bx))

    def dphi(x):
        bx = beta * x
        return beta * (math.sinh(bx) + math.sin(bx) - sigma * (math.cosh(bx) - math.cos(bx)))

    num = quad(lambda x: (radius * (length - x) + 0.5 * (length**2 - x**2)) * dphi(x) ** 2,
               0.0, length, epsabs=0.0, epsrel=1e-13, limit=200)[0]
    den = quad(lambda x: phi(x) ** 2, 0.0, length, epsabs=0.0, epsrel=1e-13, limit=200)[0]
    return num / den, beta_l, sigma


def test_mode_constants():
    xi, beta_l, sigma = _reference_xi(DEFAULT.length, DEFAULT.disk_radius)
    assert beta_l == pytest.approx(1.8751, abs=1e-4)
    assert sigma == pytest.approx(0.734, abs=1e-3)


@pytest.mark.parametrize("disk", [DEFAULT, OTHER], ids=["default", "other"])
def test_mass_and_static_stiffness(disk):
    assert float(bladejax.blade_mass(disk)) == pytest.approx(_hand_mass(disk), rel=1e-13)
    assert float(bladejax.blade_stiffness(disk)) == pytest.approx(_hand_k0(disk), rel=1e-13)


def test_default_mass_and_static_stiffness_values():
    # Hand arithmetic: m_b = 33/140·2800·0.045·0.0025·0.095, k_0 = 3·7.1e10·(0.045·0.0025³/12)/0.095³.
    assert float(bladejax.blade_mass(DEFAULT)) == pytest.approx(0.00705375, rel=1e-12)
    assert float(bladejax.blade_stiffness(DEFAULT)) == pytest.approx(14557.0, rel=1e-4)


@pytest.mark.parametrize("disk", [DEFAULT, OTHER], ids=["default", "other"])
def test_centrifugal_factor_matches_quadrature(disk):
    xi_ref, _, _ = _reference_xi(disk.length, disk.disk_radius)
    assert float(bladejax.centrifugal_factor(disk)) == pytest.approx(xi_ref, rel=1e-10)


def test_centrifugal_factor_default_value():
    xi_ref, _, _ = _reference_xi(DEFAULT.length, DEFAULT.disk_radius)
    assert xi_ref == pytest.approx(4.50, abs=0.005)  # MODEL.md §2
    assert float(bladejax.centrifugal_factor(DEFAULT)) == pytest.approx(4.50, abs=0.005)


def test_rotating_stiffness_and_frequency():
    xi_ref, _, _ = _reference_xi(DEFAULT.length, DEFAULT.disk_radius)
    omega = 2 * math.pi * DEFAULT.rpm / 60
    k_r_ref = _hand_k0(DEFAULT) + xi_ref * _hand_mass(DEFAULT) * omega**2
    k_r = float(bladejax.rotating_stiffness(DEFAULT))
    assert k_r == pytest.approx(k_r_ref, rel=1e-10)
    assert k_r == pytest.approx(23260.0, rel=2e-4)  # MODEL.md §2
    f_r = math.sqrt(k_r / _hand_mass(DEFAULT)) / (2 * math.pi)
    assert f_r == pytest.approx(289.0, abs=0.5)
    # c_b = 2ζ√(k_r·m_b)
    c_b_ref = 2 * DEFAULT.damping_ratio * math.sqrt(k_r_ref * _hand_mass(DEFAULT))
    assert float(bladejax.blade_damping(DEFAULT)) == pytest.approx(c_b_ref, rel=1e-10)


def test_rotating_stiffness_depends_on_speed():
    slow = bladejax.Disk(rpm=1.0)
    fast = bladejax.Disk(rpm=10000.0)
    k0 = _hand_k0(DEFAULT)
    assert float(bladejax.rotating_stiffness(slow)) == pytest.approx(k0, rel=1e-6)
    xi_ref, _, _ = _reference_xi(DEFAULT.length, DEFAULT.disk_radius)
    expected = k0 + xi_ref * _hand_mass(DEFAULT) * (2 * math.pi * 10000.0 / 60) ** 2
    assert float(bladejax.rotating_stiffness(fast)) == pytest.approx(expected, rel=1e-10)


def test_spin_softening_gives_xi_minus_one():
    soft = bladejax.Disk(spin_softening=True)
    xi_ref, _, _ = _reference_xi(DEFAULT.length, DEFAULT.disk_radius)
    assert float(bladejax.centrifugal_factor(soft)) == pytest.approx(xi_ref - 1.0, rel=1e-10)
    omega = soft.speed
    expected = _hand_k0(soft) + (xi_ref - 1.0) * _hand_mass(soft) * omega**2
    assert float(bladejax.rotating_stiffness(soft)) == pytest.approx(expected, rel=1e-10)


def test_mistuned_stiffness_shape_and_reproducibility():
    k = np.asarray(bladejax.mistuned_stiffness(DEFAULT, 3))
    assert k.shape == (DEFAULT.n_blades,)
    assert np.all(np.isfinite(k))
    np.testing.assert_array_equal(k, np.asarray(bladejax.mistuned_stiffness(DEFAULT, 3)))
    other = np.asarray(bladejax.mistuned_stiffness(DEFAULT, 4))
    assert np.max(np.abs(other - k)) > 1e-4 * float(bladejax.rotating_stiffness(DEFAULT))
    # Other blade counts give other shapes.
    assert bladejax.mistuned_stiffness(bladejax.Disk(n_blades=5), 3).shape == (5,)


def test_zero_mistuning_gives_tuned_disk():
    disk = bladejax.Disk(mistuning_std=0.0)
    k = np.asarray(bladejax.mistuned_stiffness(disk, 7))
    np.testing.assert_array_equal(k, np.full(disk.n_blades, float(bladejax.rotating_stiffness(disk))))


@pytest.mark.parametrize("sigma", [0.01, 0.05])
def test_mistuning_statistics(sigma):
    """δk_i = k_i/k_r − 1 ~ Normal(0, σ²), independent across blades (over 500 seeds × 12 blades).

    Tolerances are 5 standard errors: the sample std has relative standard error 1/√(2n) ≈ 1.3%,
    the mean σ/√n, a correlation coefficient 1/√seeds."""
    disk = bladejax.Disk(mistuning_std=sigma)
    seeds = np.arange(500)
    k = np.asarray(jax.vmap(lambda s: bladejax.mistuned_stiffness(disk, s))(seeds))
    delta = k / float(bladejax.rotating_stiffness(disk)) - 1.0
    n = delta.size
    assert abs(delta.std(ddof=1) / sigma - 1.0) < 5.0 / math.sqrt(2 * n)
    assert abs(delta.mean()) < 5.0 * sigma / math.sqrt(n)
    corr = np.corrcoef(delta[:, 0], delta[:, 1])[0, 1]
    assert abs(corr) < 5.0 / math.sqrt(len(seeds))
    # Per-blade std (across seeds) is σ too: blades are identically distributed.
    per_blade = delta.std(axis=0, ddof=1) / sigma
    assert np.all(np.abs(per_blade - 1.0) < 5.0 / math.sqrt(2 * len(seeds)))
    # Gaussian, not e.g. uniform: kurtosis ≈ 3 (standard error √(24/n)).
    z = (delta - delta.mean()) / delta.std()
    assert abs(np.mean(z**4) - 3.0) < 5.0 * math.sqrt(24.0 / n)
