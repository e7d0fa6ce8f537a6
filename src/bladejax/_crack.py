"""Crack mechanics: Tada's F(γ), crack compliance and open-crack stiffness (MODEL.md §3)."""

import jax.numpy as jnp
from jaxtyping import Array, ArrayLike, Float

from ._beam import blade_stiffness, centrifugal_stiffness, gauss_legendre


def tada_factor(gamma: ArrayLike) -> Float[Array, "..."]:
    """Tada's geometry function F(γ) for a single-edge-notch beam in bending, 0 ≤ γ < 1 (-).

    F(γ) = √(tan(πγ/2)/(πγ/2)) · [0.923 + 0.199(1 − sin(πγ/2))⁴] / cos(πγ/2), MODEL.md §3.
    """
    g = 0.5 * jnp.pi * jnp.asarray(gamma)
    # tan(g)/g → 1 as g → 0; guard the 0/0 without changing the value elsewhere.
    safe = jnp.where(g > 0, g, 1.0)
    ratio = jnp.where(g > 0, jnp.tan(safe) / safe, 1.0)
    return jnp.sqrt(ratio) * (0.923 + 0.199 * (1.0 - jnp.sin(g)) ** 4) / jnp.cos(g)


def crack_compliance(disk, depth: ArrayLike) -> Float[Array, ""]:
    """Rotational compliance of the cracked section c_θ (rad/(N·m)), MODEL.md §3.

    c_θ = 72π(1−ν²)/(E·W·H²) · ∫₀^γ s·F(s)² ds with γ = a/H.
    """
    gamma = depth / disk.thickness
    # s·F(s)² grows like (1 − s)⁻³ as s → 1. With s = 1 − e^(−u) the integrand becomes
    # s·F(s)²·e^(−u), smooth in u (≈ e^(2u)), so Gauss–Legendre stays exact for deep cracks too.
    def in_u(u):
        s = -jnp.expm1(-u)
        return s * tada_factor(s) ** 2 * jnp.exp(-u)

    integral = gauss_legendre(in_u, 0.0, -jnp.log1p(-gamma))
    scale = 72.0 * jnp.pi * (1.0 - disk.poisson_ratio**2)
    return scale / (disk.youngs_modulus * disk.width * disk.thickness**2) * integral


def crack_flexibility(disk, crack) -> Float[Array, ""]:
    """Additional tip flexibility of the cracked blade ΔC = c_θ·l_c² (m/N), MODEL.md §3."""
    return crack_compliance(disk, crack.depth) * crack.location**2


def open_crack_stiffness(disk, crack, k: ArrayLike) -> Float[Array, "..."]:
    """Stiffness of the blade with its crack fully open k_c (N/m), MODEL.md §3.

    `k` is the (mistuned, rotating) stiffness k_i of the blade. With `disk.crack_base ==
    "rotating"` (default), k_c = 1/(1/k_i + ΔC). With "static" the flexibility is added to the
    bending part only, k_c = (k_i/k_r)·[1/(1/k_0 + ΔC) + ξ·m_b·Ω²], so centrifugal stiffening is
    untouched by the crack.
    """
    dc = crack_flexibility(disk, crack)
    if disk.crack_base == "rotating":
        return 1.0 / (1.0 / k + dc)
    k0 = blade_stiffness(disk)
    kcf = centrifugal_stiffness(disk)
    return k / (k0 + kcf) * (1.0 / (1.0 / k0 + dc) + kcf)
