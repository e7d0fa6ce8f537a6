"""Crack mechanics: Tada's F(γ), crack compliance and open-crack stiffness (MODEL.md §3).

Each public function checks its input on the host (a crack that does not fit the disk is a
ValueError naming the field, the value, the range and the unit, as `simulate` says it) and then
calls its private, unchecked twin. The twins are what the library's own jitted code calls; the
public functions may be jitted or vmapped too, but traced values cannot be checked and are
passed through unchecked (MODEL.md §3 gives the ranges: 0 ≤ a < H, 0 ≤ l_c ≤ L).
"""

import jax.numpy as jnp
from jaxtyping import Array, ArrayLike, Float

from ._beam import blade_stiffness, centrifugal_stiffness, gauss_legendre
from ._disk import Crack, Disk, _host_bound
from .._validate import instance, real


def _check_disk_crack(disk, crack) -> None:
    instance("disk", disk, Disk, "a bladejax.Disk")
    instance("crack", crack, Crack, "a bladejax.Crack")
    crack.validate(disk)


def tada_factor(gamma: ArrayLike) -> Float[Array, "..."]:
    """Tada's geometry function F(γ) for a single-edge-notch beam in bending, 0 ≤ γ < 1 (-).

    F(γ) = √(tan(πγ/2)/(πγ/2)) · [0.923 + 0.199(1 − sin(πγ/2))⁴] / cos(πγ/2), MODEL.md §3.
    `gamma` = a/H may be an array; outside [0, 1) it is a ValueError (not checked if traced).
    """
    real("gamma", gamma, "-", low=0.0, high=1.0, high_open=True, arrays=True)
    return _tada_factor(gamma)


def _tada_factor(gamma):
    g = 0.5 * jnp.pi * jnp.asarray(gamma)
    # tan(g)/g → 1 as g → 0; guard the 0/0 without changing the value elsewhere.
    safe = jnp.where(g > 0, g, 1.0)
    ratio = jnp.where(g > 0, jnp.tan(safe) / safe, 1.0)
    return jnp.sqrt(ratio) * (0.923 + 0.199 * (1.0 - jnp.sin(g)) ** 4) / jnp.cos(g)


def crack_compliance(disk: Disk, depth: ArrayLike) -> Float[Array, ""]:
    """Rotational compliance of the cracked section c_θ (rad/(N·m)), MODEL.md §3.

    c_θ = 72π(1−ν²)/(E·W·H²) · ∫₀^γ s·F(s)² ds with γ = a/H; `depth` a (m) in [0, H).
    """
    instance("disk", disk, Disk, "a bladejax.Disk")
    real("depth", depth, "m", low=0.0, high=_host_bound(disk.thickness), high_open=True,
         arrays=True)
    return _crack_compliance(disk, depth)


def _crack_compliance(disk, depth):
    gamma = depth / disk.thickness
    # s·F(s)² grows like (1 − s)⁻³ as s → 1. With s = 1 − e^(−u) the integrand becomes
    # s·F(s)²·e^(−u), smooth in u (≈ e^(2u)), so Gauss–Legendre stays exact for deep cracks too.
    def in_u(u):
        s = -jnp.expm1(-u)
        return s * _tada_factor(s) ** 2 * jnp.exp(-u)

    integral = gauss_legendre(in_u, 0.0, -jnp.log1p(-gamma))
    scale = 72.0 * jnp.pi * (1.0 - disk.poisson_ratio**2)
    return scale / (disk.youngs_modulus * disk.width * disk.thickness**2) * integral


def crack_flexibility(disk: Disk, crack: Crack) -> Float[Array, ""]:
    """Additional tip flexibility of the cracked blade ΔC = c_θ·l_c² (m/N), MODEL.md §3.

    The crack must fit the disk (depth in [0, H), location in [0, L], blade in [0, N)).
    """
    _check_disk_crack(disk, crack)
    return _crack_flexibility(disk, crack)


def _crack_flexibility(disk, crack):
    return _crack_compliance(disk, crack.depth) * crack.location**2


def open_crack_stiffness(disk: Disk, crack: Crack, k: ArrayLike) -> Float[Array, "..."]:
    """Stiffness of the blade with its crack fully open k_c (N/m), MODEL.md §3.

    `k` is the (mistuned, rotating) stiffness k_i of the blade. With `disk.crack_base ==
    "rotating"` (default), k_c = 1/(1/k_i + ΔC). With "static" the flexibility is added to the
    bending part only, k_c = (k_i/k_r)·[1/(1/k_0 + ΔC) + ξ·m_b·Ω²], so centrifugal stiffening is
    untouched by the crack. The crack must fit the disk; `k` > 0.
    """
    _check_disk_crack(disk, crack)
    real("k", k, "N/m", low=0.0, low_open=True, arrays=True)
    return _open_crack_stiffness(disk, crack, k)


def _open_crack_stiffness(disk, crack, k):
    dc = _crack_flexibility(disk, crack)
    if disk.crack_base == "rotating":
        return 1.0 / (1.0 / k + dc)
    k0 = blade_stiffness(disk)
    kcf = centrifugal_stiffness(disk)
    return k / (k0 + kcf) * (1.0 / (1.0 / k0 + dc) + kcf)
