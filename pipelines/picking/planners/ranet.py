"""``ranet`` and ``ranet-raw``: the network's grasps (image) deprojected to top-down world grasps, and the grasp
refinement on the depth image (:func:`refine_grasp`)."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from pipelines.picking.planners.base import GraspPose, PlanResult, fill_depth_or_raise
from pipelines.picking.protocol import FINGER_CLEARANCE_M, GRIPPER_MAX_OPENING_M, tcp_height_for
from scenes.camera import RgbdFrame, mask_extents, world_height_image, wrap_half_pi
from scenes.scene import TABLE_TOP_Z

# [m] heights above the table plane in the (noisy) depth image
ON_OBJECT_M = 0.004  # a pixel at least this high is on an object (the mask the grasp refinement reads)
GRASP_ABOVE_TABLE_M = 0.005  # a grasp whose surface is lower is on the table: left out ("below table")


class RanetPlanner:
    """RANET grasps (image) deprojected to top-down world grasps.

    The width map is trained on the opening the gripper used in the simulated trial (see
    :mod:`pipelines.picking.trials`), so it is commanded as is, without extra clearance.

    Candidates, in the order the round tries them: for every quality peak the refined grasp and the network's
    own; then, as fall-backs when those collide or cannot be reached, each peak at ``FALLBACK_ANGLES_RAD``
    from its angle and with ``FALLBACK_WIDEN_M`` more opening, the weaker peaks down to ``FALLBACK_THRESHOLD``,
    and every peak (weak ones included) at every ``FALLBACK_STEP_RAD`` and shifted along the jaw by
    ``FALLBACK_SHIFTS_M``. ``ranet-raw`` has none of these.

    With ``critic`` (a path or a :class:`ranet.critic.Critic`) the same candidates are tried in the order of the
    critic's P(success) (:meth:`ranked_by_critic`); this class has none by default, the registry
    (:func:`~pipelines.picking.planners.make_planner`) gives the shipped one unless ``--critic none``.
    """

    FALLBACK_THRESHOLD = 0.1  # quality of the extra peaks, at least
    FALLBACK_MIN_DISTANCE_PX = 6
    FALLBACK_ANGLES_RAD = (math.radians(30.0), -math.radians(30.0))
    FALLBACK_WIDEN_M = 0.01
    FALLBACK_STEP_RAD = math.radians(15.0)
    FALLBACK_SHIFTS_M = (0.008, 0.016, 0.024)

    name = "ranet"
    privileged = False

    def __init__(self, checkpoint=None, precision: str = "auto", max_grasps: int = 8, refine: bool = True,
                 runtime: str | None = None, critic=None, calibrator: str | None = None):
        from ranet.detector import GraspDetector

        self.detector = GraspDetector(checkpoint, precision=precision, runtime=runtime)
        self.max_grasps = max_grasps
        self.refine = refine  # align each grasp with the object's narrowest local extent in the depth image
        self.name = "ranet" if refine else "ranet-raw"
        self.critic = None
        if critic is not None:  # re-order every candidate by the grasp critic's P(success) (ranet.critic)
            from ranet.critic import Critic

            self.critic = critic if isinstance(critic, Critic) else Critic(critic)
        self.calibrator, self.judge, self.twin = None, None, None
        if calibrator is not None and self.critic is not None:  # the quality recorded: the calibrated P
            from ranet.calibrator import Calibrator
            from ranet.critic import Critic

            self.calibrator = Calibrator.load(calibrator)
            judge = self.calibrator.judge_path(calibrator)  # members apart: they need not share one geometry
            self.judge = [Critic(m) for m in judge.split(",")] if judge else None
            if self.calibrator.needs_twin:
                from pipelines.picking.planners.twin import twin_config

                self.twin = twin_config(self.calibrator.twin, calibrator)

    def plan(self, frame: RgbdFrame, view, rng: np.random.Generator) -> PlanResult:
        res = self._plan(frame, view, rng)
        if self.calibrator is None:
            return res
        return replace(res, grasps=self.calibrated(frame, fill_depth_or_raise(frame.depth), res.grasps,
                                                   getattr(view, "outcomes", ())))

    def calibrated(self, frame: RgbdFrame, depth: np.ndarray, grasps: list[GraspPose], outcomes=()) -> list[GraspPose]:
        """``grasps`` (best first by the critic) in the same order, each with its calibrated P
        (:mod:`ranet.calibrator`) as its quality; the critic's P is kept as ``image["critic_quality"]``.
        ``depth``: ``frame``'s, filled; ``outcomes``: whether the round's earlier attempts held."""
        if not grasps:
            return grasps
        from ranet.calibrator import logit, plan_records, twin_record

        keys = image_grasps(grasps)
        judge = None
        if self.judge is not None:  # the judge's P: the mean logit of its members
            judge = 1 / (1 + np.exp(-np.mean([logit(j.score(depth, keys, frame.rgb)) for j in self.judge], axis=0)))
        geometry = None
        if self.calibrator.needs_geometry:
            from pipelines.picking.planners.geometry import grasp_geometry

            geometry = grasp_geometry(frame, depth, keys)
        twin = None
        if self.calibrator.needs_twin:  # the plan's best few tried on the twin of this depth image
            from pipelines.picking.planners.twin import twin_check, twin_rng

            twin = [twin_check(frame, depth, g, twin_rng(depth, i), self.twin)
                    for i, g in enumerate(grasps[:self.calibrator.twin_checked])]
        nq = [g.image.get("network_quality", g.quality) for g in grasps]
        p = self.calibrator.probabilities(plan_records([g.quality for g in grasps], judge, [q == 0.0 for q in nq],
                                                       nq, [g.width_m for g in grasps], outcomes, geometry, twin))
        tried = twin or []
        return [replace(g, quality=float(pi), image={**g.image, "critic_quality": g.quality,
                                                     **(twin_record(tried[i]) if i < len(tried) else {})})
                for i, (g, pi) in enumerate(zip(grasps, p, strict=True))]

    def _plan(self, frame: RgbdFrame, view, rng: np.random.Generator) -> PlanResult:
        """The candidates, best first by the critic's P (the network's quality without one), uncalibrated."""
        depth = fill_depth_or_raise(frame.depth)
        maps = self.detector.predict_maps(frame.rgb, depth)
        f = maps.filtered
        cands: list[tuple[float, float, float, float, float]] = []  # (u, v, angle, width_px, quality), in order
        H, W = depth.shape
        above = world_height_image(depth, frame.K, frame.T_world_cam) > TABLE_TOP_Z + ON_OBJECT_M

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
        out = self.world_grasps(frame, depth, cands)
        below = len(cands) - len(out)
        if self.critic is not None:
            out = self.ranked_by_critic(depth, out, frame.rgb)
        return PlanResult(out, f, {"below table": below} if below else {})

    def ranked_by_critic(self, depth: np.ndarray, grasps: list[GraspPose],
                         rgb: np.ndarray | None = None) -> list[GraspPose]:
        """``grasps`` best first by the critic's P(success), which becomes their quality (the network's is kept
        as ``image["network_quality"]``); ties keep the network's order. ``rgb``: the frame's colour image, which
        a colour critic reads."""
        if not grasps:
            return grasps
        p = self.critic.score(depth, image_grasps(grasps), rgb)
        order = np.argsort(-p, kind="stable")
        return [replace(grasps[i], quality=float(p[i]), image={**grasps[i].image, "network_quality": grasps[i].quality})
                for i in order]

    def _fallbacks(self, peaks, maps, depth, frame, add) -> None:
        """More candidates after the peaks' own, for observations where those collide or cannot be reached:
        each peak at other angles and with a wider opening, weaker peaks, then every peak at every
        ``FALLBACK_STEP_RAD`` and shifted along the jaw by ``FALLBACK_SHIFTS_M``."""
        H, W = depth.shape

        def z_at(u, v):
            return max(float(depth[min(max(int(round(v)), 0), H - 1), min(max(int(round(u)), 0), W - 1)]), 1e-3)

        px = [(float(g.center[0]), float(g.center[1]), float(g.angle), float(g.width_px), float(g.quality))
              for g in peaks]
        for u, v, angle, width_px, q in px:
            for da in self.FALLBACK_ANGLES_RAD:
                add(u, v, wrap_half_pi(angle + da), width_px, q)
            add(u, v, angle, width_px + self.FALLBACK_WIDEN_M * frame.K[0, 0] / z_at(u, v), q)
        weak = replace(self.detector.postprocess, threshold=self.FALLBACK_THRESHOLD,
                       min_distance=self.FALLBACK_MIN_DISTANCE_PX)
        extra = [g for g in self.detector.grasps_in_image(maps, self.max_grasps, postprocess=weak)
                 if all(math.dist(g.center, p.center) > 3.0 for p in peaks)]
        for g in extra:
            add(float(g.center[0]), float(g.center[1]), float(g.angle), float(g.width_px), float(g.quality))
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
    def world_grasps(frame: RgbdFrame, depth: np.ndarray,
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
        for i in np.flatnonzero(p[:, 2] >= TABLE_TOP_Z + GRASP_ABOVE_TABLE_M):
            ci = cands[i]
            out.append(GraspPose(np.array([p[i, 0], p[i, 1], tcp_height_for(float(p[i, 2]))]),
                                 wrap_half_pi(float(yaw[i])), float(opening[i]), ci[4],
                                 {"u": ci[0], "v": ci[1], "angle": ci[2], "width_px": ci[3]}))
        return out


def image_grasps(grasps: list[GraspPose]) -> list[tuple[float, float, float, float]]:
    """The image grasps (u, v, angle, width_px) of world grasps that carry them (a ranet planner's), as a critic
    scores them."""
    return [(g.image["u"], g.image["v"], g.image["angle"], g.image["width_px"]) for g in grasps]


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
