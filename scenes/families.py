"""Household-like procedural object families for :mod:`scenes.objects`: builders of MuJoCo-collidable parts.

Each :class:`Family` has a ``build(rng)`` that returns a list of :class:`~scenes.objects.GeomPart` in the
object frame (metres, z up, origin at the volume-weighted centre of the parts). Families, by group:

- revolved: ``bottle`` (closed: body, rounded shoulder, neck, cap), ``cup`` (hollow, open top, thin wall and a
  bottom disc), ``bowl`` (hollow, low, flared two-tier wall), ``vase`` (hollow, bulging belly, narrow neck),
  ``can`` (closed stepped cylinder);
- extruded (a 2-D outline extruded vertically, lying flat): ``polygon`` (random non-convex star),
  ``letter`` (block letters E F H S X Z made of bars), ``bracket`` (angle, Z or channel bracket of plates),
  ``plate`` (a convex rounded-rectangle, polygon or oval plate);
- organic: ``blob`` (a flat-bottomed cluster of noisy convex lobes), ``tool`` (hammer, spatula or brush:
  a handle plus a wider head, lying flat);
- flat (at the limit of a top-down grasp): ``lid`` (round or rounded-square lid with a skirt, hollow
  underside), ``card`` (a deck of cards), ``coin`` (a thick round or polygonal token);
- carton: ``carton`` (milk, juice, tea, matchbox or mini-cereal box proportions, jittered).

Constraints every builder meets (the gripper is an 80 mm parallel jaw grasping from above):

1. Parts are MuJoCo primitives or *convex* meshes (built with :func:`scenes.meshes.convex_hull`, so faces are
   wound outward and watertight); MuJoCo collides a mesh as its hull, so non-convex and hollow shapes are
   unions of convex pieces (wall sectors, stacked frusta, kites, bars) that overlap by about ``_OVERLAP``.
   At most :data:`MAX_PARTS` parts.
2. With the identity orientation the object rests stably on a flat bottom (the table is the plane
   z = min over the object); its resting height lies in the family's ``height_range``, within 10-96 mm.
3. In any resting pose it fits the gripper: the longest side of its bounding box is <= 100 mm, the second
   longest <= 66 mm, and its narrowest horizontal width at identity is <= 66 mm.
4. No part is thinner than 3 mm in any direction (hollow walls are 3.5-5 mm nominal, >= 3.2 mm everywhere).
5. Everything is drawn from the ``rng`` passed in: same generator state, same parts.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from scenes.meshes import convex_hull
from scenes.objects import _OVERLAP, HOUSEHOLD_GROUPS, GeomPart

MAX_PARTS = 24
GROUPS = tuple(HOUSEHOLD_GROUPS)  # a family's group; scenes.objects.HOUSEHOLD_GROUPS lists the members
_MIN_WALL = 0.0035  # [m] nominal wall thickness floor (the 3 mm part limit plus polygon and rounding slack)


@dataclass(frozen=True)
class Family:
    """A procedural object family: ``build(rng)`` returns parts whose resting height is in ``height_range``."""

    name: str
    group: str
    build: Callable[[np.random.Generator], list[GeomPart]]
    height_range: tuple[float, float]  # [m] resting height at the identity orientation
    doc: str


# --------------------------------------------------------------------------------------------------------------
# Convex pieces


def _mesh(points: np.ndarray) -> GeomPart:
    """Convex mesh part: the hull of ``points`` (N, 3) [m]."""
    vertices, faces, _, _ = convex_hull(np.asarray(points, dtype=np.float64), "family piece")
    return GeomPart("mesh", vertices=vertices, faces=faces)


def _prism(outline: np.ndarray, z0: float, z1: float) -> GeomPart:
    """Convex mesh: the hull of a 2-D outline (N, 2) [m] extruded over z in [z0, z1]."""
    xy = np.asarray(outline, dtype=np.float64)
    return _mesh(np.vstack([np.column_stack([xy, np.full(len(xy), z)]) for z in (z0, z1)]))


def _ngon(n: int, r: float, phase: float = 0.0) -> np.ndarray:
    """(n, 2) corners of a regular n-gon of circumradius ``r`` [m], the first at angle ``phase`` [rad]."""
    a = phase + 2 * np.pi * np.arange(n) / n
    return r * np.column_stack([np.cos(a), np.sin(a)])


def _frustum(r0: float, r1: float, z0: float, z1: float, n: int, phase: float = 0.0) -> GeomPart:
    """Convex n-gon frustum: corners at radius ``r0`` at z0 and ``r1`` at z1 [m]."""
    pts = [np.column_stack([_ngon(n, r, phase), np.full(n, z)]) for r, z in ((r0, z0), (r1, z1))]
    return _mesh(np.vstack(pts))


def _sector(centre: Sequence[float], ring0: tuple[float, float, float], ring1: tuple[float, float, float],
            a0: float, a1: float) -> GeomPart:
    """Convex hexahedron of an annulus sector between angles a0..a1 [rad] about the vertical through
    ``centre`` (x, y); ``ring0`` / ``ring1`` are (inner radius, outer radius, z) [m] of its bottom and top."""
    cx, cy = centre
    pts = [(cx + r * np.cos(a), cy + r * np.sin(a), z)
           for a in (a0, a1) for r_in, r_out, z in (ring0, ring1) for r in (r_in, r_out)]
    return _mesh(np.array(pts))


def _box(x0: float, x1: float, y0: float, y1: float, z0: float, z1: float, yaw: float = 0.0) -> GeomPart:
    """Box spanning [x0, x1] x [y0, y1] x [z0, z1] [m] in its own frame, turned by ``yaw`` [rad] about z."""
    quat = (float(np.cos(yaw / 2)), 0.0, 0.0, float(np.sin(yaw / 2)))
    return GeomPart("box", ((x1 - x0) / 2, (y1 - y0) / 2, (z1 - z0) / 2),
                    pos=((x0 + x1) / 2, (y0 + y1) / 2, (z0 + z1) / 2), quat=quat)


def _bar(p0: np.ndarray, p1: np.ndarray, width: float, z0: float, z1: float) -> GeomPart:
    """Box whose horizontal centre line runs from ``p0`` to ``p1`` (x, y) [m], ``width`` wide."""
    d = np.asarray(p1, dtype=np.float64) - np.asarray(p0, dtype=np.float64)
    half = float(np.linalg.norm(d)) / 2
    c = (np.asarray(p0) + np.asarray(p1)) / 2
    part = _box(-half, half, -width / 2, width / 2, z0, z1, yaw=float(np.arctan2(d[1], d[0])))
    return GeomPart("box", part.size, pos=(c[0], c[1], part.pos[2]), quat=part.quat)


def _zcyl(r: float, z0: float, z1: float, x: float = 0.0, y: float = 0.0) -> GeomPart:
    """Vertical cylinder of radius ``r`` spanning z0..z1 [m]."""
    return GeomPart("cylinder", (r, (z1 - z0) / 2), pos=(x, y, (z0 + z1) / 2))


_X_AXIS = (float(np.cos(np.pi / 4)), 0.0, float(np.sin(np.pi / 4)), 0.0)  # local z -> object x


def _xcyl(kind: str, r: float, x0: float, x1: float, z: float) -> GeomPart:
    """Cylinder or capsule lying along x from x0 to x1 (capsule: caps included) at height z [m]."""
    half = (x1 - x0) / 2 - (r if kind == "capsule" else 0.0)
    return GeomPart(kind, (r, half), pos=((x0 + x1) / 2, 0.0, z), quat=_X_AXIS)


# --------------------------------------------------------------------------------------------------------------
# Assembly helpers


def _shift(part: GeomPart, d: np.ndarray) -> GeomPart:
    """``part`` translated by ``d`` (3,) [m]; meshes move their vertices and keep pos at the origin."""
    if part.type == "mesh":
        return GeomPart("mesh", vertices=part.vertices + d, faces=part.faces)
    return GeomPart(part.type, part.size, tuple(np.asarray(part.pos) + d), part.quat)


def _centred(parts: list[GeomPart]) -> list[GeomPart]:
    """Parts shifted so that their volume-weighted centre (overlaps counted twice) is the origin."""
    vols, centres = [], []
    for p in parts:
        if p.type == "mesh":
            _, _, vol, c = convex_hull(p.vertices, "family piece")
            centres.append(p.rotation @ c + np.asarray(p.pos))
        else:
            vol = p.volume()
            centres.append(np.asarray(p.pos))
        vols.append(vol)
    w = np.asarray(vols)
    c = (w[:, None] * np.asarray(centres)).sum(axis=0) / w.sum()
    return [_shift(p, -c) for p in parts]


def _envelope(n: int, delta: float) -> float:
    """Circumradius factor of the n-gon that the outer chords of n wall sectors (each widened by ``delta``
    [rad] on both sides) trace: corners at the sector boundaries."""
    return float(np.cos(np.pi / n + delta) / np.cos(np.pi / n))


def _wall(zs: Sequence[float], r_out: Sequence[float], t: float, n: int, phase: float) -> tuple[list[GeomPart],
                                                                                                float]:
    """Hollow revolved wall along an outer profile (zs[k], r_out[k]) [m], ``t`` [m] thick normal to the wall:
    ``n`` convex sectors per tier (profile segment). Tiers overlap by ``_OVERLAP`` along the wall and sectors
    by ``_OVERLAP`` along the circumference. Returns the parts and the bottom tier's angular widening [rad]."""
    parts, last = [], len(zs) - 2
    delta0 = 0.0
    for k in range(last + 1):
        z0, z1, ro0, ro1 = zs[k], zs[k + 1], r_out[k], r_out[k + 1]
        slope = (ro1 - ro0) / (z1 - z0)
        dh = t * np.sqrt(1 + slope**2) / np.cos(np.pi / n)  # horizontal thickness at the sector boundaries
        e0 = _OVERLAP / 2 if k > 0 else 0.0
        e1 = _OVERLAP / 2 if k < last else 0.0
        z0, ro0, z1, ro1 = z0 - e0, ro0 - slope * e0, z1 + e1, ro1 + slope * e1
        delta = _OVERLAP / 2 / min(ro0, ro1)
        delta0 = delta if k == 0 else delta0
        for j in range(n):
            a0 = phase + 2 * np.pi * j / n - delta
            a1 = phase + 2 * np.pi * (j + 1) / n + delta
            parts.append(_sector((0.0, 0.0), (ro0 - dh, ro0, z0), (ro1 - dh, ro1, z1), a0, a1))
    return parts, delta0


def _disc_in_wall(zs: Sequence[float], r_out: Sequence[float], n: int, phase: float, delta: float,
                  z0: float, z1: float) -> GeomPart:
    """Solid n-gon frustum over z0..z1 inside the bottom tier of a :func:`_wall`: just within its outer
    envelope, so it overlaps the whole wall thickness (a cup's bottom, a lid's top plate)."""
    slope = (r_out[1] - r_out[0]) / (zs[1] - zs[0])
    k = _envelope(n, delta)
    r0 = k * (r_out[0] + slope * (z0 - zs[0])) - 0.0003
    r1 = k * (r_out[0] + slope * (z1 - zs[0])) - 0.0003
    return _frustum(r0, r1, z0, z1, n, phase)


def _rounded_rect(lx: float, ly: float, rc: float, arc_segments: int = 4) -> np.ndarray:
    """(N, 2) outline of an lx x ly rectangle [m] centred at the origin with corner radius ``rc``."""
    pts = []
    for sx, sy, a in ((1, 1, 0.0), (-1, 1, np.pi / 2), (-1, -1, np.pi), (1, -1, 1.5 * np.pi)):
        c = np.array([sx * (lx / 2 - rc), sy * (ly / 2 - rc)])
        ang = a + np.linspace(0, np.pi / 2, arc_segments + 1)
        pts.append(c + rc * np.column_stack([np.cos(ang), np.sin(ang)]))
    return np.vstack(pts)


def _fit_xy(outline: np.ndarray, long_max: float = 0.096, short_max: float = 0.062) -> np.ndarray:
    """``outline`` (N, 2) [m] scaled down (if needed) so its box is <= long_max x short_max."""
    ext = np.sort(np.ptp(outline, axis=0))
    return outline * min(1.0, long_max / ext[1], short_max / ext[0])


# --------------------------------------------------------------------------------------------------------------
# Revolved


def _bottle(rng: np.random.Generator) -> list[GeomPart]:
    """Cylinder body, a rounded shoulder of 2-3 stacked frusta, neck cylinder and a wider cap."""
    h = rng.uniform(0.0605, 0.0935)
    r = rng.uniform(0.015, 0.030)
    rn = max(0.006, r * rng.uniform(0.3, 0.45))  # neck radius
    hs, ln, hc = h * rng.uniform(0.12, 0.2), h * rng.uniform(0.1, 0.16), h * rng.uniform(0.1, 0.13)
    hb = h - hs - ln - hc  # body height
    n_sh = 2 if hs < 0.012 else 3
    s = np.linspace(0, 1, n_sh + 1)
    zs, rs = hb + hs * s, rn + (r - rn) * np.cos(np.pi / 2 * s)  # quarter-ellipse shoulder profile
    parts = [_zcyl(r, 0.0, hb)]
    for k in range(n_sh):
        slope = (rs[k + 1] - rs[k]) / (zs[k + 1] - zs[k])
        z0 = zs[k] - (_OVERLAP if k == 0 else 0.0)  # the first reaches down into the body vertically
        top_z = zs[k + 1] + _OVERLAP  # each reaches up along its slope into the narrower piece above
        ring0 = np.column_stack([_ngon(16, rs[k]), np.full(16, zs[k])])
        rings = [ring0, np.column_stack([_ngon(16, rs[k + 1] + slope * _OVERLAP), np.full(16, top_z)])]
        if k == 0:
            rings.append(np.column_stack([_ngon(16, rs[0]), np.full(16, z0)]))
        parts.append(_mesh(np.vstack(rings)))
    parts.append(_zcyl(rn, zs[-1] - _OVERLAP, h - hc + _OVERLAP))
    parts.append(_zcyl(rn + 0.0015, h - hc, h))
    return _centred(parts)


def _cup(rng: np.random.Generator) -> list[GeomPart]:
    """Slightly tapered hollow cup: 12-16 wall sectors and a bottom disc."""
    h, rt = rng.uniform(0.0455, 0.0895), rng.uniform(0.025, 0.032)
    rb = rt - rng.uniform(0.0, 0.006)
    t, tb, n = rng.uniform(_MIN_WALL, 0.0048), rng.uniform(0.004, 0.007), int(rng.integers(12, 17))
    phase = rng.uniform(0, 2 * np.pi / n)
    zs, rs = (0.0, h), (rb, rt)
    parts, delta = _wall(zs, rs, t, n, phase)
    return _centred([*parts, _disc_in_wall(zs, rs, n, phase, delta, 0.0, tb)])


def _bowl(rng: np.random.Generator) -> list[GeomPart]:
    """Low hollow bowl: a strongly flared lower tier, a steeper upper tier (9-11 sectors each), a bottom."""
    h, rt, rb = rng.uniform(0.0255, 0.0445), rng.uniform(0.027, 0.032), rng.uniform(0.014, 0.020)
    z1 = h * rng.uniform(0.35, 0.5)
    r1 = rb + (rt - rb) * rng.uniform(0.6, 0.75)
    t, tb, n = rng.uniform(_MIN_WALL, 0.0045), rng.uniform(0.004, 0.006), int(rng.integers(9, 12))
    phase = rng.uniform(0, 2 * np.pi / n)
    zs, rs = (0.0, z1, h), (rb, r1, rt)
    parts, delta = _wall(zs, rs, t, n, phase)
    return _centred([*parts, _disc_in_wall(zs, rs, n, phase, delta, 0.0, tb)])


def _vase(rng: np.random.Generator) -> list[GeomPart]:
    """Hollow vase: base -> belly -> neck tiers of 8 sectors, a 6-sector lip tier and a thick bottom."""
    h = rng.uniform(0.0605, 0.0935)
    r0, r1, r2 = rng.uniform(0.015, 0.021), rng.uniform(0.025, 0.031), rng.uniform(0.010, 0.014)
    z1, z2 = h * rng.uniform(0.3, 0.42), h * rng.uniform(0.72, 0.82)
    r3 = r2 + rng.uniform(0.0, 0.004)  # lip
    t, tb = rng.uniform(_MIN_WALL, 0.0045), rng.uniform(0.006, 0.010)
    phase = rng.uniform(0, np.pi / 4)
    body, delta = _wall((0.0, z1, z2), (r0, r1, r2), t, 8, phase)
    neck, _ = _wall((z2 - _OVERLAP, h), (r2, r3), t, 6, phase)
    bottom = _disc_in_wall((0.0, z1), (r0, r1), 8, phase, delta, 0.0, tb)
    return _centred([*body, *neck, bottom])


def _can(rng: np.random.Generator) -> list[GeomPart]:
    """Drink / food can: a narrower foot, the body and a slightly narrower top seam (three cylinders)."""
    h, r = rng.uniform(0.0405, 0.0935), rng.uniform(0.020, 0.032)
    foot, seam = rng.uniform(0.003, 0.005), rng.uniform(0.003, 0.004)  # [m] heights
    return _centred([_zcyl(r - rng.uniform(0.002, 0.004), 0.0, foot + _OVERLAP), _zcyl(r, foot, h - seam),
                     _zcyl(r - 0.0015, h - seam - _OVERLAP, h)])


# --------------------------------------------------------------------------------------------------------------
# Extruded


def _polygon(rng: np.random.Generator) -> list[GeomPart]:
    """Random star (4-7 tips) extruded 15-40 mm, as one convex kite prism per tip, all sharing the centre."""
    m, big = int(rng.integers(4, 8)), rng.uniform(0.022, 0.032)
    step = 2 * np.pi / m
    tips = rng.uniform(0, 2 * np.pi) + step * np.arange(m) + rng.uniform(-0.2, 0.2, m) * step
    notch = tips + step / 2 + rng.uniform(-0.12, 0.12, m) * step
    r_tip, r_notch = big * rng.uniform(0.85, 1.0, m), big * rng.uniform(0.42, 0.6, m)
    outline = np.empty((2 * m, 2))
    outline[0::2] = r_tip[:, None] * np.column_stack([np.cos(tips), np.sin(tips)])
    outline[1::2] = r_notch[:, None] * np.column_stack([np.cos(notch), np.sin(notch)])
    outline = _fit_xy(outline * np.array([rng.uniform(1.0, 1.45), 1.0]))
    t = rng.uniform(0.0155, 0.0395)
    parts = []
    for k in range(m):
        tip, before, after = outline[2 * k], outline[2 * k - 1], outline[2 * k + 1]
        apex = -_OVERLAP * tip / np.linalg.norm(tip)  # behind the centre, so neighbouring kites overlap
        parts.append(_prism(np.array([apex, before, tip, after]), 0.0, t))
    return _centred(parts)


def _letter_bars(letter: str, w: float, h: float, b: float) -> list[tuple[np.ndarray, np.ndarray, float]]:
    """Centre lines (p0, p1) and widths [m] of the bars of a block ``letter`` in the box [0, w] x [0, h]."""
    o, mid = _OVERLAP, h / 2

    def hbar(x0: float, x1: float, y: float) -> tuple[np.ndarray, np.ndarray, float]:
        return np.array([x0, y]), np.array([x1, y]), b

    def vbar(x: float, y0: float, y1: float) -> tuple[np.ndarray, np.ndarray, float]:
        return np.array([x, y0]), np.array([x, y1]), b

    left, right, top, bottom = vbar(b / 2, 0, h), vbar(w - b / 2, 0, h), hbar(0, w, h - b / 2), hbar(0, w, b / 2)
    if letter == "E":
        return [left, hbar(b - o, w, h - b / 2), hbar(b - o, w, b / 2), hbar(b - o, 0.85 * w, mid)]
    if letter == "F":
        return [left, hbar(b - o, w, h - b / 2), hbar(b - o, 0.8 * w, 0.95 * mid)]
    if letter == "H":
        return [left, right, hbar(b - o, w - b + o, mid)]
    if letter == "S":
        return [top, bottom, hbar(0, w, mid), vbar(b / 2, mid - o, h - b + o), vbar(w - b / 2, b - o, mid + o)]
    if letter == "Z":
        return [top, bottom, (np.array([b / 2, b - o]), np.array([w - b / 2, h - b + o]), 1.1 * b)]
    # X: two crossing diagonals ending inside the box
    return [(np.array([b / 2, b / 2]), np.array([w - b / 2, h - b / 2]), 1.1 * b),
            (np.array([w - b / 2, b / 2]), np.array([b / 2, h - b / 2]), 1.1 * b)]


_LETTERS = ("E", "F", "H", "S", "X", "Z")


def _letter(rng: np.random.Generator) -> list[GeomPart]:
    """Block letter E F H S X or Z of 10-16 mm bars, 36-60 mm wide, 55-92 mm tall, 12-30 mm thick."""
    letter = _LETTERS[int(rng.integers(len(_LETTERS)))]
    w, h, t = rng.uniform(0.036, 0.060), rng.uniform(0.055, 0.092), rng.uniform(0.0125, 0.0295)
    b = min(rng.uniform(0.010, 0.016), w / 3.2, h / 5)
    bars = _letter_bars(letter, w, h, b)
    return _centred([_bar(p0, p1, width, 0.0, t) for p0, p1, width in bars])


def _bracket(rng: np.random.Generator) -> list[GeomPart]:
    """Angle (L), Z or channel (U) bracket of 4-7 mm plates, 20-50 mm wide, 20-55 mm tall."""
    kind = ("angle", "z", "channel")[int(rng.integers(3))]
    t, w, h = rng.uniform(0.004, 0.007), rng.uniform(0.020, 0.050), rng.uniform(0.0205, 0.0545)
    o = _OVERLAP
    if kind == "angle":
        a = rng.uniform(0.040, 0.090)
        return _centred([_box(0, a, 0, w, 0, t), _box(0, t, 0, w, t - o, h)])
    if kind == "channel":
        a = rng.uniform(0.040, 0.090)
        return _centred([_box(0, a, 0, w, 0, t), _box(0, t, 0, w, t - o, h), _box(a - t, a, 0, w, t - o, h)])
    a = rng.uniform(0.040, 0.060)  # Z: the upper flange is shorter, so the centre of mass is over the lower
    c = a * rng.uniform(0.35, 0.55)
    return _centred([_box(-a, t, 0, w, 0, t), _box(0, t, 0, w, t - o, h - t + o), _box(0, c, 0, w, h - t, h)])


def _plate(rng: np.random.Generator) -> list[GeomPart]:
    """Convex plate 10-15 mm thick (the brief's 8 mm floor is below the 10 mm height floor): rounded rectangle
    45-95 x 40-62 mm, convex 5-9-gon, or oval."""
    kind = ("rounded", "polygon", "oval")[int(rng.integers(3))]
    t = rng.uniform(0.0105, 0.0145)
    if kind == "rounded":
        lx, ly = rng.uniform(0.045, 0.095), rng.uniform(0.040, 0.062)
        outline = _rounded_rect(lx, ly, rng.uniform(0.004, min(lx, ly) / 3))
    else:
        n = int(rng.integers(5, 10)) if kind == "polygon" else 24
        a = 2 * np.pi * np.arange(n) / n  # corners on an ellipse: always convex
        if kind == "polygon":  # jittered, but kept apart so that no edge is a sliver
            a = a + rng.uniform(-0.3, 0.3, n) * np.pi / n
        axes = np.array([rng.uniform(0.022, 0.046), rng.uniform(0.020, 0.031)])
        outline = _fit_xy(axes * np.column_stack([np.cos(a), np.sin(a)]))
    return _centred([_prism(outline, 0.0, t)])


# --------------------------------------------------------------------------------------------------------------
# Organic


def _lobe(rng: np.random.Generator, centre: np.ndarray, axes: np.ndarray, floor: float) -> GeomPart:
    """Hull of 40 noisy points on an ellipsoid, those below z = ``floor`` pressed onto it (a flat bottom)."""
    n = 40
    k = np.arange(n) + 0.5
    phi, theta = np.arccos(1 - 2 * k / n), np.pi * (1 + 5**0.5) * k  # Fibonacci sphere
    u = np.column_stack([np.sin(phi) * np.cos(theta), np.sin(phi) * np.sin(theta), np.cos(phi)])
    pts = centre + u * axes * rng.uniform(0.88, 1.12, (n, 1))
    pts[:, 2] = np.maximum(pts[:, 2], floor)
    return _mesh(pts)


def _scaled(part: GeomPart, s: np.ndarray) -> GeomPart:
    return GeomPart("mesh", vertices=part.vertices * s, faces=part.faces)


def _blob(rng: np.random.Generator) -> list[GeomPart]:
    """Lumpy stone / potato: a main noisy ellipsoid cut flat at the bottom plus 2-5 smaller lobes on its
    surface (biased upwards), all pressed onto the same floor; scaled to a drawn height and to fit the jaw."""
    main = np.array([rng.uniform(0.022, 0.034), rng.uniform(0.018, 0.028), rng.uniform(0.016, 0.026)])
    floor = -main[2] * rng.uniform(0.45, 0.7)
    parts = [_lobe(rng, np.zeros(3), main, floor)]
    for _ in range(int(rng.integers(2, 6))):
        d = rng.normal(size=3)
        d[2] = abs(d[2]) * 0.8 - 0.2 * np.linalg.norm(d[:2])  # mostly sideways and up
        d /= np.linalg.norm(d)
        parts.append(_lobe(rng, 0.8 * main * d, main * rng.uniform(0.35, 0.65, 3), floor))
    pts = np.vstack([p.vertices for p in parts])
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    ext = np.sort((hi - lo)[:2])
    s_xy = min(1.0, 0.095 / ext[1], 0.062 / ext[0])
    s_z = rng.uniform(0.0255, 0.0595) / (hi[2] - lo[2])
    s = np.array([s_xy, s_xy, s_z])
    return _centred([_scaled(p, s) for p in parts])


def _tool(rng: np.random.Generator) -> list[GeomPart]:
    """Hammer, spatula or brush lying flat along x: a handle and a wider head, bottoms on the table."""
    kind = ("hammer", "spatula", "brush")[int(rng.integers(3))]
    o = _OVERLAP
    if kind == "hammer":  # capsule handle, its end buried in a box head across y
        rh, hx, hy = rng.uniform(0.006, 0.010), rng.uniform(0.014, 0.022), rng.uniform(0.035, 0.060)
        hz = rng.uniform(max(2 * rh + 0.004, 0.016), 0.028)
        lh = rng.uniform(0.050, 0.096 - hx + rh + o)
        x0 = lh - rh - o
        return _centred([_xcyl("capsule", rh, 0.0, lh, rh), _box(x0, x0 + hx, -hy / 2, hy / 2, 0.0, hz)])
    if kind == "spatula":  # cylinder handle and a thin flat blade
        rh, lh = rng.uniform(0.006, 0.009), rng.uniform(0.045, 0.060)
        lb, wb, tb = rng.uniform(0.030, 0.096 - lh + 2 * o), rng.uniform(0.035, 0.058), rng.uniform(0.0035, 0.005)
        x0 = lh - 2 * o
        return _centred([_xcyl("cylinder", rh, 0.0, lh, rh), _box(x0, x0 + lb, -wb / 2, wb / 2, 0.0, tb)])
    lh, wh, th = rng.uniform(0.040, 0.050), rng.uniform(0.012, 0.020), rng.uniform(0.008, 0.014)  # brush
    lb, wb, hb = rng.uniform(0.035, 0.045), rng.uniform(0.028, 0.050), rng.uniform(0.016, 0.026)
    x0 = lh - o
    back = rng.uniform(0.004, 0.007)  # a back plate 2 mm wider than the bristle block on top of it
    return _centred([_box(0.0, lh, -wh / 2, wh / 2, 0.0, th), _box(x0, x0 + lb, -wb / 2, wb / 2, 0.0, hb),
                     _box(x0 - 0.002, x0 + lb + 0.002, -wb / 2 - 0.002, wb / 2 + 0.002, hb - o, hb - o + back)])


# --------------------------------------------------------------------------------------------------------------
# Flat


def _round_lid(rng: np.random.Generator) -> list[GeomPart]:
    r, h = rng.uniform(0.020, 0.032), rng.uniform(0.0125, 0.0195)
    t, tp, n = rng.uniform(_MIN_WALL, 0.005), rng.uniform(0.004, 0.006), 12
    phase = rng.uniform(0, 2 * np.pi / n)
    zs, rs = (0.0, h), (r, r)
    skirt, delta = _wall(zs, rs, t, n, phase)
    return [*skirt, _disc_in_wall(zs, rs, n, phase, delta, h - tp, h)]


def _square_lid(rng: np.random.Generator) -> list[GeomPart]:
    lx, ly, h = rng.uniform(0.040, 0.062), rng.uniform(0.040, 0.062), rng.uniform(0.0125, 0.0195)
    t, tp = rng.uniform(_MIN_WALL, 0.005), rng.uniform(0.004, 0.006)
    rc = rng.uniform(t + 0.0025, 0.012)  # corner radius
    o, dh = _OVERLAP, t / np.cos(np.pi / 8)  # corner sectors span 45 degrees: chord slack
    ex, ey = lx / 2 - rc, ly / 2 - rc  # corner-arc centres
    parts = [_prism(_rounded_rect(lx, ly, rc), h - tp, h)]
    for side in (-1, 1):  # straight skirt bars, reaching into the corner sectors
        x_out, y_out = side * lx / 2, side * ly / 2
        parts.append(_box(min(x_out, x_out - side * t), max(x_out, x_out - side * t), -ey - o / 2, ey + o / 2, 0, h))
        parts.append(_box(-ex - o / 2, ex + o / 2, min(y_out, y_out - side * t), max(y_out, y_out - side * t), 0, h))
    delta = o / 2 / rc
    for k, (sx, sy) in enumerate(((1, 1), (-1, 1), (-1, -1), (1, -1))):
        for half in (0, 1):
            a0 = k * np.pi / 2 + half * np.pi / 4
            ring = (rc - dh, rc)
            parts.append(_sector((sx * ex, sy * ey), (*ring, 0.0), (*ring, h), a0 - delta, a0 + np.pi / 4 + delta))
    return parts


def _lid(rng: np.random.Generator) -> list[GeomPart]:
    """Jar / box lid 12-20 mm tall resting on its skirt (hollow underside): round 40-64 mm across (12 skirt
    sectors and a top plate) or rounded-square 40-62 mm (4 skirt bars, 8 corner sectors, a top plate)."""
    return _centred(_round_lid(rng) if rng.random() < 0.5 else _square_lid(rng))


def _card(rng: np.random.Generator) -> list[GeomPart]:
    """Deck of cards 70-96 x 48-62 mm, 10-16 mm tall: a box or a rounded-corner prism."""
    lx, ly, t = rng.uniform(0.070, 0.096), rng.uniform(0.048, 0.062), rng.uniform(0.0105, 0.0155)
    if rng.random() < 0.5:
        return _centred([_box(-lx / 2, lx / 2, -ly / 2, ly / 2, 0.0, t)])
    return _centred([_prism(_rounded_rect(lx, ly, rng.uniform(0.003, 0.005), 3), 0.0, t)])


def _coin(rng: np.random.Generator) -> list[GeomPart]:
    """Thick coin / token 25-60 mm across, 10-14 mm tall: a cylinder or a regular 6-12-gon prism."""
    r, t = rng.uniform(0.0125, 0.030), rng.uniform(0.0105, 0.0135)
    if rng.random() < 0.5:
        return _centred([_zcyl(r, 0.0, t)])
    n = int(rng.integers(6, 13))
    return _centred([_prism(_ngon(n, r, rng.uniform(0, 2 * np.pi / n)), 0.0, t)])


# --------------------------------------------------------------------------------------------------------------
# Carton

_CARTONS = ("milk", "juice", "tea", "matchbox", "cereal")


def _milk(rng: np.random.Generator) -> list[GeomPart]:
    """Square-based gable-top carton with a sealing fin along the ridge."""
    s = rng.uniform(0.038, 0.050)
    g, fin = s * rng.uniform(0.25, 0.33), rng.uniform(0.005, 0.008)  # gable and fin heights
    hb = min(s * rng.uniform(1.3, 1.6), 0.094 - g - fin)
    ridge = np.array([[x, 0.0, hb + g] for x in (-s / 2, s / 2)])
    eaves = np.array([[x, y, hb - _OVERLAP] for x in (-s / 2, s / 2) for y in (-s / 2, s / 2)])
    return [_box(-s / 2, s / 2, -s / 2, s / 2, 0.0, hb), _mesh(np.vstack([ridge, eaves])),
            _box(-s / 2, s / 2, -0.002, 0.002, hb + g - 0.003, hb + g + fin)]


def _carton(rng: np.random.Generator) -> list[GeomPart]:
    """Small carton box with a realistic aspect ratio (x, y, z): milk (gable top, 38-50 mm square, up to
    94 mm tall), juice (standing, 0.6 : 0.38 : 1, 75-94 mm tall), tea (lying, 1 : 0.53 : 0.44, 80-96 mm long),
    matchbox (1 : 0.66 : 0.31, 60-85 mm long), mini cereal (standing, 0.66 : 0.29 : 1, 80-94 mm tall)."""
    kind = _CARTONS[int(rng.integers(len(_CARTONS)))]
    if kind == "milk":
        return _centred(_milk(rng))
    if kind in ("juice", "cereal"):
        z = rng.uniform(0.075 if kind == "juice" else 0.080, 0.094)
        lo, hi = ((0.55, 0.65), (0.35, 0.42)) if kind == "juice" else ((0.62, 0.70), (0.26, 0.32))
        x, y = min(z * rng.uniform(*lo), 0.063), z * rng.uniform(*hi)
    else:
        x = rng.uniform(0.080, 0.096) if kind == "tea" else rng.uniform(0.060, 0.085)
        lo, hi = ((0.48, 0.58), (0.40, 0.48)) if kind == "tea" else ((0.62, 0.70), (0.28, 0.34))
        y, z = x * rng.uniform(*lo), x * rng.uniform(*hi)
    return _centred([_box(-x / 2, x / 2, -y / 2, y / 2, 0.0, z)])


# --------------------------------------------------------------------------------------------------------------

HOUSEHOLD_FAMILIES: dict[str, Family] = {f.name: f for f in (
    Family("bottle", "revolved", _bottle, (0.060, 0.094),
           "closed bottle: 30-60 mm body, rounded shoulder, 12-27 mm neck and cap, 60-94 mm tall; 5-6 parts"),
    Family("cup", "revolved", _cup, (0.045, 0.090),
           "hollow open cup: 50-64 mm across at the top, 45-90 mm tall, 3.5-4.8 mm wall; 13-17 parts"),
    Family("bowl", "revolved", _bowl, (0.025, 0.045),
           "hollow flared bowl: 54-64 mm rim, 28-40 mm foot, 25-45 mm tall, two wall tiers; 19-23 parts"),
    Family("vase", "revolved", _vase, (0.060, 0.094),
           "hollow vase: 50-62 mm belly, 20-28 mm neck, <= 36 mm lip, 30-42 mm base, 60-94 mm tall; 23 parts"),
    Family("can", "revolved", _can, (0.040, 0.094),
           "closed can: 40-64 mm across, 40-94 mm tall, narrower foot and top seam; 3 cylinders"),
    Family("polygon", "extruded", _polygon, (0.015, 0.040),
           "non-convex star, 4-7 tips at 19-32 mm radius, stretched <= 1.45x (<= 96 x 62 mm), 15-40 mm thick"),
    Family("letter", "extruded", _letter, (0.012, 0.030),
           "block letter E F H S X or Z: 36-60 x 55-92 mm, 10-16 mm bars, 12-30 mm thick; 2-5 bars"),
    Family("bracket", "extruded", _bracket, (0.020, 0.055),
           "angle, Z or channel bracket: 4-7 mm plates, 40-95 mm long, 20-50 mm wide, 20-55 mm tall; 2-3 boxes"),
    Family("plate", "extruded", _plate, (0.010, 0.015),
           "convex plate 10-15 mm thick: rounded rectangle 45-95 x 40-62 mm, 5-9-gon or oval <= 92 x 62 mm; 1 part"),
    Family("blob", "organic", _blob, (0.025, 0.060),
           "lumpy flat-bottomed blob of 3-6 noisy convex lobes, 35-95 x 30-62 mm, 25-60 mm tall"),
    Family("tool", "organic", _tool, (0.012, 0.036),
           "hammer, spatula or brush lying flat: 12-20 mm handle, 28-60 mm wide head, 55-96 mm long, 12-31 mm tall"),
    Family("lid", "flat", _lid, (0.012, 0.020),
           "round (40-64 mm) or rounded-square (40-62 mm) lid 12-20 mm tall, hollow underside; 13 parts"),
    Family("card", "flat", _card, (0.010, 0.016),
           "deck of cards 70-96 x 48-62 mm, 10-16 mm tall, square or rounded corners; 1 part"),
    Family("coin", "flat", _coin, (0.010, 0.014),
           "thick round or 6-12-gon token 25-60 mm across, 10-14 mm tall; 1 part"),
    Family("carton", "carton", _carton, (0.016, 0.095),
           "milk, juice, tea, matchbox or mini-cereal carton, up to 96 x 63 mm footprint, 17-94 mm tall"),
)}
