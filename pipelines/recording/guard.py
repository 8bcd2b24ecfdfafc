"""What keeps an episode log valid when things go wrong: the file guard (:class:`GuardedFile`: a failed write
stops the recorder with one error, the file keeps its valid prefix), the registry of open recorders finished at
interpreter exit (:func:`track`), and SIGTERM turned into ``SystemExit`` while a file is open
(:func:`sigterm_to_exit`)."""

from __future__ import annotations

import atexit
import os
import signal
import threading
import weakref


class GuardedFile:
    """The MCAP file as the SDK's writer sees it: the first failed write (disk full, file size limit) is kept
    in ``error`` and every later write or seek only moves a virtual position, so the SDK neither fails nor
    prints per message; the recorder then stops with one :class:`LogError`, and the file keeps its valid prefix."""

    def __init__(self, path: str, allow_overwrite: bool):
        self._f = open(path, "wb" if allow_overwrite else "xb")  # noqa: SIM115 - closed in close()
        self.error: OSError | None = None
        self._pos = self._size = 0  # the virtual position and size once a write failed

    def _fail(self, exc: OSError, at: int | None = None) -> None:
        self.error = exc
        if at is None:
            try:
                at = self._f.tell()
            except (OSError, ValueError):
                at = 0
        self._pos = self._size = at

    def write(self, data) -> int:
        if self.error is None:
            start = self._f.tell()
            try:
                return self._f.write(data)
            except OSError as exc:
                self._fail(exc, start)
        self._pos += len(data)
        self._size = max(self._size, self._pos)
        return len(data)

    def seek(self, offset: int, whence: int = 0) -> int:
        if self.error is None:
            try:
                return self._f.seek(offset, whence)
            except OSError as exc:
                self._fail(exc)
        self._pos = offset + (0, self._pos, self._size)[whence]
        return self._pos

    def tell(self) -> int:
        return self._f.tell() if self.error is None else self._pos

    def flush(self) -> None:
        if self.error is None:
            try:
                self._f.flush()
            except OSError as exc:
                self._fail(exc)

    def close(self) -> None:
        try:
            self._f.close()
        except OSError as exc:
            self.error = self.error or exc


_OPEN: weakref.WeakSet = weakref.WeakSet()  # recorders whose file is open, finished at interpreter exit


def track(recorder) -> None:
    """Finish ``recorder`` (``recorder.close(reason=...)``) at interpreter exit unless :func:`untrack` ed first;
    only in the process that opened it (``recorder._pid``): a forked child never finishes its parent's file."""
    _OPEN.add(recorder)


def untrack(recorder) -> None:
    _OPEN.discard(recorder)


def _close_all_open() -> None:
    for rec in list(_OPEN):
        if rec._pid == os.getpid():  # a forked child never finishes its parent's file
            rec.close(reason="closed at interpreter exit")


atexit.register(_close_all_open)


def sigterm_to_exit():
    """Turn SIGTERM into ``SystemExit`` (main thread only), so that an open file is closed properly when the
    process is terminated; returns the handler to give back to :func:`restore_sigterm` (None: nothing changed)."""
    if threading.current_thread() is not threading.main_thread():
        return None
    try:
        return signal.signal(signal.SIGTERM, _raise_exit)
    except (ValueError, OSError):
        return None


def restore_sigterm(old) -> None:
    """Give SIGTERM back the handler :func:`sigterm_to_exit` replaced (nothing for None)."""
    if old is None:
        return
    try:
        signal.signal(signal.SIGTERM, old)
    except (ValueError, OSError):
        pass


def _raise_exit(signum, frame):  # pragma: no cover - exercised by process termination
    raise SystemExit(128 + signum)
