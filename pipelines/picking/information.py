"""What a planner may know, enforced where the round calls it (``docs/protocol.md``, "What a planner may know").

A **network planner** (``ranet``, ``ranet-raw``, ``naive`` and every planner of your own that does not declare
``privileged = True``) is called as ``plan(frame, view, rng)`` with the RGB-D frame (its intrinsics ``K`` and pose
``T_world_cam``; no segmentation) and a :class:`PlannerView`: the table plane, the workspace and the arm's own
joints, copied into plain numbers. It holds no reference to the simulator, so no object pose, object geometry or
contact can be reached through it. Its candidates are checked for collisions against the observed depth
(:mod:`pipelines.picking.observed_collision`) unless the round asks for the simulator's check
(``--collision-check simulator``, for comparison with the earlier figures).

A **privileged planner** (class attribute ``privileged = True``: ``oracle``, ``sim-oracle``, ``ranet-lookahead``,
the :data:`~pipelines.picking.planners.CEILINGS`) is called with a :class:`SimulatorWorld`: the
:class:`~scenes.scene.Scene` itself and the round's :class:`~pipelines.picking.execute.GraspExecutor` (whose world
the look-ahead ceilings copy), passed explicitly at every call; its candidates are checked in the simulator and
every table labels its figures as a ceiling.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from pipelines.picking.errors import PickingError
from pipelines.picking.protocol import GRIPPER_MAX_OPENING_M
from scenes.camera import RgbdFrame
from scenes.scene import TABLE_TOP_Z, WORKSPACE_CENTER, WORKSPACE_SIZE

OBSERVED = "observed"  # the gripper against the depth image's points and the table plane
SIMULATOR = "simulator"  # MuJoCo's contacts of the arm posed at the grasp (every object, seen or not)
COLLISION_CHECKS = (OBSERVED, SIMULATOR)


@dataclass(frozen=True)
class SimulatorWorld:
    """Everything a privileged planner gets besides the frame: the simulated world and the round's executor."""

    scene: object  # scenes.scene.Scene: true object poses, geometry, MjData
    executor: object  # pipelines.picking.execute.GraspExecutor on that world (GraspExecutor.shadow copies it)


@dataclass(frozen=True)
class PlannerView:
    """Everything a network planner gets besides the frame: plain numbers, no reference to the simulator."""

    table_z_m: float  # [m] height of the table plane (z up)
    workspace_center_m: tuple[float, float]  # [m] (x, y) of the square workspace's centre
    workspace_size_m: float  # [m] side of the square workspace
    arm_q_rad: tuple[float, ...]  # [rad] the arm's 7 joints at the observation
    gripper_max_opening_m: float  # [m] the gripper's stroke
    outcomes: tuple[bool, ...] = ()  # whether each of this round's earlier attempts held (what a robot sees too)


def planner_view(arm_q_rad, outcomes=()) -> PlannerView:
    """The view of a network planner for an observation taken with the arm at ``arm_q_rad``, after the round's
    attempts with ``outcomes`` (held or not, in order)."""
    return PlannerView(float(TABLE_TOP_Z), (float(WORKSPACE_CENTER[0]), float(WORKSPACE_CENTER[1])),
                       float(WORKSPACE_SIZE), tuple(float(q) for q in np.asarray(arm_q_rad).ravel()),
                       float(GRIPPER_MAX_OPENING_M), tuple(bool(o) for o in outcomes))


def network_frame(frame: RgbdFrame) -> RgbdFrame:
    """``frame`` as a network planner may see it: RGB, depth, intrinsics and pose, no segmentation (object ids)."""
    return frame if frame.segmentation is None else dataclasses.replace(frame, segmentation=None)


def is_privileged(planner) -> bool:
    """True for a planner that declares ``privileged = True`` (it reads the simulator: a ceiling)."""
    return getattr(planner, "privileged", False) is True


def collision_rule(requested: str | None, planner) -> str:
    """The collision check the round applies to ``planner``'s candidates: ``requested`` (``--collision-check``),
    by default ``observed`` for a network planner; always ``simulator`` for a privileged one."""
    if requested is not None and requested not in COLLISION_CHECKS:
        raise PickingError(f"unknown --collision-check {requested!r}; valid: {', '.join(COLLISION_CHECKS)}")
    if is_privileged(planner):
        if requested == OBSERVED:
            raise PickingError(f"--collision-check observed: {getattr(planner, 'name', planner)!r} is a privileged "
                               "planner (a ceiling) and checks collisions in the simulator; leave the flag out")
        return SIMULATOR
    return requested or OBSERVED
