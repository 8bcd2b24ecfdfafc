"""Execute joint trajectories and gripper commands on a (full scene) MuJoCo model.

The arm's position servos get ``ctrl = q_des + (kv / kp) qd_des + (M(q) qdd_des) / kp``, which turns
MuJoCo's ``kp (ctrl - q) - kv qd`` into a PD law with velocity and inertia feed-forward,
``kp (q_des - q) + kv (qd_des - qd) + M qdd_des``, so the arm tracks a moving setpoint without the usual
``kv / kp * qd`` lag (gravity is cancelled by the bodies' ``gravcomp``).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import mujoco
import numpy as np

from robot.errors import RobotError
from robot.model import (
    ARM_ACTUATORS,
    ARM_BODIES,
    ARM_JOINTS,
    FINGER_JOINTS,
    GRIPPER_ACTUATOR,
    GRIPPER_MAX_WIDTH_M,
    PAD_GEOMS,
    READY_Q,
    TCP_SITE,
)
from robot.trajectory import JointTrajectory

GRIPPER_SPEED_M_S = 0.2
"""Rate at which the commanded opening width moves towards its target [m/s]."""

StepCallback = Callable[[mujoco.MjData], None]

# Warnings that mean the simulation state can no longer be trusted.
_BAD_WARNINGS = (
    mujoco.mjtWarning.mjWARN_BADQPOS,
    mujoco.mjtWarning.mjWARN_BADQVEL,
    mujoco.mjtWarning.mjWARN_BADQACC,
    mujoco.mjtWarning.mjWARN_BADCTRL,
    mujoco.mjtWarning.mjWARN_INERTIA,
)


@dataclass(frozen=True)
class ExecResult:
    """Outcome of :meth:`ArmController.execute`.

    Attributes:
        success: False if the simulation became unstable (non-finite state or a MuJoCo warning).
        reason: ``''`` on success, otherwise what went wrong.
        steps: Physics steps taken.
        sim_time_s: Simulated time consumed [s].
        max_tracking_err_rad: Largest joint deviation from the setpoint seen during execution [rad].
        final_q: Arm joints at the end (7,) [rad].
    """

    success: bool
    reason: str
    steps: int
    sim_time_s: float
    max_tracking_err_rad: float
    final_q: np.ndarray

    @property
    def ok(self) -> bool:
        """Alias of ``success``."""
        return self.success


def _lookup(model: mujoco.MjModel, obj: mujoco.mjtObj, names, kind: str) -> np.ndarray:
    ids = []
    for name in names:
        idx = mujoco.mj_name2id(model, obj, name)
        if idx < 0:
            have = [mujoco.mj_id2name(model, obj, i) for i in range(_count(model, obj))]
            raise RobotError(f"model has no {kind} named {name!r}; it has {have}")
        ids.append(idx)
    return np.array(ids, dtype=int)


def _count(model: mujoco.MjModel, obj: mujoco.mjtObj) -> int:
    return {
        mujoco.mjtObj.mjOBJ_JOINT: model.njnt,
        mujoco.mjtObj.mjOBJ_ACTUATOR: model.nu,
        mujoco.mjtObj.mjOBJ_GEOM: model.ngeom,
        mujoco.mjtObj.mjOBJ_SITE: model.nsite,
    }[obj]


class ArmController:
    """Drive the arm and gripper of a compiled scene model (objects with free joints are fine).

    ``sim_time_s`` accumulates the simulated time consumed by every method that steps physics.
    """

    def __init__(self, model: mujoco.MjModel, data: mujoco.MjData) -> None:
        self.model = model
        self.data = data
        J, A = mujoco.mjtObj.mjOBJ_JOINT, mujoco.mjtObj.mjOBJ_ACTUATOR
        joints = _lookup(model, J, ARM_JOINTS, "joint")
        fingers = _lookup(model, J, FINGER_JOINTS, "joint")
        self._qadr = model.jnt_qposadr[joints]
        self._vadr = model.jnt_dofadr[joints]
        self._finger_qadr = model.jnt_qposadr[fingers]
        self._finger_vadr = model.jnt_dofadr[fingers]
        self._act = _lookup(model, A, ARM_ACTUATORS, "actuator")
        self._grip = int(_lookup(model, A, (GRIPPER_ACTUATOR,), "actuator")[0])
        self._pads = _lookup(model, mujoco.mjtObj.mjOBJ_GEOM, PAD_GEOMS, "geom")
        self._tcp = int(_lookup(model, mujoco.mjtObj.mjOBJ_SITE, (TCP_SITE,), "site")[0])
        kp = model.actuator_gainprm[self._act, 0]
        kv = -model.actuator_biasprm[self._act, 2]
        self._kp = kp
        self._vel_ff = kv / kp  # [s]
        self._acc_full = np.zeros(model.nv)
        self._tau_full = np.zeros(model.nv)
        self._home_key = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_KEY, "home")
        self._grip_target = float(data.ctrl[self._grip])
        limited = bool(model.actuator_forcelimited[self._grip])
        self._grip_force_max = float(model.actuator_forcerange[self._grip, 1]) if limited else np.inf
        self._arm_bodies = {
            b for b in range(model.nbody) if mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, b) in ARM_BODIES
        }
        self.sim_time_s = 0.0

    # ------------------------------------------------------------------ state
    def reset_home(self) -> None:
        """Put arm and gripper at the ``home`` keyframe (ready pose, gripper open); objects keep their state."""
        d, m = self.data, self.model
        if self._home_key >= 0:
            key_q = m.key_qpos[self._home_key]
            key_ctrl = m.key_ctrl[self._home_key]
            d.qpos[self._qadr] = key_q[self._qadr]
            d.qpos[self._finger_qadr] = key_q[self._finger_qadr]
            d.ctrl[self._act] = key_ctrl[self._act]
            d.ctrl[self._grip] = key_ctrl[self._grip]
        else:
            d.qpos[self._qadr] = READY_Q
            d.qpos[self._finger_qadr] = GRIPPER_MAX_WIDTH_M / 2
            d.ctrl[self._act] = READY_Q
            d.ctrl[self._grip] = GRIPPER_MAX_WIDTH_M
        self._grip_target = float(d.ctrl[self._grip])
        d.qvel[self._vadr] = 0.0
        d.qvel[self._finger_vadr] = 0.0
        d.qacc_warmstart[:] = 0.0
        mujoco.mj_forward(m, d)

    def set_q(self, q: np.ndarray) -> None:
        """Teleport the arm to joints ``q`` (7,) [rad] at rest and hold it there (objects untouched)."""
        q = np.asarray(q, dtype=float).reshape(-1)
        if q.shape != (7,) or not np.all(np.isfinite(q)):
            raise RobotError(f"q must be 7 finite joint angles, got {q}")
        self.data.qpos[self._qadr] = q
        self.data.qvel[self._vadr] = 0.0
        self.data.ctrl[self._act] = q
        mujoco.mj_forward(self.model, self.data)

    def stable(self) -> bool:
        """True while the state is finite and MuJoCo has raised no bad-state warning."""
        finite = np.all(np.isfinite(self.data.qpos)) and np.all(np.isfinite(self.data.qvel))
        return bool(finite and not np.any(self._warning_counts()))

    def in_collision(self, q: np.ndarray, width_m: float = GRIPPER_MAX_WIDTH_M) -> bool:
        """Would the arm at joints ``q`` with the gripper open to ``width_m`` [m] touch anything
        (table, objects)? The simulation state is left unchanged."""
        d, m = self.data, self.model
        saved = d.qpos.copy()
        try:
            d.qpos[self._qadr] = np.asarray(q, dtype=float)
            d.qpos[self._finger_qadr] = float(np.clip(width_m, 0.0, GRIPPER_MAX_WIDTH_M)) / 2
            mujoco.mj_kinematics(m, d)
            mujoco.mj_collision(m, d)
            arm = self._arm_bodies
            hit = any(
                (m.geom_bodyid[c.geom1] in arm) != (m.geom_bodyid[c.geom2] in arm) and c.dist < 0
                for c in d.contact[: d.ncon]
            )
        finally:
            d.qpos[:] = saved
            mujoco.mj_forward(m, d)
        return bool(hit)

    def q(self) -> np.ndarray:
        """Arm joint angles (7,) [rad]."""
        return self.data.qpos[self._qadr].copy()

    def qd(self) -> np.ndarray:
        """Arm joint velocities (7,) [rad/s]."""
        return self.data.qvel[self._vadr].copy()

    def tcp_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """tcp position (3,) [m] and rotation matrix (3, 3) for the current qpos."""
        mujoco.mj_kinematics(self.model, self.data)
        return self.data.site_xpos[self._tcp].copy(), self.data.site_xmat[self._tcp].reshape(3, 3).copy()

    # ------------------------------------------------------------------ stepping
    def _warning_counts(self) -> np.ndarray:
        return np.array([self.data.warning[int(w)].number for w in _BAD_WARNINGS])

    def _step(self, on_step: StepCallback | None, warn0: np.ndarray) -> str:
        """One physics step; returns '' or why the state became unusable."""
        ctrl = self.data.ctrl[self._grip]
        max_change = GRIPPER_SPEED_M_S * self.model.opt.timestep
        self.data.ctrl[self._grip] = ctrl + np.clip(self._grip_target - ctrl, -max_change, max_change)
        mujoco.mj_step(self.model, self.data)
        self.sim_time_s += self.model.opt.timestep
        if on_step is not None:
            on_step(self.data)
        if not (np.all(np.isfinite(self.data.qpos)) and np.all(np.isfinite(self.data.qvel))):
            return "unstable: non-finite state"
        warn = self._warning_counts()
        if np.any(warn > warn0):
            names = [w.name for w, a, b in zip(_BAD_WARNINGS, warn, warn0, strict=True) if a > b]
            return f"unstable: MuJoCo warning {', '.join(names)}"
        return ""

    def _inertia_ff(self, qdd: np.ndarray) -> np.ndarray:
        """Position offset [rad] that makes each servo add the torque ``M(q) qdd`` [N m]."""
        self._acc_full[self._vadr] = qdd
        mujoco.mj_mulM(self.model, self.data, self._tau_full, self._acc_full)
        return self._tau_full[self._vadr] / self._kp

    def execute(
        self,
        traj: JointTrajectory,
        on_step: StepCallback | None = None,
        abort_err_rad: float | None = None,
    ) -> ExecResult:
        """Stream ``traj`` into the arm actuators, one physics step per ``model.opt.timestep``.

        Setpoints are held between samples when ``traj.dt`` differs from the timestep. ``on_step(data)`` is
        called after every step. Stops early (``success=False``) if the state becomes non-finite or MuJoCo
        raises a bad-state warning, or, when ``abort_err_rad`` is given, as soon as a joint lags its setpoint
        by more than that [rad] (e.g. the arm ran into something); the arm then holds where it is.

        Raises:
            RobotError: if the trajectory does not start within 0.05 rad of the current joints.
        """
        gap = float(np.max(np.abs(traj.q[0] - self.q())))
        if gap > 0.05:
            raise RobotError(f"trajectory starts {gap:.3f} rad away from the arm's joints; plan it from controller.q()")
        ts = float(self.model.opt.timestep)
        n_steps = max(1, int(np.ceil(traj.duration_s / ts - 1e-9)))
        warn0 = self._warning_counts()
        max_err = 0.0
        reason = ""
        steps = 0
        last = len(traj) - 1
        for k in range(n_steps):
            i = min(int(np.floor(k * ts / traj.dt + 1e-9)), last)
            self.data.ctrl[self._act] = traj.q[i] + self._vel_ff * traj.qd[i] + self._inertia_ff(traj.qdd[i])
            reason = self._step(on_step, warn0)
            steps = k + 1
            if reason:
                break
            j = min(int(np.floor((k + 1) * ts / traj.dt + 1e-9)), last)
            err = float(np.max(np.abs(self.data.qpos[self._qadr] - traj.q[j])))
            max_err = max(max_err, err)
            if abort_err_rad is not None and err > abort_err_rad:
                reason = f"tracking error {err:.3f} rad > {abort_err_rad} rad (blocked?)"
                self.data.ctrl[self._act] = self.data.qpos[self._qadr]
                break
        if not reason:
            self.data.ctrl[self._act] = traj.q[last]
        return ExecResult(
            success=reason == "",
            reason=reason,
            steps=steps,
            sim_time_s=steps * ts,
            max_tracking_err_rad=max_err,
            final_q=self.q(),
        )

    def settle(self, seconds: float, on_step: StepCallback | None = None) -> bool:
        """Step physics for ``seconds`` [s] holding the current commands; False if it became unstable."""
        warn0 = self._warning_counts()
        for _ in range(int(round(seconds / self.model.opt.timestep))):
            if self._step(on_step, warn0):
                return False
        return True

    def hold(self, seconds: float, on_step: StepCallback | None = None) -> bool:
        """Alias of :meth:`settle`."""
        return self.settle(seconds, on_step)

    # ------------------------------------------------------------------ gripper
    def set_gripper(self, width_m: float) -> None:
        """Set the target opening width [m], clipped to [0, GRIPPER_MAX_WIDTH_M]; the command then moves
        there at ``GRIPPER_SPEED_M_S`` while physics is stepped through this controller."""
        if not np.isfinite(width_m):
            raise RobotError(f"gripper width must be finite, got {width_m!r}")
        self._grip_target = float(np.clip(width_m, 0.0, GRIPPER_MAX_WIDTH_M))
        ctrl, width = float(self.data.ctrl[self._grip]), self.gripper_width()
        if (self._grip_target - ctrl) * (width - ctrl) > 0:  # the fingers are already past the command
            self.data.ctrl[self._grip] = width  # ramp from where they are (e.g. release a grasp at once)

    def teleport_gripper(self, width_m: float) -> None:
        """Put the fingers at opening ``width_m`` [m] at rest and command that opening (no physics step)."""
        w = float(np.clip(width_m, 0.0, GRIPPER_MAX_WIDTH_M))
        self.data.qpos[self._finger_qadr] = w / 2
        self.data.qvel[self._finger_vadr] = 0.0
        self.data.ctrl[self._grip] = w
        self._grip_target = w
        mujoco.mj_forward(self.model, self.data)

    def gripper_width(self) -> float:
        """Current opening between the pads [m]."""
        return float(np.sum(self.data.qpos[self._finger_qadr]))

    def move_gripper(self, width_m: float, max_s: float = 1.0, on_step: StepCallback | None = None) -> float:
        """Command ``width_m`` [m] and step until the fingers stop (or ``max_s`` [s]); returns the width [m]."""
        self.set_gripper(width_m)
        ts = self.model.opt.timestep
        warn0 = self._warning_counts()
        still = 0
        for _ in range(int(round(max_s / ts))):
            if self._step(on_step, warn0):
                break
            moving = float(np.max(np.abs(self.data.qvel[self._finger_vadr]))) >= 2e-3
            still = 0 if moving else still + 1
            if still >= 10 and abs(self.data.ctrl[self._grip] - self._grip_target) < 1e-9:
                break  # command arrived and the fingers stopped (on an object or at the target)
            closing = self._grip_target < self.gripper_width()
            force = -float(self.data.actuator_force[self._grip])
            if closing and still >= 10 and force >= 0.98 * self._grip_force_max:
                self.data.ctrl[self._grip] = self._grip_target  # squeezing with full force: skip the ramp
                break
        return self.gripper_width()

    def close_gripper(self, max_s: float = 1.0, on_step: StepCallback | None = None) -> float:
        """Command width 0 and step until the fingers stop (or ``max_s`` [s]); returns the width [m]."""
        return self.move_gripper(0.0, max_s, on_step)

    def open_gripper(self, max_s: float = 1.0, on_step: StepCallback | None = None) -> float:
        """Command the full opening and step until the fingers stop; returns the width [m]."""
        return self.move_gripper(GRIPPER_MAX_WIDTH_M, max_s, on_step)

    def pad_contacts(self) -> set[int]:
        """Ids of the bodies touched by both finger pads (e.g. a grasped object)."""
        d = self.data
        left_pad, right_pad = int(self._pads[0]), int(self._pads[1])
        touched: tuple[set[int], set[int]] = (set(), set())
        geom_body = self.model.geom_bodyid
        for c in d.contact[: d.ncon]:
            g1, g2 = int(c.geom1), int(c.geom2)
            for side, pad in enumerate((left_pad, right_pad)):
                if g1 == pad:
                    touched[side].add(int(geom_body[g2]))
                elif g2 == pad:
                    touched[side].add(int(geom_body[g1]))
        return touched[0] & touched[1]

    def is_holding(self, body_id: int) -> bool:
        """True when both pads touch ``body_id`` and the gripper is not fully closed."""
        return int(body_id) in self.pad_contacts() and self.gripper_width() > 1e-3
