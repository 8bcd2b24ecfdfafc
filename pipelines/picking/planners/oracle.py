"""``oracle``: grasps from the objects' true poses and surface points (reads the simulator: a ceiling)."""

from __future__ import annotations

import math

import numpy as np

from pipelines.picking.planners.base import GraspPose, PlanResult
from pipelines.picking.protocol import MAX_OBJECT_WIDTH_M, opening_for, tcp_height_for
from scenes.camera import RgbdFrame, wrap_half_pi
from scenes.scene import Scene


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
        # The fingers sweep |along - mid| in [opening/2 - 2 mm, opening/2 + 14 mm], 12 mm either side of the
        # closing line, down to 3 mm below the TCP: nothing else may be there.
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
