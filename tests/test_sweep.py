"""The batched solve: batched == one at a time, chunking, resume, per-case failures, files."""

import os
import subprocess
import sys

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import bladejax as bj
from bladejax._engine import _batch

# Reduced size: the physics is the same, the checks are about the batch machinery.
SMALL = dict(transient_periods=6, window_periods=2, samples_per_period=64)
DISK = bj.Disk()


def _kept(chunk_size: int, folder) -> bj.Run:
    """A quiet run in chunks of `chunk_size` with a checkpoint in `folder`."""
    return bj.Run(chunk_size=chunk_size, progress=False, checkpoint=bj.Checkpoint(folder))


def _sweep(**kw):
    args = dict(depths=[0.8e-3, 1.3e-3], locations=[0.065], seeds=[0, 3],
                run=bj.Run(progress=False), **SMALL)
    args.update(kw)
    return bj.sweep(DISK, **args)


@pytest.fixture(scope="module")
def reference_sweep():
    return _sweep(run=bj.Run(chunk_size=4, progress=False))


def test_batched_equals_one_at_a_time(reference_sweep):
    r = reference_sweep
    for i, depth in enumerate(r.depths):
        for k, seed in enumerate(r.seeds):
            one = bj.simulate(DISK, bj.Crack(blade=0, depth=depth, location=0.065), seed=int(seed),
                              **SMALL)
            np.testing.assert_allclose(r.harmonics[i, 0, k], one.harmonics, rtol=1e-12, atol=0)
            np.testing.assert_allclose(r.amplitude[i, 0, k], one.amplitude, rtol=1e-12, atol=0)
            assert int(r.num_steps[i, 0, k]) == int(one.num_steps)
    for k, seed in enumerate(r.seeds):
        intact = bj.simulate(DISK, None, seed=int(seed), **SMALL)
        np.testing.assert_allclose(r.reference.harmonics[k], intact.harmonics, rtol=1e-12)


def test_two_locations_against_one_at_a_time(reference_sweep):
    """A sweep over two locations and two seeds (chunks of 4, the compiled shape of the module):
    every case is the one-at-a-time `simulate` of that crack and seed, so the location axis
    holds the asked locations in order, each against its own seed's reference."""
    r = _sweep(depths=[1.3e-3], locations=[0.035, 0.065],
               run=bj.Run(chunk_size=4, progress=False))
    assert r.harmonics.shape == (1, 2, 2, 12, 5)
    np.testing.assert_array_equal(r.locations, [0.035, 0.065])
    for k, seed in enumerate(r.seeds):
        one = bj.simulate(DISK, bj.Crack(blade=0, depth=1.3e-3, location=0.035), seed=int(seed),
                          **SMALL)
        np.testing.assert_allclose(r.harmonics[0, 0, k], one.harmonics, rtol=1e-12, atol=0)
        np.testing.assert_allclose(r.amplitude[0, 0, k], one.amplitude, rtol=1e-12, atol=0)
        # 65 mm: the same cases as the module's sweep (checked there against simulate)
        np.testing.assert_allclose(r.harmonics[0, 1, k], reference_sweep.harmonics[1, 0, k],
                                   rtol=1e-12, atol=0)
        np.testing.assert_allclose(r.reference.harmonics[k], reference_sweep.reference.harmonics[k],
                                   rtol=1e-12, atol=0)
    expected = np.asarray(r.amplitude) - np.asarray(r.reference.amplitude)[None, None]
    np.testing.assert_array_equal(r.delta_amplitude, expected)
    # ΔC ∝ l_c²: the crack nearer the root changes the cracked blade's 1x more, for each seed
    assert np.all(np.abs(r.delta_harmonics[0, 1, :, 0, 0]) > np.abs(r.delta_harmonics[0, 0, :, 0, 0]))


def test_chunk_size_does_not_change_results(reference_sweep):
    # Chunks of 2 (each full) against the reference's chunks of 4 (its last one padded): the
    # width-2 program is the one test_faults.py compiles.
    other = _sweep(run=bj.Run(chunk_size=2, progress=False))
    for name in ("amplitude", "harmonics", "tenon_harmonics", "spectrum", "num_steps"):
        np.testing.assert_array_equal(np.asarray(getattr(other, name)),
                                      np.asarray(getattr(reference_sweep, name)))


def test_changes_are_against_the_same_seed(reference_sweep):
    r = reference_sweep
    expected = np.asarray(r.amplitude) - np.asarray(r.reference.amplitude)[None, None]
    np.testing.assert_array_equal(r.delta_amplitude, expected)
    assert r.delta_harmonics.shape == (2, 1, 2, 12, 5)
    # a 1.3 mm crack at 65 mm is flagged and located on blade 0 at this size too
    assert bool(r.detected[1, 0, 0]) and int(r.located_by_1x[1, 0, 0]) == 0


def test_interrupted_sweep_resumes_without_recomputing(tmp_path, monkeypatch, reference_sweep):
    calls = {"n": 0}
    real = _batch._chunk_features

    def counting(*args):
        calls["n"] += 1
        return real(*args)

    def failing_after_two(*args):
        if calls["n"] == 2:
            raise KeyboardInterrupt  # the user pressed Ctrl-C during the third chunk
        return counting(*args)

    monkeypatch.setattr(_batch, "_chunk_features", failing_after_two)
    with pytest.raises(KeyboardInterrupt):
        _sweep(run=_kept(2, tmp_path))
    assert len(list(tmp_path.glob("cases_*.npz"))) == 2
    monkeypatch.setattr(_batch, "_chunk_features", counting)
    calls["n"] = 0
    resumed = _sweep(run=_kept(2, tmp_path))
    assert calls["n"] == 1  # 6 cases in chunks of 2: only the last chunk was solved again
    np.testing.assert_array_equal(np.asarray(resumed.harmonics),
                                  np.asarray(reference_sweep.harmonics))
    with pytest.raises(ValueError, match="different study"):
        _sweep(run=_kept(2, tmp_path), seeds=[0, 4])


def test_checkpoint_folders_keyed_by_the_fingerprint(tmp_path, solves, reference_sweep):
    """`{fingerprint}` in checkpoint_dir: one folder per study, found again by the same study
    (nothing solved), a new one for another study (not refused)."""
    keyed = tmp_path / "grid-{fingerprint}"
    first = _sweep(run=_kept(4, keyed))
    folders = sorted(p.name for p in tmp_path.iterdir())
    assert len(folders) == 1 and folders[0].startswith("grid-") and len(folders[0]) == 5 + 16
    np.testing.assert_array_equal(np.asarray(first.harmonics),
                                  np.asarray(reference_sweep.harmonics))
    solves["n"] = 0
    again = _sweep(run=_kept(4, keyed))
    assert solves["n"] == 0  # loaded from its folder
    np.testing.assert_array_equal(np.asarray(again.harmonics), np.asarray(first.harmonics))
    _sweep(run=_kept(4, keyed), seeds=[0, 4])  # another study: its own folder
    assert len(list(tmp_path.iterdir())) == 2


def test_failed_case_is_reported_and_does_not_poison_the_batch():
    import equinox as eqx

    healthy = jax.vmap(lambda s: bj.assemble(DISK, None, s))(jnp.arange(3))
    poisoned = eqx.tree_at(lambda s: s.force_amplitude, healthy,
                           healthy.force_amplitude.at[1].set(jnp.nan))  # case 1 gets a NaN force
    options = bj.SolveOptions(**SMALL)
    y0 = jnp.zeros((5, DISK.n_blades))
    solve = jax.jit(jax.vmap(lambda s: bj._engine._solve.solve_features(s, y0, DISK.period, options)))
    bad, good = solve(poisoned), solve(healthy)
    assert [int(v) for v in bad.status] == [0, 2, 0]
    assert [int(v) for v in good.status] == [0, 0, 0]
    for i in (0, 2):  # the other cases are exactly what they are without the bad one
        np.testing.assert_array_equal(bad.harmonics[i], good.harmonics[i])
        assert int(bad.num_steps[i]) == int(good.num_steps[i])


def test_max_steps_failure_is_per_case_and_gives_nan_changes():
    r = bj.sweep(DISK, depths=[1e-3], locations=[0.05], seeds=[0], run=bj.Run(progress=False),
                 max_steps=50, **SMALL)
    assert int(r.status[0, 0, 0]) == 1 and int(r.reference.status[0]) == 1
    assert np.all(np.isnan(r.delta_amplitude)) and int(r.located_by_1x[0, 0, 0]) == -1
    assert "max_steps" in r.summary()


def test_save_and_load_round_trip(tmp_path, reference_sweep):
    path = tmp_path / "sweep.nc"
    reference_sweep.save(path)
    loaded = bj.load(path)
    np.testing.assert_array_equal(loaded.delta_harmonics, reference_sweep.delta_harmonics)
    np.testing.assert_array_equal(loaded.detected, reference_sweep.detected)
    assert loaded.disk == reference_sweep.disk
    ds = loaded.to_xarray()
    assert ds["amplitude"].attrs["units"] == "m" and ds.attrs["disk.rpm"] == 5000.0
    assert set(ds["harmonics"].dims) == {"depth", "location", "seed", "blade", "harmonic"}
    # how the cases started is kept with them: from rest here
    assert reference_sweep.warm_start is None and loaded.warm_start is None
    assert ds.attrs["warm_start"] == -1


def test_a_file_of_an_earlier_bladejax_loads_and_an_incomplete_one_is_refused(
        tmp_path, reference_sweep):
    """A results file without the solve-report variables added later (the period map's
    certificate, the window's rtol, the end state) loads with them NaN and every other field
    as saved; a file without a feature is refused, naming it."""
    import xarray as xr

    path = tmp_path / "now.nc"
    reference_sweep.save(path)
    ds = xr.load_dataset(path)
    later = ("orbit_residual", "contraction", "window_rtol", "end_state")
    old = ds.drop_vars([p + k for k in later for p in ("", "reference_")])
    old.to_netcdf(tmp_path / "old.nc")
    loaded = bj.load(tmp_path / "old.nc")
    for part in ("cracked", "reference"):
        for k in bj.Features.__dataclass_fields__:
            got = np.asarray(getattr(getattr(loaded, part), k))
            want = np.asarray(getattr(getattr(reference_sweep, part), k))
            assert got.shape == want.shape, (part, k)
            if k in later:
                assert np.all(np.isnan(got)), (part, k)
            else:
                np.testing.assert_array_equal(got, want, err_msg=f"{part}.{k}")
    ds.drop_vars("reference_harmonics").to_netcdf(tmp_path / "cut.nc")
    with pytest.raises(ValueError, match="no variable 'reference_harmonics'"):
        bj.load(tmp_path / "cut.nc")


def test_bad_sweep_input_names_the_value():
    with pytest.raises(ValueError, match=r"Crack.depth = 0.003 m .*\[0, 0.0025\)"):
        bj.sweep(DISK, depths=[3e-3], locations=[0.05], run=bj.Run(progress=False), **SMALL)
    with pytest.raises(ValueError, match=r"Crack.location = 0.2 m .*\[0, 0.095\]"):
        bj.sweep(DISK, depths=[1e-3], locations=[0.2], run=bj.Run(progress=False), **SMALL)
    with pytest.raises(ValueError, match="Crack.blade = 12"):
        bj.sweep(DISK, depths=[1e-3], locations=[0.05], crack_blade=12,
                 run=bj.Run(progress=False), **SMALL)
    with pytest.raises(ValueError, match="window_periods = 0"):
        bj.simulate(DISK, window_periods=0)
    with pytest.raises(ValueError, match="chunk_size = 0"):
        bj.Run(chunk_size=0, progress=False)


def test_chunks_split_over_two_host_devices(tmp_path, reference_sweep):
    # Two CPU host devices: each chunk is split evenly over them (jax.shard_map). XLA_FLAGS must
    # be set before jax starts, hence a fresh interpreter.
    script = (
        "import jax, numpy as np, bladejax as bj\n"
        "jax.config.update('jax_enable_x64', True)\n"
        "assert len(jax.local_devices()) == 2\n"
        "out = {}\n"
        "for chunk in (2, 4):\n"
        "    r = bj.sweep(bj.Disk(), depths=[0.8e-3, 1.3e-3], locations=[0.065], seeds=[0, 3],"
        f" run=bj.Run(chunk_size=chunk, progress=False), **{SMALL!r})\n"
        "    out[f'h{chunk}'] = r.harmonics; out[f'r{chunk}'] = r.reference.harmonics\n"
        "    out[f's{chunk}'] = r.num_steps\n"
        f"np.savez({str(tmp_path / 'two.npz')!r}, **out)\n")
    env = dict(os.environ, XLA_FLAGS="--xla_force_host_platform_device_count=2")
    proc = subprocess.run([sys.executable, "-c", script], env=env, capture_output=True,
                          text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    with np.load(tmp_path / "two.npz") as two:
        # The chunk size does not change the numbers on two devices either.
        for k in ("h", "r", "s"):
            np.testing.assert_array_equal(two[k + "2"], two[k + "4"])
        # XLA compiles the 2-device program differently from the 1-device one (other
        # rounding, so other step sequences): the features agree to the solver tolerance. At
        # this reduced size (6 periods of transient) that is ~1e-5 of the 1x amplitude; a case
        # put in the wrong place would be off by O(1).
        for got, want in ((two["h4"], reference_sweep.harmonics),
                          (two["r4"], reference_sweep.reference.harmonics)):
            want = np.asarray(want)
            assert np.max(np.abs(got - want) / want[..., :1]) < 1e-4
