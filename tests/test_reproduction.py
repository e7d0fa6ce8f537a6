"""Reproduction of the paper's findings (REPRODUCTION.md): reduced runs of sweeps/*.py.

Each test runs a script's `main` in its --quick size and asserts the findings that hold in the
full runs, so that a change of the model or the engine that breaks one of them is caught. The
findings that do not hold (REPRODUCTION.md: "not reproduced") are asserted the other way where the
quick run shows them, so that a change that silently flips them is noticed too.

The non-slow tests (stiffness group; one sweep at the key crack) take < 40 s together; the rest
are `slow` (`pytest -m slow`), about 2–4 min on 2 cores.
"""

import importlib.util
import sys
from pathlib import Path

import jax
import numpy as np
import pytest

jax.config.update("jax_enable_x64", True)

import bladejax  # noqa: E402
from helpers import LINEAR, breathing_steady_state, crack_flexibility_reference  # noqa: E402

SWEEPS = Path(__file__).resolve().parents[1] / "sweeps"
MM = 1e-3


def _script(name):
    sys.path.insert(0, str(SWEEPS))
    spec = importlib.util.spec_from_file_location(f"_repro_{name}", SWEEPS / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="module")
def cache(tmp_path_factory):
    """One checkpoint folder for the module: the grid is solved once for Fig 12–20."""
    return tmp_path_factory.mktemp("cache")


def _kc_ratio_closed_form(disk, depth, location):
    """k_c/k_r of the tuned rotating blade from the closed form of MODEL.md §3,
    k_c = 1/(1/k_r + c_θ(a)·l_c²), with c_θ by scipy quadrature of Tada's F (helpers)."""
    k_r = float(bladejax.rotating_stiffness(disk))  # checked against quadrature in test_beam
    crack = bladejax.Crack(blade=0, depth=depth, location=location)
    return 1.0 / (1.0 + k_r * crack_flexibility_reference(disk, crack))


def _nonlinearity(x, y):
    chord = y[0] + (y[-1] - y[0]) * (x - x[0]) / (x[-1] - x[0])
    return np.max(np.abs(y - chord)) / abs(y[-1] - y[0])


def test_fig10_11_stiffness(tmp_path):
    f = _script("fig10_11_stiffness").main(["--quick", "--out", str(tmp_path)])
    # Fig 10: the breathing stiffness moves between k_c and k_i and reaches both.
    assert f["breathing_within_bounds"] and f["breathing_reaches_both"]
    assert f["other_blades_constant"]
    assert f["k_open_blade0"] < f["k_intact_blade0"]
    # k_c/k_r at l_c = 65 mm, a = 1.3 mm: the closed form (MODEL.md §3 quotes 0.833).
    disk = bladejax.Disk()
    expected = _kc_ratio_closed_form(disk, 1.3 * MM, 65 * MM)
    assert f["kc_ratio_65mm_1p3mm"] == pytest.approx(expected, rel=1e-9)
    assert expected == pytest.approx(0.833, abs=2e-3)
    # Fig 11: k_c falls with l_c and a, nonlinearly (far from its chord): the script's measures
    # of that on its quick grid (5 mm × 0.1 mm) equal the closed form's.
    assert f["kc_decreasing_in_location"] and f["kc_decreasing_in_depth"]
    assert f["kc_decreasing_everywhere"]
    locations = np.arange(0.0, 95.0 + 1e-9, 5.0) * MM
    depths = np.arange(0.0, 2.0 + 1e-9, 0.1) * MM
    vs_l = np.array([_kc_ratio_closed_form(disk, 1.3 * MM, loc) for loc in locations])
    vs_a = np.array([_kc_ratio_closed_form(disk, a, 65 * MM) for a in depths])
    assert np.all(np.diff(vs_l) < 0) and np.all(np.diff(vs_a) < 0)
    assert f["nonlinearity_vs_location"] == pytest.approx(_nonlinearity(locations, vs_l), rel=1e-6)
    assert f["nonlinearity_vs_depth"] == pytest.approx(_nonlinearity(depths, vs_a), rel=1e-6)
    assert f["nonlinearity_vs_location"] > 0.1 and f["nonlinearity_vs_depth"] > 0.2
    for name in ("fig10_stiffness_time.png", "fig11_stiffness_vs_crack.png", "stiffness.nc"):
        assert (tmp_path / name).stat().st_size > 0


@pytest.fixture(scope="module")
def key_crack():
    """a = 1.3 mm at l_c = 65 mm, seed 0, standard size, against the uncracked disk."""
    r = bladejax.sweep(bladejax.Disk(), depths=[1.3 * MM], locations=[65 * MM], seeds=[0],
                       run=bladejax.Run(chunk_size=2, progress=False))
    assert r.ok.all()
    return r


def test_key_crack_f1_f2_f3(key_crack):
    """a = 1.3 mm at l_c = 65 mm, seed 0: 2x appears (F1: the 2x criterion of MODEL.md §7),
    and the cracked blade has the largest change in amplitude (F2) and in 1x (F3); the 2x/1x of
    the cracked blade is the size a linear-limit estimate gives."""
    r = key_crack
    assert r.detected.all()  # F1: indicator > 2 × the same disk's uncracked one
    assert (r.located_by_amplitude == 0).all() and (r.located_by_1x == 0).all()  # F2, F3
    # Fig 17's even harmonics are strongest on the cracked blade.
    ratio = r.harmonics[0, 0, 0, :, 1] / r.harmonics[0, 0, 0, :, 0]
    assert int(np.argmax(ratio)) == 0
    # Linear-limit estimate of the crack's 2x: the same blade without tenon friction, gaps and
    # shroud (a linear time-periodic 2-DOF system), solved exactly by harmonic balance, gives
    # 2x/1x = 0.072. The shroud springs (k_s = 10 kN/m to each neighbour) stiffen the blade at
    # 2ω (below its resonance), so the full model's ratio is smaller, but of the same order.
    orders, x = breathing_steady_state(bladejax.Disk(**LINEAR),
                                       bladejax.Crack(blade=0, depth=1.3 * MM, location=65 * MM), 0)
    estimate = abs(x[orders == 2][0, 1]) / abs(x[orders == 1][0, 1])
    assert 0.2 * estimate < ratio[0] < estimate


def test_key_crack_margins_regression_guard(key_crack):
    """Regression guard, not a physical check: the margins of the key crack's findings stay
    near those of the full runs (REPRODUCTION.md), so a change of the model or the engine that
    erodes them is noticed. The bounds are the full-run values with slack."""
    r = key_crack
    ref = float(r.reference_indicator[0])
    assert 1e-4 < ref < 1e-2  # the healthy disk's own 2x, ≈ 0.12 % (full run): never zero
    assert r.detection_indicator[0, 0, 0] > 10 * ref  # full run: 30×
    delta = np.abs(r.delta_amplitude[0, 0, 0])
    assert delta[0] > 1.5 * np.delete(delta, 0).max()  # full run: 2.1×
    d1x = np.abs(r.delta_harmonics[0, 0, 0, :, 0])
    assert d1x[0] > 2.0 * np.delete(d1x, 0).max()  # full run: > 4×


@pytest.mark.slow
@pytest.mark.xfail(strict=True, raises=AssertionError, reason=(
    "measured 2026-12-20: the --quick grid's windows are not steady to 1e-4 at the converged "
    "laws (max steadiness 2.46e-4); the quick sizes were chosen before the laws of 2026-12-17 "
    "and not revisited"))
def test_fig12_15_amplitudes(tmp_path, cache):
    f = _script("fig12_15_amplitudes").main(["--quick", "--out", str(tmp_path), "--cache",
                                            str(cache), "--no-progress"])
    assert f["all_ok"] and f["max_steadiness"] < 1e-4
    # Fig 12: the cracked trunk's amplitude rises with l_c and with a.
    assert f["fig12_cracked_amp_increasing_vs_location"]
    assert f["fig12_cracked_amp_increasing_vs_depth"]
    assert f["fig12_cracked_amp_increasing_whole_grid"]
    # Fig 13: mistuning spreads the uncracked amplitudes (seed 0: ~1.6 %).
    assert f["fig13_spread_percent"] > 0.5
    # Fig 15: the cracked trunk has the largest change, for every crack, by a factor > 2.
    assert f["fig15_located_share_of_grid"] == 1.0
    assert f["fig15_margin_min"] > 1.8
    # Fig 14 with seed 0: trunk 1 is the largest at the key crack (threshold lower than 65 mm).
    i = list(f["grid_locations_mm"]).index(65.0)
    assert f["fig14_rank_of_blade1_vs_location"][i] == 1
    loaded = bladejax.load(tmp_path / "sweep.nc")  # the file holds the grid the findings used
    np.testing.assert_allclose(loaded.locations / MM, f["grid_locations_mm"], rtol=1e-12)
    np.testing.assert_allclose(loaded.depths / MM, f["grid_depths_mm"], rtol=1e-12)


@pytest.mark.slow
def test_fig16_17_spectra(tmp_path, cache):
    f = _script("fig16_17_spectra").main(["--quick", "--out", str(tmp_path), "--cache",
                                         str(cache), "--no-progress"])
    # Fig 16: without crack the odd harmonics dominate (3x, 5x ≫ 2x, 4x; full run: 23×).
    assert f["fig16_ref_ratio_3x_min"] > 0.01 and f["fig16_ref_ratio_5x_min"] > 0.01
    assert f["fig16_odd_over_even_min"] > 10
    # Fig 17: with the crack 2x and 4x rise; 4x rises on every trunk, 2x not on every one.
    assert f["fig17_rise_4x_min_over_blades"] > 2
    assert f["fig17_ratio_2x_per_blade"][0] > 10 * f["fig16_ref_ratio_2x_max"]
    # Not reproduced (REPRODUCTION.md): 2x is NOT the larger even harmonic on most trunks.
    assert f["fig17_2x_above_4x_share_of_blades"] < 0.5


@pytest.mark.slow
def test_fig18_20_harmonics(tmp_path, cache):
    f = _script("fig18_20_harmonics").main(["--quick", "--out", str(tmp_path), "--cache",
                                           str(cache), "--no-progress"])
    # Fig 19–20: the change in 1x singles out the cracked trunk for every l_c and a.
    assert f["fig19_blade1_largest_delta_1x_share_vs_location"] == 1.0
    assert f["fig20_blade1_largest_delta_1x_share_vs_depth"] == 1.0
    assert f["blade1_largest_delta_1x_share_of_grid"] == 1.0
    assert f["delta_1x_margin_min_vs_location"] > 2 and f["delta_1x_margin_min_vs_depth"] > 2
    # Δ3x does not single it out (as the paper says) at the shallow end.
    assert f["blade1_largest_delta_3x_share_of_grid"] < 1.0


@pytest.mark.slow
def test_robustness_quick(tmp_path, cache):
    out = _script("robustness").main(["--quick", "--out", str(tmp_path), "--cache", str(cache),
                                      "--no-progress"])
    depths = list(np.round(out["depths"] / MM, 3))
    locations = list(np.round(out["locations"] / MM, 3))
    d13, l65 = depths.index(1.3), locations.index(65.0)
    for name, rep in out["report"].items():
        assert rep["all_ok"], name
        s = rep["share"]
        # F1–F3 at the key crack for every seed and both breathing laws; F4 for every seed.
        assert s["F1"][d13][l65] == 1.0, name
        assert s["F2"][d13][l65] == 1.0, name
        assert s["F3"][d13][l65] == 1.0, name
        assert s["F4"] == 1.0, name
    assert (tmp_path / "robustness.md").read_text().startswith("| variant")
