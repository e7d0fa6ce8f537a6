"""Time-integration accuracy: tightening the tolerance changes the features by less than the
documented tolerance — each harmonic within 0.1 % of itself or 1e-5 of the blade's 1x amplitude,
whichever is larger (the accuracy of benchmarks/ and issue 5)."""

import diffrax as dfx
import numpy as np
import pytest

import bladejax as bj


def _within_tolerance(result, reference):
    h, hr = np.asarray(result.harmonics), np.asarray(reference.harmonics)
    allowed = np.maximum(1e-3 * np.abs(hr), 1e-5 * hr[:, :1])
    return np.max(np.abs(h - hr) / allowed)


def test_default_tolerance_against_tight_solve_reduced_window():
    disk, crack = bj.Disk(), bj.Crack()
    size = dict(transient_periods=10, window_periods=4, samples_per_period=128)
    default = bj.simulate(disk, crack, **size)
    tight = bj.simulate(disk, crack, rtol=1e-9, atol=1e-12, **size)
    assert int(default.status) == 0 and int(tight.status) == 0
    assert int(tight.num_steps) > int(default.num_steps)
    assert _within_tolerance(default, tight) < 1.0
    np.testing.assert_allclose(default.amplitude, tight.amplitude, rtol=1e-4)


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
