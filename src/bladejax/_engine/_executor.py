"""Chunks of a study as Dask tasks, on worker processes of one machine or of a cluster.

A study's chunks are independent: each is one call of the same jitted chunk solve. Here they
become Dask tasks (`map_chunks`): the client submits the chunks that have no checkpoint yet,
workers solve them (and, with a checkpoint folder they share, write each chunk's file
atomically), and the client puts the pieces back in case order. A worker that dies takes only
its running chunk with it: the scheduler gives that task to another worker (up to
`distributed.scheduler.allowed-failures` deaths per task). A client that dies loses nothing that
is on disk: the same call again loads the finished chunks and submits the others.

This module knows nothing of the physics: it is given the task function and its arguments.
Dask is an optional dependency (`pip install "bladejax[dask]"`).
"""

import os
from collections.abc import Callable, Iterator
from pathlib import Path

from ._checkpoint import chunk_name, write_chunk
from ._devices import local_cores

CONNECT_TIMEOUT_S = 5.0

try:
    from distributed import WorkerPlugin as _WorkerPlugin
except ImportError:  # Dask is optional; _distributed() says how to get it
    _WorkerPlugin = object


class WorkerDevices(_WorkerPlugin):
    """Give each worker's jax CPU backend `n` devices, before its first task starts it, and,
    with `pin`, its own `n` cores of this machine.

    Not an environment variable (XLA_FLAGS): a spawned worker imports the client's main module
    (and so, often, bladejax, which picks every core) before the nanny applies its environment,
    and the config bladejax sets wins over the flag. A plugin also configures the workers a
    nanny restarts after a crash.

    Why pin: XLA's CPU runtime keeps threads besides the one that computes, and a 1-device
    process measured 1.5 cores of CPU time for 1.05 cores' worth of speed (bench_scale, 2-core
    machine). Two such workers on two cores took each other's time: every chunk 1.45x slower
    than alone. Pinned to disjoint cores, a worker's extra threads wait on its own core.
    `pin` needs the worker's name to be its index 0, 1, ... (as in a LocalCluster).
    """

    name = "bladejax-devices"

    def __init__(self, n: int, pin: bool = False):
        self.n = int(n)
        self.pin = bool(pin)

    def setup(self, worker):
        from ._devices import set_cpu_device_count

        if self.pin and hasattr(os, "sched_setaffinity"):
            pin_process(worker_cores(int(worker.name), self.n))
        set_cpu_device_count(self.n)  # a restarted worker whose backend runs keeps its count


def worker_cores(index: int, n: int) -> list[int]:
    """Worker `index`'s `n` cores out of this process's cores: disjoint blocks in order,
    wrapping round when there are more workers than blocks."""
    cores = sorted(os.sched_getaffinity(0))
    start = (index * n) % len(cores)
    return [cores[(start + i) % len(cores)] for i in range(min(n, len(cores)))]


def pin_process(cores: list[int]) -> None:
    """Every thread of this process, and so every thread it starts later, on `cores`."""
    for tid in os.listdir("/proc/self/task"):
        try:
            os.sched_setaffinity(int(tid), cores)
        except (ProcessLookupError, PermissionError):  # a thread that ended meanwhile
            pass


def _distributed():
    try:
        import distributed
    except ImportError as err:
        raise ImportError("DaskExecutor needs Dask: pip install \"bladejax[dask]\" "
                          "(dask[distributed]).") from err
    return distributed


def connect(executor) -> tuple[object, bool]:
    """(client, owned) for `executor`: a `dask.distributed.Client` (used as is), or a
    scheduler address such as "tcp://host:8786" (a new client, `owned`: close it after)."""
    distributed = _distributed()
    if isinstance(executor, distributed.Client):
        return executor, False
    if isinstance(executor, (str, os.PathLike)):
        address = str(executor)
        try:
            return distributed.Client(address, timeout=CONNECT_TIMEOUT_S,
                                      set_as_default=False), True
        except (OSError, TimeoutError, ValueError) as err:
            raise ValueError(
                f"DaskExecutor.scheduler = {address!r}: no Dask scheduler answered within "
                f"{CONNECT_TIMEOUT_S:g} s ({type(err).__name__}: {err}). Allowed: the address of "
                "a running scheduler, e.g. 'tcp://10.0.0.5:8786' (printed by `dask scheduler`), "
                "or a dask.distributed.Client.") from None
    raise ValueError(f"DaskExecutor.scheduler = {executor!r} is not allowed: a "
                     "dask.distributed.Client or a scheduler address string such as "
                     "'tcp://host:8786'.")


def _local_device_count() -> int:
    import jax

    return len(jax.local_devices())


def devices_per_worker(client, requested: int | None) -> int:
    """How many local devices each worker splits a chunk over: `requested`, or, if None, the
    count every connected worker has (they must agree: the count changes the last bits)."""
    counts = client.run(_local_device_count)  # {worker address: count}
    if not counts:
        raise ValueError("the Dask cluster has no workers; start some (e.g. `dask worker "
                         "ADDRESS`) or use --workers N for a local cluster.")
    if requested is not None:
        fewest = min(counts.values())
        if not 1 <= requested <= fewest:
            raise ValueError(f"DaskExecutor.devices_per_worker = {requested} is out of range for "
                             "this cluster: allowed "
                             f"1 to {fewest} (the fewest local devices of a worker).")
        return int(requested)
    if len(set(counts.values())) > 1:
        raise ValueError(f"the workers have different numbers of local devices ({counts}); "
                         "pass DaskExecutor(..., devices_per_worker=N) so every chunk is solved "
                         "the same way.")
    return next(iter(counts.values()))


def map_chunks(client, fn: Callable, tasks: dict) -> Iterator:
    """Submit `fn(*args)` for every `tasks[key] = args` and yield (key, result) as each ends.

    Keys name the tasks on the scheduler (a chunk resubmitted by a resumed client is the same
    task). The caller's loop shows progress and saves as results come.
    """
    distributed = _distributed()
    futures = {client.submit(fn, *args, key=key, pure=False): key for key, args in tasks.items()}
    try:
        for future in distributed.as_completed(list(futures), loop=client.loop):
            key = futures[future]
            result = future.result()  # a task's own error is raised here, with its traceback
            yield key, result
            future.release()
    finally:
        client.cancel(list(futures))


def _chunk_task(job: Callable, chunk: dict, n_devices: int, x64: bool, path: str | None):
    """One chunk on a Dask worker: `job(chunk, devices=...)` (the same solve as in process) on
    `n_devices` of its local devices; writes the chunk's file (if `path`) by the checkpoint's
    one writer, `_checkpoint.write_chunk`, before returning the Features.

    `x64` is the client's `jax_enable_x64` (a worker process starts with jax's default,
    float32): the chunk is solved inside `jax.enable_x64(x64)`, jax's public scoped setting,
    so the worker's own global configuration is left as it was, for this and any other task."""
    import jax

    from ._devices import resolve_devices

    with jax.enable_x64(x64):
        piece = job(chunk, devices=resolve_devices(n_devices))
    if path is not None:
        write_chunk(path, {k: getattr(piece, k) for k in piece.__dataclass_fields__})
    return piece


def solve_chunks(client, job: Callable, pending: dict, n_devices: int, *, tag: str,
                 folder: Path | None) -> Iterator:
    """`DaskExecutor.solve`: each pending chunk `{start: chunk}` a task named
    `bladejax-<tag>-<start>-<stop>` (a resumed client resubmits the same task); yields
    `(start, Features)` as each ends. Workers write their chunk files into `folder` too, so a
    killed client resumes from them (the checkpoint adopts a whole chunk its manifest does
    not list yet)."""
    import jax.numpy as jnp

    x64 = jnp.result_type(float) == jnp.float64  # the client's precision, for every worker
    tasks, starts = {}, {}
    for start, chunk in pending.items():
        stop = start + chunk["n"]
        key = f"bladejax-{tag}-{start}-{stop}"
        path = None if folder is None else str(Path(folder) / chunk_name(start, stop))
        tasks[key] = (job, chunk, n_devices, x64, path)
        starts[key] = start
    for key, piece in map_chunks(client, _chunk_task, tasks):
        yield starts[key], piece


def local_cluster(n_workers: int, devices_per_worker: int | None = None):
    """A `Client` of a `LocalCluster` of `n_workers` worker processes on this machine.

    Each worker is one process (spawned, not forked: a forked jax runtime deadlocks) with one
    task thread, and an XLA CPU backend of `devices_per_worker` devices (default: its share of
    the cores, at least 1), pinned to that many cores of its own, so the workers together use
    every core once.
    """
    distributed = _distributed()
    import dask

    if isinstance(n_workers, bool) or not isinstance(n_workers, int) or n_workers < 1:
        raise ValueError(f"workers = {n_workers!r} is out of range: allowed integers >= 1.")
    k = devices_per_worker or max(1, local_cores() // n_workers)
    with dask.config.set({"distributed.worker.multiprocessing-method": "spawn"}):
        cluster = distributed.LocalCluster(n_workers=n_workers, threads_per_worker=1,
                                           processes=True, dashboard_address=None)
    client = distributed.Client(cluster, set_as_default=False)
    # Before anything runs on the workers (their jax backends have not started): k devices.
    client.register_plugin(WorkerDevices(k, pin=True))
    return client
