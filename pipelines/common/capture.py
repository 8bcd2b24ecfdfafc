"""What C libraries write straight to file descriptor 2 (MuJoCo's, OpenCV's and libpng's messages), caught.

A user error must be one line on stderr; a library that prints its own diagnostics before failing would add
lines of its own. :func:`captured_stderr` collects them so that the caller can fold them into its error, or
let them through when the call succeeded.
"""

from __future__ import annotations

import contextlib
import os
import sys
import tempfile
from collections.abc import Iterator


class Captured:
    text: str = ""

    def line(self, limit: int = 200) -> str:
        """The captured text on one line (whitespace runs collapsed), at most ``limit`` characters."""
        return " ".join(self.text.split())[:limit]

    def release(self) -> None:
        """Write the captured text to stderr after all (the call it came from succeeded)."""
        if self.text:
            sys.stderr.write(self.text)
            sys.stderr.flush()


@contextlib.contextmanager
def captured_stderr() -> Iterator[Captured]:
    """Redirect descriptor 2 to a temporary file while the block runs; the text is in ``.text`` afterwards.

    Without a usable descriptor 2 nothing is redirected (and ``.text`` stays empty)."""
    out = Captured()
    try:
        sys.stderr.flush()
        saved = os.dup(2)
    except (OSError, ValueError, AttributeError):
        yield out
        return
    with tempfile.TemporaryFile() as tmp:
        os.dup2(tmp.fileno(), 2)
        try:
            yield out
        finally:
            os.dup2(saved, 2)
            os.close(saved)
            tmp.seek(0)
            out.text = tmp.read(16384).decode("utf-8", errors="replace")
