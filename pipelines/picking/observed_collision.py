"""Collision checking from the observation, as a robot without the simulator's ground truth must do it.

The gripper's collision boxes (the hand, both fingers with their pads, read from the robot's own MJCF in the tcp
frame) are placed at a top-down grasp with the fingers at the planned opening and swept up to the pre-grasp
(``PRE_GRASP_HEIGHT_M``: the approach descends vertically). A candidate collides when a point of the depth image
(deprojected with the frame's own ``K`` and ``T_world_cam``, at its own resolution) lies inside that volume, or
when a box reaches below the table plane. Points within ``TABLE_BAND_M`` of the table are the table itself (the
plane is checked instead); the heights are the 3 x 3 median of the image, so that the sensor's noise does not
raise the table into the fingers. Pixels without depth are unknown and so is what the camera cannot see (under an
overhang, behind a tall object): both count as free, as in graspnet-baseline's model-free collision detector, and
physics decides what they hide (``collision-on-approach`` in the miss diagnosis).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

from pipelines.picking.errors import PickingError
from pipelines.picking.planners import GraspPose
from pipelines.picking.protocol import PRE_GRASP_HEIGHT_M
from scenes.camera import RgbdFrame, deproject_image, world_height_image
from scenes.scene import TABLE_TOP_Z

GRIPPER_BODIES = ("hand", "left_finger", "right_finger")  # bodies of the arm's MJCF whose boxes are checked
TABLE_BAND_M = 0.005  # [m] observed points this close above the table plane are the table
MEDIAN_PX = 3  # [px] side of the median window over the height image


@dataclass(frozen=True)
class GripperBox:
    """One collision box of the gripper in the tcp frame (x across the jaws, y the closing direction, z the
    approach, pointing down out of the hand)."""

    name: str
    centre_m: np.ndarray  # (3,) [m] with the fingers closed (opening 0)
    half_m: np.ndarray  # (3,) [m] half sizes along the tcp axes
    opens: float  # the box moves by opens * opening / 2 along tcp y as the gripper opens (+1, -1; 0: the hand)


def gripper_boxes(model=None) -> tuple[GripperBox, ...]:
    """The collision boxes of :data:`GRIPPER_BODIES` in the tcp frame, from ``model`` (default: the arm's MJCF)."""
    if model is None:
        return _arm_boxes()
    import mujoco

    from robot.model import TCP_SITE

    d = mujoco.MjData(model)
    mujoco.mj_kinematics(model, d)  # qpos0: the fingers closed
    tcp = model.site(TCP_SITE).id
    p_tcp, R_tcp = d.site_xpos[tcp].copy(), d.site_xmat[tcp].reshape(3, 3).copy()
    out = []
    for g in range(model.ngeom):
        body = int(model.geom_bodyid[g])
        if model.body(body).name not in GRIPPER_BODIES or not (model.geom_contype[g] or model.geom_conaffinity[g]):
            continue
        if model.geom_type[g] != mujoco.mjtGeom.mjGEOM_BOX:
            raise PickingError(f"gripper geom {model.geom(g).name!r} is not a box; the observed check needs boxes")
        R = R_tcp.T @ d.geom_xmat[g].reshape(3, 3)
        opens = 0.0
        if model.body_jntnum[body] == 1:
            axis = R_tcp.T @ d.xmat[body].reshape(3, 3) @ model.jnt_axis[model.body_jntadr[body]]
            if abs(abs(axis[1]) - 1.0) > 1e-6:
                raise PickingError(f"finger {model.body(body).name!r} does not slide along the tcp's y axis")
            opens = float(np.sign(axis[1]))
        out.append(GripperBox(model.geom(g).name or f"geom{g}", R_tcp.T @ (d.geom_xpos[g] - p_tcp),
                              np.abs(R) @ model.geom_size[g], opens))
    if not out:
        raise PickingError(f"the model has no collision geoms on {', '.join(GRIPPER_BODIES)}")
    return tuple(out)


@functools.lru_cache(maxsize=1)
def _arm_boxes() -> tuple[GripperBox, ...]:
    from robot.model import load_arm_spec

    return gripper_boxes(load_arm_spec().compile())


def median_filter(img: np.ndarray, size: int = MEDIAN_PX) -> np.ndarray:
    """``size`` x ``size`` median of a 2-D image (edges repeated)."""
    r = size // 2
    pad = np.pad(img, r, mode="edge")
    win = np.lib.stride_tricks.sliding_window_view(pad, (size, size)).reshape(*img.shape, size * size)
    return np.partition(win, size * size // 2, axis=-1)[..., size * size // 2]


class ObservedCollision:
    """The gripper against one frame's points and the table plane (see the module docstring).

    ``collides(grasp, q_grasp, opening_m)`` has the signature of the simulator's check (``q_grasp`` is not used:
    the grasp is top-down at ``grasp.position`` and ``grasp.yaw``; the gripper is symmetric under yaw + pi).
    """

    def __init__(self, frame: RgbdFrame, boxes: tuple[GripperBox, ...] | None = None, table_z_m: float = TABLE_TOP_Z,
                 approach_m: float = PRE_GRASP_HEIGHT_M):
        self.boxes = boxes if boxes is not None else gripper_boxes()
        self.table_z_m, self.approach_m = float(table_z_m), float(approach_m)
        depth = np.asarray(frame.depth, dtype=np.float64)
        valid = np.isfinite(depth) & (depth > 0)
        depth = np.where(valid, depth, 0.0)
        z = median_filter(np.where(valid, world_height_image(depth, frame.K, frame.T_world_cam), -np.inf))
        keep = valid & (z > self.table_z_m + TABLE_BAND_M)
        self.xy = deproject_image(depth, frame.K, frame.T_world_cam)[keep][:, :2]  # (N, 2) [m]
        self.z = z[keep]  # (N,) [m]
        self.reach_m = max(float(np.hypot(abs(b.centre_m[0]) + b.half_m[0], abs(b.centre_m[1]) + b.half_m[1]))
                           for b in self.boxes)  # [m] at opening 0; the fingers' travel is added per check

    def collides(self, g: GraspPose, q_grasp=None, opening_m: float | None = None) -> bool:
        """True if the gripper at ``g`` open to ``opening_m`` (default ``g.width_m``), or on its way down from the
        pre-grasp, reaches a seen point or below the table plane."""
        w = float(g.width_m if opening_m is None else opening_m)
        p = np.asarray(g.position, dtype=np.float64)
        for b in self.boxes:  # the lowest point of every box (at the grasp) against the table plane
            if p[2] - (b.centre_m[2] + b.half_m[2]) < self.table_z_m:
                return True
        rel = self.xy - p[:2]
        near = np.einsum("ij,ij->i", rel, rel) < (self.reach_m + w / 2) ** 2
        if not near.any():
            return False
        rel, z = rel[near], self.z[near]
        c, s = math.cos(g.yaw), math.sin(g.yaw)
        across = rel @ np.array([-s, c])  # tcp x
        along = rel @ np.array([c, s])  # tcp y, the closing direction
        for b in self.boxes:
            cx, cy, cz = b.centre_m[0], b.centre_m[1] + b.opens * w / 2, b.centre_m[2]
            bottom = p[2] - (cz + b.half_m[2])  # at the grasp (tcp z points down)
            top = p[2] + self.approach_m - (cz - b.half_m[2])  # at the pre-grasp
            if np.any((np.abs(across - cx) < b.half_m[0]) & (np.abs(along - cy) < b.half_m[1])
                      & (z > bottom) & (z < top)):
                return True
        return False
