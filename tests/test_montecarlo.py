"""Monte Carlo studies: reproducible (seed, chunk size, resume after a kill), sensors applied
before the features, statistics measured (false alarms on uncracked cases), POD, files, CLI."""

import os
import signal
import subprocess
import sys
import time

import jax
import numpy as np
import pytest

import bladejax as bj
from bladejax import _batch, _montecarlo, cli
from bladejax._features import Features
from bladejax._pod import LogLogisticLink

# Tiny solve: the numbers are not physical (the transient is not over); the checks are about the
# study machinery. 10 cases per study.
TINY = dict(transient_periods=2, window_periods=2, samples_per_period=32)
DISK = bj.Disk()
SENSORS = (bj.ExactSensor(), bj.WhiteNoise(5e-6), bj.TipTiming.equally_spaced(12, std=5e-6))
STUDY = dict(depths=[0.5e-3, 1.3e-3], locations=[0.065], n_seeds=3, n_healthy=1, noise=SENSORS,
             noise_seed=7, **TINY)


def _study(**kw):
    args = dict(STUDY, progress=False, chunk_size=4)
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
    _assert_same_features(_study(chunk_size=3), study)


def test_sensors_read_the_exact_windows_with_per_case_keys(study):
    """The exact sensor gives simulate's features; the noise of case i, sensor s, draw d is
    drawn from fold_in(fold_in(fold_in(PRNGKey(noise_seed), i), s), d) and added to the window
    before the features are taken (reproduced here on the host)."""
    # the cases are 3 references, 1 hold-out, then (depth, location, realisation): the crack of
    # 1.3 mm in realisation 2 is case 4 + 3 + 2 = 9.
    cases = [(2, bj.Crack(blade=0, depth=1.3e-3, location=0.065), 9)]
    options = bj.SolveOptions(**TINY)
    for r, crack, index in cases:
        one = bj.simulate(DISK, crack, seed=r, **TINY)
        got = (study.reference if crack is None else study.cracked)
        pick = (lambda a: np.asarray(a)[:, r]) if crack is None else (
            lambda a: np.asarray(a)[:, 1, 0, r])
        np.testing.assert_allclose(pick(got.harmonics)[0], one.harmonics, rtol=1e-12, atol=0)
        np.testing.assert_allclose(pick(got.amplitude)[0], one.amplitude, rtol=1e-12, atol=0)
        key = jax.random.fold_in(jax.random.PRNGKey(STUDY["noise_seed"]), index)
        for s in (1, 2):
            expected = SENSORS[s].measure(
                one.blade_displacement, one.tenon_displacement,
                jax.random.fold_in(jax.random.fold_in(key, s), 0), period=DISK.period,
                options=options, engine_order=DISK.engine_order)
            np.testing.assert_allclose(pick(got.harmonics)[s], expected[1], rtol=1e-9,
                                       atol=1e-15)
            np.testing.assert_allclose(pick(got.amplitude)[s], expected[0], rtol=1e-9)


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
    # would otherwise split the chunks over the cores; see bladejax._batch).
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
    assert ds["roc_true_positive_rate"].shape == (3, 2, 1, _montecarlo.ROC_POINTS + 1)
    other = ds[["threshold"]].assign_attrs(kind="bladejax.SweepResult")
    other.to_netcdf(tmp_path / "sweep.nc", engine="netcdf4")
    with pytest.raises(ValueError, match="not a bladejax Monte Carlo"):
        bj.load_montecarlo(tmp_path / "sweep.nc")


def test_bad_input_is_rejected_before_solving():
    with pytest.raises(ValueError, match="distinct phases"):
        _study(noise=bj.TipTiming.equally_spaced(4))
    with pytest.raises(ValueError, match="n_seeds = 1"):
        _study(n_seeds=1)
    # depth 0 is the uncracked reference, solved anyway: a cracked depth is > 0
    with pytest.raises(ValueError, match=r"depths\[0\]: Crack.depth = 0.0 m .*\(0, 0.0025\)"):
        _study(depths=[0.0, 1e-3])
    with pytest.raises(ValueError, match="Crack.blade = 12"):
        _study(crack_blade=12)
    with pytest.raises(ValueError, match="sensors must differ"):
        _study(noise=[None, None])
    with pytest.raises(ValueError, match="WhiteNoise.std"):
        bj.WhiteNoise(-1e-6)
    with pytest.raises(ValueError, match="n_harmonics"):
        bj.TipTiming.equally_spaced(12, n_harmonics=1)
    with pytest.raises(ValueError, match="sensor type"):
        _montecarlo.sensor_from_dict({"type": "laser"})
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
                            lead, np.int64), num_steps=np.zeros(lead, np.int64))

    monkeypatch.setattr(_montecarlo, "run_cases", fake_run_cases)
    kw = dict(depths=[0.5e-3, 1e-3], locations=[0.03, 0.065], n_seeds=5, n_healthy=2,
              base_seed=10, random_blade=True, blade_seed=3, noise_seed=4, progress=False)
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
    names = sorted(p.name for p in a.plot(tmp_path))  # two locations: rates vs location too
    assert names == ["montecarlo_pod.png", "montecarlo_rates_depth.png",
                     "montecarlo_rates_location.png", "montecarlo_roc.png"]


def test_fingerprint_without_measurement_is_unchanged():
    cases = {"depth": np.zeros(2), "location": np.zeros(2), "seed": np.arange(2),
             "blade": np.zeros(2, np.int64)}
    options = bj.SolveOptions(**TINY)
    old = _batch._fingerprint(DISK, cases, options)
    assert _batch._fingerprint(DISK, cases, options, None, 5) == old
    panel = _montecarlo.SensorPanel(sensors=SENSORS)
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
                        num_steps=np.zeros(lead, np.int64))

    n_d = len(depths)
    amp = None if cracked_amp is None else np.asarray(cracked_amp)[None, :, None]
    return _montecarlo.MonteCarloResult(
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
