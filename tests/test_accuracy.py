"""Time-integration accuracy: the default solve (IMEX, rtol 1e-3) and a diffrax solver at its
default tolerance give features within the documented tolerance of a tight 8th-order solve —
each harmonic within 0.1 % of itself or 1e-5 of the blade's 1x amplitude, whichever is larger
(the accuracy of benchmarks/ and issue 5)."""

import diffrax as dfx
import numpy as np
import pytest

import bladejax as bj

REDUCED = dict(transient_periods=10, window_periods=4, samples_per_period=128)


def _within_tolerance(result, reference):
    h, hr = np.asarray(result.harmonics), np.asarray(reference.harmonics)
    allowed = np.maximum(1e-3 * np.abs(hr), 1e-5 * hr[:, :1])
    return np.max(np.abs(h - hr) / allowed)


@pytest.fixture(scope="module")
def tight_reduced():
    return bj.simulate(bj.Disk(), bj.Crack(), solver=dfx.Dopri8(), rtol=1e-10, atol=1e-13,
                       **REDUCED)


@pytest.mark.parametrize("solver", [None, pytest.param(dfx.Tsit5(), marks=pytest.mark.slow)],
                         ids=["IMEX", "Tsit5"])
def test_default_tolerance_against_tight_solve_reduced_window(solver, tight_reduced):
    result = bj.simulate(bj.Disk(), bj.Crack(), solver=solver, **REDUCED)
    assert int(result.status) == 0 and int(tight_reduced.status) == 0
    assert int(tight_reduced.num_steps) > int(result.num_steps)
    assert _within_tolerance(result, tight_reduced) < 1.0
    np.testing.assert_allclose(result.amplitude, tight_reduced.amplitude, rtol=1e-3)


def test_imex_takes_fewer_steps_than_an_explicit_solver():
    imex = bj.simulate(bj.Disk(), bj.Crack(), **REDUCED)
    tsit5 = bj.simulate(bj.Disk(), bj.Crack(), solver=dfx.Tsit5(), **REDUCED)
    # Explicit steps are stability-limited (Tsit5: 81k–90k for the standard case at any rtol
    # from 1e-3 to 1e-5, benchmarks/RESULTS.md); IMEX's are accuracy-limited.
    assert 3 * int(imex.num_steps) < int(tsit5.num_steps)


@pytest.mark.slow
def test_default_tolerance_against_dopri8_standard_case():
    disk, crack = bj.Disk(), bj.Crack()
    reference = bj.simulate(disk, crack, solver=dfx.Dopri8(), rtol=1e-10, atol=1e-13)
    default = bj.simulate(disk, crack)
    ratio = _within_tolerance(default, reference)
    print(f"default: {int(default.num_steps)} steps, reference {int(reference.num_steps)} steps, "
          f"worst error / allowed = {ratio:.3f}")
    assert ratio < 1.0
    assert float(default.steadiness) < 1e-4
