"""The path users get, at the laws users get (issue 22): the default `simulate` (IMEX, rtol 3e-4,
transient 1e-3) of the default laws (tenon slip velocity 2e-5 m/s, Jenkins exponent 400),
checked against references that share no code with the library's integrator.

- A nonlinear closed form: blades decoupled (gaps open, no shroud), Coulomb friction on each
  tenon; Den Hartog's exact continuous-slip steady state (`helpers.den_hartog_steady_state`).
- The default cracked disk on a reduced window from rest against a tight explicit diffrax
  solve (Tsit5) of `bladejax.equations_of_motion`.
- The harmonic balance at the default laws on a 4-blade disk (slow): its 1x against a tight
  time integration and its truncation check (status 6) against the rule of
  docs/harmonic_balance.md.

The default tolerances miss the full criterion on both time-domain references (measured,
strict xfails below, so the run fails once they pass); what holds is asserted.

The accuracy allowance is the one of docs/regularisation.md and benchmarks: each harmonic 1x…5x
within max(0.1 % of itself, 1e-5 of that blade's 1x). For saved samples the equivalent used
here: every sample of a blade within 1e-3 of that blade's 1x amplitude (a 1x off by its whole
allowance, in amplitude or phase, moves the samples by up to that much; the small harmonics'
tighter share of the allowance is checked on the harmonics themselves).

Compiled programs are shared with other default-run tests: the default solves use the size of
tests/test_sweep.py (6 + 2 periods, 64 samples/period, a Crack, default laws and tolerances:
`test_batched_equals_one_at_a_time`'s program), the tight Den Hartog solve the reduced size and
tight IMEX of tests/test_regularisation.py; disk values are traced inputs, so the Den Hartog
disk shares both.
"""

import numpy as np
import pytest

import bladejax as bj

from _references import Stored
from helpers import LINEAR, amplitude, den_hartog_steady_state, harmonics

SMALL = dict(transient_periods=6, window_periods=2, samples_per_period=64)
INTACT = bj.Crack(blade=0, depth=0.0, location=0.0)  # ΔC = 0: the intact blade exactly


def _allowance(reference):
    """max(0.1 % of |X_k|, 1e-5 of the blade's 1x) per blade and harmonic, (N, K)."""
    reference = np.abs(reference)
    return np.maximum(1e-3 * reference, 1e-5 * reference[:, :1])


def _sampled_harmonics(samples, n_periods):
    """|1x…5x| of (N, M) samples over `n_periods` whole periods (numpy FFT), (N, 5)."""
    return np.abs(harmonics(samples, n_periods, [1, 2, 3, 4, 5]))


# --- Den Hartog: a nonlinear closed form through the default solve -----------------------------

#: Blades decoupled (the gaps never close, no shroud force), the tenon friction kept on at
#: its default μ_t N_t = 10 N. The tenon support is softened to k_t = 3000 N/m: with the
#: default 903 480 N/m the tenon barely moves (37 µm at 19 mm/s), its inertia force at a
#: reversal (~0.3 N) is far below 2μN, so it sticks at every reversal unless μN < 0.14 N
#: (then the friction leaves 3x at 1.5e-4 of 1x, hardly above the allowance's floor).
#: At 3000 N/m the blade's first mode (296 rad/s) is below the excitation (524 rad/s), the
#: tenon slips continuously at ≥ 0.10 m/s away from its reversals (5000× the slip
#: velocity) and the friction gives the trunk a 3x of 1.7 % of its 1x.
DEN_HARTOG = bj.Disk(gap_left=1.0, gap_right=1.0, shroud_stiffness=0.0, tenon_stiffness=3000.0)


REDUCED = dict(transient_periods=10, window_periods=4, samples_per_period=128)
#: The tight IMEX of test_regularisation.py at its reduced size: the same compiled program.
TIGHT = dict(solver=bj.IMEX(transient_rtol=1e-4), rtol=1e-5, atol=1e-8)


def _den_hartog_errors(options):
    """The `simulate` of the decoupled disk (all 12 blades, each its own 2-DOF Coulomb
    oscillator with its mistuned k_i and phase φ_i) started on Den Hartog's exact orbit at
    t = 0 (the reference gives that state; the solve must stay on it), against the exact
    orbit at the window's samples: {field: (|error| / allowance per harmonic (5,), worst
    sample error / 1x, worst relative amplitude error)} of trunk and tenon."""
    disk = DEN_HARTOG
    n = disk.n_blades
    orbits = [den_hartog_steady_state(disk, 0, i) for i in range(n)]
    y0 = np.zeros((5, n))
    for i, (state, info) in enumerate(orbits):
        y0[:4, i] = state(0.0)
        # continuous slip, fast against the regularisation's 2e-5 m/s
        assert info["min_slip_velocity"] > 1000 * bj.MacroslipFriction().slip_velocity, info
    result = bj.simulate(disk, INTACT, seed=0, y0=y0, **options)
    assert int(result.status) == 0
    times = np.asarray(result.time)
    exact = np.stack([state(times) for state, _ in orbits], axis=1)  # (4, N, M)
    out = {}
    for row, field, features, amplitudes in (
            (1, "blade_displacement", "harmonics", "amplitude"),
            (0, "tenon_displacement", "tenon_harmonics", "tenon_amplitude")):
        want = _sampled_harmonics(exact[row], options["window_periods"])
        # Den Hartog's orbit is half-wave symmetric: no even harmonics at all; the friction
        # gives the odd ones (trunk 3x 1.7 % of 1x, tenon 0.3 %)
        assert np.all(want[:, [1, 3]] < 1e-12 * want[:, :1]), field
        assert np.all(want[:, 2] > 1e-3 * want[:, 0]), field
        got = np.asarray(getattr(result, features))
        samples = np.asarray(getattr(result, field)).T
        out[field] = ((np.abs(got - want) / _allowance(want)).max(axis=0),
                      (np.max(np.abs(samples - exact[row]), axis=1) / want[:, 0]).max(),
                      np.max(np.abs(np.asarray(getattr(result, amplitudes))
                                    - amplitude(exact[row])) / amplitude(exact[row])))
    return out


def _assert_within(errors):
    for field, (harmonic, sample, amplitude_error) in errors.items():
        print(f"\n{field}: error / allowance per harmonic {harmonic}, samples / 1x "
              f"{sample:.1e}, amplitude {amplitude_error:.1e}")
        assert harmonic.max() < 1.0, (field, harmonic)  # 1x, 3x, 5x; 2x, 4x below 1e-5 of 1x
        assert sample < 1e-3, (field, sample)
        assert amplitude_error < 1e-3, (field, amplitude_error)


def test_tight_solve_matches_den_hartog_continuous_slip():
    """Den Hartog's exact orbit through `simulate` at the default laws (slip velocity 2e-5 m/s)
    with the default IMEX at a tight tolerance (rtol 1e-5, transient 1e-4; 10 + 4 periods,
    128 samples/period): every blade's trunk and tenon 1x, 3x, 5x within the allowance of the
    exact orbit's, 2x and 4x (zero on the exact orbit) below 1e-5 of 1x, amplitudes within
    0.1 % and every sample within 1e-3 of 1x. Measured: worst 0.082 of the allowance (trunk
    4x), samples 1.7e-5 of 1x.

    The regularisation's own error (tanh at 2e-5 m/s against the exact sgn), estimated by a
    scipy Radau solve (rtol 1e-11) of one regularised blade from the same state over 4 periods:
    ≤ 0.008 of the allowance on every harmonic, samples 2e-6 of 1x (blades 0 and 5).
    """
    _assert_within(_den_hartog_errors(dict(REDUCED, **TIGHT)))


@pytest.mark.xfail(strict=True, raises=AssertionError, reason=(
    "measured 2026-12-20 (10 + 4 periods): the default tolerances (rtol 3e-4, transient 1e-3) "
    "miss Den Hartog's orbit: trunk 1x 4.5x the allowance, 2x 140x, 4x 579x, samples 5.0e-2 "
    "of 1x (2026-12-19 on 6 + 2 periods: 6.9x, 377x, 670x; rtol 1e-4 with transient 1e-4 "
    "passed, 0.24)"))
def test_default_solve_matches_den_hartog_continuous_slip():
    """The same check with the default `simulate` (default tolerances) on the same 10 + 4
    periods (the tight solve's program: the tolerances are its inputs): not met (xfail,
    strict: it fails the run once it passes)."""
    _assert_within(_den_hartog_errors(dict(REDUCED)))


# --- the default cracked disk from rest against a tight explicit solve --------------------------

KEY_CRACK = bj.Crack(blade=0, depth=1.3e-3, location=0.065)


@pytest.fixture(scope="module")
def default_from_rest():
    """The default `simulate` of the paper's key crack (seed 0) on 6 + 2 periods from rest, and
    a diffrax Tsit5 solve (rtol 1e-8, atol 1e-11; `helpers.integrate`, nothing of the
    library's integrator) of `bladejax.equations_of_motion` over the same span, saved at the
    same times: (result, reference states (M, 5, N)). Tsit5 is explicit, so its step is set by
    the friction's stiffness (μN/(v_s m_t) = 1.8e7 1/s): 610k steps, far below its tolerance
    (at rtol 1e-10 the harmonics move by 4e-5 of the allowance, the samples by 3e-9 of 1x).
    The Tsit5 solve is stored (tests/_references.py; tests/test_references.py solves it again,
    slow)."""
    result = bj.simulate(bj.Disk(), KEY_CRACK, seed=0, **SMALL)
    assert int(result.status) == 0
    reference = Stored("tsit5_default_key_crack_small")
    np.testing.assert_allclose(np.asarray(result.time), reference.time, rtol=1e-14)
    return result, reference.states


def _default_errors(result, reference):
    """{field: (worst |error| / allowance per harmonic (5,), worst sample error / 1x,
    worst relative amplitude error)} of the trunk and tenon."""
    n_periods = SMALL["window_periods"]
    out = {}
    for row, field, features, amplitudes in (
            (1, "blade_displacement", "harmonics", "amplitude"),
            (0, "tenon_displacement", "tenon_harmonics", "tenon_amplitude")):
        want_samples = reference[:, row].T  # (N, M)
        want = _sampled_harmonics(want_samples, n_periods)
        got = np.asarray(getattr(result, features))
        samples = np.asarray(getattr(result, field)).T
        out[field] = (
            (np.abs(got - want) / _allowance(want)).max(axis=0),
            (np.max(np.abs(samples - want_samples), axis=1) / want[:, 0]).max(),
            np.max(np.abs(np.asarray(getattr(result, amplitudes)) - amplitude(want_samples))
                   / amplitude(want_samples)))
    return out


def test_default_solve_from_rest_1x_and_amplitude(default_from_rest):
    """Default laws, default tolerances, the key crack from rest (6 + 2 periods, not steady):
    every blade's trunk and tenon 1x within the allowance (0.1 %; measured 0.038 and 0.15 of
    it) and the amplitudes within 0.1 % (measured 1.7e-4, 3.9e-4)."""
    for field, (harmonic, _, amplitude_error) in _default_errors(*default_from_rest).items():
        print(f"\n{field}: 1x error / allowance {harmonic[0]:.3f}, amplitude {amplitude_error:.1e}")
        assert harmonic[0] < 1.0, (field, harmonic)
        assert amplitude_error < 1e-3, (field, amplitude_error)


@pytest.mark.xfail(strict=True, raises=AssertionError, reason=(
    "measured 2026-12-19: on this unsteady window from rest the default tolerances miss the "
    "allowance on 2x-5x (trunk 3x 4.8x it, tenon 2x 12x) and the samples (1.3e-3 and 2.2e-3 "
    "of 1x); with the transient at 3e-4 still 1.5x and 3.4x"))
def test_default_solve_from_rest_every_harmonic_and_sample(default_from_rest):
    """The rest of the criterion on the same solve: every blade's trunk and tenon 2x…5x
    within the allowance and every sample within 1e-3 of its blade's 1x. Not met (xfail,
    strict: it fails the run once it passes)."""
    for field, (harmonic, sample, _) in _default_errors(*default_from_rest).items():
        print(f"\n{field}: error / allowance per harmonic {harmonic}, samples / 1x {sample:.1e}")
        assert harmonic.max() < 1.0, (field, harmonic)
        assert sample < 1e-3, (field, sample)


# --- the harmonic balance at the default laws ---------------------------------------------------

#: The harmonic balance's defaults (H = 10, M = 4096, continuation, truncation check at H_c = 5)
#: on a 4-blade disk with the default laws; the tight time integration of test_regularisation.py.
HB_DISK = bj.Disk(n_blades=4)
HB_LINEAR = bj.Disk(n_blades=4, **LINEAR)


def _trunk_amplitudes(coefficients, n=5):
    """|1x…nx| of the trunks, (..., N, n), from real coefficients [a_0, a_1…a_H, b_1…b_H]
    (x = a_0 + Σ a_k cos kωt + b_k sin kωt), written here from that layout."""
    c = np.asarray(coefficients)[..., 1, :, :]
    h = (c.shape[-1] - 1) // 2
    return np.hypot(c[..., 1:n + 1], c[..., h + 1:h + 1 + n])


def _trunk_orbit_amplitudes(coefficients, m):
    """(max − min)/2 of every trunk's orbit synthesised at m points a period, (..., N)."""
    c = np.asarray(coefficients)[..., 1, :, :]
    h = (c.shape[-1] - 1) // 2
    theta = 2 * np.pi * np.arange(m) / m
    x = c[..., :1] + sum(c[..., [k]] * np.cos(k * theta) + c[..., [h + k]] * np.sin(k * theta)
                         for k in range(1, h + 1))
    return np.ptp(x, axis=-1) / 2


@pytest.mark.slow  # two harmonic balance programs (H = 10 checked, H = 5) and two tight
# solves: 721 s at load 8 with the programs cached; their first compiles 770 s and 271 s
def test_harmonic_balance_at_default_laws_1x_and_truncation_status():
    """4 blades, default laws, seed 0, uncracked and the key crack:

    - 1x of every trunk within the allowance of a tight IMEX time integration (rtol 1e-5,
      transient 1e-4, standard 50 + 16 periods, steadiness < 1e-6; measured 0.51 and 0.37 of
      the allowance);
    - status 6 exactly where docs/harmonic_balance.md says: the H = 10 solve converged
      (residual ≤ tolerance) and the truncation estimate, recomputed here from an H_c = 5
      solve as worst |A_k(H) − A_k(H_c)| / max(1e-3·A_k(H), 1e-5·A_1(H)) over trunks and
      1x…5x, is above 1 (measured 95 and 880); and the linear limit of the same disk, where
      the estimate is ~0, keeps status 0 in the same compiled program.
    """
    import equinox as eqx
    import jax
    import jax.numpy as jnp

    # The defaults but for the claim: 1x–5x asked for, so the check judges all five (and the
    # amplitudes); the default claims the 1x and the amplitude alone.
    hb = bj.HarmonicBalance(claimed=5)
    assert (hb.harmonics, hb.samples_per_period, hb.truncation_check) == (10, 4096, True)
    assert bj.HarmonicBalance().claimed == 1
    check = bj.HarmonicBalance(harmonics=5, truncation_check=False)  # H_c = ⌊0.5·H⌋

    def solve(cases, solver):
        systems = [bj.assemble(disk, crack, seed) for disk, crack, seed in cases]
        batch = jax.tree.map(lambda *a: jnp.stack(a), *systems)
        return eqx.filter_jit(jax.vmap(lambda s: bj.solve_periodic(s, solver)))(batch)

    default_cases = [(HB_DISK, None, 0), (HB_DISK, KEY_CRACK, 0)]
    linear_cases = [(HB_LINEAR, None, 0), (HB_LINEAR, None, 3)]
    full = solve(default_cases, hb)
    linear = solve(linear_cases, hb)  # the same compiled program: only disk values differ
    for solution, cases in ((full, default_cases), (linear, linear_cases)):
        low = solve(cases, check)
        assert np.all(np.asarray(low.status) == 0)
        a_full, a_low = (_trunk_amplitudes(s.coefficients) for s in (solution, low))
        estimate = np.max(np.abs(a_full - a_low) / np.maximum(1e-3 * a_full,
                                                              1e-5 * a_full[..., :1]),
                          axis=(-2, -1))
        amp_full, amp_low = (_trunk_orbit_amplitudes(s.coefficients, 4096)
                             for s in (solution, low))
        estimate = np.maximum(estimate, np.max(np.abs(amp_full - amp_low) / (1e-3 * amp_full),
                                               axis=-1))
        np.testing.assert_allclose(np.asarray(solution.truncation), estimate, rtol=1e-9,
                                   atol=1e-9)
        converged = np.asarray(solution.residual) <= hb.tolerance
        expected = np.where(converged, np.where(estimate > 1.0, 6, 0), 5)
        print(f"\nstatus {np.asarray(solution.status)}, estimate {estimate}")
        np.testing.assert_array_equal(np.asarray(solution.status), expected)
    assert np.all(np.asarray(full.status) == 6) and np.all(np.asarray(linear.status) == 0)
    for k, (disk, crack, seed) in enumerate(default_cases):
        reference = bj.simulate(disk, crack, seed=seed, **TIGHT)
        assert int(reference.status) == 0 and float(reference.steadiness) < 1e-6
        want = np.asarray(reference.harmonics)
        error = np.abs(_trunk_amplitudes(full.coefficients)[k] - want) / _allowance(want)
        print(f"case {k}: HB vs time integration, error / allowance per harmonic "
              f"{error.max(axis=0)}")
        assert error[:, 0].max() < 1.0, error[:, 0]
