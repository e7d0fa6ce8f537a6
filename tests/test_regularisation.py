"""Convergence of the features in each numerical regularisation, through `simulate` with the
default solver (issue 16; the full-size study is `sweeps/regularisation.py`, MODEL.md §5a).

Reduced size (10 + 4 periods, 128 samples/period; the compiled program of the default-solver
tests): the window is not yet steady there, so the features' values differ from the standard
size, but their sensitivity to each regularisation is the same to within a tenth (measured: the
healthy 2x floor rises 7.2 % from slip velocity 1e-3 to 3e-4 at this size, 7.8 % at the standard
size). The laws are static parts of the compiled solve, so each sharper law compiles once
(then the per-user compilation cache holds it).
"""

import functools

import numpy as np
import pytest

import bladejax as bj
from bladejax import detection_indicator

REDUCED = dict(transient_periods=10, window_periods=4, samples_per_period=128)
HEALTHY = bj.Crack(blade=0, depth=0.0, location=0.0)  # ΔC = 0: the intact blade exactly
CRACKED = bj.Crack()  # 1.3 mm at 65 mm from the tip


@functools.lru_cache(maxsize=None)
def _features(field, law):
    disk = bj.Disk(**{field: law})
    out = {}
    for name, crack in (("healthy", HEALTHY), ("cracked", CRACKED)):
        r = bj.simulate(disk, crack, seed=0, **REDUCED)
        assert int(r.status) == 0
        out[name] = np.asarray(r.harmonics), np.asarray(r.amplitude)
    return out


def _floor(f):
    return float(detection_indicator(f["healthy"][0]))


def _indicator(f):
    return float(detection_indicator(f["cracked"][0]))


def test_tenon_slip_velocity_converges_at_first_order_and_the_default_floor_is_biased():
    """Sharpening the tenon friction (slip velocity 1e-3 → 3e-4 → 1e-4 m/s): the 2x floor of
    the healthy disk rises monotonically at about first order, the cracked disk's indicator
    converges from above; 1x and amplitude are converged at the default. The floor at the default 1e-3 m/s is
    about 11 % below its limit at the standard size (sweeps/regularisation.py): this test pins
    that bias (Richardson estimate from the two sharper values), so a change of it is seen."""
    runs = [_features("tenon_law", bj.MacroslipFriction(slip_velocity=v))
            for v in (1e-3, 3e-4, 1e-4)]
    floors = np.array([_floor(f) for f in runs])
    steps = np.diff(floors)
    assert np.all(steps > 0), floors  # sharper friction: a larger healthy 2x
    assert 2.0 < steps[0] / steps[1] < 4.5, steps  # first order: 10^0.5 ≈ 3.2 per step
    # The 1.3 mm crack's indicator (a large 2x, set by the breathing) converges from above,
    # its steps shrinking, within 0.5 % over the decade (0.24 % at the standard size).
    indicators = np.array([_indicator(f) for f in runs])
    steps = np.diff(indicators)
    assert np.all(steps < 0) and steps[0] / steps[1] > 1.5, indicators
    assert abs(indicators[0] / indicators[2] - 1) < 5e-3
    limit = floors[2] + (floors[2] - floors[1]) * 1e-4 / (3e-4 - 1e-4)  # Richardson, p = 1
    bias = 1 - floors[0] / limit
    assert 0.07 < bias < 0.16, bias
    for case in ("healthy", "cracked"):
        (h0, a0), (h2, a2) = runs[0][case], runs[2][case]
        np.testing.assert_allclose(h0[:, 0], h2[:, 0], rtol=2e-3)
        np.testing.assert_allclose(a0, a2, rtol=2e-3)


def test_gap_smoothing_is_converged():
    """A 10× sharper gap law (smoothing 1e-8 → 1e-9 m) moves every feature less than the 1 % of
    issue 16: the 2x floor and indicator, every blade's 1x–5x (relative to itself or 1e-3 of the
    blade's 1x, whichever is larger) and amplitude (standard size: within 8e-5)."""
    base = _features("gap_law", bj.UnilateralSpring(smoothing=1e-8))
    sharp = _features("gap_law", bj.UnilateralSpring(smoothing=1e-9))
    assert abs(_floor(sharp) / _floor(base) - 1) < 1e-2
    assert abs(_indicator(sharp) / _indicator(base) - 1) < 1e-2
    for case in ("healthy", "cracked"):
        (h, a), (hs, as_) = base[case], sharp[case]
        allowed = np.maximum(1e-2 * np.abs(hs), 1e-3 * hs[:, :1])
        assert np.all(np.abs(h - hs) <= allowed), np.max(np.abs(h - hs) / allowed)
        np.testing.assert_allclose(a, as_, rtol=1e-3)


def test_jenkins_exponent_floor_converged_single_blade_2x_not():
    """Standard size (the reduced window is not steady enough for this one: there the floor
    moves 3.6 % from exponent 50 to 200, at the standard size 0.11 %). From the default 50 to
    200: the 2x floor and the crack's indicator within 1 % (plus the solver's allowance), 1x and
    amplitude within the solver's tolerance; single
    blades' 2x/4x move by up to ≈10 % (docs/regularisation.md: 9.8 % against 400), pinned here
    below 15 % of itself (or 1e-3 of the blade's 1x) so that a change of that bias is seen."""
    runs = {}
    for n in (50.0, 200.0):
        disk = bj.Disk(shroud_law=bj.JenkinsElement(exponent=n))
        runs[n] = {name: bj.simulate(disk, crack, seed=0) for name, crack
                   in (("healthy", HEALTHY), ("cracked", CRACKED))}
        assert all(int(r.status) == 0 for r in runs[n].values())
    base, sharp = runs[50.0], runs[200.0]
    floor = [float(detection_indicator(r["healthy"].harmonics)) for r in (base, sharp)]
    indicator = [float(detection_indicator(r["cracked"].harmonics)) for r in (base, sharp)]
    # 1 % for the regularisation plus the solver's allowance of two default solves: each 2x
    # within 1e-5 of its blade's 1x, i.e. 2e-5 on a 2x/1x ratio (1.6 % of the floor; measured
    # 1.5 % apart at the default rtol, 0.11 % at rtol 1e-5).
    assert abs(floor[0] - floor[1]) < 1e-2 * floor[1] + 2e-5, floor
    assert abs(indicator[0] - indicator[1]) < 1e-2 * indicator[1] + 2e-5, indicator
    worst = 0.0
    for case in ("healthy", "cracked"):
        h, hs = np.asarray(base[case].harmonics), np.asarray(sharp[case].harmonics)
        # Two default solves agree to the solver's tolerance, not better (the regularisation
        # itself moves 1x and amplitude by 1.5e-4 at rtol 1e-5): 1x within 2 × 1e-3; the
        # amplitude, a max over samples, measured 2.2e-3 apart on one blade.
        np.testing.assert_allclose(h[:, 0], hs[:, 0], rtol=2e-3)
        np.testing.assert_allclose(base[case].amplitude, sharp[case].amplitude, rtol=5e-3)
        worst = max(worst, np.max(np.abs(h - hs) / np.maximum(np.abs(hs), 1e-3 * hs[:, :1])))
    assert 1e-2 < worst < 0.15, worst  # not within 1 % today: the documented bias
