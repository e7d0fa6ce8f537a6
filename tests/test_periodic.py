"""`PeriodicIMEX` (issue 24, not yet the default solver): the periodic orbit by the Anderson-accelerated
period map, its certificate, its short window and warm starts.

- `simulate` of the standard crack with `PeriodicIMEX()` at the default laws and options, every blade's
  1x–5x and amplitude (trunk and tenon) against a long tight plain integration (IMEX from rest,
  100 periods at rtol 1e-5 and a 16-period window at rtol 1e-7: tests/data/
  imex_tight_default_laws_seed0.npz, `python benchmarks/_steady_cases.py --standard`).
- The window is the orbit: every sample against one period of a tight integration from the
  case's own end state, and that period returns to the end state.
- The linear disk: the linear start is its exact steady state (one iteration).
- The certificate and the growth check on the memoryless shroud law: a case the budget leaves
  off its orbit is refused (status 7), a case without a T-periodic steady state is flagged
  (status 8), never a silent number.
"""

from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import bladejax as bj
from bladejax._solvers._integrators import integrate_stats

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
        # Measured 0.14 (trunk 4x) and 0.17 (tenon 2x), 2026-12-20 (0.22 before the check).
        assert ratio.max() < 0.5, (name, ratio.max(axis=0))
    for name in ("amplitude", "tenon_amplitude"):
        got, want = np.asarray(getattr(standard, name)), ref[f"cracked_{name}"]
        assert np.max(np.abs(got - want) / (1e-3 * want)) < 0.5, name
    # The iteration a third of the plain transient's cost (146,546 steps for 50 + 16 periods;
    # measured 44,853 to the stop) plus the check's two plain periods (~2.6k steps each):
    # measured 50,144 in all, 2026-12-20.
    assert int(standard.num_steps) < 146_546 / 3 + 2 * 2_700
    # The certificate it reports: contraction measured, the check's distance within it, the
    # last plain period's residual near the stop tolerance (its noise floor is 1e-5–4e-5).
    f = standard.features
    rho, r, distance = float(f.contraction), float(f.orbit_residual), float(f.steadiness)
    assert 0.3 < rho < 1.0 and r <= 3 * bj.PeriodicIMEX().tolerance
    assert 0.0 < distance <= 0.5e-3


def test_the_window_is_the_orbit_through_the_end_state(standard):
    """Every saved sample of one period against a tight integration (rtol 1e-9) from the
    result's own end state; that period ends where it started (to the certified residual)."""
    disk = bj.Disk()
    system = bj.assemble(disk, STANDARD, 0)
    spp = standard.options.samples_per_period
    period = float(disk.period)
    y0 = jnp.asarray(standard.features.end_state)
    # One jitted program (eagerly, diffrax's loop and the ops around it compiled ~100 programs).
    sol = jax.jit(lambda s, y, ts: integrate_stats(s, y, 0.0, period, ts, rtol=1e-9, atol=1e-12,
                                                   max_steps=2_000_000))(
        system, y0, jnp.arange(spp) * (period / spp))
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


# The linear disk and the loose hand-over solve at the default sizes, as `standard` does: the
# disk's values and the solver's tolerances are inputs of the compiled solve, so they share
# its one program.


def test_periodic_program_calls_no_lapack():
    """`PeriodicIMEX`'s solves (the linear start's 5 × 5 per blade, Anderson's least squares,
    the secant) are XLA operations, no LAPACK custom call (`_cyclic.solve`): jaxlib's batched
    LAPACK kernels wait on XLA's intra-op pool, and a chunk split over every CPU device hung
    with them (256 cases on 2 devices: both pool threads idle in `ParallelBatchMap` under
    `lapack_zgetrf_ffi`, 2026-12-25; 3 `getrf` calls here before the fix)."""
    import re

    disk = bj.Disk(n_blades=4)
    options = bj.SolveOptions(solver=PERIODIC, window_periods=2, samples_per_period=16)

    def one(depth, seed):
        system = bj._engine._batch._case_system(bj._engine._solve.traced_disk(disk), depth,
                                                0.065, seed, 0)
        return bj._engine._solve.solve_window(system, jnp.zeros((5, 4)), float(disk.period),
                                              options)

    text = jax.jit(jax.vmap(one)).lower(jnp.zeros(4), jnp.arange(4)).as_text()
    assert re.findall(r"custom_call @(\w+)", text) == []


def test_linear_disk_is_exact_from_the_linear_start():
    disk, seed = bj.Disk(**LINEAR), 3
    result = bj.simulate(disk, None, seed=seed, solver=PERIODIC)
    exact = linear_steady_state(disk, seed)  # (N, 2) complex tenon, trunk
    spp = result.options.samples_per_period
    x = np.asarray(result.blade_displacement)[:spp]
    got = 2 * np.fft.rfft(x, axis=0)[1] / spp
    assert int(result.status) == bj.Status.OK
    # The start is the orbit: one period to the stop, then the check's two plain periods.
    assert int(result.num_steps) < 3 * 2700
    # x(t) = Re(X e^{iωt}) and the window starts at a whole period: bin 1 is X itself.
    assert np.max(np.abs(got - exact[:, 1])) / np.max(np.abs(exact[:, 1])) < 1e-4


def test_off_its_orbit_is_refused_and_no_steady_state_is_flagged():
    """The memoryless shroud law, one program for both cases (12 periods of budget keep it
    short). At 1.3 mm / 65 mm the map contracts (ρ̂ ≈ 0.88) but has not reached the orbit
    when the budget is spent: status 7. At 1.8 mm / 80 mm, the case without a T-periodic
    steady state (docs/harmonic_balance.md: steadiness 8.8e-3 after 66 plain periods), the
    map's secant expands (ρ̂ > 1): status 8. The numbers are kept, flagged, never status 0."""
    disk = bj.Disk(shroud_law=bj.MemorylessFriction())
    codes = {}
    for name, crack in (("periodic", bj.Crack(blade=0, depth=1.3e-3, location=0.065)),
                        ("non-periodic", bj.Crack(blade=0, depth=1.8e-3, location=0.080))):
        result = bj.simulate(disk, crack, seed=0, window_periods=2, samples_per_period=64,
                             transient_periods=12, solver=PERIODIC)
        codes[name] = int(result.status)
        assert np.all(np.isfinite(np.asarray(result.harmonics))), name
        assert float(result.steadiness) > 0.5e-3, name  # the state's distance r/(1 − ρ̂)
    # ρ̂ at the last iteration: 0.83 and 9.0 in this process (one device), 2.41 and 23.9 in a
    # process on two devices (an AMD EPYC VM, 2026-12-25); 0.88 and 3.2 on an Intel VM
    # (2026-12-20). The line between them is `_periodic.EXPANDING` (3); at 1.5 the first case
    # read 8 on two devices, a false "no steady state".
    assert codes == {"periodic": bj.Status.NOT_CERTIFIED, "non-periodic": bj.Status.GROWING}


@pytest.mark.slow  # a program of its own (transient_periods is static); same status path
def test_budget_used_up_is_not_certified():
    result = bj.simulate(bj.Disk(), STANDARD, seed=0, window_periods=2, samples_per_period=64,
                         transient_periods=4, solver=PERIODIC)
    assert int(result.status) == bj.Status.NOT_CERTIFIED


def test_a_loose_hand_over_is_never_a_silent_number(standard):
    """Anderson handed over at a residual of 3e-4 (ten times the default): the check's plain
    periods go on until the features' implied distance is within half their allowance, so a
    status 0 meets the criterion against the long tight solve; the map contracts, so no
    growth is flagged on the way (its features' change is not monotone: 3.75, 2.02, 2.20
    allowances over the first plain periods, measured 2026-12-20)."""
    ref = np.load(DATA)
    loose = bj.simulate(bj.Disk(), STANDARD, seed=0, solver=bj.PeriodicIMEX(tolerance=3e-4))
    assert int(loose.status) in (bj.Status.OK, bj.Status.NOT_CERTIFIED)
    got, want = np.asarray(loose.harmonics), ref["cracked_harmonics"]
    ratio = np.max(np.abs(got - want) / _allowance(want))
    if int(loose.status) == bj.Status.OK:
        assert ratio < 0.5 and float(loose.steadiness) <= 0.5e-3
    else:
        assert float(loose.steadiness) > 0.5e-3


def test_a_map_noisier_than_its_tolerance_is_solved_at_a_tighter_rtol(standard):
    """The noise guard on the standard case's program (the stop tolerance and the guard's
    settings are its inputs). Stopping at a residual of 2e-6, below the period map's noise at
    rtol 3e-4 (1e-6–8e-6, docs/solving.md), Anderson stalls there:

    - without the guard (`max_tightenings=0`) the budget runs out: status 7, never status 0
      (measured 131,866 steps, r 7.8e-6);
    - with it (the default) the case's rtol goes to 3e-5 after five iterations without
      progress, Anderson starts again and reaches the stop: status 0, every trunk's 1x–5x
      within half the allowance of the long tight solve (measured 0.005, r 5.3e-7, 110,055
      steps), at more steps than the default stop (the tighter periods cost more); its
      `window_rtol` says 3e-5 (the others 3e-4).

    Engine order 2 of the Table 1 disk is the case this is for: its map's noise at rtol 3e-4
    is ~2e-3, and without the guard every case there came out status 8 (benchmarks/LOG.md)."""
    ref = np.load(DATA)
    want = ref["cracked_harmonics"]
    stalled = bj.simulate(bj.Disk(), STANDARD, seed=0,
                          solver=bj.PeriodicIMEX(tolerance=2e-6, max_tightenings=0))
    assert int(stalled.status) == bj.Status.NOT_CERTIFIED
    assert float(stalled.features.orbit_residual) > 2e-6
    guarded = bj.simulate(bj.Disk(), STANDARD, seed=0, solver=bj.PeriodicIMEX(tolerance=2e-6))
    assert int(guarded.status) == bj.Status.OK
    assert float(guarded.features.orbit_residual) <= 3 * 2e-6
    ratio = np.abs(np.asarray(guarded.harmonics) - want) / _allowance(want)
    assert ratio.max() < 0.5, ratio.max(axis=0)
    assert int(guarded.num_steps) > int(standard.num_steps)
    # the rtol each window was integrated at is recorded with the features
    assert float(standard.features.window_rtol) == float(stalled.features.window_rtol) == 3e-4
    np.testing.assert_allclose(float(guarded.features.window_rtol), 3e-5, rtol=1e-12)


def test_bad_guard_settings_name_the_value():
    with pytest.raises(ValueError, match=r"PeriodicIMEX.stall_periods = 1 .*\[2, 50\]"):
        bj.PeriodicIMEX(stall_periods=1)
    with pytest.raises(ValueError, match=r"PeriodicIMEX.max_tightenings = 5 .*\[0, 4\]"):
        bj.PeriodicIMEX(max_tightenings=5)
    with pytest.raises(TypeError, match=r"PeriodicIMEX.stall_periods = 2.5 \(float\)"):
        bj.PeriodicIMEX(stall_periods=2.5)
