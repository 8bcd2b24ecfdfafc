"""Graspable objects: a procedural generator, a mesh-folder loader and a function that adds them to an MjSpec.

Every object lives in its own local frame (metres). Generated objects are built so that with the identity
orientation they rest stably on their bottom, and so that in any resting pose their height is 2-10 cm and
their narrowest horizontal width (the parallel-jaw opening of a top-down grasp) is at most 70 mm.

Drop an object without initial penetration at ``z = table_z + obj.resting_bottom_offset(quat) + clearance``.

    rng = np.random.default_rng(0)
    obj = generate_object(rng, "mug")
    add_object(spec, obj, "obj0", pos=(0.5, 0.0, obj.resting_bottom_offset() + 0.002))
"""

from __future__ import annotations

import colorsys
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import mujoco
import numpy as np

from scenes.errors import SceneError
from scenes.meshes import (
    MESH_EXTENSIONS,
    convex_hull,
    min_face_width,
    min_horizontal_width,
    read_mesh,
    sample_triangles,
    stable_face_normal,
)

SHAPES = ("box", "cylinder", "sphere", "capsule", "ellipsoid", "L", "T", "U", "mug", "convex")
"""The primitive families, the default object set of every scene and dataset (the shipped network's data)."""
HOUSEHOLD_GROUPS = {
    "revolved": ("bottle", "cup", "bowl", "vase", "can"),
    "extruded": ("polygon", "letter", "bracket", "plate"),
    "organic": ("blob", "tool"),
    "flat": ("lid", "card", "coin"),
    "carton": ("carton",),
}
"""The household-like families of :mod:`scenes.families` by group."""
HOUSEHOLD = tuple(f for group in HOUSEHOLD_GROUPS.values() for f in group)
RANDOM = ("composite", "shell")
"""Random training shapes (:mod:`scenes.random_shapes`): opt in with ``--families seen,random``; never held out
and not in ``seen`` or ``all`` (which name the families the committed datasets and results were drawn from)."""
FAMILIES = (*SHAPES, *HOUSEHOLD, *RANDOM)
"""Every family :func:`generate_object` can make (a family is an object ``shape``); loaded meshes are ``"mesh"``."""
SHAPE_CATEGORIES = (*FAMILIES, "mesh")
HELD_OUT_FAMILIES = ("cup", "bracket", "tool", "lid", "carton")
"""One household family of each group, never in the training data of the shipped network: the family-wise
test (``--split family``, ``--families held-out``)."""
PART_TYPES = ("box", "sphere", "cylinder", "capsule", "ellipsoid", "mesh")
_SIZE_LEN = {"box": 3, "sphere": 1, "cylinder": 2, "capsule": 2, "ellipsoid": 3, "mesh": 0}

N_SURFACE_POINTS = 400
MAX_GRASP_WIDTH = 0.070  # [m] widest top-down grasp an object must offer
HEIGHT_RANGE = (0.020, 0.100)  # [m] resting height of the primitive families (household ones state their own)
MASS_RANGE = (0.03, 0.3)  # [kg]
MAX_MESH_EXTENT = 0.30  # [m] longest side of a user mesh's bounding box: the workspace's side
MIN_MESH_EXTENT = 0.005  # [m] shortest longest side of a user mesh: smaller ones are a unit mistake
CONTACT_SOLREF = (0.01, 1.0)  # (time constant [s], damping ratio): stiff, needs timestep <= 0.005 s
CONTACT_SOLIMP = (0.95, 0.99, 0.001, 0.5, 2.0)
# [N s/m] and [N m s/rad] on the free joint: a faint drag standing in for the rolling resistance that condim 4
# lacks, so spheres and ellipsoids stop rolling and rocking (decay ~0.2 s) while transport is unaffected.
FREE_JOINT_DAMPING = 2e-4
_MARGIN = 0.004  # [m] generated objects keep this much below the width/height limits


def _quat_mat(q: Sequence[float]) -> np.ndarray:
    """Rotation matrix of a MuJoCo quaternion (w, x, y, z), normalised first."""
    w, x, y, z = np.asarray(q, dtype=np.float64) / np.linalg.norm(q)
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])


@dataclass(frozen=True, eq=False)
class GeomPart:
    """One rigid part of an object, in the object's frame. ``size`` follows MuJoCo: box half-extents (3),
    sphere radius (1), cylinder / capsule (radius, half-length along local z) (2), ellipsoid semi-axes (3);
    a ``mesh`` part has ``vertices`` (N, 3) [m] and triangle ``faces`` (M, 3) instead."""

    type: str
    size: tuple[float, ...] = ()
    pos: tuple[float, float, float] = (0.0, 0.0, 0.0)
    quat: tuple[float, float, float, float] = (1.0, 0.0, 0.0, 0.0)
    vertices: np.ndarray | None = field(default=None, repr=False)
    faces: np.ndarray | None = field(default=None, repr=False)

    def __post_init__(self) -> None:
        if self.type not in PART_TYPES:
            raise SceneError(f"unknown geom part type {self.type!r}; valid: {', '.join(PART_TYPES)}")
        set_ = object.__setattr__
        set_(self, "size", tuple(float(s) for s in self.size))
        set_(self, "pos", tuple(float(p) for p in self.pos))
        set_(self, "quat", tuple(float(p) for p in self.quat))
        if len(self.size) != _SIZE_LEN[self.type] or any(s <= 0 for s in self.size):
            raise SceneError(f"{self.type} part needs {_SIZE_LEN[self.type]} positive sizes, got {self.size}")
        if self.type == "mesh":
            v = np.array(self.vertices, dtype=np.float64)
            f = np.array(self.faces, dtype=np.int64)
            if v.ndim != 2 or v.shape[1] != 3 or f.ndim != 2 or f.shape[1] != 3 or len(f) == 0:
                raise SceneError(f"mesh part needs vertices (N, 3) and faces (M, 3), got {v.shape}, {f.shape}")
            v.flags.writeable = f.flags.writeable = False
            set_(self, "vertices", v)
            set_(self, "faces", f)

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, GeomPart):
            return NotImplemented
        same = (self.type, self.size, self.pos, self.quat) == (other.type, other.size, other.pos, other.quat)
        if self.type == "mesh" and same:
            return np.array_equal(self.vertices, other.vertices) and np.array_equal(self.faces, other.faces)
        return same

    __hash__ = None  # type: ignore[assignment]

    @property
    def rotation(self) -> np.ndarray:
        """3x3 rotation of the part frame in the object frame."""
        return _quat_mat(self.quat)

    def volume(self) -> float:
        """Solid volume [m^3] (convex hull volume for a mesh)."""
        s = self.size
        if self.type == "box":
            return 8 * s[0] * s[1] * s[2]
        if self.type == "sphere":
            return 4 / 3 * np.pi * s[0] ** 3
        if self.type == "cylinder":
            return 2 * np.pi * s[0] ** 2 * s[1]
        if self.type == "capsule":
            return 2 * np.pi * s[0] ** 2 * s[1] + 4 / 3 * np.pi * s[0] ** 3
        if self.type == "ellipsoid":
            return 4 / 3 * np.pi * s[0] * s[1] * s[2]
        return convex_hull(self.vertices, "mesh part")[2]

    def support(self, direction: Sequence[float]) -> float:
        """max over the part of ``p . d`` (object frame), for a unit direction ``d``."""
        d_obj = np.asarray(direction, dtype=np.float64)
        d = self.rotation.T @ d_obj
        s = self.size
        base = float(np.dot(self.pos, d_obj))
        if self.type == "box":
            return base + float(np.abs(d) @ np.asarray(s))
        if self.type == "sphere":
            return base + s[0]
        if self.type == "ellipsoid":
            return base + float(np.linalg.norm(np.asarray(s) * d))
        if self.type == "cylinder":
            return base + s[1] * abs(d[2]) + s[0] * float(np.hypot(d[0], d[1]))
        if self.type == "capsule":
            return base + s[1] * abs(d[2]) + s[0]
        return base + float((self.vertices @ d).max())

    def sample_surface(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """About ``n`` points on the part's surface (object frame); boxes and meshes add corners."""
        s = self.size
        if self.type == "mesh":  # hull corners (at most n/2 of them) plus points spread over the triangles
            corners = convex_hull(self.vertices, "mesh part")[0]
            if len(corners) > n // 2:
                corners = corners[np.sort(rng.choice(len(corners), n // 2, replace=False))]
            p = np.vstack([corners, sample_triangles(self.vertices, self.faces, n, rng)])
        elif self.type == "box":
            a = np.asarray(s)
            areas = np.array([a[1] * a[2], a[0] * a[2], a[0] * a[1]])
            axis = rng.choice(3, size=n, p=areas / areas.sum())
            p = rng.uniform(-1, 1, (n, 3)) * a
            p[np.arange(n), axis] = np.where(rng.random(n) < 0.5, -1, 1) * a[axis]
            corners = np.array([[i, j, k] for i in (-1, 1) for j in (-1, 1) for k in (-1, 1)]) * a
            p = np.vstack([corners, p])
        elif self.type in ("sphere", "ellipsoid"):
            u = rng.normal(size=(n, 3))
            p = u / np.linalg.norm(u, axis=1, keepdims=True) * (s if self.type == "ellipsoid" else s[0])
        else:  # cylinder / capsule: side wall plus caps (discs or hemispheres)
            r, h = s
            side, cap = 4 * np.pi * r * h, (np.pi * r * r if self.type == "cylinder" else 2 * np.pi * r * r)
            n_side = int(round(n * side / (side + 2 * cap)))
            phi = rng.uniform(0, 2 * np.pi, n_side)
            wall = np.stack([r * np.cos(phi), r * np.sin(phi), rng.uniform(-h, h, n_side)], axis=1)
            m = n - n_side
            sign = np.where(rng.random(m) < 0.5, -1.0, 1.0)
            if self.type == "cylinder":
                rho, phi = r * np.sqrt(rng.random(m)), rng.uniform(0, 2 * np.pi, m)
                caps = np.stack([rho * np.cos(phi), rho * np.sin(phi), sign * h], axis=1)
            else:
                u = rng.normal(size=(m, 3))
                caps = u / np.linalg.norm(u, axis=1, keepdims=True) * r
                caps[:, 2] = np.abs(caps[:, 2]) * sign + sign * h
            p = np.vstack([wall, caps])
        return p @ self.rotation.T + np.asarray(self.pos)

    def contains(self, points: np.ndarray, margin: float = 1e-5) -> np.ndarray:
        """Boolean mask of object-frame points strictly inside the part (deeper than ``margin``)."""
        p = (np.asarray(points) - np.asarray(self.pos)) @ self.rotation
        s = self.size
        if self.type == "box":
            return np.all(np.abs(p) < np.asarray(s) - margin, axis=1)
        if self.type == "sphere":
            return np.linalg.norm(p, axis=1) < s[0] - margin
        if self.type == "ellipsoid":
            return np.linalg.norm(p / np.asarray(s), axis=1) < 1 - margin / max(s)
        if self.type == "cylinder":
            return (np.hypot(p[:, 0], p[:, 1]) < s[0] - margin) & (np.abs(p[:, 2]) < s[1] - margin)
        if self.type == "capsule":
            q = p.copy()
            q[:, 2] -= np.clip(q[:, 2], -s[1], s[1])
            return np.linalg.norm(q, axis=1) < s[0] - margin
        return self._hull_contains(p, margin)  # a mesh collides as its convex hull: that is its solid

    def _hull_contains(self, p: np.ndarray, margin: float) -> np.ndarray:
        v, f = convex_hull(self.vertices, "mesh part")[:2]
        tri = v[f]
        n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
        norm = np.linalg.norm(n, axis=1)
        ok = norm > 1e-12
        n, tri = n[ok] / norm[ok, None], tri[ok]
        centre = v.mean(axis=0)
        off = np.einsum("ij,ij->i", n, tri[:, 0])
        flip = n @ centre > off  # orient every plane outwards (the faces of a hull may be wound either way)
        n[flip], off[flip] = -n[flip], -off[flip]
        return np.all(p @ n.T < off - margin, axis=1)


@dataclass(frozen=True)
class ObjectSpec:
    """A graspable rigid object: parts in its local frame, mass [kg], colour, sliding friction coefficient.

    ``points_local`` (N, 3) [m] are deterministic points on the outer surface (points of one part buried
    inside another are dropped), for an oracle grasp planner: transform them by the body's pose.
    """

    name: str
    shape: str
    geoms: tuple[GeomPart, ...]
    mass_kg: float
    rgba: tuple[float, float, float, float]
    friction: float = 1.0
    points_local: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        if self.shape not in SHAPE_CATEGORIES:
            raise SceneError(f"unknown object shape {self.shape!r}; valid: {', '.join(SHAPE_CATEGORIES)}")
        if not self.geoms or not all(isinstance(g, GeomPart) for g in self.geoms):
            raise SceneError(f"object {self.name!r} needs a non-empty tuple of GeomPart")
        if not (self.mass_kg > 0 and self.friction > 0 and len(self.rgba) == 4):
            raise SceneError(f"object {self.name!r}: mass and friction must be > 0 and rgba 4 floats")
        object.__setattr__(self, "geoms", tuple(self.geoms))
        object.__setattr__(self, "rgba", tuple(float(c) for c in self.rgba))
        object.__setattr__(self, "points_local", self._sample_points())

    def _sample_points(self) -> np.ndarray:
        rng = np.random.default_rng(0)  # points depend on the geometry only
        areas = np.array([_surface_area(g) for g in self.geoms])
        counts = np.maximum(16, np.round(N_SURFACE_POINTS * areas / areas.sum())).astype(int)
        kept = []
        for k, (g, n) in enumerate(zip(self.geoms, counts, strict=True)):
            p = g.sample_surface(int(n), rng)
            for j, other in enumerate(self.geoms):
                if j != k:
                    p = p[~other.contains(p)]
            kept.append(p)
        pts = np.vstack(kept)
        pts.flags.writeable = False
        return pts

    def support(self, direction: Sequence[float]) -> float:
        """max of ``p . d`` over the object (local frame), for a unit direction ``d`` [m]."""
        return max(g.support(direction) for g in self.geoms)

    def resting_bottom_offset(self, quat_wxyz: Sequence[float] = (1.0, 0.0, 0.0, 0.0)) -> float:
        """Height [m] of the body origin above the table when the object, rotated by ``quat_wxyz``, touches
        it with its lowest point. Exact for primitives and meshes."""
        return self.support(_quat_mat(quat_wxyz).T @ np.array([0.0, 0.0, -1.0]))

    def height(self, quat_wxyz: Sequence[float] = (1.0, 0.0, 0.0, 0.0)) -> float:
        """Vertical extent [m] of the object in orientation ``quat_wxyz``."""
        up = _quat_mat(quat_wxyz).T @ np.array([0.0, 0.0, 1.0])
        return self.support(up) + self.support(-up)

    @property
    def bounding_radius(self) -> float:
        """Radius [m] of a sphere about the local origin that contains the object (any orientation)."""
        return max(_part_radius(g) for g in self.geoms)

    def volume(self) -> float:
        """Sum of the part volumes [m^3] (overlaps counted twice)."""
        return float(sum(g.volume() for g in self.geoms))


def _part_radius(g: GeomPart) -> float:
    s = g.size
    if g.type == "mesh":
        return float(np.linalg.norm(g.vertices @ g.rotation.T + np.asarray(g.pos), axis=1).max())
    local = {"box": np.linalg.norm(s), "sphere": s[0], "ellipsoid": max(s)}.get(g.type)
    if local is None:  # cylinder or capsule
        local = np.hypot(s[0], s[1]) if g.type == "cylinder" else s[0] + s[1]
    return float(np.linalg.norm(g.pos) + local)


def _surface_area(g: GeomPart) -> float:
    s = g.size
    if g.type == "box":
        return 8 * (s[0] * s[1] + s[1] * s[2] + s[0] * s[2])
    if g.type == "sphere":
        return 4 * np.pi * s[0] ** 2
    if g.type == "cylinder":
        return 4 * np.pi * s[0] * s[1] + 2 * np.pi * s[0] ** 2
    if g.type == "capsule":
        return 4 * np.pi * s[0] * s[1] + 4 * np.pi * s[0] ** 2
    if g.type == "ellipsoid":  # Knud Thomsen's approximation
        a, b, c = (x**1.6 for x in s)
        return 4 * np.pi * ((a * b + a * c + b * c) / 3) ** (1 / 1.6)
    tri = g.vertices[g.faces]
    return float(0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1).sum())


# --------------------------------------------------------------------------------------------------------------
# Procedural generator. Each builder returns parts whose every resting pose fits the gripper (see module doc).

_Y90 = (float(np.cos(np.pi / 4)), 0.0, float(np.sin(np.pi / 4)), 0.0)  # local z -> object x


def _box(rng: np.random.Generator) -> list[GeomPart]:
    dims = np.array([rng.uniform(0.022, 0.065), rng.uniform(0.022, 0.065), rng.uniform(0.022, 0.094)])
    return [GeomPart("box", tuple(rng.permutation(dims) / 2))]


def _cylinder(rng: np.random.Generator) -> list[GeomPart]:
    return [GeomPart("cylinder", (rng.uniform(0.011, 0.031), rng.uniform(0.011, 0.047)))]


def _sphere(rng: np.random.Generator) -> list[GeomPart]:
    return [GeomPart("sphere", (rng.uniform(0.011, 0.032),))]


def _capsule(rng: np.random.Generator) -> list[GeomPart]:  # lying along x
    return [GeomPart("capsule", (rng.uniform(0.011, 0.03), rng.uniform(0.008, 0.035)), quat=_Y90)]


def _ellipsoid(rng: np.random.Generator) -> list[GeomPart]:  # shortest axis vertical: stable
    axes = [rng.uniform(0.02, 0.045), rng.uniform(0.011, 0.032), rng.uniform(0.011, 0.032)]
    return [GeomPart("ellipsoid", tuple(sorted(axes, reverse=True)))]


_OVERLAP = 0.002  # [m] parts of a composite interpenetrate so that shared faces are inside, not surface


def _slab(x0: float, x1: float, y0: float, y1: float, t: float) -> GeomPart:
    """Axis-aligned box spanning [x0, x1] x [y0, y1] x [-t/2, t/2]."""
    return GeomPart("box", ((x1 - x0) / 2, (y1 - y0) / 2, t / 2), pos=((x0 + x1) / 2, (y0 + y1) / 2, 0.0))


def _l_shape(rng: np.random.Generator) -> list[GeomPart]:
    t, w = rng.uniform(0.022, 0.05), rng.uniform(0.018, 0.03)
    a, b = rng.uniform(0.045, 0.075), rng.uniform(0.045, 0.075)
    return [_slab(0, a, 0, w, t), _slab(0, w, w - _OVERLAP, b, t)]


def _t_shape(rng: np.random.Generator) -> list[GeomPart]:
    t, w = rng.uniform(0.022, 0.05), rng.uniform(0.018, 0.028)
    a, b = rng.uniform(0.045, 0.075), rng.uniform(0.03, 0.06)
    return [_slab(-a / 2, a / 2, 0, w, t), _slab(-w / 2, w / 2, -b, _OVERLAP, t)]


def _u_shape(rng: np.random.Generator) -> list[GeomPart]:
    t, w = rng.uniform(0.022, 0.05), rng.uniform(0.015, 0.025)
    a, b = rng.uniform(0.045, 0.065), rng.uniform(0.025, 0.05)
    return [_slab(-a / 2, a / 2, 0, w, t), _slab(-a / 2, -a / 2 + w, w - _OVERLAP, w + b, t),
            _slab(a / 2 - w, a / 2, w - _OVERLAP, w + b, t)]


def _mug(rng: np.random.Generator) -> list[GeomPart]:
    """Solid cylinder body plus a three-bar handle sticking out along +x. At most 66 mm tall, so that lying on
    its side (handle included) it is still <= 66 mm across along its axis."""
    r, h = rng.uniform(0.022, 0.032), rng.uniform(0.025, 0.033)
    reach, bar = rng.uniform(0.015, 0.025), rng.uniform(0.004, 0.006)  # handle reach and bar half-thickness
    z = 0.6 * h
    return [GeomPart("cylinder", (r, h)),
            GeomPart("box", ((reach + 0.003) / 2, bar, bar), pos=(r + (reach - 0.003) / 2, 0.0, z)),
            GeomPart("box", ((reach + 0.003) / 2, bar, bar), pos=(r + (reach - 0.003) / 2, 0.0, -z)),
            GeomPart("box", (bar, bar, z + bar), pos=(r + reach - bar, 0.0, 0.0))]


def _convex(rng: np.random.Generator) -> list[GeomPart]:
    """Hull of 10-24 random points in an ellipsoid whose two short semi-axes are <= 30 mm (so every
    horizontal cut has a <= 60 mm width), centred at its solid centroid and turned onto its stable face."""
    n = int(rng.integers(10, 25))
    axes = np.array([rng.uniform(0.025, 0.045), rng.uniform(0.014, 0.03), rng.uniform(0.014, 0.03)])
    u = rng.normal(size=(n, 3))
    pts = u / np.linalg.norm(u, axis=1, keepdims=True) * rng.uniform(0.7, 1.0, (n, 1)) * axes
    v, f, _, c = convex_hull(pts, "random point cloud")
    v = v - c
    normal, _ = stable_face_normal(v, np.zeros(3))
    v = v @ _align(normal, np.array([0.0, 0.0, -1.0])).T
    v *= min(1.0, (MAX_GRASP_WIDTH - 2 * _MARGIN) / max(min_horizontal_width(v), 1e-9))
    return [GeomPart("mesh", vertices=v, faces=f)]


def _align(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Rotation matrix turning unit vector ``a`` onto unit vector ``b``."""
    v, c = np.cross(a, b), float(np.dot(a, b))
    if c < -1 + 1e-9:  # opposite: half-turn about any axis perpendicular to a
        axis = np.cross(a, [1.0, 0.0, 0.0] if abs(a[0]) < 0.9 else [0.0, 1.0, 0.0])
        axis /= np.linalg.norm(axis)
        return 2 * np.outer(axis, axis) - np.eye(3)
    vx = np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])
    return np.eye(3) + vx + vx @ vx / (1 + c)


_BUILDERS: dict[str, Callable[[np.random.Generator], list[GeomPart]]] = {
    "box": _box, "cylinder": _cylinder, "sphere": _sphere, "capsule": _capsule, "ellipsoid": _ellipsoid,
    "L": _l_shape, "T": _t_shape, "U": _u_shape, "mug": _mug, "convex": _convex,
}


def _recentre(parts: list[GeomPart]) -> tuple[GeomPart, ...]:
    """Shift primitive parts so the volume-weighted centre of the parts is the local origin."""
    if any(p.type == "mesh" for p in parts):
        return tuple(parts)
    vols = np.array([p.volume() for p in parts])
    c = (vols[:, None] * np.array([p.pos for p in parts])).sum(axis=0) / vols.sum()
    return tuple(GeomPart(p.type, p.size, tuple(np.asarray(p.pos) - c), p.quat) for p in parts)


def _random_rgba(rng: np.random.Generator) -> tuple[float, float, float, float]:
    """A saturated, bright colour (value >= 0.65 so objects stand out from a dark table)."""
    r, g, b = colorsys.hsv_to_rgb(rng.random(), rng.uniform(0.45, 0.9), rng.uniform(0.65, 1.0))
    return (float(r), float(g), float(b), 1.0)


def family_groups() -> dict[str, tuple[str, ...]]:
    """Names ``--families`` accepts besides single families: ``primitive``, ``household``, ``held-out``,
    ``seen`` (every named family but the held-out ones), ``all`` (every named family), the household groups
    (``revolved``, ...) and ``random`` (the random training shapes, only when named)."""
    named = tuple(f for f in FAMILIES if f not in RANDOM)
    return {"primitive": SHAPES, "household": HOUSEHOLD, "held-out": HELD_OUT_FAMILIES,
            "seen": tuple(f for f in named if f not in HELD_OUT_FAMILIES), "all": named, **HOUSEHOLD_GROUPS,
            "random": RANDOM}


def resolve_families(families: str | Sequence[str] | None) -> tuple[str, ...]:
    """The families named by ``families``: comma-separated (or a sequence of) family or group names (see
    :func:`family_groups`), in :data:`FAMILIES` order, no repeats; ``None`` gives the default :data:`SHAPES`."""
    if families is None:
        return SHAPES
    names = [n.strip() for n in families.split(",")] if isinstance(families, str) else list(families)
    groups = family_groups()
    chosen: set[str] = set()
    for n in names:
        if n in groups:
            chosen.update(groups[n])
        elif n in FAMILIES:
            chosen.add(n)
        else:
            raise SceneError(f"unknown object family {n!r}; valid: {', '.join(FAMILIES)} or a group: "
                             f"{', '.join(groups)}")
    if not chosen:
        raise SceneError(f"no object family named in {families!r}; valid: {', '.join(FAMILIES)}")
    return tuple(f for f in FAMILIES if f in chosen)


def families_problem(families: str | Sequence[str] | None, objects_dir=None) -> str | None:
    """Why a ``--families`` request is invalid (with ``--objects-dir`` too, or an unknown name), or None."""
    if families is None:
        return None
    if objects_dir is not None:
        return "--families and --objects-dir exclude each other (a mesh folder is its own set)"
    try:
        resolve_families(families)
    except SceneError as exc:
        return str(exc)
    return None


def _builder(shape: str) -> tuple[Callable[[np.random.Generator], list[GeomPart]], tuple[float, float]]:
    if shape in _BUILDERS:
        return _BUILDERS[shape], HEIGHT_RANGE
    from scenes.families import HOUSEHOLD_FAMILIES

    if shape in RANDOM:
        from scenes.random_shapes import RANDOM_FAMILIES

        fam = RANDOM_FAMILIES[shape]
    else:
        fam = HOUSEHOLD_FAMILIES[shape]
    return fam.build, fam.height_range


def generate_object(rng: np.random.Generator, shape: str | None = None, name: str = "obj",
                    families: str | Sequence[str] | None = None) -> ObjectSpec:
    """A random graspable object of ``shape`` (one of :data:`FAMILIES`; ``None``: a uniform choice among
    ``families``, default the primitive :data:`SHAPES`).

    Same generator state, same object. With the identity orientation the object rests on its bottom, its
    resting height is within its family's range (2-10 cm for the primitives, as low as 1 cm for the flat ones)
    and its narrowest horizontal width is <= 70 mm; mass 0.03-0.3 kg.
    """
    if not isinstance(rng, np.random.Generator):
        raise SceneError(f"rng must be a numpy.random.Generator, got {type(rng).__name__}")
    if shape is None:
        pool = resolve_families(families)
        shape = pool[int(rng.integers(len(pool)))]
    if shape not in FAMILIES:
        hint = " (load meshes with load_mesh_objects)" if shape == "mesh" else ""
        raise SceneError(f"unknown object shape {shape!r}{hint}; valid: {', '.join(FAMILIES)}")
    build, (lo, hi) = _builder(shape)
    if shape in SHAPES:  # the primitives keep a margin inside HEIGHT_RANGE
        lo, hi = lo + _MARGIN, hi - _MARGIN
    for _ in range(50):
        parts = _recentre(build(rng))
        density = rng.uniform(300.0, 900.0)  # [kg/m^3] wood to dense plastic
        rgba = _random_rgba(rng)
        volume = sum(p.volume() for p in parts)
        mass = float(np.clip(density * volume, *MASS_RANGE))
        obj = ObjectSpec(name=name, shape=shape, geoms=parts, mass_kg=mass, rgba=rgba)
        height = obj.height()
        if (lo - 1e-9 <= height <= hi + 1e-9
                and min_horizontal_width(obj.points_local) <= MAX_GRASP_WIDTH - _MARGIN):
            return obj
    raise SceneError(f"could not generate a graspable {shape!r} in 50 tries")  # pragma: no cover


def stable_orientation(obj: ObjectSpec) -> np.ndarray:
    """Quaternion (w, x, y, z) in which ``obj`` rests stably on the table, standing on its bottom.

    Generated objects are built to rest on their bottom in the identity orientation, which is returned for
    them. For ``"mesh"`` objects (whose file orientation is kept) the face of the convex hull nearest the hull's
    solid centroid is turned to face down (:func:`scenes.meshes.stable_face_normal`): a convex body always rests
    stably on that face. Compose a yaw on the left to turn the object about the vertical.
    """
    if obj.shape != "mesh":
        return np.array([1.0, 0.0, 0.0, 0.0])
    pts = [g.vertices @ g.rotation.T + np.asarray(g.pos) for g in obj.geoms if g.type == "mesh"]
    pts.append(obj.points_local)  # covers primitive parts of mixed objects too
    hull_v, _, _, centroid = convex_hull(np.vstack(pts), f"object {obj.name!r}")
    normal, _ = stable_face_normal(hull_v, centroid)
    q = np.zeros(4)
    mujoco.mju_mat2Quat(q, _align(normal, np.array([0.0, 0.0, -1.0])).reshape(9))
    return q


# --------------------------------------------------------------------------------------------------------------
# Mesh folders


def _unit_hint(size_m: float, scale: float) -> str:
    """``" (in millimetres? try --object-scale 0.001)"`` when another unit would give a graspable size."""
    for unit, factor in (("millimetres", 1e-3), ("centimetres", 1e-2), ("metres", 1.0), ("kilometres", 1e3)):
        s = size_m / scale * factor
        if 0.01 <= s <= MAX_GRASP_WIDTH and factor != scale:
            return f" (in {unit}? try --object-scale {factor:g})"
    return ""


def load_mesh_objects(directory: str | Path, scale: float = 1.0,
                      rng: np.random.Generator | None = None) -> list[ObjectSpec]:
    """One ``"mesh"`` object per ``.obj`` / ``.stl`` file of ``directory`` (sorted by file name).

    Vertices are multiplied by ``scale`` (e.g. 0.001 for files in millimetres) and re-centred at the solid
    centroid of their convex hull (what MuJoCo collides with); orientation is kept as in the file. Mass is
    the hull volume at 500 kg/m^3 clipped to 0.03-0.3 kg; colours come from ``rng`` (default seed 0).
    """
    if not (isinstance(scale, int | float) and np.isfinite(scale) and scale > 0):
        raise SceneError(f"mesh scale must be a positive number, got {scale!r}")
    folder = Path(directory)
    if not folder.is_dir():
        raise SceneError(f"mesh directory {folder} does not exist or is not a directory")
    files = sorted(p for p in folder.iterdir() if p.is_file() and p.suffix.lower() in MESH_EXTENSIONS)
    if not files:
        raise SceneError(f"no mesh files in {folder} (accepted extensions: {', '.join(MESH_EXTENSIONS)})")
    rng = np.random.default_rng(0) if rng is None else rng
    objects, names = [], set()
    for path in files:
        vertices, faces = read_mesh(path)
        hull_v, _, volume, centroid = convex_hull(vertices * scale, f"mesh file {path}")
        vertices = vertices * scale - centroid
        thinnest = min_face_width(hull_v)
        if thinnest > MAX_GRASP_WIDTH:
            raise SceneError(f"mesh file {path} is {thinnest * 1000:.0f} mm across at its thinnest with "
                             f"scale={scale}: too wide for a <= 70 mm grasp; use a smaller scale"
                             f"{_unit_hint(thinnest, scale)}")
        with np.errstate(over="ignore", invalid="ignore"):
            longest = float(np.max(np.ptp(hull_v, axis=0)))
        if not longest <= MAX_MESH_EXTENT:  # thin but absurdly long (a stray vertex): MuJoCo cannot weigh it
            raise SceneError(f"mesh file {path} is {longest:.3g} m long with scale={scale}: longer than the "
                             f"{MAX_MESH_EXTENT:.2f} m workspace (a stray vertex, or the wrong unit?)")
        if longest < MIN_MESH_EXTENT:
            raise SceneError(f"mesh file {path} is {longest * 1000:.3g} mm long with scale={scale}: smaller than "
                             f"the {MIN_MESH_EXTENT * 1000:.0f} mm the gripper can take{_unit_hint(longest, scale)}")
        name = path.stem if path.stem not in names else path.name
        names.add(name)
        objects.append(ObjectSpec(name=name, shape="mesh", geoms=(GeomPart("mesh", vertices=vertices,
                                  faces=faces),), mass_kg=float(np.clip(500.0 * volume, *MASS_RANGE)),
                                  rgba=_random_rgba(rng)))
    return objects


# --------------------------------------------------------------------------------------------------------------
# MjSpec


def add_object(spec: mujoco.MjSpec, obj: ObjectSpec, body_name: str, pos: Sequence[float],
               quat_wxyz: Sequence[float] = (1.0, 0.0, 0.0, 0.0)) -> mujoco.MjsBody:
    """Add ``obj`` as world body ``body_name`` with one free joint ``f"{body_name}_joint"``.

    Geoms ``f"{body_name}_geom{k}"`` collide with condim 4 and friction (obj.friction, 0.005, 0.0001); the
    mass is split over the parts by volume; mesh parts become assets ``f"{body_name}_mesh{k}"``.
    """
    pos = np.asarray(pos, dtype=np.float64)
    quat = np.asarray(quat_wxyz, dtype=np.float64)
    if pos.shape != (3,) or quat.shape != (4,) or not np.linalg.norm(quat) > 0:
        raise SceneError(f"add_object needs pos (3,) and a non-zero quat (4,), got {pos.shape}, {quat.shape}")
    if spec.body(body_name) is not None:
        raise SceneError(f"body {body_name!r} already exists in the spec")
    body = spec.worldbody.add_body(name=body_name, pos=pos.tolist(), quat=(quat / np.linalg.norm(quat)).tolist())
    joint = body.add_freejoint(name=f"{body_name}_joint")
    joint.damping = [FREE_JOINT_DAMPING, 0.0, 0.0]  # linear coefficient, then polynomial terms
    vols = np.array([g.volume() for g in obj.geoms])
    masses = obj.mass_kg * vols / vols.sum()
    for k, (part, mass) in enumerate(zip(obj.geoms, masses, strict=True)):
        extra = {}
        if part.type == "mesh":
            mesh_name = f"{body_name}_mesh{k}"
            if spec.mesh(mesh_name) is not None:
                raise SceneError(f"mesh asset {mesh_name!r} already exists in the spec")
            mesh = spec.add_mesh(name=mesh_name, uservert=part.vertices.ravel().tolist(),
                                 userface=part.faces.ravel().tolist())
            mesh.inertia = mujoco.mjtMeshInertia.mjMESH_INERTIA_CONVEX
            extra["meshname"] = mesh_name
        else:
            extra["size"] = [*part.size, *[0.0] * (3 - len(part.size))]
        body.add_geom(name=f"{body_name}_geom{k}", type=_GEOM_TYPES[part.type], pos=list(part.pos),
                      quat=list(part.quat), mass=float(mass), rgba=list(obj.rgba), condim=4,
                      friction=[obj.friction, 0.005, 0.0001], solref=list(CONTACT_SOLREF),
                      solimp=list(CONTACT_SOLIMP), **extra)
    return body


_GEOM_TYPES = {
    "box": mujoco.mjtGeom.mjGEOM_BOX, "sphere": mujoco.mjtGeom.mjGEOM_SPHERE,
    "cylinder": mujoco.mjtGeom.mjGEOM_CYLINDER, "capsule": mujoco.mjtGeom.mjGEOM_CAPSULE,
    "ellipsoid": mujoco.mjtGeom.mjGEOM_ELLIPSOID, "mesh": mujoco.mjtGeom.mjGEOM_MESH,
}
