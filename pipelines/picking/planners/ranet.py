"""Grasp planners that share one harness: ``oracle`` (true object poses: a ceiling), ``naive`` (highest point,
random angle: the floor) and ``ranet`` (the network).

Every planner maps an observation to a :class:`PlanResult`: world-frame top-down grasps, best first, plus
what it saw (the network's maps) and why candidates were dropped. A planner of your own is any object with
``name`` and ``plan(frame, world, rng) -> PlanResult``, given as ``--planner package.module:factory``.

What a planner may know (``docs/protocol.md``): a network planner (``privileged = False``, the default of a
planner of your own) gets the RGB-D frame and a :class:`~pipelines.picking.information.PlannerView` (table
plane, workspace, the arm's joints), never the simulator; a privileged planner (``privileged = True``: the
:data:`CEILINGS`) gets a :class:`~pipelines.picking.information.SimulatorWorld` (the Scene and the round's executor)
and its figures are ceilings.
"""

from __future__ import annotations

import importlib
import inspect
import math
from dataclasses import dataclass, field

import numpy as np

from pipelines.picking.errors import PickingError
from pipelines.picking.protocol import (
    FINGER_CLEARANCE_M,
    GRIPPER_MAX_OPENING_M,
    MAX_OBJECT_WIDTH_M,
    opening_for,
    tcp_height_for,
)
from ranet.postprocess import FilteredMaps
from scenes.camera import (
    RgbdFrame,
    deproject,
    deproject_image,
    mask_extents,
    world_height_image,
    wrap_half_pi,
)
from scenes.scene import TABLE_TOP_Z, WORKSPACE_CENTER, WORKSPACE_SIZE, Scene


@dataclass(frozen=True)
class GraspPose:
    """A top-down grasp in the world frame."""

    position: np.ndarray  # (3,) [m] fingertip centre (TCP) at grasp
    yaw: float  # [rad] world yaw of the closing direction, in (-pi/2, pi/2]
    width_m: float  # [m] opening to command before closing
    quality: float  # planner's score, higher is better
    image: dict = field(default_factory=dict)  # optional image-space info: u, v, angle, width_px

    def to_dict(self) -> dict:
        """The JSON form used by episode files and logs: position, yaw, width_m, quality and the image fields."""
        return {"position": [float(x) for x in self.position], "yaw": float(self.yaw), "width_m": float(self.width_m),
                "quality": float(self.quality), **{k: float(v) for k, v in self.image.items()}}


# The filtered pixel-wise maps a network planner saw: ``quality``, ``angle`` [rad], ``width_px`` [px] (angle and
# width computed when first read, e.g. by the episode log).
PlanMaps = FilteredMaps


@dataclass
class PlanResult:
    """What a planner returns for one observation."""

    grasps: list[GraspPose]  # best first
    maps: PlanMaps | None = None  # the network's maps, if the planner has any
    rejected: dict[str, int] = field(default_factory=dict)  # candidates dropped by the planner, per reason
    verified: bool = False  # the grasps were checked by a look-ahead: the round does not second-guess them

    def __len__(self) -> int:
        return len(self.grasps)


class OraclePlanner:
    """Grasps from the objects' true poses and surface points (reads the simulator state, not the image)."""

    name = "oracle"
    privileged = True  # reads the simulator (plan gets a SimulatorWorld): a ceiling

    def __init__(self, n_yaw: int = 18, band_m: float = 0.012, max_opening_m: float = MAX_OBJECT_WIDTH_M,
                 per_object: int = 4):
        self.yaws = np.linspace(-math.pi / 2, math.pi / 2, n_yaw, endpoint=False) + math.pi / n_yaw
        self.band = band_m
        self.max_opening = max_opening_m
        self.per_object = per_object

    def plan(self, frame: RgbdFrame, world, rng: np.random.Generator) -> PlanResult:
        scene: Scene = world.scene
        remaining = scene.remaining()
        clouds = {}
        for o in scene.objects:
            if o.removed:
                continue
            p, R = scene.object_pose(o)
            clouds[o.body_name] = np.asarray(o.spec.points_local) @ R.T + p
        grasps = []
        for o in remaining:
            pts = clouds[o.body_name]
            others = [c for k, c in clouds.items() if k != o.body_name]
            grasps.extend(self._grasps_for_object(pts, others))
        # Top of the pile first: highest objects are the least likely to be pinned by others.
        grasps.sort(key=lambda g: -g.quality)
        return PlanResult(grasps)

    def _grasps_for_object(self, pts: np.ndarray, others: list[np.ndarray]) -> list[GraspPose]:
        """The object's best few grasps, at distinct centres or angles."""
        centroid = pts.mean(axis=0)
        # Candidate centres: the centroid and a few surface points seen from above.
        top = pts[np.argsort(-pts[:, 2])[: max(8, len(pts) // 4)]]
        centres = [centroid[:2]] + [top[i, :2] for i in range(0, len(top), max(1, len(top) // 8))]
        found = []
        for c in centres:
            for yaw in self.yaws:
                g = self._evaluate(pts, others, np.asarray(c), float(yaw), centroid)
                if g is not None:
                    found.append(g)
        found.sort(key=lambda g: -g.quality)
        chosen: list[GraspPose] = []
        for g in found:
            distinct = all(
                np.linalg.norm(g.position[:2] - h.position[:2]) > 0.01 or abs(wrap_half_pi(g.yaw - h.yaw)) > 0.3
                for h in chosen
            )
            if distinct:
                chosen.append(g)
            if len(chosen) == self.per_object:
                break
        return chosen

    def _evaluate(self, pts, others, c, yaw, centroid) -> GraspPose | None:
        d = np.array([math.cos(yaw), math.sin(yaw)])
        e = np.array([-d[1], d[0]])
        rel = pts[:, :2] - c
        along, across = rel @ d, rel @ e
        band = np.abs(across) < self.band
        if band.sum() < 3:
            return None
        a = np.sort(along[band])
        # Split the band into contiguous segments; keep the one containing the centre.
        cuts = np.where(np.diff(a) > 0.01)[0]
        segs = np.split(a, cuts + 1)
        seg = min(segs, key=lambda s: 0.0 if s[0] <= 0 <= s[-1] else min(abs(s[0]), abs(s[-1])))
        lo, hi = float(seg[0]), float(seg[-1])
        width = hi - lo
        if width > self.max_opening or width < 0.005:
            return None
        mid = 0.5 * (lo + hi)
        centre_xy = c + mid * d
        in_seg = band & (along >= lo - 1e-6) & (along <= hi + 1e-6)
        top_z = float(pts[in_seg, 2].max())
        z = tcp_height_for(top_z)
        opening = opening_for(width)
        # Fingers sweep |along - mid| in [opening/2 - 0.01, opening/2 + 0.012]: nothing else may be there.
        finger_lo, finger_hi = opening / 2 - 0.002, opening / 2 + 0.014
        for cloud in [pts[~in_seg]] + others:
            rel2 = cloud[:, :2] - centre_xy
            al, ac = np.abs(rel2 @ d), np.abs(rel2 @ e)
            hit = (ac < 0.012) & (al > finger_lo) & (al < finger_hi) & (cloud[:, 2] > z - 0.003)
            if hit.any():
                return None
        off_centre = float(np.linalg.norm(centre_xy - centroid[:2]))
        quality = top_z - 0.5 * width - 1.0 * off_centre
        return GraspPose(np.array([centre_xy[0], centre_xy[1], z]), wrap_half_pi(yaw), opening, quality)


class NaivePlanner:
    """Lower bound: the highest point inside the workspace, a random angle, full opening."""

    name = "naive"
    privileged = False

    def plan(self, frame: RgbdFrame, view, rng: np.random.Generator) -> PlanResult:
        depth = fill_depth_or_raise(frame.depth)
        ws = workspace_mask(frame)
        d = np.where(ws, depth, np.inf)
        grasps = []
        for _ in range(5):
            v, u = np.unravel_index(int(np.argmin(d)), d.shape)
            if not np.isfinite(d[v, u]):
                break
            p = deproject(u, v, float(depth[v, u]), frame.K, frame.T_world_cam)
            if p[2] < TABLE_TOP_Z + 0.01:
                break
            yaw = float(rng.uniform(-math.pi / 2, math.pi / 2))
            grasps.append(GraspPose(np.array([p[0], p[1], tcp_height_for(p[2])]), yaw, GRIPPER_MAX_OPENING_M,
                                    float(p[2]), {"u": int(u), "v": int(v)}))
            d[max(0, v - 15) : v + 16, max(0, u - 15) : u + 16] = np.inf
        return PlanResult(grasps)


class RanetPlanner:
    """RANET grasps (image) deprojected to top-down world grasps.

    The width map is trained on the opening the gripper used in the simulated trial (see
    :mod:`pipelines.picking.trials`), so it is commanded as is, without extra clearance.

    Candidates, in the order the round tries them: for every quality peak the refined grasp and the network's
    own; then, as fall-backs when those collide or cannot be reached, each peak at ``FALLBACK_ANGLES_RAD``
    from its angle and with ``FALLBACK_WIDEN_M`` more opening; and when fewer than ``MIN_PEAKS`` peaks pass the
    detector's threshold, the weaker peaks down to ``FALLBACK_THRESHOLD``. ``ranet-raw`` has none of these.
    """

    MIN_PEAKS = 3
    FALLBACK_THRESHOLD = 0.1  # quality of the extra peaks, at least
    FALLBACK_MIN_DISTANCE_PX = 6
    FALLBACK_ANGLES_RAD = (math.radians(30.0), -math.radians(30.0))
    FALLBACK_WIDEN_M = 0.01
    EXHAUSTIVE = True  # then every angle and jaw shifts of every peak, weak peaks included
    FALLBACK_STEP_RAD = math.radians(15.0)
    FALLBACK_SHIFTS_M = (0.008, 0.016, 0.024)

    name = "ranet"
    privileged = False

    def __init__(self, checkpoint=None, precision: str = "auto", max_grasps: int = 8, refine: bool = True,
                 runtime: str | None = None):
        from ranet.detector import GraspDetector

        self.detector = GraspDetector(checkpoint, precision=precision, runtime=runtime)
        self.max_grasps = max_grasps
        self.refine = refine  # align each grasp with the object's narrowest local extent in the depth image
        self.name = "ranet" if refine else "ranet-raw"

    def plan(self, frame: RgbdFrame, view, rng: np.random.Generator) -> PlanResult:
        depth = fill_depth_or_raise(frame.depth)
        maps = self.detector.predict_maps(frame.rgb, depth)
        f = maps.filtered
        cands: list[tuple[float, float, float, float, float]] = []  # (u, v, angle, width_px, quality), in order
        H, W = depth.shape
        above = world_height_image(depth, frame.K, frame.T_world_cam) > TABLE_TOP_Z + 0.004

        def add(u, v, angle, width_px, quality) -> None:
            cands.append((u, v, angle, width_px, quality))

        peaks = self.detector.grasps_in_image(maps, self.max_grasps)
        for g in peaks:
            raw = (float(g.center[0]), float(g.center[1]), float(g.angle), float(g.width_px))
            versions = [raw]
            if self.refine:  # the refined grasp first, the network's own as the fall-back
                z0 = float(depth[min(max(int(round(raw[1])), 0), H - 1), min(max(int(round(raw[0])), 0), W - 1)])
                refined = refine_grasp(above, *raw, margin_px=2 * FINGER_CLEARANCE_M * frame.K[0, 0] / z0)
                versions = [refined, raw] if refined != raw else [raw]
            for u, v, angle, width_px in versions:
                add(u, v, angle, width_px, float(g.quality))
        if self.refine:
            self._fallbacks(peaks, maps, depth, frame, add)
        out = self._world_grasps(frame, depth, cands)
        below = len(cands) - len(out)
        return PlanResult(out, f, {"below table": below} if below else {})

    def _fallbacks(self, peaks, maps, depth, frame, add) -> None:
        """More candidates after the peaks' own, for observations where those collide or cannot be reached:
        each peak at other angles and with a wider opening, weaker peaks, then every peak at every
        ``FALLBACK_STEP_RAD`` and shifted along the jaw by ``FALLBACK_SHIFT_M``."""
        H, W = depth.shape

        def z_at(u, v):
            return max(float(depth[min(max(int(round(v)), 0), H - 1), min(max(int(round(u)), 0), W - 1)]), 1e-3)

        px = [(float(g.center[0]), float(g.center[1]), float(g.angle), float(g.width_px), float(g.quality))
              for g in peaks]
        for u, v, angle, width_px, q in px:
            for da in self.FALLBACK_ANGLES_RAD:
                add(u, v, wrap_half_pi(angle + da), width_px, q)
            add(u, v, angle, width_px + self.FALLBACK_WIDEN_M * frame.K[0, 0] / z_at(u, v), q)
        from dataclasses import replace

        weak = replace(self.detector.postprocess, threshold=self.FALLBACK_THRESHOLD,
                       min_distance=self.FALLBACK_MIN_DISTANCE_PX)
        extra = [g for g in self.detector.grasps_in_image(maps, self.max_grasps, postprocess=weak)
                 if all(math.dist(g.center, p.center) > 3.0 for p in peaks)]
        if len(peaks) >= self.MIN_PEAKS:
            extra = extra[:0] if not self.EXHAUSTIVE else extra
        for g in extra:
            add(float(g.center[0]), float(g.center[1]), float(g.angle), float(g.width_px), float(g.quality))
        if not self.EXHAUSTIVE:
            return
        px += [(float(g.center[0]), float(g.center[1]), float(g.angle), float(g.width_px), float(g.quality))
               for g in extra]
        n = int(round(math.pi / self.FALLBACK_STEP_RAD))
        for u, v, angle, width_px, q in px:
            for k in range(1, n):
                if any(abs(min(k, n - k) * self.FALLBACK_STEP_RAD - abs(a)) < 1e-6 for a in self.FALLBACK_ANGLES_RAD):
                    continue
                add(u, v, wrap_half_pi(angle + k * self.FALLBACK_STEP_RAD), width_px, q)
            ju, jv = math.sin(angle), math.cos(angle)  # the jaw direction in the image (closing is (cos, -sin))
            for shift in self.FALLBACK_SHIFTS_M:
                for sgn in (1.0, -1.0):
                    r = shift * frame.K[0, 0] / z_at(u, v)
                    add(u + sgn * r * ju, v + sgn * r * jv, angle, width_px, q)

    @staticmethod
    def _world_grasps(frame: RgbdFrame, depth: np.ndarray,
                      cands: list[tuple[float, float, float, float, float]]) -> list[GraspPose]:
        """Image grasps (u, v, angle, width_px, quality) deprojected to top-down world grasps, in order; those
        not above the table are left out."""
        if not cands:
            return []
        H, W = depth.shape
        c = np.asarray(cands, dtype=np.float64)
        u, v, angle, width_px = c[:, 0], c[:, 1], c[:, 2], c[:, 3]
        ui = np.rint(np.clip(u, 0, W - 1)).astype(np.intp)
        vi = np.rint(np.clip(v, 0, H - 1)).astype(np.intp)
        # The grasp's top: the nearest surface in a 7 x 7 window around the centre (clipped at the border).
        off = np.arange(-3, 4)
        rows = np.clip(vi[:, None] + off[None, :], 0, H - 1)
        cols = np.clip(ui[:, None] + off[None, :], 0, W - 1)
        z_cam = depth[rows[:, :, None], cols[:, None, :]].reshape(len(c), -1).min(axis=1).astype(np.float64)
        K, T = frame.K, frame.T_world_cam
        p_cam = np.stack([(u - K[0, 2]) / K[0, 0] * z_cam, (v - K[1, 2]) / K[1, 1] * z_cam, z_cam], axis=1)
        p = p_cam @ T[:3, :3].T + T[:3, 3]
        opening = np.clip(width_px * z_cam / K[0, 0], 0.02, GRIPPER_MAX_OPENING_M)
        # the closing direction (cos a, -sin a, 0) in the camera, rotated into the world: its yaw
        d = np.stack([np.cos(angle), -np.sin(angle), np.zeros_like(angle)], axis=1) @ T[:3, :3].T
        yaw = np.arctan2(d[:, 1], d[:, 0])
        out = []
        for i in np.flatnonzero(p[:, 2] >= TABLE_TOP_Z + 0.005):
            ci = cands[i]
            out.append(GraspPose(np.array([p[i, 0], p[i, 1], tcp_height_for(float(p[i, 2]))]),
                                 wrap_half_pi(float(yaw[i])), float(opening[i]), ci[4],
                                 {"u": ci[0], "v": ci[1], "angle": ci[2], "width_px": ci[3]}))
        return out


def refine_grasp(above: np.ndarray, u: float, v: float, angle: float, width_px: float, margin_px: float,
                 search_rad: float = math.radians(30), step_rad: float = math.radians(3)):
    """Align a detected grasp with the object under it, from the depth image only.

    ``above`` marks the pixels higher than the table. Within ``search_rad`` of the network's angle, pick the
    angle with the narrowest run of ``above`` pixels through the grasp centre (the direction a parallel
    gripper closes on flat faces rather than on corners), re-centre on that run, and keep the network's
    opening unless the run plus ``margin_px`` needs more. Returns (u, v, angle, width_px); unchanged if the
    centre is not on an object.
    """
    H, W = above.shape
    ui, vi = int(round(u)), int(round(v))
    if not (0 <= ui < W and 0 <= vi < H and above[vi, ui]):
        return u, v, angle, width_px
    n = int(search_rad / step_rad)
    ks = list(range(-n, n + 1))
    angles = [wrap_half_pi(angle + k * step_rad) for k in ks]
    du = np.array([math.cos(a) for a in angles])
    dv = np.array([-math.sin(a) for a in angles])
    ext = mask_extents(above, u, v, du, dv, 120)
    # the narrowest run; on a tie the smallest turn, then the first (most negative) k
    i = min(range(len(ks)), key=lambda j: (float(ext[j, 0] + ext[j, 1]), abs(ks[j]), j))
    lo, hi = float(ext[i, 0]), float(ext[i, 1])
    shift = 0.5 * (lo - hi)
    return (u + shift * float(du[i]), v + shift * float(dv[i]), angles[i],
            max(width_px, lo + hi + margin_px))


def fill_depth_or_raise(depth: np.ndarray) -> np.ndarray:
    """Missing depth (NaN, inf, <= 0) filled with the nearest valid pixel; no valid pixel is an error.

    (:func:`ranet.data.fill_depth` returns zeros for an image without a valid pixel instead: a planner must not
    plan on such an image.)
    """
    from ranet.data import fill_depth

    d = np.asarray(depth, dtype=np.float32)
    if not np.any(np.isfinite(d) & (d > 0)):
        raise PickingError("depth image has no valid pixel")
    return fill_depth(d)


def workspace_mask(frame: RgbdFrame, margin_m: float = 0.0) -> np.ndarray:
    """Pixels whose table-height deprojection falls in the 30x30 cm workspace."""
    z_cam = frame.T_world_cam[2, 3] - TABLE_TOP_Z
    pw = deproject_image(np.full(frame.depth.shape, z_cam), frame.K, frame.T_world_cam)
    half = WORKSPACE_SIZE / 2 + margin_m
    return (np.abs(pw[..., 0] - WORKSPACE_CENTER[0]) < half) & (np.abs(pw[..., 1] - WORKSPACE_CENTER[1]) < half)


# ranet-raw: the network's grasps as they are, unrefined; sim-oracle: the oracle's and the network's candidates
# looked ahead in a copy of the world; ranet-lookahead: the network's own candidates looked ahead (ceilings)
PLANNERS = ("ranet", "ranet-raw", "oracle", "sim-oracle", "ranet-lookahead", "naive")
# The privileged planners (they read the simulator): every table labels their figures as ceilings
CEILINGS = ("oracle", "sim-oracle", "ranet-lookahead")


def check_planner_name(name: str) -> str:
    """``name`` if it is a registered planner or a ``module:factory`` path, else a :class:`PickingError`."""
    if name in PLANNERS or (isinstance(name, str) and name.count(":") == 1 and all(name.split(":"))):
        return name
    raise PickingError(f"unknown planner {name!r}; valid planners: {', '.join(PLANNERS)} (or module:factory)")


def make_planner(name: str, checkpoint=None, round_cfg=None, runtime: str | None = None):
    """The planner called ``name``; ``module:factory`` imports ``factory`` and calls ``factory(round_cfg)``
    (the round's :class:`~pipelines.picking.RoundConfig`: seed, checkpoint, scene...)."""
    check_planner_name(name)
    runtime = runtime if runtime is not None else getattr(round_cfg, "runtime", None)
    if name == "oracle":
        return OraclePlanner()
    if name == "naive":
        return NaivePlanner()
    if name == "ranet":
        return RanetPlanner(checkpoint, runtime=runtime)
    if name == "ranet-raw":
        return RanetPlanner(checkpoint, refine=False, runtime=runtime)
    if name == "sim-oracle":
        from pipelines.picking.sim_oracle import SimOraclePlanner

        return SimOraclePlanner(checkpoint, runtime=runtime)
    if name == "ranet-lookahead":
        from pipelines.picking.sim_oracle import RanetLookaheadPlanner

        return RanetLookaheadPlanner(checkpoint, runtime=runtime)
    module, attr = name.split(":")
    if not all(part.isidentifier() for part in module.split(".")):
        raise PickingError(f"cannot load planner {name!r}: {module!r} is not a module path (package.module)")
    try:
        factory = getattr(importlib.import_module(module), attr)
    except (ImportError, AttributeError) as exc:
        raise PickingError(f"cannot load planner {name!r}: {exc}") from None
    if not callable(factory):
        raise PickingError(f"planner {name!r} is a {type(factory).__name__}, not a factory "
                           "(a callable taking the round config)")
    try:
        inspect.signature(factory).bind(round_cfg)
    except TypeError:
        raise PickingError(f"planner factory {name!r} does not take one argument (the round config)") from None
    except ValueError:  # no signature to check (some builtins): call it and see
        pass
    planner = factory(round_cfg)
    if not (callable(getattr(planner, "plan", None)) and hasattr(planner, "name")):
        raise PickingError(f"planner factory {name!r} returned a {type(planner).__name__}, not a planner "
                           "(an object with name and plan(frame, world, rng))")
    from pipelines.picking.information import collision_rule

    collision_rule(getattr(round_cfg, "collision_check", None), planner)  # a privileged one checks in the simulator
    return planner
