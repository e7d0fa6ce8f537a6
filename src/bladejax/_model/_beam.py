"""Blade trunk as an Euler–Bernoulli cantilever, first bending mode (MODEL.md §2)."""

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float

from .._validate import seed as check_seed


# First root of cosh(x)·cos(x) = −1 (cantilever, first bending mode), to double precision.
BETA_L = 1.8751040687119611

# Gauss–Legendre nodes on [-1, 1]; the integrands below are smooth, 64 nodes reach round-off.
_GL_NODES, _GL_WEIGHTS = np.polynomial.legendre.leggauss(64)


def gauss_legendre(f, a, b):
    """∫_a^b f(x) dx by 64-point Gauss–Legendre; jittable in a and b."""
    half = 0.5 * (b - a)
    x = 0.5 * (b + a) + half * jnp.asarray(_GL_NODES)
    return half * jnp.sum(jnp.asarray(_GL_WEIGHTS) * f(x))


def _mode_shape(x, length):
    """φ(x) and φ′(x) of the clamped-free beam's first mode (unnormalised)."""
    beta = BETA_L / length
    bl = BETA_L
    sigma = (np.cosh(bl) + np.cos(bl)) / (np.sinh(bl) + np.sin(bl))
    bx = beta * x
    phi = jnp.cosh(bx) - jnp.cos(bx) - sigma * (jnp.sinh(bx) - jnp.sin(bx))
    dphi = beta * (jnp.sinh(bx) + jnp.sin(bx) - sigma * (jnp.cosh(bx) - jnp.cos(bx)))
    return phi, dphi


def blade_mass(disk) -> Float[Array, ""]:
    """Tip-equivalent mass of the blade trunk m_b = (33/140)·ρ·W·H·L (kg), MODEL.md §2."""
    return 33.0 / 140.0 * disk.density * disk.width * disk.thickness * disk.length


def blade_stiffness(disk) -> Float[Array, ""]:
    """Static tip stiffness of the blade trunk k_0 = 3EI/L³ with I = WH³/12 (N/m), MODEL.md §2."""
    inertia = disk.width * disk.thickness**3 / 12.0
    return 3.0 * disk.youngs_modulus * inertia / disk.length**3


def centrifugal_factor(disk) -> Float[Array, ""]:
    """Centrifugal stiffening factor ξ (dimensionless), by quadrature of the mode shape.

    ξ = ∫₀ᴸ [R(L−x) + (L²−x²)/2]·φ′(x)² dx / ∫₀ᴸ φ(x)² dx, MODEL.md §2. With `spin_softening`
    the in-plane softening term is included and ξ−1 is returned.
    """
    length, radius = disk.length, disk.disk_radius

    def numerator(x):
        _, dphi = _mode_shape(x, length)
        return (radius * (length - x) + 0.5 * (length**2 - x**2)) * dphi**2

    def denominator(x):
        phi, _ = _mode_shape(x, length)
        return phi**2

    xi = gauss_legendre(numerator, 0.0, length) / gauss_legendre(denominator, 0.0, length)
    return xi - 1.0 if disk.spin_softening else xi


def centrifugal_stiffness(disk) -> Float[Array, ""]:
    """Centrifugal part of the rotating stiffness ξ·m_b·Ω² (N/m)."""
    return centrifugal_factor(disk) * blade_mass(disk) * disk.speed**2


def rotating_stiffness(disk) -> Float[Array, ""]:
    """Stiffness of the rotating, tuned blade trunk k_r = k_0 + ξ·m_b·Ω² (N/m), MODEL.md §2."""
    return blade_stiffness(disk) + centrifugal_stiffness(disk)


def mistuning_factors(disk, seed: ArrayLike) -> Float[Array, " blades"]:
    """Stiffness mistuning factors δk_i ~ Normal(0, σ²) drawn from an integer `seed` in
    [0, 2**63) (-); a traced seed is not checked."""
    check_seed("seed", seed, arrays=True)
    key = jax.random.PRNGKey(seed)
    return disk.mistuning_std * jax.random.normal(key, (disk.n_blades,))


def mistuned_stiffness(disk, seed: ArrayLike) -> Float[Array, " blades"]:
    """Blade stiffnesses k_i = k_r·(1 + δk_i) of a mistuned disk (N/m), shape (N,), MODEL.md §2."""
    return rotating_stiffness(disk) * (1.0 + mistuning_factors(disk, seed))


def blade_damping(disk) -> Float[Array, ""]:
    """Viscous damping of the trunk c_b = 2ζ√(k_r·m_b), the same on every blade (N·s/m)."""
    return 2.0 * disk.damping_ratio * jnp.sqrt(rotating_stiffness(disk) * blade_mass(disk))
