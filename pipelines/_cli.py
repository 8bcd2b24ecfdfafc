"""The command-line layer of the ``python -m pipelines.X`` entry points.

Entry points only parse, call the library and print. User mistakes (unknown scene, missing file, corrupt
checkpoint...) raised by any package become one line on stderr and exit code 2, never a traceback;
programming errors still raise with a full traceback. Parsers are built from the config dataclasses' fields
marked with :func:`pipelines.common.flags.flag`.
"""

from __future__ import annotations

import argparse
import dataclasses
import errno
import os
import sys
from collections.abc import Callable, Iterable, Sequence

# MuJoCo reads MUJOCO_GL at import time; headless machines need EGL.
if not os.environ.get("DISPLAY"):
    os.environ.setdefault("MUJOCO_GL", "egl")

from pipelines.common.files import ensure_writable_dir, require_file  # noqa: E402
from pipelines.errors import USER_ERRORS, PipelineError  # noqa: E402
from scenes.errors import SceneError  # noqa: E402

__all__ = ["USER_ERRORS", "ArgumentParser", "PipelineError", "Progress", "UsageError", "add_config_flags",
           "config_kwargs", "ensure_writable_dir", "require_file", "run_cli"]


class UsageError(PipelineError):
    """A command line that argparse refused (unknown flag, bad value, missing argument)."""


class ArgumentParser(argparse.ArgumentParser):
    """The one parser of every entry point: a usage error raises :class:`UsageError`, which :func:`run_cli` turns
    into one line on stderr and exit code 2 (as every other user mistake; ``--help`` still prints and exits 0)."""

    def error(self, message: str):  # noqa: D401 - argparse API
        raise UsageError(f"{message} (see {self.prog} --help)")


_FULL = (errno.ENOSPC, errno.EFBIG, errno.EDQUOT)  # out of space: the one OSError every writer can meet


def run_cli(main: Callable[[Sequence[str] | None], int | None], argv: Sequence[str] | None = None) -> int:
    """Run ``main(argv)`` turning user errors into one stderr line and exit code 2."""
    prog = os.path.basename(sys.argv[0]) if sys.argv and sys.argv[0] else "pipelines"
    try:
        rc = main(argv)
    except USER_ERRORS as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:
        if exc.errno not in _FULL:
            raise
        where = f" {exc.filename!r}" if exc.filename else ""
        print(f"error: cannot write{where}: {exc.strerror} (the disk is full or a file size limit was reached); "
              "what was written before it stays valid", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"{prog}: interrupted", file=sys.stderr)
        return 130
    return 0 if rc is None else int(rc)


def families_arg(text: str) -> tuple[str, ...]:
    """argparse type of ``--holdout-families``: names or groups (``scenes.objects.resolve_families``)."""
    from scenes.objects import resolve_families

    try:
        return resolve_families(text)
    except SceneError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


class Progress:
    """A tqdm bar on stderr that opens when the library says it starts (``on_start(total, done)``), so that an
    input error is reported before any bar is drawn; ``warn`` writes above the bar. A context manager."""

    def __init__(self, desc: str, unit: str = "round"):
        self.desc, self.unit, self.bar = desc, unit, None

    def on_start(self, total: int, done: int) -> None:
        from tqdm import tqdm

        self.bar = tqdm(total=total, initial=done, desc=self.desc, unit=self.unit, file=sys.stderr)

    def advance(self, to: int | None = None, **postfix) -> None:
        """Move to ``to`` (or one further) and show ``postfix``."""
        if self.bar is None:
            return
        if postfix:
            self.bar.set_postfix(**postfix)
        self.bar.update((to - self.bar.n) if to is not None else 1)

    def warn(self, message: str) -> None:
        from tqdm import tqdm

        tqdm.write(message, file=sys.stderr)

    def __enter__(self) -> Progress:
        return self

    def __exit__(self, *exc) -> None:
        if self.bar is not None:
            self.bar.close()


def _flag_fields(cls) -> list[dataclasses.Field]:
    return [f for f in dataclasses.fields(cls) if "flag" in f.metadata]


def add_config_flags(parser: argparse.ArgumentParser, cls, defaults: dict | None = None,
                     exclude: Iterable[str] = ()) -> None:
    """Add a flag for every field of dataclass ``cls`` declared with ``flag(...)``.

    ``defaults`` overrides a field's default for this command (e.g. evaluate's scene), ``exclude`` leaves
    fields out. A ``bool`` field whose default is False becomes a store-true switch.
    """
    defaults = defaults or {}
    skip = set(exclude)
    for f in _flag_fields(cls):
        if f.name in skip:
            continue
        meta = f.metadata["flag"]
        name = meta["name"] or "--" + f.name.replace("_", "-")
        default = defaults.get(f.name, f.default if f.default is not dataclasses.MISSING else None)
        choices = meta["choices"]
        choices = choices() if callable(choices) else choices
        help_ = meta["help"] + (f" (one of: {', '.join(choices)})" if choices else "")
        if default not in (None, False, "") and not isinstance(default, bool):
            help_ += f" (default: {default})"
        if isinstance(f.default, bool) and not f.default:
            parser.add_argument(name, dest=f.name, action="store_true", default=bool(default), help=help_)
            continue
        typ = meta["type"] or (type(f.default) if f.default not in (None, dataclasses.MISSING) else str)
        parser.add_argument(name, dest=f.name, type=typ, default=default, help=help_, metavar=meta["metavar"])


def config_kwargs(args: argparse.Namespace, cls, exclude: Iterable[str] = ()) -> dict:
    """The values of ``cls``'s flag fields in parsed ``args``, to build the config with ``cls(**kwargs)``."""
    skip = set(exclude)
    return {f.name: getattr(args, f.name) for f in _flag_fields(cls) if f.name not in skip and hasattr(args, f.name)}
