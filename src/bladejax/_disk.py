"""Disk and Crack: the parameters of a bladed disk and of a blade crack (MODEL.md §1, §3).

Both are frozen equinox Modules. Values are checked on the host when a Module is built from
concrete numbers; inside `jit`/`vmap` (traced values) the checks are skipped, and per-case problems
are reported through the solver status instead (see `_solve.py`).
"""

import math
from typing import Literal

import equinox as eqx
import jax
import numpy as np

from ._contact import AbstractShroudLaw, JenkinsElement, MacroslipFriction, UnilateralSpring
from ._breathing import AbstractBreathingLaw, CosineBreathing


def _concrete(value):
    """The value as a numpy array, or None if it is traced (no host check possible)."""
    if isinstance(value, jax.core.Tracer):
        return None
    try:
        return np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        return None


def _check(name: str, value, unit: str, *, positive: bool, upper: float | None = None,
           upper_open: bool = False, owner: str = "Disk"):
    arr = _concrete(value)
    if arr is None:
        return
    low = "> 0" if positive else ">= 0"
    if upper is None:
        allowed = f"{'(0' if positive else '[0'}, inf)"
    else:
        allowed = f"{'(0' if positive else '[0'}, {upper:g}{')' if upper_open else ']'}"
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{owner}.{name} = {value!r} {unit} must be finite (got NaN or inf): "
                         f"allowed {allowed} {unit}.")
    bad_low = np.any(arr <= 0) if positive else np.any(arr < 0)
    bad_high = upper is not None and (np.any(arr >= upper) if upper_open else np.any(arr > upper))
    if bad_low or bad_high:
        raise ValueError(
            f"{owner}.{name} = {value!r} {unit} is out of range: allowed {allowed} {unit}"
            + ("" if bad_high else f" (must be {low})") + "."
        )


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


class Disk(eqx.Module):
    """A bladed disk: N blades, each a tenon and a blade trunk (MODEL.md §1, Table 1 defaults).

    All fields are SI. Scalar fields may be replaced by arrays (e.g. with `eqx.tree_at`) to sweep
    them under `jax.vmap`; `n_blades`, `engine_order` and the law Modules are structural (static).

    **Geometry and material:** `length` L, `width` W, `thickness` H of the blade trunk (m);
    `disk_radius` R (m); `youngs_modulus` E (Pa) [choice: 7.1e10, aluminium alloy];
    `poisson_ratio` ν (-); `density` ρ (kg/m³); `damping_ratio` ζ of the trunk (-).

    **Operation:** `n_blades` N; `engine_order` E0 of the airflow force; `rpm` speed D (rev/min);
    `force_amplitude` f0 (N).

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
    n_blades: int = eqx.field(default=12, static=True)
    engine_order: int = eqx.field(default=1, static=True)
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
    spin_softening: bool = eqx.field(default=False, static=True)
    crack_base: Literal["rotating", "static"] = eqx.field(default="rotating", static=True)
    tenon_law: MacroslipFriction = MacroslipFriction()
    gap_law: UnilateralSpring = UnilateralSpring()
    shroud_law: AbstractShroudLaw = JenkinsElement()
    breathing_law: AbstractBreathingLaw = CosineBreathing()

    def __check_init__(self):
        for name, unit, zero_ok in _DISK_FIELDS:
            _check(name, getattr(self, name), unit, positive=not zero_ok)
        _check("poisson_ratio", self.poisson_ratio, "-", positive=False, upper=0.5, upper_open=True)
        for name in ("n_blades", "engine_order"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
                raise ValueError(f"Disk.{name} = {value!r} must be an integer.")
        if self.n_blades < 2:
            raise ValueError(f"Disk.n_blades = {self.n_blades} is out of range: allowed [2, inf) blades.")
        if self.engine_order < 1:
            raise ValueError(
                f"Disk.engine_order = {self.engine_order} is out of range: allowed [1, inf)."
            )
        if self.crack_base not in ("rotating", "static"):
            raise ValueError(f"Disk.crack_base = {self.crack_base!r}: allowed 'rotating' or 'static'.")
        if not isinstance(self.shroud_law, AbstractShroudLaw):
            raise ValueError(f"Disk.shroud_law = {self.shroud_law!r} must be an AbstractShroudLaw.")
        if not isinstance(self.breathing_law, AbstractBreathingLaw):
            raise ValueError(
                f"Disk.breathing_law = {self.breathing_law!r} must be an AbstractBreathingLaw."
            )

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
        _check("depth", self.depth, "m", positive=False, owner="Crack")
        _check("location", self.location, "m", positive=False, owner="Crack")
        blade = _concrete(self.blade)
        if blade is not None and (np.any(blade < 0) or np.any(blade != np.round(blade))):
            raise ValueError(f"Crack.blade = {self.blade!r} must be a whole number in [0, N).")

    def validate(self, disk: Disk) -> "Crack":
        """Check the crack against the disk's bounds; returns the crack, raises ValueError."""
        _check("depth", self.depth, "m", positive=False, upper=_concrete(disk.thickness).item()
               if _concrete(disk.thickness) is not None else None, upper_open=True, owner="Crack")
        _check("location", self.location, "m", positive=False,
               upper=_concrete(disk.length).item() if _concrete(disk.length) is not None else None,
               owner="Crack")
        blade = _concrete(self.blade)
        if blade is not None and np.any(blade >= disk.n_blades):
            raise ValueError(
                f"Crack.blade = {self.blade!r} is out of range: allowed [0, {disk.n_blades - 1}] "
                f"for a disk of {disk.n_blades} blades."
            )
        return self
