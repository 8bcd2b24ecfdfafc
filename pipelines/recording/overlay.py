"""Overlays of the replay videos: the attempts on a timeline, and what is drawn on each frame.

- :func:`attempt_spans`: each attempt of the log with its plan (candidates, quality map) and its result; the
  plan that belongs to an attempt is the last one logged before its ``/events`` message (file order).
- :func:`draw_overhead`: on the camera the observations came from: the other candidates (thin, yellow; the
  best ``MAX_CANDIDATES``) from ``/grasps/candidates``, the chosen grasp (green; red when the attempt failed)
  with its opening and yaw, the quality map as an inset, the caption.
- :func:`draw_chosen`: the chosen grasp projected into any view (rectangle at the grasp height and the approach
  line from above), for the free and side views.
- :func:`info_panel`: the quality map with the candidates and the list of attempts (the grid's 4th panel).

Images are RGB uint8 (H, W, 3), drawn in place with OpenCV.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from pipelines.recording.reader import CandidateSet, EpisodeLog, MapRecord
from pipelines.recording.views import project_points

GREEN, RED, YELLOW, WHITE, BLACK = (40, 230, 60), (235, 50, 40), (255, 205, 30), (255, 255, 255), (0, 0, 0)
APPROACH_M = 0.10  # [m] the approach line drawn above the grasp (about the pre-grasp height)
JAW_MIN_M = 0.012  # [m] the drawn rectangle's extent along the jaws, at least
MAX_CANDIDATES = 10  # the best this many candidates of a plan are drawn (the planners' fall-backs are many)


@dataclass
class AttemptSpan:
    """One attempt (or a last plan that was not executed: ``event`` None) between ``start`` and ``end`` [s]."""

    index: int
    start: float
    end: float
    event: dict | None
    candidates: CandidateSet | None = None
    quality: MapRecord | None = None

    @property
    def grasp(self) -> dict | None:
        g = (self.event or {}).get("grasp")
        return g if isinstance(g, dict) and "position" in g else None

    @property
    def chosen_rank(self) -> int | None:
        n = (self.event or {}).get("candidates_tried")
        return int(n) - 1 if isinstance(n, int | float) and n >= 1 else None

    @property
    def success(self) -> bool | None:
        return None if self.event is None else bool(self.event.get("success"))

    def caption(self, n_attempts: int) -> str:
        if self.event is None:
            return f"plan after attempt {self.index - 1}: no feasible grasp executed" if self.index else \
                "plan: no feasible grasp executed"
        ev = self.event
        res = "success" if ev.get("success") else f"failure ({ev.get('reason') or '?'})"
        obj = f" {ev['object']}" if ev.get("object") else ""
        return f"[{self.index + 1}/{n_attempts}] attempt {self.index}: {res}{obj}"


def attempt_spans(log: EpisodeLog) -> list[AttemptSpan]:
    """The attempts of ``log`` in order, each with the candidates and quality map planned for it."""
    cands = sorted(log.candidates, key=lambda c: c.seq)
    maps = sorted(log.quality_maps, key=lambda q: q.seq)
    seqs = log.event_seq if len(log.event_seq) == len(log.events) else [None] * len(log.events)
    spans: list[AttemptSpan] = []
    t_prev, seq_prev = (log.steps[0].time - 1e-9 if log.steps else 0.0), -1

    def last_before(items, seq_hi, t_hi):
        hits = [x for x in items if x.seq > seq_prev and (x.seq < seq_hi if seq_hi is not None else x.time <= t_hi)]
        return hits[-1] if hits else None

    for i, ev in enumerate(log.events):
        t_end = float(ev.get("time", t_prev))
        c, q = last_before(cands, seqs[i], t_end), last_before(maps, seqs[i], t_end)
        start = c.time if c is not None else t_prev
        spans.append(AttemptSpan(int(ev.get("index", i)), start, t_end, ev, c, q))
        t_prev = t_end
        seq_prev = seqs[i] if seqs[i] is not None else max([x.seq for x in (c, q) if x is not None], default=seq_prev)
    tail = [x for x in cands if x.seq > seq_prev]
    if tail:
        qs = [x for x in maps if x.seq > seq_prev]
        spans.append(AttemptSpan(len(log.events), tail[-1].time, math.inf, None, tail[-1], qs[-1] if qs else None))
    return spans


def span_at(spans: list[AttemptSpan], t: float) -> AttemptSpan | None:
    """The attempt under way at sim time ``t`` (the last one once all are over)."""
    for s in spans:
        if t <= s.end + 1e-9:
            return s
    return spans[-1] if spans else None


# -- drawing ---------------------------------------------------------------------------------------------
def _cv():
    import cv2

    return cv2


_MAX_PX = 1e5  # [px] points farther from the image than this (a corrupt log's values) are not drawn


def _drawable(pts) -> bool:
    p = np.asarray(pts, dtype=float)
    return bool(np.isfinite(p).all() and (np.abs(p) < _MAX_PX).all())


def _poly(img, pts, color, thickness=1, closed=True):
    cv2 = _cv()
    if not _drawable(pts):
        return
    p = np.round(np.asarray(pts, dtype=float) * 16).astype(np.int32).reshape(-1, 1, 2)
    cv2.polylines(img, [p], closed, color, thickness, cv2.LINE_AA, shift=4)


def _text(img, xy, text, scale, color=WHITE, bg=True):
    """Text at ``xy`` (left, baseline), kept inside the image: moved left, or made smaller if it is too long."""
    cv2 = _cv()
    font, th = cv2.FONT_HERSHEY_SIMPLEX, 1
    x, y = int(round(xy[0])), int(round(xy[1]))
    room = img.shape[1] - max(0, x) - 2
    (tw, tht), base = cv2.getTextSize(text, font, scale, th)
    if tw > room > 0:
        scale = max(0.25, scale * room / tw)
        (tw, tht), base = cv2.getTextSize(text, font, scale, th)
        while tw > room and len(text) > 1:
            text = text[:-2] + "~"
            (tw, tht), base = cv2.getTextSize(text, font, scale, th)
    x = max(0, min(x, img.shape[1] - tw - 2))
    y = max(tht + 2, min(y, img.shape[0] - base - 1))
    if bg:
        sub = img[max(0, y - tht - 2):y + base + 1, max(0, x - 2):x + tw + 2]
        sub[:] = (sub * 0.45).astype(np.uint8)
    cv2.putText(img, text, (x, y), font, scale, color, th, cv2.LINE_AA)


def _scale(img) -> float:
    return max(0.3, min(0.6, img.shape[0] / 480.0 * 0.6))


def grasp_corners_world(grasp: dict) -> np.ndarray:
    """The 4 world corners of a top-down grasp: opening ``width_m`` along the closing direction (yaw)."""
    p = np.asarray(grasp["position"], dtype=float)
    yaw, w = float(grasp.get("yaw", 0.0)), float(grasp.get("width_m", 0.0))
    c = np.array([math.cos(yaw), math.sin(yaw), 0.0])  # closing direction
    j = np.array([-math.sin(yaw), math.cos(yaw), 0.0])  # along the jaws
    hw, hh = w / 2.0, max(w / 4.0, JAW_MIN_M / 2.0)
    return np.array([p + sw * hw * c + sh * hh * j for sw, sh in ((-1, -1), (1, -1), (1, 1), (-1, 1))])


def draw_chosen(img, span: AttemptSpan | None, K, T, label: bool = True) -> bool:
    """Draw the chosen grasp of ``span`` projected with ``K``, ``T_world_cam``; False when nothing was drawn."""
    g = span.grasp if span is not None else None
    if g is None:
        return False
    cv2 = _cv()
    color = GREEN if span.success is not False else RED
    p = np.asarray(g["position"], dtype=float)
    corners = grasp_corners_world(g)
    pts = np.vstack([corners, p, p + (0.0, 0.0, APPROACH_M)])
    uv, front = project_points(pts, K, T)
    if not (front.all() and _drawable(uv)):
        return False
    th = max(1, int(round(img.shape[0] / 160)))
    _poly(img, uv[:4], color, th)
    # the jaws (the two sides across the closing direction) thicker
    _poly(img, uv[[0, 3]], color, th + 1, closed=False)
    _poly(img, uv[[1, 2]], color, th + 1, closed=False)
    _poly(img, uv[[4, 5]], color, 1, closed=False)  # approach line from above
    cv2.circle(img, tuple(int(round(v)) for v in uv[4]), th + 1, color, -1, cv2.LINE_AA)
    if label:
        text = f"w={100 * float(g.get('width_m', 0)):.1f}cm yaw={math.degrees(float(g.get('yaw', 0))):.0f}deg"
        _text(img, (uv[:4, 0].max() + 4, uv[:4, 1].min()), text, _scale(img) * 0.8, color)
    return True


def draw_candidates(img, span: AttemptSpan | None, K_render, K_log) -> int:
    """The logged candidate boxes (logged-image pixels mapped through ``K_render K_log^-1``); returns how many."""
    if span is None or span.candidates is None or K_log is None:
        return 0
    try:
        H = K_render @ np.linalg.inv(K_log)
    except np.linalg.LinAlgError:  # a corrupt calibration: no boxes to map
        return 0
    chosen = span.chosen_rank if span.grasp is not None else None
    n = 0
    for box in reversed(span.candidates.boxes):  # the best drawn last, on top
        if box.rank == chosen or box.rank >= MAX_CANDIDATES:
            continue
        uv = np.c_[box.corners, np.ones(4)] @ H.T
        uv = uv[:, :2] / uv[:, 2:3]
        best = box.rank == 0 and chosen is None
        _poly(img, uv, GREEN if best else YELLOW, 2 if best else 1)
        n += 1
    return n


def colorize(q: np.ndarray, vmax: float = 1.0) -> np.ndarray:
    """A quality map as an RGB image (turbo colour map, 0 .. ``vmax``)."""
    cv2 = _cv()
    q = np.nan_to_num(np.asarray(q, dtype=np.float32), nan=0.0)
    u8 = np.clip(q / max(vmax, 1e-6) * 255.0, 0, 255).astype(np.uint8)
    return cv2.cvtColor(cv2.applyColorMap(u8, cv2.COLORMAP_TURBO), cv2.COLOR_BGR2RGB)


def draw_inset(img, quality: MapRecord | None, frac: float = 0.28) -> None:
    """The quality map as a small inset in the top-right corner."""
    if quality is None:
        return
    cv2 = _cv()
    h, w = img.shape[:2]
    side = max(8, int(min(h, w) * frac))
    qa = quality.data
    sh, sw = (side, max(1, int(round(side * qa.shape[1] / qa.shape[0])))) if qa.shape[0] >= qa.shape[1] else (
        max(1, int(round(side * qa.shape[0] / qa.shape[1]))), side)
    inset = cv2.resize(colorize(qa), (sw, sh), interpolation=cv2.INTER_AREA)
    y0, x0 = 2, w - sw - 2
    img[y0:y0 + sh, x0:x0 + sw] = inset
    cv2.rectangle(img, (x0 - 1, y0 - 1), (x0 + sw, y0 + sh), WHITE, 1)
    if sh >= 40:
        _text(img, (x0 + 2, y0 + sh - 4), "quality", _scale(img) * 0.7)


def draw_caption(img, span: AttemptSpan | None, n_attempts: int, t: float) -> None:
    text = span.caption(n_attempts) if span is not None else "no attempts in this log"
    _text(img, (4, img.shape[0] - 6), f"{text}  t={t:.2f}s", _scale(img))


def draw_overhead(img, span, K_render, T_render, K_log, n_attempts: int, t: float) -> None:
    """All overlays of the observation camera's view (see the module docstring)."""
    draw_candidates(img, span, K_render, K_log)
    draw_chosen(img, span, K_render, T_render)
    draw_inset(img, span.quality if span is not None else None)
    draw_caption(img, span, n_attempts, t)


def draw_view_label(img, name: str) -> None:
    _text(img, (4, 4 + 14 * _scale(img) / 0.5), name, _scale(img) * 0.8)


def info_panel(h: int, w: int, spans: list[AttemptSpan], span: AttemptSpan | None, K_log) -> np.ndarray:
    """The grid's 4th panel: the current quality map with the candidates, and the list of attempts."""
    cv2 = _cv()
    img = np.full((h, w, 3), 24, dtype=np.uint8)
    side = min(h, w // 2)
    if span is not None and span.quality is not None:
        qa = span.quality.data
        q = cv2.resize(colorize(qa), (side, side), interpolation=cv2.INTER_AREA)
        if span.candidates is not None and K_log is not None:
            # logged-image pixel centres -> resized ones: u' = (u + 0.5) * side / W - 0.5
            shift = np.array([[1, 0, 0.5], [0, 1, 0.5], [0, 0, 1.0]])
            S = np.linalg.inv(shift) @ np.diag([side / qa.shape[1], side / qa.shape[0], 1.0]) @ shift
            draw_candidates(q, span, S @ K_log, K_log)
        img[:side, :side] = q
        _text(img, (3, side - 5), "/ranet/quality", _scale(img) * 0.7)
    else:
        _text(img, (4, 16), "no quality map", _scale(img) * 0.7, bg=False)
    sc = _scale(img) * 0.75
    line = int(22 * sc / 0.45)
    x0, y = side + 6, line
    _text(img, (x0, y), "attempts", sc, bg=False)
    n = sum(s.event is not None for s in spans)
    shown = spans if len(spans) * line < h - 2 * line else spans[-(h // line - 2):]
    for s in shown:
        y += line
        ok = s.success
        color = WHITE if ok is None else (GREEN if ok else RED)
        mark = ">" if s is span else " "
        txt = s.caption(n).split("] attempt ", 1)[-1] if s.event is not None else "no grasp executed"
        _text(img, (x0, y), f"{mark}{txt}", sc, color, bg=False)
    return img
