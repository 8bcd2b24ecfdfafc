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

import math
import os
import sys
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from pipelines._cli import ArgumentParser, PipelineError, ensure_writable_dir, run_cli
from pipelines.episode_log import EpisodeLog, read_log

DEFAULT_CAMERA = "overhead"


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


@dataclass
class VerifyResult:
    steps: int = 0  # steps re-simulated
    compared: int = 0  # logged states compared
    max_abs_diff: float = 0.0
    first_mismatch_step: int | None = None
    resets: int = 0  # logged full states restored (initial one included)
    unverified_steps: list[int] = field(default_factory=list)  # steps followed by an untracked state change
    ok: bool = True

    def line(self) -> str:
        res = "OK" if self.ok else "MISMATCH"
        s = (f"verify: {res}: {self.steps} steps re-simulated, {self.compared} logged states compared,"
             f" max abs difference {self.max_abs_diff:.3g}, {self.resets} logged states restored")
        if self.first_mismatch_step is not None:
            s += f", first mismatch at step {self.first_mismatch_step}"
        if self.unverified_steps:
            s += f", {len(self.unverified_steps)} step(s) not checkable (untracked state change)"
        return s


@dataclass
class ReplayResult:
    log: EpisodeLog
    verify: VerifyResult | None = None
    video_frames: int = 0


def _resets_by_step(log: EpisodeLog) -> dict[int, list]:
    out: dict[int, list] = {}
    for r in log.resets:
        out.setdefault(r.step, []).append(r)
    return out


def _initial(log: EpisodeLog, mj, m, d, full_sig: int) -> list:
    """Restore the state before the first step; return the resets applied at step 0."""
    at0 = [r for r in log.resets if r.step == 0]
    if not at0 and log.initial_state is None:
        raise PipelineError(f"{log.path}: the log holds no initial state")
    if not at0:
        mj.mj_setState(m, d, log.initial_state, full_sig)
    for r in at0:
        mj.mj_setState(m, d, r.state, full_sig)
    return at0


def _sigs(log: EpisodeLog) -> tuple[int, int, int]:
    rp = log.replay
    return int(rp["step_state_sig"]), int(rp["input_sig"]), int(rp["full_state_sig"])


def verify(log: EpisodeLog, tolerance: float = 0.0) -> VerifyResult:
    """Re-simulate ``log`` from its initial state with its controls and compare the logged states."""
    import mujoco as mj

    m = log.load_model()
    d = mj.MjData(m)
    step_sig, input_sig, full_sig = _sigs(log)
    res = VerifyResult()
    res.resets = len(_initial(log, mj, m, d, full_sig))
    resets = _resets_by_step(log)
    buf = np.zeros(mj.mj_stateSize(m, step_sig))
    expected = 1
    for rec in log.steps:
        if rec.step != expected:
            raise PipelineError(f"{log.path}: step {expected} is missing from the log (found step {rec.step})")
        expected += 1
        if rec.ctrl.size != m.nu:
            raise PipelineError(f"{log.path}: step {rec.step} has {rec.ctrl.size} controls, the model {m.nu}")
        d.ctrl[:] = rec.ctrl
        if rec.inputs is not None:
            mj.mj_setState(m, d, rec.inputs, input_sig)
        mj.mj_step(m, d)
        res.steps += 1
        here = resets.get(rec.step, [])
        untracked = any(r.auto for r in here)
        if untracked:
            res.unverified_steps.append(rec.step)
        elif rec.state is not None:
            mj.mj_getState(m, d, buf, step_sig)
            diff = float(np.max(np.abs(buf - rec.state))) if buf.size else 0.0
            diff = max(diff, abs(float(d.time) - rec.time))
            if not math.isfinite(diff):
                diff = math.inf
            res.compared += 1
            if diff > res.max_abs_diff:
                res.max_abs_diff = diff
            if diff > tolerance and res.first_mismatch_step is None:
                res.first_mismatch_step = rec.step
        for r in here:
            mj.mj_setState(m, d, r.state, full_sig)
            res.resets += 1
    res.ok = res.first_mismatch_step is None
    return res


def render_video(log: EpisodeLog, out: str, camera: str = DEFAULT_CAMERA, fps: float = 25.0, width: int = 640,
                 height: int = 480) -> int:
    """Re-render the logged states from ``camera`` into ``out`` (mp4v); returns the number of frames."""
    import cv2
    import mujoco as mj

    from scenes.camera import camera_id

    if not fps > 0:
        raise PipelineError(f"--fps must be positive, got {fps}")
    m = log.load_model()
    if m.ncam == 0:
        raise PipelineError(f"{log.path}: the model has no cameras to render from")
    cam = camera_id(m, camera)
    w = min(int(width), int(m.vis.global_.offwidth))
    h = min(int(height), int(m.vis.global_.offheight))
    w, h = w - w % 2, h - h % 2
    if w < 2 or h < 2:
        raise PipelineError(f"video size {width}x{height} is too small")
    ensure_writable_dir(os.path.dirname(os.path.abspath(out)))
    d = mj.MjData(m)
    step_sig, input_sig, full_sig = _sigs(log)
    _initial(log, mj, m, d, full_sig)
    resets = _resets_by_step(log)
    writer = cv2.VideoWriter(out, cv2.VideoWriter_fourcc(*"mp4v"), float(fps), (w, h))
    if not writer.isOpened():
        raise PipelineError(f"cannot write video {out!r} (OpenCV could not open an mp4v writer)")
    renderer = mj.Renderer(m, h, w)
    n = 0
    period = 1.0 / float(fps)

    def emit():
        nonlocal n
        mj.mj_forward(m, d)
        renderer.update_scene(d, camera=cam)
        writer.write(cv2.cvtColor(renderer.render(), cv2.COLOR_RGB2BGR))
        n += 1

    try:
        next_t = float(d.time)
        emit()
        next_t += period
        for rec in log.steps:
            if rec.inputs is not None:
                mj.mj_setState(m, d, rec.inputs, input_sig)
            if rec.state is not None:
                mj.mj_setState(m, d, rec.state, step_sig)
            d.time = rec.time
            for r in resets.get(rec.step, []):
                mj.mj_setState(m, d, r.state, full_sig)
            while float(d.time) >= next_t - 1e-9:
                emit()
                next_t += period
    finally:
        renderer.close()
        writer.release()
    return n


def summary_lines(log: EpisodeLog) -> list[str]:
    md = log.metadata
    size = os.path.getsize(log.path)
    status = "complete" if log.truncated is None else f"TRUNCATED ({log.truncated})"
    lines = [f"log: {log.path} ({size / 1e6:.2f} MB, {status})"]
    keys = ("scene", "planner", "seed", "objects", "checkpoint", "checkpoint_sha256")
    lines.append("round: " + " ".join(f"{k}={md[k]}" for k in keys if md.get(k) is not None))
    if isinstance(md.get("versions"), dict):
        lines.append("versions: " + " ".join(f"{k}={v}" for k, v in md["versions"].items()))
    sim_t = log.steps[-1].time if log.steps else 0.0
    auto = sum(r.auto for r in log.resets)
    lines.append(f"steps: {len(log.steps)} (sim {sim_t:.2f} s), frames: {log.topics.get('/camera/rgb', 0)},"
                 f" state resets: {len(log.resets)} ({auto} untracked), attempts: {len(log.events)}")
    totals: dict[str, float] = {}
    for ev in log.events:
        t = ev.get("timings") or {}
        for k, v in t.items():
            totals[k] = totals.get(k, 0.0) + float(v)
        res = "success" if ev.get("success") else f"failure ({ev.get('reason') or '?'})"
        timing = ", ".join(f"{k} {float(v):.2f}" for k, v in t.items() if k != "total")
        lines.append(f"attempt {ev.get('index', '?')}: {res:<22} object={ev.get('object') or '-'}"
                     f" shape={ev.get('shape') or '-'} tried={ev.get('candidates_tried', 0)}"
                     f" t={float(t.get('total', 0.0)):.2f}s ({timing})")
    n_ok = sum(bool(ev.get("success")) for ev in log.events)
    if log.events:
        lines.append(f"result: {n_ok}/{len(log.events)} grasps succeeded")
        lines.append("timings [s]: " + ", ".join(f"{k} {v:.2f}" for k, v in totals.items()))
    if log.end is not None:
        lines.append(f"recorder: {log.end.get('status', '?')}")
    return lines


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
