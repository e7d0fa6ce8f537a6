"""Convergence of the features in each numerical regularisation, through `simulate` with the
default solver (issue 16; the full-size study is `sweeps/regularisation.py`, MODEL.md §5a).

Reduced size (10 + 4 periods, 128 samples/period; the compiled program of the default-solver
tests): the window is not yet steady there, so the features' values differ from the standard
size, but their sensitivity to each regularisation is the same to within a tenth (measured: the
healthy 2x floor rises 7.2 % from slip velocity 1e-3 to 3e-4 at this size, 7.8 % at the standard
size). Float law parameters are inputs of the compiled solve, so a sharper law does not
recompile (the Jenkins exponent, which selects a fast path, does).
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
    the healthy disk and the cracked disk's 2x indicator converge monotonically at about first
    order; 1x and amplitude are converged at the default. The floor at the default 1e-3 m/s is
    about 11 % below its limit at the standard size (sweeps/regularisation.py): this test pins
    that bias (Richardson estimate from the two sharper values), so a change of it is seen."""
    runs = [_features("tenon_law", bj.MacroslipFriction(slip_velocity=v))
            for v in (1e-3, 3e-4, 1e-4)]
    for feature in (_floor, _indicator):
        values = np.array([feature(f) for f in runs])
        steps = np.diff(values)
        assert np.all(steps > 0), values  # sharper friction: a larger 2x
        ratio = steps[0] / steps[1]
        assert 2.0 < ratio < 4.5, ratio  # first order in the slip velocity: 10^0.5 ≈ 3.2
    floors = np.array([_floor(f) for f in runs])
    limit = floors[2] + (floors[2] - floors[1]) * 1e-4 / (3e-4 - 1e-4)  # Richardson, p = 1
    bias = 1 - floors[0] / limit
    assert 0.07 < bias < 0.16, bias
    for case in ("healthy", "cracked"):
        (h0, a0), (h2, a2) = runs[0][case], runs[2][case]
        np.testing.assert_allclose(h0[:, 0], h2[:, 0], rtol=2e-3)
        np.testing.assert_allclose(a0, a2, rtol=2e-3)


@pytest.mark.parametrize("field,default,sharper", [
    ("shroud_law", bj.JenkinsElement(exponent=50.0), bj.JenkinsElement(exponent=200.0)),
    ("gap_law", bj.UnilateralSpring(smoothing=1e-8), bj.UnilateralSpring(smoothing=1e-9)),
], ids=["jenkins-exponent", "gap-smoothing"])
def test_default_regularisation_is_converged(field, default, sharper):
    """A 4× (Jenkins exponent) or 10× (gap smoothing) sharper law moves every feature less than
    the 1 % of issue 16: the 2x floor and indicator, and every blade's 1x–5x (relative to itself
    or 1e-3 of the blade's 1x, whichever is larger) and amplitude."""
    base, sharp = _features(field, default), _features(field, sharper)
    assert abs(_floor(sharp) / _floor(base) - 1) < 1e-2
    assert abs(_indicator(sharp) / _indicator(base) - 1) < 1e-2
    for case in ("healthy", "cracked"):
        (h, a), (hs, as_) = base[case], sharp[case]
        allowed = np.maximum(1e-2 * np.abs(hs), 1e-3 * hs[:, :1])
        assert np.all(np.abs(h - hs) <= allowed), np.max(np.abs(h - hs) / allowed)
        np.testing.assert_allclose(a, as_, rtol=1e-3)
