"""Files that survive faults: atomic replacement, and folders proven writable before a solve.

Every file bladejax keeps (checkpoint chunks, their manifest, results) is written to a temporary
name in its own folder and renamed over the real name (`os.replace`, atomic on POSIX), so a
kill, a full disk or an I/O error mid-write never leaves a half-written file under a real name:
the old file, if any, stays as it was. The temporary names start with a dot and end in
`.partial`, so no glob of the real names (`cases_*.npz`, `*.nc`) ever matches one.
"""

import errno
import os
import shutil
import uuid
from pathlib import Path


def _write(path: Path, data: bytes) -> None:
    """Write `data` to `path` and flush it to the disk (the one place bytes reach a file)."""
    with open(path, "wb") as f:
        f.write(data)
        f.flush()
        os.fsync(f.fileno())


def _failure(err: OSError, what: str, path: Path) -> OSError:
    """The OSError to raise when writing `what` at `path` failed: errno kept, words added."""
    if err.errno == errno.ENOSPC:
        reason = "the disk is full (no space left on device)"
    elif err.errno == errno.EDQUOT:
        reason = "the disk quota is exceeded"
    else:
        reason = err.strerror or str(err)
    out = OSError(err.errno, f"could not write {what} {str(path)!r}: {reason}. Nothing under "
                             "that name was changed (files are replaced atomically); free space "
                             "or fix the folder, then run again.")
    out.filename = str(path)
    return out


def atomic_write(path: str | os.PathLike, writer, what: str = "file") -> Path:
    """Write `path` by `writer(tmp)` into a temporary name in the same folder, then rename it
    over `path` in one step. `writer` may write a file or, for zarr, a folder.

    On any failure the temporary file is removed and `path` is untouched; an OSError (ENOSPC
    and the like) is raised again with a message naming `what`, the path and what to do.
    """
    path = Path(path)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.{uuid.uuid4().hex[:8]}.partial")
    try:
        writer(tmp)
        if tmp.is_dir() and path.is_dir():
            # A folder (zarr) cannot be renamed over a non-empty one: move the old one aside
            # first; between the two renames the old results are under `<name>.old.partial`.
            old = path.with_name(f".{path.name}.{uuid.uuid4().hex[:8]}.old.partial")
            os.replace(path, old)
            os.replace(tmp, path)
            shutil.rmtree(old, ignore_errors=True)
        else:
            os.replace(tmp, path)
    except OSError as err:
        _remove(tmp)
        raise _failure(err, what, path) from err
    except BaseException:
        _remove(tmp)
        raise
    _sync_folder(path.parent)
    return path


def atomic_write_bytes(path: str | os.PathLike, data: bytes, what: str = "file") -> Path:
    """`atomic_write` of a byte string."""
    return atomic_write(path, lambda tmp: _write(tmp, data), what)


def _remove(tmp: Path) -> None:
    """Remove a temporary file or folder, if it is there."""
    if tmp.is_dir():
        shutil.rmtree(tmp, ignore_errors=True)
    else:
        tmp.unlink(missing_ok=True)


def _sync_folder(folder: Path) -> None:
    """Flush the rename to the disk (best effort: not every filesystem allows it)."""
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def writable_folder(path: str | os.PathLike, what: str) -> Path:
    """Create the folder `path` if needed and prove it writable by writing and removing a probe
    file; raise an OSError naming `what` and the folder otherwise. Called before any solve, so
    a folder that cannot take the results is refused before hours are spent.

    The probe is a real write, not `os.access`: as root, or on a read-only mount, or on a quota,
    permission bits do not tell whether a write succeeds.
    """
    path = Path(path)
    probe = path / f".bladejax-write-test.{os.getpid()}.{uuid.uuid4().hex[:8]}.partial"
    try:
        path.mkdir(parents=True, exist_ok=True)
        _write(probe, b"bladejax")
    except OSError as err:
        out = OSError(err.errno, f"{what} {str(path)!r} cannot be written "
                                 f"({err.strerror or err}): nothing was solved. Choose a folder "
                                 "you can write to, or fix this one, and run again.")
        out.filename = str(path)
        raise out from err
    finally:
        try:
            probe.unlink(missing_ok=True)
        except OSError:
            pass
    return path
