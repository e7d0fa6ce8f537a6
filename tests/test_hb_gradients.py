"""Derivatives through the converged harmonic balance solution (implicit function theorem).

`bladejax.periodic_sensitivities` differentiates every trunk's 1x…5x with respect to the crack
depth, the crack location and the trunk stiffnesses, by one tangent solve with the structured
Jacobian at the root (`_harmonic._implicit`), never through the Newton loop. Checked here

- against central finite differences of the whole solve, on smooth laws (no shroud contact:
  the Jenkins element's loading switch has kinks that make differences converge slowly);
- against `jax.jacfwd` through two Newton steps taken from the root with the dense `jacfwd`
  Jacobian and `jnp.linalg.solve` (independent of the structured Jacobian and the cyclic solve),
  with the Jenkins element's memory in play: at a root, the derivative of a Newton step is
  exactly the implicit one, so a wrong tangent solve cannot agree with it.

Small, cheap settings (4 blades, the softer laws, H = 3, M = 64): the machinery, not the
accuracy, is under test.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import bladejax
from bladejax._solvers import _fourier, _harmonic
from helpers import SOFT

CRACK = bladejax.Crack(blade=1, depth=1.3e-3, location=0.065)
HB = bladejax.HarmonicBalance(harmonics=3, samples_per_period=64, slider_substeps=4,
                              tolerance=1e-12, continuation=(), truncation_check=False)


def _relative(a, b):
    return float(np.max(np.abs(np.asarray(a) - np.asarray(b))) / np.max(np.abs(np.asarray(b))))


@pytest.mark.slow  # 139 s wall, ~50 s CPU at load 6 (compile): over the default budget
def test_derivatives_match_central_differences():
    """d/d(depth), d/d(location), d/dk_j against central differences (smooth laws: measured
    relative agreement 3e-8 for the depth at a step of 1e-7 m, falling as the step squared)."""
    disk = bladejax.Disk(n_blades=4, shroud_stiffness=0.0, **SOFT)
    result = bladejax.periodic_sensitivities(disk, CRACK, 0, HB)
    assert int(result.solution.status) == 0

    def harmonics(depth=CRACK.depth, location=CRACK.location):
        crack = bladejax.Crack(blade=CRACK.blade, depth=depth, location=location)
        out = bladejax.periodic_sensitivities(disk, crack, 0, HB)
        assert int(out.solution.status) == 0
        return np.asarray(out.harmonics)

    h = 1e-7  # m
    fd_depth = (harmonics(depth=CRACK.depth + h) - harmonics(depth=CRACK.depth - h)) / (2 * h)
    fd_loc = (harmonics(location=CRACK.location + h)
              - harmonics(location=CRACK.location - h)) / (2 * h)
    print(f"central differences: depth {_relative(result.d_depth[:, :3], fd_depth[:, :3]):.2e}, "
          f"location {_relative(result.d_location[:, :3], fd_loc[:, :3]):.2e}")
    assert _relative(result.d_depth[:, :3], fd_depth[:, :3]) < 1e-6
    assert _relative(result.d_location[:, :3], fd_loc[:, :3]) < 1e-6
    # the derivative is not trivially zero, and it is largest on the cracked trunk's 1x
    assert np.argmax(np.abs(result.d_depth[:, 0])) == CRACK.blade

    # trunk stiffness k_j, with the crack's flexibility held (as periodic_sensitivities does)
    system = bladejax.assemble(disk, CRACK, 0)
    k0 = np.asarray(system.blade_stiffness)
    solve = jax.jit(lambda k: _fourier.amplitudes(_harmonic.solve_periodic(
        _harmonic._with_stiffness(system, k), HB).coefficients[1], 5))
    for j in (0, CRACK.blade):
        dk = np.zeros_like(k0)
        dk[j] = 1e-5 * k0[j]
        fd = (np.asarray(solve(k0 + dk)) - np.asarray(solve(k0 - dk))) / (2 * dk[j])
        error = _relative(result.d_stiffness[:, :3, j], fd[:, :3])
        print(f"central differences: k_{j} {error:.2e}")
        assert error < 1e-6


@pytest.mark.slow  # 189 s wall, ~50 s CPU at load 6 (compile)
def test_tangent_solve_matches_jacfwd_through_newton_steps():
    """With the Jenkins element (memory) and a breathing crack: the implicit derivative equals
    jacfwd through two dense Newton steps from the (gradient-stopped) root."""
    disk = bladejax.Disk(n_blades=4, **SOFT)
    result = bladejax.periodic_sensitivities(disk, CRACK, 0, HB)
    assert int(result.solution.status) == 0
    root = jax.lax.stop_gradient(result.solution.coefficients)

    def unrolled(depth, location):
        crack = bladejax.Crack(blade=CRACK.blade, depth=depth, location=location)
        system = bladejax.assemble(disk, crack, 0)
        c = root
        for _ in range(2):
            r = _harmonic.residual(system, c, HB)
            jac = jax.jacfwd(lambda cc: _harmonic.residual(system, cc, HB))(c)
            c = c - jnp.linalg.solve(jac.reshape(r.size, r.size), r.reshape(-1)).reshape(r.shape)
        return _fourier.amplitudes(c[1], 5)

    d_depth, d_loc = jax.jit(jax.jacfwd(unrolled, argnums=(0, 1)))(
        jnp.asarray(CRACK.depth), jnp.asarray(CRACK.location))
    print(f"unrolled Newton: depth {_relative(result.d_depth[:, :3], d_depth[:, :3]):.2e}, "
          f"location {_relative(result.d_location[:, :3], d_loc[:, :3]):.2e}")
    assert _relative(result.d_depth[:, :3], d_depth[:, :3]) < 1e-7
    assert _relative(result.d_location[:, :3], d_loc[:, :3]) < 1e-7


def test_sensitivities_input_errors_name_the_value():
    disk = bladejax.Disk(n_blades=4)
    with pytest.raises(ValueError, match="depth"):
        bladejax.periodic_sensitivities(disk, bladejax.Crack(blade=0, depth=5e-3), 0, HB)
    with pytest.raises(TypeError, match="solver"):
        bladejax.periodic_sensitivities(disk, CRACK, 0, solver="HarmonicBalance")
    with pytest.raises(ValueError, match="seed"):
        bladejax.periodic_sensitivities(disk, CRACK, -1, HB)
