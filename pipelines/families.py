"""List the object families (name, group, held out of training, sizes) and render a gallery of them.

Examples::

    python -m pipelines.families
    python -m pipelines.families --families household --png docs/families.png
"""

from __future__ import annotations

import sys
from collections.abc import Sequence

from pipelines._cli import ArgumentParser, ensure_writable_dir, families_arg, run_cli
from pipelines.study.gallery import family_table, render_gallery


def build_parser() -> ArgumentParser:
    p = ArgumentParser(prog="python -m pipelines.families", description=__doc__.split("\n")[0])
    p.add_argument("--families", type=families_arg, default=None, help="families or groups to show (default all)")
    p.add_argument("--png", default=None, help="render a gallery of the families into this PNG")
    p.add_argument("--per-family", type=int, default=2, help="objects per family in the gallery")
    p.add_argument("--seed", type=int, default=0)
    return p


def main(argv: Sequence[str] | None = None) -> int:
    import os

    a = build_parser().parse_args(argv)
    rows = family_table()
    chosen = a.families or tuple(r["family"] for r in rows)
    for r in rows:
        if r["family"] in chosen:
            print(f"{r['family']:<9} {r['group']:<9} {'held-out' if r['held_out'] else 'seen':<8} {r['doc']}")
    if a.png:
        ensure_writable_dir(os.path.dirname(os.path.abspath(a.png)))
        n = render_gallery(a.png, tuple(chosen), a.per_family, a.seed)
        print(f"wrote {a.png} ({n} objects)")
    return 0


if __name__ == "__main__":
    sys.exit(run_cli(main))
