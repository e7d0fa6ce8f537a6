"""Chunks as Dask tasks (_executor.py): same numbers as in process, a killed worker costs only
its chunk, a wrong scheduler address fails fast."""

import os
import signal
import subprocess
import sys
import threading
import time

import numpy as np
import pytest

import distributed  # noqa: E402,F401  (a dev dependency: missing is a failure, not a skip)

import bladejax as bj  # noqa: E402
local_cluster = bj.local_cluster

# The sizes and chunk of test_sweep.py (the suite compiles that program once); 12 cases make
# 3 chunks of 4.
SMALL = dict(transient_periods=6, window_periods=2, samples_per_period=64)
SWEEP = dict(depths=[0.8e-3, 1.3e-3], locations=[0.065], seeds=[0, 3, 5, 7], **SMALL)
FIELDS = ("amplitude", "harmonics", "spectrum", "tenon_harmonics", "num_steps", "status")
DISK = bj.Disk()


def _run(executor, folder=None):
    """The run of these tests: chunks of 4, quiet, on `executor`, kept in `folder`."""
    return bj.Run(chunk_size=4, progress=False, executor=executor,
                  checkpoint=None if folder is None else bj.Checkpoint(folder))


def _same(a, b):
    for k in FIELDS:
        np.testing.assert_array_equal(np.asarray(getattr(a, k)), np.asarray(getattr(b, k)),
                                      err_msg=k)
        np.testing.assert_array_equal(np.asarray(getattr(a.reference, k)),
                                      np.asarray(getattr(b.reference, k)), err_msg=k)


@pytest.fixture(scope="module")
def cluster():
    client = local_cluster(2, devices_per_worker=1)
    yield client
    cluster = client.cluster
    client.close()
    cluster.close()


@pytest.fixture(scope="module")
def in_process():
    # this process has 1 device (conftest)
    return bj.sweep(DISK, run=_run(bj.LocalDevices(1)), **SWEEP)


def _chunk_files(folder):
    # Finished chunks only (a killed worker may leave its cases_….<pid>.partial.npz behind).
    return {p.name: (p.stat().st_ino, p.stat().st_mtime_ns)
            for p in folder.glob("cases_*[0-9].npz")}


def test_local_cluster_gives_the_in_process_numbers_and_survives_a_killed_worker(
        tmp_path, cluster, in_process):
    # Kill a worker while it solves a chunk: the study's numbers are still the in-process
    # ones (the cluster gives them, and loses nothing of the killed worker's).
    folder = tmp_path / "b"
    out = {}
    thread = threading.Thread(target=lambda: out.setdefault("r", bj.sweep(
        DISK, run=_run(bj.DaskExecutor(cluster), folder), **SWEEP)))
    pids = cluster.run(os.getpid)
    thread.start()
    killed = None
    deadline = time.monotonic() + 300
    while killed is None and thread.is_alive() and time.monotonic() < deadline:
        busy = [w for w, keys in cluster.processing().items() if keys]
        if busy:
            before = _chunk_files(folder)
            killed = busy[0]
            os.kill(pids[killed], signal.SIGKILL)
        time.sleep(0.02)
    thread.join(timeout=300)
    assert killed is not None and "r" in out
    _same(out["r"], in_process)  # nothing lost, nothing counted twice
    after = _chunk_files(folder)
    assert len(after) == 3
    # The chunks finished before the kill were not solved again.
    assert all(after[name] == stamp for name, stamp in before.items())

    # A client that stops resumes from the files: one chunk gone, only it is solved again.
    gone = sorted(after)[1]
    (folder / gone).unlink()
    _same(bj.sweep(DISK, run=_run(bj.DaskExecutor(cluster), folder), **SWEEP), in_process)
    again = _chunk_files(folder)
    assert {k: v for k, v in again.items() if k != gone} == {
        k: v for k, v in after.items() if k != gone}


def _affinity():
    return sorted(os.sched_getaffinity(0))


@pytest.mark.skipif(len(os.sched_getaffinity(0)) < 2, reason="needs 2 cores to share out")
def test_local_cluster_workers_compute_on_cores_of_their_own(cluster):
    # Also after the kill above: the nanny's restarted worker is pinned by the plugin again.
    cores = list(cluster.run(_affinity).values())
    assert len(cores) == 2 and all(len(c) == 1 for c in cores)
    assert set(cores[0]).isdisjoint(cores[1])
    assert set(cores[0]) | set(cores[1]) <= set(_affinity())


def test_worker_cores_are_disjoint_blocks_that_wrap_round():
    from bladejax._engine._executor import worker_cores

    cores = sorted(os.sched_getaffinity(0))
    n = len(cores)
    blocks = [worker_cores(i, 1) for i in range(n)]
    assert sorted(c for b in blocks for c in b) == cores  # each core once
    assert worker_cores(n, 1) == worker_cores(0, 1)  # more workers than cores: shared
    assert worker_cores(0, n + 3) == cores  # never more cores than there are


def test_wrong_scheduler_address_fails_within_seconds(monkeypatch):
    # The connect timeout at 1 s instead of its 5 s (the mechanism, not the number: the slow
    # test below checks the message of the real one through the command line).
    from bladejax._engine import _executor

    monkeypatch.setattr(_executor, "CONNECT_TIMEOUT_S", 1.0)
    start = time.monotonic()
    with pytest.raises(ValueError,
                       match="DaskExecutor.scheduler = 'tcp://127.0.0.1:9': no Dask scheduler "
                             "answered within 1 s"):
        bj.sweep(DISK, run=_run(bj.DaskExecutor("tcp://127.0.0.1:9")), **SWEEP)
    assert time.monotonic() - start < 15


@pytest.mark.slow  # a fresh interpreter (10-70 s here); the message is checked above
def test_cli_wrong_scheduler_is_a_clear_error(tmp_path):
    config = tmp_path / "s.toml"
    config.write_text("[sweep]\ndepths = [1e-3]\nlocations = [0.065]\n")
    proc = subprocess.run([sys.executable, "-m", "bladejax.cli", "sweep", str(config),
                           "--scheduler", "tcp://127.0.0.1:9", "--out", str(tmp_path / "o")],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2, proc.stderr
    assert "no Dask scheduler answered within 5 s" in proc.stderr


def test_a_worker_writes_its_chunk_through_the_checkpoints_one_writer(tmp_path, monkeypatch):
    """`_executor._chunk_task` (what a Dask worker runs) writes its chunk file by the one
    atomic writer (`_files`: a temporary name no `cases_*.npz` glob matches, then a rename),
    and the client's store adopts that file whole. A stand-in job, no solve."""
    from bladejax import _files
    from bladejax._engine import _checkpoint, _executor

    piece = bj.Features(**{k: np.arange(2.0 * (i + 1)).reshape(2, -1)
                           for i, k in enumerate(bj.Features.__dataclass_fields__)})
    written, write = [], _files._write

    def recording(path, data):
        written.append(path.name)
        write(path, data)

    monkeypatch.setattr(_files, "_write", recording)
    name = _checkpoint.chunk_name(0, 2)
    with _checkpoint.CheckpointStore(tmp_path, "f" * 64, 2) as store:
        written.clear()  # the manifest's first write
        got = _executor._chunk_task(lambda chunk, devices: piece, {"n": 2}, 1, True,
                                    str(tmp_path / name))
        assert got is piece
        assert len(written) == 1, written
        assert written[0].startswith(f".{name}.") and written[0].endswith(".partial")
        assert sorted(p.name for p in tmp_path.glob("cases_*.npz")) == [name]
        loaded = store.load(name, tuple(bj.Features.__dataclass_fields__), 2)  # adopted whole
    for k in bj.Features.__dataclass_fields__:
        np.testing.assert_array_equal(loaded[k], getattr(piece, k))
