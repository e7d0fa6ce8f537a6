"""Where a study runs: the local devices its chunks are split over, and the compiled-program
cache that lets a new process skip compiling.

Both defaults are set once, when `bladejax` is imported (`configure_on_import`, the one place
that changes jax's configuration on import), through jax's public configuration only, and
each can be turned off:

- **Every core.** XLA's CPU backend is one device by default, and a vmapped batch on one device
  runs on one core. If the user has not chosen a count (`--xla_force_host_platform_device_count`
  in XLA_FLAGS, or `jax.config.update("jax_num_cpu_devices", n)` before importing bladejax)
  and has not turned this off (`BLADEJAX_NO_HOST_DEVICES=1`), the CPU backend is given one
  device per core this process may use (`os.sched_getaffinity`) by
  `jax.config.update("jax_num_cpu_devices", cores)`, and `run_cases` splits every chunk over
  them. jax refuses that update once its backend has started (the count cannot change any
  more); bladejax then leaves the count as it is, and the first study that uses the default
  warns, once, with how many devices it runs on and how to get more. `devices=` on
  `run_cases`, `sweep`, `montecarlo` overrides (a count of local devices, or the devices
  themselves).
- **Compile once per machine.** jax's persistent compilation cache, in a per-user folder
  (`platformdirs.user_cache_dir("bladejax")/jax`). A user's own `JAX_COMPILATION_CACHE_DIR`
  (or `jax_compilation_cache_dir`) is left alone; `BLADEJAX_NO_COMPILE_CACHE=1` or
  `bladejax.compilation_cache(False)` turns it off. The traced chunk programs are kept too
  (`_exported.py`, `.../bladejax/exported`), so a new process skips tracing them; the same
  opt-out turns both off.

A cached program is the program XLA compiled, so it gives the same bits as a fresh compile.
"""

import os
from collections.abc import Sequence
from pathlib import Path

import jax

from .._validate import warn_user

NO_CACHE_ENV = "BLADEJAX_NO_COMPILE_CACHE"
NO_HOST_DEVICES_ENV = "BLADEJAX_NO_HOST_DEVICES"
_COUNT_FLAG = "xla_force_host_platform_device_count"

# Set by configure_on_import: did bladejax choose the CPU device count of this process?
_state = {"exposed": False, "warned": False, "cache_dir": None}


def local_cores() -> int:
    """The CPU cores this process may run on (its affinity mask, not the machine's count)."""
    if hasattr(os, "sched_getaffinity"):
        return len(os.sched_getaffinity(0))
    return os.cpu_count() or 1


def env_flag(name: str) -> bool:
    """Whether the environment variable `name` is set to something other than "", 0, false, no."""
    return os.environ.get(name, "").strip().lower() not in ("", "0", "false", "no")


def _user_chose_count() -> bool:
    return (_COUNT_FLAG in os.environ.get("XLA_FLAGS", "")
            or jax.config.jax_num_cpu_devices >= 0)


def set_cpu_device_count(n: int) -> bool:
    """`jax.config.update("jax_num_cpu_devices", n)` if jax's backend has not started; False
    (nothing changed) if it has. jax has no public query of whether it started, but it
    refuses this update once it has (RuntimeError), before changing anything."""
    try:
        jax.config.update("jax_num_cpu_devices", int(n))
    except RuntimeError:
        return False
    return True


def expose_host_cores() -> bool:
    """Give jax's CPU backend one device per local core, if it has not started, the user has
    not chosen a count and `BLADEJAX_NO_HOST_DEVICES` is not set. Returns whether it did."""
    cores = local_cores()
    if cores > 1 and not env_flag(NO_HOST_DEVICES_ENV) and not _user_chose_count():
        # The config, not XLA_FLAGS: it does not leak into child processes (Dask workers set
        # their own count) and jax rejects it once the backend runs, so it never half-applies.
        _state["exposed"] = set_cpu_device_count(cores)
    return _state["exposed"]


def _warn_if_cores_unused(n_devices: int) -> None:
    """Once per process: the default runs on fewer CPU devices than cores, and why."""
    if (_state["warned"] or _state["exposed"] or _user_chose_count()
            or env_flag(NO_HOST_DEVICES_ENV)):
        return
    cores = local_cores()
    if jax.default_backend() != "cpu" or n_devices >= cores:
        return
    _state["warned"] = True
    warn_user(
        f"bladejax runs this study on {n_devices} CPU device(s) of the {cores} cores this "
        "process may use: jax's backend started before bladejax was imported, so bladejax "
        "could not expose the cores as devices. To use every core, import bladejax before any "
        f"jax computation, or set XLA_FLAGS=--{_COUNT_FLAG}={cores} (or "
        f"jax.config.update('jax_num_cpu_devices', {cores})) before jax starts; or pass "
        "Run(executor=DaskExecutor(...)) (Dask worker processes).", RuntimeWarning)


def resolve_devices(devices=None) -> tuple:
    """The devices a study's chunks are split over.

    **Arguments:**

    - `devices`: None (every local device of the default backend), an int n (the first n of
      them), or a sequence of jax devices.

    **Returns:** a non-empty tuple of distinct jax devices.
    """
    local = tuple(jax.local_devices())
    if devices is None:
        _warn_if_cores_unused(len(local))
        return local
    if isinstance(devices, bool):
        raise ValueError(f"devices = {devices!r} is not allowed: an integer from 1 to "
                         f"{len(local)} or a sequence of jax devices.")
    if isinstance(devices, int) or hasattr(devices, "__index__"):
        n = int(devices)
        if not 1 <= n <= len(local):
            raise ValueError(
                f"LocalDevices.devices = {n} is out of range: allowed 1 to {len(local)} (the local "
                f"{local[0].platform} devices of this process; CPU cores become devices only "
                "when bladejax is imported before jax starts, or with XLA_FLAGS="
                f"--{_COUNT_FLAG}=N).")
        return local[:n]
    if not isinstance(devices, Sequence) or not devices or not all(
            isinstance(d, jax.Device) for d in devices):
        raise ValueError(f"devices = {devices!r} is not allowed: an integer from 1 to "
                         f"{len(local)} or a non-empty sequence of jax devices.")
    if len(set(devices)) != len(devices):
        raise ValueError(f"devices = {devices!r} lists a device twice: allowed distinct "
                         "devices.")
    return tuple(devices)


# --------------------------------------------------------------------------------------------
# Persistent compilation cache
# --------------------------------------------------------------------------------------------


def default_cache_dir() -> Path:
    """The per-user folder of bladejax's compiled programs."""
    from platformdirs import user_cache_dir

    return Path(user_cache_dir("bladejax")) / "jax"


def compilation_cache(enabled: bool = True, path: str | os.PathLike | None = None) -> Path | None:
    """Turn jax's persistent compilation cache on (in `path`, default the per-user folder
    `default_cache_dir()`) or off. On by default since `import bladejax` (unless
    `BLADEJAX_NO_COMPILE_CACHE=1` or the user set `JAX_COMPILATION_CACHE_DIR`).

    **Returns:** the cache folder, or None when off.
    """
    from jax.experimental.compilation_cache import compilation_cache as cc

    folder = None
    if enabled:
        folder = Path(path) if path is not None else default_cache_dir()
        folder.mkdir(parents=True, exist_ok=True)
    # jax opens its cache once, at the first compile; a change after that needs a reset.
    cc.reset_cache()
    jax.config.update("jax_compilation_cache_dir", None if folder is None else str(folder))
    _state["cache_dir"] = folder
    return folder


def _default_compilation_cache() -> None:
    if env_flag(NO_CACHE_ENV):
        return
    if jax.config.jax_compilation_cache_dir:  # the user's own cache (env or config)
        return
    try:
        compilation_cache(True)
    except OSError as err:  # e.g. a read-only home: run uncached rather than fail to import
        warn_user(f"bladejax: no persistent compilation cache ({err}); every new process "
                  f"compiles again. Set JAX_COMPILATION_CACHE_DIR to a writable folder or "
                  f"{NO_CACHE_ENV}=1.", RuntimeWarning)


def configure_on_import() -> None:
    """bladejax's defaults for this process: every local core a device, compile cache on."""
    expose_host_cores()
    _default_compilation_cache()
