"""The batch engine: many cases of one disk in chunks of one jitted, vmapped solve.

A case is (crack depth, crack location, mistuning seed, cracked blade). Chunks have a fixed size
(the last one is padded with copies of its last case, then trimmed) so a sweep compiles once.
With a `checkpoint_dir`, every finished chunk is written to disk at once (`_checkpoint.py`: atomic
files, sha256 per chunk, the code's version and source hash, one run at a time, SIGTERM); a rerun
with the same arguments loads those chunks instead of solving them again, so an interrupted sweep
loses nothing it had computed, and a different chunk size or a resume gives the same numbers.

With several local devices (GPUs, or CPU cores exposed as host devices by
`XLA_FLAGS=--xla_force_host_platform_device_count=N`, which the command line sets) each chunk is
split evenly over them (`jax.shard_map`): each device runs the same vmapped solve on its share.
XLA compiles that program differently from the one-device program, so the numbers then agree
with a one-device run (and with `simulate`) to the solver's tolerance, not to the last bit; for
a given number of devices they still do not depend on the chunk size. The number of devices is
part of a checkpoint's fingerprint.
"""

import contextlib
import hashlib
import os

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ._checkpoint import Checkpoint
from ._disk import Crack, Disk, _host_bound
from ._dynamics import _assemble
from ._features import Features
from ._solve import SolveOptions, solve_features, solve_window, traced_disk, zero_state
from ._validate import boolean, folder, instance, integer, real_array


MIN_WIDTH = 2


def _chunk_features(disk, depths, locations, seeds, blades, y0, period, options,
                    measurement=None, keys=None, devices=None):
    """The features of a chunk of cases; the solves split over `devices` (a tuple) if more
    than one."""
    if devices is None or len(devices) == 1:
        return _vmapped_features(disk, depths, locations, seeds, blades, y0, period, options,
                                 measurement, keys)
    if measurement is None:
        return _sharded(disk, depths, locations, seeds, blades, y0, period, options,
                        tuple(devices), windows=False)
    # With a sensor model only the solves are split; the sensor then runs on one device as in
    # a one-device run (XLA's multi-device CPU program of the tip-timing least squares hangs).
    ys, status, steps = _sharded(disk, depths, locations, seeds, blades, y0, period, options,
                                 tuple(devices), windows=True)
    return _measured_features(*jax.device_put((ys, status, steps, keys), devices[0]),
                              measurement, period, options)


def _case_system(disk, depth, location, seed, blade):
    return _assemble(disk, Crack(blade=blade, depth=depth, location=location), seed)


@eqx.filter_jit
def _sharded(disk, depths, locations, seeds, blades, y0, period, options, devices, windows):
    """Features (or, if `windows`, the windows, status and steps) of the cases, the batch split
    evenly over `devices` by shard_map: each device runs the vmapped solve on its share."""
    from jax.sharding import Mesh, PartitionSpec

    def local(depths, locations, seeds, blades, y0):
        def one(depth, location, seed, blade):
            system = _case_system(disk, depth, location, seed, blade)
            solve = solve_window if windows else solve_features
            return solve(system, y0, period, options)

        return jax.vmap(one)(depths, locations, seeds, blades)

    per_case = PartitionSpec("cases")
    return jax.shard_map(local, mesh=Mesh(np.asarray(devices), ("cases",)),
                         in_specs=(per_case,) * 4 + (PartitionSpec(),), out_specs=per_case,
                         check_vma=False)(depths, locations, seeds, blades, y0)


@eqx.filter_jit
def _vmapped_features(disk, depths, locations, seeds, blades, y0, period, options, measurement,
                      keys):
    if measurement is None:
        def one(depth, location, seed, blade):
            system = _case_system(disk, depth, location, seed, blade)
            return solve_features(system, y0, period, options)

        return jax.vmap(one)(depths, locations, seeds, blades)

    def window(depth, location, seed, blade):
        return solve_window(_case_system(disk, depth, location, seed, blade), y0, period,
                            options)

    ys, status, steps = jax.vmap(window)(depths, locations, seeds, blades)
    return _measure(ys, status, steps, keys, measurement, period, options)


def _measure(ys, status, steps, keys, measurement, period, options):
    def measured(args):
        ys, status, steps, key = args
        # The sensor model sees the displacement windows before any feature is taken.
        return measurement.features(ys[:, 1], ys[:, 0], key, period=period, options=options,
                                    status=status, num_steps=steps)

    # One case at a time (a loop, not vmap): the sensor's reductions and least squares then
    # compile the same for every batch width, so a chunk size never changes the last bits.
    return jax.lax.map(measured, (ys, status, steps, keys))


_measured_features = eqx.filter_jit(_measure)


def _fingerprint(disk: Disk, cases: dict, options: SolveOptions, measurement=None,
                 measurement_seed: int = 0, n_devices: int = 1) -> str:
    """A hash of everything that determines the numbers (not of the chunk size)."""
    h = hashlib.sha256()
    if n_devices > 1:  # one device: the same hash as before multi-device runs existed
        h.update(f"devices={n_devices}".encode())
    h.update(repr(disk).encode())
    h.update(repr(options).encode())
    if measurement is not None:  # absent: the same hash as before measurements existed
        h.update(f"measurement={measurement!r};seed={int(measurement_seed)}".encode())
    h.update(str(jnp.result_type(float)).encode())
    for name in sorted(cases):
        h.update(name.encode())
        h.update(np.ascontiguousarray(cases[name]).tobytes())
    return h.hexdigest()


def _progress(total: int, enabled: bool):
    if not enabled:
        return None
    try:
        from tqdm.auto import tqdm
    except ImportError:  # progress is a convenience, never a failure
        return None
    return tqdm(total=total, unit="case", desc="bladejax", smoothing=0.0)


def run_cases(disk: Disk, *, depths, locations, seeds, blades, options: SolveOptions,
              chunk_size: int = 64, progress: bool = True,
              checkpoint_dir: str | os.PathLike | None = None, measurement=None,
              measurement_seed: int = 0, recompute_stale: bool = False) -> Features:
    """Solve a flat list of cases and return their Features with a leading case axis.

    **Arguments:**

    - `depths` (m, each in [0, H)), `locations` (m, each in [0, L]), `seeds` (integers ≥ 0),
      `blades` (integers in [0, N)): 1-D arrays (or lists) of one length, one entry a case.
    - `options`: SolveOptions. `chunk_size`: cases per vmapped solve (bounds memory); with
      several devices, best a multiple of their number (a chunk is padded to one).
    - `progress`: show a progress bar (cases done, time left).
    - `checkpoint_dir`: folder for finished chunks (resumable), or None. It must be writable
      (checked, with a probe file, before anything is solved); see `_checkpoint.py` for what
      survives a kill, a full disk, a damaged chunk and a second run on the same folder.
    - `measurement`: None (the features of the exact windows), or a sensor model applied to the
      windows inside the batched solve, before the features: an equinox Module (static, part of
      the fingerprint) with a method `features(blade, tenon, key, *, period, options, status,
      num_steps) -> Features` taking the blade and tenon windows (time, N) (m) and a PRNG key
      (see `bladejax.WhiteNoise`, `bladejax.TipTiming`). Its leaves may add leading axes.
    - `measurement_seed`: case i gets the key `fold_in(PRNGKey(measurement_seed), i)`, i its
      index in the flat case list: a chunk size or a resume does not change the noise.
    - `recompute_stale`: a `checkpoint_dir` written by other code (another bladejax version or
      source) is refused unless this is True; then its chunks are discarded and solved again.

    **Raises** TypeError/ValueError for bad input, OSError for a folder that cannot be written,
    `bladejax._checkpoint.Interrupted` after a SIGTERM (the finished chunks are kept).
    """
    instance("disk", disk, Disk, "a bladejax.Disk")
    instance("options", options, SolveOptions, "a bladejax.SolveOptions")
    cases = {
        "depth": real_array("depths", depths, "m", low=0.0, high=_host_bound(disk.thickness),
                            high_open=True, entry="Crack.depth"),
        "location": real_array("locations", locations, "m", low=0.0,
                               high=_host_bound(disk.length), entry="Crack.location"),
        "seed": real_array("seeds", seeds, low=0, integers=True),
        "blade": real_array("blades", blades, low=0, high=disk.n_blades, high_open=True,
                            integers=True, entry="Crack.blade")}
    n = len(cases["depth"])
    if any(len(v) != n for v in cases.values()):
        raise ValueError("depths, locations, seeds and blades must have one length; got "
                         + ", ".join(f"{len(v)} {k}s" for k, v in cases.items()) + ".")
    integer("chunk_size", chunk_size, low=1)
    boolean("progress", progress)
    checkpoint_dir = folder("checkpoint_dir", checkpoint_dir)
    if measurement is not None and not (isinstance(measurement, eqx.Module)
                                        and callable(getattr(measurement, "features", None))):
        raise TypeError(f"measurement = {measurement!r} ({type(measurement).__name__}) has the "
                        "wrong type: allowed None or an equinox Module with a `features` method "
                        "(e.g. bladejax.WhiteNoise, bladejax.TipTiming).")
    integer("measurement_seed", measurement_seed, low=0)
    boolean("recompute_stale", recompute_stale)
    dtype = jnp.result_type(float)
    chunk_size = int(min(chunk_size, max(n, 1)))

    store = None
    if checkpoint_dir is not None:
        # Before any solve: the folder is writable, not in use, and holds this study or nothing.
        store = Checkpoint(checkpoint_dir, _fingerprint(
            disk, cases, options, measurement, measurement_seed, len(jax.local_devices())), n,
            recompute_stale=recompute_stale)

    devices = tuple(jax.local_devices())
    # Every device gets the same share of at least MIN_WIDTH cases (padding the chunk if needed).
    width = max(chunk_size, MIN_WIDTH * len(devices))
    width = -(-width // len(devices)) * len(devices)
    y0 = jnp.asarray(zero_state(disk), dtype)
    period = float(disk.period)
    bar = _progress(n, progress)
    pieces = []
    fields = tuple(Features.__dataclass_fields__)
    with store if store is not None else contextlib.nullcontext():
        for start in range(0, n, chunk_size):
            stop = min(start + chunk_size, n)
            # Chunks are named by their case range; a resume with another chunk size recomputes.
            name = f"cases_{start:08d}_{stop:08d}.npz"
            saved = None if store is None else store.load(name, fields, stop - start)
            if saved is not None:
                piece = Features(**saved)
            else:
                # Pad with the last case to the fixed width (compile once). The width is at
                # least MIN_WIDTH: XLA compiles a batch of one differently (other reduction
                # order in the step-size controller), and batched results must not depend on
                # the batch.
                idx = np.arange(start, start + width).clip(max=stop - 1)
                args = (traced_disk(disk), jnp.asarray(cases["depth"][idx], dtype),
                        jnp.asarray(cases["location"][idx], dtype),
                        jnp.asarray(cases["seed"][idx]), jnp.asarray(cases["blade"][idx]), y0,
                        period, options)
                if measurement is not None:
                    root = jax.random.PRNGKey(int(measurement_seed))
                    keys = jax.vmap(lambda i: jax.random.fold_in(root, i))(
                        jnp.asarray(idx, dtype=jnp.uint32))
                else:
                    keys = None
                out = _chunk_features(*args, measurement, keys, devices)
                piece = jax.tree.map(lambda a: np.asarray(a)[: stop - start], out)
                if store is not None:
                    store.save(name, {k: getattr(piece, k) for k in fields})
            pieces.append(piece)
            if bar is not None:
                bar.update(stop - start)
            if store is not None:
                store.stop_if_asked(stop, n)
    if bar is not None:
        bar.close()
    return jax.tree.map(lambda *xs: np.concatenate(xs, axis=0), *pieces)
