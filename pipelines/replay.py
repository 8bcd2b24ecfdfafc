"""Replay an MCAP episode log: ``python -m pipelines.replay LOG.mcap [--summary] [--video OUT.mp4] [--verify]``.

- ``--summary`` (the default when nothing else is asked): metadata, attempts, results, timings.
- ``--video OUT.mp4 [--camera NAME]``: rebuild the model from the log's attachment, set the logged states and
  re-render them with ``mujoco.Renderer`` at ``--fps`` (mp4v).
- ``--verify``: rebuild the model, re-simulate from the initial state with the logged controls (restoring the
  logged full states where something other than ``mj_step`` changed the state) and compare every logged state.
  Exit code 1 if they differ by more than ``--tolerance`` (0: bit-exact, as on the machine that recorded).

A truncated log replays as far as it goes, with a warning on stderr. A file that is not MCAP, empty or not an
episode log is a one-line error with exit code 2.
"""

from __future__ import annotations

import sys
from collections.abc import Sequence
from dataclasses import dataclass

from pipelines._cli import ArgumentParser, run_cli
from pipelines.recording import DEFAULT_CAMERA, ReplayResult, read_log, render_video, summary_lines, verify


@dataclass
class ReplayConfig:
    log: str
    summary: bool = False
    video: str | None = None  # output .mp4 path
    camera: str = DEFAULT_CAMERA
    fps: float = 25.0
    width: int = 640  # [px] capped by the model's offscreen buffer
    height: int = 480
    verify: bool = False
    tolerance: float = 0.0  # max abs difference allowed by --verify


def replay(cfg: ReplayConfig) -> ReplayResult:
    """Run the actions of ``cfg`` on one log; prints to stdout, warnings to stderr."""
    log = read_log(cfg.log)
    if log.truncated is not None:
        print(f"warning: {cfg.log} is truncated ({log.truncated}); replaying the {len(log.steps)} steps it holds",
              file=sys.stderr)
    out = ReplayResult(log)
    if cfg.summary or not (cfg.video or cfg.verify):
        print("\n".join(summary_lines(log)))
    if cfg.video:
        out.video_frames = render_video(log, cfg.video, cfg.camera, cfg.fps, cfg.width, cfg.height)
        print(f"video: {cfg.video} ({out.video_frames} frames at {cfg.fps:g} fps, camera {cfg.camera})")
    if cfg.verify:
        out.verify = verify(log, cfg.tolerance)
        print(out.verify.line())
    return out


def build_parser() -> ArgumentParser:
    p = ArgumentParser(prog="python -m pipelines.replay", description=__doc__.split("\n")[0])
    p.add_argument("log", help="MCAP episode log")
    p.add_argument("--summary", action="store_true", help="print metadata, attempts, results and timings")
    p.add_argument("--video", metavar="OUT.mp4", help="re-render the logged states into this video")
    p.add_argument("--camera", default=DEFAULT_CAMERA, help=f"camera name for --video (default {DEFAULT_CAMERA})")
    p.add_argument("--fps", type=float, default=25.0, help="video frame rate (default 25)")
    p.add_argument("--width", type=int, default=640, help="video width [px] (default 640)")
    p.add_argument("--height", type=int, default=480, help="video height [px] (default 480)")
    p.add_argument("--verify", action="store_true", help="re-simulate from the logged controls and compare states")
    p.add_argument("--tolerance", type=float, default=0.0, help="max abs difference allowed by --verify (default 0)")
    return p


def main(argv: Sequence[str] | None = None) -> int:
    a = build_parser().parse_args(argv)
    cfg = ReplayConfig(log=a.log, summary=a.summary, video=a.video, camera=a.camera, fps=a.fps, width=a.width,
                       height=a.height, verify=a.verify, tolerance=a.tolerance)
    res = replay(cfg)
    return 1 if res.verify is not None and not res.verify.ok else 0


if __name__ == "__main__":
    sys.exit(run_cli(main))
