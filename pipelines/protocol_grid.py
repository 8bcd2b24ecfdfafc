"""Clutter removal at the field's protocol: scene x planner x depth noise, seed blocks, gap to the sim-oracle.

Every cell (``OUT/<scene>_<planner>_<noise>/``) is one ``pipelines.evaluate`` run of ``--seed-blocks`` blocks of
``--rounds`` rounds with the same seeds for every cell; ``OUT/grid.md`` tabulates grasp success and declutter
with their pooled Wilson 95 % intervals, the mean ± std over the blocks, the no-feasible-grasp stops and the gap
to the ``sim-oracle`` row, beside published simulated figures for context; ``OUT/grid.json`` holds the figures
and the command that reproduces each cell, ``OUT/grid.png`` plots them. Rerunning the same command resumes where
it stopped (finished cells are read back, no round is run twice).

Examples::

    python -m pipelines.protocol_grid --out runs/protocol --scenes pile,packed --planners ranet,sim-oracle \\
        --depth-noise none,gaussian --rounds 100 --seed-blocks 5 --workers 2      # the field's protocol
    python -m pipelines.protocol_grid --out runs/protocol_quick --scenes pile --planners oracle,naive \\
        --depth-noise none --rounds 5 --seed-blocks 2                                # a quick look
    python -m pipelines.protocol_grid --out runs/protocol_ckpt --scenes packed --planners ranet,sim-oracle \\
        --checkpoint runs/train_x --objects 5 --seed 2000000
"""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Sequence

from pipelines._cli import ArgumentParser, Progress, add_config_flags, config_kwargs, run_cli
from pipelines.study.grid import GRID_MD, GridConfig, run_grid

_LIST_FIELDS = ("scenes", "planners", "depth_noise")


def build_parser() -> argparse.ArgumentParser:
    p = ArgumentParser(prog="python -m pipelines.protocol_grid", description=__doc__.split("\n")[0])
    defaults = {f: ",".join(GridConfig.__dataclass_fields__[f].default) for f in _LIST_FIELDS}  # parsed by type
    add_config_flags(p, GridConfig, defaults=defaults)
    p.set_defaults(out=None)
    return p


def run(cfg: GridConfig) -> dict:
    """The grid with one progress bar over all its rounds (stderr) and warnings above it."""
    with Progress("grid rounds") as bar:
        def on_round(cell: str, _ep: dict, finished: list[dict]) -> None:  # finished: the cell's rounds so far
            n = sum(len(e["attempts"]) for e in finished)
            bar.advance(cell=cell, success=f"{sum(e['successes'] for e in finished)}/{n}")

        def on_cell(rec: dict, _summary: dict) -> None:
            bar.warn(f"{rec['cell']}: grasp success {100 * rec['grasp_success_rate']:.1f}%, declutter "
                     f"{100 * rec['declutter_rate']:.1f}% ({rec['rounds']} rounds)")

        return run_grid(cfg, on_cell=on_cell, on_round=on_round, on_start=bar.on_start, warn=bar.warn)


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.out is None:
        parser.error("the following arguments are required: --out")
    grid = run(GridConfig(**config_kwargs(args, GridConfig)))
    print(f"{len(grid['cells'])} cells, seeds {grid['seeds']} -> {os.path.join(args.out, GRID_MD)}")
    return 0


if __name__ == "__main__":
    sys.exit(run_cli(main))
