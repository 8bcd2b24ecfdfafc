"""Random training shapes (issue 25): families that span what the named ones do not, so that a new family
falls inside what training saw. Never held out, never in ``seen``/``all`` (opt in: ``--families seen,random``).

- ``composite``: a random union of a flat-bottomed base (box, cylinder or random convex prism) and 1-3 extras on
  top: posts, thin walls (3.5-6 mm), a thin overhanging plate, or an upright ring (a hole through the object);
- ``shell``: a random revolved or extruded thin-walled shell, open at the top (a random profile, 3.5-5 mm wall,
  with or without a bottom).

Both meet :mod:`scenes.families`' constraints (convex parts, >= 3 mm thick, rests on a flat bottom, fits the
80 mm gripper in any resting pose, everything from the ``rng`` passed in).
"""

from __future__ import annotations

import numpy as np

from scenes.families import (
    _MIN_WALL,
    MAX_PARTS,
    Family,
    _box,
    _centred,
    _disc_in_wall,
    _fit_xy,
    _prism,
    _wall,
    _zcyl,
)
from scenes.objects import _OVERLAP, GeomPart

MAX_HEIGHT_M = 0.058  # [m] so that, lying on a side, the object is still <= 62 mm across


def _convex_outline(rng: np.random.Generator, lx: float, ly: float) -> np.ndarray:
    """A random convex polygon (5-8 corners) inside an lx x ly ellipse [m]."""
    n = int(rng.integers(5, 9))
    ang = np.sort(rng.uniform(0, 2 * np.pi, n))
    r = rng.uniform(0.8, 1.0, n)
    return np.column_stack([lx / 2 * r * np.cos(ang), ly / 2 * r * np.sin(ang)])


def _inside(rng: np.random.Generator, lx: float, ly: float, margin: float) -> np.ndarray:
    """A random (x, y) [m] at least ``margin`` inside an lx x ly ellipse."""
    a, r = rng.uniform(0, 2 * np.pi), np.sqrt(rng.uniform(0, 1))
    return np.array([(lx / 2 - margin) * r * np.cos(a), (ly / 2 - margin) * r * np.sin(a)])


def _composite(rng: np.random.Generator) -> list[GeomPart]:
    lx = rng.uniform(0.035, 0.080)
    ly = rng.uniform(0.025, min(0.058, lx))
    h = rng.uniform(0.012, 0.035)
    kind = ("box", "cylinder", "prism")[int(rng.integers(3))]
    if kind == "box":
        parts = [_box(-lx / 2, lx / 2, -ly / 2, ly / 2, 0.0, h)]
    elif kind == "cylinder":
        lx = ly
        parts = [_zcyl(ly / 2, 0.0, h)]
    else:
        parts = [_prism(_fit_xy(_convex_outline(rng, lx, ly), 0.080, 0.058), 0.0, h)]
    top = h - _OVERLAP
    for _ in range(int(rng.integers(1, 4))):
        extra = ("post", "wall", "plate", "ring")[int(rng.integers(4))]
        up = rng.uniform(0.010, MAX_HEIGHT_M - h)
        if extra == "post":
            r = rng.uniform(0.005, 0.011)
            x, y = _inside(rng, lx, ly, r + 0.003)
            parts.append(_zcyl(r, top, h + up, x, y))
        elif extra == "wall":
            t = rng.uniform(_MIN_WALL, 0.006)
            yaw = rng.uniform(0, np.pi)
            half = 0.5 * min(lx, ly) * rng.uniform(0.5, 0.9)
            c = _inside(rng, lx, ly, half + t)
            d = half * np.array([np.cos(yaw), np.sin(yaw)])
            outline = np.array([c - d, c + d])
            n = t / 2 * np.array([-np.sin(yaw), np.cos(yaw)])
            parts.append(_prism(np.vstack([outline - n, outline[::-1] + n]), top, h + min(up, 0.030)))
        elif extra == "plate":
            t = rng.uniform(_MIN_WALL, 0.006)
            over = rng.uniform(0.0, 0.008)  # overhang past the base, small enough to rest on the base
            px, py = min(lx + 2 * over, 0.090), min(ly + 2 * over, 0.060)
            parts.append(_box(-px / 2, px / 2, -py / 2, py / 2, h - _OVERLAP / 2, h + t))
            h, top = h + t, h + t - _OVERLAP
        else:  # an upright ring: a hole through the object from the top
            ro = rng.uniform(0.010, min(0.020, min(lx, ly) / 2))
            x, y = _inside(rng, lx, ly, ro)
            ring, _ = _wall([top, h + min(up, 0.025)], [ro, ro], rng.uniform(_MIN_WALL, 0.005), 6,
                            rng.uniform(0, np.pi))
            parts += [GeomPart(p.type, vertices=p.vertices + (x, y, 0.0), faces=p.faces) for p in ring]
        if len(parts) > MAX_PARTS - 6:
            break
    return _centred(parts)


def _shell(rng: np.random.Generator) -> list[GeomPart]:
    height = rng.uniform(0.020, MAX_HEIGHT_M)
    tiers = int(rng.integers(1, 3))
    zs = np.linspace(0.0, height, tiers + 1)
    r_out = rng.uniform(0.016, 0.029, tiers + 1)
    n = int(rng.integers(6, 9))
    t = rng.uniform(_MIN_WALL + 0.0002, 0.005)
    phase = rng.uniform(0, 2 * np.pi)
    parts, delta = _wall(zs, r_out, t, n, phase)
    if rng.uniform() < 0.7:  # a bottom, else a tube
        parts.append(_disc_in_wall(zs, r_out, n, phase, delta, 0.0, max(t, 0.004)))
    return _centred(parts)


RANDOM_FAMILIES: dict[str, Family] = {f.name: f for f in (
    Family("composite", "random", _composite, (0.012, MAX_HEIGHT_M + 0.006),
           "random union: box, cylinder or convex-prism base 35-80 x 25-58 mm with posts, 3.5-6 mm walls, an "
           "overhanging plate or a ring on top, <= 64 mm tall"),
    Family("shell", "random", _shell, (0.020, MAX_HEIGHT_M + 0.001),
           "random thin-walled revolved shell 32-58 mm across, 20-58 mm tall, 3.7-5 mm wall, 1-2 tiers, open top"),
)}
