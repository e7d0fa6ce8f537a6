"""Disk and Crack: the parameters of a bladed disk and of a blade crack (MODEL.md §1, §3).

Both are frozen equinox Modules. Values are checked by type and by value (`_validate.py`) on the
host when a Module is built from concrete numbers; inside `jit`/`vmap` (traced values) the checks
are skipped, and per-case problems are reported through the solver status instead (see
`_solve.py`).
"""

import math
from typing import Literal

import equinox as eqx
import numpy as np

from .._config import register
from ._contact import AbstractShroudLaw, JenkinsElement, MacroslipFriction, UnilateralSpring
from ._breathing import AbstractBreathingLaw, CosineBreathing
from .._validate import (boolean, choice, float64_solve, host_bool, host_int, instance, integer,
                        is_traced, real, seed as check_seed)


def _host_bound(value) -> float | None:
    """The tightest concrete bound a (possibly batched) disk field gives, None if traced."""
    if is_traced(value):
        return None
    arr = np.asarray(value, dtype=float)
    return float(np.min(arr)) if arr.size else None


# (field, unit, zero allowed?) — zero is meaningless for geometry, masses, blade stiffness, speed;
# zero friction, shroud stiffness, gaps, damping, mistuning or force are legitimate limits.
_DISK_FIELDS = (
    ("length", "m", False), ("width", "m", False), ("thickness", "m", False),
    ("disk_radius", "m", True), ("rpm", "rev/min", False), ("force_amplitude", "N", True),
    ("youngs_modulus", "Pa", False), ("density", "kg/m^3", False), ("damping_ratio", "-", True),
    ("tenon_mass", "kg", False), ("tenon_damping", "N s/m", True), ("tenon_stiffness", "N/m", True),
    ("coupling_stiffness", "N/m", True), ("tenon_friction", "-", True),
    ("tenon_normal_load", "N", True), ("shroud_friction", "-", True),
    ("shroud_normal_load", "N", True), ("shroud_stiffness", "N/m", True), ("gap_left", "m", True),
    ("gap_right", "m", True), ("mistuning_std", "-", True),
)


#: The most blades a Disk may have. Bladed disks in service have tens to a few hundred blades;
#: 10,000 leaves a wide margin, and refuses a typo such as 10**12 at once, before any function allocates N-long arrays (the mistuning draw would try
#: 8 TB). What fits the machine is checked again by every solve (`_solve.check_memory`).
MAX_BLADES = 10_000


@register
class Disk(eqx.Module):
    """A bladed disk: N blades, each a tenon and a blade trunk (MODEL.md §1, Table 1 defaults).

    All fields are SI. A float field takes a real number (Python or numpy; bool, str, complex,
    lists and None are refused with a TypeError, NaN and out-of-range values with a ValueError)
    or a real array, to sweep it under `jax.vmap` (e.g. set with `eqx.tree_at`); `n_blades` and
    `engine_order` are integers (not floats), and they and the law Modules are structural
    (static).

    **Geometry and material:** `length` L, `width` W, `thickness` H of the blade trunk (m);
    `disk_radius` R (m); `youngs_modulus` E (Pa) [choice: 7.1e10, aluminium alloy];
    `poisson_ratio` ν (-); `density` ρ (kg/m³); `damping_ratio` ζ of the trunk (-).

    **Operation:** `n_blades` N (2 … 10,000); `engine_order` E0 of the airflow force; `rpm`
    speed D (rev/min); `force_amplitude` f0 (N).

    **Tenon:** `tenon_mass` m_t (kg), `tenon_damping` c_t (N·s/m), `tenon_stiffness` k_t (N/m),
    `coupling_stiffness` k_g (N/m) between tenons once their gaps close, `tenon_friction` μ_t (-),
    `tenon_normal_load` N_t (N), `gap_left`/`gap_right` δ1/δ2 (m) [choice: 5e-6 each].

    **Shroud:** `shroud_friction` μ_s (-), `shroud_normal_load` N_s (N), `shroud_stiffness` k_s (N/m).

    **Mistuning:** `mistuning_std` σ of the blade stiffness factors (-).

    **Choices:** `spin_softening` uses ξ−1 in k_r (off); `crack_base` is the stiffness the crack
    flexibility is added to, "rotating" k_i (default) or "static" k_0 with the centrifugal part kept.

    **Laws and their regularisation:** `tenon_law` (MacroslipFriction), `gap_law`
    (UnilateralSpring), `shroud_law` (JenkinsElement, or the paper's MemorylessFriction),
    `breathing_law` (CosineBreathing, or ResponseBreathing).
    """

    length: float = 0.095
    width: float = 0.045
    thickness: float = 0.0025
    disk_radius: float = 0.200
    n_blades: int = eqx.field(default=12, static=True, converter=host_int)
    engine_order: int = eqx.field(default=1, static=True, converter=host_int)
    rpm: float = 5000.0
    force_amplitude: float = 30.0
    youngs_modulus: float = 7.1e10
    poisson_ratio: float = 0.33
    density: float = 2800.0
    damping_ratio: float = 0.01
    tenon_mass: float = 0.0272
    tenon_damping: float = 0.1445
    tenon_stiffness: float = 903480.0
    coupling_stiffness: float = 361392.0
    tenon_friction: float = 0.5
    tenon_normal_load: float = 20.0
    shroud_friction: float = 0.5
    shroud_normal_load: float = 10.0
    shroud_stiffness: float = 10000.0
    gap_left: float = 5e-6
    gap_right: float = 5e-6
    mistuning_std: float = 0.01
    spin_softening: bool = eqx.field(default=False, static=True, converter=host_bool)
    crack_base: Literal["rotating", "static"] = eqx.field(default="rotating", static=True)
    tenon_law: MacroslipFriction = MacroslipFriction()
    gap_law: UnilateralSpring = UnilateralSpring()
    shroud_law: AbstractShroudLaw = JenkinsElement()
    breathing_law: AbstractBreathingLaw = CosineBreathing()

    def __check_init__(self):
        for name, unit, zero_ok in _DISK_FIELDS:
            real(f"Disk.{name}", getattr(self, name), unit, low=0.0, low_open=not zero_ok,
                 arrays=True)
        real("Disk.poisson_ratio", self.poisson_ratio, "-", low=0.0, high=0.5, high_open=True,
             arrays=True)
        integer("Disk.n_blades", self.n_blades, low=2, high=MAX_BLADES, unit="blades",
                why="disks in service have up to a few hundred")
        integer("Disk.engine_order", self.engine_order, low=1)
        boolean("Disk.spin_softening", self.spin_softening)
        choice("Disk.crack_base", self.crack_base, ("rotating", "static"))
        instance("Disk.tenon_law", self.tenon_law, MacroslipFriction, "a MacroslipFriction")
        instance("Disk.gap_law", self.gap_law, UnilateralSpring, "a UnilateralSpring")
        instance("Disk.shroud_law", self.shroud_law, AbstractShroudLaw,
                 "an AbstractShroudLaw (JenkinsElement or MemorylessFriction)")
        instance("Disk.breathing_law", self.breathing_law, AbstractBreathingLaw,
                 "an AbstractBreathingLaw (CosineBreathing or ResponseBreathing)")

    @property
    def speed(self) -> float:
        """Rotating speed Ω (rad/s)."""
        return 2 * math.pi * self.rpm / 60

    @property
    def excitation_frequency(self) -> float:
        """Excitation angular frequency ω = E0·Ω (rad/s)."""
        return self.engine_order * self.speed

    @property
    def period(self) -> float:
        """Excitation period T = 2π/ω (s)."""
        return 2 * math.pi / self.excitation_frequency


def one_disk(entry: str, disk: Disk) -> Disk:
    """Check that `disk` is one disk (every float field a number, none an array of several):
    what a solve takes (`simulate`, `sweep`, `montecarlo`, `run_cases`). Arrays of values are
    for `jax.vmap` over the mechanics functions; a solve would fail deep in its trace."""
    _one_value_each(entry, "Disk", disk, [f for f, _, _ in _DISK_FIELDS] + ["poisson_ratio"],
                    "one real number (a solve takes one disk; solve one Disk per value)")
    return disk


def one_case(entry: str, disk: Disk, crack: "Crack | None", seed) -> None:
    """The checks of an entry point that solves one case (`simulate`, `frequency_response`):
    float64 on, one Disk, a Crack (or None) that fits it and is one crack, a mistuning seed."""
    float64_solve(entry)
    instance("disk", disk, Disk, "a bladejax.Disk")
    one_disk(entry, disk)
    if crack is not None:
        instance("crack", crack, Crack, "a bladejax.Crack or None")
        crack.validate(disk).check_one(entry)
    check_seed("seed", seed)


def _one_value_each(entry: str, owner: str, obj, names, allowed: str) -> None:
    """ValueError naming the first field of `obj` among `names` that is an array (not traced)."""
    for name in names:
        value = getattr(obj, name)
        if not is_traced(value) and np.ndim(value) != 0:
            raise ValueError(f"{entry}: {owner}.{name} = {value!r} is an array of shape "
                             f"{np.shape(value)}: allowed {allowed}.")


@register
class Crack(eqx.Module):
    """A breathing edge crack in one blade trunk (MODEL.md §3).

    **Arguments:**

    - `blade`: index of the cracked blade, 0 … N−1 (the paper's blade 1 is index 0).
    - `depth`: crack depth a (m), 0 ≤ a < H; a = 0 is an intact blade.
    - `location`: distance l_c of the crack from the blade tip (m), 0 ≤ l_c ≤ L; larger is closer
      to the root.

    The bounds against the disk (a < H, l_c ≤ L, blade < N) are checked by `validate(disk)`,
    which every solve calls.
    """

    blade: int = 0
    depth: float = 1.3e-3
    location: float = 0.065

    def __check_init__(self):
        # The disk is not known yet: only the bounds that hold for every disk. Arrays (a batch
        # of cracks for `jax.vmap`) are allowed; traced values are not checked.
        real("Crack.depth", self.depth, "m", low=0.0, arrays=True)
        real("Crack.location", self.location, "m", low=0.0, arrays=True)
        integer("Crack.blade", self.blade, low=0, high="N", high_open=True, arrays=True)

    def validate(self, disk: Disk) -> "Crack":
        """Check the crack against the disk: depth in [0, H) (m), location in [0, L] (m),
        blade in [0, N). Returns the crack; raises TypeError/ValueError naming the field, the
        value, the range and the unit. Traced values (inside `jit`/`vmap`) are not checked."""
        instance("disk", disk, Disk, "a bladejax.Disk")
        real("Crack.depth", self.depth, "m", low=0.0, high=_host_bound(disk.thickness),
             high_open=True, arrays=True)
        real("Crack.location", self.location, "m", low=0.0, high=_host_bound(disk.length),
             arrays=True)
        integer("Crack.blade", self.blade, low=0, high=disk.n_blades, high_open=True,
                unit=f"for a disk of {disk.n_blades} blades", arrays=True)
        return self

    def check_one(self, entry: str) -> "Crack":
        """Check that every field is one number (not an array of cracks): what `simulate`
        and `periodic_sensitivities` take."""
        _one_value_each(entry, "Crack", self, ("blade", "depth", "location"),
                        "one number (one crack; a sweep takes several depths and locations)")
        return self
