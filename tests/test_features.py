"""FFT features of synthetic signals with known content (MODEL.md §7)."""

import jax.numpy as jnp
import numpy as np
import pytest

import bladejax as bj


def _signal(n_periods, samples, amps, phases, mean=0.0, n_blades=3):
    t = np.arange(n_periods * samples) / samples  # in periods
    cols = []
    for b in range(n_blades):
        x = np.full_like(t, mean + 0.1 * b)
        for k, (a, p) in enumerate(zip(amps, phases), start=1):
            x += (a * (b + 1)) * np.cos(2 * np.pi * k * t + p + b)
        cols.append(x)
    return np.stack(cols, axis=1)


@pytest.mark.parametrize("n_periods,samples", [(16, 256), (4, 64), (3, 32)])
def test_harmonics_recovered_exactly(n_periods, samples):
    amps = [1.3e-3, 2e-5, 4e-4, 0.0, 7e-5]
    phases = [0.3, -1.0, 2.0, 0.0, 0.7]
    sig = _signal(n_periods, samples, amps, phases, mean=5e-4)
    h = np.asarray(bj.harmonics(jnp.asarray(sig), n_periods))
    assert h.shape == (3, 5)
    expected = np.outer(np.arange(1, 4), amps)
    np.testing.assert_allclose(h, expected, rtol=0, atol=1e-15)
    spec = np.asarray(bj.spectrum(jnp.asarray(sig), n_periods))
    np.testing.assert_allclose(spec[0], 5e-4 + 0.1 * np.arange(3), atol=1e-15)  # the mean
    off_bins = [j for j in range(spec.shape[0]) if j % n_periods]
    assert np.max(spec[off_bins]) < 1e-15


def test_amplitude_is_half_peak_to_peak():
    sig = _signal(4, 64, [2e-3], [0.0], mean=1e-3)
    np.testing.assert_allclose(np.asarray(bj.amplitude(jnp.asarray(sig))),
                               2e-3 * np.arange(1, 4), rtol=1e-3)  # sampled peak of a cosine
    x = jnp.asarray([[-1.0], [3.0], [0.0]])
    assert float(bj.amplitude(x)[0]) == 2.0


def test_steadiness_zero_when_periodic_and_flags_growth():
    sig = _signal(8, 64, [1e-3, 1e-4], [0.0, 0.5])
    assert float(bj.steadiness(jnp.asarray(sig), 8)) < 1e-12
    growing = sig * np.linspace(1.0, 1.2, sig.shape[0])[:, None]
    assert float(bj.steadiness(jnp.asarray(growing), 8)) > 0.05
    assert np.isnan(float(bj.steadiness(jnp.asarray(_signal(3, 32, [1.0], [0.0])), 3)))


def test_detection_indicator_is_largest_2x_over_1x():
    h = np.array([[1.0, 0.01, 0, 0, 0], [2.0, 0.1, 0, 0, 0], [1.0, 0.02, 0, 0, 0]])
    assert float(bj.detection_indicator(jnp.asarray(h))) == pytest.approx(0.05)
