"""``ranet-dense``: the ``ranet`` planner that looks harder where its critic is unsure.

The ``ranet`` candidates come from the network's quality peaks (and their fall-backs), so on an object the network
does not rate, the critic can only choose among a few poor grasps. Where fewer than ``enough`` candidates reach
the critic's P ``dense_below`` (the first ones may still collide or be out of reach), this planner adds a grid of
grasps over every object pixel of the depth image: every ``stride_px``-th pixel at ``angles`` angles, each
re-centred on the object's run through it along the closing direction and opened to that run plus the finger
clearance (runs wider than the gripper takes are left out). The critic scores them, and all candidates are tried
best first. It reads the depth image only, as ``ranet`` does (issue 25, round 9: README "Looking harder where the
critic is unsure").
"""

from __future__ import annotations

import math

import numpy as np

from pipelines.picking.planners.base import PlanResult, fill_depth_or_raise
from pipelines.picking.planners.ranet import ON_OBJECT_M, RanetPlanner
from pipelines.picking.protocol import FINGER_CLEARANCE_M, MAX_OBJECT_WIDTH_M
from scenes.camera import mask_extents, world_height_image, wrap_half_pi
from scenes.scene import TABLE_TOP_Z


class DenseRanetPlanner(RanetPlanner):
    """:class:`RanetPlanner` plus the grid of :meth:`grid` where few candidates convince the critic (see the module
    docstring). Without a critic it is ``ranet``: nothing would rank the grid."""

    DENSE_BELOW = 0.9  # a candidate the critic gives at least this counts as convincing ...
    ENOUGH = 8  # ... and with fewer than this many, the grid is added
    STRIDE_PX = 6
    ANGLES = 8

    def __init__(self, checkpoint=None, precision: str = "auto", runtime: str | None = None, critic=None,
                 dense_below: float = DENSE_BELOW, enough: int = ENOUGH, stride_px: int = STRIDE_PX,
                 angles: int = ANGLES, calibrator: str | None = None):
        super().__init__(checkpoint, precision=precision, runtime=runtime, critic=critic, calibrator=calibrator)
        self.name = "ranet-dense"
        self.dense_below, self.enough, self.stride_px, self.angles = dense_below, enough, stride_px, angles

    def _plan(self, frame, view, rng: np.random.Generator) -> PlanResult:
        res = super()._plan(frame, view, rng)
        if self.critic is None or sum(g.quality >= self.dense_below for g in res.grasps) >= self.enough:
            return res
        depth = fill_depth_or_raise(frame.depth)
        dense = self.ranked_by_critic(depth, self.world_grasps(frame, depth, self.grid(frame, depth)), frame.rgb)
        both = sorted([*res.grasps, *dense], key=lambda g: -g.quality)  # stable: ties keep ranet's first
        return PlanResult(both, res.maps, res.rejected)

    def grid(self, frame, depth: np.ndarray) -> list[tuple[float, float, float, float, float]]:
        """Image grasps (u, v, angle, width_px, 0.0) of the grid: one per object run through every
        ``stride_px``-th object pixel at each of ``angles`` angles, centred on the run, opened to it plus
        twice ``FINGER_CLEARANCE_M``; one per 2 px cell and angle."""
        above = world_height_image(depth, frame.K, frame.T_world_cam) > TABLE_TOP_Z + ON_OBJECT_M
        vs, us = np.nonzero(above[::self.stride_px, ::self.stride_px])
        angles = [wrap_half_pi(k * math.pi / self.angles) for k in range(self.angles)]
        du, dv = np.cos(angles), -np.sin(angles)  # the closing direction in the image
        out, seen = [], set()
        for u, v in zip(us * self.stride_px, vs * self.stride_px, strict=True):
            px_per_m = frame.K[0, 0] / max(float(depth[v, u]), 1e-3)
            ext = mask_extents(above, float(u), float(v), du, dv, 120)
            for k, a in enumerate(angles):
                lo, hi = float(ext[k, 0]), float(ext[k, 1])
                if (lo + hi) / px_per_m > MAX_OBJECT_WIDTH_M:
                    continue
                cu, cv = u + 0.5 * (lo - hi) * du[k], v + 0.5 * (lo - hi) * dv[k]
                if (key := (round(cu / 2), round(cv / 2), k)) in seen:
                    continue
                seen.add(key)
                out.append((cu, cv, a, lo + hi + 2 * FINGER_CLEARANCE_M * px_per_m, 0.0))
        return out


def make(round_cfg) -> DenseRanetPlanner:
    """``--planner pipelines.picking.planners.dense:make``: what round 9's runs were made with before ``ranet-dense``
    was registered; the same as ``--planner ranet-dense`` with the shipped critic."""
    from ranet.critic import DEFAULT_CRITIC

    return DenseRanetPlanner(round_cfg.checkpoint, runtime=round_cfg.runtime, critic=DEFAULT_CRITIC)


def make_c6(round_cfg) -> DenseRanetPlanner:
    """As :func:`make`: ``--planner ranet-dense --critic ranet/weights/candidates/critic_c6.safetensors``."""
    return DenseRanetPlanner(round_cfg.checkpoint, runtime=round_cfg.runtime,
                             critic="ranet/weights/candidates/critic_c6.safetensors")
