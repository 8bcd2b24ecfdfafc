"""Write the README's measured tables from the committed JSON (figures generated, never copied).

Examples::

    python -m pipelines.figures            # rewrite every <!-- figures:NAME --> block of README.md
    python -m pipelines.figures --check    # exit 1 and name the blocks that differ from their sources
"""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Sequence

from pipelines._cli import ArgumentParser, require_file, run_cli
from pipelines.study.figures import ROOT, render, stale_blocks


def build_parser() -> argparse.ArgumentParser:
    p = ArgumentParser(prog="python -m pipelines.figures", description=__doc__.split("\n")[0])
    p.add_argument("--readme", default=os.path.join(ROOT, "README.md"), help="the file to rewrite (default README.md)")
    p.add_argument("--check", action="store_true", help="only check: exit 1 if a block differs from its sources")
    return p


def main(argv: Sequence[str] | None = None) -> int:
    a = build_parser().parse_args(argv)
    with open(require_file(a.readme, "README")) as f:
        text = f.read()
    if a.check:
        stale = stale_blocks(text)
        for name in stale:
            print(f"{a.readme}: figures block {name!r} differs from its sources (python -m pipelines.figures)")
        return 1 if stale else 0
    new = render(text)
    with open(a.readme + ".tmp", "w") as f:
        f.write(new)
    os.replace(a.readme + ".tmp", a.readme)
    print(f"{a.readme}: {'rewritten' if new != text else 'unchanged'}")
    return 0


if __name__ == "__main__":
    sys.exit(run_cli(main))
