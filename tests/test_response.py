"""Forced-response curves by continuation of the harmonic balance, and their stability (issue 26).

References, all computed here: the exact linear FRF (a complex 2 × 2 solve per blade,
`helpers.linear_steady_state`); a fixed-step RK4 integration of `bladejax.equations_of_motion`
(one period with `jax.jacfwd` for the monodromy matrix; many periods for the drift and the 1x).

The nonlinear case (`FOLD`): 3 blades, no tenon friction, no shroud spring, gaps of the
default 5 µm each closing on the tenon mode (~1.1 kHz) with a softer gap law (softplus width
1e-6 m) and a light tenon damping (1 N·s/m): a hardening curve whose overhang folds twice
(≈ 1064.7 and 1164.2 Hz), traced down from 1200 Hz: lower (gaps open) branch, fold, the
unstable middle branch, fold, the upper branch. H = 5, M = 64.
"""

import dataclasses
import warnings

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.optimize import linear_sum_assignment

import bladejax
from bladejax._solvers import _harmonic
from bladejax._studies import _response
from bladejax._solvers._fourier import derivative, project, synthesize
from helpers import LINEAR, linear_steady_state

FOLD = dict(n_blades=3, tenon_friction=0.0, shroud_stiffness=0.0, force_amplitude=20.0,
            tenon_damping=1.0, gap_law=bladejax.UnilateralSpring(smoothing=1e-6))
FOLD_HB = bladejax.HarmonicBalance(harmonics=5, samples_per_period=64, continuation=(),
                                   truncation_check=False)
# The linear-limit curves: FOLD_HB's sizes on 3 blades, at a tighter tolerance (an input of
# the compiled corrector): every curve of this file, the speed sweep's too, shares its programs.
LINEAR_HB = bladejax.HarmonicBalance(harmonics=5, samples_per_period=64, continuation=(),
                                     truncation_check=False, tolerance=1e-12)
STEPS = 1000  # RK4 steps per period of the references (1000 and 2000 agree to 1e-10)


@pytest.fixture(scope="module")
def folding():
    disk = bladejax.Disk(**FOLD)
    curve = bladejax.frequency_response(disk, seed=0, frequency_range=(1200.0, 1000.0),
                                        solver=FOLD_HB, max_points=120)
    return disk, curve


def _rk4(system, y0, period, steps, n_periods):
    """States at the n·steps step ends of a fixed-step RK4 from y0 (the references' integrator,
    written here from the equations of motion)."""
    h = period / steps
    f = lambda t, y: bladejax.equations_of_motion(t, y, system)  # noqa: E731

    def step(y, i):
        t = i * h
        k1 = f(t, y)
        k2 = f(t + h / 2, y + h / 2 * k1)
        k3 = f(t + h / 2, y + h / 2 * k2)
        k4 = f(t + h, y + h * k3)
        y = y + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        return y, y

    return jax.lax.scan(step, y0, jnp.arange(steps * n_periods))[1]


@jax.jit
def _monodromy(system, y0, period):
    one = lambda y: _rk4(system, y.reshape(y0.shape), period, STEPS, 1)[-1].ravel()  # noqa
    return jax.jacfwd(one)(y0.ravel())


@jax.jit
def _monodromy_rk4(system, y0, period):  # the stiff tenon: 8000 steps (h ≈ 1e-7 s at 1.2 kHz)
    one = lambda y: _rk4(system, y.reshape(y0.shape), period, 8000, 1)[-1].ravel()  # noqa
    return jax.jacfwd(one)(y0.ravel())


_flow = jax.jit(_rk4, static_argnums=(3, 4))


def _on_branch(disk, curve, p, hb=FOLD_HB):
    """The system at point p and the state y(0) of its periodic solution: x and ẋ from the
    coefficients, the slider state from the harmonic balance's march."""
    system = dataclasses.replace(bladejax.assemble(disk, None, 0),
                                 frequency=jnp.asarray(curve.frequency[p]))
    c = jnp.asarray(curve.coefficients[p])
    x = synthesize(c, 64)[0]
    v = synthesize(derivative(c, system.frequency), 64)[0]
    w = _harmonic._march(system, c[1] - jnp.roll(c[1], -1, axis=0), hb)[0]
    return system, jnp.concatenate([x, v, w[None]], axis=0)


def _picks(curve):
    """Six points: far from and next to each fold, on all three branches, and the most
    unstable one."""
    folds = np.flatnonzero(curve.fold)
    rho = np.abs(curve.multipliers[:, 0])
    return {"lower, far": 1, "lower, at the fold": folds[0] - 1,
            "middle, at the fold": folds[0] + 1, "middle, most unstable": int(np.argmax(rho)),
            "upper, at the fold": folds[1] + 1, "upper, far": curve.n_points - 2}


@pytest.mark.parametrize("sweep", ["frequency", "rpm"])
def test_linear_limit_curve_equals_the_exact_frf(sweep):
    """LINEAR disk of 3 blades through its first resonance family (150 → 300 Hz; or 9000 →
    18000 rpm with k_r(Ω) and c_b(Ω) at every speed): every point's complex 1x of trunk and
    tenon equals the complex frequency-domain solve at that point's ω (and rpm) to 1e-8 of the
    point's largest 1x; the curve reaches its range; the peaks are resolved (the largest
    amplitude of the curve within 1 % of the exact FRF's on a 4000-point grid)."""
    disk = bladejax.Disk(n_blades=3, **LINEAR)
    hb = LINEAR_HB
    span = (150.0, 300.0)
    kwargs = (dict(frequency_range=span) if sweep == "frequency"
              else dict(rpm_range=(span[0] * 60.0, span[1] * 60.0)))
    curve = bladejax.frequency_response(disk, seed=3, solver=hb, **kwargs)
    assert curve.stop == "range reached"
    assert curve.frequency_hz[-1] >= span[1] and curve.frequency_hz[0] == pytest.approx(span[0])
    errors = []
    frequency_sweep = _linear_at(disk, curve.frequency, 3)
    for p in range(curve.n_points):
        exact = (frequency_sweep[p] if sweep == "frequency"
                 else linear_steady_state(dataclasses.replace(disk, rpm=float(curve.rpm[p])), 3))
        scale = np.abs(exact).max()
        errors.append(max(np.abs(curve.blade_1x[p] - exact[:, 1]).max(),
                          np.abs(curve.tenon_1x[p] - exact[:, 0]).max()) / scale)
    assert max(errors) <= 1e-8, max(errors)
    if sweep == "frequency":  # the peaks resolved: against a fine grid of the exact FRF
        grid = 2 * np.pi * np.linspace(*span, 4000)
        peak = np.abs(_linear_at(disk, grid, 3)[:, :, 1]).max()
        assert np.abs(curve.blade_1x).max() >= 0.99 * peak
    else:  # the speed sweep changes the rotating stiffness: ω/(2π) = rpm/60 at every point
        np.testing.assert_allclose(curve.rpm, curve.frequency_hz * 60.0, rtol=1e-12)


def _linear_at(disk, omega, seed):
    """The exact linear 1x (tenon, trunk) per blade at excitation ω (rad/s, an array) with the
    stiffness and damping of the disk's own rpm (a frequency sweep), shape (ω, N, 2)."""
    from helpers import _blade_matrices

    system, _, k_t, mass, damping = _blade_matrices(disk, seed)
    omega = np.atleast_1d(omega)[:, None, None]
    out = []
    for i in range(disk.n_blades):
        k = float(system.blade_stiffness[i])
        stiffness = np.array([[k_t + k, -k], [-k, k]])
        force = np.array([0.0, disk.force_amplitude
                          * np.exp(2j * np.pi * disk.engine_order * i / disk.n_blades)])
        out.append(np.linalg.solve(-omega**2 * mass + 1j * omega * damping + stiffness,
                                   np.broadcast_to(force, (omega.shape[0], 2))[..., None])[..., 0])
    return np.stack(out, axis=1)


def test_folding_curve_passes_both_folds_and_stability_changes_there(folding):
    """The hardening curve: two folds (the frequency component of the tangent changes sign),
    at ≈ 1064.7 and 1164.2 Hz; stability changes at each fold and nowhere else (a real
    multiplier crosses +1 there); the curve reaches 1000 Hz; ≤ 6 evaluations per point."""
    _, curve = folding
    assert curve.stop == "range reached"
    folds = np.flatnonzero(curve.fold)
    assert folds.size == 2
    np.testing.assert_allclose(curve.frequency_hz[folds], [1064.7, 1164.2], atol=0.5)
    changes = np.flatnonzero(curve.stable[1:] != curve.stable[:-1]) + 1
    # the change of stability is at the fold's point or next to it
    assert changes.size == 2 and np.all(np.abs(changes - folds) <= 1)
    assert curve.stable[0] and curve.stable[-1] and not curve.stable[folds[0] + 1]
    assert np.all(curve.bifurcation[folds] == 1)
    assert curve.evaluations[1:].mean() <= 6


def test_curves_traced_at_once_equal_each_traced_alone(folding):
    """Two curves of the folding disk in one batch (`frequency_responses`): the fixture's
    intact seed 0, and a crack in blade 1 of seed 4. Each equals the same curve traced alone
    by `frequency_response` bit for bit (a curve alone runs the program of a pair): every
    point's ω, complex 1x, residual and evaluations, and the stop."""
    disk, alone0 = folding
    kw = dict(frequency_range=(1200.0, 1000.0), solver=FOLD_HB, max_points=120)
    crack = bladejax.Crack(blade=1, depth=1.0e-3, location=0.05)
    batch = bladejax.frequency_responses(disk, [(None, 0), (crack, 4)], stability=False, **kw)
    alone = [alone0, bladejax.frequency_response(disk, crack, seed=4, stability=False, **kw)]
    for got, want in zip(batch, alone):
        assert got.stop == want.stop == "range reached"
        for name in ("frequency", "blade_1x", "tenon_1x", "residual", "evaluations"):
            np.testing.assert_array_equal(getattr(got, name), getattr(want, name), name)
        assert (got.attrs["seed"], got.attrs["crack.blade"]) == (
            want.attrs["seed"], want.attrs["crack.blade"])
    # the two curves differ: a lane does not see the other's disk
    scale = np.abs(alone0.blade_1x).max()
    assert np.abs(batch[1].blade_1x[-1] - batch[0].blade_1x[-1]).max() > 1e-3 * scale


def test_hill_multipliers_match_the_monodromy_matrix(folding):
    """At six points of the folding curve (both folds' neighbours, far points on the stable
    branches, the most unstable point) the Floquet multipliers of Hill's method equal the
    eigenvalues of the monodromy matrix (jacfwd through one period of RK4) to 1e-2 (measured
    ≤ 5.1e-3, at the upper fold; ≤ 2.5e-4 elsewhere), and the stability verdict agrees."""
    disk, curve = folding
    for name, p in _picks(curve).items():
        system, y0 = _on_branch(disk, curve, p)
        mu = np.linalg.eigvals(np.asarray(_monodromy(system, y0, 2 * np.pi / curve.frequency[p])))
        mu = mu[np.abs(mu - 1) > 1e-9]  # the inert sliders (no shroud spring): exactly 1
        hill = curve.multipliers[p][: mu.size]
        cost = np.abs(hill[:, None] - mu[None, :])
        rows, cols = linear_sum_assignment(cost)
        assert cost[rows, cols].max() <= 1e-2, (name, cost[rows, cols].max())
        assert (np.abs(mu).max() <= 1 + bladejax._studies._response.STABILITY_MARGIN) == curve.stable[p], name


def test_stable_points_match_time_integration_and_an_unstable_one_drifts(folding):
    """Started on the branch: at stable points (far from and next to both folds) the 1x of the
    10th period of a RK4 integration equals the point's 1x within the accuracy criterion
    (0.1 %); at the most unstable point the distance from the periodic orbit grows > 100×
    over 30 periods (measured 2400×), at a stable one it does not grow."""
    disk, curve = folding
    picks = _picks(curve)
    for name in ("lower, far", "lower, at the fold", "upper, at the fold", "upper, far"):
        p = picks[name]
        assert curve.stable[p], name
        system, y0 = _on_branch(disk, curve, p)
        ys = np.asarray(_flow(system, y0, 2 * np.pi / curve.frequency[p], 256, 30))
        last = ys[9 * 256 - 1:10 * 256 - 1, 1]  # x_b at t = 9T + jT/256, j = 0 … 255
        c = np.asarray(project(jnp.asarray(last), 1))
        one_x = c[:, 1] - 1j * c[:, 2]
        err = np.abs(one_x - curve.blade_1x[p]) / (1e-3 * np.abs(curve.blade_1x[p]))
        assert err.max() <= 1.0, (name, err.max())

    def distances(p):
        system, y0 = _on_branch(disk, curve, p)
        ys = np.asarray(_flow(system, y0, 2 * np.pi / curve.frequency[p], 256, 30))
        ends = ys[255::256, :2]  # after each period
        return np.abs(ends - np.asarray(y0)[None, :2]).max(axis=(1, 2))

    unstable = picks["middle, most unstable"]
    assert not curve.stable[unstable]
    d = distances(unstable)
    assert d[-1] > 100 * d[0] and d[-1] > 1e-3 * np.abs(curve.blade_1x[unstable]).max()
    d = distances(picks["upper, far"])
    assert d[-1] < 10 * d[0] + 1e-12


def test_curve_of_a_sharper_gap_law_does_not_step_over_the_overhang():
    """The folding disk with a 3.3× sharper gap law (softplus width 3e-7 m): its overhang
    folds at ≈ 1059.0 and ≈ 1164.2 Hz (M = 256: exactly these two folds, 85 points). An
    undamped corrector jumped from the lower branch straight onto the upper one, far from
    its predictor, and the curve stepped over the whole overhang: 11 points, no fold, "range
    reached" (79f43d5). Damped, every fold found lies at one of the two ends (at this test's
    M = 64 the upper end wiggles: several sign changes of the tangent within 1 Hz)."""
    disk = bladejax.Disk(**{**FOLD, "gap_law": bladejax.UnilateralSpring(smoothing=3e-7)})
    curve = bladejax.frequency_response(disk, seed=0, frequency_range=(1200.0, 1000.0),
                                        solver=FOLD_HB, max_points=300, stability=False)
    assert curve.stop == "range reached"
    folds = curve.frequency_hz[curve.fold]
    lower = (folds > 1058.5) & (folds < 1059.5)
    upper = (folds > 1163.0) & (folds < 1164.7)
    assert lower.sum() == 1 and upper.any() and np.all(lower | upper), folds


@pytest.mark.slow
def test_damped_corrector_takes_full_steps_at_the_converged_laws():
    """At the default (converged) contact laws the undamped Newton from the first tangent
    predictor (3.8 Hz ahead) did not converge within 30 evaluations, so the step control
    halved the step (arclength 0.025, measured on 79f43d5); the damped corrector converges
    from the full step. Each point is a root (max|R|/f0 below the tolerance) on the hyperplane of its
    predictor, and the first step is the full `step`. 3 blades, H = 10, M = 4096 (the
    default sampling): ~40–80 s, mostly the first point's regularisation continuation."""
    disk = bladejax.Disk(n_blades=3)
    hb = bladejax.HarmonicBalance(harmonics=10, truncation_check=False)
    curve = bladejax.frequency_response(disk, frequency_range=(200.0, 330.0), solver=hb,
                                        max_points=3, max_iterations=30, target_iterations=10,
                                        stability=False)
    assert curve.stop == "point budget"
    assert curve.arclength[1] == pytest.approx(0.05, rel=1e-12)
    assert np.all(curve.residual <= hb.tolerance)
    assert curve.frequency_hz[1] > 203.0 and np.all(np.diff(curve.frequency) > 0)


def _matched(a, b):
    """The largest distance between the multipliers `a` and `b` paired one to one."""
    cost = np.abs(np.asarray(a)[:, None] - np.asarray(b)[None, :])
    rows, cols = linear_sum_assignment(cost)
    return cost[rows, cols].max()


def test_monodromy_multipliers_match_rk4_and_hill_on_the_folding_curve(folding):
    """The library's monodromy matrix (`jax.jacfwd` through one period of its IMEX
    integration, steps held) at the six points of the folding curve: its multipliers equal
    the RK4 monodromy's to 5e-4 (measured 5.4e-5 next to the upper fold, where a real
    multiplier is near +1; ≤ 7.2e-7 elsewhere), and its stability verdict is Hill's, the
    unstable middle branch included."""
    disk, curve = folding
    sweep = _response._lane_sweep(disk, bladejax.Crack(blade=0, depth=0.0, location=0.0), 0,
                                  follows_speed=False)  # the intact disk's frequency sweep
    for name, p in _picks(curve).items():
        system, y0 = _on_branch(disk, curve, p)
        mono, activity, ok = _response._monodromy_matrix(
            sweep, FOLD_HB, jnp.asarray(curve.coefficients[p]), jnp.asarray(curve.frequency[p]))
        assert bool(ok), name
        got = _response.monodromy_multipliers(mono, activity)
        ref = np.linalg.eigvals(np.asarray(_monodromy(system, y0, 2 * np.pi / curve.frequency[p])))
        assert _matched(got, ref) <= 5e-4, (name, _matched(got, ref))
        assert (np.abs(got).max() <= 1 + _response.STABILITY_MARGIN) == curve.stable[p], name


def test_stability_with_friction_is_the_monodromy_matrix():
    """With tenon friction (the folding disk with μ = 0.01 at the default slip velocity: the
    tenons slip, ~0.01 m/s; Hill was measured wrong with friction, docs/harmonic_balance.md)
    `stability=True` takes the monodromy matrix, without a warning; its multipliers equal a
    RK4 monodromy's (8000 steps a period; 32000 agree to 1e-7) to 1e-4 (measured 2.0e-5;
    Hill's are 0.12 off here). Forcing Hill there warns; the gap-law disk takes Hill without
    a warning."""
    disk = bladejax.Disk(**{**FOLD, "tenon_friction": 0.01})
    kw = dict(frequency_range=(1200.0, 1190.0), solver=FOLD_HB, max_points=2)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        curve = bladejax.frequency_response(disk, **kw)
        hill = bladejax.frequency_response(bladejax.Disk(**FOLD), stability=True, **kw)
        bladejax.frequency_response(disk, stability=False, **kw)
    assert curve.attrs["stability"] == "monodromy" and hill.attrs["stability"] == "hill"
    for p in range(curve.n_points):
        system, y0 = _on_branch(disk, curve, p)
        ref = np.linalg.eigvals(np.asarray(_monodromy_rk4(system, y0,
                                                          2 * np.pi / curve.frequency[p])))
        assert _matched(curve.multipliers[p], ref) <= 1e-4, (p, _matched(curve.multipliers[p], ref))
    assert np.all(curve.stable)
    with pytest.warns(UserWarning, match="validated on the gap laws alone"):
        bladejax.frequency_response(disk, stability="hill", **kw)
    with pytest.raises(ValueError, match=r"stability = 'floquet': allowed True, False"):
        bladejax.frequency_response(disk, stability="floquet", **kw)


@pytest.mark.slow
def test_friction_curve_points_match_time_integration():
    """The Table 1 disk with friction (4 blades at the SOFT laws of tests/helpers.py, H = 10,
    M = 512; stability by the monodromy matrix): at two points of its curve from 250 Hz
    (~5 and ~6 mm) a RK4 integration (4000 steps a period) from the point's own state gives,
    over its 40th period, every trunk's complex 1x within the accuracy criterion (0.1 % of
    |X|) of the curve's (measured 0.33 at 251.6 Hz and 0.52 at 257.7 Hz; the IMEX at rtol 1e-7
    of `sweeps/response_friction_validation.py` gives the same); both points are stable and
    the state's change per period falls more than 10× over the 40 periods (measured 42× and
    340×; a largest |μ| of ≈ 0.92: 0.92^40 ≈ 0.04). ~1 min."""
    from helpers import SOFT

    disk = bladejax.Disk(n_blades=4, **SOFT)
    hb = bladejax.HarmonicBalance(harmonics=10, samples_per_period=512, slider_substeps=4,
                                  continuation=(5.0, 1.58), truncation_check=False)
    curve = bladejax.frequency_response(disk, seed=0, frequency_range=(250.0, 320.0),
                                        solver=hb, max_points=20)
    assert curve.attrs["stability"] == "monodromy"
    steps, periods = 4000, 40
    for p in (1, curve.n_points - 1):
        assert curve.stable[p], p
        system, y0 = _on_branch(disk, curve, p, hb)
        ys = np.asarray(_flow(system, y0, 2 * np.pi / curve.frequency[p], steps, periods))
        last = ys[(periods - 1) * steps - 1:periods * steps - 1, 1]
        k = np.asarray(project(jnp.asarray(last), 1))
        err = np.abs(k[:, 1] - 1j * k[:, 2] - curve.blade_1x[p]) / (1e-3 * np.abs(curve.blade_1x[p]))
        assert err.max() <= 1.0, (p, err.max())
        change = np.abs(np.diff(ys[steps - 1::steps, :2], axis=0)).max(axis=(1, 2))
        assert change[-1] < 0.1 * change[0], (p, change[0], change[-1])


def test_bad_input_is_refused_with_value_and_range():
    """Both ranges or none, a degenerate range, a step outside its bounds, a bad solver: a
    ValueError/TypeError naming the value and what is allowed, before anything is solved."""
    disk = bladejax.Disk(n_blades=4, **LINEAR)
    with pytest.raises(ValueError, match="exactly one of frequency_range"):
        bladejax.frequency_response(disk, frequency_range=(1, 2), rpm_range=(1, 2))
    with pytest.raises(ValueError, match="exactly one of frequency_range"):
        bladejax.frequency_response(disk)
    with pytest.raises(ValueError, match="start != end"):
        bladejax.frequency_response(disk, frequency_range=(100.0, 100.0))
    with pytest.raises(ValueError, match=r"frequency_range\[0\]"):
        bladejax.frequency_response(disk, frequency_range=(-1.0, 100.0))
    with pytest.raises(ValueError, match="min_step"):
        bladejax.frequency_response(disk, frequency_range=(1.0, 100.0), step=0.1, min_step=0.2)
    with pytest.raises(TypeError, match="HarmonicBalance"):
        bladejax.frequency_response(disk, frequency_range=(1.0, 100.0), solver="IMEX")


def test_cli_response_writes_netcdf_figure_and_summary(tmp_path):
    """`bladejax response CONFIG.toml` on the LINEAR disk (H = 1, as the linear-limit test:
    same compile) with a crack: healthy.nc and cracked.nc whose 1x equal the API's curve,
    figures/response.png, summary.txt, exit code 0 (both curves reached the range)."""
    import xarray as xr

    from bladejax.cli import main

    config = tmp_path / "curve.toml"
    config.write_text(
        "[disk]\nn_blades = 3\ntenon_friction = 0.0\ngap_left = 1.0\ngap_right = 1.0\n"
        "shroud_stiffness = 0.0\n"
        "[response]\nfrequency_range = [150.0, 300.0]\nseed = 3\nmax_points = 200\n"
        "[crack]\nblade = 1\ndepth = 1.3e-3\nlocation = 0.065\n"
        "[harmonic_balance]\nharmonics = 5\nsamples_per_period = 64\ncontinuation = []\n"
        "truncation_check = false\ntolerance = 1e-12\n")
    out = tmp_path / "out"
    assert main(["response", str(config), "--out", str(out)]) == 0
    assert (out / "figures" / "response.png").stat().st_size > 10_000
    assert "range reached" in (out / "summary.txt").read_text()
    healthy = xr.load_dataset(out / "healthy.nc")
    cracked = xr.load_dataset(out / "cracked.nc")
    disk = bladejax.Disk(n_blades=3, **LINEAR)
    api = bladejax.frequency_response(disk, seed=3, frequency_range=(150.0, 300.0),
                                      solver=LINEAR_HB)
    np.testing.assert_array_equal(healthy.blade_1x_real.values, api.blade_1x.real)
    np.testing.assert_array_equal(healthy.frequency_hz.values, api.frequency_hz)
    assert healthy.attrs["stop"] == "range reached" and cracked.attrs["crack.blade"] == 1
    # the crack softens blade 1: its largest 1x is at a lower frequency than the healthy one's
    peak = lambda ds: float(ds.frequency_hz[np.argmax(ds.amplitude.values[:, 1])])  # noqa
    assert peak(cracked) < peak(healthy)
