"""``naive``: the highest point inside the workspace, a random angle, full opening (the floor)."""

from __future__ import annotations

import math

import numpy as np

from pipelines.picking.planners.base import GraspPose, PlanResult, fill_depth_or_raise
from pipelines.picking.protocol import GRIPPER_MAX_OPENING_M, tcp_height_for
from scenes.camera import RgbdFrame, deproject, deproject_image
from scenes.scene import TABLE_TOP_Z, WORKSPACE_CENTER, WORKSPACE_SIZE

OBJECT_ABOVE_TABLE_M = 0.01  # [m] the highest point is an object only this far above the table or more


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
            if p[2] < TABLE_TOP_Z + OBJECT_ABOVE_TABLE_M:
                break
            yaw = float(rng.uniform(-math.pi / 2, math.pi / 2))
            grasps.append(GraspPose(np.array([p[0], p[1], tcp_height_for(p[2])]), yaw, GRIPPER_MAX_OPENING_M,
                                    float(p[2]), {"u": int(u), "v": int(v)}))
            d[max(0, v - 15) : v + 16, max(0, u - 15) : u + 16] = np.inf
        return PlanResult(grasps)


def workspace_mask(frame: RgbdFrame, margin_m: float = 0.0) -> np.ndarray:
    """Pixels whose table-height deprojection falls in the 30x30 cm workspace."""
    z_cam = frame.T_world_cam[2, 3] - TABLE_TOP_Z
    pw = deproject_image(np.full(frame.depth.shape, z_cam), frame.K, frame.T_world_cam)
    half = WORKSPACE_SIZE / 2 + margin_m
    return (np.abs(pw[..., 0] - WORKSPACE_CENTER[0]) < half) & (np.abs(pw[..., 1] - WORKSPACE_CENTER[1]) < half)
