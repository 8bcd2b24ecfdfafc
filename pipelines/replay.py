"""Replay an MCAP episode log: ``python -m pipelines.replay LOG.mcap [--summary] [--video OUT.mp4] [--verify]``.

- ``--summary`` (the default when nothing else is asked): metadata, attempts, results, timings.
- ``--video OUT.mp4``: rebuild the model from the log's attachment, set the logged states and re-render them
  with ``mujoco.Renderer`` at ``--fps`` (mp4v). Viewpoint: ``--camera NAME`` (the model's cameras and the
  virtual ``perspective`` and ``side``), ``--view az,el,dist[,x,y,z]`` (a free camera) or ``--follow`` (a free
  camera on the gripper's ``tcp``). ``--overlay`` draws the grasps, the quality map and a caption per attempt;
  ``--grid`` renders overhead | side / perspective (or the chosen view) | quality map + attempts.
- ``--frame-png OUT.png [--at-attempt K]``: one still of the same picture (at attempt K's grasp).
- ``--arm auto|meshes|capsules`` (videos and stills): ``auto`` draws the arm with the Franka Panda meshes when the
  ``panda-meshes`` extra is installed and the round's scene can be rebuilt from the log (it must compile to the
  logged model byte for byte), else with its own capsules; ``meshes`` insists (an error says why not).
- ``--verify``: rebuild the model, re-simulate from the initial state with the logged controls (restoring the
  logged full states where something other than ``mj_step`` changed the state) and compare every logged state.
  Exit code 1 if they differ by more than ``--tolerance`` (0: bit-exact, as on the machine that recorded).

A truncated log replays as far as it goes, with a warning on stderr. A file that is not MCAP, empty or not an
episode log is a one-line error with exit code 2.
"""

from __future__ import annotations

import math
import sys
from collections.abc import Sequence
from dataclasses import dataclass

from pipelines._cli import ArgumentParser, run_cli
from pipelines.recording import (
    DEFAULT_CAMERA,
    VIRTUAL_CAMERAS,
    LogError,
    ReplayResult,
    parse_view,
    read_log,
    render_still,
    render_video,
    still_time,
    summary_lines,
    verify,
    write_png,
)
from robot.visual import has_panda_meshes, panda_meshes_available
from scenes.scene import SCENES


@dataclass
class ReplayConfig:
    log: str
    summary: bool = False
    video: str | None = None  # output .mp4 path
    camera: str | None = None  # None: the overhead camera (or the free camera of view/follow)
    view: str | None = None  # "azimuth,elevation,distance[,lookat_x,lookat_y,lookat_z]"
    follow: bool = False
    overlay: bool = False
    grid: bool = False
    frame_png: str | None = None  # output .png path of one still
    at_attempt: int | None = None  # the still's attempt (None: the initial state)
    fps: float = 25.0
    width: int = 640  # [px] capped by the model's offscreen buffer (a grid panel: half of it)
    height: int = 480
    verify: bool = False
    tolerance: float = 0.0  # max abs difference allowed by --verify
    arm: str = "auto"  # auto | meshes | capsules: how videos and stills draw the arm (ARM_LOOKS)


ARM_LOOKS = ("auto", "meshes", "capsules")


def _view_name(cfg: ReplayConfig) -> str:
    name = "follow" if cfg.follow else (f"view {cfg.view}" if cfg.view else cfg.camera)
    if cfg.grid:
        return f"grid: overhead, side, {name or 'perspective'}, quality + attempts"
    return (f"camera {name or DEFAULT_CAMERA}" if name == cfg.camera else name) + (", overlays" if cfg.overlay else "")


def replay(cfg: ReplayConfig) -> ReplayResult:
    """Run the actions of ``cfg`` on one log; prints to stdout, warnings to stderr."""
    if not (math.isfinite(cfg.tolerance) and cfg.tolerance >= 0):  # NaN would make every comparison pass
        raise LogError(f"--tolerance must be a finite number >= 0, got {cfg.tolerance}")
    if cfg.view is not None:
        parse_view(cfg.view)  # a bad --view fails before the log is read
    if cfg.at_attempt is not None and not cfg.frame_png:
        raise LogError(f"--at-attempt {cfg.at_attempt} needs --frame-png OUT.png")
    if cfg.arm not in ARM_LOOKS:
        raise LogError(f"unknown --arm {cfg.arm!r}; valid: {', '.join(ARM_LOOKS)}")
    log = read_log(cfg.log)
    try:
        out = _actions(cfg, log)
    except LogError as exc:  # one line: what went wrong, and that the log is cut short if it is
        if log.truncated is None:
            raise
        raise LogError(f"{exc} (the log is truncated: {log.truncated})") from None
    if log.truncated is not None:
        print(f"warning: {cfg.log} is truncated ({log.truncated}); replaying the {len(log.steps)} steps it holds",
              file=sys.stderr)
    return out


def _actions(cfg: ReplayConfig, log) -> ReplayResult:
    out = ReplayResult(log)
    if cfg.summary or not (cfg.video or cfg.verify or cfg.frame_png):
        print("\n".join(summary_lines(log)))
    look = dict(view=cfg.view, follow=cfg.follow, overlay=cfg.overlay, grid=cfg.grid)
    notes: list[str] = []  # printed once everything asked for is done (an error stays one line)
    if cfg.frame_png:
        at = None if cfg.at_attempt is None else still_time(log, cfg.at_attempt)[1]
        look["model"] = _drawing_model(cfg, log, notes)
        t, img = render_still(log, at, cfg.camera, cfg.width, cfg.height, **look)
        write_png(cfg.frame_png, img)
        print(f"frame: {cfg.frame_png} ({img.shape[1]}x{img.shape[0]}, t={t:.3f} s, {_view_name(cfg)})")
    if cfg.video:
        if "model" not in look:
            look["model"] = _drawing_model(cfg, log, notes)
        out.video_frames = render_video(log, cfg.video, cfg.camera, cfg.fps, cfg.width, cfg.height, **look)
        print(f"video: {cfg.video} ({out.video_frames} frames at {cfg.fps:g} fps, {_view_name(cfg)})")
    if cfg.verify:
        out.verify = verify(log, cfg.tolerance)
        print(out.verify.line())
    for note in notes:
        print(f"note: {note}", file=sys.stderr)
    return out


def _drawing_model(cfg: ReplayConfig, log, notes: list[str]):
    """The log's model, or its display copy with the Panda meshes (``--arm``); why not goes to ``notes``."""
    model = log.load_model()
    if cfg.arm == "capsules" or has_panda_meshes(model):
        return model
    scene = log.metadata.get("scene")
    if cfg.arm == "auto" and not (panda_meshes_available() and isinstance(scene, str) and scene in SCENES):
        return model  # without the extra, or not a round of a registered scene: the capsules, quietly
    from pipelines.picking.display import logged_display_model  # builds scenes: only when asked to

    shown = logged_display_model(log.metadata, model, log.model_mjb)
    if shown.model is not None:
        return shown.model
    if cfg.arm == "meshes":
        raise LogError(f"--arm meshes: {shown.why}")
    if shown.of_round:  # a round's log that should have had them: say why the capsules show
        notes.append(f"the arm is drawn with its capsules: {shown.why}")
    return model


def build_parser() -> ArgumentParser:
    p = ArgumentParser(prog="python -m pipelines.replay", description=__doc__.split("\n")[0])
    p.add_argument("log", help="MCAP episode log")
    p.add_argument("--summary", action="store_true", help="print metadata, attempts, results and timings")
    p.add_argument("--video", metavar="OUT.mp4", help="re-render the logged states into this video")
    virtual = ", ".join(VIRTUAL_CAMERAS)
    p.add_argument("--camera", metavar="NAME", help=f"camera for --video/--frame-png: the model's or a virtual one"
                   f" ({virtual}); default {DEFAULT_CAMERA}")
    p.add_argument("--view", metavar="AZ,EL,DIST[,X,Y,Z]",
                   help="free camera: azimuth, elevation [deg, negative looks down], distance [m], lookat [m]")
    p.add_argument("--follow", action="store_true", help="free camera keeping the gripper's tcp at its lookat")
    p.add_argument("--overlay", action="store_true",
                   help="draw the chosen grasp, the other candidates, the quality map and a caption per attempt")
    p.add_argument("--grid", action="store_true",
                   help="2x2 panels: overhead with overlays | side / perspective (or the view) | quality + attempts")
    p.add_argument("--frame-png", metavar="OUT.png", help="write one still of the video's picture")
    p.add_argument("--at-attempt", type=int, metavar="K", help="the still shows attempt K at its grasp")
    p.add_argument("--fps", type=float, default=25.0, help="video frame rate (default 25)")
    p.add_argument("--width", type=int, default=640, help="video width [px] (default 640)")
    p.add_argument("--height", type=int, default=480, help="video height [px] (default 480)")
    p.add_argument("--arm", choices=ARM_LOOKS, default="auto",
                   help="draw the arm with the Franka Panda meshes (needs the panda-meshes extra) or its capsules; "
                        "auto: the meshes where possible (default)")
    p.add_argument("--verify", action="store_true", help="re-simulate from the logged controls and compare states")
    p.add_argument("--tolerance", type=float, default=0.0, help="max abs difference allowed by --verify (default 0)")
    return p


def main(argv: Sequence[str] | None = None) -> int:
    a = build_parser().parse_args(argv)
    cfg = ReplayConfig(log=a.log, summary=a.summary, video=a.video, camera=a.camera, view=a.view, follow=a.follow,
                       overlay=a.overlay, grid=a.grid, frame_png=a.frame_png, at_attempt=a.at_attempt, fps=a.fps,
                       width=a.width, height=a.height, verify=a.verify, tolerance=a.tolerance, arm=a.arm)
    res = replay(cfg)
    return 1 if res.verify is not None and not res.verify.ok else 0


if __name__ == "__main__":
    sys.exit(run_cli(main))
