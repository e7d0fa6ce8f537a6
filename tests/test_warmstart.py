"""Warm starts (_warmstart.py): a cracked case from its seed's uncracked steady state."""

import numpy as np
import pytest

import bladejax as bj

SMALL = dict(transient_periods=6, window_periods=2, samples_per_period=64)
DISK = bj.Disk()


def test_warm_start_is_checked():
    for bad, error, says in ((-1, ValueError, "is out of range"),
                             (1.5, TypeError, r"\(float\) has the wrong type"),
                             (True, TypeError, r"\(bool\) has the wrong type")):
        with pytest.raises(error, match=f"warm_start = {bad!r} {says}"):
            bj.sweep(DISK, depths=[1e-3], locations=[0.05], run=bj.Run(progress=False), warm_start=bad,
                     **SMALL)
    # The harmonic balance has no transient to warm-start: refused before any solve.
    with pytest.raises(ValueError, match="warm_start = 2 needs a time integration"):
        bj.sweep(DISK, depths=[1e-3], locations=[0.05], run=bj.Run(progress=False), warm_start=2,
                 solver=bj.HarmonicBalance(), **SMALL)


def test_warm_start_with_the_harmonic_balance_is_refused_before_any_solve(monkeypatch):
    from bladejax._engine import _batch

    monkeypatch.setattr(_batch, "run_cases", lambda *a, **k: pytest.fail("a case was solved"))
    with pytest.raises(ValueError, match="warm_start = 2 needs a time integration .*"
                                         "HarmonicBalance has no transient"):
        bj.sweep(DISK, depths=[1e-3], locations=[0.05], run=bj.Run(progress=False), warm_start=2,
                 solver=bj.HarmonicBalance(), **SMALL)


@pytest.mark.slow  # three programs of its own to compile (~40 s on 2 cores)
def test_warm_cracked_case_is_simulate_from_the_reference_end_state(tmp_path):
    kw = dict(depths=[0.8e-3, 1.3e-3], locations=[0.065], seeds=[0, 3],
              run=bj.Run(chunk_size=4, progress=False), **SMALL)
    cold = bj.sweep(DISK, **kw)
    warm = bj.sweep(DISK, warm_start=2, **kw)
    # The results say how they were started, also when saved and loaded.
    assert cold.warm_start is None and warm.warm_start == 2
    warm.save(tmp_path / "warm.nc")
    assert bj.load(tmp_path / "warm.nc").warm_start == 2
    # The references are the cold ones, bit for bit.
    np.testing.assert_array_equal(np.asarray(warm.reference.harmonics),
                                  np.asarray(cold.reference.harmonics))
    # The references' end states come with their Features (one solve each).
    ends = np.asarray(cold.reference.end_state)
    for k, seed in enumerate((0, 3)):
        # The end state is the uncracked disk at a whole number of periods: one period before
        # it (the window's last period starts there) the response is nearly the same (9 %
        # of the amplitude after 6 + 2 periods: the transient still decays); a quarter period
        # off, it is not.
        intact = bj.simulate(DISK, None, seed=seed, **SMALL)
        x_b = np.asarray(intact.blade_displacement)
        amp = np.asarray(intact.amplitude)
        spp = SMALL["samples_per_period"]
        assert np.max(np.abs(ends[k, 1] - x_b[-spp]) / amp) < 0.15
        assert np.max(np.abs(ends[k, 1] - x_b[-spp + spp // 4]) / amp) > 0.5
        for i, depth in enumerate((0.8e-3, 1.3e-3)):
            one = bj.simulate(DISK, bj.Crack(blade=0, depth=depth, location=0.065), seed=seed,
                              y0=ends[k], **{**SMALL, "transient_periods": 2})
            np.testing.assert_allclose(warm.harmonics[i, 0, k], one.harmonics, rtol=1e-12)
