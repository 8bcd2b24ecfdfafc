"""2-D grasps in an image, their rectangles, exact rectangle IoU and the rectangle metric.

Angle convention (used everywhere in :mod:`ranet`): pixel coordinates (u right, v down); the grasp angle θ
is measured from the +u axis **counter-clockwise as seen on the screen**, in (-π/2, π/2]. The gripper opens
along the image direction ``(du, dv) = (cos θ, -sin θ)``. This is the Cornell convention
(θ = atan2(-(y1 - y0), x1 - x0) of a rectangle's first edge) and the negative of Jacquard's file angle
(see :func:`ranet.data.jacquard_angle_to_image`).
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

from ranet.errors import RanetError


def wrap_angle(theta: float) -> float:
    """``theta`` [rad] modulo π into (-π/2, π/2]."""
    t = math.fmod(theta + math.pi / 2, math.pi)
    if t <= 0:
        t += math.pi
    return t - math.pi / 2


@dataclass(frozen=True)
class Grasp2D:
    """A parallel-jaw grasp in an image: centre (u, v) [px], angle [rad], opening and jaw size [px]."""

    center: tuple[float, float]  # (u, v) pixels
    angle: float  # rad, (-π/2, π/2], see the module docstring
    width_px: float  # opening width of the gripper [px], along (cos θ, -sin θ)
    jaw_px: float  # jaw (finger) size [px], perpendicular to the opening
    quality: float = 1.0

    def rectangle(self) -> np.ndarray:
        """The grasp rectangle: (4, 2) corners (u, v); the first edge spans the opening width."""
        return grasp_rectangle(self.center, self.angle, self.width_px, self.jaw_px)

    @classmethod
    def from_rectangle(cls, corners: np.ndarray, quality: float = 1.0) -> Grasp2D:
        """Inverse of :meth:`rectangle` (Cornell layout: corners 0→1 span the opening)."""
        p = np.asarray(corners, dtype=np.float64).reshape(4, 2)
        center = p.mean(axis=0)
        du, dv = p[1] - p[0]
        angle = wrap_angle(math.atan2(-dv, du))
        return cls((float(center[0]), float(center[1])), angle, float(np.hypot(du, dv)),
                   float(np.linalg.norm(p[2] - p[1])), quality)

    def scaled(self, scale: float, offset: tuple[float, float] = (0.0, 0.0)) -> Grasp2D:
        """The grasp in another image: ``u' = u * scale + offset[0]`` (same for v), sizes times ``scale``."""
        return Grasp2D((float(self.center[0] * scale + offset[0]), float(self.center[1] * scale + offset[1])),
                       float(self.angle), float(self.width_px * scale), float(self.jaw_px * scale),
                       float(self.quality))


def grasp_rectangle(center: tuple[float, float], angle: float, width_px: float, jaw_px: float) -> np.ndarray:
    """(4, 2) corners of a grasp rectangle, counter-clockwise on screen, first edge along the opening."""
    cu, cv = center
    a = np.array([math.cos(angle), -math.sin(angle)]) * (width_px / 2)  # opening direction
    b = np.array([math.sin(angle), math.cos(angle)]) * (jaw_px / 2)  # jaw direction
    c = np.array([cu, cv])
    return np.stack([c - a - b, c + a - b, c + a + b, c - a + b])


def polygon_area(poly: np.ndarray) -> float:
    """Absolute area of a simple polygon (shoelace formula)."""
    if len(poly) < 3:
        return 0.0
    x, y = poly[:, 0], poly[:, 1]
    return 0.5 * abs(float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1))))


def _orient_ccw(poly: np.ndarray) -> np.ndarray:
    x, y = poly[:, 0], poly[:, 1]
    signed = float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)))
    return poly if signed >= 0 else poly[::-1]


def convex_intersection(subject: np.ndarray, clip: np.ndarray) -> np.ndarray:
    """Intersection of two convex polygons (Sutherland–Hodgman clipping); (N, 2), possibly empty."""
    out = [tuple(p) for p in _orient_ccw(np.asarray(subject, dtype=np.float64))]
    clip = _orient_ccw(np.asarray(clip, dtype=np.float64))
    n = len(clip)
    for i in range(n):
        if not out:
            break
        a, b = clip[i], clip[(i + 1) % n]
        ex, ey = b[0] - a[0], b[1] - a[1]

        def side(p, a=a, ex=ex, ey=ey):  # > 0: left of edge a→b (inside for a ccw polygon)
            return ex * (p[1] - a[1]) - ey * (p[0] - a[0])

        inp, out = out, []
        for j in range(len(inp)):
            p, q = inp[j], inp[(j + 1) % len(inp)]
            sp, sq = side(p), side(q)
            if sp >= 0:
                out.append(p)
            if (sp >= 0) != (sq >= 0):
                t = sp / (sp - sq)
                out.append((p[0] + t * (q[0] - p[0]), p[1] + t * (q[1] - p[1])))
    return np.array(out, dtype=np.float64).reshape(-1, 2)


def rectangle_iou(a: np.ndarray, b: np.ndarray) -> float:
    """Intersection over union of two (4, 2) rectangles (any convex quadrilaterals), exact."""
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    if a.shape != (4, 2) or b.shape != (4, 2):
        raise RanetError(f"rectangle_iou expects two (4, 2) corner arrays, got {a.shape} and {b.shape}")
    inter = polygon_area(convex_intersection(a, b))
    union = polygon_area(a) + polygon_area(b) - inter
    return inter / union if union > 0 else 0.0


def angle_difference(a: float, b: float) -> float:
    """Smallest difference between two grasp angles modulo π, in [0, π/2]."""
    d = abs(a - b) % math.pi
    return min(d, math.pi - d)


def grasp_match(pred: Grasp2D, ground_truths: Iterable[Grasp2D], iou_threshold: float = 0.25,
                angle_threshold: float = math.radians(30)) -> bool:
    """The rectangle metric: ``pred`` is correct if some ground truth is within ``angle_threshold``
    (modulo π) and their rectangles overlap with IoU > ``iou_threshold``."""
    rect = pred.rectangle()
    for gt in ground_truths:
        if angle_difference(pred.angle, gt.angle) < angle_threshold and \
                rectangle_iou(rect, gt.rectangle()) > iou_threshold:
            return True
    return False
