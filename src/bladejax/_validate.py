"""Checks of user input, shared by every parameter object and entry point (STYLE.md §6).

One rule set, used everywhere, so that a value is refused the same way whether it reaches
bladejax through `Disk(...)`, `sweep(...)` or a TOML file:

- A wrong **type** is a `TypeError`; a right type with a wrong **value** (NaN, out of range) is a
  `ValueError`. Both messages name the field, what was given and what is allowed (with the unit).
- A real number is a Python `int`/`float`, a numpy integer/floating scalar, or a 0-d real array.
  `bool` is refused (it is an `int` to Python, never a length), as are strings, complex numbers,
  lists and None: numbers from a file must be parsed before they get here.
- An integer is a Python `int` or a numpy integer (scalar or integer-dtype array); floats are
  refused even when whole (2.0), so a float that slipped through arithmetic is noticed.
- Values traced by `jax.jit`/`vmap` cannot be checked on the host: they are passed through
  unchecked (the solver's per-case status reports what goes wrong inside a batch).
- Sizes are checked against the machine before anything is allocated (`fits_in_memory`), and
  every solve refuses to run in float32 (`float64_solve`).
"""

import math
import os
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

_REAL_KINDS = "iuf"  # numpy dtype kinds of real numbers: signed, unsigned, floating
_INT_KINDS = "iu"


def is_traced(value) -> bool:
    """True for a value that `jit`/`vmap` is tracing (no concrete number to check)."""
    return isinstance(value, jax.core.Tracer)


def _kind(value) -> str:
    return type(value).__name__


def _unit(unit: str) -> str:
    """" m"-style suffix; nothing for a dimensionless quantity ("-" or "")."""
    return "" if unit in ("", "-") else f" {unit}"


def _bound(value) -> str:
    # Python ints exactly (a seed bound 2**63 must not read 9.22337e+18), other numbers as %g.
    return str(value) if type(value) is int else f"{value:g}"


def _interval(low, high, low_open, high_open) -> str:
    """"[0, 2.5)"-style text; a str bound (e.g. "N") is written as given."""
    lo = "-inf" if low is None else _bound(low)
    hi = "inf" if high is None else high if isinstance(high, str) else _bound(high)
    return f"{'(' if low_open or low is None else '['}{lo}, {hi}{')' if high_open or high is None else ']'}"


def _as_real_array(value):
    """The value as a real numpy array, or None if its type is not a real number (or array)."""
    if isinstance(value, (bool, np.bool_)):
        return None
    if isinstance(value, (int, float, np.integer, np.floating)):
        return np.asarray(value)
    if isinstance(value, (np.ndarray, jax.Array)):
        arr = np.asarray(value)
        return arr if arr.dtype.kind in _REAL_KINDS else None
    return None


def real(label: str, value, unit: str = "-", *, low: float | None = None,
         high: float | None = None, low_open: bool = False, high_open: bool = False,
         arrays: bool = False, why: str = ""):
    """Check a real number (or, with `arrays`, a real array of any shape) against an interval.

    `label` names the field ("Disk.length", "detection_factor"); `unit` is written after the
    value and the interval; `why` (if given) says, after the range, why the range is what it is.
    Returns the value unchanged; traced values are not checked.
    """
    if type(value) in (float, int) and math.isfinite(value) and not (
            low is not None and (value <= low if low_open else value < low)
            or high is not None and (value >= high if high_open else value > high)):
        return value  # the common case, fast: a Disk checks some 25 of these
    if is_traced(value):
        return value
    arr = _as_real_array(value)
    allowed, u = _interval(low, high, low_open, high_open), _unit(unit)
    what = "a real number" + (" or a real array" if arrays else "")
    if arr is None or (arr.ndim and not arrays) or arr.size == 0:
        raise TypeError(f"{label} = {value!r} ({_kind(value)}) has the wrong type: allowed {what} "
                        f"in {allowed}{u}.")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{label} = {value!r}{u} must be finite (got NaN or inf): allowed "
                         f"{allowed}{u}.")
    bad = np.zeros(arr.shape, bool)
    if low is not None:
        bad |= (arr <= low) if low_open else (arr < low)
    if high is not None:
        bad |= (arr >= high) if high_open else (arr > high)
    if np.any(bad):
        raise ValueError(f"{label} = {value!r}{u} is out of range: allowed {allowed}{u}"
                         f"{_why(why)}.")
    return value


def _why(why: str) -> str:
    return f" ({why})" if why else ""


def integer(label: str, value, *, low: int | None = None, high: int | str | None = None,
            high_open: bool = False, unit: str = "", arrays: bool = False, why: str = ""):
    """Check an integer (or, with `arrays`, an integer array) against [low, high] (or [low,
    high) with `high_open`). A str `high` (e.g. "N", not known yet) is only written; `why`
    says, after the range, why it is what it is."""
    if is_traced(value):
        return value
    if isinstance(value, (bool, np.bool_)):
        arr = None
    elif isinstance(value, (int, np.integer)):
        arr = np.asarray(value)
    elif arrays and isinstance(value, (np.ndarray, jax.Array)) and np.asarray(value).size:
        arr = np.asarray(value)
        arr = arr if arr.dtype.kind in _INT_KINDS else None
    elif isinstance(value, (np.ndarray, jax.Array)) and np.asarray(value).shape == ():
        arr = np.asarray(value)
        arr = arr if arr.dtype.kind in _INT_KINDS else None
    else:
        arr = None
    allowed = _interval(low, high, False, high_open)
    sp = f" {unit}" if unit else ""
    if arr is None:
        raise TypeError(f"{label} = {value!r} ({_kind(value)}) has the wrong type: allowed an "
                        f"integer in {allowed}{sp}.")
    bad = np.zeros(arr.shape, bool)
    if low is not None:
        bad |= arr < low
    if high is not None and not isinstance(high, str):
        bad |= (arr >= high) if high_open else (arr > high)
    if np.any(bad):
        raise ValueError(f"{label} = {value!r} is out of range: allowed integers in "
                         f"{allowed}{sp}{_why(why)}.")
    return value


def boolean(label: str, value) -> bool:
    """Check a flag: `True`/`False` (or a numpy bool) only, never 0/1 or a string."""
    if not isinstance(value, (bool, np.bool_)):
        raise TypeError(f"{label} = {value!r} ({_kind(value)}) has the wrong type: allowed True "
                        "or False.")
    return bool(value)


def choice(label: str, value, allowed: tuple[str, ...]) -> str:
    """Check a string that must be one of `allowed`."""
    if not isinstance(value, str):
        raise TypeError(f"{label} = {value!r} ({_kind(value)}) has the wrong type: allowed one "
                        f"of {', '.join(map(repr, allowed))}.")
    if value not in allowed:
        raise ValueError(f"{label} = {value!r} is not allowed: allowed one of "
                         f"{', '.join(map(repr, allowed))}.")
    return value


def instance(label: str, value, cls, allowed: str):
    """Check that `value` is an instance of `cls`; `allowed` says which, in words."""
    if not isinstance(value, cls):
        raise TypeError(f"{label} = {value!r} ({_kind(value)}) has the wrong type: allowed "
                        f"{allowed}.")
    return value


def real_array(label: str, value, unit: str = "-", *, low: float | None = None,
               high: float | None = None, low_open: bool = False, high_open: bool = False,
               integers: bool = False, entry: str | None = None, why: str = "") -> np.ndarray:
    """Check a batch of values: a non-empty 1-D list, tuple, range or array of real numbers
    (integers with `integers`), each finite and in the interval. Returns a numpy array
    (float64, or int64 with `integers`); the messages name the first bad entry, as
    "depths[2] = ..." or, with `entry` (the field each entry is), "depths[2]: Crack.depth = ..."."""
    if is_traced(value):
        raise TypeError(f"{label} is traced by jax; pass concrete numbers (a batch of cases is "
                        "built on the host).")
    what = ("a non-empty 1-D sequence (list, tuple, range or array) of "
            + ("integers" if integers else "real numbers")
            + f" in {_interval(low, high, low_open, high_open)}{_unit(unit)}")
    if isinstance(value, range) and len(value) > 1:
        # A range is checked by its ends (it is monotonic) and made an array directly:
        # list(range(10**12)) would fill the memory entry by entry.
        fits_in_memory(label, 8 * len(value), f"len({label}) = {len(value)} entries")
        real_array(label, [value[0], value[-1]], unit, low=low, high=high, low_open=low_open,
                   high_open=high_open, integers=integers, entry=entry, why=why)
        return np.arange(value.start, value.stop, value.step,
                         dtype=np.int64 if integers else float)
    if isinstance(value, (list, tuple, range)):
        entries = list(value)
    elif isinstance(value, (np.ndarray, jax.Array)):
        arr = np.asarray(value)
        kinds = _INT_KINDS if integers else _REAL_KINDS
        if arr.ndim != 1 or arr.size == 0 or arr.dtype.kind not in kinds:
            raise TypeError(f"{label} = {value!r} (array of dtype {arr.dtype}, shape {arr.shape}) "
                            f"has the wrong type: allowed {what}.")
        entries = list(arr)
    else:
        raise TypeError(f"{label} = {value!r} ({_kind(value)}) has the wrong type: allowed "
                        f"{what}.")
    if not entries:
        raise ValueError(f"{label} = {value!r} is empty: allowed {what}.")
    check = integer if integers else real
    kwargs = dict(low=low, high=high, high_open=high_open, why=why)
    if not integers:
        kwargs.update(low_open=low_open, unit=unit)
    field = entry
    for i, entry in enumerate(entries):
        if is_traced(entry) or isinstance(entry, (np.ndarray, jax.Array)) and np.ndim(entry):
            raise TypeError(f"{label}[{i}] = {entry!r} has the wrong type: allowed {what}.")
        try:
            check(field or f"{label}[{i}]", entry, **kwargs)
        except (TypeError, ValueError) as err:
            if field is None:
                raise
            raise type(err)(f"{label}[{i}]: {err}") from None
    return np.asarray([e.item() if hasattr(e, "item") else e for e in entries],
                      dtype=np.int64 if integers else float)


def host_float(value):
    """Converter of a static float field: a real number (Python, numpy or 0-d array) becomes a
    Python float (hashable, one repr in every fingerprint, no equinox "array set as static"
    warning); a value of any other type is left as given, for `__check_init__` to refuse.
    A traced value (a tolerance rebuilt inside a compiled solve, where it is an input) is left
    as it is."""
    if is_traced(value):
        return value
    arr = _as_real_array(value)
    return float(arr) if arr is not None and arr.ndim == 0 else value


def host_int(value):
    """Converter of a static integer field: a numpy integer (or 0-d integer array) becomes a
    Python int; anything else is left as given, for `__check_init__` to refuse."""
    if isinstance(value, (bool, np.bool_)):
        return value
    if isinstance(value, np.integer) or (isinstance(value, (np.ndarray, jax.Array))
                                         and np.shape(value) == ()
                                         and np.asarray(value).dtype.kind in _INT_KINDS):
        return int(value)
    return value


def host_bool(value):
    """Converter of a static flag: a numpy bool becomes a Python bool; anything else is left as
    given, for `__check_init__` to refuse."""
    return bool(value) if isinstance(value, np.bool_) else value


def folder(label: str, value) -> Path | None:
    """Check an optional folder argument: None, a non-empty str or an os.PathLike."""
    if value is None:
        return None
    if not isinstance(value, (str, os.PathLike)):
        raise TypeError(f"{label} = {value!r} ({_kind(value)}) has the wrong type: allowed a "
                        "folder path (str or os.PathLike) or None.")
    if isinstance(value, str) and not value.strip():
        raise ValueError(f"{label} = {value!r} is empty: allowed a folder path or None.")
    return Path(value)


#: Seeds are in [0, SEED_HIGH): they reach `jax.random.PRNGKey` (the mistuning draw) and
#: `fold_in` (sensor noise) as int64, whose 64 bits the key uses (with float64 on), so 2**32
#: and 0 draw different disks; 2**63 and above do not fit an int64.
SEED_HIGH = 2**63
SEED_WHY = "a seed reaches jax.random.PRNGKey as an int64"


def seed(label: str, value, *, arrays: bool = False):
    """Check a mistuning or noise seed: an integer in [0, 2**63)."""
    return integer(label, value, low=0, high=SEED_HIGH, high_open=True, arrays=arrays,
                   why=SEED_WHY)


def float64_solve(entry: str) -> None:
    """Refuse to solve in float32: call first in every solving entry point (before any array
    is made, so that nothing is compiled in float32).

    Why a refusal, not a float64 solve inside the library: the switch is process-wide (the
    user's), and a scoped one (`jax.enable_x64(True)` in jax 0.10; `jax.experimental.
    enable_x64` is gone) would have to cast every input (a Disk's array fields, `y0`) and
    hand float64 results to a float32 program, on every path (sweeps on Dask workers
    included). Measured (issue 22) on the standard case, float32 gives blade 0's 1x 1.3 % off
    (13x the accuracy criterion) with status 0 "ok": the decision must be visible."""
    if jnp.dtype(jnp.result_type(float)) != np.float64:
        raise RuntimeError(
            f"{entry}: jax computes in float32 here (jax_enable_x64 is off), and bladejax "
            "solves only in float64 (in float32 the standard crack's 1x is 1.3 % off, 13x the "
            "accuracy criterion, with status 0): allowed float64 only. Fix: call "
            'jax.config.update("jax_enable_x64", True) before any computation.')


def machine_memory() -> int | None:
    """The machine's physical memory (bytes), or None where the OS does not say."""
    try:
        return int(os.sysconf("SC_PAGE_SIZE")) * int(os.sysconf("SC_PHYS_PAGES"))
    except (AttributeError, ValueError, OSError):
        return None


def _bytes(n: float) -> str:
    for unit, size in (("PiB", 2**50), ("TiB", 2**40), ("GiB", 2**30), ("MiB", 2**20)):
        if n >= size:
            return f"{n / size:.3g} {unit}"
    return f"{n / 2**10:.3g} KiB"


def fits_in_memory(label: str, need: int, what: str, memory: int | None = None) -> int:
    """Refuse (ValueError) a job that needs more than the machine's physical memory.

    `need` (bytes) is a lower bound of what it would hold at once, `what` says of what (the
    sizes that set it). Called before anything of that size is allocated, so that a size that
    cannot fit is refused with the numbers, not with a raw MemoryError after minutes of
    compiling. `memory` (bytes) defaults to `machine_memory()`; None there: nothing is checked.
    """
    memory = machine_memory() if memory is None else memory
    if memory is not None and need > memory:
        raise ValueError(f"{label} would need at least {_bytes(need)} of memory ({what}), and "
                         f"this machine has {_bytes(memory)}: allowed sizes that need less than "
                         f"{_bytes(memory)}.")
    return need


def warn_user(message: str, category=UserWarning) -> None:
    """`warnings.warn` at the first frame outside bladejax: the user's own line, however deep
    the library's call (entry-point wrappers, the batch engine, the checkpoint store)."""
    import os
    import sys
    import warnings

    package = os.path.dirname(os.path.abspath(__file__)) + os.sep
    frame, level = sys._getframe(1), 2
    while frame is not None and os.path.abspath(frame.f_code.co_filename).startswith(package):
        frame, level = frame.f_back, level + 1
    warnings.warn(message, category, stacklevel=level)
