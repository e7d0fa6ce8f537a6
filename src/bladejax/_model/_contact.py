"""Contact laws of the blade roots and shrouds (MODEL.md §5).

Each law is a small equinox Module with one method. The exact (non-smooth) law is offered as
`exact(...)`; the engine integrates `force(...)`, a smooth regularisation whose sharpness is a field.
As the sharpness grows the regularised law tends to the exact one (tests/test_contact.py).
"""

import abc

import equinox as eqx
import jax
import jax.numpy as jnp
from jaxtyping import Array, ArrayLike, Float

from .._config import register
from .._validate import host_float, real


@register
class MacroslipFriction(eqx.Module):
    """Tenon–mortise dry friction, macroslip (Coulomb) law F = μN·sgn(v) (MODEL.md §5).

    Regularised as F = μN·tanh(v / slip_velocity). Below `slip_velocity` the contact acts as a
    viscous damper of coefficient μN / slip_velocity; that coefficient, over the tenon mass, sets the
    stiffness of the equations of motion (and so the explicit step size).

    **Arguments:**

    - `slip_velocity`: velocity scale of the regularisation (m/s); sharpness is its inverse.
      The default 2e-5 m/s keeps every feature of the standard case (each blade's amplitude and
      1x–5x, the healthy disk's 2x floor, the crack's 2x indicator) within 1 % of its limit
      v → 0, with the Jenkins exponent 400 (docs/regularisation.md). The error is first order
      in v: 1e-3 m/s, the default until 2026-12, left the 2x floor 11 % low at 1/5 of the
      steps.
    """

    slip_velocity: float = 2e-5

    def __check_init__(self):
        real("MacroslipFriction.slip_velocity", self.slip_velocity, "m/s", low=0.0,
             low_open=True, arrays=True)

    def force(self, velocity: ArrayLike, limit: ArrayLike) -> Float[Array, "..."]:
        """Regularised friction force (N) for a sliding `velocity` (m/s) and a limit μN (N)."""
        return limit * jnp.tanh(velocity / self.slip_velocity)

    def exact(self, velocity: ArrayLike, limit: ArrayLike) -> Float[Array, "..."]:
        """Exact macroslip force (N): μN·sgn(v)."""
        return limit * jnp.sign(velocity)


@register
class UnilateralSpring(eqx.Module):
    """Compression-only spring closing a gap: F = k·max(u, 0) (MODEL.md §5, tenon coupling).

    Regularised as F = k·s·log(1 + exp(u/s)) (a softplus of width `smoothing`), which is convex,
    never negative, and within k·s·log 2 of the exact force everywhere.

    **Arguments:**

    - `smoothing`: width s of the softplus (m); sharpness is its inverse.
    """

    smoothing: float = 1e-8

    def __check_init__(self):
        real("UnilateralSpring.smoothing", self.smoothing, "m", low=0.0, low_open=True,
             arrays=True)

    def force(self, penetration: ArrayLike, stiffness: ArrayLike) -> Float[Array, "..."]:
        """Regularised contact force (N) for a `penetration` u (m) past the gap."""
        s = self.smoothing
        return stiffness * s * jnp.logaddexp(jnp.asarray(penetration) / s, 0.0)

    def exact(self, penetration: ArrayLike, stiffness: ArrayLike) -> Float[Array, "..."]:
        """Exact compression-only force (N)."""
        return stiffness * jnp.maximum(penetration, 0.0)


class AbstractShroudLaw(eqx.Module):
    """A shroud contact law between neighbouring blades (MODEL.md §5).

    `force(d, d_dot, w, stiffness, limit)` returns the contact force P (N) on the relative
    displacement d = x_b,i − x_b,i+1 (m) and the rate of the slider state ẇ (m/s). Laws without
    memory return ẇ = 0 and leave w unused. `slider_rate` returns ẇ and its derivative ∂ẇ/∂w
    (elementwise), for the implicit slider of `IMEX`.
    """

    @abc.abstractmethod
    def force(self, d, d_dot, w, stiffness, limit):
        raise NotImplementedError

    @abc.abstractmethod
    def slider_rate(self, d, d_dot, w, stiffness, limit):
        raise NotImplementedError


def _slider_rate_by_jvp(law, d, d_dot, w, stiffness, limit):
    """(ẇ, ∂ẇ/∂w) of `law.force` by forward differentiation."""
    return jax.jvp(lambda ww: law.force(d, d_dot, ww, stiffness, limit)[1], (w,),
                   (jnp.ones_like(w),))


@register
class JenkinsElement(AbstractShroudLaw):
    """Spring k_s in series with a Coulomb slider of limit μ_s·N_s (NLvib's `elasticDryFriction`).

    P = k_s(d − w). Exact law: the slider sticks (ẇ = 0) while |P| < μN and slips (ẇ = ḋ) at the
    limit while loading further. Regularised (a Bouc–Wen element with β = γ = ½) as

        ẇ = |P/μN|^n · ḋ   while P·ḋ > 0 (loading),   ẇ = 0 otherwise,

    so the force approaches the limit without crossing it; as the `exponent` n → ∞ it tends to the
    exact stick–slip law. With a zero limit the slider slides freely and P = 0.

    **Arguments:**

    - `exponent`: sharpness n of the stick-to-slip transition (dimensionless, ≥ 1). The
      default 400 keeps single blades' 2x within about 0.5 % of the limit n → ∞ (50, the
      default until 2026-12, left them up to 10 % off); a larger n costs no measurable steps
      (docs/regularisation.md).
    """

    # Static: it selects code (a whole number takes the integer-power fast path of
    # `slider_rate`), so each exponent compiles once; a law's other values are inputs of the
    # compiled solve (`_solve.traced_disk`).
    exponent: float = eqx.field(default=400.0, static=True, converter=host_float)

    def __check_init__(self):
        real("JenkinsElement.exponent", self.exponent, "-", low=1.0, arrays=True)

    def force(self, d, d_dot, w, stiffness, limit):
        has_friction = limit > 0
        safe_limit = jnp.where(has_friction, limit, 1.0)
        p = stiffness * (d - w)
        # |P| ≤ μN in the exact law and in the exact solution of this one; a trial step of the
        # integrator can overshoot, and |P/μN|^n with n ≫ 1 would then explode (a stiff stall).
        # Capping the ratio at 1 keeps the slip rate at most |ḋ| without changing the law below.
        ratio = jnp.minimum(jnp.abs(p / safe_limit), 1.0)
        # ½(ḋ + |ḋ|·sgn P) is ḋ when loading (P and ḋ of one sign) and 0 when unloading.
        loading_rate = 0.5 * (d_dot + jnp.abs(d_dot) * jnp.sign(p))
        w_dot = jnp.where(has_friction, ratio**self.exponent * loading_rate, d_dot)
        return jnp.where(has_friction, p, 0.0), w_dot

    def slider_rate(self, d, d_dot, w, stiffness, limit):
        """With a whole-number exponent n the power is taken by repeated multiplication
        (`lax.integer_pow`) instead of exp(n·log), and the derivative in closed form; the value
        is `force`'s to rounding (tests/test_integrators.py). Otherwise by `jax.jvp`."""
        if not (float(self.exponent).is_integer() and self.exponent >= 1):
            return _slider_rate_by_jvp(self, d, d_dot, w, stiffness, limit)
        n = int(self.exponent)
        has_friction = limit > 0
        safe_limit = jnp.where(has_friction, limit, 1.0)
        p = stiffness * (d - w)
        sign_p = jnp.sign(p)
        raw = jnp.abs(p / safe_limit)
        ratio = jnp.minimum(raw, 1.0)  # as `force`: |P/μN| capped at 1
        loading_rate = 0.5 * (d_dot + jnp.abs(d_dot) * sign_p)
        ratio_n1 = jax.lax.integer_pow(ratio, n - 1)
        rate = jnp.where(has_friction, ratio_n1 * ratio * loading_rate, d_dot)
        slope = jnp.where(raw < 1.0, -n * ratio_n1 * (stiffness / safe_limit) * sign_p, 0.0)
        drate = jnp.where(has_friction, slope * loading_rate, 0.0)
        return rate, drate


@register
class MemorylessFriction(AbstractShroudLaw):
    """The paper's memoryless shroud law: F = k_s·d while |k_s·d| < μN, else μN·sgn(ḋ).

    Regularised as a smooth blend, with weight λ = ½(1 − tanh((|k_s d| − μN)/(μN/sharpness))),
    of the stuck spring force and the slip force μN·tanh(ḋ/slip_velocity). It keeps no slider state.

    **Arguments:**

    - `sharpness`: inverse relative width of the stick/slip blend (dimensionless).
    - `slip_velocity`: velocity scale of the slip-force sign (m/s).
    """

    # Static, as the Jenkins exponent: the harmonic balance's continuation divides it on the
    # host (`_harmonic._relaxed`).
    sharpness: float = eqx.field(default=50.0, static=True, converter=host_float)
    slip_velocity: float = 1e-3

    def __check_init__(self):
        real("MemorylessFriction.sharpness", self.sharpness, "-", low=0.0, low_open=True,
             arrays=True)
        real("MemorylessFriction.slip_velocity", self.slip_velocity, "m/s", low=0.0,
             low_open=True, arrays=True)

    def force(self, d, d_dot, w, stiffness, limit):
        has_friction = limit > 0
        safe_limit = jnp.where(has_friction, limit, 1.0)
        stuck = stiffness * d
        stick_weight = 0.5 * (1.0 - jnp.tanh(self.sharpness * (jnp.abs(stuck) - limit) / safe_limit))
        slip = limit * jnp.tanh(d_dot / self.slip_velocity)
        p = stick_weight * stuck + (1.0 - stick_weight) * slip
        return jnp.where(has_friction, p, 0.0), jnp.zeros_like(w)

    def slider_rate(self, d, d_dot, w, stiffness, limit):
        return _slider_rate_by_jvp(self, d, d_dot, w, stiffness, limit)
