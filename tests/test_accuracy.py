"""Time-integration accuracy at the standard size: the default solve (IMEX, rtol 3e-4) and a
diffrax solver at its default tolerance give features within the documented tolerance of a tight
8th-order solve — each harmonic within 0.1 % of itself or 1e-5 of the blade's 1x amplitude,
whichever is larger (the accuracy of benchmarks/ and issue 5). The default run checks every
saved sample of a reduced window at three tolerances (test_solver_output.py)."""

import diffrax as dfx
import pytest

import bladejax as bj

from helpers import SOFT
from test_solver_output import REDUCED, _within_feature_tolerance


@pytest.mark.slow  # Tsit5 compiles and takes ≈ 15k steps on the reduced window
def test_imex_takes_fewer_steps_than_an_explicit_solver():
    imex = bj.simulate(bj.Disk(**SOFT), bj.Crack(), **REDUCED)
    tsit5 = bj.simulate(bj.Disk(**SOFT), bj.Crack(), solver=dfx.Tsit5(), **REDUCED)
    # Explicit steps are stability-limited (Tsit5: 81k–90k for the standard case at any rtol
    # from 1e-3 to 1e-5, benchmarks/LOG.md); IMEX's are accuracy-limited. Measured 8,451
    # against 20,485 (2.4×, 2026-12-20): the bound was 3× when IMEX's default rtol was 1e-3
    # (tightened to 3e-4 on 2026-12-17, so it takes more steps; this slow test was not rerun).
    assert 2 * int(imex.num_steps) < int(tsit5.num_steps)
    # ... for the same answer: each is within the allowance of a tight solve
    # (test_solver_output.py for IMEX at this size), so within twice it of each other.
    assert _within_feature_tolerance(imex, tsit5) < 2.0


@pytest.mark.slow
@pytest.mark.parametrize("solver", [None, dfx.Tsit5()], ids=["IMEX", "Tsit5"])
def test_default_tolerance_against_dopri8_standard_case(solver):
    disk, crack = bj.Disk(**SOFT), bj.Crack()  # Dopri8 can integrate the softer laws
    reference = bj.simulate(disk, crack, solver=dfx.Dopri8(), rtol=1e-10, atol=1e-13)
    default = bj.simulate(disk, crack, solver=solver)
    ratio = _within_feature_tolerance(default, reference)
    print(f"default: {int(default.num_steps)} steps, reference {int(reference.num_steps)} steps, "
          f"worst error / allowed = {ratio:.3f}")
    assert ratio < 1.0
    assert float(default.steadiness) < 1e-4


@pytest.mark.slow  # two tight IMEX solves of 1.35 M steps each (~4 min on 2 cores)
@pytest.mark.parametrize("crack", [bj.Crack(blade=0, depth=0.0, location=0.0), bj.Crack()],
                         ids=["healthy", "cracked"])
def test_default_solve_of_the_default_laws_meets_the_criterion(crack):
    """What a user gets: the default laws (slip velocity 2e-5 m/s, exponent 400), standard
    size, default solver and tolerances, against IMEX at rtol 1e-7 (an explicit reference is
    out of reach: the friction is 50× stiffer than in the soft laws). Measured 2026-12-17:
    0.36 of the allowance on the 1.3 mm crack (docs/regularisation.md)."""
    disk = bj.Disk()
    default = bj.simulate(disk, crack, seed=0)
    reference = bj.simulate(disk, crack, seed=0, solver=bj.IMEX(transient_rtol=1e-5), rtol=1e-7,
                            atol=1e-10)
    ratio = _within_feature_tolerance(default, reference)
    print(f"default laws: {int(default.num_steps)} steps, worst error / allowed = {ratio:.3f}")
    assert int(default.status) == 0 and ratio < 1.0
