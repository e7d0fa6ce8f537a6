"""The batch engine: many cases of one disk in chunks of one jitted, vmapped solve.

A case is (crack depth, crack location, mistuning seed, cracked blade). Chunks have a fixed size
(the last one is padded with copies of its last case, then trimmed) so a sweep compiles once.
With a checkpoint (`Run(checkpoint=Checkpoint(folder))`), every finished chunk is written to disk at once (`_checkpoint.py`: atomic
files, sha256 per chunk, the code's version and source hash, one run at a time, SIGTERM); a rerun
with the same arguments loads those chunks instead of solving them again, so an interrupted sweep
loses nothing it had computed, and a different chunk size or a resume gives the same numbers.

With several local devices (GPUs, or CPU cores exposed as host devices: `import bladejax` does
it before jax starts, see `_devices.py`; or `XLA_FLAGS=--xla_force_host_platform_device_count=N`)
each chunk is split evenly over them (`Run(executor=LocalDevices(n))`, `_run.py`) (`jax.shard_map`): each device runs the same vmapped solve
on its share. XLA compiles that program differently from the one-device program, so the numbers
then agree with a one-device run to the solver's tolerance, not to the last bit; for a given
number of devices they do not depend on the chunk size, and `simulate` (`solve_case`: the same
program on the same devices) gives each case's numbers to the last bit. The number of devices
is part of a checkpoint's fingerprint.

How a chunk's windows become Features is an object (`ExactMeasurement` for `measurement=None`,
or an `AbstractMeasurement` such as the sensor panel), so there is one chunk program for both;
it is kept once per machine (`_exported.py`), so a new process loads it instead of tracing it.
"""

import abc
import contextlib
import functools
import hashlib

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ._checkpoint import CheckpointStore, chunk_name, keyed_folder
from .._model._disk import Crack, Disk, _host_bound, one_disk
from .._model._dynamics import _assemble
from ._devices import resolve_devices
from ._exported import call, static_text
from ._run import Run, as_run, refuses_removed_keywords
from .._solvers._features import (SOLVE_FIELDS, Features, claimed_only, solve_report,
                                 window_features)
from ._solve import SolveOptions, check_memory, solve_window, traced_disk, zero_state
from .._validate import (SEED_HIGH, SEED_WHY, float64_solve, instance, real, real_array,
                        seed as check_seed)


MIN_WIDTH = 2


FIELDS = tuple(Features.__dataclass_fields__)


class _AbstractReading(eqx.Module):
    """How the solved windows of a chunk become its Features: one part inside the vmapped solve
    (each case, on every device the chunk is split over), one after it (the whole chunk, on one
    device). Its two kinds are final `ExactMeasurement` (`run_cases(measurement=None)`) and the
    subclasses of `AbstractMeasurement`; the chunk program (`_chunk_features`) is the same for
    both. Static (hashable): part of the program and of a checkpoint's fingerprint."""

    @abc.abstractmethod
    def kept(self, window, *, options) -> tuple:
        """What one case's solve keeps (a tuple of arrays) from its `_steady.Window` (the
        window `ys` (time, 2, N) (m), status, steps, end state, certificate); inside the
        vmapped solve."""

    @abc.abstractmethod
    def chunk_features(self, kept: tuple, index, seed, *, period, options) -> Features:
        """The Features of a chunk from what its cases kept (leading case axis), `index` their
        indices in the flat case list and `seed` the measurement seed (PRNG keys)."""

    @abc.abstractmethod
    def fingerprint_text(self, measurement_seed: int) -> str:
        """What this reading adds to a checkpoint's fingerprint."""

    def passed_on(self, kept: tuple) -> tuple:
        """What the chunk program returns beside the Features, from what its cases kept
        (leading case axis): nothing, but for `simulate`'s window (`WindowReading`)."""
        return ()


class ExactMeasurement(_AbstractReading):
    """The features of the exact windows (what `measurement=None` means), taken inside the
    vmapped solve, so that a sweep gives what `simulate` gives, to the last bit."""

    def kept(self, window, *, options):
        features = window_features(window.ys[:, 1], window.ys[:, 0], options.window_periods,
                                   solve_report(window))
        return tuple(getattr(features, k) for k in FIELDS)

    def chunk_features(self, kept, index, seed, *, period, options):
        return Features(*kept)

    def fingerprint_text(self, measurement_seed):
        return "measurement=exact"  # no noise: the measurement seed changes nothing


class WindowReading(ExactMeasurement):
    """The exact windows' features and the windows themselves, (time, 2, N) (m) per case:
    `simulate`'s reading. Its program is a sweep's with one more output, so one case alone
    gives, to the last bit, what it gives inside a sweep on the same number of devices."""

    def kept(self, window, *, options):
        return super().kept(window, options=options) + (window.ys,)

    def chunk_features(self, kept, index, seed, *, period, options):
        return Features(*kept[:len(FIELDS)])

    def passed_on(self, kept):
        return tuple(kept[len(FIELDS):])


class AbstractMeasurement(_AbstractReading):
    """How each solved window is read before its features are taken (`run_cases(measurement=
    ...)`; None there: `ExactMeasurement`, the features of the exact windows).

    A measurement is static (hashable: part of a checkpoint's fingerprint); `features` is
    traced, one case at a time (`chunk_features`), so a chunk size never changes its bits. Its
    leaves may add leading axes. `SensorPanel` is the Monte Carlo studies' one.
    """

    @abc.abstractmethod
    def features(self, blade, tenon, key, *, period, options, report) -> Features:
        """The Features of the blade and tenon windows (time, N) (m), read with the PRNG `key`;
        `report` the solve's fields (`_features.solve_report`: status, steps, certificate)."""
        raise NotImplementedError

    def kept(self, window, *, options):
        # The windows: the sensors read them after the solve.
        return (window.ys, *(getattr(window, k) for k in SOLVE_FIELDS))

    def chunk_features(self, kept, index, seed, *, period, options):
        # Case i's key is fold_in(PRNGKey(seed), i): a chunk size or a resume keeps the noise.
        root = jax.random.PRNGKey(seed)
        keys = jax.vmap(lambda i: jax.random.fold_in(root, i))(index)

        def measured(args):
            ys, *report, key = args
            # The sensor model sees the displacement windows before any feature is taken.
            return self.features(ys[:, 1], ys[:, 0], key, period=period, options=options,
                                 report=dict(zip(SOLVE_FIELDS, report)))

        # One case at a time (a loop, not vmap): the sensor's reductions and least squares
        # then compile the same for every batch width, so a chunk size never changes the bits.
        return jax.lax.map(measured, (*kept, keys))

    def fingerprint_text(self, measurement_seed):
        return f"measurement={self!r};seed={int(measurement_seed)}"


def _reading(measurement) -> _AbstractReading:
    """The reading of `run_cases(measurement=...)`: None is the exact windows' features."""
    return ExactMeasurement() if measurement is None else measurement


def _case_system(disk, depth, location, seed, blade):
    return _assemble(disk, Crack(blade=blade, depth=depth, location=location), seed)


def _chunk_features(disk, depths, locations, seeds, blades, y0, index, seed, period, options,
                    reading, devices) -> Features:
    """The Features of a chunk of cases (`_chunk_outputs` without what a reading passes on)."""
    out = _chunk_outputs(disk, depths, locations, seeds, blades, y0, index, seed, period,
                         options, reading, devices)
    return Features(*out[:len(FIELDS)])


def _chunk_outputs(disk, depths, locations, seeds, blades, y0, index, seed, period, options,
                   reading, devices) -> tuple:
    """The Features' fields of a chunk of cases, then what `reading.passed_on` adds; the solves split over `devices` (a tuple) if more
    than one.

    One program per chunk shape, called through `_exported.call` (kept once per machine, so a
    new process does not trace it): a function of flat arrays (the disk's arrays, then the
    cases) with the static parts (the disk's sizes and switches, the options' structure,
    `reading`) closed over; the disk's values, its laws', the tolerances and the period are
    inputs. On one device it is the vmapped solve and the reading of the chunk; on
    several, the solve split evenly over them by `jax.shard_map` (each device runs the same
    vmapped solve on its share), then the reading of the chunk on the first device alone
    (the tip-timing least squares is a batched LAPACK SVD, which deadlocks in a multi-device
    CPU program: jaxlib's LAPACK waits on the pool the devices run on; see `_cyclic.py`).
    """
    dynamic, static = eqx.partition(disk, eqx.is_array)
    disk_leaves, disk_tree = jax.tree.flatten(dynamic)
    # The options' leaves are the tolerances (SolveOptions' and the solver's), and the period
    # (s) sets only the sample times and spans: inputs too, so the program's text and key hold
    # only the options' structure (sizes, counts, the solver) and solves at other tolerances
    # or speeds share one compile.
    values, option_tree = jax.tree.flatten(options)
    values = [jnp.asarray(v, jnp.result_type(float)) for v in (*values, period)]
    n_disk, n_fixed = len(disk_leaves), len(disk_leaves) + len(values)
    # Every case has its own initial state, (chunk, 5, N), from rest too: a cold sweep and a
    # warm-started one (or a simulate from a given y0) share one program.
    cases = (depths, locations, seeds, blades, y0)
    text = static_text(static, str(option_tree), reading)

    def solved(*leaves):
        disk = eqx.combine(jax.tree.unflatten(disk_tree, leaves[:n_disk]), static)
        options = jax.tree.unflatten(option_tree, leaves[n_disk:n_fixed - 1])
        period = leaves[n_fixed - 1]

        def one(depth, location, seed, blade, y0):
            system = _case_system(disk, depth, location, seed, blade)
            return reading.kept(solve_window(system, y0, period, options), options=options)

        return jax.vmap(one)(*leaves[n_fixed:])

    def read(period, index, seed, *kept):
        out = reading.chunk_features(kept, index, seed, period=period, options=options)
        # What the solver does not claim (a harmonic balance's 2x–5x by default) is NaN.
        out = claimed_only(out, options.solver.claimed_harmonics(), options.window_periods)
        return tuple(getattr(out, k) for k in FIELDS) + reading.passed_on(kept)

    if len(devices) == 1:
        def program(*leaves):
            return read(leaves[n_fixed - 1], *leaves[-2:], *solved(*leaves[:-2]))

        return call("chunk", program, text, (*disk_leaves, *values, *cases, index, seed),
                    devices)

    from jax.sharding import Mesh, PartitionSpec

    per_case = PartitionSpec("cases")
    specs = (PartitionSpec(),) * n_fixed + (per_case,) * 5

    def split(*leaves):
        return jax.shard_map(solved, mesh=Mesh(np.asarray(devices), ("cases",)),
                             in_specs=specs, out_specs=per_case, check_vma=False)(*leaves)

    kept = call("chunk-split", split, text, (*disk_leaves, *values, *cases), devices)
    args = jax.device_put((values[-1], index, seed, *kept), devices[0])
    return call("chunk-read", read, text, args, devices[:1])


def _fingerprint(disk: Disk, cases: dict, options: SolveOptions, measurement=None,
                 measurement_seed: int = 0, n_devices: int = 1) -> str:
    """A hash of everything that determines the numbers (not of the chunk size). Nothing is
    kept for older folders' sake: a checkpoint of other code is refused by its source hash
    (`_checkpoint.code_identity`) before its fingerprint is compared."""
    h = hashlib.sha256()
    h.update(f"devices={n_devices}".encode())
    h.update(repr(disk).encode())
    h.update(repr(options).encode())
    h.update(_reading(measurement).fingerprint_text(measurement_seed).encode())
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


def _chunk_cases(cases: dict, start: int, stop: int, width: int) -> dict:
    """The cases of chunk [start, stop), padded with its last case to `width` (compile once)."""
    idx = np.arange(start, start + width).clip(max=stop - 1)
    return {"index": idx, "n": stop - start, **{k: v[idx] for k, v in cases.items()}}


def solve_chunk(disk: Disk, chunk: dict, options: SolveOptions, measurement, measurement_seed,
                devices: tuple) -> Features:
    """The Features (numpy, trimmed to the chunk) of one chunk from `_chunk_cases`."""
    return _solve_chunk(disk, chunk, options, _reading(measurement), measurement_seed, devices,
                        _chunk_features)


def _solve_chunk(disk, chunk, options, reading, measurement_seed, devices, program):
    dtype = jnp.result_type(float)
    with jax.default_device(devices[0]):
        # Per-case initial states (a warm start), or rest for every case: one layout.
        y0 = (chunk["y0"] if "y0" in chunk
              else np.broadcast_to(zero_state(disk), (len(chunk["index"]), 5, disk.n_blades)))
        out = program(
            traced_disk(disk), jnp.asarray(chunk["depth"], dtype),
            jnp.asarray(chunk["location"], dtype), jnp.asarray(chunk["seed"]),
            jnp.asarray(chunk["blade"]), jnp.asarray(y0, dtype),
            jnp.asarray(chunk["index"], dtype=jnp.uint32),
            # PRNGKey's own conversion of a Python int seed (int64, then jax's default int).
            jnp.asarray(np.int64(int(measurement_seed))), float(disk.period), options,
            reading, tuple(devices))
    return jax.tree.map(lambda a: np.asarray(a)[: chunk["n"]], out)


def solve_case(disk: Disk, depth: float, location: float, seed: int, blade: int, y0,
               options: SolveOptions, devices) -> tuple[Features, np.ndarray]:
    """One case as `run_cases` solves it inside a chunk on `devices` (None: every local device):
    (its Features, its window (time, 2, N) (m)). The chunk is the narrowest one `run_cases`
    would use on these devices (`MIN_WIDTH` copies of the case on each), so the numbers are
    the case's numbers in any sweep on as many devices, to the last bit."""
    devices = resolve_devices(devices)
    cases = {"depth": np.array([depth], float), "location": np.array([location], float),
             "seed": np.array([seed], np.int64), "blade": np.array([blade], np.int64)}
    if y0 is not None:
        cases["y0"] = np.asarray(y0, dtype=float)[None]
    chunk = _chunk_cases(cases, 0, 1, MIN_WIDTH * len(devices))
    out = _solve_chunk(disk, chunk, options, WindowReading(), 0, devices, _chunk_outputs)
    return Features(*(a[0] for a in out[:len(FIELDS)])), out[len(FIELDS)][0]


@refuses_removed_keywords
def run_cases(disk: Disk, *, depths, locations, seeds, blades, options: SolveOptions,
              run: Run | None = None, measurement=None, measurement_seed: int = 0,
              y0=None) -> Features:
    """Solve a flat list of cases and return their Features with a leading case axis.

    **Arguments:**

    - `depths` (m, each in [0, H)), `locations` (m, each in [0, L]), `seeds` (integers in
      [0, 2**63)),
      `blades` (integers in [0, N)): 1-D arrays (or lists) of one length, one entry a case.
    - `options`: SolveOptions.
    - `run`: how the study runs, a `Run` (None: `Run()`): cases per chunk, the progress bar,
      the executor (`LocalDevices()`, every local device, or a `DaskExecutor`; the numbers
      depend on the number of devices, not on which, nor on the chunk size) and a
      `Checkpoint` (resumable; see `_checkpoint.py` for what survives a kill, a full disk, a
      damaged chunk and a second run on the same folder).
    - `measurement`: None (`ExactMeasurement`: the features of the exact windows, inside the
      vmapped solve), or an `AbstractMeasurement`
      applied to the windows inside the batched solve, before the features (static, part of
      the fingerprint; e.g. `bladejax.SensorPanel`, the sensors of `montecarlo`).
    - `measurement_seed`: case i gets the key `fold_in(PRNGKey(measurement_seed), i)`, i its
      index in the flat case list: a chunk size or a resume does not change the noise.
    - `y0`: None (every case from rest), or each case's initial state, shape (cases, 5, N)
      (rows x_t, x_b (m), v_t, v_b (m/s), w (m); a warm start, `_warmstart.py`).

    **Raises** TypeError/ValueError for bad input (and for a chunk or a study that cannot fit
    in this machine's memory, `_solve.check_memory`), RuntimeError if jax is in float32
    (`jax_enable_x64` off), OSError for a folder that cannot be written,
    `bladejax._checkpoint.Interrupted` after a SIGTERM (the finished chunks are kept).
    """
    run = as_run(run)
    cases = _checked_cases(disk, depths, locations, seeds, blades, options, run, measurement,
                           measurement_seed, y0)
    n = len(cases["depth"])
    chunk_size = int(min(run.chunk_size, max(n, 1)))
    spans = [(start, min(start + chunk_size, n)) for start in range(0, n, chunk_size)]
    job = functools.partial(solve_chunk, disk, options=options, measurement=measurement,
                            measurement_seed=measurement_seed)
    with run.executor.connect() as (handle, n_devices):
        # Once, after the executor says how many devices a chunk is split over (part of it).
        fingerprint = _fingerprint(disk, cases, options, measurement, measurement_seed,
                                   n_devices)
        # Before any solve: the folder is writable, not in use, and holds this study or nothing.
        store = None if run.checkpoint is None else CheckpointStore(
            keyed_folder(run.checkpoint.folder, fingerprint), fingerprint, n,
            recompute_stale=run.checkpoint.recompute_stale)
        # Every device gets the same share of at least MIN_WIDTH cases (the chunk padded if
        # needed): XLA compiles a batch of one differently (other reduction order in the
        # step-size controller), and batched results must not depend on the batch.
        width = max(chunk_size, MIN_WIDTH * n_devices)
        width = -(-width // n_devices) * n_devices
        bar = _progress(n, run.progress)
        pieces = {}
        with store if store is not None else contextlib.nullcontext():
            pending = {}
            for start, stop in spans:
                saved = None if store is None else store.load(chunk_name(start, stop), FIELDS,
                                                             stop - start)
                if saved is None:
                    pending[start] = _chunk_cases(cases, start, stop, width)
                else:
                    pieces[start] = Features(**saved)
                    _advance(bar, stop - start)
            # The one loop over finished chunks, whatever solves them: save, progress, stop.
            for start, piece in run.executor.solve(
                    handle, job, pending, tag=fingerprint[:16],
                    folder=None if store is None else store.folder):
                stop = start + pending[start]["n"]
                pieces[start] = piece
                if store is not None:
                    store.save(chunk_name(start, stop), {k: getattr(piece, k) for k in FIELDS})
                _advance(bar, stop - start)
                if store is not None:
                    store.stop_if_asked(stop, n)
        if bar is not None:
            bar.close()
    return jax.tree.map(lambda *xs: np.concatenate(xs, axis=0),
                        *(pieces[start] for start in sorted(pieces)))


def _advance(bar, cases: int) -> None:
    if bar is not None:
        bar.update(cases)


def _checked_cases(disk, depths, locations, seeds, blades, options, run, measurement,
                   measurement_seed, y0) -> dict:
    """`run_cases`' input checked, before anything is solved: the flat case arrays."""
    float64_solve("run_cases")
    instance("disk", disk, Disk, "a bladejax.Disk")
    one_disk("run_cases", disk)
    instance("options", options, SolveOptions, "a bladejax.SolveOptions")
    cases = {
        "depth": real_array("depths", depths, "m", low=0.0, high=_host_bound(disk.thickness),
                            high_open=True, entry="Crack.depth"),
        "location": real_array("locations", locations, "m", low=0.0,
                               high=_host_bound(disk.length), entry="Crack.location"),
        "seed": real_array("seeds", seeds, low=0, high=SEED_HIGH, high_open=True,
                           integers=True, why=SEED_WHY),
        "blade": real_array("blades", blades, low=0, high=disk.n_blades, high_open=True,
                            integers=True, entry="Crack.blade")}
    n = len(cases["depth"])
    if any(len(v) != n for v in cases.values()):
        raise ValueError("depths, locations, seeds and blades must have one length; got "
                         + ", ".join(f"{len(v)} {k}s" for k, v in cases.items()) + ".")
    if measurement is not None:
        instance("measurement", measurement, AbstractMeasurement,
                 "None or an AbstractMeasurement (e.g. the sensor panel of montecarlo)")
    check_seed("measurement_seed", measurement_seed)
    width = max(min(run.chunk_size, max(n, 1)), MIN_WIDTH)
    # Before any chunk is made: a chunk of at least MIN_WIDTH cases solved at once (its
    # windows kept for a measurement), and every case's Features on the host.
    check_memory("run_cases", disk.n_blades, options, width=width, n_cases=n,
                 cases="len(depths)", windows=0 if measurement is None else width)
    if y0 is not None:  # part of the cases (and so of the fingerprint) only when given
        real("y0", y0, "m, m/s", arrays=True)
        cases["y0"] = np.asarray(y0, dtype=float)
        if cases["y0"].shape != (n, 5, disk.n_blades):
            raise ValueError(f"y0 has shape {cases['y0'].shape}; allowed ({n}, 5, "
                             f"{disk.n_blades}) (cases, state rows, blades).")
    return cases
