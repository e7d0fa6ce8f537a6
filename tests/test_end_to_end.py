"""Engine order > 1 end to end, through `simulate` (default solver) and the tip-timing sensor, on
a case with an exact answer: the breathing crack in the linear-limit disk (no tenon friction,
open gaps, no shroud), where each blade is a linear 2-DOF system and the cracked one is linear
time-periodic, solved exactly by harmonic balance in numpy (`helpers.breathing_steady_state`).

The solve starts on that exact periodic state (`y0`), so no transient is needed and the size is
tiny (2 periods, 64 samples/period); it compiles one program of its own (E0 = 2 changes the
period), about 15–20 s of CPU. A wrong engine order anywhere — the period, the force phases
2πE0·i/N, the breathing phase of the cracked blade, the window times, the probes' passage
times — moves the response off the exact one by O(1).
"""

import jax
import numpy as np
import pytest

import bladejax as bj

from helpers import LINEAR, breathing_steady_state, linear_steady_state

DISK = bj.Disk(engine_order=2, **LINEAR)
#: Blade 4: its breathing phase 2πE0·4/N = 4π/3 is neither 0 nor the E0 = 1 value 2π/3.
CRACK = bj.Crack(blade=4, depth=1.3e-3, location=0.065)
SEED = 3
SIZE = dict(transient_periods=0, window_periods=2, samples_per_period=64)


def _exact_window(ts):
    """Exact [x_t, x_b] of every blade at times `ts` (s), shape (M, 2, N)."""
    omega = DISK.excitation_frequency
    linear = linear_steady_state(DISK, SEED)  # (N, 2), x = Re X e^{iωt}
    out = np.real(linear.T[None] * np.exp(1j * omega * ts)[:, None, None])
    orders, x = breathing_steady_state(DISK, CRACK, SEED)
    out[:, :, CRACK.blade] = np.real(np.exp(1j * omega * np.outer(ts, orders)) @ x)
    return out


@pytest.fixture(scope="module")
def solved():
    omega = DISK.excitation_frequency
    orders, x = breathing_steady_state(DISK, CRACK, SEED)
    linear = linear_steady_state(DISK, SEED)
    y0 = np.zeros((5, DISK.n_blades))
    y0[:2] = linear.T.real
    y0[2:4] = (1j * omega * linear.T).real
    y0[:2, CRACK.blade] = x.sum(axis=0).real  # x(0), v(0) of the exact periodic state
    y0[2:4, CRACK.blade] = (1j * omega * orders[:, None] * x).sum(axis=0).real
    return bj.simulate(DISK, CRACK, seed=SEED, y0=y0, **SIZE)


def test_harmonic_balance_reference_is_consistent():
    """The two references agree where they overlap: with a = 0 the harmonic balance gives the
    frequency-domain linear solve (1x only); with the crack, its 2x is the crack's signature."""
    orders, x = breathing_steady_state(DISK, bj.Crack(blade=4, depth=0.0), SEED)
    linear = linear_steady_state(DISK, SEED)
    np.testing.assert_allclose(2 * x[orders == 1][0], linear[4], rtol=1e-12)
    assert np.max(np.abs(x[np.abs(orders) != 1])) < 1e-20
    orders, x = breathing_steady_state(DISK, CRACK, SEED)
    amp = 2 * np.abs(x[:, 1])
    assert amp[orders == 2][0] > 0.05 * amp[orders == 1][0]  # 2x/1x ≈ 0.09
    assert amp[orders == orders.max()][0] < 1e-12 * amp[orders == 1][0]  # H = 12 converged


def test_engine_order_2_breathing_crack_every_sample_matches_harmonic_balance(solved):
    assert int(solved.status) == 0
    ts = np.asarray(solved.time)
    np.testing.assert_allclose(np.diff(ts), DISK.period / SIZE["samples_per_period"], rtol=1e-9)
    exact = _exact_window(ts)
    for row, field in enumerate(("tenon_displacement", "blade_displacement")):
        got = np.asarray(getattr(solved, field))
        error = np.max(np.abs(got - exact[:, row])) / np.max(np.abs(exact[:, row]))
        assert error < 2e-4, (field, error)  # measured 2.8e-5 (4.6e-4 without the step cap)
    # The features of the cracked blade: 1x … 5x within max(0.1 %, 1e-5 of 1x) of the exact.
    orders, x = breathing_steady_state(DISK, CRACK, SEED)
    want = np.array([2 * abs(x[orders == k][0, 1]) for k in range(1, 6)])
    got = np.asarray(solved.harmonics)[CRACK.blade]
    assert np.all(np.abs(got - want) <= np.maximum(1e-3 * want, 1e-5 * want[0])), (got, want)
    # The other blades: the linear 1x, no 2x.
    linear = np.abs(linear_steady_state(DISK, SEED)[:, 1])
    others = np.arange(DISK.n_blades) != CRACK.blade
    np.testing.assert_allclose(np.asarray(solved.harmonics)[others, 0], linear[others], rtol=1e-3)
    assert np.max(np.asarray(solved.harmonics)[others, 1]) < 1e-5 * linear.max()


def test_engine_order_2_tip_timing_reads_the_exact_harmonics(solved):
    """Tip timing at E0 = 2 on the simulated window: one revolution is two periods, so probe θ
    samples the phase 2θ; 11 probes in [0, π) give 11 distinct phases, enough for 1x … 5x."""
    probes = np.pi * np.array([0.0, 0.07, 0.18, 0.26, 0.35, 0.47, 0.55, 0.63, 0.74, 0.82, 0.93])
    sensor = bj.TipTiming(probe_angles=probes)
    options = bj.SolveOptions(**SIZE)
    sensor.check(DISK, options)
    _, harm, *_ = sensor.measure(solved.blade_displacement, solved.tenon_displacement,
                                 jax.random.key(0),
                                 period=DISK.period, options=options,
                                 engine_order=DISK.engine_order)
    orders, x = breathing_steady_state(DISK, CRACK, SEED)
    want = np.array([2 * abs(x[orders == k][0, 1]) for k in range(1, 6)])
    got = np.asarray(harm)[CRACK.blade]
    assert np.all(np.abs(got - want) <= np.maximum(1e-3 * want, 1e-5 * want[0])), (got, want)
    linear = np.abs(linear_steady_state(DISK, SEED)[:, 1])
    np.testing.assert_allclose(np.asarray(harm)[:, 0], np.where(
        np.arange(DISK.n_blades) == CRACK.blade, want[0], linear), rtol=1e-3)
