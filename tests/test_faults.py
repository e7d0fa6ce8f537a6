"""Faults a long study meets (issue 14, docs/reliability.md): damaged checkpoint chunks and
manifests, checkpoints of other code, a full disk during a chunk write or a save, folders that
cannot be written, SIGTERM, and a second process on the same checkpoint folder.

Every solve here is the 6-case sweep of tests/test_sweep.py in chunks of 2 at its reduced size,
so the whole file compiles one program (the one test_sweep.py compiles too).
"""

import errno
import json
import os
import shutil
import signal
import subprocess
import sys
import time
import warnings

import numpy as np
import pytest
import xarray as xr

import bladejax as bj
from bladejax import _files, _version, cli
from bladejax._engine import _checkpoint

SMALL = dict(transient_periods=6, window_periods=2, samples_per_period=64)
ARGS = dict(depths=[0.8e-3, 1.3e-3], locations=[0.065], seeds=[0, 3],
            **SMALL)  # 6 cases (2 references first), 3 chunks of 2
DISK = bj.Disk()
N_CHUNKS = 3


def _sweep(folder=None, recompute_stale=False, **kw):
    checkpoint = None if folder is None else bj.Checkpoint(folder, recompute_stale)
    run = bj.Run(chunk_size=2, progress=False, checkpoint=checkpoint)
    return bj.sweep(DISK, run=run, **dict(ARGS, **kw))


def _chunks(folder):
    return sorted(p.name for p in folder.glob("cases_*.npz"))


def _manifest(folder):
    return json.loads((folder / "manifest.json").read_text())


def _assert_same(a, b):
    for name in ("amplitude", "harmonics", "tenon_harmonics", "spectrum", "num_steps", "status"):
        np.testing.assert_array_equal(np.asarray(getattr(a, name)), np.asarray(getattr(b, name)))
        np.testing.assert_array_equal(np.asarray(getattr(a.reference, name)),
                                      np.asarray(getattr(b.reference, name)))


def _assert_intact(folder):
    """Every chunk the manifest lists is there with its sha256; no temporary file is left."""
    listed = _manifest(folder)["chunks"]
    for name, sha in listed.items():
        assert _checkpoint._sha256((folder / name).read_bytes()) == sha, name
    assert not list(folder.glob(".*.partial")), sorted(p.name for p in folder.iterdir())
    return listed


@pytest.fixture(scope="module")
def reference():
    return _sweep()


@pytest.fixture(scope="module")
def pristine(tmp_path_factory):
    """A finished checkpoint folder of the sweep (copied, never changed)."""
    folder = tmp_path_factory.mktemp("pristine")
    _sweep(folder)
    return folder


@pytest.fixture
def filled(pristine, tmp_path):
    folder = tmp_path / "ckpt"
    shutil.copytree(pristine, folder)
    return folder


# --- damaged chunks and manifests --------------------------------------------------------------


def test_damaged_chunks_are_named_in_a_warning_and_solved_again(filled, solves, reference):
    first, second, third = _chunks(filled)
    data = (filled / first).read_bytes()
    (filled / first).write_bytes(data[: len(data) // 2])  # truncated (a copy cut short)
    # a whole, readable chunk file with the wrong content (a botched copy): only the sha256
    # in the manifest tells
    (filled / second).write_bytes((filled / third).read_bytes())
    data = bytearray((filled / third).read_bytes())
    data[len(data) // 2] ^= 0xFF  # one flipped byte (bit rot), same size
    (filled / third).write_bytes(bytes(data))
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        resumed = _sweep(filled)
    messages = [str(w.message) for w in caught]
    assert len(messages) == 3, messages
    # each warning points at the user's line (here `_sweep` in this file), not at bladejax's
    assert all(w.filename == __file__ for w in caught), [w.filename for w in caught]
    for name, message in zip((first, second, third), messages):
        assert name in message and "damaged" in message and "solved again" in message, message
    assert solves["n"] == 3
    _assert_same(resumed, reference)
    assert sorted(_assert_intact(filled)) == [first, second, third]


def test_missing_chunk_is_named_in_a_warning_and_solved_again(filled, solves, reference):
    second = _chunks(filled)[1]
    (filled / second).unlink()
    with pytest.warns(UserWarning, match=f"{second}' is missing") as caught:
        resumed = _sweep(filled)
    assert len(caught) == 1 and solves["n"] == 1
    _assert_same(resumed, reference)
    assert second in _assert_intact(filled)


def test_chunk_written_just_before_a_kill_is_adopted(filled, solves, reference):
    # Killed between renaming a chunk into place and rewriting the manifest (milliseconds):
    # the chunk is whole but not listed. It is read back (CRC-32 of every array) and kept.
    manifest = _manifest(filled)
    last = _chunks(filled)[-1]
    del manifest["chunks"][last]
    (filled / "manifest.json").write_text(json.dumps(manifest))
    # and the temporary file of a write that a kill -9 cut short: removed by the next run
    (filled / f".{last}.4242.0badf00d.partial").write_bytes(b"PK\x03\x04 half")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        resumed = _sweep(filled)
    assert solves["n"] == 0
    _assert_same(resumed, reference)
    assert last in _assert_intact(filled)


@pytest.mark.parametrize("damage", ["{ truncated json", "[1, 2]", '{"fingerprint": 3}', ""],
                         ids=["truncated", "not-an-object", "wrong-types", "empty"])
def test_damaged_manifest_is_refused_naming_the_folder_and_the_way_out(filled, solves, damage):
    (filled / "manifest.json").write_text(damage)
    with pytest.raises(ValueError) as excinfo:
        _sweep(filled)
    message = str(excinfo.value)
    assert str(filled) in message and "manifest.json is damaged" in message, message
    assert "Delete the folder" in message and "recompute_stale=True" in message, message
    assert solves["n"] == 0
    assert len(_chunks(filled)) == N_CHUNKS  # nothing was deleted without being asked


def test_recompute_stale_recovers_a_damaged_manifest(filled, solves, reference):
    (filled / "manifest.json").write_text("{ truncated json")
    resumed = _sweep(filled, recompute_stale=True)
    assert solves["n"] == N_CHUNKS
    _assert_same(resumed, reference)
    assert len(_assert_intact(filled)) == N_CHUNKS


# --- a checkpoint written by other code (issue 10 point 3) ------------------------------------


@pytest.mark.parametrize("change", ["version", "source", "format-1"])
def test_checkpoint_of_other_code_is_not_reused(filled, solves, monkeypatch, change, reference):
    if change == "version":
        monkeypatch.setattr(_version, "__version__", "0.2.0")  # an upgrade
    elif change == "source":
        monkeypatch.setattr(_checkpoint, "_source_hash", lambda: "0" * 64)  # an edit to src/
    else:  # a folder written before manifests recorded the code
        manifest = _manifest(filled)
        (filled / "manifest.json").write_text(json.dumps(
            {"fingerprint": manifest["fingerprint"], "n_cases": manifest["n_cases"]}))
    with pytest.raises(ValueError) as excinfo:
        _sweep(filled)
    message = str(excinfo.value)
    assert str(filled) in message and "written by other code" in message, message
    if change == "version":
        assert "bladejax 0.1.0" in message and "this is bladejax 0.2.0" in message, message
    assert "Delete the folder" in message and "recompute_stale=True" in message, message
    assert solves["n"] == 0
    resumed = _sweep(filled, recompute_stale=True)
    assert solves["n"] == N_CHUNKS  # every case solved again by this code
    _assert_same(resumed, reference)
    assert _manifest(filled)["code"] == _checkpoint.code_identity()
    solves["n"] = 0
    _sweep(filled)  # and now the folder is this code's: reused as it is
    assert solves["n"] == 0


def test_a_different_study_is_still_refused_and_never_discarded(filled, solves):
    with pytest.raises(ValueError, match="holds a different study"):
        _sweep(filled, recompute_stale=True, detection_factor=2.0, seeds=[0, 4])
    assert solves["n"] == 0 and len(_chunks(filled)) == N_CHUNKS


# --- a full disk ---------------------------------------------------------------------------


def _disk_full_on(monkeypatch, fragment):
    """Writes to a temporary file whose name holds `fragment` put half their bytes on the disk,
    then fail as a full disk does."""
    real = _files._write

    def write(path, data):
        if fragment in path.name:
            with open(path, "wb") as f:
                f.write(data[: len(data) // 2])
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(path))
        real(path, data)

    monkeypatch.setattr(_files, "_write", write)


def test_disk_full_during_a_chunk_write(tmp_path, solves, monkeypatch, reference):
    folder = tmp_path / "ckpt"
    real = _files._write
    _disk_full_on(monkeypatch, "cases_00000002_00000004")  # the second chunk
    with pytest.raises(OSError) as excinfo:
        _sweep(folder)
    err = excinfo.value
    assert err.errno == errno.ENOSPC
    assert "disk is full" in str(err) and "cases_00000002_00000004.npz" in str(err), str(err)
    assert _chunks(folder) == ["cases_00000000_00000002.npz"]  # the first chunk is intact
    assert list(_assert_intact(folder)) == ["cases_00000000_00000002.npz"]
    monkeypatch.setattr(_files, "_write", real)  # space freed
    solves["n"] = 0
    resumed = _sweep(folder)
    assert solves["n"] == 2  # only the chunks not written before
    _assert_same(resumed, reference)


def test_disk_full_during_a_manifest_write_loses_no_chunk(tmp_path, solves, monkeypatch,
                                                         reference):
    folder = tmp_path / "ckpt"
    calls = {"n": 0}
    real = _files._write

    def write(path, data):  # the manifest rewrite after the second chunk fails
        if "manifest.json" in path.name:
            calls["n"] += 1
            if calls["n"] == 3:  # 1: opening the folder, 2: after chunk 1, 3: after chunk 2
                raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(path))
        real(path, data)

    monkeypatch.setattr(_files, "_write", write)
    with pytest.raises(OSError, match="disk is full"):
        _sweep(folder)
    assert len(_chunks(folder)) == 2 and len(_assert_intact(folder)) == 1
    monkeypatch.setattr(_files, "_write", real)
    solves["n"] = 0
    resumed = _sweep(folder)
    assert solves["n"] == 1  # the unlisted second chunk is whole: adopted, not solved again
    _assert_same(resumed, reference)


def test_disk_full_during_a_save_keeps_the_old_results(tmp_path, monkeypatch, reference):
    path = tmp_path / "results.nc"
    reference.save(path)
    good = path.read_bytes()

    def half_then_full(self, target, *args, **kwargs):
        with open(target, "wb") as f:
            f.write(good[: len(good) // 3])
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(target))

    real = xr.Dataset.to_netcdf
    monkeypatch.setattr(xr.Dataset, "to_netcdf", half_then_full)
    with pytest.raises(OSError) as excinfo:
        reference.save(path)
    assert excinfo.value.errno == errno.ENOSPC
    assert "disk is full" in str(excinfo.value) and str(path) in str(excinfo.value)
    monkeypatch.setattr(xr.Dataset, "to_netcdf", real)
    assert path.read_bytes() == good  # the results file is the good one, whole
    assert sorted(p.name for p in tmp_path.iterdir()) == ["results.nc"]  # no half file left
    _assert_same(bj.load(path), reference)


# --- folders that cannot be written --------------------------------------------------------


def test_unwritable_checkpoint_folder_is_refused_before_solving(tmp_path, solves, monkeypatch):
    # Tests run as root, where permission bits do not stop a write: a path under a regular
    # file cannot be a folder for anyone, and a read-only filesystem is injected.
    (tmp_path / "file").write_text("not a folder")
    with pytest.raises(OSError) as excinfo:
        _sweep(tmp_path / "file" / "ckpt")
    assert "checkpoint_dir" in str(excinfo.value) and "cannot be written" in str(excinfo.value)
    assert "nothing was solved" in str(excinfo.value)

    def read_only(path, data):
        raise OSError(errno.EROFS, os.strerror(errno.EROFS), str(path))

    monkeypatch.setattr(_files, "_write", read_only)
    with pytest.raises(OSError) as excinfo:
        _sweep(tmp_path / "ro")
    assert excinfo.value.errno == errno.EROFS and "checkpoint_dir" in str(excinfo.value)
    assert solves["n"] == 0


def test_unwritable_output_folder_is_refused_before_solving(tmp_path, solves, monkeypatch,
                                                            capsys):
    monkeypatch.setenv("XLA_FLAGS", os.environ.get("XLA_FLAGS", ""))  # main() sets it
    (tmp_path / "file").write_text("not a folder")
    out = tmp_path / "file" / "out"
    code = cli.main(["run", "--out", str(out), "--depths-mm", "1.3", "--locations-mm", "65",
                     "--no-progress", "--transient-periods", "6", "--window-periods", "2",
                     "--samples-per-period", "64"])
    err = capsys.readouterr().err
    assert code == 2 and "output folder" in err and "cannot be written" in err, err
    assert solves["n"] == 0


# --- SIGTERM and a second process on the same folder ---------------------------------------

_SLOW_SWEEP = """
import sys, time
import jax
jax.config.update("jax_enable_x64", True)
# The devices of the parent test process (conftest: one), so that the rerun in the test resumes
# the same study (the device count is part of its fingerprint) and the compilation comes from
# the session's persistent cache.
jax.config.update("jax_num_cpu_devices", 1)
from bladejax import cli
from bladejax._engine import _batch
real = _batch._chunk_features
def slow(*args):  # a chunk that takes a second more, so that the signal lands in chunk 2
    out = jax.block_until_ready(real(*args))
    time.sleep(1.0)
    return out
_batch._chunk_features = slow
sys.exit(cli.main(["sweep", sys.argv[1], "--out", sys.argv[2], "--no-progress"]))
"""


def test_sigterm_keeps_the_chunks_and_a_second_process_is_refused(tmp_path, solves,
                                                                   reference):
    ckpt, out = tmp_path / "ckpt", tmp_path / "out"
    config = tmp_path / "study.toml"
    config.write_text(
        "[sweep]\ndepths = [0.8e-3, 1.3e-3]\nlocations = [0.065]\nseeds = [0, 3]\n"
        f'chunk_size = 2\ncheckpoint_dir = "{ckpt.as_posix()}"\n'
        "[solve]\ntransient_periods = 6\nwindow_periods = 2\nsamples_per_period = 64\n")
    proc = subprocess.Popen([sys.executable, "-c", _SLOW_SWEEP, str(config), str(out)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 180
        while not _chunks(ckpt):
            assert proc.poll() is None, proc.communicate()
            assert time.monotonic() < deadline, "no chunk within 180 s"
            time.sleep(0.02)
        # A second process on the same folder while the first runs: refused, nothing written.
        with pytest.raises(BlockingIOError) as excinfo:
            _sweep(ckpt)
        message = str(excinfo.value)
        assert "in use by another bladejax run" in message and f"pid {proc.pid}" in message
        assert solves["n"] == 0
        proc.send_signal(signal.SIGTERM)
        stdout, stderr = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 128 + signal.SIGTERM, stderr
    assert "stopped by SIGTERM after" in stderr and "Run the same command again" in stderr
    done = _chunks(ckpt)
    assert 1 <= len(done) < N_CHUNKS, done  # stopped after the chunk in progress was written
    assert f"after {2 * len(done)} of 6 cases; the {len(done)} finished chunks" in stderr, stderr
    assert sorted(_assert_intact(ckpt)) == done
    assert not (out / "results.nc").exists()
    resumed = _sweep(ckpt)  # the lock went with the process; the rerun resumes
    assert solves["n"] == N_CHUNKS - len(done)
    _assert_same(resumed, reference)
