"""A grasp tried on a twin of what the camera sees: a model-based check a real robot can run too.

The depth image is all the twin knows. Every pixel above the table is a column of material down to the table (what
a camera cannot see below a surface is taken as solid); the columns of one connected region (cut where the height
jumps by more than ``edge_m``) are one rigid object, of a typical density (``density``, kg/m^3) and the objects'
friction. The object under the grasp is free; the others are static, so the fingers can hit them (with
``neighbours="free"`` they are free bodies too, which the target and the hand push). The same
floating gripper and the same trial as the dataset's labels (:class:`pipelines.picking.trials.GraspTrials`) then
try the grasp as planned and moved copies of it (±``jitter_m`` across the table, ±``jitter_rad`` in yaw): the
score is the fraction that hold, and how far the object slid in the pads while they held it
(:class:`TwinCheck`). With ``hand="arm"`` the arm itself makes the trials, as the loop would (:class:`ArmTrials`).
Nothing here reads the simulated world the grasp will be executed in.
"""

from __future__ import annotations

import functools
import math
import zlib
from dataclasses import dataclass
from typing import NamedTuple

import cv2
import mujoco
import numpy as np

from pipelines.picking.planners.ranet import ON_OBJECT_M
from ranet.calibrator import TWIN_PUSH_CAP_MM as PUSH_CAP_MM
from ranet.calibrator import TWIN_SLIP_CAP_MM as SLIP_CAP_MM
from ranet.calibrator import TWIN_TURN_CAP_DEG as TURN_CAP_DEG
from scenes.camera import RgbdFrame, deproject_image
from scenes.objects import CONTACT_SOLIMP, CONTACT_SOLREF, FREE_JOINT_DAMPING, MASS_RANGE
from scenes.scene import TABLE_TOP_Z, Scene, add_environment

TWIN_TARGET = "twin_target"
_COLUMN_BIT = {"floating": 2, "arm": 4}
"""contype of the columns: they touch the hand only (the free one's slab stands on the table). The hand's geoms
(contype 2) get it in their conaffinity; with the floating gripper's bit 2 its two fingers also touch each other,
which only matters once they closed on nothing (rounds 13-14's checks were made so); the arm needs a bit of its own,
or its links would collide with each other."""


FINE_ARENA_BYTES = 128 << 20
"""MuJoCo's arena for a twin of 1 px columns or of sloped ones (2 px hull columns keep the size MuJoCo chooses)."""


@dataclass(frozen=True)
class TwinConfig:
    tile_px: int = 2  # [px] side of a column's footprint
    edge_m: float = 0.015  # [m] a height jump larger than this between neighbouring pixels separates objects
    density: float = 600.0  # [kg/m^3] the generated objects' mean (300-900)
    friction: float = 1.0  # the objects' sliding friction
    columns: str = "hull"  # "hull": each tile the convex hull of its surface points and their feet on the table
    # (the surface's slopes, one contact per tile as the objects' mesh pieces give); "box": flat-topped boxes;
    # "convex": the grasped object one convex hull of its surface points and their feet (round 19: with a look from
    # under the table its feet are its underside, so a convex object's sides slope as its own do); "slope" (round 22):
    # the grasped object's tiles overlapping hulls of their pixels and a ring around them, each pixel with its own
    # foot (``underside``; with looks from under the table, where they saw its underside: view_underside), so that
    # its sides slope across tiles instead of standing as vertical walls; "parts" (round 24): the grasped object a
    # few convex hulls of its pixels' surface points and feet (``underside``; with looks from under, where they saw
    # its underside), split until each fills its hull (:func:`convex_parts`), so that the pads touch it at the few
    # points a primitive or mesh piece gives instead of a tile's wall each; "boxparts" (round 24h): each such part
    # the box primitive of its footprint's least-area rectangle and its material's height range (a carton, a plate
    # or a bracket's flanges as the boxes they are made of)
    copies: int = 6  # moved copies besides the grasp as planned
    lift_s: float = 0.75  # [s] the arm's lift (pipelines.picking.trials.ARM_LIFT_S) and hold
    hold_s: float = 0.3
    jitter_m: float = 0.002
    jitter_rad: float = math.radians(3.0)
    hand: str = "floating"  # "floating": the dataset's floating gripper; "arm": the arm itself (ArmTrials)
    neighbours: str = "static"  # "static": the other objects are fixed columns only the hand touches; "free": each
    # is a free body of box columns (of its volume's mass) that the target, the hand and the others push (round 18)
    underside: str = "table"  # with columns="slope" or "parts": where each pixel's material ends below. "table": on
    # the table; "mirror": the seen surface mirrored about the height of the object's local top (the highest of its
    # pixels within MIRROR_RADIUS_M), as a rod's or a ball's underside mirrors its top; a flat top keeps its material
    # to the table
    slab: str = "hand"  # what the thin slab a free twin object stands on touches besides the table. "hand": the hand
    # too (rounds 13-22: it spans the object's footprint's bounding box, so a tilting object's slab can catch on the
    # fingers); "table": the table alone (round 23); "none" (round 24g): the grasped object has no slab and its own
    # pieces touch the table (so that an object lying on another rests on it, not on a slab on the table under both)


HANDS = ("floating", "arm")
NEIGHBOURS = ("static", "free")
COLUMNS = ("hull", "box", "convex", "slope", "parts", "boxparts")
UNDERSIDES = ("table", "mirror")
SLABS = ("hand", "table", "none")
SLOPE_RING_PX = 2  # [px] with columns="slope": the ring of pixels around a tile that its hull takes in
MIRROR_RADIUS_M = 0.012  # [m] with underside="mirror": how far the local top is looked for (a rod up to 24 mm thick)
MIN_THICKNESS_M = 0.001  # [m] with sloped columns or parts: the least material kept under each seen surface point
PART_FILL = 0.8  # with columns="parts": a part is split while its pixels' material fills less of its hull than this
MAX_PARTS = 12  # with columns="parts": at most this many hulls
MIN_PART_PX = 24  # with columns="parts": a part of fewer pixels is not split again
_OBJECT_BIT = 8
"""With ``neighbours="free"``: the contype bit the twin's objects touch each other with."""


def true_object_touch(hand: str, slab: str = "hand") -> dict:
    """The contype and conaffinity a true object's geoms need in a twin with free neighbours (``build_twin(world=)``,
    a privileged ablation): they touch the table, each other, the ``hand`` and the free object's columns, and not the
    slab the free object stands on (of either kind, ``slab``)."""
    if slab == "table":  # the slab's conaffinity is 1, as the table's: these touch the table by their conaffinity
        return {"contype": _OBJECT_BIT, "conaffinity": 1 | 2 | _OBJECT_BIT | _COLUMN_BIT[hand]}
    return {"contype": 1 | _OBJECT_BIT, "conaffinity": _OBJECT_BIT | _COLUMN_BIT[hand]}


def twin_config(settings, where: str = "calibrator") -> TwinConfig:
    """The :class:`TwinConfig` of a calibrator's ``twin`` settings (None: the defaults); a bad one is a
    :class:`~pipelines.picking.errors.PickingError` naming ``where`` and the valid settings."""
    from dataclasses import fields

    from pipelines.picking.errors import PickingError

    names = [f.name for f in fields(TwinConfig)]
    settings = dict(settings or {})
    if "views" in settings:
        raise PickingError(f"{where}: its twin was carved by more looks at the scene (docs/views, docs/under), which "
                           "the loop does not take; score it with docs/calib/collect.py score")
    unknown = sorted(set(settings) - set(names))
    if unknown:
        raise PickingError(f"{where}: unknown twin setting(s) {', '.join(unknown)}; valid: {', '.join(names)}")
    cfg = TwinConfig(**settings)
    numbers = [getattr(cfg, f) for f in names if f not in ("columns", "hand", "neighbours", "underside", "slab")]
    ints = isinstance(cfg.tile_px, int) and isinstance(cfg.copies, int)
    if (cfg.columns not in COLUMNS or cfg.hand not in HANDS or cfg.neighbours not in NEIGHBOURS or not ints
            or cfg.underside not in UNDERSIDES
            or (cfg.underside != "table" and cfg.columns not in ("slope", "parts", "boxparts"))
            or cfg.slab not in SLABS
            or not all(isinstance(x, int | float) for x in numbers)
            or isinstance(cfg.tile_px, bool) or cfg.tile_px < 1 or cfg.copies < 0 or not cfg.density > 0):
        raise PickingError(f"{where}: bad twin settings {settings} (columns hull, box, convex, slope, parts or "
                           "boxparts, hand floating or arm, neighbours static or free, underside table, or mirror "
                           "with columns slope, parts or boxparts, slab hand, table or none, tile_px >= 1 and copies "
                           ">= 0 integers, density > 0, the others numbers)")
    return cfg


def segment(heights: np.ndarray, edge_m: float) -> np.ndarray:
    """Labels (H, W) of the regions above the table (0: table): 8-connected pixels higher than ``ON_OBJECT_M``,
    cut where a 4-neighbour differs by more than ``edge_m``; the cut pixels join the neighbour closest in height."""
    above = heights - TABLE_TOP_Z > ON_OBJECT_M
    jump = np.zeros_like(heights)
    dv = np.abs(np.diff(heights, axis=0))
    du = np.abs(np.diff(heights, axis=1))
    jump[1:] = np.maximum(jump[1:], dv)
    jump[:-1] = np.maximum(jump[:-1], dv)
    jump[:, 1:] = np.maximum(jump[:, 1:], du)
    jump[:, :-1] = np.maximum(jump[:, :-1], du)
    core = above & (jump <= edge_m)
    _, labels = cv2.connectedComponents(core.astype(np.uint8), connectivity=8)
    for _ in range(3):  # seams are a pixel or two wide
        todo = np.argwhere(above & (labels == 0))
        if len(todo) == 0:
            break
        H, W = heights.shape
        new = labels.copy()
        for v, u in todo:
            best, lab = math.inf, 0
            for dv_, du_ in ((-1, 0), (1, 0), (0, -1), (0, 1)):
                y, x = v + dv_, u + du_
                if 0 <= y < H and 0 <= x < W and labels[y, x] > 0:
                    d = abs(heights[y, x] - heights[v, u])
                    if d < best:
                        best, lab = d, labels[y, x]
            new[v, u] = lab
        labels = new
    return labels


def _columns(points: np.ndarray, heights: np.ndarray, mask: np.ndarray, m_per_px: np.ndarray, tile: int):
    """(centre xy (N, 2), half side (N,), height (N,)) of the tiles of ``mask``, one column per tile that the mask
    covers at least half of."""
    H, W = mask.shape
    vs, us = np.nonzero(mask)
    if len(vs) == 0:
        return np.zeros((0, 2)), np.zeros(0), np.zeros(0)
    key = (vs // tile) * ((W + tile - 1) // tile) + us // tile
    order = np.argsort(key, kind="stable")
    key, vs, us = key[order], vs[order], us[order]
    starts = np.r_[0, np.flatnonzero(np.diff(key)) + 1]
    counts = np.diff(np.r_[starts, len(key)])
    keep = counts * 2 >= tile * tile
    xy, half, h = [], [], []
    for s, n in zip(starts[keep], counts[keep], strict=True):
        v, u = vs[s:s + n], us[s:s + n]
        xy.append(points[v, u, :2].mean(axis=0))
        half.append(0.5 * tile * float(np.median(m_per_px[v, u])))
        h.append(float(np.median(heights[v, u])) - TABLE_TOP_Z)
    return np.array(xy), np.array(half), np.array(h)


def _hull_tiles(points: np.ndarray, heights: np.ndarray, mask: np.ndarray, m_per_px: np.ndarray, tile: int):
    """Per tile of ``mask`` (at least half covered): the surface points of its pixels and of the next row and column
    (so that neighbouring tiles meet), each with its foot on the table, as an (M, 3) vertex array, and the tile's
    volume (its pixels' heights times their footprints) [m^3], which its share of the mass follows."""
    out = []
    for v0, u0, core in _tiles(mask, tile):
        sub = mask[v0:v0 + tile + 1, u0:u0 + tile + 1]
        top = points[v0:v0 + tile + 1, u0:u0 + tile + 1][sub]
        if _flat(top):
            continue  # the pixels lie on a line: no volume
        foot = top.copy()
        foot[:, 2] = TABLE_TOP_Z
        h = heights[v0:v0 + tile, u0:u0 + tile][core] - TABLE_TOP_Z
        out.append((np.vstack([top, foot]), float((h * m_per_px[v0:v0 + tile, u0:u0 + tile][core] ** 2).sum()),
                    points[v0:v0 + tile, u0:u0 + tile][core][:, :2].mean(axis=0), float(np.median(h))))
    return out


def _tiles(mask: np.ndarray, tile: int):
    """(row, column, covered pixels) of each ``tile`` x ``tile`` square of ``mask`` that it covers at least half of,
    row by row."""
    H, W = mask.shape
    for v0 in range(0, H, tile):
        for u0 in range(0, W, tile):
            core = mask[v0:v0 + tile, u0:u0 + tile]
            if core.sum() * 2 >= tile * tile:
                yield v0, u0, core


def _flat(top: np.ndarray) -> bool:
    """Whether the surface points ``top`` (M, 3) span no area seen from above (fewer than 3, or on a line)."""
    return len(top) < 3 or np.linalg.svd(top[:, :2] - top[:, :2].mean(axis=0), compute_uv=False)[-1] < 1e-5


def mirror_underside(heights: np.ndarray, mask: np.ndarray, m_per_px: float) -> np.ndarray:
    """Per pixel of ``mask``, the height [m above the table] where the object's material ends below under the
    ``mirror`` prior: its local top (the highest of ``mask``'s heights within :data:`MIRROR_RADIUS_M`) less its own
    height, at most :data:`MIN_THICKNESS_M` under its surface and never under the table; 0 off the mask."""
    h = np.where(mask, heights - TABLE_TOP_Z, 0.0).astype(np.float32)
    r = max(int(round(MIRROR_RADIUS_M / m_per_px)), 1)
    top = cv2.dilate(h, cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * r + 1, 2 * r + 1)))
    bottom = np.clip(top - h, 0.0, np.maximum(h - MIN_THICKNESS_M, 0.0))
    return np.where(mask, bottom, 0.0)


def view_underside(points: np.ndarray, mask: np.ndarray, views) -> np.ndarray:
    """Per pixel of ``mask`` (world points ``points`` (H, W, 3) of the overhead image), the height [m above the
    table] of the lowest surface that looks from under the table (:class:`View`) saw on the ray through its seen
    surface point, at most :data:`MIN_THICKNESS_M` under that point; where none saw material under it, that much
    under it (a pixel of something the looks do not show); 0 off the mask."""
    h = points[..., 2] - TABLE_TOP_Z
    vs, us = np.nonzero(mask)
    p, top = points[vs, us], h[vs, us]
    best = np.full(len(p), np.inf)
    for view in views:
        ok, ui, vi, _ = _in_view(view, p)
        d = view.depth[vi, ui].astype(np.float64)
        cam = np.stack([(ui - view.K[0, 2]) / view.K[0, 0] * d, (vi - view.K[1, 2]) / view.K[1, 1] * d, d], axis=1)
        z = (cam @ view.T_world_cam[:3, :3].T + view.T_world_cam[:3, 3])[:, 2] - TABLE_TOP_Z
        hit = ok & view.known[vi, ui] & (z < top + CARVE_MARGIN_M)
        best = np.where(hit, np.minimum(best, z), best)
    out = np.zeros_like(h)
    out[vs, us] = np.clip(np.where(np.isfinite(best), best, top), 0.0, np.maximum(top - MIN_THICKNESS_M, 0.0))
    return out


def _slope_pieces(points: np.ndarray, heights: np.ndarray, mask: np.ndarray, m_per_px: np.ndarray, tile: int,
                  bottom: np.ndarray):
    """Per tile of ``mask`` (at least half covered): the convex hull's vertices (M, 3) of the surface points of its
    pixels and of :data:`SLOPE_RING_PX` around it, each with its foot ``bottom`` [m above the table] under it, and the
    tile's volume (its pixels' material times their footprints) [m^3]."""
    ring = SLOPE_RING_PX
    out = []
    for v0, u0, core in _tiles(mask, tile):
        win = (slice(max(v0 - ring, 0), v0 + tile + ring), slice(max(u0 - ring, 0), u0 + tile + ring))
        top = points[win][mask[win]]
        if _flat(top):
            continue
        foot = top.copy()
        foot[:, 2] = TABLE_TOP_Z + bottom[win][mask[win]]
        h = heights[v0:v0 + tile, u0:u0 + tile][core] - TABLE_TOP_Z - bottom[v0:v0 + tile, u0:u0 + tile][core]
        out.append((np.vstack([top, foot]), float((h * m_per_px[v0:v0 + tile, u0:u0 + tile][core] ** 2).sum())))
    return out


def _hull_volume(pts: np.ndarray) -> float:
    """The volume [m^3] of the convex hull of ``pts`` (M, 3) (0 where they span no volume)."""
    from scipy.spatial import ConvexHull, QhullError

    try:
        return float(ConvexHull(pts).volume)
    except (QhullError, ValueError):
        return 0.0


def _footprint_box(verts: np.ndarray):
    """The box around points ``verts`` (M, 3) [m]: its footprint the least-area rectangle of their (x, y), its height
    their z range. Returns (centre (3,), half sizes (3,), quaternion (4,), about z)."""
    (cx, cy), (w, h), deg = cv2.minAreaRect(verts[:, :2].astype(np.float32))
    lo, hi = float(verts[:, 2].min()), float(verts[:, 2].max())
    a = math.radians(deg) / 2
    half = [max(w / 2, 5e-4), max(h / 2, 5e-4), max((hi - lo) / 2, 5e-4)]
    return [float(cx), float(cy), (lo + hi) / 2], half, [math.cos(a), 0.0, 0.0, math.sin(a)]


def convex_parts(top: np.ndarray, foot: np.ndarray, volume: np.ndarray, fill: float = PART_FILL,
                 max_parts: int = MAX_PARTS, min_px: int = MIN_PART_PX) -> list[np.ndarray]:
    """A 2.5D approximate convex decomposition: the pixels of one object, each with its surface point ``top``
    (N, 3), the point ``foot`` (N, 3) under it where its material ends and its material's volume ``volume`` (N,)
    [m^3], in groups (index arrays) whose material fills at least ``fill`` of the convex hull of their points. The
    group that fills its hull least is split in two (2-means on the surface points, from the two ends of their
    widest axis) until every group fills enough, has fewer than ``min_px`` pixels, or there are ``max_parts``."""
    pts = np.concatenate([top, foot])
    n = len(top)

    def filled(idx):
        hull = _hull_volume(pts[np.r_[idx, idx + n]])
        return 1.0 if hull <= 0 else float(volume[idx].sum()) / hull

    parts = [np.arange(n)]
    fills = [filled(parts[0])]
    while len(parts) < max_parts:
        todo = [k for k, (idx, f) in enumerate(zip(parts, fills, strict=True)) if f < fill and len(idx) >= min_px]
        if not todo:
            break
        k = min(todo, key=lambda j: fills[j])
        idx = parts.pop(k)
        fills.pop(k)
        x = top[idx]
        centred = x - x.mean(axis=0)
        axis = np.linalg.svd(centred, full_matrices=False)[2][0]
        c = np.stack([x[np.argmin(centred @ axis)], x[np.argmax(centred @ axis)]])
        for _ in range(20):
            near = np.argmin(((x[:, None, :] - c[None]) ** 2).sum(axis=2), axis=1)
            new = np.stack([x[near == j].mean(axis=0) if (near == j).any() else c[j] for j in range(2)])
            if np.allclose(new, c):
                break
            c = new
        halves = [idx[near == j] for j in range(2) if (near == j).any()]
        if len(halves) < 2:  # no split: keep it as it is
            parts.append(idx)
            fills.append(1.0)
            continue
        for h in halves:
            parts.append(h)
            fills.append(filled(h))
    return parts


class View(NamedTuple):
    """Another depth image of the same moment from another pose (what a wrist camera sees when the arm looks again):
    z-depth [m] (H, W), its intrinsics and optical pose, and where it saw the scene itself (False: unknown, e.g. the
    arm in front of it; nothing is carved through those pixels)."""

    depth: np.ndarray
    K: np.ndarray
    T_world_cam: np.ndarray
    known: np.ndarray


def _in_view(view: View, pts: np.ndarray):
    """Where world points ``pts`` (..., 3) fall in ``view``: (in front of it and inside its image, pixel column,
    pixel row (0 where not), z-depth in its frame)."""
    T = np.linalg.inv(view.T_world_cam)
    pc = pts @ T[:3, :3].T + T[:3, 3]
    zc = pc[..., 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        u = np.rint(pc[..., 0] / zc * view.K[0, 0] + view.K[0, 2])
        v = np.rint(pc[..., 1] / zc * view.K[1, 1] + view.K[1, 2])
    H, W = view.depth.shape
    ok = (zc > 0) & (u >= 0) & (u < W) & (v >= 0) & (v < H)
    return ok, np.where(ok, u, 0).astype(np.int64), np.where(ok, v, 0).astype(np.int64), zc


CARVE_STEP_M = 0.002  # [m] the levels at which a column is tested
CARVE_MARGIN_M = 0.003  # [m] a level is empty where a view saw this much past it
SHELL_M = 0.004  # [m] the material kept under every surface the overhead camera saw


def carve(xy: np.ndarray, top: np.ndarray, views, step: float = CARVE_STEP_M, margin: float = CARVE_MARGIN_M,
          shell: float = SHELL_M) -> list[list[tuple[float, float]]]:
    """Space carving of the twin's columns: per column at ``xy`` (N, 2) with its top ``top`` (N,) [m above the
    table], the runs of material (lo, hi) [m above the table], lowest first. A level of a column is empty where a
    view's ray passed it before it hit a surface (the view's depth there exceeds the level's by ``margin``); the
    levels within ``shell`` of the top stay, as does everything no view saw past, except a sliver on the table under a
    gap (no thicker than ``margin``: the table itself). Without views: one run, the whole column."""
    xy, top = np.asarray(xy, dtype=float).reshape(-1, 2), np.asarray(top, dtype=float).reshape(-1)
    if not views or len(top) == 0:
        return [[(0.0, float(h))] for h in top]
    levels = int(math.ceil(float(top.max()) / step))
    z = (np.arange(levels) + 0.5) * step
    inside = z[None, :] < top[:, None]
    pts = np.concatenate([np.broadcast_to(xy[:, None, :], (len(top), levels, 2)),
                          np.broadcast_to(TABLE_TOP_Z + z[None, :, None], (len(top), levels, 1))], axis=2)
    free = np.zeros(inside.shape, dtype=bool)
    for view in views:
        ok, ui, vi, zc = _in_view(view, pts)
        free |= ok & view.known[vi, ui] & (view.depth[vi, ui] > zc + margin)
    solid = inside & (~free | (z[None, :] > top[:, None] - shell))
    runs = []
    for k in range(len(top)):
        col, out, start = solid[k], [], None
        for i in range(levels + 1):
            if i < levels and col[i] and start is None:
                start = i
            elif (i == levels or not col[i]) and start is not None:
                out.append((0.0 if start == 0 else start * step, min(i * step, float(top[k]))))
                start = None
        if len(out) > 1 and out[0][1] <= margin:  # a sliver on the table under a gap: the table itself, seen
            out = out[1:]                            # within the margin
        if out:
            out[-1] = (out[-1][0], float(top[k]))
        runs.append(out or [(0.0, float(top[k]))])
    return runs


def _free_body(spec, name: str, xy: np.ndarray, half: np.ndarray, col_runs, density: float):
    """A free body for the columns at ``xy`` (N, 2) of half side ``half`` (N,) holding the runs of material
    ``col_runs`` (:func:`carve`): its origin on the table under their volume's centre, its mass their volume's at
    ``density`` (within ``MASS_RANGE``). Returns (body, centre (2,), mass [kg], each column's volume (N,) [m^3])."""
    vol = (2 * half) ** 2 * np.array([sum(hi - lo for lo, hi in runs) for runs in col_runs])
    mass = float(np.clip(density * vol.sum(), *MASS_RANGE))
    centre = (xy * vol[:, None]).sum(axis=0) / vol.sum()
    body = spec.worldbody.add_body(name=name, pos=[centre[0], centre[1], TABLE_TOP_Z])
    body.add_freejoint(name=f"{name}_joint").damping = [FREE_JOINT_DAMPING, 0.0, 0.0]
    return body, centre, mass, vol


def _box_columns(body, prefix: str, xy, half, col_runs, centre, mass: float, vol, **geom) -> None:
    """A box per run of material of each column on ``body`` (:func:`_free_body`'s), named ``prefix`` and a count,
    the mass shared by volume."""
    n = 0
    for k, runs in enumerate(col_runs):
        for lo, hi in runs:
            body.add_geom(name=f"{prefix}{n}", type=mujoco.mjtGeom.mjGEOM_BOX, size=[half[k], half[k], (hi - lo) / 2],
                          pos=[xy[k, 0] - centre[0], xy[k, 1] - centre[1], (lo + hi) / 2],
                          mass=mass * (2 * half[k]) ** 2 * (hi - lo) / vol.sum(), **geom)
            n += 1


SLAB_HALF_M = 0.0005  # [m] half the thickness of the slab each free twin object stands on the table with


def _slab(body, name: str, xy, half, centre, **geom) -> None:
    """The thin slab under ``body``'s columns' footprint that stands on the table (the columns never touch it)."""
    lo, hi = (xy - half[:, None]).min(axis=0) - centre, (xy + half[:, None]).max(axis=0) - centre
    body.add_geom(name=name, type=mujoco.mjtGeom.mjGEOM_BOX, size=[*(0.5 * (hi - lo)), SLAB_HALF_M],
                  pos=[*(0.5 * (hi + lo)), SLAB_HALF_M], mass=1e-4, **geom)


def build_twin(frame: RgbdFrame, depth: np.ndarray, u: float, v: float, cfg: TwinConfig = TwinConfig(),
               views=(), target_views=None, world=None):
    """The twin scene of ``depth`` (filled) with the object under image point (u, v) free, and that object's body id;
    ``None`` when no object is under it. With ``views`` (:class:`View`: other looks at the same moment), every column
    keeps only the material those views did not see through (:func:`carve`); ``target_views``, if given, carve the
    free object's columns in their place (e.g. looks that see that object alone). ``world(spec)``, if given, adds
    other bodies in place of the twin's neighbours (a privileged ablation: the true objects, their geoms touching
    the hand and the free object's columns as :func:`true_object_touch` says)."""
    from robot.floating import load_floating_gripper_spec
    from robot.model import load_arm_spec

    pts = deproject_image(depth, frame.K, frame.T_world_cam)
    heights = pts[..., 2]
    labels = segment(heights, cfg.edge_m)
    H, W = labels.shape
    ui, vi = min(max(int(round(u)), 0), W - 1), min(max(int(round(v)), 0), H - 1)
    target = int(labels[vi, ui])
    if target == 0:
        near = labels[max(vi - 3, 0):vi + 4, max(ui - 3, 0):ui + 4]
        vals = near[near > 0]
        if len(vals) == 0:
            return None
        target = int(np.bincount(vals).argmax())
    m_per_px = depth.astype(np.float64) / float(frame.K[0, 0])

    spec = load_arm_spec() if cfg.hand == "arm" else load_floating_gripper_spec()
    bit = _COLUMN_BIT[cfg.hand]
    for g in spec.geoms:  # the gripper's (and the arm's) colliding geoms also touch the columns
        if g.contype or g.conaffinity:
            g.conaffinity = g.conaffinity | bit
    add_environment(spec)
    geom = {"condim": 4, "friction": [cfg.friction, 0.005, 0.0001], "solref": list(CONTACT_SOLREF),
            "solimp": list(CONTACT_SOLIMP)}
    box = mujoco.mjtGeom.mjGEOM_BOX
    free = cfg.neighbours == "free"
    # the columns touch the hand (its conaffinity has ``bit``) and, with free neighbours, each other's objects
    touch = {"contype": bit | _OBJECT_BIT, "conaffinity": _OBJECT_BIT} if free else {"contype": bit, "conaffinity": 0}
    slab_touch = {"conaffinity": 0} if free else {}  # free: the slabs stand on the table, never on each other
    if cfg.slab == "table":  # the table alone (its contype 1 meets their conaffinity): not the hand, not each other
        slab_touch = {"contype": 0, "conaffinity": 1}
    if world is not None:
        if not free:
            raise ValueError("build_twin(world=...) needs free neighbours (TwinConfig(neighbours='free'))")
        world(spec)
    elif free:
        reach = np.ones((2 * cfg.tile_px + 1, 2 * cfg.tile_px + 1), np.uint8)
        for lab in np.unique(labels[(labels > 0) & (labels != target)]):
            # its pixels farther than a tile from any other object's, so that no column starts inside another's
            near = cv2.dilate(((labels > 0) & (labels != lab)).astype(np.uint8), reach) > 0
            xy, half, h = _columns(pts, heights, (labels == lab) & ~near, m_per_px, cfg.tile_px)
            if len(h) == 0:
                continue
            col_runs = carve(xy, h, views)
            name = f"twin_neighbour{lab}"
            body, centre, mass, vol = _free_body(spec, name, xy, half, col_runs, cfg.density)
            _box_columns(body, f"{name}_", xy, half, col_runs, centre, mass, vol, **touch, **geom)
            _slab(body, f"{name}_slab", xy, half, centre, **slab_touch, **geom)
    else:
        others = (labels > 0) & (labels != target)
        xy, half, h = _columns(pts, heights, others, m_per_px, cfg.tile_px)
        n = 0
        for k, runs in enumerate(carve(xy, h, views)):
            for lo, hi in runs:
                spec.worldbody.add_geom(name=f"twin_static{n}", type=box, size=[half[k], half[k], (hi - lo) / 2],
                                        pos=[xy[k, 0], xy[k, 1], TABLE_TOP_Z + (lo + hi) / 2], contype=bit,
                                        conaffinity=0, **geom)
                n += 1
    xy, half, h = _columns(pts, heights, labels == target, m_per_px, cfg.tile_px)
    if len(h) == 0:
        return None
    if cfg.slab == "none":  # the grasped object's own pieces stand on the table (its contype 1 meets conaffinity 1)
        touch = {**touch, "conaffinity": touch["conaffinity"] | 1}
    mine = views if target_views is None else target_views
    col_runs = carve(xy, h, mine)
    if cfg.underside == "mirror":
        if mine:
            raise ValueError("build_twin: underside='mirror' is a prior in place of looks from under; give no views")
        bottom = mirror_underside(heights, labels == target, float(np.median(m_per_px[labels == target])))
        _, _, foot = _columns(pts, bottom + TABLE_TOP_Z, labels == target, m_per_px, cfg.tile_px)
        col_runs = [[(float(lo), float(hi))] for lo, hi in zip(np.minimum(foot, h), h, strict=True)]
    body, centre, mass, vol = _free_body(spec, TWIN_TARGET, xy, half, col_runs, cfg.density)
    if cfg.columns in ("hull", "convex"):  # each tile's surface points and feet, and its runs of material
        tiles = _hull_tiles(pts, heights, labels == target, m_per_px, cfg.tile_px)
        tile_runs = carve(np.array([t[2] for t in tiles]).reshape(-1, 2), np.array([t[3] for t in tiles]), mine)
    if cfg.columns == "box":
        _box_columns(body, "twin_column", xy, half, col_runs, centre, mass, vol, **touch, **geom)
    elif cfg.columns == "slope":  # with looks from under the table (privileged): each pixel's foot where they saw
        floor = (bottom if cfg.underside == "mirror" else view_underside(pts, labels == target, mine) if mine
                 else np.zeros_like(heights))
        pieces = _slope_pieces(pts, heights, labels == target, m_per_px, cfg.tile_px, floor)
        total = sum(w for _, w in pieces)
        for k, (verts, w) in enumerate(pieces):
            spec.add_mesh(name=f"twin_tile{k}", uservert=(verts - (centre[0], centre[1], TABLE_TOP_Z)).ravel().tolist())
            body.add_geom(name=f"twin_column{k}", type=mujoco.mjtGeom.mjGEOM_MESH, meshname=f"twin_tile{k}",
                          mass=mass * w / total, **touch, **geom)
    elif cfg.columns in ("parts", "boxparts"):  # with looks from under (privileged): each pixel's foot where seen
        mask = labels == target
        floor = (bottom if cfg.underside == "mirror" else view_underside(pts, mask, mine) if mine
                 else np.zeros_like(heights))
        top = pts[mask]
        foot = top.copy()
        foot[:, 2] = TABLE_TOP_Z + np.minimum(floor[mask], top[:, 2] - TABLE_TOP_Z - MIN_THICKNESS_M)
        material = (top[:, 2] - foot[:, 2]) * m_per_px[mask] ** 2
        parts = convex_parts(top, foot, material)
        total = sum(float(material[idx].sum()) for idx in parts)
        for k, idx in enumerate(parts):
            verts = np.concatenate([top[idx], foot[idx]]) - (centre[0], centre[1], TABLE_TOP_Z)
            if _hull_volume(verts) <= 0:
                continue  # a part on a line (a pixel or a row of them): no volume
            if cfg.columns == "boxparts":
                centre_k, half_k, quat_k = _footprint_box(verts)
                body.add_geom(name=f"twin_column{k}", type=box, pos=centre_k, size=half_k, quat=quat_k,
                              mass=mass * float(material[idx].sum()) / total, **touch, **geom)
                continue
            spec.add_mesh(name=f"twin_part{k}", uservert=verts.ravel().tolist())
            body.add_geom(name=f"twin_column{k}", type=mujoco.mjtGeom.mjGEOM_MESH, meshname=f"twin_part{k}",
                          mass=mass * float(material[idx].sum()) / total, **touch, **geom)
    elif cfg.columns == "convex":
        verts = []
        for (tile, _, _, _), runs in zip(tiles, tile_runs, strict=True):
            top = tile[:len(tile) // 2]
            foot = top.copy()
            foot[:, 2] = np.minimum(TABLE_TOP_Z + runs[0][0], top[:, 2] - 5e-4)  # its lowest material
            verts += [top, foot]
        spec.add_mesh(name="twin_hull", uservert=(np.vstack(verts) - (centre[0], centre[1], TABLE_TOP_Z)).ravel())
        body.add_geom(name="twin_hull", type=mujoco.mjtGeom.mjGEOM_MESH, meshname="twin_hull", mass=mass, **touch,
                      **geom)
    else:
        pieces = []  # (vertices in the body's frame or None, box (centre, half sizes) or None, volume)
        for (verts, w, c, top), runs in zip(tiles, tile_runs, strict=True):
            area = w / top if top > 0 else 0.0  # the tile's footprint [m^2]
            foot = verts.copy()
            foot[len(foot) // 2:, 2] = min(TABLE_TOP_Z + runs[-1][0], float(verts[:len(verts) // 2, 2].min()) - 5e-4)
            pieces.append((foot - (centre[0], centre[1], TABLE_TOP_Z), None, w * (top - runs[-1][0]) / top if top > 0
                           else w))
            side = math.sqrt(area) / 2
            for lo, hi in runs[:-1]:  # what stays under a carved gap: a box of the tile's footprint
                pieces.append((None, ([c[0] - centre[0], c[1] - centre[1], (lo + hi) / 2],
                                      [side, side, (hi - lo) / 2]), area * (hi - lo)))
        total = sum(p[2] for p in pieces)
        for k, (local, boxed, w) in enumerate(pieces):  # the mass where the volume is (a tool's head outweighs
            if local is not None:                       # its handle)
                spec.add_mesh(name=f"twin_tile{k}", uservert=local.ravel().tolist())
                body.add_geom(name=f"twin_column{k}", type=mujoco.mjtGeom.mjGEOM_MESH, meshname=f"twin_tile{k}",
                              mass=mass * w / total, **touch, **geom)
            else:
                body.add_geom(name=f"twin_column{k}", type=box, pos=boxed[0], size=boxed[1],
                              mass=mass * w / total, **touch, **geom)
    if cfg.slab != "none":
        _slab(body, "twin_slab", xy, half, centre, **slab_touch, **geom)
    if cfg.tile_px < 2 or cfg.columns in ("slope", "box"):  # 1 px columns make about 4x the contacts of 2 px, and
        spec.memory = FINE_ARENA_BYTES  # overlapping sloped hulls or box columns more, than the arena MuJoCo sizes
        # itself for (round 20: about 4000 contacts with free neighbours overflowed it; round 22: sloped hulls in a
        # 14 MB arena; round 24e: box columns, up to 8 contacts a pair, 5748 contacts in it)
    model = spec.compile()
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    return Scene("twin", model, data), mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, TWIN_TARGET)


def twin_rng(depth: np.ndarray, index: int = 0) -> np.random.Generator:
    """The generator of the moved copies of a plan's ``index``-th candidate: seeded by the depth image itself, so a
    plan's twin scores depend on what the camera saw and not on how many random numbers the round drew before."""
    return np.random.default_rng([zlib.crc32(np.ascontiguousarray(depth, dtype=np.float32).tobytes()), index])


class TwinCheck(NamedTuple):
    """A grasp's trials on the twin: the fraction that held, and how far the object moved in the TCP's frame on
    average, from the end of the close to the end of the hold (over the trials that got to the close; each at most
    :data:`SLIP_CAP_MM`, which one whose pads closed on nothing reaches as the gripper rises). Among grasps that all
    hold, the one whose object slides more in the pads holds by less. Over the same trials (round 18): how far the
    object moved from the trial's start to the end of the close (the descent and the closing fingers pushed it; at
    most :data:`PUSH_CAP_MM`), and how far it turned in the pads from the end of the close to the end of the hold
    (at most :data:`TURN_CAP_DEG`)."""

    held: float
    slip_mm: float
    push_mm: float = PUSH_CAP_MM
    turn_deg: float = TURN_CAP_DEG


NOT_CHECKED = TwinCheck(0.0, SLIP_CAP_MM)  # no object under the grasp: nothing held, the most slip, push and turn


def twin_check(frame: RgbdFrame, depth: np.ndarray, grasp, rng: np.random.Generator,
               cfg: TwinConfig = TwinConfig(), views=(), target_views=None,
               target_mass: float | None = None) -> TwinCheck:
    """The grasp's trials on the twin of ``depth`` (carved by ``views`` and ``target_views``, if any:
    :func:`build_twin`): as planned, then ``cfg.copies`` moved copies (their offsets drawn from ``rng``).
    ``target_mass`` [kg], if given, replaces the mass the twin's object has from its volume (its inertia scaled with
    it): a privileged ablation with the true object's mass, which no camera measures."""
    from pipelines.picking.trials import GraspTrials, TrialTiming

    built = build_twin(frame, depth, float(grasp.image["u"]), float(grasp.image["v"]), cfg, views, target_views)
    if built is None:
        return NOT_CHECKED
    scene, target = built
    if target_mass is not None:
        from pipelines.picking.errors import PickingError

        if not target_mass > 0:
            raise PickingError(f"target_mass must be > 0 kg, got {target_mass!r}")
        set_body_mass(scene, target, target_mass)
    trials = ArmTrials(scene) if cfg.hand == "arm" else GraspTrials(scene, TrialTiming(lift_s=cfg.lift_s,
                                                                                       hold_s=cfg.hold_s))
    return check_trials(trials, target, grasp, rng, cfg)


def _set_constants(scene: Scene, edit) -> None:
    """``edit(model)``, then recompute the model's constants (``mj_setConst``, which moves the data to ``qpos0``) and
    put the scene's state back as it was."""
    m, d = scene.model, scene.data
    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    state = np.empty(mujoco.mj_stateSize(m, spec))
    mujoco.mj_getState(m, d, state, spec)
    edit(m)
    mujoco.mj_setConst(m, d)
    mujoco.mj_setState(m, d, state, spec)
    mujoco.mj_forward(m, d)


def set_body_mass(scene: Scene, body: int, mass: float) -> None:
    """Give ``body`` the mass ``mass`` [kg], its inertia scaled with it, and recompute the model's constants: without
    ``mj_setConst`` the constraints keep the weights of the old mass, and a body made much lighter can blow up."""

    def edit(m):
        m.body_inertia[body] *= mass / m.body_mass[body]
        m.body_mass[body] = mass

    _set_constants(scene, edit)


def set_body_inertia(scene: Scene, body: int, com: np.ndarray, frame: np.ndarray, moments: np.ndarray) -> None:
    """Give ``body`` its centre of mass at the world point ``com``, its principal axes the columns of the world
    rotation ``frame`` (3, 3) and its principal moments ``moments`` (3,) [kg m^2], at the scene's present pose (a
    privileged ablation: another body's mass distribution in this one's shape), and recompute the constants."""
    d = scene.data
    R = d.xmat[body].reshape(3, 3)
    ipos = R.T @ (np.asarray(com, dtype=float) - d.xpos[body])
    iquat = np.empty(4)
    mujoco.mju_mat2Quat(iquat, (R.T @ np.asarray(frame, dtype=float)).ravel())

    def edit(m):
        m.body_ipos[body], m.body_iquat[body], m.body_inertia[body] = ipos, iquat, moments
        m.body_sameframe[body], m.body_simple[body] = 0, 0  # its inertial frame is no longer its own (MuJoCo's check)

    _set_constants(scene, edit)


@functools.cache
def _ik_solver():
    """One IK solver per process (it builds its own model of the arm)."""
    from robot.ik import IKSolver

    return IKSolver()


class ArmTrials:
    """Grasp trials with the arm itself, as the closed loop moves it: the pre-grasp, grasp and lift joints by the
    loop's IK from the observation pose, then from the pre-grasp pose (the gripper open to the grasp's width) the
    loop's straight descent, close until the fingers stop, straight lift and hold, at the loop's speed
    (:class:`~pipelines.picking.execute.GraspExecutor`'s motions). Same :meth:`trial` as
    :class:`~pipelines.picking.trials.GraspTrials`, on a scene built on the arm's spec; the twin's timings
    (``lift_s``, ``hold_s``) are the arm's own here."""

    def __init__(self, scene: Scene, speed_fraction: float = 0.6, q_obs=None):
        from pipelines.picking.execute import GraspExecutor
        from pipelines.picking.round import OBSERVE_Q
        from robot.controller import ArmController

        self.m, self.d = scene.model, scene.data
        self.arm = ArmController(self.m, self.d)
        self.executor = GraspExecutor(scene, self.arm, _ik_solver(), speed_fraction)
        self.q_obs = np.asarray(OBSERVE_Q if q_obs is None else q_obs, dtype=float)
        self.arm.set_q(self.q_obs)
        self._spec = mujoco.mjtState.mjSTATE_INTEGRATION
        self._state0 = np.empty(mujoco.mj_stateSize(self.m, self._spec))
        mujoco.mj_getState(self.m, self.d, self._state0, self._spec)
        self._time0 = float(self.d.time)
        self.trials = 0
        self.steps = 0  # physics steps run by the trials (as GraspTrials counts them)
        self._body: dict[int, int] | None = None  # with on_objects_of: the source scene's body ids -> this scene's

    @classmethod
    def on_objects_of(cls, scene: Scene, **kwargs) -> ArmTrials:
        """The arm's trials on a scene built on the arm's spec that holds ``scene``'s objects at their current
        poses (:func:`~pipelines.picking.trials.copy_scene`: e.g. a dataset's scene, built with the floating
        gripper); :meth:`trial` then takes ``scene``'s body ids, and ``scene`` itself is never stepped."""
        from pipelines.picking.trials import copy_scene

        copy = copy_scene(scene, arm=True)
        trials = cls(copy, **kwargs)
        trials._body = {o.body_id: c.body_id for o, c in zip(scene.objects, copy.objects, strict=True)}
        return trials

    def reset(self) -> None:
        """Back to the state the trials start from (each trial starts there anyway)."""
        mujoco.mj_setState(self.m, self.d, self._state0, self._spec)
        mujoco.mj_forward(self.m, self.d)

    def robust_trial(self, c, rng: np.random.Generator) -> bool:
        """:func:`pipelines.picking.trials.robust_trial` with the arm (the dataset's rule for a positive)."""
        from pipelines.picking.trials import robust_trial

        return robust_trial(self, c, rng)

    def trial(self, position, yaw: float, opening_m: float, target_body: int):
        try:
            return self._trial(position, yaw, opening_m,
                               target_body if self._body is None else self._body[target_body])
        finally:
            self.steps += int(round((self.d.time - self._time0) / self.m.opt.timestep))  # each starts at _time0

    def _trial(self, position, yaw: float, opening_m: float, target_body: int):
        from pipelines.picking.execute import HOLD_S, new_timings
        from pipelines.picking.planners.base import GraspPose
        from pipelines.picking.protocol import Failure, lift_verdict
        from pipelines.picking.trials import TrialResult, turn_angle
        from robot.errors import RobotError

        m, d, arm, ex = self.m, self.d, self.arm, self.executor
        self.trials += 1
        mujoco.mj_setState(m, d, self._state0, self._spec)
        d.warning.number[:] = 0  # arm.stable() reads the warnings of this trial only
        qs = ex.ik_motion(GraspPose(np.asarray(position, dtype=float), float(yaw), float(opening_m), 0.0), self.q_obs)
        if qs is None:
            return TrialResult(False, Failure.UNREACHABLE, 0.0)
        q_pre, q_grasp, q_lift = qs
        arm.set_q(q_pre)
        arm.teleport_gripper(opening_m)
        z0 = float(d.xpos[target_body][2])
        p0 = d.xpos[target_body].copy()
        t = new_timings()
        try:
            ok = ex.move_straight(q_grasp, t) and arm.stable()
            if ok:
                arm.close_gripper()
                in_pads, R_pads = self._in_tcp_frame(target_body), self._tcp_rotation(target_body)
                push = float(np.linalg.norm(d.xpos[target_body] - p0))
                ok = arm.stable() and ex.move_straight(q_lift, t) and arm.hold(HOLD_S)
        except RobotError:  # the state blew up (a knot of the lift out of the joints' range)
            ok = False
        if not ok or not arm.stable():
            return TrialResult(False, Failure.UNSTABLE, 0.0)
        rise = float(d.xpos[target_body][2]) - z0
        slip = float(np.linalg.norm(self._in_tcp_frame(target_body) - in_pads))
        turn = turn_angle(R_pads, self._tcp_rotation(target_body))
        verdict = lift_verdict(target_body in arm.pad_contacts(), rise)
        return TrialResult(not verdict, verdict, rise, slip, push, turn)

    def _in_tcp_frame(self, body: int) -> np.ndarray:
        """The body's origin in the TCP's frame [m]."""
        p, R = self.arm.tcp_pose()
        return R.T @ (self.d.xpos[body] - p)

    def _tcp_rotation(self, body: int) -> np.ndarray:
        """The body's orientation in the TCP's frame."""
        from pipelines.picking.trials import body_rotation

        return body_rotation(self.d, body, self.arm.tcp_pose()[1])


def check_trials(trials, target: int, grasp, rng: np.random.Generator, cfg: TwinConfig = TwinConfig(),
                 results: list | None = None) -> TwinCheck:
    """The twin check's trials of ``grasp`` on the body ``target`` of any settled scene (``trials``: its
    :class:`~pipelines.picking.trials.GraspTrials`, timed as ``cfg``'s, or :class:`ArmTrials`); each trial's
    ``TrialResult`` is appended to ``results`` if given (the first: the grasp as planned)."""
    from pipelines.picking.trials import jitter

    held, slips, pushes, turns = 0, [], [], []
    for k in range(1 + cfg.copies):
        p, yaw = (np.asarray(grasp.position, dtype=float), float(grasp.yaw)) if k == 0 else \
            jitter(grasp, rng, cfg.jitter_m, cfg.jitter_rad)
        res = trials.trial(p, yaw, float(grasp.width_m), target)
        if results is not None:
            results.append(res)
        held += res.success
        if res.slip_m is not None:
            slips.append(min(1000.0 * res.slip_m, SLIP_CAP_MM))
            pushes.append(min(1000.0 * res.push_m, PUSH_CAP_MM))
            turns.append(min(math.degrees(res.turn_rad), TURN_CAP_DEG))
    if not slips:
        return TwinCheck(held / (1 + cfg.copies), SLIP_CAP_MM)
    return TwinCheck(held / (1 + cfg.copies), float(np.mean(slips)), float(np.mean(pushes)), float(np.mean(turns)))


def twin_score(frame: RgbdFrame, depth: np.ndarray, grasp, rng: np.random.Generator,
               cfg: TwinConfig = TwinConfig()) -> float:
    """The fraction of the grasp's trials on the twin that hold (:func:`twin_check`'s ``held``)."""
    return twin_check(frame, depth, grasp, rng, cfg).held
