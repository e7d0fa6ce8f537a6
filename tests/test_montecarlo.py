"""Monte Carlo studies: reproducible (seed, chunk size, resume after a kill), sensors applied
before the features, statistics measured (false alarms on uncracked cases), POD, files, CLI."""

import dataclasses
import os
import signal
import subprocess
import sys
import time

import jax
import numpy as np
import pytest

import bladejax as bj
from bladejax import cli
from bladejax._engine import _batch
from bladejax._studies import _montecarlo
from bladejax._readings import _sensors, _statistics
from bladejax._solvers._features import Features
from bladejax._readings._pod import LogLogisticLink

from helpers import amplitude, harmonics, harmonics_lstsq, tip_timing_by_hand, tip_timing_passages

# Tiny solve: the numbers are not physical (the transient is not over); the checks are about the
# study machinery. 10 cases per study.
TINY = dict(transient_periods=2, window_periods=2, samples_per_period=32)
DISK = bj.Disk()
SENSORS = (bj.ExactSensor(), bj.WhiteNoise(5e-6), bj.TipTiming.equally_spaced(12, std=5e-6))
STUDY = dict(depths=[0.5e-3, 1.3e-3], locations=[0.065], n_seeds=3, n_healthy=1, sensors=SENSORS,
             noise_seed=7, **TINY)


def _study(**kw):
    args = dict(STUDY, run=bj.Run(chunk_size=4, progress=False))
    args.update(kw)
    return bj.montecarlo(DISK, **args)


@pytest.fixture(scope="module")
def study():
    return _study()


def _assert_same_features(a, b):
    for part in ("cracked", "reference", "reference_repeat", "healthy"):
        for name in Features.__dataclass_fields__:
            np.testing.assert_array_equal(np.asarray(getattr(getattr(a, part), name)),
                                          np.asarray(getattr(getattr(b, part), name)),
                                          err_msg=f"{part}.{name}")


def test_shapes_and_layout(study):
    assert np.asarray(study.cracked.harmonics).shape == (3, 2, 1, 3, 12, 5)
    assert np.asarray(study.reference.amplitude).shape == (3, 3, 12)
    assert np.asarray(study.healthy.amplitude).shape == (3, 1, 12)
    assert study.seeds.tolist() == [0, 1, 2] and study.healthy_seeds.tolist() == [3]
    assert study.blades.tolist() == [0, 0, 0]
    assert study.sensor_labels == ["exact", "white noise 5 um", "tip timing 12 probes 5 um"]
    assert np.all(np.asarray(study.cracked.status) == 0) and study.n_failed == 0
    # tip timing measures no spectrum and no tenon; the other sensors do
    assert np.all(np.isnan(np.asarray(study.cracked.spectrum)[2]))
    assert np.all(np.isfinite(np.asarray(study.cracked.spectrum)[:2]))
    # the exact sensor is deterministic: its second inspection is the first one exactly
    np.testing.assert_array_equal(np.asarray(study.reference.harmonics)[0],
                                  np.asarray(study.reference_repeat.harmonics)[0])
    assert study.false_alarm_per_disk[0] == 0.0
    # the noisy sensors draw new noise for the second inspection
    for s in (1, 2):
        assert not np.array_equal(np.asarray(study.reference.harmonics)[s],
                                  np.asarray(study.reference_repeat.harmonics)[s])


def test_other_chunk_size_and_same_seed_give_identical_results(study):
    _assert_same_features(_study(run=bj.Run(chunk_size=3, progress=False)), study)


def _case_key(index, sensor, draw=0):
    """The documented key of case `index`, sensor `sensor`, draw `draw`."""
    key = jax.random.fold_in(jax.random.PRNGKey(STUDY["noise_seed"]), index)
    return jax.random.fold_in(jax.random.fold_in(key, sensor), draw)


def _fft_features(window, n_periods):
    """(amplitude (N,), 1x … 5x (N, 5)) of a (time, N) window by numpy's FFT (helpers)."""
    window = np.asarray(window)
    return amplitude(window.T), np.abs(harmonics(window.T, n_periods, [1, 2, 3, 4, 5]))


@pytest.fixture(scope="module")
def case_9():
    """Case 9 of the study solved alone: the cases are 3 references, 1 hold-out, then
    (depth, location, realisation), so the 1.3 mm crack in realisation 2 is 4 + 3 + 2 = 9."""
    return bj.simulate(DISK, bj.Crack(blade=0, depth=1.3e-3, location=0.065), seed=2, **TINY)


def test_sensors_read_the_exact_windows_with_per_case_keys(study, case_9):
    """Each sensor's reading of case 9, rebuilt here from `simulate`'s window without the
    sensors' code: the exact sensor is simulate's features; white noise is N(0, std²) from the
    documented key fold_in(fold_in(fold_in(PRNGKey(noise_seed), i), s), d) (split into blade
    and tenon keys) on every sample, then numpy FFT features; tip timing is the window's
    periodic part at the brute-force passage times, one noise draw per passage, amplitude
    (max − min)/2 and harmonics by numpy least squares (helpers.tip_timing_by_hand)."""
    one, index, wp = case_9, 9, TINY["window_periods"]
    pick = lambda a: np.asarray(a)[:, 1, 0, 2]  # noqa: E731  (sensor, 1.3 mm, 65 mm, r = 2)
    got = study.cracked
    np.testing.assert_allclose(pick(got.harmonics)[0], one.harmonics, rtol=1e-12, atol=0)
    np.testing.assert_allclose(pick(got.amplitude)[0], one.amplitude, rtol=1e-12, atol=0)
    blade = np.asarray(one.blade_displacement)
    scale = np.max(np.asarray(one.harmonics)[:, 0])
    # white noise 5 um
    k_blade, k_tenon = jax.random.split(_case_key(index, 1))
    noisy = blade + 5e-6 * np.asarray(jax.random.normal(k_blade, blade.shape))
    amp, harm = _fft_features(noisy, wp)
    np.testing.assert_allclose(pick(got.amplitude)[1], amp, rtol=1e-12)
    np.testing.assert_allclose(pick(got.harmonics)[1], harm, rtol=0, atol=1e-12 * scale)
    tenon = np.asarray(one.tenon_displacement)
    noisy_tenon = tenon + 5e-6 * np.asarray(jax.random.normal(k_tenon, tenon.shape))
    np.testing.assert_allclose(pick(got.tenon_harmonics)[1], _fft_features(noisy_tenon, wp)[1],
                               rtol=0, atol=1e-12 * scale)
    # tip timing, 12 equally spaced probes, 5 um per passage
    probes = 2 * np.pi * np.arange(12) / 12
    shape = (DISK.n_blades, 12, wp)
    times, samples = tip_timing_by_hand(
        blade, DISK.period, wp, probes, 1, TINY["transient_periods"] * DISK.period,
        noise=5e-6 * np.asarray(jax.random.normal(_case_key(index, 2), shape)))
    np.testing.assert_allclose(pick(got.amplitude)[2],
                               0.5 * (samples.max(axis=(1, 2)) - samples.min(axis=(1, 2))),
                               rtol=1e-10)
    hand = np.stack([harmonics_lstsq(times[i], samples[i], DISK.period)
                     for i in range(DISK.n_blades)])
    np.testing.assert_allclose(pick(got.harmonics)[2], hand, rtol=0, atol=1e-10 * scale)


def test_noise_free_tip_timing_is_the_exact_harmonics_plus_their_aliases(case_9):
    """Noise-free tip timing with P = 12 equally spaced probes against the exact sensor on the
    same window: probe p sees blade i at ψ_p = ψ_0 + 2πp/P, where e^{ik'ψ_p} = e^{ikψ_p}·e^{imPψ_0}
    for k' = k + mP, and its conjugate for k' = mP − k; so the fit of harmonic k returns
    C_k + Σ C_{k+mP} e^{imPψ_0} + Σ conj(C_{mP−k} e^{imPψ_0}), with C the complex harmonics of the
    window's FFT (the exact sensor's). Checked exactly."""
    one, wp = case_9, TINY["window_periods"]
    blade = np.asarray(one.blade_displacement)
    n_time, n_blades = blade.shape
    spp = n_time // wp
    fft = np.fft.rfft(blade, axis=0) / n_time
    orders = np.arange(spp // 2 + 1)
    c = np.where((orders == 0) | (2 * orders == spp), 1.0, 2.0)[:, None] * fft[orders * wp]
    np.testing.assert_allclose(np.abs(c[1:6]).T, one.harmonics, rtol=1e-10)  # the exact sensor
    period, t_start, p = DISK.period, TINY["transient_periods"] * DISK.period, 12
    psi0 = 2 * np.pi * (tip_timing_passages(n_blades, [0.0], period, 1, t_start, wp)[:, 0, 0]
                        - t_start) / period
    predicted, alias_sum = np.empty((n_blades, 5)), np.zeros((n_blades, 5))
    for k in range(1, 6):
        total = c[k].astype(complex)
        for m in (1, 2):
            rot = np.exp(1j * m * p * psi0)
            if k + m * p <= spp // 2:
                total = total + c[k + m * p] * rot
                alias_sum[:, k - 1] += np.abs(c[k + m * p])
            if 0 < m * p - k <= spp // 2 and m * p - k != k:
                total = total + np.conj(c[m * p - k] * rot)
                alias_sum[:, k - 1] += np.abs(c[m * p - k])
        predicted[:, k - 1] = np.abs(total)
    sensor = bj.TipTiming.equally_spaced(p)  # std = 0
    _, harm, *_ = sensor.measure(one.blade_displacement, one.tenon_displacement,
                                 jax.random.PRNGKey(0), period=period,
                                 options=bj.SolveOptions(**TINY), engine_order=1)
    scale = np.max(np.asarray(one.harmonics)[:, 0])
    np.testing.assert_allclose(np.asarray(harm), predicted, rtol=0, atol=1e-10 * scale)
    # So tip timing reads the exact sensor's 1x … 5x up to the window's 7x … 16x content. (In
    # this 2-period window from rest that content is ~1 % of 1x, more than the 2x itself.)
    error = np.abs(np.asarray(harm) - np.asarray(one.harmonics))
    assert np.all(error <= alias_sum + 1e-10 * scale)
    assert not np.allclose(error, 0.0, atol=1e-3 * alias_sum.max())  # the aliases are there


def test_killed_cli_run_resumes_to_the_uninterrupted_result(tmp_path, study):
    ckpt = tmp_path / "ckpt"
    config = tmp_path / "mc.toml"
    config.write_text(f"""
[montecarlo]
depths = [0.5e-3, 1.3e-3]
locations = [0.065]
n_seeds = 3
n_healthy = 1
noise_seed = 7
chunk_size = 3
checkpoint_dir = "{ckpt}"
[[sensors]]
type = "exact"
[[sensors]]
type = "white_noise"
std = 5e-6
[[sensors]]
type = "tip_timing"
probes = 12
std = 5e-6
[solve]
transient_periods = 2
window_periods = 2
samples_per_period = 32
""")
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "bladejax.cli", "montecarlo", str(config), "--out", str(out),
           "--no-progress"]
    # One device, as the in-process run it is compared with bit for bit (the command line
    # would otherwise split the chunks over the cores; see bladejax._engine._batch).
    env = dict(os.environ, XLA_FLAGS="--xla_force_host_platform_device_count=1")
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env)
    try:
        deadline = time.monotonic() + 120
        while not list(ckpt.glob("cases_*[0-9].npz")):
            assert proc.poll() is None, "the study ended before its first chunk was written"
            assert time.monotonic() < deadline, "no chunk file within 120 s"
            time.sleep(0.02)
        os.kill(proc.pid, signal.SIGKILL)  # killed right after its first chunk
    finally:
        proc.wait()
    done = sorted(p.name for p in ckpt.glob("cases_*[0-9].npz"))
    assert 1 <= len(done) < 4 and not (out / "results.nc").exists()
    calls = {"n": 0}
    real = _batch._chunk_features

    def counting(*args):
        calls["n"] += 1
        return real(*args)

    _batch._chunk_features = counting
    try:
        assert cli.main(["montecarlo", str(config), "--out", str(out), "--no-progress"]) == 0
    finally:
        _batch._chunk_features = real
    assert calls["n"] == 4 - len(done)  # the chunks written before the kill are not solved again
    resumed = bj.load_montecarlo(out / "results.nc")
    _assert_same_features(resumed, study)
    assert resumed.summary() == study.summary()
    assert (out / "summary.txt").read_text().startswith("Monte Carlo study: 3 mistuning")
    figures = sorted(p.name for p in (out / "figures").glob("*.png"))
    assert figures == ["montecarlo_pod.png", "montecarlo_rates_depth.png", "montecarlo_roc.png"]
    assert all((out / "figures" / f).stat().st_size < 200_000 for f in figures)


def test_save_load_round_trip(tmp_path, study):
    path = tmp_path / "mc.nc"
    study.save(path)
    loaded = bj.load_montecarlo(path)
    _assert_same_features(loaded, study)
    assert loaded.sensors == study.sensors and loaded.disk == study.disk
    np.testing.assert_array_equal(loaded.detected, study.detected)
    ds = loaded.to_xarray()
    assert ds.attrs["kind"] == "bladejax.MonteCarloResult"
    assert ds["detection_rate"].dims == ("sensor", "depth", "location")
    assert ds["pod_a90"].dims == ("sensor", "criterion", "location")
    assert list(ds["criterion"].values) == ["population", "per_disk"]
    assert ds["roc_true_positive_rate"].shape == (3, 2, 1, _statistics.ROC_POINTS + 1)
    other = ds[["threshold"]].assign_attrs(kind="bladejax.SweepResult")
    other.to_netcdf(tmp_path / "sweep.nc", engine="netcdf4")
    with pytest.raises(ValueError, match="not a bladejax Monte Carlo"):
        bj.load_montecarlo(tmp_path / "sweep.nc")


def test_sweeps_and_studies_share_one_dataset_layout(study):
    """Every derived variable of `_layout` is in its result's Dataset with the table's dims,
    units and long name, and equals the result's attribute of that name exactly; a name both
    kinds have means the same in both. The sweep is the study's exact sensor seen as one (the
    same features, so no solve)."""
    import copy
    import pickle

    from bladejax._io import _layout

    sweep = bj.SweepResult(
        depths=study.depths, locations=study.locations, seeds=study.seeds, crack_blade=0,
        cracked=jax.tree.map(lambda a: np.asarray(a)[0], study.cracked),
        reference=jax.tree.map(lambda a: np.asarray(a)[0], study.reference),
        disk=DISK, options=study.options)
    axes = {"sweep": {"case": ("depth", "location", "seed"), "reference": ("seed",)},
            "montecarlo": {"case": ("sensor", "depth", "location", "realisation"),
                           "reference": ("sensor", "realisation"),
                           "healthy": ("sensor", "healthy"),
                           "rate": ("sensor", "depth", "location"), "sensor": ("sensor",)}}
    for kind, result, table in (("sweep", sweep, _layout.SWEEP),
                                ("montecarlo", study, _layout.MONTECARLO)):
        ds = result.to_xarray()
        for name, var in table.items():
            assert ds[name].dims == axes[kind][var.axes] + var.trailing, (kind, name)
            assert ds[name].attrs["units"] == var.units, (kind, name)
            assert ds[name].attrs["long_name"].startswith(var.long_name), (kind, name)
            attr = "thresholds" if (kind, name) == ("montecarlo", "threshold") else name
            want = np.asarray(getattr(result, attr))
            np.testing.assert_array_equal(ds[name].values, want.astype(ds[name].dtype),
                                          err_msg=f"{kind}.{name}")
    for name in _layout.SHARED:  # the exact sensor's slice of the study is the sweep
        np.testing.assert_array_equal(np.asarray(getattr(study, name))[0],
                                      np.asarray(getattr(sweep, name)), err_msg=name)
    np.testing.assert_array_equal(study.detected_per_disk[0], sweep.detected)
    # the statistics and the features read as attributes, by one rule
    assert study.detection_rate is study.statistics.detection_rate
    assert sweep.harmonics is sweep.cracked.harmonics and sweep.end_state is sweep.cracked.end_state
    assert {"detection_rate", "delta_1x"} <= set(dir(study)) and "end_state" in dir(sweep)
    for result in (study, sweep):
        with pytest.raises(AttributeError, match="no attribute 'nonsense'"):
            result.nonsense
    again = pickle.loads(pickle.dumps(study))
    np.testing.assert_array_equal(again.detection_rate, study.detection_rate)
    assert copy.deepcopy(sweep).located_by_1x.tolist() == sweep.located_by_1x.tolist()


def test_bad_input_is_rejected_before_solving():
    with pytest.raises(ValueError, match="distinct phases"):
        _study(sensors=bj.TipTiming.equally_spaced(4))
    with pytest.raises(ValueError, match="n_seeds = 1"):
        _study(n_seeds=1)
    # depth 0 is the uncracked reference, solved anyway: a cracked depth is > 0
    with pytest.raises(ValueError, match=r"depths\[0\]: Crack.depth = 0.0 m .*\(0, 0.0025\)"):
        _study(depths=[0.0, 1e-3])
    with pytest.raises(ValueError, match="Crack.blade = 12"):
        _study(crack_blade=12)
    with pytest.raises(ValueError, match="sensors must differ"):
        _study(sensors=[None, None])
    with pytest.raises(ValueError, match="WhiteNoise.std"):
        bj.WhiteNoise(-1e-6)
    with pytest.raises(ValueError, match="n_harmonics"):
        bj.TipTiming.equally_spaced(12, n_harmonics=1)
    with pytest.raises(ValueError, match="sensor type"):
        _sensors.sensor_from_table({"type": "laser"})
    # 5 probes see 1x and 2x (5 distinct phases): enough for the 2x indicator alone
    bj.TipTiming.equally_spaced(5, n_harmonics=2).check(DISK, bj.SolveOptions(**TINY))


def test_case_list_and_random_blade(monkeypatch, tmp_path):
    """The flat case list handed to the batch engine (no solve: run_cases is faked)."""
    seen = {}

    def fake_run_cases(disk, *, depths, locations, seeds, blades, measurement, **kw):
        seen.update(depths=depths, locations=locations, seeds=seeds, blades=blades, **kw)
        n, lead = len(depths), (len(depths), len(measurement.sensors), 2)
        harm = np.ones(lead + (12, 5))
        harm[..., 1] = 1e-3 * (1 + np.asarray(depths))[:, None, None, None] * 1e3
        return Features(amplitude=np.ones(lead + (12,)), harmonics=harm,
                        tenon_amplitude=np.ones(lead + (12,)), tenon_harmonics=harm,
                        spectrum=np.zeros(lead + (12, 3)), steadiness=np.zeros(lead),
                        status=np.where(np.arange(n) == n - 1, 1, 0)[:, None, None] + np.zeros(
                            lead, np.int64), num_steps=np.zeros(lead, np.int64),
                        orbit_residual=np.full(lead, np.nan), contraction=np.full(lead, np.nan), window_rtol=np.full(lead, np.nan),
                        end_state=np.zeros(lead + (5, 12)))

    monkeypatch.setattr(_montecarlo, "run_cases", fake_run_cases)
    kw = dict(depths=[0.5e-3, 1e-3], locations=[0.03, 0.065], n_seeds=5, n_healthy=2,
              base_seed=10, random_blade=True, blade_seed=3, noise_seed=4,
              run=bj.Run(progress=False))
    a = bj.montecarlo(DISK, **kw)
    expected = np.random.default_rng(3).integers(0, 12, size=5)
    assert a.blades.tolist() == bj.montecarlo(DISK, **kw).blades.tolist() == expected.tolist()
    assert a.seeds.tolist() == [10, 11, 12, 13, 14] and a.healthy_seeds.tolist() == [15, 16]
    assert seen["measurement_seed"] == 4
    assert seen["seeds"].tolist() == [10, 11, 12, 13, 14, 15, 16] + [10, 11, 12, 13, 14] * 4
    assert seen["depths"].tolist() == [0.0] * 7 + [0.5e-3] * 10 + [1e-3] * 10
    assert seen["locations"].tolist() == [0.0] * 7 + ([0.03] * 5 + [0.065] * 5) * 2
    assert seen["blades"].tolist() == expected.tolist() + [0, 0] + expected.tolist() * 4
    # the last case (1 mm, 65 mm, realisation 4) failed: left out of the rates, not fatal
    assert a.n_failed == 1 and a.n_ok[0].tolist() == [[5, 5], [5, 4]]
    assert a.located_by_amplitude[0, 1, 1, 4] == -1
    # The figures leave the user's backend alone ("template" stands for a notebook's: the
    # plots once switched any such backend to Agg) and pyplot's figure list empty.
    import matplotlib
    import matplotlib.pyplot as plt
    from matplotlib.figure import Figure

    before = matplotlib.get_backend()
    matplotlib.use("template")
    try:
        names = sorted(p.name for p in a.plot(tmp_path))  # two locations: rates vs location
        figures = a.figures()
        assert matplotlib.get_backend() == "template" and plt.get_fignums() == []
    finally:
        matplotlib.use(before)
    assert names == ["montecarlo_pod.png", "montecarlo_rates_depth.png",
                     "montecarlo_rates_location.png", "montecarlo_roc.png"]
    assert all((tmp_path / n).stat().st_size > 10_000 for n in names)
    assert sorted(figures) == ["pod", "rates_depth", "rates_location", "roc"]
    assert all(isinstance(f, Figure) for f in figures.values())


def test_engine_order_reaches_the_sensors(monkeypatch):
    """At E0 = 2 the study hands the sensors the disk's engine order (no solve: run_cases is
    faked); the tip-timing sensor then samples the phases 2θ_p (test_end_to_end.py runs that
    sensor on a solved E0 = 2 window against an exact reference)."""
    seen = {}

    def fake_run_cases(disk, *, depths, measurement, **kw):
        seen["panel"] = measurement
        n, lead = len(depths), (len(depths), len(measurement.sensors), 2)
        harm = np.ones(lead + (12, 5))
        return Features(amplitude=np.ones(lead + (12,)), harmonics=harm,
                        tenon_amplitude=np.ones(lead + (12,)), tenon_harmonics=harm,
                        spectrum=np.zeros(lead + (12, 3)), steadiness=np.zeros(lead),
                        status=np.zeros(lead, np.int64), num_steps=np.zeros(lead, np.int64),
                        orbit_residual=np.full(lead, np.nan), contraction=np.full(lead, np.nan), window_rtol=np.full(lead, np.nan),
                        end_state=np.zeros(lead + (5, 12)))

    monkeypatch.setattr(_montecarlo, "run_cases", fake_run_cases)
    probes = np.pi * np.array([0.0, 0.07, 0.18, 0.26, 0.35, 0.47, 0.55, 0.63, 0.74, 0.82, 0.93])
    bj.montecarlo(bj.Disk(engine_order=2), depths=[1e-3], locations=[0.065], n_seeds=2,
                  sensors=bj.TipTiming(probe_angles=probes), run=bj.Run(progress=False), **TINY)
    assert seen["panel"].engine_order == 2
    with pytest.raises(ValueError, match="6 distinct phases"):  # 12 equally spaced at E0 = 2
        bj.montecarlo(bj.Disk(engine_order=2), depths=[1e-3], locations=[0.065], n_seeds=2,
                      sensors=bj.TipTiming.equally_spaced(12), run=bj.Run(progress=False), **TINY)


def test_fingerprint_tells_measurements_and_device_counts_apart():
    cases = {"depth": np.zeros(2), "location": np.zeros(2), "seed": np.arange(2),
             "blade": np.zeros(2, np.int64)}
    options = bj.SolveOptions(**TINY)
    old = _batch._fingerprint(DISK, cases, options)
    assert _batch._fingerprint(DISK, cases, options, None, 5) == old  # exact: no seed to use
    assert _batch._fingerprint(DISK, cases, options, n_devices=2) != old
    panel = _sensors.SensorPanel(sensors=SENSORS)
    assert _batch._fingerprint(DISK, cases, options, panel, 0) != old
    assert (_batch._fingerprint(DISK, cases, options, panel, 0)
            != _batch._fingerprint(DISK, cases, options, panel, 1))


# ---- statistics on synthetic features (no solve) -------------------------------------------


def _synthetic(ref_ind, cracked_ind, depths, *, repeat_ind=None, healthy_ind=None,
               cracked_amp=None, blades=None, status=None, threshold=None, n_blades=4):
    """A MonteCarloResult (one sensor, one location) whose 2x indicators are the given ones
    (blade 0 carries the 2x/1x ratio, the others less)."""
    ref_ind = np.asarray(ref_ind, float)
    cracked_ind = np.asarray(cracked_ind, float)  # (depth, realisation)
    n_r = ref_ind.size
    healthy_ind = np.zeros(0) if healthy_ind is None else np.asarray(healthy_ind, float)
    repeat_ind = ref_ind if repeat_ind is None else np.asarray(repeat_ind, float)

    def feats(ind, lead, amp=None):
        harm = np.zeros(lead + (n_blades, 5))
        harm[..., 0] = 1.0
        harm[..., 1] = 0.5 * ind[..., None]
        harm[..., 0, 1] = ind
        amp = np.ones(lead + (n_blades,)) if amp is None else amp
        st = np.zeros(lead, np.int64) if status is None or lead[-1] != n_r else status
        return Features(amplitude=amp, harmonics=harm, tenon_amplitude=amp,
                        tenon_harmonics=harm, spectrum=np.zeros(lead + (n_blades, 1)),
                        steadiness=np.zeros(lead), status=np.broadcast_to(st, lead),
                        num_steps=np.zeros(lead, np.int64), orbit_residual=np.full(lead, np.nan),
                        contraction=np.full(lead, np.nan), window_rtol=np.full(lead, np.nan),
                        end_state=np.zeros(lead + (5, n_blades)))

    n_d = len(depths)
    amp = None if cracked_amp is None else np.asarray(cracked_amp)[None, :, None]
    return bj.MonteCarloResult(
        depths=np.asarray(depths, float), locations=np.array([0.065]),
        seeds=np.arange(n_r), blades=np.zeros(n_r, np.int64) if blades is None else blades,
        healthy_seeds=n_r + np.arange(healthy_ind.size),
        cracked=feats(cracked_ind[None, :, None, :], (1, n_d, 1, n_r), amp),
        reference=feats(ref_ind[None], (1, n_r)),
        reference_repeat=feats(repeat_ind[None], (1, n_r)),
        healthy=feats(healthy_ind[None], (1, healthy_ind.size)),
        disk=DISK, sensors=(bj.ExactSensor(),), options=bj.SolveOptions(**TINY),
        threshold=threshold)


def test_threshold_and_false_alarms_are_measured_on_uncracked_cases():
    ref = 1e-3 * (1 + np.arange(100) / 1000)  # 100 healthy indicators, evenly spread
    repeat = ref.copy()
    repeat[:3] = 2.5 * ref[:3]  # three second inspections above 2x their first: per-disk FA 3%
    healthy = np.array([1.0e-3, 1.05e-3, 1.2e-3, 1.3e-3])  # two above the threshold
    res = _synthetic(ref, np.full((1, 100), 2e-3), [1e-3], repeat_ind=repeat,
                     healthy_ind=healthy)
    thr = np.quantile(ref, 0.95)
    assert res.thresholds[0] == thr
    assert res.false_alarm_in_sample[0] == np.mean(ref > thr) == 0.05
    loo = np.mean([ref[i] > np.quantile(np.delete(ref, i), 0.95) for i in range(100)])
    assert res.false_alarm_loo[0] == loo and 0.05 <= loo <= 0.07
    assert res.false_alarm_healthy[0] == 0.5
    assert res.false_alarm_per_disk[0] == 0.03
    assert res.detection_rate[0, 0, 0] == 1.0
    # a given threshold is used as given; its false-alarm rates are still measured
    given = _synthetic(ref, np.full((1, 100), 2e-3), [1e-3], threshold=(1.08e-3,),
                       healthy_ind=healthy)
    assert given.thresholds[0] == 1.08e-3
    assert given.false_alarm_loo[0] == given.false_alarm_in_sample[0] == np.mean(ref > 1.08e-3)
    assert given.false_alarm_healthy[0] == 0.5


def test_pod_of_the_study_recovers_known_parameters():
    """Hits drawn from a known log-logistic POD (a50 = 0.5 mm, σ = 0.2) come back from the
    study's POD table; every miss/hit is the criterion applied to a synthetic indicator."""
    rng = np.random.default_rng(0)
    depths = np.geomspace(0.25e-3, 1.0e-3, 8)
    mu, sigma = np.log(0.5e-3), 0.2
    n_r = 400
    pod = 1 / (1 + np.exp(-(np.log(depths) - mu) / sigma))
    hits = rng.random((depths.size, n_r)) < pod[:, None]
    ref = rng.uniform(1.0e-3, 1.1e-3, n_r)  # every healthy indicator below every hit's
    res = _synthetic(ref, np.where(hits, 2e-3, 0.9e-3), depths)
    table = res.pod_table()
    assert table["message"][0, 0, 0] == "ok"
    assert table["n_inspections"][0, 0, 0] == depths.size * n_r
    assert table["n_hits"][0, 0, 0] == hits.sum()
    assert abs(np.log(table["a50"][0, 0, 0] / 0.5e-3)) < 0.03
    a90 = np.exp(mu + sigma * np.log(9))
    assert abs(table["a90"][0, 0, 0] / a90 - 1) < 0.05
    assert table["a90"][0, 0, 0] < table["a90_95"][0, 0, 0] < 1.1 * table["a90"][0, 0, 0]
    assert abs(table["sigma"][0, 0, 0] / sigma - 1) < 0.15
    fit = res.pod_fits()[(0, "population", 0)]
    assert isinstance(fit.link, LogLogisticLink) and fit.a90 == table["a90"][0, 0, 0]


def test_undefined_pod_gives_nan_and_a_message():
    ref = np.linspace(1e-3, 1.1e-3, 20)
    all_hits = _synthetic(ref, np.full((2, 20), 5e-3), [0.5e-3, 1e-3]).pod_table()
    assert np.isnan(all_hits["a90"][0, 0, 0]) and "are hits" in all_hits["message"][0, 0, 0]
    separated = _synthetic(ref, np.array([[0.9e-3] * 20, [5e-3] * 20]), [0.5e-3, 1e-3])
    table = separated.pod_table()
    assert np.isnan(table["a50"][0, 0, 0]) and "separated" in table["message"][0, 0, 0]
    assert "no fit (hits and misses are separated" in separated.summary()


def test_roc_and_auc():
    ref = np.linspace(1e-3, 2e-3, 50)
    cracked = np.stack([ref[::-1], ref + 5e-3])  # same distribution; fully separated
    roc = _synthetic(ref, cracked, [0.5e-3, 1e-3]).roc(n_points=51)
    np.testing.assert_allclose(roc["auc"][0, :, 0], [0.5, 1.0])
    assert roc["false_positive_rate"][0, 0] == 1.0 and roc["false_positive_rate"][0, -1] == 0.0
    assert roc["true_positive_rate"][0, 1, 0, 0] == 1.0
    assert np.all(np.diff(roc["false_positive_rate"][0]) <= 0)


def test_localisation_rates_and_failed_cases():
    n_r = 4
    blades = np.array([0, 1, 2, 3])
    amp = np.ones((1, n_r, 4))
    amp[0, np.arange(n_r), blades] = 1.5  # the cracked blade changes most...
    amp[0, 3, 0] = 2.0  # ...except in realisation 3, where blade 0 changes more
    status = np.array([0, 0, 0, 0])
    res = _synthetic(np.full(n_r, 1e-3), np.full((1, n_r), 3e-3), [1e-3], cracked_amp=amp,
                     blades=blades, status=status)
    assert res.localisation_rate_amplitude[0, 0, 0] == 0.75
    assert res.located_by_amplitude[0, 0, 0].tolist() == [0, 1, 2, 0]
    failed = _synthetic(np.full(n_r, 1e-3), np.full((1, n_r), 3e-3), [1e-3], cracked_amp=amp,
                        blades=blades, status=np.array([0, 0, 0, 1]))
    assert failed.localisation_rate_amplitude[0, 0, 0] == 1.0  # the failed case is left out
    assert failed.n_ok[0, 0, 0] == 3 and failed.located_by_amplitude[0, 0, 0, 3] == -1


# ---- the statistics recomputed from the raw features, in numpy -------------------------------


def _indicator_np(harm):
    harm = np.asarray(harm, float)
    return np.max(harm[..., 1] / harm[..., 0], axis=-1)


def test_statistics_recomputed_from_the_raw_features(study):
    """Every per-case verdict and rate of the solved study against a numpy recomputation from
    its raw features (MODEL.md §7, STUDIES.md): the 2x indicator max_i 2x/1x; the population
    criterion against the 95 % quantile of the references; the per-disk criterion against 2 × the
    same disk's uncracked indicator; localisation by the largest |Δ1x| and |Δ amplitude|; the
    rates over the realisations; the POD rows' hit counts; the ROC areas (Mann–Whitney by
    pairwise comparison with every uncracked disk)."""
    h_c = np.asarray(study.cracked.harmonics)  # (sensor, depth, location, r, N, 5)
    h_r = np.asarray(study.reference.harmonics)  # (sensor, r, N, 5)
    ind_c, ind_r = _indicator_np(h_c), _indicator_np(h_r)
    ind_h = _indicator_np(study.healthy.harmonics)
    assert np.all(np.isfinite(ind_c)) and study.n_failed == 0
    np.testing.assert_array_equal(study.detection_indicator, ind_c)
    thr = np.array([np.quantile(v, 0.95) for v in ind_r])
    population = ind_c > thr[:, None, None, None]
    per_disk = ind_c > 2.0 * ind_r[:, None, None, :]
    np.testing.assert_array_equal(study.detected, population)
    np.testing.assert_array_equal(study.detected_per_disk, per_disk)
    np.testing.assert_array_equal(study.detection_rate, population.mean(axis=-1))
    np.testing.assert_array_equal(study.detection_rate_per_disk, per_disk.mean(axis=-1))
    d1x = np.abs(h_c[..., 0] - h_r[:, None, None, :, :, 0])
    damp = np.abs(np.asarray(study.cracked.amplitude)
                  - np.asarray(study.reference.amplitude)[:, None, None])
    by_1x, by_amp = np.argmax(d1x, axis=-1), np.argmax(damp, axis=-1)
    np.testing.assert_array_equal(study.located_by_1x, by_1x)
    np.testing.assert_array_equal(study.located_by_amplitude, by_amp)
    np.testing.assert_array_equal(study.localisation_rate_1x, (by_1x == 0).mean(axis=-1))
    np.testing.assert_array_equal(study.localisation_rate_amplitude, (by_amp == 0).mean(axis=-1))
    # second inspection: the per-disk false alarms
    ind_rr = _indicator_np(study.reference_repeat.harmonics)
    np.testing.assert_array_equal(study.false_alarm_per_disk, (ind_rr > 2 * ind_r).mean(axis=-1))
    np.testing.assert_array_equal(study.false_alarm_healthy, (ind_h > thr[:, None]).mean(axis=-1))
    # POD rows: the hits and inspections behind each fit, per criterion
    table = study.pod_table()
    for c_i, hits in enumerate((population, per_disk)):
        np.testing.assert_array_equal(table["n_hits"][:, c_i, 0], hits.sum(axis=(1, 2, 3)))
        np.testing.assert_array_equal(table["n_inspections"][:, c_i, 0], 6)
    # ROC: P(cracked > uncracked) + P(equal)/2 over all pairs, per sensor and depth
    auc = study.roc()["auc"]
    for s in range(3):
        neg = np.concatenate([ind_r[s], ind_h[s]])
        for i in range(2):
            pos = ind_c[s, i, 0]
            want = np.mean([(a > b) + 0.5 * (a == b) for a in pos for b in neg])
            assert auc[s, i, 0] == pytest.approx(want, abs=1e-15)


def test_per_disk_rates_pod_and_localisation_by_1x_on_synthetic_features():
    """Synthetic features with known answers where the two criteria and the two localisations
    disagree: hits of the per-disk criterion drawn from a known log-logistic POD, the population
    threshold set so that it flags other cases, and a 1x change on the cracked blade while the
    amplitude changes most elsewhere. The per-disk POD row is checked against an independent
    maximum-likelihood fit (scipy Nelder–Mead on the binomial log-likelihood)."""
    from scipy import optimize, special

    rng = np.random.default_rng(3)
    n_r, n_blades = 300, 4
    depths = np.geomspace(0.3e-3, 1.2e-3, 6)
    mu, sigma = np.log(0.6e-3), 0.25
    pod = special.expit((np.log(depths) - mu) / sigma)
    hits = rng.random((depths.size, n_r)) < pod[:, None]
    ref = rng.uniform(1.0e-3, 1.2e-3, n_r)  # the same disk's uncracked indicator
    # per-disk hit: 2.5 × its own reference; miss: 1.5 ×. The population threshold (the 95 %
    # quantile of ref, ≈ 1.19e-3) flags every cracked case whose indicator exceeds it.
    cracked = np.where(hits, 2.5, 1.5) * ref[None, :]
    blades = rng.integers(0, n_blades, n_r)
    res = _synthetic(ref, cracked, depths, blades=blades, n_blades=n_blades)
    # 1x changes: the cracked blade by +1e-3, another blade by −5e-4 (|Δ| smaller) — except in
    # the first 30 realisations, where the other blade changes more (−2e-3).
    h1 = np.ones((1, depths.size, 1, n_r, n_blades))
    other = (blades + 1) % n_blades
    h1[0, :, 0, np.arange(n_r), blades] += 1e-3
    h1[0, :, 0, np.arange(n_r), other] -= np.where(np.arange(n_r) < 30, 2e-3, 5e-4)[:, None]
    harm = np.asarray(res.cracked.harmonics).copy()
    harm[..., 1] *= h1  # keep each blade's 2x/1x ratio, hence the indicators
    harm[..., 0] = h1
    # a changed copy: replace computes the statistics again (eqx.tree_at would keep the old)
    res = dataclasses.replace(res, cracked=dataclasses.replace(res.cracked, harmonics=harm))

    per_disk = cracked > 2 * ref[None, :]
    np.testing.assert_array_equal(res.detected_per_disk[0, :, 0], per_disk)
    np.testing.assert_array_equal(res.detection_rate_per_disk[0, :, 0], per_disk.mean(axis=1))
    population = cracked > np.quantile(ref, 0.95)
    np.testing.assert_array_equal(res.detection_rate[0, :, 0], population.mean(axis=1))
    assert not np.array_equal(per_disk, population)  # the two criteria really differ here
    located = np.where(np.arange(n_r) < 30, other, blades)
    np.testing.assert_array_equal(res.located_by_1x[0, :, 0], np.broadcast_to(located, hits.shape))
    np.testing.assert_allclose(res.localisation_rate_1x[0, :, 0], 1 - 30 / n_r)
    assert np.all(res.localisation_rate_amplitude[0, :, 0] < 0.5)  # amplitudes do not change

    table = res.pod_table()
    c_i = _statistics.CRITERIA.index("per_disk")
    assert table["message"][0, c_i, 0] == "ok"
    assert table["n_hits"][0, c_i, 0] == hits.sum()
    x = np.log(np.repeat(depths, n_r))
    y = hits.ravel().astype(float)

    def nll(beta):
        eta = beta[0] + beta[1] * x
        return -np.sum(y * special.log_expit(eta) + (1 - y) * special.log_expit(-eta))

    beta = optimize.minimize(nll, [-mu / sigma, 1 / sigma], method="Nelder-Mead",
                             options={"xatol": 1e-10, "fatol": 1e-12, "maxiter": 20000}).x
    a50, a90 = np.exp(-beta[0] / beta[1]), np.exp((np.log(9) - beta[0]) / beta[1])
    assert table["a50"][0, c_i, 0] == pytest.approx(a50, rel=1e-6)
    assert table["a90"][0, c_i, 0] == pytest.approx(a90, rel=1e-6)
    assert abs(np.log(a50 / 0.6e-3)) < 0.1  # and the known POD comes back
