"""`PeriodicIMEX` (issue 24, not yet the default solver): the periodic orbit by the Anderson-accelerated
period map, its certificate, its short window and warm starts.

- `simulate` of the standard crack with `PeriodicIMEX()` at the default laws and options, every blade's
  1x–5x and amplitude (trunk and tenon) against a long tight plain integration (IMEX from rest,
  100 periods at rtol 1e-5 and a 16-period window at rtol 1e-7: tests/data/
  imex_tight_default_laws_seed0.npz, `python benchmarks/_steady_cases.py --standard`).
- The window is the orbit: every sample against one period of a tight integration from the
  case's own end state, and that period returns to the end state.
- The linear disk: the linear start is its exact steady state (one iteration).
- The certificate: a loose stop is refused (status 7), never a silent number.
"""

from pathlib import Path

import jax.numpy as jnp
import numpy as np
import pytest

import bladejax as bj
from bladejax._integrators import integrate_stats

from helpers import LINEAR, linear_steady_state

DATA = Path(__file__).parent / "data" / "imex_tight_default_laws_seed0.npz"
STANDARD = bj.Crack(blade=0, depth=1.3e-3, location=0.065)
PERIODIC = bj.PeriodicIMEX()


def _allowance(reference):
    """max(0.1 % of |X_k|, 1e-5 of the blade's 1x) per blade and harmonic, (N, K)."""
    reference = np.abs(reference)
    return np.maximum(1e-3 * reference, 1e-5 * reference[:, :1])


@pytest.fixture(scope="module")
def standard():
    return bj.simulate(bj.Disk(), STANDARD, seed=0, solver=PERIODIC)


def test_default_solve_of_the_standard_crack_against_a_long_tight_solve(standard):
    ref = np.load(DATA)
    assert isinstance(standard.options.solver, bj.PeriodicIMEX)
    assert int(standard.status) == bj.Status.OK
    for name in ("harmonics", "tenon_harmonics"):
        got, want = np.asarray(getattr(standard, name)), ref[f"cracked_{name}"]
        ratio = np.abs(got - want) / _allowance(want)
        # Measured 0.22 (the 4x; 1x 0.002), 2026-12-20: within half the allowance.
        assert ratio.max() < 0.5, (name, ratio.max(axis=0))
    for name in ("amplitude", "tenon_amplitude"):
        got, want = np.asarray(getattr(standard, name)), ref[f"cracked_{name}"]
        assert np.max(np.abs(got - want) / (1e-3 * want)) < 0.5, name
    # A third of the plain transient's cost at least (146,546 steps for 50 + 16 periods).
    assert int(standard.num_steps) < 146_546 / 3
    # The certificate it reports: residual and contraction measured, distance within it.
    f = standard.features
    rho, r, distance = float(f.contraction), float(f.orbit_residual), float(f.steadiness)
    assert 0.3 < rho < 1.0 and r <= bj.PeriodicIMEX().tolerance
    assert distance == pytest.approx(r / (1 - rho), rel=1e-12) and distance <= 0.5e-3


def test_the_window_is_the_orbit_through_the_end_state(standard):
    """Every saved sample of one period against a tight integration (rtol 1e-9) from the
    result's own end state; that period ends where it started (to the certified residual)."""
    disk = bj.Disk()
    system = bj.assemble(disk, STANDARD, 0)
    spp = standard.options.samples_per_period
    period = float(disk.period)
    y0 = jnp.asarray(standard.features.end_state)
    sol = integrate_stats(system, y0, 0.0, period, jnp.arange(spp) * (period / spp),
                          rtol=1e-9, atol=1e-12, max_steps=2_000_000)
    tight = np.asarray(sol.ys)
    for row, name in ((1, "blade_displacement"), (0, "tenon_displacement")):
        window = np.asarray(getattr(standard, name))
        size = np.max(np.abs(tight[:, row]), axis=0)
        for p in range(standard.options.window_periods):  # the repeats are the same period
            got = window[p * spp:(p + 1) * spp]
            # Integration error of one period at rtol 3e-4: measured 2.6e-5 (trunk).
            assert np.max(np.abs(got - tight[:, row]) / size) < 1e-4, (name, p)
    size = np.maximum(np.max(np.abs(np.asarray(y0)), axis=1), 1e-12)
    back = np.max(np.abs(np.asarray(sol.y_final) - np.asarray(y0)), axis=1) / size
    assert back[:4].max() < 10 * bj.PeriodicIMEX().tolerance


def test_linear_disk_is_exact_from_the_linear_start():
    disk, seed = bj.Disk(**LINEAR), 3
    result = bj.simulate(disk, None, seed=seed, window_periods=2, samples_per_period=64,
                         solver=PERIODIC)
    exact = linear_steady_state(disk, seed)  # (N, 2) complex tenon, trunk
    x = np.asarray(result.blade_displacement)[:64]
    got = 2 * np.fft.rfft(x, axis=0)[1] / 64
    assert int(result.status) == bj.Status.OK
    assert int(result.num_steps) < 2 * 2700  # one or two periods: the start is the orbit
    # x(t) = Re(X e^{iωt}) and the window starts at a whole period: bin 1 is X itself.
    assert np.max(np.abs(got - exact[:, 1])) / np.max(np.abs(exact[:, 1])) < 1e-4


def test_a_loose_stop_is_not_certified():
    """Stopping at a residual of 5e-3 leaves the orbit ~1e-2 away: status 7, the distance
    reported, never status 0."""
    result = bj.simulate(bj.Disk(), STANDARD, seed=0, window_periods=2, samples_per_period=64,
                         solver=bj.PeriodicIMEX(tolerance=5e-3))
    assert int(result.status) == bj.Status.NOT_CERTIFIED
    assert float(result.steadiness) > 0.5e-3
    assert np.all(np.isfinite(np.asarray(result.harmonics)))  # the numbers are kept, flagged


@pytest.mark.slow  # a program of its own (transient_periods is static); same status path
def test_budget_used_up_is_not_certified():
    result = bj.simulate(bj.Disk(), STANDARD, seed=0, window_periods=2, samples_per_period=64,
                         transient_periods=4, solver=PERIODIC)
    assert int(result.status) == bj.Status.NOT_CERTIFIED
