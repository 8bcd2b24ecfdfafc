"""Re-rendered videos and stills of an episode log: one viewpoint or a 2 x 2 grid, with or without overlays.

The logged states (and resets) are set on a model rebuilt from ``model.mjb`` and rendered with
``mujoco.Renderer``. One viewpoint (:func:`pipelines.recording.views.resolve_view`: a model camera, a virtual
one, ``--view`` or ``--follow``), or ``grid``: the observation camera with the overlays | ``side`` / the
chosen viewpoint (``perspective`` by default) | the quality map with the candidates and the list of attempts,
each panel half the width and half the height of the video.
"""

from __future__ import annotations

import os

import numpy as np

from pipelines.common.files import ensure_writable_dir
from pipelines.recording.errors import LogError
from pipelines.recording.overlay import (
    AttemptSpan,
    attempt_spans,
    draw_caption,
    draw_chosen,
    draw_overhead,
    draw_view_label,
    info_panel,
    span_at,
)
from pipelines.recording.reader import EpisodeLog
from pipelines.recording.replay import DEFAULT_CAMERA, _initial, _resets_by_step, _sigs
from pipelines.recording.views import TCP_SITE, View, model_camera_names, rendered_camera, resolve_view
from robot.visual import scene_option

MAX_FPS = 1000.0  # [frames/s] more frames than simulation steps (2 ms) would repeat states
VIDEO_SUFFIXES = (".mp4", ".m4v", ".mov", ".avi", ".mkv")
IMAGE_SUFFIXES = (".png",)


def _check_output(path: str, suffixes: tuple[str, ...], what: str) -> None:
    """A one-line LogError for an output path OpenCV cannot write (a folder, an unknown extension)."""
    if os.path.isdir(path):
        raise LogError(f"{what} output {path!r} is a folder; give a file name ending in {suffixes[0]}")
    if not path.lower().endswith(suffixes):
        raise LogError(f"{what} output {path!r} must end in one of {', '.join(suffixes)}")


def _even_size(width: int, height: int, m, what: str) -> tuple[int, int]:
    w = min(int(width), int(m.vis.global_.offwidth))
    h = min(int(height), int(m.vis.global_.offheight))
    w, h = w - w % 2, h - h % 2
    if w < 2 or h < 2:
        raise LogError(f"{what} size {width}x{height} is too small")
    return w, h


class Painter:
    """Draws the frames of one video (or still) from the state of ``data``; ``close()`` when done."""

    def __init__(self, log: EpisodeLog, model, camera: str | None = None, view=None, follow: bool = False,
                 overlay: bool = False, grid: bool = False, width: int = 640, height: int = 480):
        import mujoco as mj

        chosen = camera is not None or view is not None or follow
        if model.ncam == 0 and not chosen and not grid:
            raise LogError(f"{log.path}: the model has no cameras to render from (use --view or --camera perspective)")
        self.log, self.model, self.grid, self.overlay = log, model, grid, overlay or grid
        self.spans: list[AttemptSpan] = attempt_spans(log) if self.overlay else []
        self.n_attempts = len(log.events)
        self.K_log = log.calibration.K if log.calibration is not None else None
        self.obs_camera = log.calibration.camera if log.calibration is not None else DEFAULT_CAMERA
        main = resolve_view(model, camera, view, follow) if chosen or not grid else None
        if grid:
            pw, ph = _even_size(width // 2, height // 2, model, "grid panel")
            names = set(model_camera_names(model))
            over = resolve_view(model, self.obs_camera if self.obs_camera in names else None) if model.ncam else \
                resolve_view(model, "perspective")
            third = main if main is not None else resolve_view(model, "perspective")
            self.views = [over, resolve_view(model, "side"), third]
            self.size = (2 * pw, 2 * ph)
        else:
            pw, ph = _even_size(width, height, model, "video")
            self.views = [main]
            self.size = (pw, ph)
        self.panel = (pw, ph)
        self.renderer = mj.Renderer(model, ph, pw)
        self.option = scene_option(model)  # the Panda meshes instead of the capsules, if the model has them
        self._mj = mj

    def close(self) -> None:
        self.renderer.close()

    def _render(self, view: View, data, t: float, span) -> np.ndarray:
        view.update(self.renderer, data, self.option)
        img = self.renderer.render().copy()
        if not self.overlay:
            return img
        K, T = rendered_camera(self.renderer, *self.panel)
        if view.is_model_camera and view.name == self.obs_camera:
            draw_overhead(img, span, K, T, self.K_log, self.n_attempts, t)
        else:
            draw_chosen(img, span, K, T, label=not self.grid)
            if not self.grid:
                draw_caption(img, span, self.n_attempts, t)
        if self.grid:
            draw_view_label(img, view.name)
        return img

    def frame(self, data) -> np.ndarray:
        """The RGB frame (H, W, 3) of the current state of ``data`` (kinematics already computed)."""
        t = float(data.time)
        span = span_at(self.spans, t) if self.overlay else None
        if not self.grid:
            return self._render(self.views[0], data, t, span)
        pw, ph = self.panel
        out = np.empty((2 * ph, 2 * pw, 3), dtype=np.uint8)
        out[:ph, :pw] = self._render(self.views[0], data, t, span)
        out[:ph, pw:] = self._render(self.views[1], data, t, span)
        out[ph:, :pw] = self._render(self.views[2], data, t, span)
        out[ph:, pw:] = info_panel(ph, pw, self.spans, span, self.K_log)
        return out


def _replay_states(log: EpisodeLog, mj, m, d):
    """Set each logged state on ``d`` in turn (the initial one first) and yield after each."""
    step_sig, input_sig, full_sig = _sigs(log)
    _initial(log, mj, m, d, full_sig)
    resets = _resets_by_step(log)
    yield
    for rec in log.steps:
        if rec.inputs is not None:
            mj.mj_setState(m, d, rec.inputs, input_sig)
        if rec.state is not None:
            mj.mj_setState(m, d, rec.state, step_sig)
        d.time = rec.time
        for r in resets.get(rec.step, []):
            mj.mj_setState(m, d, r.state, full_sig)
        yield


def render_video(log: EpisodeLog, out: str, camera: str | None = None, fps: float = 25.0, width: int = 640,
                 height: int = 480, *, view=None, follow: bool = False, overlay: bool = False,
                 grid: bool = False, model=None) -> int:
    """Re-render the logged states into ``out`` (mp4v) at ``fps``; returns the number of frames.

    ``camera``: a model camera or a virtual one (``perspective``, ``side``), default the overhead camera;
    ``view``: a free camera (``"az,el,dist[,x,y,z]"`` or a ``FreeView``); ``follow``: a free camera whose lookat
    is the ``tcp`` site; ``overlay``: draw the grasps, the quality inset and the captions; ``grid``: 2 x 2 panels;
    ``model``: the model to draw the states with (default the log's; e.g. its display copy with the Panda meshes,
    ``pipelines.picking.display``), same state layout as the log's.
    """
    import cv2
    import mujoco as mj

    if not (isinstance(fps, int | float) and 0 < fps <= MAX_FPS):
        raise LogError(f"--fps must be a number in (0, {MAX_FPS:g}], got {fps}")
    _check_output(out, VIDEO_SUFFIXES, "video")
    m = model if model is not None else log.load_model()
    painter = Painter(log, m, camera, view, follow, overlay, grid, width, height)
    stem, ext = os.path.splitext(out)
    tmp = f"{stem}.tmp{ext}"  # the container follows the extension: keep it; renamed once complete
    done = False
    try:
        ensure_writable_dir(os.path.dirname(os.path.abspath(out)))
        level = cv2.utils.logging.getLogLevel()
        cv2.utils.logging.setLogLevel(cv2.utils.logging.LOG_LEVEL_SILENT)  # its failure is our one line
        try:
            writer = cv2.VideoWriter(tmp, cv2.VideoWriter_fourcc(*"mp4v"), float(fps), painter.size)
        finally:
            cv2.utils.logging.setLogLevel(level)
        if not writer.isOpened():
            raise LogError(f"cannot write video {out!r} (OpenCV could not open an mp4v writer)")
        d = mj.MjData(m)
        period, n, next_t = 1.0 / float(fps), 0, None
        try:
            for _ in _replay_states(log, mj, m, d):
                if next_t is None:
                    next_t = float(d.time)
                while float(d.time) >= next_t - 1e-9:
                    mj.mj_forward(m, d)
                    writer.write(cv2.cvtColor(painter.frame(d), cv2.COLOR_RGB2BGR))
                    n += 1
                    next_t += period
        finally:
            writer.release()
        os.replace(tmp, out)
        done = True
    finally:
        painter.close()
        if not done and os.path.exists(tmp):
            os.remove(tmp)
    return n


def still_time(log: EpisodeLog, at_attempt: int) -> tuple[AttemptSpan, float]:
    """The attempt ``at_attempt`` (its index in the log) and the sim time to show it at: the moment the
    ``tcp`` site is lowest during the attempt (the grasp), or the middle of the attempt without that site."""
    import mujoco as mj

    spans = [s for s in attempt_spans(log) if s.event is not None]
    by_index = {s.index: s for s in spans}
    if at_attempt not in by_index:
        valid = ", ".join(str(i) for i in sorted(by_index)) or "none (the log has no attempts)"
        raise LogError(f"--at-attempt {at_attempt}: no such attempt in {log.path}; attempts: {valid}")
    span = by_index[at_attempt]
    m = log.load_model()
    site = mj.mj_name2id(m, mj.mjtObj.mjOBJ_SITE, TCP_SITE)
    if site < 0:
        return span, 0.5 * (span.start + span.end)
    d = mj.MjData(m)
    best_t, best_z = 0.5 * (span.start + span.end), np.inf
    for _ in _replay_states(log, mj, m, d):
        t = float(d.time)
        if t > span.end + 1e-9:
            break
        if t >= span.start - 1e-9:
            mj.mj_kinematics(m, d)
            z = float(d.site_xpos[site][2])
            if z < best_z - 1e-6:
                best_t, best_z = t, z
    return span, best_t


def render_still(log: EpisodeLog, at_time: float | None = None, camera: str | None = None, width: int = 640,
                 height: int = 480, *, view=None, follow: bool = False, overlay: bool = False,
                 grid: bool = False, model=None) -> tuple[float, np.ndarray]:
    """One frame (RGB) of what :func:`render_video` draws, at the first logged state at or after ``at_time``
    [s of sim time] (None: the initial state); returns (its time, the image). ``model``: as for
    :func:`render_video`."""
    import mujoco as mj

    m = model if model is not None else log.load_model()
    painter = Painter(log, m, camera, view, follow, overlay, grid, width, height)
    try:
        d = mj.MjData(m)
        for _ in _replay_states(log, mj, m, d):
            if at_time is None or float(d.time) >= at_time - 1e-9:
                break
        mj.mj_forward(m, d)
        return float(d.time), painter.frame(d)
    finally:
        painter.close()


def write_png(path: str, rgb: np.ndarray) -> None:
    import cv2

    _check_output(path, IMAGE_SUFFIXES, "image")
    ensure_writable_dir(os.path.dirname(os.path.abspath(path)))
    try:
        ok = cv2.imwrite(path, cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))
    except cv2.error as exc:
        raise LogError(f"cannot write image {path!r}: {str(exc).strip().splitlines()[-1][:160]}") from None
    if not ok:
        raise LogError(f"cannot write image {path!r} (OpenCV could not encode it; use a .png name)")
