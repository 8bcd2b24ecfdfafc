"""Closed-loop pick demo: clear a table in MuJoCo, one line per attempt.

Examples::

    python -m pipelines.pick --scene clutter
    python -m pipelines.pick --scene single --planner oracle --seed 3
    python -m pipelines.pick --scene clutter --objects 8 --objects-dir my_meshes/ --object-scale 0.001
"""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Sequence
from dataclasses import dataclass

from pipelines._cli import ArgumentParser, PipelineError, ensure_writable_dir, run_cli
from pipelines.episode import RoundConfig, RoundResult, log_file_name, run_round
from pipelines.planners import PLANNERS
from scenes.scene import scene_names

DEFAULT_PLANNER = "ranet"


@dataclass
class PickConfig(RoundConfig):
    """One closed-loop round (see :class:`pipelines.episode.RoundConfig` for the other fields)."""

    log_dir: str | None = "logs"  # folder for the round's MCAP log; None: no log
    viewer: bool = False  # show the round in the MuJoCo viewer (needs a display)

    def __post_init__(self):
        super().__post_init__()
        if self.viewer and not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
            raise PipelineError("--viewer needs a display, and none is set (DISPLAY is empty): run without "
                                "--viewer and watch the MCAP log instead (python -m pipelines.replay LOG --video)")
        if self.objects_dir is not None and not os.path.isdir(self.objects_dir):
            raise PipelineError(f"objects dir {self.objects_dir!r} does not exist")


def pick(cfg: PickConfig, out=None) -> RoundResult:
    """Run one round, printing one line per attempt and a summary to ``out`` (default: stdout)."""
    out = out or sys.stdout
    print(f"scene={cfg.scene} planner={cfg.planner} seed={cfg.seed} objects={cfg.n_objects}", file=out)
    log_path = None
    if cfg.log_dir is not None:
        log_path = os.path.join(ensure_writable_dir(cfg.log_dir), log_file_name(cfg))
    result = run_round(cfg, on_attempt=lambda a: print(a.line(), file=out, flush=True), log_path=log_path,
                       viewer=cfg.viewer)
    print(result.summary_line(), file=out)
    if log_path is not None:
        print(f"log: {log_path} (replay: python -m pipelines.replay {log_path} --summary)", file=out)
    return result


def build_parser() -> argparse.ArgumentParser:
    p = ArgumentParser(prog="python -m pipelines.pick", description=__doc__.split("\n")[0])
    add_round_args(p)
    p.add_argument("--log-dir", default="logs", help="folder for the round's MCAP log (default: logs)")
    p.add_argument("--no-log", action="store_true", help="do not write an MCAP log")
    p.add_argument("--viewer", action="store_true", help="show the round in the MuJoCo viewer (needs a display)")
    return p


def add_round_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--scene", default="clutter", help=f"one of: {', '.join(scene_names())}")
    p.add_argument("--planner", default=DEFAULT_PLANNER, help=f"one of: {', '.join(PLANNERS)}")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--objects", type=int, default=None, help="number of objects (default: the scene's)")
    p.add_argument("--objects-dir", default=None, help="folder of .obj/.stl meshes to use as objects")
    p.add_argument("--object-scale", type=float, default=1.0, help="scale applied to user meshes")
    p.add_argument("--checkpoint", default=None, help="RANET checkpoint (run folder or model.safetensors)")


def round_kwargs(args: argparse.Namespace) -> dict:
    if args.planner not in PLANNERS:
        raise PipelineError(f"unknown planner {args.planner!r}; valid planners: {', '.join(PLANNERS)}")
    return dict(scene=args.scene, planner=args.planner, seed=args.seed, objects=args.objects,
                objects_dir=args.objects_dir, object_scale=args.object_scale, checkpoint=args.checkpoint)


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    pick(PickConfig(**round_kwargs(args), log_dir=None if args.no_log else args.log_dir, viewer=args.viewer))
    return 0


if __name__ == "__main__":
    sys.exit(run_cli(main))
