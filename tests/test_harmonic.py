"""The harmonic balance solver (issue 13) against exact and independent references.

- the Fourier pieces (`_fourier.py`) against explicit sums;
- the structured Jacobian against `jax.jacfwd` of the whole AFT residual;
- the linear limit (no friction, gaps never closing, no shroud, no crack) against a complex
  frequency-domain solve per blade written here from MODEL.md §6 (1e-8);
- the standard case against the time integration (diffrax Dopri8, tight): see the slow tests
  and `sweeps/hb_validation.py` for the grid.
"""

import json
import os
import re
import subprocess
import sys
import time
from pathlib import Path

import diffrax
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import bladejax
from bladejax import cli
from bladejax._io import _netcdf
from bladejax._solvers import _fourier, _harmonic
from bladejax._solvers._cyclic import cyclic_block_solve, inverse
from helpers import SOFT


def test_validation_names_field_value_and_range():
    with pytest.raises(ValueError, match=r"harmonics = 0 .*\[1, inf\)"):
        bladejax.HarmonicBalance(harmonics=0)
    with pytest.raises(TypeError, match=r"harmonics = 2.5"):
        bladejax.HarmonicBalance(harmonics=2.5)
    with pytest.raises(ValueError, match=r"samples_per_period = 40 .*> 4·harmonics = 40"):
        bladejax.HarmonicBalance(harmonics=10, samples_per_period=40)
    with pytest.raises(ValueError, match=r"tolerance = 0.0 .*\(0, 0.001\]"):
        bladejax.HarmonicBalance(tolerance=0.0)
    with pytest.raises(ValueError, match=r"slider_periods = 1 "):
        bladejax.HarmonicBalance(slider_periods=1)
    with pytest.raises(ValueError, match=r"continuation = \(3.0, 10.0\)"):
        bladejax.HarmonicBalance(continuation=(3.0, 10.0))
    with pytest.raises(ValueError, match=r"continuation\[1\] = 0.5 .*\(1, inf\)"):
        bladejax.HarmonicBalance(continuation=(10.0, 0.5))
    with pytest.raises(TypeError, match=r"max_iterations = True .*integer in \[1, 2147483647\]"):
        bladejax.HarmonicBalance(max_iterations=True)
    with pytest.raises(TypeError, match=r"continuation = \[10.0\]"):
        bladejax.HarmonicBalance(continuation=[10.0])
    with pytest.raises(ValueError, match=r"check_fraction = 1.0 .*\(0, 1\)"):
        bladejax.HarmonicBalance(check_fraction=1.0)
    with pytest.raises(TypeError, match=r"truncation_check = 'yes' .*True or False"):
        bladejax.HarmonicBalance(truncation_check="yes")


def test_options_round_trip_and_lookup():
    hb = bladejax.HarmonicBalance(harmonics=7, samples_per_period=64, continuation=(5.0,))
    options = bladejax.SolveOptions(solver=hb)
    assert _netcdf.config_from_attributes(_netcdf.config_attributes(options, "options"),
                                          "options", bladejax.SolveOptions) == options
    assert cli.solver_from_name("HarmonicBalance") == bladejax.HarmonicBalance()
    assert bladejax.Status.NOT_CONVERGED.message.startswith("harmonic balance")
    assert bladejax.STATUS_MESSAGES[bladejax.Status.TRUNCATED] == (
        "harmonic balance: truncation above the accuracy criterion")
    checked = bladejax.HarmonicBalance(harmonics=9, check_fraction=0.3, truncation_check=False)
    options = bladejax.SolveOptions(solver=checked)
    assert _netcdf.config_from_attributes(_netcdf.config_attributes(options, "options"),
                                          "options", bladejax.SolveOptions) == options
    assert _harmonic.check_harmonics(checked) == 2
    assert _harmonic.check_harmonics(bladejax.HarmonicBalance(harmonics=1)) == 1


# The pieces under jax.jit, as the solve runs them: one program each instead of a compile per
# operation run eagerly (~90 small compiles in this test and the next, 40 s of a loaded 2-core run).
_synthesize = jax.jit(_fourier.synthesize, static_argnums=1)
_project = jax.jit(_fourier.project, static_argnums=1)
_derivative = jax.jit(_fourier.derivative)
_product_block = jax.jit(_fourier.product_block, static_argnums=1)


def test_fourier_pieces_match_explicit_sums():
    h, n = 4, 32
    rng = np.random.default_rng(0)
    c = rng.normal(size=(3, 2 * h + 1))
    theta = 2 * np.pi * np.arange(n) / n
    k = np.arange(1, h + 1)
    explicit = (c[:, :1] + c[:, 1:h + 1] @ np.cos(np.outer(k, theta))
                + c[:, h + 1:] @ np.sin(np.outer(k, theta))).T
    np.testing.assert_allclose(_synthesize(jnp.asarray(c), n), explicit, atol=1e-13)
    np.testing.assert_allclose(_project(jnp.asarray(explicit), h), c, atol=1e-13)
    # d/dθ of the series, sampled, against the synthesised derivative (ω = 1)
    dx = (-c[:, 1:h + 1] * k @ np.sin(np.outer(k, theta))
          + c[:, h + 1:] * k @ np.cos(np.outer(k, theta))).T
    np.testing.assert_allclose(_synthesize(_derivative(jnp.asarray(c), 1.0), n),
                               dx, atol=1e-12)
    # product block: project(a · synthesize(e_l)) column by column
    a = rng.normal(size=(n, 2))
    block = _product_block(jnp.asarray(a), h)
    for col in range(2 * h + 1):
        e = np.zeros(2 * h + 1)
        e[col] = 1.0
        expected = _project(jnp.asarray(a * np.asarray(_synthesize(
            jnp.asarray(e), n))[:, None]), h)
        np.testing.assert_allclose(block[..., col], expected, atol=1e-13)


def test_cyclic_block_solve_and_inverse_against_dense():
    rng = np.random.default_rng(1)
    for n in (2, 5):
        b = 5
        lower, diag, upper = (rng.normal(size=(n, b, b)) for _ in range(3))
        diag += 4 * np.eye(b)
        rhs = rng.normal(size=(n, b))
        dense = np.zeros((n * b, n * b))
        for i in range(n):
            dense[i * b:(i + 1) * b, i * b:(i + 1) * b] += diag[i]
            j = (i - 1) % n
            dense[i * b:(i + 1) * b, j * b:(j + 1) * b] += lower[i]
            if n > 2:
                j = (i + 1) % n
                dense[i * b:(i + 1) * b, j * b:(j + 1) * b] += upper[i]
        if n == 2:
            upper = np.zeros_like(upper)
        x = jax.jit(cyclic_block_solve)(*map(jnp.asarray, (lower, diag, upper, rhs)))
        np.testing.assert_allclose(x.reshape(-1), np.linalg.solve(dense, rhs.reshape(-1)),
                                   rtol=1e-11, atol=1e-12)
    a = rng.normal(size=(19, 19))
    np.testing.assert_allclose(jax.jit(inverse)(jnp.asarray(a)) @ a, np.eye(19), atol=1e-11)


def test_solve_program_calls_no_lapack():
    """The harmonic balance's dense solves are XLA operations, no LAPACK custom call (`_cyclic`):
    jaxlib's batched LAPACK kernels wait on XLA's intra-op pool, which hangs a chunk split over
    as many CPU devices as that pool has threads (the 2-device test below). 4 `getrf` and 10
    `trsm` calls here before the fix."""
    disk = bladejax.Disk(n_blades=4)
    hb = bladejax.HarmonicBalance(harmonics=2, samples_per_period=16, continuation=(),
                                  truncation_check=False)
    options = bladejax.SolveOptions(solver=hb, window_periods=2, samples_per_period=16)

    def one(depth, seed):
        system = bladejax._engine._batch._case_system(bladejax._engine._solve.traced_disk(disk), depth, 0.065,
                                              seed, 0)
        return bladejax._engine._solve.solve_window(system, jnp.zeros((5, 4)), float(disk.period),
                                            options)

    text = jax.jit(jax.vmap(one)).lower(jnp.zeros(4), jnp.arange(4)).as_text()
    assert re.findall(r"custom_call @(\w+)", text) == []


# Two devices need a fresh interpreter (the count is fixed when jax's backend starts). H = 10 for
# LAPACK-sized blocks (2K = 42: jaxlib splits a batch of those over its pool; 2K = 14 at H = 3
# did not hang before the fix), 4 cases a device, the softer laws and one continuation level so
# that every case converges (in 21–26 evaluations).
_TWO_DEVICES = """
import json, sys, jax, numpy as np
jax.config.update("jax_enable_x64", True)
import bladejax as bj
hb = bj.HarmonicBalance(harmonics=10, samples_per_period=64, slider_substeps=4,
                        continuation=(5.0,), truncation_check=False)
disk = bj.Disk(n_blades=4, tenon_law=bj.MacroslipFriction(slip_velocity=1e-3),
               shroud_law=bj.JenkinsElement(exponent=50.0))
cases = dict(depths=np.linspace(0.0, 1.8e-3, 8), locations=np.full(8, 0.065),
             seeds=np.arange(8), blades=np.zeros(8, int))
out = {}
for n in (2, 1):
    f = bj.run_cases(disk, **cases, run=bj.Run(chunk_size=8, progress=False,
                                               executor=bj.LocalDevices(n)),
                     options=bj.SolveOptions(solver=hb, window_periods=2, samples_per_period=32))
    out.update({f"{n}_{k}": np.asarray(getattr(f, k)) for k in bj.Features.__dataclass_fields__})
np.savez(sys.argv[1], **out)
print(json.dumps({"devices": len(jax.local_devices()), "module": bj.__file__}))
"""


def _cpu_seconds(pid):
    """User + system CPU seconds of a live process (Linux /proc), or None where unavailable."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
        return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")
    except (OSError, ValueError, IndexError):
        return None


# Slow: a fresh interpreter and a compile of its own (29–39 s cold on 2 cores, the default run
# is at its 10-minute budget); the default run keeps the cause's guard above.
@pytest.mark.slow
def test_run_cases_on_two_devices_finishes_with_the_one_device_numbers(tmp_path):
    """A chunk of 8 harmonic balance cases split over 2 CPU devices (one per core of a 2-core
    machine: the pool XLA's LAPACK kernels wait on had as many threads as devices) finishes,
    with the numbers of the same chunk on one device, every field. Before the fix it hung idle
    (benchmarks/LOG.md, 2026-12-17 afternoon; 3 of 3 runs of this script here, both pool
    threads in `ParallelBatchMap` under `lapack_dgetrf_ffi`). A hang is told from a slow
    machine by the CPU time: the compile and the solve use it all along, a deadlock none."""
    environ = {k: v for k, v in os.environ.items() if k != "XLA_FLAGS"}
    environ["XLA_FLAGS"] = "--xla_force_host_platform_device_count=2"
    path = tmp_path / "features.npz"
    proc = subprocess.Popen([sys.executable, "-c", _TWO_DEVICES, str(path)], env=environ,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    start = since = time.monotonic()
    used = _cpu_seconds(proc.pid)
    try:
        while proc.poll() is None:
            time.sleep(1.0)
            now, cpu = time.monotonic(), _cpu_seconds(proc.pid)
            if cpu is None or used is None or cpu > used + 1.0:  # progress: a CPU second more
                used, since = cpu, now
            idle = cpu is not None and now - since > 90
            if idle or now - start > 900:
                proc.kill()
                proc.communicate()
                pytest.fail(f"run_cases on 2 devices did not finish: "
                            f"{'under 1 CPU second in 90 s (a deadlock)' if idle else 'over 900 s'}, "
                            f"after {now - start:.0f} s")
    finally:
        if proc.poll() is None:
            proc.kill()
    stdout, stderr = proc.communicate()
    assert proc.returncode == 0, stderr
    assert json.loads(stdout.strip().splitlines()[-1])["devices"] == 2
    out = np.load(path)
    assert np.all(out["2_status"] == 0)  # every case converged: numbers worth comparing
    for k in bladejax.Features.__dataclass_fields__:
        two, one = out[f"2_{k}"], out[f"1_{k}"]
        if np.issubdtype(two.dtype, np.floating):
            # _batch.py: several devices agree with one to the solver's tolerance, not to the bit
            # (NaN where nothing is reported, the unclaimed 2x–5x: equal NaN positions, and
            # the scale of what is finite; a NaN scale made the tolerance NaN)
            finite = np.abs(one[np.isfinite(one)])
            np.testing.assert_allclose(two, one, rtol=1e-9, err_msg=k,
                                       atol=1e-12 * (finite.max() if finite.size else 0.0))
        else:
            np.testing.assert_array_equal(two, one, err_msg=k)


@pytest.mark.parametrize("n_blades, shroud, breathing", [
    (4, bladejax.JenkinsElement(), bladejax.CosineBreathing()),
    pytest.param(5, bladejax.MemorylessFriction(), bladejax.ResponseBreathing(),
                 marks=pytest.mark.slow),
])
def test_structured_jacobian_equals_jacfwd(n_blades, shroud, breathing):
    """Every piece of the assembled Jacobian (colour jvps, product blocks, the slider march's
    memory, the cyclic layout) against forward-mode differentiation of the whole residual,
    at a state where gaps close, sliders slip and the crack breathes."""
    disk = bladejax.Disk(n_blades=n_blades, shroud_law=shroud, breathing_law=breathing)
    system = bladejax.assemble(disk, bladejax.Crack(blade=1, depth=1.3e-3, location=0.065), 0)
    h = 2
    hb = bladejax.HarmonicBalance(harmonics=h, samples_per_period=16, slider_substeps=1,
                                  truncation_check=False)
    rng = np.random.default_rng(0)
    scale = np.array([2e-5, 1e-3])[:, None, None] / (1.0 + np.arange(2 * h + 1))
    c = jnp.asarray(rng.normal(size=(2, n_blades, 2 * h + 1)) * scale)
    res, blocks = jax.jit(lambda c: _harmonic._residual_and_jacobian(system, c, hb))(c)
    # jitted, as the solve runs it (eagerly it compiled ~100 small programs, one per operation)
    residual = jax.jit(lambda c: _harmonic.residual(system, c, hb))(c)
    np.testing.assert_allclose(res, residual, rtol=1e-12, atol=1e-10)
    blocks = np.asarray(blocks)
    jacobian = jax.jit(jax.jacfwd(lambda c: _harmonic.residual(system, c, hb)))
    k = 2 * h + 1

    def dense(c):
        return np.transpose(np.asarray(jacobian(c)), (1, 0, 2, 4, 3, 5)).reshape(
            n_blades, 2 * k, n_blades, 2 * k)

    full = dense(c)
    assembled = np.zeros_like(full)
    for i in range(n_blades):
        for o in range(3):
            assembled[i, :, (i + o - 1) % n_blades] += blocks[i, o]
    np.testing.assert_allclose(assembled, full, rtol=0, atol=1e-9 * np.abs(full).max())
    # Not a comparison of the linear parts alone: at this state the contact laws change the
    # Jacobian from the one at rest by far more than the tolerance above.
    assert np.abs(full - dense(jnp.zeros_like(c))).max() > 1e3 * 1e-9 * np.abs(full).max()


def _linear_reference(disk, seed):
    """Complex amplitudes X_t, X_b (m) of the linear disk, x = Re(X e^{iωt}), MODEL.md §6."""
    w = disk.excitation_frequency
    k = np.asarray(bladejax.mistuned_stiffness(disk, seed))
    mb, cb = float(bladejax.blade_mass(disk)), float(bladejax.blade_damping(disk))
    mt, ct, kt = disk.tenon_mass, disk.tenon_damping, disk.tenon_stiffness
    phase = 2 * np.pi * disk.engine_order * np.arange(disk.n_blades) / disk.n_blades
    out = np.zeros((2, disk.n_blades), complex)
    for i in range(disk.n_blades):
        trunk = k[i] + 1j * w * cb
        a = np.array([[-w**2 * mt + 1j * w * ct + kt + trunk, -trunk],
                      [-trunk, -w**2 * mb + trunk]])
        out[:, i] = np.linalg.solve(a, [0.0, disk.force_amplitude * np.exp(1j * phase[i])])
    return out


def test_linear_limit_matches_frequency_domain_solve():
    """No tenon friction, gaps of 1 m (never closed), no shroud spring, no crack: the disk is
    linear and time-invariant, so its response is the 1x complex solve alone (1e-8)."""
    disk = bladejax.Disk(tenon_friction=0.0, gap_left=1.0, gap_right=1.0, shroud_stiffness=0.0)
    hb = bladejax.HarmonicBalance(harmonics=3, samples_per_period=32, continuation=())
    result = bladejax.simulate(disk, None, seed=3, solver=hb, window_periods=2,
                               samples_per_period=16)
    # status 0 also says the truncation check (on by default, here at H_c = 1) passed: a
    # pure 1x response is the same at any H (the check must not fire on it)
    assert int(result.status) == 0
    exact = _linear_reference(disk, 3)
    np.testing.assert_allclose(result.harmonics[:, 0], np.abs(exact[1]), rtol=1e-8)
    np.testing.assert_allclose(result.tenon_harmonics[:, 0], np.abs(exact[0]), rtol=1e-8)
    # 2x–5x are not claimed (HarmonicBalance.claimed = 1): NaN in the features, and the
    # window (every harmonic of the solution) has none of them
    assert np.all(np.isnan(result.harmonics[:, 1:])) and np.all(np.isnan(result.tenon_harmonics[:, 1:]))
    window = np.abs(np.fft.rfft(np.asarray(result.blade_displacement), axis=0))
    assert np.all(window[[4, 6, 8, 10]] < 1e-12 * window[2])
    # the phases too: the window is Re(X e^{iωt}) sample by sample
    t = np.asarray(result.time)
    expected = np.real(exact[1][None, :] * np.exp(1j * disk.excitation_frequency * t[:, None]))
    np.testing.assert_allclose(result.blade_displacement, expected,
                               atol=1e-8 * np.abs(exact[1]).max())


def test_the_truncation_check_judges_what_the_result_claims():
    """`truncation_estimate` on coefficients made by hand (no solve): a solution whose 3x is
    1e-4 of its 1x against a check without it. Claimed 1x and amplitude (the default): the
    amplitude moves 1e-4 < 0.1 %, within the criterion (≤ 1, status 0); claimed 1x–3x: the 3x
    misses it by 10× (status 6). A 1x off by 0.2 % fails either way."""
    h, n = 3, 2
    c = np.zeros((2, n, 2 * h + 1))
    c[1, :, 1] = 1e-3  # trunk 1x cos amplitude (m)
    c_check = c[..., [0, 1, 4]].copy()  # H_c = 1: the mean, cos 1x, sin 1x (zero here)
    c[1, :, 3] = 1e-7  # trunk 3x cos: 1e-4 of the 1x, absent from the check
    estimate = lambda claimed, a=c, b=c_check: float(_harmonic.truncation_estimate(  # noqa: E731
        jnp.asarray(a), jnp.asarray(b), claimed, 64))
    assert estimate(1) <= 1.0
    assert estimate(3) == pytest.approx(10.0, rel=1e-6)
    worse = c_check.copy()
    worse[1, :, 1] *= 1.002
    assert estimate(1, b=worse) > 1.0
    # the features of a result: the unclaimed harmonics NaN (and the spectrum above 1.5x)
    from bladejax._solvers._features import claimed_only

    f = bladejax.Features(
        amplitude=jnp.ones(n), harmonics=jnp.ones((n, 5)), tenon_amplitude=jnp.ones(n),
        tenon_harmonics=jnp.ones((n, 5)), spectrum=jnp.ones((n, 13)), steadiness=jnp.ones(()),
        orbit_residual=jnp.ones(()), contraction=jnp.ones(()), window_rtol=jnp.ones(()),
        status=jnp.zeros((), int), num_steps=jnp.zeros((), int), end_state=jnp.ones((5, n)))
    kept = claimed_only(f, 1, 2)
    assert np.isnan(kept.harmonics[:, 1:]).all() and not np.isnan(kept.harmonics[:, 0]).any()
    assert np.isnan(kept.spectrum[:, 3:]).all() and not np.isnan(kept.spectrum[:, :3]).any()
    assert claimed_only(f, 5, 2) is f


def test_a_study_refuses_a_solver_that_does_not_report_the_2x():
    """The crack criterion of `sweep` and `montecarlo` is the 2x: a harmonic balance that
    claims the 1x alone (the default) is refused before anything is solved."""
    for study in (lambda **kw: bladejax.sweep(bladejax.Disk(), depths=[1e-3], locations=[0.05],
                                              **kw),
                  lambda **kw: bladejax.montecarlo(bladejax.Disk(), depths=[1e-3],
                                                   locations=[0.05], n_seeds=2, **kw)):
        with pytest.raises(ValueError, match="the crack criterion needs the 2x"):
            study(solver=bladejax.HarmonicBalance())
    with pytest.raises(ValueError, match=r"HarmonicBalance.claimed = 6 is out of range"):
        bladejax.HarmonicBalance(claimed=6)


def _truncated_case():
    disk = bladejax.Disk(n_blades=4, **SOFT)
    crack = bladejax.Crack(blade=1, depth=1.3e-3, location=0.065)
    system = bladejax.assemble(disk, crack, 0)
    hb = bladejax.HarmonicBalance(harmonics=3, samples_per_period=64, slider_substeps=4,
                                  continuation=(), claimed=3)  # 2x and 3x asked for
    return system, hb, jax.jit(_harmonic.solve_periodic, static_argnums=1)(system, hb)


@pytest.mark.slow  # 202 s wall at load 7 (compiles two Newton loops and an H = 1 solve)
def test_truncation_check_flags_a_case_outside_the_criterion():
    """4 blades, the softer laws, a crack, H = 3: Newton converges, but the check's solve at
    H_c = 1 has no 2x or 3x, which the H = 3 solution has far above the allowance (1e-5 of
    1x): status 6, never a silent number. (The linear limit above is the case where the check
    must pass.) The estimate is recomputed here from a separate H = 1 solve."""
    system, hb, checked = _truncated_case()
    assert int(checked.status) == bladejax.Status.TRUNCATED
    assert float(checked.residual) <= hb.tolerance  # converged: the check alone flags it
    assert float(checked.truncation) > 1.0
    assert bladejax.STATUS_MESSAGES[int(checked.status)].endswith("accuracy criterion")
    low = _harmonic.solve_periodic(system, bladejax.HarmonicBalance(
        harmonics=1, samples_per_period=64, slider_substeps=4, continuation=(),
        truncation_check=False))
    c, c_low = np.asarray(checked.coefficients)[1], np.asarray(low.coefficients)[1]
    a = np.zeros((4, 5))
    a[:, :3] = np.hypot(c[:, 1:4], c[:, 4:7])
    a_low = np.zeros((4, 5))
    a_low[:, 0] = np.hypot(c_low[:, 1], c_low[:, 2])
    allowed = np.maximum(1e-3 * a, 1e-5 * a[:, :1])
    # claimed 1x–3x: those harmonics and the trunks' amplitudes (orbits synthesised at M = 64)
    theta = 2 * np.pi * np.arange(64) / 64
    orbit = lambda x, h: x[:, :1] + sum(  # noqa: E731
        x[:, [k]] * np.cos(k * theta) + x[:, [h + k]] * np.sin(k * theta) for k in range(1, h + 1))
    amp = np.ptp(orbit(c, 3), axis=1) / 2
    amp_low = np.ptp(orbit(c_low, 1), axis=1) / 2
    expected = max(np.max(np.abs(a - a_low)[:, :3] / allowed[:, :3]),
                   np.max(np.abs(amp - amp_low) / (1e-3 * amp)))
    np.testing.assert_allclose(float(checked.truncation), expected, rtol=1e-6)


@pytest.mark.slow
def test_sweep_with_harmonic_balance_saves_and_loads(tmp_path):
    """`sweep` accepts the solver, and its results file round-trips the solver's settings."""
    disk = bladejax.Disk(tenon_friction=0.0, gap_left=1.0, gap_right=1.0, shroud_stiffness=0.0)
    hb = bladejax.HarmonicBalance(harmonics=3, samples_per_period=16, continuation=(),
                                  claimed=2)  # the 2x criterion of a sweep needs the 2x
    result = bladejax.sweep(disk, depths=[0.0], locations=[0.05], seeds=[3], solver=hb,
                            window_periods=2, samples_per_period=16,
                            run=bladejax.Run(progress=False))
    path = tmp_path / "hb.nc"
    result.save(path)
    loaded = bladejax.load(path)
    assert loaded.options == result.options
    assert loaded.options.solver == hb
    np.testing.assert_allclose(loaded.harmonics, result.harmonics)


@pytest.mark.slow  # 172 s wall (112 s CPU for the file) at load 5: over the default run's budget
def test_standard_case_1x_against_time_integration():
    """The standard cracked case (Disk(**helpers.SOFT), a = 1.3 mm at l_c = 65 mm in blade 0, seed 0): every
    blade's 1x within max(0.1 %, 1e-5 of 1x) of the time integration's.

    Reference: tests/data/dopri8_standard_seed0.npz, the harmonics of `simulate(Disk(**SOFT), crack,
    seed=0, solver=diffrax.Dopri8(), rtol=1e-10, atol=1e-13)` (written by sweeps/hb_validation.py's
    cache; 80–110 s a case here, too slow to recompute in the default run; the slow test below
    recomputes it). H = 20, M = 128 keeps this test cheap: 1x is converged there (truncation
    study in docs/harmonic_balance.md); 2x–4x are not, see the slow test.
    """
    ref = np.load(Path(__file__).parent / "data" / "dopri8_standard_seed0.npz")["cracked"]
    crack = bladejax.Crack(blade=0, depth=1.3e-3, location=0.065)
    # The truncation check judges 1x–5x, and at H = 20 it rightly flags the 2x–4x (status 6,
    # the slow test below): this test is about the 1x, so the check is off.
    hb = bladejax.HarmonicBalance(harmonics=20, samples_per_period=128, truncation_check=False)
    result = bladejax.simulate(bladejax.Disk(**SOFT), crack, seed=0, solver=hb,
                               window_periods=2)
    assert int(result.status) == 0
    allowance = np.maximum(1e-3 * ref[:, 0], 1e-5 * ref[:, 0])
    assert np.all(np.abs(result.harmonics[:, 0] - ref[:, 0]) <= allowance)


@pytest.mark.slow
@pytest.mark.xfail(strict=True, raises=AssertionError,
                   reason="measured (docs/harmonic_balance.md): at the default H = 10 the small "
                   "2x–5x miss max(0.1 %, 1e-5 of 1x) (they fall only as H^-1.4); 1x passes")
@pytest.mark.parametrize("crack", [None, bladejax.Crack(blade=0, depth=1.3e-3, location=0.065)])
def test_standard_case_against_time_integration(crack):
    """The issue's criterion on every blade's 1x–5x against Dopri8 (tight), default solver, on
    the softer laws (helpers.SOFT) that Dopri8 can integrate."""
    disk = bladejax.Disk(**SOFT)
    ref = bladejax.simulate(disk, crack, seed=0, solver=diffrax.Dopri8(), rtol=1e-10, atol=1e-13)
    hb = bladejax.simulate(disk, crack, seed=0, solver=bladejax.HarmonicBalance())
    assert int(hb.status) == 0
    allowance = np.maximum(1e-3 * ref.harmonics, 1e-5 * ref.harmonics[:, :1])
    assert np.all(np.abs(hb.harmonics - ref.harmonics) <= allowance)
