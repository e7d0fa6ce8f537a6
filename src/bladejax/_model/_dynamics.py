"""Equations of motion of the whole bladed disk (MODEL.md §4–6).

The state of a disk of N blades is one array `y` of shape (5, N), rows
`[x_t, x_b, v_t, v_b, w]`: tenon and trunk displacements (m) relative to the rotating disk, their
velocities (m/s) and the shroud slider states (m) between blade i and i+1.

`assemble` turns a Disk, a Crack and a mistuning seed into a `BladedDiskSystem`: the per-case
arrays the right-hand side needs. It is jittable and vmappable in the crack and the seed, which is
how sweeps build their batch.
"""

from typing import NamedTuple

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float

from ._beam import blade_damping, blade_mass, mistuned_stiffness
from ._breathing import AbstractBreathingLaw
from ._contact import AbstractShroudLaw, MacroslipFriction, UnilateralSpring
from ._crack import _open_crack_stiffness
from ._disk import Crack, Disk
from .._validate import instance, seed as check_seed

STATE_ROWS = ("tenon_displacement", "blade_displacement", "tenon_velocity", "blade_velocity",
              "shroud_slider")


class BladedDiskSystem(eqx.Module):
    """Assembled parameters of one disk case, as the equations of motion use them (SI units)."""

    tenon_mass: Float[Array, ""]
    tenon_damping: Float[Array, ""]
    tenon_stiffness: Float[Array, ""]
    coupling_stiffness: Float[Array, ""]
    gap: Float[Array, ""]
    tenon_limit: Float[Array, ""]
    shroud_stiffness: Float[Array, ""]
    shroud_limit: Float[Array, ""]
    blade_mass: Float[Array, ""]
    blade_damping: Float[Array, ""]
    blade_stiffness: Float[Array, " blades"]
    open_stiffness: Float[Array, " blades"]
    force_amplitude: Float[Array, ""]
    frequency: Float[Array, ""]
    cos_phase: Float[Array, " blades"]
    sin_phase: Float[Array, " blades"]
    # The laws' values (slip velocities, smoothing) are arrays like the fields above; what
    # selects code in them (the Jenkins exponent) is static in the law itself.
    tenon_law: MacroslipFriction
    gap_law: UnilateralSpring
    shroud_law: AbstractShroudLaw
    breathing_law: AbstractBreathingLaw

    @property
    def n_blades(self) -> int:
        return self.blade_stiffness.shape[-1]


def assemble(disk: Disk, crack: Crack | None = None, seed: ArrayLike = 0) -> BladedDiskSystem:
    """Build the per-case system of a disk with an optional crack and mistuning `seed`.

    Jittable and vmappable over `crack.depth`, `crack.location`, `crack.blade` and `seed`.
    With `crack=None` every blade is intact (k_c = k_i). The crack must fit the disk (depth in
    [0, H), location in [0, L] (m), blade in [0, N)) and `seed` an integer in [0, 2**63), else a
    ValueError/TypeError; traced values (under `jit`/`vmap`) cannot be checked and are not.
    """
    instance("disk", disk, Disk, "a bladejax.Disk")
    if crack is not None:
        instance("crack", crack, Crack, "a bladejax.Crack or None")
        crack.validate(disk)
    check_seed("seed", seed, arrays=True)
    return _assemble(disk, crack, seed)


def _assemble(disk: Disk, crack: Crack | None, seed: ArrayLike) -> BladedDiskSystem:
    """`assemble` without the host checks: what the library's jitted solves call."""
    n = disk.n_blades
    k = mistuned_stiffness(disk, seed)
    if crack is None:
        k_open = k
    else:
        # depth 0 is the intact blade exactly (1/(1/k) can differ from k in the last bit)
        cracked = (jnp.arange(n) == crack.blade) & (crack.depth > 0)
        k_open = jnp.where(cracked, _open_crack_stiffness(disk, crack, k), k)
    phase = 2.0 * jnp.pi * disk.engine_order * jnp.arange(n) / n
    f = lambda v: jnp.asarray(v, dtype=k.dtype)  # noqa: E731
    return BladedDiskSystem(
        tenon_mass=f(disk.tenon_mass),
        tenon_damping=f(disk.tenon_damping),
        tenon_stiffness=f(disk.tenon_stiffness),
        coupling_stiffness=f(disk.coupling_stiffness),
        gap=f(disk.gap_left + disk.gap_right),
        tenon_limit=f(disk.tenon_friction * disk.tenon_normal_load),
        shroud_stiffness=f(disk.shroud_stiffness),
        shroud_limit=f(disk.shroud_friction * disk.shroud_normal_load),
        blade_mass=f(blade_mass(disk)),
        blade_damping=f(blade_damping(disk)),
        blade_stiffness=k,
        open_stiffness=k_open,
        force_amplitude=f(disk.force_amplitude),
        frequency=f(disk.excitation_frequency),
        cos_phase=jnp.cos(phase).astype(k.dtype),
        sin_phase=jnp.sin(phase).astype(k.dtype),
        tenon_law=jax.tree.map(f, disk.tenon_law),
        gap_law=jax.tree.map(f, disk.gap_law),
        shroud_law=jax.tree.map(f, disk.shroud_law),
        breathing_law=jax.tree.map(f, disk.breathing_law),
    )


class Forces(NamedTuple):
    """All forces of MODEL.md §6 at one instant (N), each of shape (N,)."""

    airflow: Array  # F_i(t) on trunk i
    trunk: Array  # k_i(t)(x_b − x_t) + c_b(ẋ_b − ẋ_t): pulls tenon i towards trunk i
    trunk_stiffness: Array  # k_i(t) (N/m)
    gap_left: Array  # F_L,i, pushes tenon i in +x
    gap_right: Array  # F_R,i, pushes tenon i in −x (= F_L,i+1)
    tenon_friction: Array  # F_t,i, resists tenon sliding
    tenon_support: Array  # c_t ẋ_t + k_t x_t, from the disk on tenon i
    shroud: Array  # P_i between trunk i and i+1: −P_i on i, +P_i on i+1
    slider_rate: Array  # ẇ_i (m/s)


def excitation(frequency: ArrayLike, t: ArrayLike) -> Float[Array, "2 *times"]:
    """(cos ωt, sin ωt) stacked in one array (2, *t.shape), for one time or several.

    Why one array behind an optimisation barrier: XLA fuses the producer of a value into every
    consumer and evaluates a loop fusion element by element, so cos ωt, read by every blade of
    both acceleration rows, was evaluated per element (2026-12-19). The barrier (no op of its
    own in the compiled program) makes the stack one fusion whose result the rows only read;
    the IMEX step evaluates the times of all its stages in one (`FrictionKenCarp4.step`).
    """
    wt = frequency * t
    return jax.lax.optimization_barrier(jnp.stack([jnp.cos(wt), jnp.sin(wt)]))


def _shared(gap: Array) -> tuple[Array, Array]:
    """(F_L,i, F_R,i = F_L,i+1) as exact copies that XLA computes once per stage.

    Why: XLA fuses the producer of a value into every consumer and evaluates a loop fusion
    element by element, so a value read at several places of one fusion is recomputed at each.
    In the optimised HLO of the solve (2026-12-19, jax 0.10.2, CPU) the gap law's softplus was
    evaluated twice per blade in the fusion that writes f_E's rows, for F_L,i and, through the
    roll, for F_R,i. A dot is never fused into its consumers on the CPU, so its operand is
    materialised: `F_L @ M` with a constant 0/1 matrix M of one 1 per column gives both (each
    output entry one product by 1 plus zeros: an exact copy), and the rows' fusion only reads
    them (tests/test_fusion.py). Measured 2026-12-20 (issue 25): stacking [F_L, roll(F_L)]
    behind an optimisation barrier instead saves the dot's op but evaluates the softplus once
    per row, twice per blade, and `jnp.roll` as a gather (fused, one op less per roll) stops
    the rows' fusion vectorising: f_E 781 against 404 ns CPU per case (benchmarks/LOG.md).
    """
    n = gap.shape[-1]
    m = np.concatenate([np.eye(n), np.roll(np.eye(n), 1, axis=0)], axis=1)  # col n+i: F_L,i+1
    out = gap @ jnp.asarray(m, gap.dtype)
    return out[..., :n], out[..., n:]


def forces(t: ArrayLike, y: Float[Array, "5 blades"], system: BladedDiskSystem,
           trig: Array | None = None) -> Forces:
    """Evaluate every force of the equations of motion at time `t` (s, a scalar) and state `y`.
    `trig`: `excitation(system.frequency, t)` if already computed (else computed here)."""
    s = system
    xt, xb, vt, vb, w = y
    # cos(ωt + φ_i) from one cos and one sin of ωt, not N of them (`excitation`).
    cos_wt, sin_wt = excitation(s.frequency, jnp.reshape(t, ())) if trig is None else trig
    # F_R,i and F_L,i+1 are one force: action = reaction.
    gap = s.gap_law.force(jnp.roll(xt, 1) - xt - s.gap, s.coupling_stiffness)
    gap_left, gap_right = _shared(gap)
    cos_force = cos_wt * s.cos_phase - sin_wt * s.sin_phase
    bending = xb - xt
    k = s.breathing_law.stiffness(cos_force, bending, s.blade_stiffness, s.open_stiffness)
    trunk = k * bending + s.blade_damping * (vb - vt)
    friction = s.tenon_law.force(vt, s.tenon_limit)
    d, d_dot = shroud_kinematics(y)
    shroud, slider_rate = s.shroud_law.force(d, d_dot, w, s.shroud_stiffness, s.shroud_limit)
    return Forces(
        airflow=s.force_amplitude * cos_force,
        trunk=trunk,
        trunk_stiffness=k,
        gap_left=gap_left,
        gap_right=gap_right,
        tenon_friction=friction,
        tenon_support=s.tenon_damping * vt + s.tenon_stiffness * xt,
        shroud=shroud,
        slider_rate=slider_rate,
    )


# The split of the equations of motion into a non-stiff and a stiff part, f = f_E + f_I, for
# the IMEX integrator (_integrators.py): f_I holds the tenon friction (row v_t: its regularised
# law is the stiff term, a damper of rate μN/(v_s·m_t) while a tenon sticks) and, optionally, the
# shroud slider rate (row w); f_E everything else. `equations_of_motion` is their sum, so the
# model is written once.


def shroud_kinematics(y: Float[Array, "5 blades"]) -> tuple[Array, Array]:
    """Relative displacement d_i = x_b,i − x_b,i+1 (m) and velocity ḋ_i (m/s) of each shroud."""
    return y[1] - jnp.roll(y[1], -1), y[3] - jnp.roll(y[3], -1)


def _slider_rate(y, system: BladedDiskSystem) -> Array:
    d, d_dot = shroud_kinematics(y)
    return system.shroud_law.slider_rate(d, d_dot, y[4], system.shroud_stiffness,
                                         system.shroud_limit)[0]


def explicit_rhs(t: ArrayLike, y: Float[Array, "5 blades"], system: BladedDiskSystem,
                 implicit_slider: bool = False, trig: Array | None = None
                 ) -> Float[Array, "5 blades"]:
    """Non-stiff part f_E of the equations of motion: everything but the tenon friction (and
    the slider rate, if `implicit_slider`). `trig`: as `forces`'s."""
    f = forces(t, y, system, trig)  # its friction and slider rate are dead code under jit
    tenon_acc = (f.trunk - f.tenon_support + f.gap_left - f.gap_right) / system.tenon_mass
    blade_acc = (f.airflow - f.trunk - f.shroud + jnp.roll(f.shroud, 1)) / system.blade_mass
    w_rate = jnp.zeros_like(y[4]) if implicit_slider else _slider_rate(y, system)
    return jnp.stack([y[2], y[3], tenon_acc, blade_acc, w_rate])


def implicit_rhs(t: ArrayLike, y: Float[Array, "5 blades"], system: BladedDiskSystem,
                 implicit_slider: bool = False) -> Float[Array, "5 blades"]:
    """Stiff part f_I: −F_t(v_t)/m_t in the v_t row and, if `implicit_slider`, the slider rate
    ẇ in the w row; zero elsewhere."""
    del t
    zero = jnp.zeros_like(y[0])
    friction = -system.tenon_law.force(y[2], system.tenon_limit) / system.tenon_mass
    w_rate = _slider_rate(y, system) if implicit_slider else zero
    return jnp.stack([zero, zero, friction, zero, w_rate])


def equations_of_motion(t: ArrayLike, y: Float[Array, "5 blades"],
                        system: BladedDiskSystem) -> Float[Array, "5 blades"]:
    """Right-hand side dy/dt of the disk (MODEL.md §6); pure, jittable, vmappable.

    Tenon i: m_t ẍ_t = −c_t ẋ_t − k_t x_t + [k_i(t)(x_b − x_t) + c_b(ẋ_b − ẋ_t)] + F_L − F_R − F_t
    Trunk i: m_b ẍ_b = F_i(t) − [k_i(t)(x_b − x_t) + c_b(ẋ_b − ẋ_t)] − P_i + P_{i−1}

    Built as `explicit_rhs + implicit_rhs`, the split the IMEX solver integrates.
    """
    return explicit_rhs(t, y, system) + implicit_rhs(t, y, system)


def power_balance(t: ArrayLike, y: Float[Array, "5 blades"],
                  system: BladedDiskSystem) -> tuple[Array, Array, Array]:
    """Instantaneous powers (W), summed over the disk: (airflow input, dissipation, parametric).

    Dissipation: viscous trunk and tenon damping, tenon friction, and the net power P·ḋ taken by
    the shroud contacts (for the Jenkins element this is slider dissipation P·ẇ plus the rate of
    its spring energy, which is periodic, so the period integral is the slider dissipation).
    Parametric: +½·k̇_i(t)·(x_b − x_t)², the power of a time-varying (breathing) stiffness. With
    E the mechanical energy, dE/dt = input − dissipation + parametric; over a steady period the
    integral of the right side vanishes (MODEL.md §6; checked over a steady period by
    tests/test_dynamics.py::test_energy_balance_over_steady_period).
    """
    f = forces(t, y, system)
    xt, xb, vt, vb, _ = y
    rel_v = vb - vt
    rel_shroud_v = vb - jnp.roll(vb, -1)
    dissipation = (system.blade_damping * rel_v**2 + system.tenon_damping * vt**2
                   + f.tenon_friction * vt + f.shroud * (rel_shroud_v))
    k_dot = jax.jvp(lambda tt: forces(tt, y, system).trunk_stiffness, (t,), (jnp.ones_like(t),))[1]
    parametric = 0.5 * k_dot * (xb - xt) ** 2  # d(½k b²)/dt − k b ḃ
    return jnp.sum(f.airflow * vb), jnp.sum(dissipation), jnp.sum(parametric)


def breathing_stiffness(t: ArrayLike, system: BladedDiskSystem,
                        y: Float[Array, "5 blades"] | None = None) -> Float[Array, " blades"]:
    """Stiffness of every trunk k_i(t) at time `t` (s) under the disk's breathing law (N/m).

    The cosine law needs only `t`; the response-driven law reads the bending x_b − x_t from the
    state `y` (zero state if omitted, i.e. a crack at rest is half open under that law).
    The crack is the one `assemble` checked against the disk when it built `system`.
    """
    instance("system", system, BladedDiskSystem, "a BladedDiskSystem (from bladejax.assemble)")
    if y is None:
        y = jnp.zeros((5, system.n_blades), dtype=system.blade_stiffness.dtype)
    return forces(t, y, system).trunk_stiffness
