"""Inverse kinematics of the tcp site with mink, on an arm-only model (plus a table plane).

The IK model is built from ``panda.xml`` alone, so no object free joints ever enter the problem. The hand,
fingers and wrist links are kept above the table by a mink :class:`~mink.CollisionAvoidanceLimit` and every
returned solution is checked again for geoms closer than ``table_margin_m`` to the table.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mink
import mujoco
import numpy as np

from robot.errors import RobotError
from robot.model import (
    ARM_JOINTS,
    FINGER_JOINTS,
    JOINT_LOWER,
    JOINT_UPPER,
    READY_Q,
    TCP_SITE,
    add_table_plane,
    load_arm_spec,
)

# Bodies whose collision geoms are kept ``table_margin_m`` above the table during IK and checked afterwards
# (the shoulder links cannot reach the table in the workspace).
_TABLE_GUARDED_BODIES = ("link5", "link6", "link7", "hand", "left_finger", "right_finger")
_COLLISION_GROUP = 3


@dataclass(frozen=True)
class IKResult:
    """Outcome of one IK solve.

    Attributes:
        q: Arm joint angles (7,) [rad]; the best configuration found even when unsuccessful.
        success: True when the tcp is within tolerance of the target and nothing touches the table.
        pos_err_m: Remaining tcp position error [m].
        rot_err_rad: Remaining tcp orientation error [rad].
        iterations: Number of differential-IK iterations used.
        reason: ``''`` on success, otherwise why (e.g. ``'unreachable: residual 12.3 mm, 4.0 deg'``).
    """

    q: np.ndarray
    success: bool
    pos_err_m: float
    rot_err_rad: float
    iterations: int
    reason: str = ""


def top_down_quat(yaw_rad: float) -> np.ndarray:
    """Quaternion (w, x, y, z) of a top-down tcp pose.

    The tcp z axis (approach) points along world -z and the tcp y axis (the fingers' closing direction)
    along the world direction (cos yaw, sin yaw, 0); tcp x = y × z = (-sin yaw, cos yaw, 0).
    ``yaw_rad`` and ``yaw_rad + pi`` describe the same grasp (see :meth:`IKSolver.best_yaw`).
    """
    c, s = math.cos(yaw_rad), math.sin(yaw_rad)
    mat = np.array([[-s, c, 0.0], [c, s, 0.0], [0.0, 0.0, -1.0]])
    quat = np.empty(4)
    mujoco.mju_mat2Quat(quat, mat.ravel())
    return quat


def _wrap(angle: float) -> float:
    return (angle + math.pi) % (2.0 * math.pi) - math.pi


def _rotation_angle(mat_a: np.ndarray, mat_b: np.ndarray) -> float:
    cos = (np.trace(mat_a.T @ mat_b) - 1.0) / 2.0
    return float(math.acos(min(1.0, max(-1.0, cos))))


def _slerp(qa: np.ndarray, qb: np.ndarray, alpha: float) -> np.ndarray:
    """Spherical interpolation of unit quaternions (w, x, y, z), the shorter way round."""
    dot = float(np.dot(qa, qb))
    if dot < 0.0:
        qb, dot = -qb, -dot
    if dot > 0.9995:
        q = qa + alpha * (qb - qa)
        return q / np.linalg.norm(q)
    theta = math.acos(dot)
    return (math.sin((1 - alpha) * theta) * qa + math.sin(alpha * theta) * qb) / math.sin(theta)


class IKSolver:
    """Position + orientation IK for the ``tcp`` site.

    Args:
        table_z: Height of the table top [m].
        table_margin_m: Minimum clearance between hand/finger geoms and the table [m].
        pos_tol_m: Success tolerance on the position error [m].
        rot_tol_rad: Success tolerance on the orientation error [rad].
        max_iters: Iteration cap per solve.
        posture_cost: Weight of the posture (regularisation) task towards ``q_init``; it is dropped for the
            final iterations so that it does not bias the solution.
        max_step_rad: Largest joint change per iteration [rad].
    """

    def __init__(
        self,
        table_z: float = 0.0,
        *,
        table_margin_m: float = 0.003,
        pos_tol_m: float = 1e-3,
        rot_tol_rad: float = math.radians(0.5),
        max_iters: int = 150,
        posture_cost: float = 1e-2,
        max_step_rad: float = 0.5,
        solver: str = "daqp",
    ) -> None:
        if max_iters < 1:
            raise RobotError(f"max_iters must be >= 1, got {max_iters}")
        self.table_z = float(table_z)
        self.table_margin_m = float(table_margin_m)
        self.pos_tol_m = float(pos_tol_m)
        self.rot_tol_rad = float(rot_tol_rad)
        self.max_iters = int(max_iters)
        self.solver = solver

        spec = load_arm_spec()
        for eq in list(spec.equalities):
            spec.delete(eq)  # the finger coupling only costs time here
        add_table_plane(spec, self.table_z, name="ik_table")
        self.model = spec.compile()
        if any(self.model.jnt_type == mujoco.mjtJoint.mjJNT_FREE):
            raise RobotError("the IK model must not contain free joints")
        self._qadr = np.array([self.model.joint(j).qposadr[0] for j in ARM_JOINTS])
        self._finger_qadr = np.array([self.model.joint(j).qposadr[0] for j in FINGER_JOINTS])
        self._tcp_id = self.model.site(TCP_SITE).id
        self._table_id = self.model.geom("ik_table").id
        guarded_bodies = {self.model.body(b).id for b in _TABLE_GUARDED_BODIES}
        self._guarded = [
            g
            for g in range(self.model.ngeom)
            if self.model.geom_bodyid[g] in guarded_bodies and self.model.geom_group[g] == _COLLISION_GROUP
        ]

        self.configuration = mink.Configuration(self.model)
        self._q_full = self.model.qpos0.copy()
        self._q_full[self._finger_qadr] = 0.04  # open fingers: the widest footprint
        self.frame_task = mink.FrameTask(TCP_SITE, "site", position_cost=1.0, orientation_cost=1.0, lm_damping=1e-3)
        self.posture_task = mink.PostureTask(self.model, cost=posture_cost)
        self.limits = [
            mink.ConfigurationLimit(self.model, min_distance_from_limits=0.01),
            mink.VelocityLimit(self.model, {j: max_step_rad for j in ARM_JOINTS}),
            mink.CollisionAvoidanceLimit(
                self.model,
                [(self._guarded, [self._table_id])],
                minimum_distance_from_collisions=self.table_margin_m,
                collision_detection_distance=0.05,
            ),
        ]
        self.limits_no_collision = self.limits[:2]

    # ------------------------------------------------------------------ helpers
    def fk(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """tcp position (3,) [m] and rotation matrix (3, 3) at arm joints ``q`` [rad]."""
        full = self._q_full.copy()
        full[self._qadr] = q
        self.configuration.update(full)
        data = self.configuration.data
        return data.site_xpos[self._tcp_id].copy(), data.site_xmat[self._tcp_id].reshape(3, 3).copy()

    def _table_clearance(self) -> float:
        """Smallest signed distance [m] from a guarded geom to the table at the current configuration."""
        data = self.configuration.data
        fromto = np.empty(6)
        return min(mujoco.mj_geomDistance(self.model, data, g, self._table_id, 1.0, fromto) for g in self._guarded)

    def best_yaw(self, yaw_rad: float, target_pos: np.ndarray, q_ref: np.ndarray | None = None) -> float:
        """Of ``yaw_rad`` and ``yaw_rad + pi`` (the same parallel-jaw grasp), the one needing the least
        joint-7 motion from ``q_ref`` while keeping joint 7 inside its limits. Returned in (-pi, pi]."""
        q_ref = READY_Q if q_ref is None else np.asarray(q_ref, dtype=float)
        return self._yaw_candidates(yaw_rad, np.asarray(target_pos, dtype=float), q_ref)[0][0]

    def _yaw_candidates(self, yaw_rad: float, target_pos: np.ndarray, q_ref: np.ndarray) -> list[tuple[float, float]]:
        """[(yaw, predicted q7)] best first. Joint 7 turns the tcp about its z axis (world -z for a
        top-down pose), so yaw changes by -dq7; turning the base to the target's azimuth adds to it."""
        pos, rot = self.fk(q_ref)
        yaw_ref = math.atan2(rot[1, 1], rot[0, 1])
        azimuth_change = _wrap(math.atan2(target_pos[1], target_pos[0]) - math.atan2(pos[1], pos[0]))
        lo, hi = JOINT_LOWER[6] + 0.15, JOINT_UPPER[6] - 0.15
        scored = []
        for cand in (_wrap(yaw_rad), _wrap(yaw_rad + math.pi)):
            dq7 = -_wrap(cand - yaw_ref - azimuth_change)
            q7 = q_ref[6] + dq7
            penalty = 0.0 if lo <= q7 <= hi else 10.0
            scored.append((penalty + abs(dq7), cand, q7))
        scored.sort()
        return [(cand, q7) for _, cand, q7 in scored]

    # ------------------------------------------------------------------ solving
    def solve(
        self,
        target_pos: np.ndarray,
        target_quat_wxyz: np.ndarray,
        q_init: np.ndarray | None = None,
    ) -> IKResult:
        """Arm joints placing the tcp at ``target_pos`` [m] with orientation ``target_quat_wxyz``.

        ``q_init`` (7,) [rad] warm-starts the solve and is the posture the regulariser pulls towards;
        defaults to :data:`robot.model.READY_Q`.
        """
        target_pos = np.asarray(target_pos, dtype=float).reshape(-1)
        quat = np.asarray(target_quat_wxyz, dtype=float).reshape(-1)
        if target_pos.shape != (3,) or quat.shape != (4,):
            raise RobotError(
                f"target_pos must have shape (3,) and target_quat_wxyz (4,), got {target_pos.shape} and {quat.shape}"
            )
        norm = np.linalg.norm(quat)
        if not np.all(np.isfinite(quat)) or norm < 1e-9 or not np.all(np.isfinite(target_pos)):
            raise RobotError(f"invalid target pose: pos={target_pos}, quat={quat}")
        quat = quat / norm
        q0 = READY_Q.copy() if q_init is None else np.asarray(q_init, dtype=float).reshape(-1).copy()
        if q0.shape != (7,):
            raise RobotError(f"q_init must have shape (7,), got {q0.shape}")
        q0 = np.clip(q0, JOINT_LOWER + 0.011, JOINT_UPPER - 0.011)

        target_mat = np.empty(9)
        mujoco.mju_quat2Mat(target_mat, quat)
        target_mat = target_mat.reshape(3, 3)
        self.frame_task.set_target(mink.SE3(wxyz_xyz=np.concatenate([quat, target_pos])))

        # Differential IK is local: if the warm start fails, retry from seeds turned towards the target
        # (base to its azimuth, wrist to its yaw); keep the best answer.
        best: IKResult | None = None
        total_iters = 0
        for seed in (q0, self._aligned_seed(q0, target_pos, target_mat), None):
            if seed is None:
                seed = self._aligned_seed(READY_Q, target_pos, target_mat)
            result = self._solve_from(seed, target_pos, target_mat)
            total_iters += result.iterations
            if best is None or (result.success, -result.pos_err_m) > (best.success, -best.pos_err_m):
                best = result
            if result.success:
                break
        assert best is not None
        return IKResult(
            q=best.q,
            success=best.success,
            pos_err_m=best.pos_err_m,
            rot_err_rad=best.rot_err_rad,
            iterations=total_iters,
            reason=best.reason,
        )

    def _aligned_seed(self, q_ref: np.ndarray, target_pos: np.ndarray, target_mat: np.ndarray) -> np.ndarray:
        """``q_ref`` with joint 1 turned to the target's azimuth and joint 7 to its closing-axis yaw."""
        pos, rot = self.fk(q_ref)
        seed = q_ref.copy()
        dazimuth = _wrap(math.atan2(target_pos[1], target_pos[0]) - math.atan2(pos[1], pos[0]))
        seed[0] = q_ref[0] + dazimuth
        dyaw = _wrap(math.atan2(target_mat[1, 1], target_mat[0, 1]) - math.atan2(rot[1, 1], rot[0, 1]) - dazimuth)
        options = [q_ref[6] - dyaw + k * 2 * math.pi for k in (-1, 0, 1)]
        inside = [q for q in options if JOINT_LOWER[6] < q < JOINT_UPPER[6]] or options
        seed[6] = min(inside, key=lambda q: abs(q - q_ref[6]))
        return np.clip(seed, JOINT_LOWER + 0.011, JOINT_UPPER - 0.011)

    def _solve_from(self, q0: np.ndarray, target_pos: np.ndarray, target_mat: np.ndarray) -> IKResult:
        """One differential-IK run from ``q0`` towards the target already set on the frame task."""

        full = self._q_full.copy()
        full[self._qadr] = q0
        self.configuration.update(full)
        self.posture_task.set_target(full)
        data = self.configuration.data

        tasks = [self.frame_task, self.posture_task]
        pos_err = rot_err = math.inf
        iterations = 0
        failure = ""
        for iterations in range(1, self.max_iters + 1):  # noqa: B007 (used after the loop)
            pos_err = float(np.linalg.norm(data.site_xpos[self._tcp_id] - target_pos))
            rot_err = _rotation_angle(data.site_xmat[self._tcp_id].reshape(3, 3), target_mat)
            if pos_err <= 0.05 * self.pos_tol_m and rot_err <= 0.05 * self.rot_tol_rad:
                break  # converge well inside the tolerance; it costs one or two iterations
            if len(tasks) == 2 and pos_err < 0.01 and rot_err < math.radians(3.0):
                tasks = [self.frame_task]  # close: refine without the posture bias
            try:
                vel = mink.solve_ik(self.configuration, tasks, 1.0, self.solver, damping=1e-9, limits=self.limits)
            except mink.NoSolutionFound:
                try:  # e.g. already in contact with the table: drop the collision limit once
                    vel = mink.solve_ik(
                        self.configuration, tasks, 1.0, self.solver, 1e-9, limits=self.limits_no_collision
                    )
                except mink.NoSolutionFound as exc:
                    failure = f"no QP solution: {exc}"
                    break
            self.configuration.integrate_inplace(vel, 1.0)
            if float(np.max(np.abs(vel))) < 1e-7:
                break  # stalled
        else:
            pos_err = float(np.linalg.norm(data.site_xpos[self._tcp_id] - target_pos))
            rot_err = _rotation_angle(data.site_xmat[self._tcp_id].reshape(3, 3), target_mat)

        q = self.configuration.q[self._qadr].copy()
        within = pos_err <= self.pos_tol_m and rot_err <= self.rot_tol_rad
        clearance = self._table_clearance()
        if failure:
            reason = failure
        elif not within:
            reason = f"unreachable: residual {pos_err * 1e3:.1f} mm, {math.degrees(rot_err):.2f} deg"
        elif clearance < self.table_margin_m - 1e-4:
            reason = f"collision: hand {clearance * 1e3:.1f} mm from the table"
        elif np.any(q < JOINT_LOWER - 1e-6) or np.any(q > JOINT_UPPER + 1e-6):
            reason = "joint limits violated"
        else:
            reason = ""
        return IKResult(
            q=q,
            success=reason == "",
            pos_err_m=pos_err,
            rot_err_rad=rot_err,
            iterations=iterations,
            reason=reason,
        )

    def line_path(self, q_start: np.ndarray, q_end: np.ndarray, step_m: float = 0.01) -> np.ndarray | None:
        """Joint knots (K, 7) [rad] whose tcp poses lie on the straight line from the tcp at ``q_start`` to the
        tcp at ``q_end``, at most ``step_m`` [m] apart (orientation slerped), for
        :func:`robot.trajectory.plan_path_trajectory`; ``None`` if a knot has no IK solution.

        Knot k is solved from the joint-space blend of the two ends (also the posture it is pulled towards), so
        the knots stay on the branch of both ends and vary smoothly; the ends are ``q_start`` and ``q_end``.
        """
        if not (np.isfinite(step_m) and step_m > 0.0):
            raise RobotError(f"step_m must be a positive number of metres, got {step_m!r}")
        qa = np.asarray(q_start, dtype=float).reshape(-1)
        qb = np.asarray(q_end, dtype=float).reshape(-1)
        if qa.shape != (7,) or qb.shape != (7,):
            raise RobotError(f"q_start and q_end must have shape (7,), got {qa.shape} and {qb.shape}")
        pa, ra = self.fk(qa)
        pb, rb = self.fk(qb)
        n = max(1, int(math.ceil(float(np.linalg.norm(pb - pa)) / step_m - 1e-9)))
        quat_a, quat_b = np.empty(4), np.empty(4)
        mujoco.mju_mat2Quat(quat_a, ra.ravel())
        mujoco.mju_mat2Quat(quat_b, rb.ravel())
        knots = [qa.copy()]
        for k in range(1, n):
            alpha = k / n
            result = self.solve(pa + alpha * (pb - pa), _slerp(quat_a, quat_b, alpha), (1 - alpha) * qa + alpha * qb)
            if not result.success:
                return None
            knots.append(result.q)
        knots.append(qb.copy())
        return np.array(knots)

    def solve_top_down(
        self, target_pos: np.ndarray, yaw_rad: float, q_init: np.ndarray | None = None
    ) -> tuple[IKResult, float]:
        """Top-down grasp pose at ``target_pos`` [m], fingers closing along world yaw ``yaw_rad``.

        Tries the pi-equivalent yaw needing the least joint-7 motion first (warm-started with the predicted
        joint 7), then the other one. Returns the result and the yaw actually used [rad].
        """
        q_ref = READY_Q.copy() if q_init is None else np.asarray(q_init, dtype=float).reshape(-1).copy()
        if q_ref.shape != (7,):
            raise RobotError(f"q_init must have shape (7,), got {q_ref.shape}")
        target_pos = np.asarray(target_pos, dtype=float)
        first: tuple[IKResult, float] | None = None
        for yaw, q7 in self._yaw_candidates(float(yaw_rad), target_pos, q_ref):
            start = q_ref.copy()
            start[6] = np.clip(q7, JOINT_LOWER[6] + 0.05, JOINT_UPPER[6] - 0.05)
            result = self.solve(target_pos, top_down_quat(yaw), start)
            if result.success:
                return result, yaw
            if first is None:
                first = (result, yaw)
        assert first is not None
        return first
