"""The round's memory of failed grasps: a grasp that failed is not proposed again while nothing moved.

A failed grasp is remembered with the depth patch it was planned on. A later candidate within
``SAME_POSITION_M`` and ``SAME_YAW_RAD`` of it is suppressed unless the depth around it changed (more than
``MOVED_SHARE`` of the patch's valid pixels differ by more than ``MOVED_DEPTH_M``): the object was pushed,
or a neighbour left, and the grasp deserves a new try. Only the camera is used, never the simulator's state,
so the rule is the one a real robot could run; the thresholds keep Gaussian depth noise (2 mm) from reading
as motion.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from pipelines.picking.planners import GraspPose
from scenes.camera import RgbdFrame, project, wrap_half_pi

REPEATED = "repeats a failed grasp"  # the rejection reason of a suppressed candidate
SAME_POSITION_M = 0.006  # [m] candidates this close (in x, y) to a failed grasp ...
SAME_YAW_RAD = math.radians(12.0)  # ... and this close in yaw are the same grasp
PATCH_HALF_PX = 12  # [px] half the side of the depth patch compared around the grasp
MOVED_DEPTH_M = 0.01  # [m] a pixel changed when its depth moved this much ...
MOVED_SHARE = 0.05  # ... and the scene moved when this share of the patch changed


def _patch(depth: np.ndarray, uv: tuple[int, int]) -> np.ndarray:
    u, v = uv
    h = PATCH_HALF_PX
    H, W = depth.shape
    return np.asarray(depth[max(0, v - h): min(H, v + h + 1), max(0, u - h): min(W, u + h + 1)], dtype=np.float64)


@dataclass(frozen=True)
class FailedGrasp:
    """A grasp that failed, and the depth around it when it was planned."""

    position: np.ndarray  # [m]
    yaw: float  # [rad]
    pixel: tuple[int, int]  # (u, v) of the grasp centre in the observation
    patch: np.ndarray  # depth [m] around it

    @classmethod
    def of(cls, g: GraspPose, frame: RgbdFrame) -> FailedGrasp:
        (u, v), = project(np.asarray(g.position, dtype=float)[None], frame.K, frame.T_world_cam)
        H, W = frame.depth.shape
        px = (int(np.clip(round(float(u)), 0, W - 1)), int(np.clip(round(float(v)), 0, H - 1)))
        return cls(np.asarray(g.position, dtype=float).copy(), float(g.yaw), px, _patch(frame.depth, px).copy())

    def same_grasp(self, g: GraspPose) -> bool:
        close = float(np.linalg.norm(np.asarray(g.position[:2]) - self.position[:2])) < SAME_POSITION_M
        return close and abs(wrap_half_pi(float(g.yaw) - self.yaw)) < SAME_YAW_RAD

    def moved(self, frame: RgbdFrame) -> bool:
        """Did the depth around the failed grasp change since it was planned?"""
        now = _patch(frame.depth, self.pixel)
        if now.shape != self.patch.shape:
            return True
        valid = np.isfinite(now) & (now > 0) & np.isfinite(self.patch) & (self.patch > 0)
        if not valid.any():
            return True
        changed = np.abs(now - self.patch) > MOVED_DEPTH_M
        return float(changed[valid].mean()) > MOVED_SHARE
