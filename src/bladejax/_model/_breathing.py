"""Breathing laws of a crack: how its stiffness opens and closes (MODEL.md §3)."""

import abc

import equinox as eqx
import jax.numpy as jnp

from .._config import register
from .._validate import real


class AbstractBreathingLaw(eqx.Module):
    """How the cracked blade's stiffness moves between intact k_i and open k_c (MODEL.md §3).

    `stiffness(cos_phase, bending, k_intact, k_open)` returns k_i(t) (N/m), where `cos_phase` =
    cos(ωt + φ_i) is the airflow force of the blade over its amplitude and `bending` = x_b − x_t (m)
    the blade's deflection.
    """

    @abc.abstractmethod
    def stiffness(self, cos_phase, bending, k_intact, k_open):
        raise NotImplementedError


@register
class CosineBreathing(AbstractBreathingLaw):
    """The paper's force-synchronous law: k(t) = k_i − ½(k_i − k_c)(1 − cos(ωt + φ_i)).

    Fully open when the force pushes against the rotation (F_i = −f0), closed when F_i = +f0.
    """

    def stiffness(self, cos_phase, bending, k_intact, k_open):
        return k_intact - 0.5 * (k_intact - k_open) * (1.0 - cos_phase)


@register
class ResponseBreathing(AbstractBreathingLaw):
    """Response-driven law [beyond the paper]: open while the crack side is in tension.

    The crack opens when the blade bends against the rotation (x_b − x_t < 0, the same side as
    the cosine law's open state), through a smoothed switch of width `deflection_scale` (m):
    k = k_i − (k_i − k_c)·½(1 − tanh((x_b − x_t)/deflection_scale)).
    """

    deflection_scale: float = 1e-5

    def __check_init__(self):
        real("ResponseBreathing.deflection_scale", self.deflection_scale, "m", low=0.0,
             low_open=True, arrays=True)

    def stiffness(self, cos_phase, bending, k_intact, k_open):
        open_fraction = 0.5 * (1.0 - jnp.tanh(bending / self.deflection_scale))
        return k_intact - (k_intact - k_open) * open_fraction
