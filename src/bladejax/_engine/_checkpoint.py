"""Checkpoint folders of the batch engine: chunks that survive kills, full disks, damage and
concurrent runs (`CheckpointStore`, used by `run_cases`
for a `Run(checkpoint=Checkpoint(folder))`; docs/reliability.md lists the faults tested).

A folder holds `manifest.json` and one `cases_<start>_<stop>.npz` per finished chunk. The
manifest records

- `fingerprint`: the hash of everything that determines the numbers of the study (the Disk, the
  cases, the solver options, the sensors; computed by `_batch._fingerprint`);
- `code`: the bladejax version and a sha256 of the source of every `bladejax/_*.py` module, so
  that a folder written by other code (an upgrade, an edit) is never read as current;
- `chunks`: the sha256 of every chunk file.

Rules:

- Every file is replaced atomically (`_files.atomic_write`): a kill never leaves half a file.
  Chunk files have one writer, `write_chunk`, for the client and the Dask workers alike.
- A chunk is trusted only if its bytes hash to the manifest's sha256 and it reads back with the
  expected arrays and rows. A missing, truncated or corrupted chunk is named in a warning and its
  cases are solved again. A chunk the manifest does not list yet (the run was killed in the
  milliseconds between renaming the chunk and rewriting the manifest) is adopted if it reads
  back whole (the zip's CRC-32 of every array) and is then listed.
- A damaged manifest, or one written by other code or for another study, is refused with a
  message that names the folder and what to do; `Checkpoint(folder, recompute_stale=True)` discards the chunks of
  other code (or of a damaged manifest) and solves everything again in the same folder.
- One run at a time: an exclusive `fcntl.flock` on `.lock`, held for the whole run and released
  by the kernel when the process ends however it ends (kill -9 included), so a second process
  pointed at the same folder is refused at once instead of interleaving writes. (flock is
  advisory and local: on some network filesystems it does not exclude other machines.)
- SIGTERM (what a batch scheduler sends before it kills a job) ends the run after the chunk in
  progress is written, with `Interrupted`; a rerun resumes.
"""

import fcntl
import hashlib
import io
import json
import os
import signal
import threading
from pathlib import Path

import numpy as np

from .. import _version
from .._files import _remove, atomic_write_bytes, writable_folder
from .._validate import warn_user

MANIFEST = "manifest.json"
LOCK = ".lock"
FORMAT = 2  # format 1 (before the code and the chunk checksums were recorded): other code


KEY = "{fingerprint}"  # in a Checkpoint's folder path: replaced by the study's fingerprint


def keyed_folder(folder: str | os.PathLike, fingerprint: str) -> Path:
    """`folder` with every `{fingerprint}` in its path replaced by the first 16 hex digits of
    the study's fingerprint: a root that holds one folder per study (e.g. "cache/grid-
    {fingerprint}"), so that asking for a study again finds its chunks, and another study gets
    a folder of its own instead of being refused by this one's manifest."""
    return Path(str(folder).replace(KEY, fingerprint[:16]))


class Interrupted(RuntimeError):
    """A run stopped by SIGTERM; the chunks finished before it are kept in its folder."""


def _hash_sources() -> str:
    """sha256 of the source of every private module of bladejax, `bladejax/**/_*.py` (paths
    inside the package and bytes, sorted)."""
    h = hashlib.sha256()
    package = Path(__file__).parents[1]
    for path in sorted(package.rglob("_*.py")):
        name = path.relative_to(package).as_posix()
        h.update(name.encode() + b"\0" + path.read_bytes() + b"\0")
    return h.hexdigest()


# Hashed once, when bladejax is imported (it imports every module then), so the hash is that of
# the code this process runs, even if the files are edited while it runs.
_SOURCE_SHA256 = _hash_sources()


def _source_hash() -> str:
    return _SOURCE_SHA256


def code_identity() -> dict:
    """The code that computes the numbers: bladejax's version and the hash of its source."""
    return {"version": _version.__version__, "source_sha256": _source_hash()}


def _describe(code: dict | None) -> str:
    if not code:
        return "an older bladejax (before checkpoints recorded their code)"
    return f"bladejax {code.get('version')!s} (source {str(code.get('source_sha256'))[:12]})"


def _sha256(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def chunk_name(start: int, stop: int) -> str:
    """The file of the chunk of cases [start, stop): named by its case range, so a resume with
    another chunk size recomputes instead of mixing ranges."""
    return f"cases_{start:08d}_{stop:08d}.npz"


def write_chunk(path: str | os.PathLike, arrays: dict) -> str:
    """Write a chunk's arrays to `path` (npz) atomically, through `_files.atomic_write_bytes`
    (a temporary name that no `cases_*.npz` glob matches, then one rename); return the sha256
    of its bytes. The one writer of chunk files: the client's `CheckpointStore.save` and the
    Dask workers' tasks (`_executor._chunk_task`) both call it."""
    buffer = io.BytesIO()
    np.savez(buffer, **arrays)
    data = buffer.getvalue()
    atomic_write_bytes(path, data, "checkpoint chunk")
    return _sha256(data)


class CheckpointStore:
    """One run's hold on a checkpoint folder: use as a context manager around the chunk loop.

    Creating it checks the folder (writable, not in use, manifest intact and from this code and
    this study) before anything is solved; `load` and `save` move chunks; `stop_if_asked`
    raises `Interrupted` after a SIGTERM.
    """

    def __init__(self, folder: str | os.PathLike, fingerprint: str, n_cases: int, *,
                 recompute_stale: bool = False):
        self.folder = writable_folder(folder, "checkpoint_dir")
        self._lock = self._acquire_lock()
        try:
            # Temporary files of a run that was killed mid-write (SIGKILL): with the lock held
            # no other run is writing here, so they are nobody's and can go.
            for stale in self.folder.glob(".*.partial"):
                _remove(stale)
            self._manifest = self._open_manifest(fingerprint, n_cases, recompute_stale)
            self._write_manifest()
        except BaseException:
            self._release()
            raise
        self._stop = None
        self._previous_handler = None

    # ---- lock ----------------------------------------------------------------------------

    def _acquire_lock(self):
        f = open(self.folder / LOCK, "a+")
        try:
            fcntl.flock(f.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError as err:
            f.seek(0)
            holder = f.read().strip() or "unknown"
            f.close()
            raise BlockingIOError(
                err.errno, f"checkpoint_dir {str(self.folder)!r} is in use by another bladejax "
                           f"run (pid {holder}); two runs writing one folder would mix their "
                           "chunks. Wait for that run to end (its chunks are then reused), or "
                           "give this run another folder.") from None
        f.seek(0)
        f.truncate()
        f.write(str(os.getpid()))
        f.flush()
        return f

    def _release(self):
        if self._lock is not None:
            self._lock.close()  # closing the file releases the flock
            self._lock = None

    # ---- manifest ------------------------------------------------------------------------

    def _chunk_files(self) -> list[Path]:
        return sorted(self.folder.glob("cases_*.npz"))

    def _discard(self) -> None:
        """Remove the chunks and the manifest (only the files this module writes)."""
        for path in self._chunk_files():
            path.unlink(missing_ok=True)
        (self.folder / MANIFEST).unlink(missing_ok=True)

    def _open_manifest(self, fingerprint: str, n_cases: int, recompute_stale: bool) -> dict:
        code = code_identity()
        fresh = {"format": FORMAT, "fingerprint": fingerprint, "code": code,
                 "n_cases": int(n_cases), "chunks": {}}
        path = self.folder / MANIFEST
        again = ("Delete the folder, or rerun with Checkpoint(folder, recompute_stale=True) "
                 "(command line: --recompute-stale) to discard its chunks and solve every case "
                 "again in it.")
        if not path.exists():
            orphans = self._chunk_files()
            if orphans and not recompute_stale:
                raise ValueError(
                    f"checkpoint_dir {str(self.folder)!r} holds {len(orphans)} chunk files but no "
                    f"{MANIFEST}, so nothing says which study or code wrote them. " + again)
            self._discard()
            return fresh
        try:
            manifest = json.loads(path.read_text())
            why = _manifest_problem(manifest)
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as err:
            why = f"unreadable: {err}"
        if why is not None:
            if recompute_stale:
                self._discard()
                return fresh
            raise ValueError(
                f"checkpoint_dir {str(self.folder)!r}: {MANIFEST} is damaged ({why}), so its "
                f"{len(self._chunk_files())} chunk files cannot be verified. " + again)
        if manifest.get("format") != FORMAT or manifest.get("code") != code:
            if recompute_stale:
                self._discard()
                return fresh
            raise ValueError(
                f"checkpoint_dir {str(self.folder)!r} was written by other code: "
                f"{_describe(manifest.get('code'))}; this is {_describe(code)}. Its numbers may "
                "differ from what this code computes, so they are not reused. " + again)
        if manifest["fingerprint"] != fingerprint or manifest["n_cases"] != int(n_cases):
            raise ValueError(f"checkpoint_dir {str(self.folder)!r} holds a different study; use "
                             "a new folder or delete it.")
        return manifest

    def _write_manifest(self) -> None:
        data = json.dumps(self._manifest, indent=1, sort_keys=True).encode()
        atomic_write_bytes(self.folder / MANIFEST, data, f"checkpoint manifest of {self.folder}")

    # ---- chunks --------------------------------------------------------------------------

    def load(self, name: str, fields, rows: int) -> dict | None:
        """The arrays of chunk `name` if it is intact (else None: solve it), with `fields`
        present and `rows` entries along their first axis."""
        path = self.folder / name
        expected = self._manifest["chunks"].get(name)
        if not path.exists():
            if expected is not None:
                warn_user(f"checkpoint chunk {str(path)!r} is missing (the manifest lists "
                          f"it); its {rows} cases are solved again.")
            return None
        try:
            data = path.read_bytes()
        except OSError as err:
            warn_user(f"checkpoint chunk {str(path)!r} cannot be read ({err}); its {rows} "
                      "cases are solved again.")
            return None
        if expected is not None and _sha256(data) != expected:
            warn_user(f"checkpoint chunk {str(path)!r} is damaged (its sha256 differs from "
                      f"the manifest's: truncated or corrupted, {len(data)} bytes); its "
                      f"{rows} cases are solved again.")
            return None
        arrays = _read_npz(data, fields, rows)
        if isinstance(arrays, str):
            warn_user(f"checkpoint chunk {str(path)!r} is damaged ({arrays}); its {rows} "
                      "cases are solved again.")
            return None
        if expected is None:  # finished just before a kill: whole, so adopt it
            self._manifest["chunks"][name] = _sha256(data)
            self._write_manifest()
        return arrays

    def save(self, name: str, arrays: dict) -> None:
        """Write chunk `name` atomically and record its sha256 in the manifest."""
        self._manifest["chunks"][name] = write_chunk(self.folder / name, arrays)
        self._write_manifest()

    # ---- SIGTERM -------------------------------------------------------------------------

    def __enter__(self):
        if threading.current_thread() is threading.main_thread():
            self._previous_handler = signal.signal(signal.SIGTERM, self._on_signal)
        return self

    def _on_signal(self, signum, frame):
        # Only a flag: the chunk being solved (inside XLA, where Python cannot stop it anyway)
        # is finished and written before the run stops, so nothing computed is thrown away.
        self._stop = signal.Signals(signum).name

    def stop_if_asked(self, done: int, total: int) -> None:
        """After a chunk is written: raise `Interrupted` if a SIGTERM came."""
        if self._stop is not None:
            n = len(self._manifest["chunks"])
            raise Interrupted(f"stopped by {self._stop} after {done} of {total} cases; the "
                              f"{n} finished chunks are kept in {str(self.folder)!r}. Run the "
                              "same command again to resume.")

    def __exit__(self, *exc):
        if self._previous_handler is not None:
            signal.signal(signal.SIGTERM, self._previous_handler)
            self._previous_handler = None
        self._release()
        return False


def _manifest_problem(manifest) -> str | None:
    """Why a parsed manifest cannot be used, or None. (Format 1 passes: it is other code.)"""
    if not isinstance(manifest, dict):
        return f"not a JSON object but {type(manifest).__name__}"
    if not isinstance(manifest.get("fingerprint"), str):
        return "no fingerprint"
    if not isinstance(manifest.get("n_cases"), int):
        return "no case count"
    if manifest.get("format") == FORMAT:
        chunks = manifest.get("chunks")
        if not isinstance(chunks, dict) or not all(
                isinstance(k, str) and isinstance(v, str) for k, v in chunks.items()):
            return "no chunk checksums"
        if not isinstance(manifest.get("code"), dict):
            return "no code identity"
    return None


def _read_npz(data: bytes, fields, rows: int) -> dict | str:
    """The arrays of an npz file's bytes, or why they cannot be used (a str)."""
    try:
        with np.load(io.BytesIO(data)) as npz:  # reading a member checks its CRC-32
            arrays = {k: npz[k] for k in fields}
    except Exception as err:  # noqa: BLE001 - damage can surface as any error; never crash on it
        return f"unreadable: {type(err).__name__}: {err}"
    bad = [k for k, a in arrays.items() if a.ndim == 0 or a.shape[0] != rows]
    if bad:
        return f"arrays {bad} do not have {rows} rows"
    return arrays
