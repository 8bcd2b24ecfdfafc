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

from pipelines._cli import ArgumentParser, PipelineError, add_config_flags, config_kwargs, ensure_writable_dir, run_cli
from pipelines.picking import DEFAULT_PLANNER, RoundConfig, RoundResult, log_file_name, run_round

__all__ = ["DEFAULT_PLANNER", "PickConfig", "build_parser", "main", "pick"]


@dataclass
class PickConfig(RoundConfig):
    """One closed-loop round (see :class:`pipelines.picking.RoundConfig` for the other fields)."""

    place: str = "bin"  # pick carries each lifted object to the bin (evaluate parks it: the protocol's removal)
    log_dir: str | None = "logs"  # folder for the round's MCAP log; None: no log
    viewer: bool = False  # show the round in the MuJoCo viewer (needs a display)

    def __post_init__(self):
        super().__post_init__()
        if self.viewer and not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
            raise PipelineError("--viewer needs a display, and none is set (DISPLAY is empty): run without "
                                "--viewer and watch the MCAP log instead (python -m pipelines.replay LOG --video)")


def pick(cfg: PickConfig, out=None) -> RoundResult:
    """Run one round, printing one line per attempt and a summary to ``out`` (default: stdout)."""
    out = out or sys.stdout
    print(f"scene={cfg.scene} planner={cfg.planner} seed={cfg.seed} objects={cfg.n_objects}", file=out)
    choice = cfg.inference_choice()
    if choice is not None:
        print(choice.line(), file=out)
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
    add_config_flags(p, RoundConfig, defaults={"place": "bin"})
    p.add_argument("--log-dir", default="logs", help="folder for the round's MCAP log (default: logs)")
    p.add_argument("--no-log", action="store_true", help="do not write an MCAP log")
    p.add_argument("--viewer", action="store_true", help="show the round in the MuJoCo viewer (needs a display)")
    return p


def _sigint_at_a_safe_point() -> None:
    """The first Ctrl-C stops the round at its next physics step (log closed, exit 130); a second one at once."""
    import signal

    from pipelines.picking.round import _INTERRUPT, request_interrupt

    def handler(signum, frame):
        if _INTERRUPT.is_set():
            raise KeyboardInterrupt
        request_interrupt()

    signal.signal(signal.SIGINT, handler)


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    _sigint_at_a_safe_point()
    pick(PickConfig(**config_kwargs(args, RoundConfig), log_dir=None if args.no_log else args.log_dir,
                    viewer=args.viewer))
    return 0


if __name__ == "__main__":
    sys.exit(run_cli(main))
