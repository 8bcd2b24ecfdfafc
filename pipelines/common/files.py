"""Output folders, input files and atomic JSON, with errors that name the path."""

from __future__ import annotations

import contextlib
import json
import os

from pipelines.errors import PipelineError
from ranet.jsonio import finite_or_null

REPO_ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


def ensure_writable_dir(path: str | os.PathLike) -> str:
    """Create ``path`` if needed and check it is writable; raise :class:`PipelineError` otherwise."""
    path = os.fspath(path)
    try:
        os.makedirs(path, exist_ok=True)
    except OSError as exc:
        raise PipelineError(f"cannot create output folder {path!r}: {exc.strerror}") from None
    if not os.access(path, os.W_OK):
        raise PipelineError(f"output folder {path!r} is not writable")
    return path


def require_file(path: str | os.PathLike, what: str) -> str:
    """Return ``path`` if it is a readable file, else raise :class:`PipelineError`."""
    path = os.fspath(path)
    if not os.path.isfile(path):
        raise PipelineError(f"{what} {path!r} does not exist")
    if not os.access(path, os.R_OK):
        raise PipelineError(f"{what} {path!r} is not readable")
    return path


def write_json_atomic(path: str | os.PathLike, obj, indent: int | None = 2) -> str:
    """Write ``obj`` as JSON to ``path`` through a temporary file and a rename: readers never see half a file.

    NumPy values and other objects are written with ``str`` (or ``tolist``) rather than failing; NaN and
    infinities are written as ``null`` (valid JSON: ``NaN`` is not).
    """
    path = os.fspath(path)
    tmp = path + ".tmp"
    try:
        with open(tmp, "w") as f:
            json.dump(finite_or_null(obj), f, indent=indent, default=_json_default, allow_nan=False)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except OSError as exc:
        try:
            os.remove(tmp)
        except OSError:
            pass
        raise PipelineError(f"cannot write {path!r}: {exc.strerror}") from None
    return path


def read_json(path: str | os.PathLike) -> dict | None:
    """The JSON object in ``path``, or None if it is missing or unreadable."""
    try:
        with open(path) as f:
            return json.load(f)
    except (OSError, ValueError):
        return None


def relative_path(path: str | os.PathLike, start: str | os.PathLike | None = None) -> str:
    """``path`` relative to ``start`` (default: the repository root) when it lies inside it, else as given.

    Committed results name their files this way, so that they mean the same on every clone.
    """
    path = os.fspath(path)
    start = os.path.abspath(os.fspath(start) if start is not None else REPO_ROOT)
    full = os.path.abspath(path)
    if full == start or full.startswith(start + os.sep):
        return os.path.relpath(full, start)
    return path


@contextlib.contextmanager
def folder_lock(folder: str | os.PathLike, what: str, error: type[Exception] = PipelineError):
    """Hold an exclusive lock on ``folder`` (its ``.lock`` file) while the block runs: a second writer pointed
    at the same folder is refused with ``error`` at once instead of interleaving its lines with the first's.
    The lock dies with its process (``flock``), so a killed run never leaves a folder locked."""
    import fcntl

    path = os.path.join(os.fspath(folder), ".lock")
    f = open(path, "a+")
    try:
        fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        f.seek(0)
        holder = f.read().strip() or "another process"
        f.close()
        raise error(f"{os.fspath(folder)!r} is being written by another {what} ({holder}); wait for it to finish "
                    "or use another output folder") from None
    f.seek(0)
    f.truncate()
    f.write(f"{what}, pid {os.getpid()}")
    f.flush()
    try:
        yield path
    finally:
        fcntl.flock(f, fcntl.LOCK_UN)
        f.close()


def _json_default(o):
    if hasattr(o, "tolist"):
        return o.tolist()
    return str(o)
