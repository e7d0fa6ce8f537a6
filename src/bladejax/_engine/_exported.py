"""Chunk programs kept once per machine, so that a new process does not trace them again.

jax's persistent compilation cache (`_devices.py`) keeps what XLA compiled, but a new process
must still trace the Python of the IMEX solve to find the program it looks up: 6–14 s on a
loaded 2-core machine against ≈ 1 s of compile (benchmarks/LOG.md, 2026-12-16 evening).
So the traced program is also kept, as `jax.export` serialised StableHLO, in the per-user folder
`platformdirs.user_cache_dir("bladejax")/exported`, one file per `program_key` (everything that
can change the program: bladejax's source, jax and jaxlib, x64, the backend and device count,
the static configuration and the arguments' shapes and dtypes); a later process reads it and
calls it instead of tracing.

- Flat arrays in, a flat tuple of arrays out: callers flatten their pytrees and rebuild them, so
  nothing but jax's own tuples is serialised (no pytree registration to keep in step).
- The process that exports a program runs it from the bytes it wrote, as every later process
  does: one XLA module, hence one persistent-cache entry, whichever process compiles it.
  `tests/test_exported.py` checks that its numbers are the traced program's, bit for bit.
- A program over several devices (a chunk split by `shard_map`) is exported for that many and
  called with its inputs replicated over the same devices; the split is inside the program.
- Anything that fails (no `flatbuffers`, a file another jax cannot read, a damaged file, a
  program that cannot be exported or loaded) falls back to tracing, with one warning per
  process, never a wrong result: a file is used only if its sha256 is the one written with it.
  A program jax cannot serialise yet (one with host callbacks: `eqx.error_if` in the white
  noise sensor) is traced in every process, without a warning; a `.traced` file notes it.
- Off when the compilation cache is off (`BLADEJAX_NO_COMPILE_CACHE=1`,
  `bladejax.compilation_cache(False)`): then every process traces, as before.
"""

import contextlib
import hashlib
import json
import threading
from pathlib import Path

import jax
import jaxlib
import numpy as np

from .. import _version
from .._validate import warn_user
from ._checkpoint import _source_hash
from ._devices import NO_CACHE_ENV, env_flag
from .._files import atomic_write_bytes

FORMAT = 1
MAGIC = b"bladejax-exported\n"

# Per process: the callable of each program key (traced or loaded), and whether the one
# fallback warning was given.
_programs: dict = {}
_state = {"warned": False}


def enabled() -> bool:
    """Whether programs are kept and loaded: with jax's persistent compilation cache on (the
    default since `import bladejax`), not with `BLADEJAX_NO_COMPILE_CACHE` set."""
    if env_flag(NO_CACHE_ENV):
        return False
    return bool(jax.config.jax_compilation_cache_dir)


def exported_dir() -> Path:
    """The per-user folder of the kept programs (beside `_devices.default_cache_dir()`)."""
    from platformdirs import user_cache_dir

    return Path(user_cache_dir("bladejax")) / "exported"


def static_text(*parts) -> str:
    """Text that identifies static configuration (Disks without their arrays, SolveOptions,
    measurements, numbers): each part's pytree structure (its static fields) and its leaves'
    reprs. Two parts with the same text trace to the same program."""
    out = []
    for part in parts:
        leaves, tree = jax.tree.flatten(part)
        out.append(f"{tree}|{leaves!r}")
    return "\n".join(out)


def program_key(name: str, static: str, args, n_devices: int) -> str:
    """sha256 of everything that changes program `name`: the code, jax, the precision, the
    backend, the device count, the `static` text and each argument's shape and dtype."""
    device = jax.local_devices()[0]
    parts = {
        "format": FORMAT, "name": name, "bladejax": _version.__version__,
        "source": _source_hash(), "jax": jax.__version__, "jaxlib": jaxlib.__version__,
        "x64": bool(jax.config.jax_enable_x64), "platform": device.platform,
        "device_kind": device.device_kind, "n_devices": int(n_devices), "static": static,
        "args": [(tuple(np.shape(a)), str(np.dtype(a.dtype))) for a in args]}
    return hashlib.sha256(json.dumps(parts, sort_keys=True).encode()).hexdigest()


def _warn(reason: str) -> None:
    if _state["warned"]:
        return
    _state["warned"] = True
    warn_user(f"bladejax: {reason}; the chunk program is traced instead (slower start-up, "
              f"the same numbers). Set {NO_CACHE_ENV}=1 to turn the program cache off.",
              RuntimeWarning)


def _caller(exported, devices: tuple):
    """A jitted call of a deserialised program on `devices` (inputs replicated over them)."""
    if len(devices) == 1:
        return jax.jit(exported.call)
    from jax.sharding import Mesh, NamedSharding, PartitionSpec

    replicated = NamedSharding(Mesh(np.asarray(devices), ("cases",)), PartitionSpec())
    return jax.jit(exported.call, in_shardings=(replicated,) * len(exported.in_avals))


def _load(path: Path, devices: tuple):
    """The program kept at `path` (None if there is none); raises if it is damaged."""
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        return None
    if not data.startswith(MAGIC):
        raise ValueError(f"{str(path)!r} is not a bladejax program file")
    digest, payload = data[len(MAGIC):len(MAGIC) + 64], data[len(MAGIC) + 64:]
    if hashlib.sha256(payload).hexdigest().encode() != digest:
        raise ValueError(f"{str(path)!r} is damaged (its sha256 differs from the one written "
                         "with it)")
    exported = jax.export.deserialize(bytearray(payload))
    if exported.nr_devices != len(devices):
        raise ValueError(f"{str(path)!r} was exported for {exported.nr_devices} devices")
    return _caller(exported, devices)


_nan_mode = {"depth": 0, "before": None}  # nesting count of _runtime_checks_as_nan, all threads
_nan_lock = threading.Lock()


@contextlib.contextmanager
def _runtime_checks_as_nan():
    """Trace with equinox's runtime checks (`eqx.error_if`: diffrax's checks of the save times,
    the white-noise sensor's std ≥ 0) in their "nan" mode: a failed check makes that case's
    numbers NaN (reported per case as `Status.NON_FINITE`) instead of a host callback that
    raises for the whole batch, which jax.export could not serialise either. Every value
    they guard is also checked on the host before any solve (`_validate.py`).

    The one place bladejax touches a private name of another library, and why: equinox has
    no public way to choose this mode for one trace. Its `EQX_ON_ERROR` environment variable
    is read once, when equinox is imported (too late here, and for the whole process);
    `error_if`'s `on_error` argument is hidden from its public API and would not reach
    diffrax's own checks anyway. equinox reads the mode from the module global
    `equinox._errors.EQX_ON_ERROR` at trace time, so it is set there, only while bladejax
    traces (and runs) its chunk programs, and restored when the last such trace in the
    process ends (a count, so that Dask worker threads tracing at once cannot restore it under
    each other). Should equinox drop the name, the checks keep the user's mode: then the
    programs with a check cannot be exported and are traced in every process
    (`tests/test_architecture.py` keeps this the only private import).
    """
    try:
        from equinox import _errors
    except ImportError:  # pragma: no cover - a future equinox
        yield
        return
    if not hasattr(_errors, "EQX_ON_ERROR"):  # pragma: no cover - a future equinox
        yield
        return
    with _nan_lock:
        if _nan_mode["depth"] == 0:
            _nan_mode["before"] = _errors.EQX_ON_ERROR
            _errors.EQX_ON_ERROR = "nan"
        _nan_mode["depth"] += 1
    try:
        yield
    finally:
        with _nan_lock:
            _nan_mode["depth"] -= 1
            if _nan_mode["depth"] == 0:
                _errors.EQX_ON_ERROR = _nan_mode["before"]


def _export(path: Path, jitted, args, devices: tuple):
    """Export `jitted` for the shapes of `args`, keep it at `path`, and return the program
    read back from those bytes."""
    specs = [jax.ShapeDtypeStruct(np.shape(a), a.dtype) for a in args]
    with _runtime_checks_as_nan():
        payload = jax.export.export(jitted)(*specs).serialize()
    data = MAGIC + hashlib.sha256(payload).hexdigest().encode() + bytes(payload)
    path.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_bytes(path, data, "exported chunk program")
    return _load(path, devices)


def call(name: str, fn, static: str, args, devices: tuple) -> tuple:
    """`fn(*args)`, a tuple of arrays, through the kept program of its key if there is one.

    **Arguments:**

    - `name`: the program's name (part of its key). `fn`: a function of the arrays `args`
      alone (its static configuration closed over) that returns a tuple of arrays.
    - `static`: `static_text` of everything `fn` closes over that changes the program.
    - `devices`: the devices the program runs on (a `shard_map` inside `fn` splits over them).

    **Returns:** `fn(*args)`, computed by the kept program (loaded, or exported now) or, if the
    cache is off or anything about it fails, by `jax.jit(fn)`.
    """
    use_kept = enabled()
    key = program_key(name, static, args, len(devices))
    program = _programs.get((key, use_kept))
    if program is not None:
        return program(*args)
    jitted = jax.jit(fn)
    problem = None
    if use_kept:
        path = exported_dir() / f"{name}-{key[:32]}.bin"
        try:
            program = _load(path, devices)
        except Exception as err:  # damaged, or from a jax that writes another format
            problem = f"the kept program {path.name} could not be read ({err}); it is replaced"
        unserialisable = path.with_suffix(".traced")
        if program is None and not unserialisable.exists():
            try:
                program = _export(path, jitted, args, devices)
            except NotImplementedError:
                # What jax cannot serialise yet (host callbacks: `eqx.error_if` in a sensor
                # model): known, not a fault. Noted, so later processes trace it at once
                # instead of tracing it twice (the export, then the call).
                with contextlib.suppress(OSError):  # only a note: a later trace is no fault
                    unserialisable.parent.mkdir(parents=True, exist_ok=True)
                    unserialisable.touch()
            except Exception as err:  # e.g. no flatbuffers, a read-only cache folder
                problem = problem or (f"the chunk program could not be kept "
                                      f"({type(err).__name__}: {err})")
        if program is not None:
            try:
                out = program(*args)
            except Exception as err:
                problem = f"the kept program {path.name} could not run ({err})"
                program = None
            else:
                _programs[(key, use_kept)] = program
                if problem is not None:
                    _warn(problem)
                return out
    with _runtime_checks_as_nan():  # the same program as an exported one
        out = jitted(*args)  # a problem of the program itself is raised here, with no warning
    _programs[(key, use_kept)] = jitted
    if problem is not None:
        _warn(problem)
    return out
