"""Shared plumbing for the ``python -m pipelines.X`` entry points.

User mistakes (unknown scene, missing file, corrupt checkpoint...) become one line on stderr and exit
code 2, never a traceback. Programming errors still raise with a full traceback.
"""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Callable, Sequence

# MuJoCo reads MUJOCO_GL at import time; headless machines need EGL.
if not os.environ.get("DISPLAY"):
    os.environ.setdefault("MUJOCO_GL", "egl")

from ranet.errors import RanetError  # noqa: E402
from robot.errors import RobotError  # noqa: E402
from scenes.errors import SceneError  # noqa: E402


class PipelineError(Exception):
    """A user mistake detected by a pipeline (bad flag combination, unwritable folder...)."""


USER_ERRORS: tuple[type[BaseException], ...] = (
    PipelineError,
    RanetError,
    RobotError,
    SceneError,
)


class ArgumentParser(argparse.ArgumentParser):
    """``argparse`` parser whose usage errors are one line on stderr and exit code 2."""

    def error(self, message: str):  # noqa: D401 - argparse API
        print(f"error: {message} (see {self.prog} --help)", file=sys.stderr)
        sys.exit(2)


def run_cli(main: Callable[[Sequence[str] | None], int | None], argv: Sequence[str] | None = None) -> int:
    """Run ``main(argv)`` turning user errors into one stderr line and exit code 2."""
    prog = os.path.basename(sys.argv[0]) if sys.argv and sys.argv[0] else "pipelines"
    try:
        rc = main(argv)
    except USER_ERRORS as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"{prog}: interrupted", file=sys.stderr)
        return 130
    return 0 if rc is None else int(rc)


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
