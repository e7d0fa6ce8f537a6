"""Convergence of the features in each numerical regularisation, through the batch engine with
the default solver at a tight tolerance (issue 16; the full-size study is `sweeps/regularisation.py`,
table and choice of the defaults in docs/regularisation.md).

The solver runs at rtol 1e-5 (transient 1e-4), as in the study: at the default rtol 1e-3 the
2x floor carries a solver error of ~1.5 %, which would hide the sub-percent regularisation
errors these tests measure. The slip-velocity and gap tests use the reduced window (10 + 4 periods, 128
samples/period): its features differ from the standard size's, their sensitivity to the
regularisation does not (the healthy 2x floor rose 7.2 % from 1e-3 to 3e-4 m/s at this size,
7.8 % at the standard size). A law's slip velocity and smoothing are inputs of the compiled
solve, and the start a per-case input, so the reduced-size runs share one program; the Jenkins
exponent selects code (static), so 1600 compiles its own.
"""

import functools

import numpy as np

import bladejax as bj
from bladejax import detection_indicator

from _references import Stored

REDUCED = dict(transient_periods=10, window_periods=4, samples_per_period=128)
TIGHT = dict(solver=bj.IMEX(transient_rtol=1e-4), rtol=1e-5, atol=1e-8)
HEALTHY = bj.Crack(blade=0, depth=0.0, location=0.0)  # ΔC = 0: the intact blade exactly
CRACKED = bj.Crack()  # 1.3 mm at 65 mm from the tip


@functools.lru_cache(maxsize=None)
def _features(sizes, on_orbit=False, **laws):
    """The healthy and the cracked disk of seed 0, one batch of two (the batch engine's chunk
    of two cases is what `simulate` solves for each alone: its numbers, in half the work),
    from rest or (`on_orbit`) from the default laws' steady orbits (stored:
    tests/_references.py). The start is a per-case input either way, so every run at one size
    and one Jenkins exponent shares one compiled program."""
    disk = bj.Disk(**laws)
    cases = (("healthy", HEALTHY), ("cracked", CRACKED))
    if on_orbit:
        starts = Stored("imex_default_steady_starts")
        y0 = np.stack([starts.healthy, starts.cracked])
    else:
        y0 = np.zeros((2, 5, disk.n_blades))
    f = bj.run_cases(disk, depths=[c.depth for _, c in cases],
                     locations=[c.location for _, c in cases], seeds=[0, 0],
                     blades=[c.blade for _, c in cases], y0=y0,
                     options=bj.SolveOptions(**TIGHT, **dict(sizes)),
                     run=bj.Run(progress=False, executor=bj.LocalDevices(1)))
    assert np.all(np.asarray(f.status) == 0)
    if on_orbit:  # the stored start is on today's orbit: the window is steady from its start
        assert np.max(np.asarray(f.steadiness)) < 2e-4, np.asarray(f.steadiness)
    return {name: (np.asarray(f.harmonics)[i], np.asarray(f.amplitude)[i])
            for i, (name, _) in enumerate(cases)}


def _floor(f):
    return float(detection_indicator(f["healthy"][0]))


def _indicator(f):
    return float(detection_indicator(f["cracked"][0]))


def _worst_relative(f, limit):
    """Worst error of every feature of `f` against `limit`: each blade's 1x–5x relative to
    max(|limit|, 1e-3 × the blade's 1x), amplitudes relative to themselves, the floor and the
    indicator relative to themselves."""
    worst = max(abs(_floor(f) / _floor(limit) - 1), abs(_indicator(f) / _indicator(limit) - 1))
    for case in ("healthy", "cracked"):
        (h, a), (hl, al) = f[case], limit[case]
        scale = np.maximum(np.abs(hl), 1e-3 * np.abs(hl[:, :1]))
        worst = max(worst, np.max(np.abs(h - hl) / scale), np.max(np.abs(a - al) / al))
    return worst


def _richardson(fine, coarse, ratio):
    """First-order extrapolation of every feature (error ∝ slip velocity)."""
    out = {}
    for case in ("healthy", "cracked"):
        out[case] = tuple(f + (f - c) / (ratio - 1) for f, c in zip(fine[case], coarse[case]))
    return out


def test_default_slip_velocity_is_within_one_percent_of_its_limit():
    """The tenon slip velocity converges at first order, and the default (2e-5 m/s) puts every
    feature within 1 % of the limit v → 0 (Richardson from 2e-5 and 1e-5 m/s). The pre-2026-12
    default 1e-3 m/s was ≥ 5 % off (the floor 11 % at the standard size)."""
    assert bj.MacroslipFriction().slip_velocity == 2e-5
    values = (1e-3, 1e-4, 2e-5, 1e-5)
    sizes = tuple(REDUCED.items())
    runs = [_features(sizes) if v == 2e-5 else
            _features(sizes, tenon_law=bj.MacroslipFriction(slip_velocity=v)) for v in values]
    floors = np.array([_floor(f) for f in runs])
    assert np.all(np.diff(floors) > 0), floors  # sharper friction: a larger healthy 2x
    # first order: the changes scale as the slip-velocity steps, 9e-4 : 8e-5 : 1e-5
    d = np.diff(floors)
    assert 5.0 < d[0] / d[1] < 20.0 and 4.0 < d[1] / d[2] < 14.0, d
    limit = _richardson(runs[3], runs[2], 2.0)
    errors = [_worst_relative(f, limit) for f in runs]
    print(f"\nslip velocity {values}: floors {floors}, worst feature error vs limit {errors}")
    assert errors[2] < 1e-2, errors  # the default
    assert errors[0] > 5e-2, errors  # the old default, far off (a test that can fail)


def test_default_jenkins_exponent_is_converged():
    """From the default exponent 400 to 1600 every feature (each blade's 1x–5x, amplitude, floor,
    indicator) moves less than the 1 % of issue 16 (measured here 0.71 %; 0.53 % on 30 + 8
    periods from rest, 0.52 % at the standard size; from the old default 50 to 400 up to
    10 %). From rest the 10 + 4 window is not steady enough for this law (there 400 vs 1600
    moves 1.6 %), so both start on the default laws' steady orbits (stored) and run 10 + 4
    periods from there; both windows are steady (1x halves within 2e-4). What is left of
    1600's transient adds to the change (0.71 against 0.52 %): the check errs on the safe
    side."""
    assert bj.JenkinsElement().exponent == 400.0
    sizes = tuple(REDUCED.items())
    default = _features(sizes, on_orbit=True)
    sharp = _features(sizes, on_orbit=True, shroud_law=bj.JenkinsElement(exponent=1600.0))
    error = _worst_relative(default, sharp)
    print(f"\nJenkins exponent 400 vs 1600: worst feature change {error:.2e}")
    assert error < 1e-2, error


def test_gap_smoothing_is_converged():
    """A 10× sharper gap law (smoothing 1e-8 → 1e-9 m) moves every feature less than 0.1 %
    (standard size: within 1e-4, docs/regularisation.md)."""
    sizes = tuple(REDUCED.items())
    assert bj.UnilateralSpring().smoothing == 1e-8
    base = _features(sizes)  # the default laws: the slip-velocity test's run
    sharp = _features(sizes, gap_law=bj.UnilateralSpring(smoothing=1e-9))
    error = _worst_relative(base, sharp)
    print(f"\ngap smoothing 1e-8 vs 1e-9 m: worst feature change {error:.2e}")
    assert error < 1e-3, error
