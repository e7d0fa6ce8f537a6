"""How a study runs, as objects: where its chunks are solved (an executor), where they are
kept (a checkpoint), and the `Run` that holds both with the chunk size and the progress bar.

`run_cases`, `sweep`, `montecarlo` and `crack_surrogate` take one `run=Run(...)`; `simulate`
(one case: no chunks, no checkpoint) takes the executor alone, `executor=LocalDevices(n)`.

An executor answers two questions for the engine (`_batch.run_cases`): how many devices a chunk
is split over (`connect`: this part of the numbers is in a checkpoint's fingerprint), and how
the pending chunks are solved (`solve`: yields each chunk's Features as it finishes, the chunk
files written through the checkpoint's one writer, `_checkpoint.write_chunk`). Everything
else (saving, progress, SIGTERM) is the engine's one loop, the same for every executor.

`LocalDevices` solves in this process; `DaskExecutor` submits each chunk as a task to Dask
workers (`_executor.py`, imported only when used: Dask is optional and slow to import).
"""

import abc
import contextlib
import functools
import inspect
import os
import sys
from collections.abc import Callable, Iterator
from pathlib import Path

import equinox as eqx

from ._devices import resolve_devices
from .._validate import boolean, folder, instance, integer


class AbstractExecutor(eqx.Module):
    """Where the chunks of a study are solved. Final kinds: `LocalDevices` (this process, the
    default) and `DaskExecutor` (tasks on Dask workers)."""

    @abc.abstractmethod
    def connect(self) -> contextlib.AbstractContextManager:
        """A context manager that yields `(handle, n_devices)`: what `solve` needs (local
        devices, a Dask client) and the number of devices each chunk is split over; whatever
        it opened (a client it created) is closed on exit."""

    @abc.abstractmethod
    def solve(self, handle, job: Callable, pending: dict, *, tag: str,
              folder: Path | None) -> Iterator:
        """Solve the `pending` chunks (`{start: chunk}`, chunks as `_batch._chunk_cases`
        makes them) by `job(chunk, devices=...)` and yield `(start, Features)` as each ends.
        With a `folder` (the checkpoint's), the worker that solved a chunk writes its file
        there by `_checkpoint.write_chunk` before handing it back (a killed client resumes
        from it). `tag` names the study (the first hex digits of its fingerprint)."""


class LocalDevices(AbstractExecutor):
    """The chunks solved in this process, each split evenly over `devices` local jax devices
    (`jax.shard_map`).

    **Arguments:** `devices`: None (every local device: bladejax exposes each CPU core as one
    when it is imported before jax starts, `_devices.py`), or a count n ≥ 1 (the first n;
    at most the local devices, checked when the study starts). The numbers depend on the
    count (XLA compiles a split program differently), never on the chunk size.
    """

    devices: int | None = eqx.field(default=None, static=True)

    def __check_init__(self):
        if self.devices is not None:
            integer("LocalDevices.devices", self.devices, low=1,
                    why="None is every local device")

    def connect(self):
        devices = resolve_devices(self.devices)
        return contextlib.nullcontext((devices, len(devices)))

    def solve(self, handle, job, pending, *, tag, folder):
        for start, chunk in pending.items():
            yield start, job(chunk, devices=handle)


def _is_client(value) -> bool:
    # A distributed.Client can exist only once `distributed` is imported: look it up there
    # instead of importing Dask (optional, and seconds to import) to refuse a wrong value.
    distributed = sys.modules.get("distributed")
    return distributed is not None and isinstance(value, distributed.Client)


class DaskExecutor(AbstractExecutor):
    """The chunks as tasks on the workers of a Dask cluster (`pip install "bladejax[dask]"`);
    the numbers are those of `LocalDevices` with as many devices (`_executor.py`).

    **Arguments:**

    - `scheduler`: the address of a running scheduler ("tcp://host:8786": a client is opened
      for the study and closed after it), or a `distributed.Client` (used as is), such as
      `bladejax.local_cluster(n_workers)`'s.
    - `devices_per_worker`: the devices each worker splits a chunk over: None (the count
      every worker has; they must agree), or n ≥ 1 (at most the fewest of a worker).

    With a checkpoint, its folder must be one every worker can write (a shared file system).
    """

    scheduler: object
    devices_per_worker: int | None = eqx.field(default=None, static=True)

    def __check_init__(self):
        if not (isinstance(self.scheduler, (str, os.PathLike)) or _is_client(self.scheduler)):
            instance("DaskExecutor.scheduler", self.scheduler, (),
                     "a scheduler address such as 'tcp://host:8786' or a "
                     "distributed.Client (e.g. bladejax.local_cluster(n_workers))")
        if isinstance(self.scheduler, str) and not self.scheduler.strip():
            raise ValueError("DaskExecutor.scheduler = '' is empty: allowed a scheduler address "
                             "such as 'tcp://host:8786' or a distributed.Client.")
        if self.devices_per_worker is not None:
            integer("DaskExecutor.devices_per_worker", self.devices_per_worker, low=1,
                    why="None is the count every worker has")

    @contextlib.contextmanager
    def connect(self):
        from ._executor import connect, devices_per_worker

        client, owned = connect(self.scheduler)
        try:
            n = devices_per_worker(client, self.devices_per_worker)
            yield (client, n), n
        finally:
            if owned:
                client.close()

    def solve(self, handle, job, pending, *, tag, folder):
        from ._executor import solve_chunks

        client, n_devices = handle
        yield from solve_chunks(client, job, pending, n_devices, tag=tag, folder=folder)


class Checkpoint(eqx.Module):
    """A checkpoint folder for a study's finished chunks: a rerun of the same study loads them
    instead of solving them again (`_checkpoint.py`: atomic files, a sha256 per chunk, the
    code's identity, one run at a time, SIGTERM).

    **Arguments:**

    - `folder`: the folder (str or os.PathLike), created if needed and proven writable before
      anything is solved. A `{fingerprint}` in it is replaced by the first 16 hex digits of
      the study's fingerprint: one folder per study under one root.
    - `recompute_stale`: a folder written by other code (another bladejax version or source),
      or with a damaged manifest, is refused unless this is True; then its chunks are
      discarded and solved again.
    """

    folder: str | os.PathLike = eqx.field(static=True)
    recompute_stale: bool = eqx.field(default=False, static=True)

    def __check_init__(self):
        if folder("Checkpoint.folder", self.folder) is None:
            raise TypeError("Checkpoint.folder = None has the wrong type: allowed a folder path "
                            "(str or os.PathLike); for no checkpoint, pass Run(checkpoint=None).")
        boolean("Checkpoint.recompute_stale", self.recompute_stale)

    def within(self, name: str) -> "Checkpoint":
        """The same checkpoint for the sub-folder `name` (a study of several runs, e.g. a
        warm-started sweep's references and cracked cases)."""
        return Checkpoint(Path(self.folder) / name, self.recompute_stale)


class Run(eqx.Module):
    """How a study runs: its chunks, where they are solved and kept, and what it shows.

    **Arguments:**

    - `chunk_size`: cases per vmapped solve, an integer ≥ 1 (bounds memory; with several
      devices best a multiple of their number: a chunk is padded to one).
    - `progress`: show a progress bar (cases done, time left).
    - `executor`: where the chunks are solved: `LocalDevices()` (this process, every local
      device; the default) or `LocalDevices(n)`, or a `DaskExecutor`.
    - `checkpoint`: None, or a `Checkpoint`: every finished chunk is kept there, and a rerun
      resumes from it.
    """

    chunk_size: int = eqx.field(default=64, static=True)
    progress: bool = eqx.field(default=True, static=True)
    executor: AbstractExecutor = LocalDevices()
    checkpoint: Checkpoint | None = eqx.field(default=None, static=True)

    def __check_init__(self):
        integer("Run.chunk_size", self.chunk_size, low=1)
        boolean("Run.progress", self.progress)
        instance("Run.executor", self.executor, AbstractExecutor,
                 "a bladejax.LocalDevices or bladejax.DaskExecutor")
        if self.checkpoint is not None:
            instance("Run.checkpoint", self.checkpoint, Checkpoint,
                     "None or a bladejax.Checkpoint(folder)")


def as_run(run) -> Run:
    """The `run=` argument of an entry point: None is `Run()`."""
    return Run() if run is None else instance("run", run, Run, "None or a bladejax.Run")


# The keywords the entry points took before `Run`, and what replaces each (`{v}` the value).
_REMOVED = {
    "chunk_size": "run=bj.Run(chunk_size={v})",
    "progress": "run=bj.Run(progress={v})",
    "checkpoint_dir": "run=bj.Run(checkpoint=bj.Checkpoint({v}))",
    "recompute_stale": "run=bj.Run(checkpoint=bj.Checkpoint(folder, recompute_stale={v}))",
    "devices": "run=bj.Run(executor=bj.LocalDevices({v}))",
    "executor": "run=bj.Run(executor=bj.DaskExecutor({v}))",
}
# An entry point without `run=` (simulate: one case) takes the executor itself.
_REMOVED_EXECUTOR_ONLY = {"devices": "executor=bj.LocalDevices({v})"}


def refuses_removed_keywords(fn: Callable) -> Callable:
    """Wrap an entry point so that a keyword `Run` replaced (`chunk_size=`, `devices=`, ...)
    is refused with a TypeError naming its replacement, instead of reaching `**solve` (where
    it would read as an unknown solver option) or Python's bare "unexpected keyword"."""
    params = inspect.signature(fn).parameters
    replaced = {k: v for k, v in _REMOVED.items() if k not in params}
    if "run" not in params:
        replaced = {k: v for k, v in _REMOVED_EXECUTOR_ONLY.items() if k not in params}

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        for name in kwargs.keys() & replaced.keys():
            raise TypeError(
                f"{fn.__name__}({name}=...) was removed: pass "
                f"{replaced[name].format(v=repr(kwargs[name]))} (how a study runs is one "
                "bladejax.Run object).")
        return fn(*args, **kwargs)

    return wrapper
