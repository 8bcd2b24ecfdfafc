"""Executing one top-down grasp with the arm, and judging it, on a scene's MuJoCo data.

:class:`GraspExecutor` finds the joint targets of a grasp (IK for pre-grasp, grasp and lift; an opening that
does not put the open fingers into anything) and runs it (open, approach, descend, close, lift, hold), then
says whether an object is held and rose by the protocol's ``LIFT_SUCCESS_M``. The descent from the pre-grasp
and the lift move the tcp on a straight vertical line (:meth:`robot.ik.IKSolver.line_path`), the motion the
observed collision check sweeps and the dataset's trials make. The closed loop runs it on the
real world; the ``sim-oracle`` planner runs it on a :meth:`GraspExecutor.shadow` copy to look ahead, which
MuJoCo's determinism makes an exact preview of what the real execution will do.

Which candidates collide is decided by a check passed in: by default the simulator's (the arm posed at the grasp
in MuJoCo); the closed loop passes the observed one (:mod:`pipelines.picking.observed_collision`) for network
planners. Whatever a check let through, physics decides; the contacts of the hand and fingers before the close
are recorded (:class:`~pipelines.picking.contacts.GripperContacts`) and explain a failure as a collision.
"""

from __future__ import annotations

import copy
import dataclasses
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from pipelines.picking.contacts import APPROACH, CLOSE, GripperContacts
from pipelines.picking.memory import REPEATED
from pipelines.picking.planners import GraspPose
from pipelines.picking.protocol import (
    GRIPPER_MAX_OPENING_M,
    LIFT_HEIGHT_M,
    PRE_GRASP_HEIGHT_M,
    Failure,
    lift_verdict,
    openings_to_try,
)
from robot.ik import top_down_quat
from scenes.scene import Scene, SceneObject

# Why a grasp that closed failed (harness-side diagnosis from the simulator's state; planners never see it).
# collision-on-approach: the hand or a finger touched an object before the close; collision-with-table: the table
# (or another fixed part of the scene) and no object.
MISS_CAUSES = ("collision-on-approach", "collision-with-table", "off-object", "pushed-by-approach",
               "pushed-by-closing", "below-fingertips", "slipped-in-lift", "closed-on-nothing")
MOVED_M = 0.008  # [m] an object moved by more than this (in x, y) was pushed
OFF_OBJECT_M = 0.015  # [m] a grasp centre this far (in x, y) from every surface point of every object is off-object
PAD_REACH_M = 0.01  # [m] the pads reach this far below the TCP

LINE_STEP_M = 0.01  # [m] knot spacing of the straight descent and lift (planned tcp within 0.1 mm of the line)
GRIPPER_PREOPEN_S = 0.5  # [s] at most, to open the gripper to the planned width before the approach
HOLD_S = 0.3  # [s] held in the air before the grasp is judged


@dataclass(frozen=True)
class Motion:
    """A grasp with the joint targets that execute it and the opening actually commanded."""

    grasp: GraspPose
    q_pre: np.ndarray
    q_grasp: np.ndarray
    q_lift: np.ndarray


@dataclass(frozen=True)
class Outcome:
    """What an executed grasp did."""

    success: bool
    reason: Failure | str  # '' on success
    held: SceneObject | None  # the object between the pads after the lift, if any
    rise_m: float = 0.0  # [m] how far the held object rose
    diagnosis: str = ""  # for a grasp that closed and failed: one of MISS_CAUSES
    touched: SceneObject | None = None  # the first object the hand or a finger touched, if any
    target: SceneObject | None = None  # the object nearest (x, y) to the grasp centre when it started

    def attributed(self) -> tuple[SceneObject | None, str]:
        """The object the attempt is counted for and why: ``held``, else ``touched``, else ``nearest``."""
        if self.held is not None:
            return self.held, "held"
        if self.touched is not None:
            return self.touched, "touched"
        return self.target, "nearest" if self.target is not None else ""


BIN_DROP_HEIGHT_M = 0.22  # [m] the TCP above the table when an object is released over the bin
BIN_SETTLE_S = 0.5  # [s] for the released object to fall and come to rest


def new_timings() -> dict:
    return {"render": 0.0, "inference": 0.0, "ik": 0.0, "plan": 0.0, "sim": 0.0}


# A collision check: (grasp, q_grasp [rad], opening [m]) -> True when the gripper there would hit something.
Collides = Callable[[GraspPose, np.ndarray, float], bool]


class GraspExecutor:
    """Plans and executes grasps on ``scene`` with ``arm`` (an ArmController on the scene's data) and ``ik``."""

    def __init__(self, scene: Scene, arm, ik, speed_fraction: float = 0.6,
                 on_step: Callable[[object], None] | None = None):
        self.scene, self.arm, self.ik = scene, arm, ik
        self.speed_fraction = speed_fraction
        self.on_step = on_step
        self.contacts = GripperContacts(scene.model, [o.body_id for o in scene.objects])
        self._watch = False  # record the gripper's contacts at every step (while a grasp executes)

    def shadow(self) -> GraspExecutor:
        """An executor on a copy of the current world (MjData and object bookkeeping); the original is untouched."""
        import mujoco

        m = self.scene.model
        d = mujoco.MjData(m)
        mujoco.mj_copyData(d, m, self.scene.data)
        scene = dataclasses.replace(self.scene, data=d, objects=[dataclasses.replace(o) for o in self.scene.objects])
        arm = copy.copy(self.arm)
        arm.data = d
        return GraspExecutor(scene, arm, self.ik, self.speed_fraction)

    # -- planning ----------------------------------------------------------------------------------------
    def ik_motion(self, g: GraspPose, q_obs: np.ndarray, t: dict | None = None):
        """The pre-grasp, grasp and lift joints of ``g`` (IK from ``q_obs``), or None if one has no solution."""
        t0 = time.perf_counter()
        pre, yaw = self.ik.solve_top_down(g.position + [0, 0, PRE_GRASP_HEIGHT_M], g.yaw, q_init=q_obs)
        quat = top_down_quat(yaw)
        grasp = self.ik.solve(g.position, quat, q_init=pre.q) if pre.success else pre
        lift = self.ik.solve(g.position + [0, 0, LIFT_HEIGHT_M], quat, q_init=grasp.q) if grasp.success else grasp
        if t is not None:
            t["ik"] += time.perf_counter() - t0
        return (pre.q, grasp.q, lift.q) if (pre.success and grasp.success and lift.success) else None

    def simulator_collides(self, g: GraspPose, q_grasp: np.ndarray, opening_m: float) -> bool:
        """The simulator's check: the arm at ``q_grasp`` open to ``opening_m`` touches the table or an object."""
        return self.arm.in_collision(q_grasp, opening_m)

    def _opening(self, g: GraspPose, q_grasp: np.ndarray, full: bool, collides: Collides) -> float | None:
        """The narrowest opening whose open fingers touch nothing at the grasp: the planned one or a little wider
        (``full=False``), or only the gripper's full stroke (``full=True``)."""
        widths = openings_to_try(g.width_m)
        widths = [w for w in widths if (w >= GRIPPER_MAX_OPENING_M) == full] or ([] if not full else widths[-1:])
        return next((w for w in widths if not collides(g, q_grasp, w)), None)

    def motions(self, candidates: list[GraspPose], q_obs: np.ndarray, t: dict | None = None,
                rejected: dict | None = None, skip: Callable[[GraspPose], bool] | None = None,
                prefer_narrow: bool = False, collides: Collides | None = None):
        """Executable motions of ``candidates`` as (index, Motion), in the planner's order, each with the
        narrowest free opening (planned, ``WIDEN_STEP_M`` more, or fully open). ``prefer_narrow`` yields first
        every candidate whose planned opening (or a little more) is free, then those that only fit fully open
        (the sim-oracle's look-ahead order; for the network's candidates it costs grasp success: a lower-ranked
        candidate at a narrow opening is worse than the best one fully open, measured on 200 ``single`` rounds).
        ``rejected`` counts why the others were dropped; ``skip(g)`` drops a candidate before any IK; ``collides``
        is the collision check (default: :meth:`simulator_collides`)."""
        rejected = rejected if rejected is not None else {}
        collides = collides or self.simulator_collides

        def reject(reason: str) -> None:
            rejected[reason] = rejected.get(reason, 0) + 1

        wide = []
        for i, g in enumerate(candidates):
            if skip is not None and skip(g):
                reject(REPEATED)
                continue
            qs = self.ik_motion(g, q_obs, t)
            if qs is None:
                reject(Failure.UNREACHABLE.value)
                continue
            opening = self._opening(g, qs[1], False, collides)
            if opening is None:
                if prefer_narrow:
                    wide.append((i, g, qs))
                    continue
                opening = self._opening(g, qs[1], True, collides)
                if opening is None:
                    reject(Failure.COLLISION.value)
                    continue
            yield i, Motion(dataclasses.replace(g, width_m=opening), *qs)
        for i, g, qs in wide:
            opening = self._opening(g, qs[1], True, collides)
            if opening is None:
                reject(Failure.COLLISION.value)
                continue
            yield i, Motion(dataclasses.replace(g, width_m=opening), *qs)

    # -- execution ---------------------------------------------------------------------------------------
    def _step(self, data) -> None:
        if self._watch:
            self.contacts.record(data)
        if self.on_step is not None:
            self.on_step(data)

    def _move(self, q_target, t: dict) -> bool:
        from robot.trajectory import plan_joint_trajectory

        t0 = time.perf_counter()
        traj = plan_joint_trajectory(self.arm.q(), np.asarray(q_target), speed_fraction=self.speed_fraction,
                                     dt=self.scene.model.opt.timestep)
        t["plan"] += time.perf_counter() - t0
        return self._run(traj, t)

    def _run(self, traj, t: dict) -> bool:
        """Execute a planned trajectory under the controller, accounting its sim and wall time."""
        t0 = time.perf_counter()
        res = self.arm.execute(traj, on_step=self._step)
        t["sim"] += time.perf_counter() - t0
        return bool(res.ok)

    def move_straight(self, q_target, t: dict) -> bool:
        """Move the tcp along the straight line to its pose at ``q_target`` (the vertical descent and lift that
        the observed collision check sweeps and the dataset's floating gripper makes); a joint-space move if a
        knot of the line has no IK solution."""
        from robot.trajectory import plan_path_trajectory

        t0 = time.perf_counter()
        knots = self.ik.line_path(self.arm.q(), np.asarray(q_target), LINE_STEP_M)
        t["ik"] += time.perf_counter() - t0
        if knots is None:
            return self._move(q_target, t)
        t0 = time.perf_counter()
        traj = plan_path_trajectory(knots, speed_fraction=self.speed_fraction, dt=self.scene.model.opt.timestep)
        t["plan"] += time.perf_counter() - t0
        return self._run(traj, t)

    def gripper(self, fn, t: dict, *args):
        """Run a controller method that steps physics, accounting its sim and wall time."""
        t0 = time.perf_counter()
        out = fn(*args, on_step=self._step)
        t["sim"] += time.perf_counter() - t0
        return out

    def execute(self, mo: Motion, t: dict | None = None) -> Outcome:
        """Open, approach, descend, close, lift, hold; then judge. The gripper is left closed in the air."""
        t = t if t is not None else new_timings()
        data = self.scene.data
        target, gap = self._target(mo.grasp)
        xy0 = data.xpos[target.body_id][:2].copy() if target is not None else None
        contacts = self.contacts
        contacts.reset()
        self._watch = True
        try:
            self.gripper(self.arm.move_gripper, t, mo.grasp.width_m, GRIPPER_PREOPEN_S)
            ok = self._move(mo.q_pre, t)
            ok = ok and self.move_straight(mo.q_grasp, t)
            contacts.phase = CLOSE
            heights = {o.body_name: float(data.xpos[o.body_id][2]) for o in self.scene.objects}
            xy1 = data.xpos[target.body_id][:2].copy() if target is not None else None
            held_closed = False
            if ok:
                self.gripper(self.arm.close_gripper, t)
                held_closed = target is not None and target.body_id in self.arm.pad_contacts()
                xy2 = data.xpos[target.body_id][:2].copy() if target is not None else None
                ok = self.move_straight(mo.q_lift, t)
            if ok:
                self.gripper(self.arm.hold, t, HOLD_S)
        finally:
            self._watch = False
        first = contacts.first_object()
        touched = self.scene.object_by_body(first) if first is not None else None
        if not ok or not self.arm.stable():
            return Outcome(False, Failure.UNSTABLE, None, touched=touched, target=target)
        held = self.held_object()  # any object: the protocol counts whatever the grasp lifted (VGN/GIGA)
        rise = 0.0 if held is None else float(data.xpos[held.body_id][2]) - heights[held.body_name]
        verdict = lift_verdict(held is not None, rise)
        if not verdict:
            return Outcome(True, "", held, rise, touched=touched, target=target)
        if contacts.objects[APPROACH]:
            cause = "collision-on-approach"
        elif contacts.fixed[APPROACH]:
            cause = "collision-with-table"
        elif target is None or gap > OFF_OBJECT_M:
            cause = "off-object"
        elif np.linalg.norm(xy1 - xy0) > MOVED_M:
            cause = "pushed-by-approach"
        elif held_closed:
            cause = "slipped-in-lift"
        elif np.linalg.norm(xy2 - xy1) > MOVED_M:
            cause = "pushed-by-closing"
        elif self._top_z(target, mo.grasp) < float(mo.grasp.position[2]) - PAD_REACH_M:
            cause = "below-fingertips"
        else:
            cause = "closed-on-nothing"
        return Outcome(False, verdict, held, rise, cause, touched, target)

    def _target(self, g: GraspPose) -> tuple[SceneObject | None, float]:
        """The object on the table nearest (in x, y) to the grasp centre, and that distance [m]."""
        best, best_d = None, float("inf")
        for o in self.scene.remaining():
            p, R = self.scene.object_pose(o)
            pts = np.asarray(o.spec.points_local) @ R.T + p
            dist = float(np.min(np.linalg.norm(pts[:, :2] - np.asarray(g.position[:2]), axis=1)))
            if dist < best_d:
                best, best_d = o, dist
        return best, best_d

    def _top_z(self, o: SceneObject, g: GraspPose) -> float:
        """Height [m] of the object's highest surface point within 1 cm (x, y) of the grasp centre."""
        p, R = self.scene.object_pose(o)
        pts = np.asarray(o.spec.points_local) @ R.T + p
        near = np.linalg.norm(pts[:, :2] - np.asarray(g.position[:2]), axis=1) < 0.01
        return float(pts[near, 2].max()) if near.any() else float(pts[:, 2].max())

    def held_object(self) -> SceneObject | None:
        for body in self.arm.pad_contacts():
            obj = self.scene.object_by_body(body)
            if obj is not None and not obj.removed:
                return obj
        return None

    def place_in_bin(self, t: dict) -> bool:
        """Carry what the gripper holds to :data:`BIN_DROP_HEIGHT_M` above the bin, open and let it fall; False
        if the bin cannot be reached (the object is then released where it is)."""
        from scenes.scene import BIN_CENTER, TABLE_TOP_Z

        t0 = time.perf_counter()
        above = np.array([BIN_CENTER[0], BIN_CENTER[1], TABLE_TOP_Z + BIN_DROP_HEIGHT_M])
        sol, _ = self.ik.solve_top_down(above, 0.0, q_init=self.arm.q())
        t["ik"] += time.perf_counter() - t0
        ok = bool(sol.success) and self._move(sol.q, t)
        self.gripper(self.arm.open_gripper, t)
        self.gripper(self.arm.hold, t, BIN_SETTLE_S)
        return ok

    def release_and_return(self, q_obs: np.ndarray, t: dict) -> None:
        """Open the gripper and go back to the observation pose."""
        self.gripper(self.arm.open_gripper, t)
        self._move(q_obs, t)
