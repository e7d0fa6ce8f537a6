"""Every saved sample of `simulate` with the default solver and tolerances against independent
references: the exact frequency-domain response of the linear limit (contact laws inactive) and
tight diffrax solves at the softer laws `helpers.SOFT` (an explicit reference cannot integrate
the default laws affordably; tests/test_default_path.py checks those).

A missing or unwritten sample shifts a harmonic by up to 2/M of the amplitude (M samples), inside
a 0.1 % feature tolerance; these tests compare the samples themselves, so it cannot hide.
"""

import functools

import diffrax as dfx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import bladejax as bj
from bladejax._solvers import _integrators as integrators

from _references import Stored
from helpers import LINEAR, SOFT, linear_steady_state

TIGHT = dict(solver=dfx.Dopri8(), rtol=1e-10, atol=1e-13)
#: The default and two tighter settings (the transient tightened in step with the window).
TOLERANCES = {"default": {},
              "rtol1e-4": dict(solver=bj.IMEX(transient_rtol=1e-3), rtol=1e-4, atol=1e-7),
              "rtol1e-5": dict(solver=bj.IMEX(transient_rtol=1e-4), rtol=1e-5, atol=1e-8)}
STEEL_24 = dict(n_blades=24, youngs_modulus=2.0e11, density=7850.0, poisson_ratio=0.3)
DISKS = {"table1": bj.Disk(**LINEAR), "steel24": bj.Disk(**STEEL_24, **LINEAR)}
REDUCED = dict(transient_periods=10, window_periods=4, samples_per_period=128)


def _sample_error(result, reference):
    """Largest |difference| over every saved sample of both output fields, relative to the
    reference's largest displacement of that field."""
    errors = []
    for field in ("blade_displacement", "tenon_displacement"):
        got, want = np.asarray(getattr(result, field)), np.asarray(getattr(reference, field))
        assert got.shape == want.shape and np.all(np.isfinite(got)), field
        errors.append(np.max(np.abs(got - want)) / np.max(np.abs(want)))
    return max(errors)


@functools.lru_cache(maxsize=None)
def _linear(name, tolerance):
    """`simulate` of the linear-limit disk `name` at standard size, seed 3, with the
    `TOLERANCES[tolerance]` or ("tight") Dopri8, solved once for the module: the tests that read
    the same solve share it (and its compiled program). The 12-blade disk's tight Dopri8 is
    stored (tests/_references.py; tests/test_references.py solves it again, slow)."""
    if (name, tolerance) == ("table1", "tight"):
        return Stored("dopri8_linear_standard_seed3")
    options = TIGHT if tolerance == "tight" else TOLERANCES[tolerance]
    return bj.simulate(DISKS[name], None, seed=3, **options)


def test_linear_run_writes_the_last_sample():
    """The unwritten last sample (it was exactly 0.0; before the fix the default's 1x was 4.8e-4
    off at this size): on the default solve of the linear-limit disk at standard size (50 + 16
    periods, the solve of the two tests below), the last sample is written and no worse than the
    others against the tight Dopri8 `simulate`. (Its reproducer, 20 + 4 periods, compiled two
    programs of its own for the same property.)"""
    got, want = _linear("table1", "default"), _linear("table1", "tight")
    assert int(got.status) == 0 and int(want.status) == 0
    assert np.all(np.abs(np.asarray(got.blade_displacement)[-1]) > 1e-5)  # was exactly 0.0
    for field in ("blade_displacement", "tenon_displacement"):
        error = np.abs(np.asarray(getattr(got, field)) - np.asarray(getattr(want, field)))
        assert error[-1].max() <= 1.5 * error[:-1].max(), field


# The 24-blade steel disk (two programs of its own: 24 blades) is in the slow set; the 12-blade
# disk checks the same property, through the same code, in the default run.
@pytest.mark.parametrize("name", ["table1", pytest.param("steel24", marks=pytest.mark.slow)])
def test_linear_limit_through_simulate_matches_exact_solve(name):
    """Standard sizes (50 + 16 periods, 256 samples/period), seed 3: every blade's complex 1x
    of tenon and trunk against (−ω²M + iωC + K)⁻¹F; default solver within 1e-4, Dopri8 within
    1e-6 (before the fix of the unwritten last sample, the default gave 4.8e-4)."""
    disk = DISKS[name]
    exact = linear_steady_state(disk, 3)
    for result, bound in ((_linear(name, "default"), 1e-4), (_linear(name, "tight"), 1e-6)):
        assert int(result.status) == 0
        window = bj.SolveOptions().window_periods  # the standard size
        for col, field in enumerate(("tenon_displacement", "blade_displacement")):
            x = np.asarray(getattr(result, field))
            spectrum = np.fft.rfft(x, axis=0) / x.shape[0]
            one_x = 2 * spectrum[window]
            error = np.abs(one_x - exact[:, col]) / np.abs(exact[:, col])
            # The tenon mode decays at only 8.4 1/s: after 50 periods its remainder leaks
            # 1.4e-6 into the tenon's 1x bin whatever the solver; the trunk's is below 1e-6.
            allowed = max(bound, 3e-6) if field == "tenon_displacement" else bound
            assert error.max() < allowed, (field, error.max())
            # Linear: no 2x…5x beyond rounding and the decayed transient.
            higher = 2 * np.abs(spectrum[[2 * window, 3 * window, 4 * window, 5 * window]])
            assert higher.max() < 2e-5 * np.abs(exact[:, col]).max()  # measured 6e-6
        # The features the user reads agree with the same exact amplitudes.
        np.testing.assert_allclose(np.asarray(result.harmonics)[:, 0], np.abs(exact[:, 1]),
                                   rtol=bound)


# The default run checks the default and the tightest; the middle one (a point between, two
# compiles of its own) is in the slow set.
@pytest.mark.parametrize("tolerance", ["default", pytest.param("rtol1e-4", marks=pytest.mark.slow),
                                       "rtol1e-5"])
def test_linear_limit_every_sample_matches_tight_solve(tolerance):
    result = _linear("table1", tolerance)
    assert int(result.status) == 0
    # Measured 7.0e-4, 7.6e-4, 6.4e-4 (2026-12-19): the same at all three tolerances, so not
    # the tolerance's error but the tenon mode's (917 Hz, decaying at 8.4 1/s) remainder
    # between steps as long as the step cap (four save intervals) allows.
    assert _sample_error(result, _linear("table1", "tight")) < 1e-3


@pytest.fixture(scope="module")
def standard_tight():
    """`simulate(Disk(**SOFT), Crack(), **TIGHT, **REDUCED)`, stored (tests/_references.py)."""
    return Stored("dopri8_soft_reduced_crack")


def _within_feature_tolerance(result, reference):
    """Worst harmonic error over the allowance of issue 5: each 1x–5x within 0.1 % of itself
    or 1e-5 of the blade's 1x, whichever is larger (≤ 1 passes)."""
    h, hr = np.asarray(result.harmonics), np.asarray(reference.harmonics)
    allowed = np.maximum(1e-3 * np.abs(hr), 1e-5 * hr[:, :1])
    return np.max(np.abs(h - hr) / allowed)


# The default run checks the default and the tightest; the middle one (a point between, two
# compiles of its own) is in the slow set.
@pytest.mark.parametrize("tolerance", ["default", pytest.param("rtol1e-4", marks=pytest.mark.slow),
                                       "rtol1e-5"])
def test_standard_case_every_sample_matches_tight_solve(tolerance, standard_tight):
    """The standard cracked case, reduced window (10 + 4 periods, 128 samples/period): every
    sample of both fields, and the features within the documented allowance."""
    result = bj.simulate(bj.Disk(**SOFT), bj.Crack(), **TOLERANCES[tolerance], **REDUCED)
    assert int(result.status) == 0 and int(standard_tight.status) == 0
    assert _within_feature_tolerance(result, standard_tight) < 1.0
    np.testing.assert_allclose(result.amplitude, standard_tight.amplitude, rtol=1e-3)
    # Measured 2.5e-5, 2.5e-5, 3.9e-6 (2026-12-19; the default and rtol 1e-4 share the
    # transient rtol 1e-3, whose error dominates): margins of 4-5x.
    bound = {"default": 1e-4, "rtol1e-4": 1e-4, "rtol1e-5": 2e-5}[tolerance]
    assert _sample_error(result, standard_tight) < bound


def _linear_system():
    return bj.assemble(DISKS["table1"], None, 3)


def test_steps_covering_several_save_points_write_every_one():
    """Started on its exact steady state, the linear disk's step is limited only by the cap of
    four save intervals a step: every step then covers several save points, the last one
    included. Every save point must
    be the dense output of the step that covers it (against a tight diffrax solve)."""
    disk = DISKS["table1"]
    system = _linear_system()
    omega, period = disk.excitation_frequency, float(disk.period)
    exact = linear_steady_state(disk, 3)  # (N, 2): tenon, trunk
    y0 = np.zeros((5, disk.n_blades))
    y0[:2] = exact.T.real  # x(0) = Re X
    y0[2:4] = (1j * omega * exact.T).real  # v(0) = Re(iωX)
    y0 = jnp.asarray(y0)
    ts = jnp.asarray(np.arange(2 * 256) / 256 * period)
    sol = jax.jit(lambda s: integrators.integrate_stats(
        s, y0, 0.0, ts[-1], ts, rtol=1e-5, atol=1e-8, max_steps=100_000, saves_per_step=4))(
        system)
    assert int(sol.status) == 0
    assert int(sol.num_accepted) <= len(ts) // 3  # steps covered several save points each
    ref = dfx.diffeqsolve(dfx.ODETerm(bj.equations_of_motion), dfx.Dopri8(), 0.0, ts[-1], 1e-6,
                          y0, args=system, saveat=dfx.SaveAt(ts=ts),
                          stepsize_controller=dfx.PIDController(rtol=1e-11, atol=1e-14),
                          max_steps=100_000).ys
    ys, ref = np.asarray(sol.ys), np.asarray(ref)
    assert np.all(np.isfinite(ys))
    scale = np.max(np.abs(ref[:, :2]), axis=(0, 2))
    error = np.max(np.abs(ys[:, :2] - ref[:, :2]), axis=(0, 2)) / scale
    assert error.max() < 1e-4, error
    np.testing.assert_array_equal(ys[-1], np.asarray(sol.y_final))  # the last one is y(t_end)


def test_unwritten_samples_are_nan():
    """A solve stopped early (max_steps) leaves its later save points NaN, never 0.0."""
    system = _linear_system()
    period = float(DISKS["table1"].period)
    ts = jnp.asarray((np.arange(64) / 32) * period)
    sol = integrators.integrate_stats(system, jnp.zeros((5, system.n_blades)), 0.0, ts[-1], ts,
                                      rtol=1e-6, atol=1e-9, max_steps=5)
    assert int(sol.status) == 1
    ys = np.asarray(sol.ys)
    assert np.all(np.isnan(ys[-1])) and np.all(np.isfinite(ys[0]))


def test_implicit_slider_every_sample_matches_tight_solve(standard_tight):
    """`IMEX(implicit_slider=True)` (the shroud slider rate implicit too) on the standard cracked
    case, reduced window: the features within the documented allowance of the tight Dopri8 solve
    (max(0.1 %, 1e-5 of 1x); measured 0.57 of it) and every sample of both fields within 1e-3
    (measured 1.5e-4, as the default's 2.2e-4)."""
    result = bj.simulate(bj.Disk(**SOFT), bj.Crack(), solver=bj.IMEX(implicit_slider=True),
                         **REDUCED)
    assert int(result.status) == 0
    assert _within_feature_tolerance(result, standard_tight) < 1.0
    np.testing.assert_allclose(result.amplitude, standard_tight.amplitude, rtol=1e-3)
    assert _sample_error(result, standard_tight) < 1e-3
