"""Sensor models: white noise and blade tip timing, against closed-form signals."""

import math
import os
import subprocess
import sys

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from bladejax._readings._measurement import (
    add_white_noise,
    check_probe_layout,
    tip_timing_harmonics,
    tip_timing_observable,
    tip_timing_samples,
)

from helpers import harmonics_lstsq, tip_timing_passages

PERIOD = 0.012  # s (E0 = 1 at 5000 rpm)
N_BLADES = 12
WINDOW_PERIODS = 4
SPP = 64
T_START = 3 * PERIOD  # the window starts after 3 transient periods


def _harmonic_signal(seed=0, n_harmonics=5):
    """A closed-form steady response per blade: mean + harmonics 1x … Hx, m."""
    rng = np.random.default_rng(seed)
    amps = rng.uniform(0.5e-4, 2e-4, n_harmonics + 1)  # mean, 1x … Hx
    phases = rng.uniform(0, 2 * np.pi, (n_harmonics + 1, N_BLADES))

    def signal(t, blade):
        return sum(amps[h] * np.cos(2 * np.pi * h * t / PERIOD + phases[h, blade])
                   for h in range(n_harmonics + 1))

    t = T_START + np.arange(WINDOW_PERIODS * SPP) * PERIOD / SPP
    window = np.stack([signal(t, i) for i in range(N_BLADES)], axis=1)  # (time, blades)
    return window, signal, amps[1:]


def test_white_noise_std_and_reproducibility():
    signal = jnp.full((200_000,), 1e-3)
    key = jax.random.key(0)
    noisy = add_white_noise(signal, 1e-5, key)
    noise = np.asarray(noisy - signal)
    # Sample std of n normals: relative standard error 1/√(2n) ≈ 0.16%; allow 1%.
    assert np.std(noise) == pytest.approx(1e-5, rel=0.01)
    assert abs(np.mean(noise)) < 5 * 1e-5 / math.sqrt(noise.size)
    np.testing.assert_array_equal(noisy, add_white_noise(signal, 1e-5, key))
    # Under jit only the final rounding may differ (fused multiply-add).
    np.testing.assert_allclose(jax.jit(add_white_noise)(signal, 1e-5, key), noisy, rtol=1e-15)
    assert not np.array_equal(noisy, add_white_noise(signal, 1e-5, jax.random.key(1)))
    np.testing.assert_array_equal(add_white_noise(signal, 0.0, key), signal)
    assert noisy.dtype == signal.dtype


def test_white_noise_per_sensor_std():
    signal = jnp.zeros((100_000, 3))
    std = jnp.array([1e-6, 1e-5, 0.0])
    noise = np.asarray(add_white_noise(signal, std, jax.random.key(2)))
    np.testing.assert_allclose(noise.std(axis=0), std, rtol=0.02)
    # A negative std raises, also under a user's jit: in equinox's default mode, so in a fresh
    # interpreter without the suite's EQX_ON_ERROR=nan (conftest.py).
    script = (
        "import jax, jax.numpy as jnp, equinox as eqx\n"
        "from bladejax._readings._measurement import add_white_noise\n"
        "signal = jnp.zeros((100, 3))\n"
        "for f in (add_white_noise, jax.jit(add_white_noise)):\n"
        "    try:\n"
        "        f(signal, jnp.array([-1.0, 0.0, 0.0]), jax.random.key(0))\n"
        "    except Exception as err:\n"
        "        print(type(err).__name__, 'std must be >= 0' in str(err))\n")
    env = {k: v for k, v in os.environ.items() if k != "EQX_ON_ERROR"}
    proc = subprocess.run([sys.executable, "-c", script], env=env, capture_output=True,
                          text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    eager, jitted = proc.stdout.splitlines()
    assert eager == "EquinoxRuntimeError True", proc.stdout
    assert jitted.endswith(" True"), proc.stdout  # jax's runtime error carries the message


@pytest.mark.parametrize("engine_order", [1, 2])
def test_tip_timing_samples_match_closed_form(engine_order):
    window, signal, _ = _harmonic_signal()
    probes = np.array([0.1, 0.9, 2.0, 4.4])
    times, disp = tip_timing_samples(window, period=PERIOD, window_periods=WINDOW_PERIODS,
                                     probe_angles=probes, engine_order=engine_order,
                                     t_start=T_START)
    n_rev = WINDOW_PERIODS // engine_order
    assert times.shape == disp.shape == (N_BLADES, probes.size, n_rev)
    # Blade i passes probe p at t = (θ_p − 2πi/N)/Ω + k·2π/Ω, Ω = 2π/(E0·T).
    omega = 2 * np.pi / (engine_order * PERIOD)
    times = np.asarray(times)
    for i in range(N_BLADES):
        k = (times[i] - (probes[:, None] - 2 * np.pi * i / N_BLADES) / omega) * omega / (2 * np.pi)
        np.testing.assert_allclose(k, np.round(k), atol=1e-9)
        np.testing.assert_allclose(np.diff(times[i], axis=-1), 2 * np.pi / omega, rtol=1e-12)
        np.testing.assert_allclose(disp[i], signal(times[i], i), rtol=0, atol=1e-15)
    assert times.min() >= T_START and times.max() < T_START + WINDOW_PERIODS * PERIOD


@pytest.mark.parametrize("engine_order,probes", [
    (1, np.array([0.05, 0.31, 0.9, 1.2, 1.9, 2.3, 2.8, 3.3, 4.0, 4.6, 5.1, 5.9])),  # 12 irregular
    (1, 2 * np.pi * np.arange(11) / 11),  # 11 = 2·5 + 1 equally spaced, the minimum
    (2, np.array([0.05, 0.31, 0.9, 1.2, 1.9, 2.3, 2.8, 3.3, 4.0, 4.6, 5.1, 5.9])),
])
def test_tip_timing_recovers_harmonics_exactly(engine_order, probes):
    window, _, amps = _harmonic_signal(seed=1)
    run = jax.jit(lambda w: tip_timing_samples(w, period=PERIOD, window_periods=WINDOW_PERIODS,
                                               probe_angles=probes, engine_order=engine_order,
                                               t_start=T_START))
    times, disp = run(window)
    est = tip_timing_harmonics(times, disp, period=PERIOD)
    assert est.shape == (N_BLADES, 5)
    np.testing.assert_allclose(est, np.broadcast_to(amps, est.shape), rtol=0, atol=1e-10 * amps.max())
    assert bool(jnp.all(tip_timing_observable(times, period=PERIOD)))
    check_probe_layout(probes, engine_order=engine_order)  # does not raise


def test_tip_timing_unobservable_harmonics_are_nan():
    window, _, amps = _harmonic_signal(seed=2)

    def estimate(probes, engine_order=1):
        t, d = tip_timing_samples(window, period=PERIOD, window_periods=WINDOW_PERIODS,
                                  probe_angles=probes, engine_order=engine_order, t_start=T_START)
        return np.asarray(tip_timing_harmonics(t, d, period=PERIOD))

    # 10 equally spaced phases: sin 5ψ vanishes at every probe, so 5x alone is lost.
    est = estimate(2 * np.pi * np.arange(10) / 10)
    assert np.all(np.isnan(est[:, 4]))
    np.testing.assert_allclose(est[:, :4], np.broadcast_to(amps[:4], (N_BLADES, 4)),
                               atol=1e-10 * amps.max())
    with pytest.raises(ValueError, match=r"10 distinct phases .* harmonics 5x are unobservable"):
        check_probe_layout(2 * np.pi * np.arange(10) / 10)
    # 6 equally spaced phases: 1x/5x and 2x/4x alias in pairs and sin 3ψ vanishes: all lost.
    assert np.all(np.isnan(estimate(2 * np.pi * np.arange(6) / 6)))
    # E0 = 2 with 12 equally spaced probes: only 6 distinct phases, more revolutions do not help.
    probes12 = 2 * np.pi * np.arange(12) / 12
    assert np.all(np.isnan(estimate(probes12, engine_order=2)))
    with pytest.raises(ValueError, match="6 distinct phases"):
        check_probe_layout(probes12, engine_order=2)
    # The same 6 phases do resolve a signal known to hold only 1x and 2x (5 unknowns).
    t, d = tip_timing_samples(window, period=PERIOD, window_periods=WINDOW_PERIODS,
                              probe_angles=probes12, engine_order=2, t_start=T_START)
    assert bool(jnp.all(tip_timing_observable(t, period=PERIOD, n_harmonics=2)))


def test_tip_timing_with_noise_is_unbiased():
    window, _, amps = _harmonic_signal(seed=3)
    probes = np.linspace(0.0, 2 * np.pi, 16, endpoint=False) + 0.01
    t, d = tip_timing_samples(window, period=PERIOD, window_periods=WINDOW_PERIODS,
                              probe_angles=probes, t_start=T_START)
    noisy = add_white_noise(d, 1e-6, jax.random.key(4))
    est = np.asarray(tip_timing_harmonics(t, noisy, period=PERIOD))
    # 64 samples per blade, 11 unknowns: amplitude error ~ 1e-6·√(2/64) ≈ 1.8e-7 m.
    assert np.all(np.abs(est - amps) < 6 * 1e-6 * math.sqrt(2 / 64))


def test_tip_timing_input_checks():
    window, _, _ = _harmonic_signal()
    with pytest.raises(ValueError, match="multiple"):
        tip_timing_samples(window[:-1], period=PERIOD, window_periods=WINDOW_PERIODS,
                           probe_angles=[0.0])
    with pytest.raises(ValueError, match="less than one revolution"):
        tip_timing_samples(window, period=PERIOD, window_periods=WINDOW_PERIODS,
                           probe_angles=[0.0], engine_order=5)
    with pytest.raises(ValueError, match="time, blades"):
        tip_timing_samples(window[:, 0], period=PERIOD, window_periods=WINDOW_PERIODS,
                           probe_angles=[0.0])


# ---- tip timing by hand: passage times, samples, amplitude and harmonics in plain numpy -----


@pytest.mark.parametrize("engine_order", [1, 2])
@pytest.mark.parametrize("std", [0.0, 3e-6], ids=["noise-free", "noisy"])
def test_tip_timing_sensor_against_hand_computation(engine_order, std):
    """`TipTiming.measure` (what a Monte Carlo study calls) on a closed-form steady window:
    passage times found by brute force, the closed-form signal evaluated there, the noise of the
    documented key added per passage, amplitude (max − min)/2 over every passage of a blade, and
    harmonics by numpy least squares — all written here, none from the library."""
    from bladejax import SolveOptions, TipTiming

    window, signal, amps = _harmonic_signal(seed=5)
    # 12 probes whose phases E0·θ_p are distinct at E0 = 1 and 2 (12 phases ≥ 2·5 + 1)
    probes = np.array([0.05, 0.31, 0.9, 1.2, 1.9, 2.3, 2.8, 3.3, 4.0, 4.6, 5.1, 5.9]) / engine_order
    sensor = TipTiming(probe_angles=probes, std=std)
    options = SolveOptions(transient_periods=3, window_periods=WINDOW_PERIODS,
                           samples_per_period=SPP)
    key = jax.random.key(11)
    amp, harm, tenon_amp, tenon_harm, spec = (np.asarray(a) for a in sensor.measure(
        jnp.asarray(window), jnp.asarray(window), key, period=PERIOD, options=options,
        engine_order=engine_order))
    times = tip_timing_passages(N_BLADES, probes, PERIOD, engine_order, T_START, WINDOW_PERIODS)
    assert times.max() < T_START + WINDOW_PERIODS * PERIOD
    samples = np.stack([signal(times[i], i) for i in range(N_BLADES)])
    # the noise model: one N(0, std²) draw per passage, from the key given to the sensor
    samples = samples + std * np.asarray(jax.random.normal(key, samples.shape))
    np.testing.assert_allclose(amp, 0.5 * (samples.max(axis=(1, 2)) - samples.min(axis=(1, 2))),
                               rtol=1e-10, atol=1e-15)
    hand = np.stack([harmonics_lstsq(times[i], samples[i], PERIOD) for i in range(N_BLADES)])
    np.testing.assert_allclose(harm, hand, rtol=1e-8, atol=1e-13)
    if std == 0.0:  # noise-free: the closed-form amplitudes themselves
        np.testing.assert_allclose(harm, np.broadcast_to(amps, harm.shape), atol=1e-10 * amps.max())
    assert np.all(np.isnan(tenon_amp)) and np.all(np.isnan(tenon_harm)) and np.all(np.isnan(spec))


def test_tip_timing_samples_passage_times_by_hand():
    """The passage times themselves equal the brute-force ones (E0 = 1 and 2, a window that
    does not start at a whole revolution)."""
    window, _, _ = _harmonic_signal()
    probes = np.array([0.1, 0.9, 2.0, 4.4, 6.2])
    t_start = T_START + 0.37 * PERIOD  # the first passages are not at k = 0 of the window
    for engine_order in (1, 2):
        times, _ = tip_timing_samples(window, period=PERIOD, window_periods=WINDOW_PERIODS,
                                      probe_angles=probes, engine_order=engine_order,
                                      t_start=t_start)
        hand = tip_timing_passages(N_BLADES, probes, PERIOD, engine_order, t_start, WINDOW_PERIODS)
        np.testing.assert_allclose(np.asarray(times), hand, rtol=1e-13, atol=0)
