"""The environments' actions: one top-down grasp per step, in the observation's image or in the world frame.

``pixel`` (``RanetPick-v0``): ``(u, v, angle, width_px)`` — the grasp centre in the image [px] (u right, v down),
the angle of the closing direction in the image [rad] (the planners' and the Cornell/Jacquard convention) and the
opening [px]. It is deprojected exactly as the RANET planner deprojects its own candidates
(:meth:`~pipelines.picking.planners.RanetPlanner.world_grasps`): the nearest surface in a 7 x 7 window around the
centre, the TCP ``GRASP_DEPTH_M`` below it, the opening at that depth clipped to [0.02, 0.08] m; a centre that is
not above the table is rejected (``below table``), as the planner drops it.

``world`` (``RanetPickWorld-v0``): ``(x, y, z, yaw, opening)`` — the TCP (fingertip centre) at the grasp [m], the
world yaw of the closing direction [rad] and the opening [m], taken as they are.

A width (``width_px`` or ``opening``) of exactly 0 is the no-grasp action: the agent has no grasp left for this
observation, and the round ends as a loop round whose planner found none.
"""

from __future__ import annotations

import math

import numpy as np

from pipelines.envs.errors import EnvError
from pipelines.picking.planners import GraspPose, PlanResult, RanetPlanner
from pipelines.picking.protocol import GRIPPER_MAX_OPENING_M, MIN_TCP_Z_M
from scenes.camera import RgbdFrame, wrap_half_pi
from scenes.scene import IMAGE_SIZE, TABLE_TOP_Z, VIEW_HALF_M, WORKSPACE_CENTER

PIXEL = "pixel"
WORLD = "world"
ACTIONS = (PIXEL, WORLD)
BELOW_TABLE = "below table"  # the rejection of a pixel grasp whose centre is not above the table (the planner's)
MAX_TCP_Z_M = TABLE_TOP_Z + 0.30  # [m] highest TCP a world grasp may ask for


class PixelGrasps:
    """``(u, v, angle, width_px)`` in the observation's image; ``width_px == 0``: no grasp."""

    name = PIXEL
    names = ("u", "v", "angle", "width_px")

    def __init__(self, image_size: int = IMAGE_SIZE):
        from gymnasium import spaces

        n = float(image_size)
        self.space = spaces.Box(low=np.array([0.0, 0.0, -math.pi / 2, 0.0]),
                                high=np.array([n - 1, n - 1, math.pi / 2, n]), dtype=np.float64)

    def plan(self, action: np.ndarray, frame: RgbdFrame, filled_depth: np.ndarray) -> PlanResult:
        """The grasp of ``action`` on ``frame`` (``filled_depth``: its depth, holes filled) as a one-candidate plan."""
        u, v, angle, width_px = (float(x) for x in action)
        grasps = RanetPlanner.world_grasps(frame, filled_depth, [(u, v, angle, width_px, 0.0)])
        return PlanResult(grasps, rejected={} if grasps else {BELOW_TABLE: 1})

    def action(self, grasp: GraspPose) -> np.ndarray:
        """The action of a planner's grasp (its image fields ``u, v, angle, width_px``), clipped to the space."""
        missing = [k for k in self.names if k not in grasp.image]
        if missing:
            raise EnvError(f"the planner's grasp has no image {', '.join(missing)}: a pixel action needs u, v, angle "
                           "and width_px (use the world action, RanetPickWorld-v0, for this planner)")
        a = np.array([float(grasp.image[k]) for k in self.names])
        return np.clip(a, self.space.low, self.space.high)


class WorldGrasps:
    """``(x, y, z, yaw, opening)``: TCP position [m], world yaw [rad], opening [m]; ``opening == 0``: no grasp."""

    name = WORLD
    names = ("x", "y", "z", "yaw", "opening")

    def __init__(self, image_size: int = IMAGE_SIZE):
        from gymnasium import spaces

        cx, cy = WORKSPACE_CENTER
        self.space = spaces.Box(
            low=np.array([cx - VIEW_HALF_M, cy - VIEW_HALF_M, MIN_TCP_Z_M, -math.pi / 2, 0.0]),
            high=np.array([cx + VIEW_HALF_M, cy + VIEW_HALF_M, MAX_TCP_Z_M, math.pi / 2, GRIPPER_MAX_OPENING_M]),
            dtype=np.float64)

    def plan(self, action: np.ndarray, frame: RgbdFrame, filled_depth: np.ndarray) -> PlanResult:
        x, y, z, yaw, opening = (float(a) for a in action)
        return PlanResult([GraspPose(np.array([x, y, z]), wrap_half_pi(yaw), opening, 0.0)])

    def action(self, grasp: GraspPose) -> np.ndarray:
        """The action of a planner's grasp, clipped to the space."""
        a = np.array([*(float(p) for p in grasp.position), float(grasp.yaw), float(grasp.width_m)])
        return np.clip(a, self.space.low, self.space.high)


def action_kind(name: str, image_size: int = IMAGE_SIZE) -> PixelGrasps | WorldGrasps:
    """The action kind called ``name`` (``pixel`` or ``world``)."""
    if name == PIXEL:
        return PixelGrasps(image_size)
    if name == WORLD:
        return WorldGrasps(image_size)
    raise EnvError(f"unknown action {name!r}; valid actions: {', '.join(ACTIONS)}")


def no_grasp(kind: PixelGrasps | WorldGrasps) -> np.ndarray:
    """The no-grasp action of ``kind``: the lowest corner of its space with a width of 0."""
    return kind.space.low.copy()


def is_no_grasp(action: np.ndarray) -> bool:
    """True for the no-grasp action (its last component, the width, is exactly 0)."""
    return float(action[-1]) == 0.0
