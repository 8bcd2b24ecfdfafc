"""Command-line flags declared once, on the config dataclass fields that users may set.

A library config marks a field as a flag with ``field(default=..., metadata=flag("help text"))``; the entry
points build their parsers from those fields (``add_config_flags`` of the CLI layer), so a round option is
spelled out in exactly one place, whichever command takes it.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence


def flag(help: str, *, name: str | None = None, type: Callable | None = None,  # noqa: A002 - argparse's names
         choices: Sequence[str] | Callable[[], Sequence[str]] | None = None, metavar: str | None = None) -> dict:
    """Field metadata that makes a config field a command-line flag.

    Args:
        help: the flag's help text.
        name: the flag (default: ``--`` + the field name with ``_`` as ``-``).
        type: the value's parser (default: the type of the field's default, ``str`` for None).
        choices: valid values shown in the help (validation stays in ``__post_init__``, so that a bad value
            gives the library's error naming the valid choices); a callable is called when the parser is built.
        metavar: the value's name in the usage line.
    """
    return {"flag": {"help": help, "name": name, "type": type, "choices": choices, "metavar": metavar}}
