"""A free-floating copy of the arm's gripper, for fast grasp trials (dataset labelling).

The floating gripper is built from the arm's own MJCF, so its hand, fingers, pads, tendon, coupling and grip
force are exactly those of the arm: the seven arm joints, their actuators and the link geoms are removed, and
``link0`` gets three slide joints (x, y, z) and a yaw hinge driven by stiff position actuators. The hand is
therefore a dynamic body (a mocap body would teleport: it has no velocity, so its friction cannot carry an
object), and a trial costs a few hundred physics steps of a tiny model.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

from robot.ik import top_down_quat
from robot.model import ARM_ACTUATORS, ARM_JOINTS, GRIPPER_ACTUATOR, GRIPPER_MAX_WIDTH_M, TCP_SITE, load_arm_spec

FLOATING_BASE = "link0"
FLOATING_JOINTS = ("float_x", "float_y", "float_z", "float_yaw")


def load_floating_gripper_spec() -> mujoco.MjSpec:
    """The arm's spec reduced to a hand on an x/y/z/yaw gantry (no arm joints, no link geoms)."""
    spec = load_arm_spec()
    for name in ARM_ACTUATORS:
        spec.delete(spec.actuator(name))
    for name in ARM_JOINTS:
        spec.delete(spec.joint(name))
    for i in range(8):
        for g in list(spec.body(f"link{i}").geoms):
            spec.delete(g)
    for key in list(spec.keys):
        spec.delete(key)
    base = spec.body(FLOATING_BASE)
    for name, axis in zip(FLOATING_JOINTS[:3], np.eye(3), strict=True):
        base.add_joint(name=name, type=mujoco.mjtJoint.mjJNT_SLIDE, axis=axis, armature=1.0, damping=50.0)
    base.add_joint(name="float_yaw", type=mujoco.mjtJoint.mjJNT_HINGE, axis=(0, 0, 1), armature=0.5, damping=5.0)
    for name, kp in zip(FLOATING_JOINTS, (2e4, 2e4, 2e4, 2e3), strict=True):
        spec.add_actuator(name=name, target=name, trntype=mujoco.mjtTrn.mjTRN_JOINT,
                          gaintype=mujoco.mjtGain.mjGAIN_FIXED, gainprm=[kp] + [0] * 9,
                          biastype=mujoco.mjtBias.mjBIAS_AFFINE, biasprm=[0, -kp, -2 * math.sqrt(kp * 3.0)] + [0] * 7)
    return spec


class FloatingGripper:
    """Drives the floating gripper of a compiled model built on :func:`load_floating_gripper_spec`.

    ``yaw`` [rad] is the world yaw of the closing direction and the approach is top-down (TCP z axis = world
    -z): the same convention as :func:`robot.ik.top_down_quat`.
    """

    def __init__(self, model: mujoco.MjModel, data: mujoco.MjData):
        self.model, self.data = model, data
        jid = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, n) for n in FLOATING_JOINTS]
        self.qadr = np.array([model.jnt_qposadr[j] for j in jid])
        self.vadr = np.array([model.jnt_dofadr[j] for j in jid])
        self.act = np.array([mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, n) for n in FLOATING_JOINTS])
        self.grip = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, GRIPPER_ACTUATOR)
        self.tcp = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, TCP_SITE)
        self.finger_qadr = [model.jnt_qposadr[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, n)]
                            for n in ("finger_joint1", "finger_joint2")]
        self.pad_geoms = {mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, n) for n in ("left_pad", "right_pad")}
        self.gripper_bodies = {
            mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, n) for n in ("hand", "left_finger", "right_finger")
        }
        # TCP in the base frame at zero gantry position.
        d = mujoco.MjData(model)
        mujoco.mj_forward(model, d)
        self._tcp_local = d.site_xpos[self.tcp].copy()
        R = d.site_xmat[self.tcp].reshape(3, 3)
        self._yaw0 = math.atan2(R[1, 1], R[0, 1])  # yaw of the closing direction (tcp y) at zero
        R_ref = np.zeros(9)
        mujoco.mju_quat2Mat(R_ref, top_down_quat(self._yaw0))
        if not np.allclose(R_ref.reshape(3, 3), R, atol=1e-6):
            raise ValueError("floating gripper's TCP is not top-down at zero: check the arm MJCF")

    def joint_targets(self, pos, yaw: float) -> np.ndarray:
        """Gantry (x, y, z, yaw) that puts the TCP at ``pos`` [m] closing along ``yaw`` [rad]."""
        th = (yaw - self._yaw0 + math.pi) % (2 * math.pi) - math.pi
        c, s = math.cos(th), math.sin(th)
        lx, ly, lz = self._tcp_local
        off = np.array([c * lx - s * ly, s * lx + c * ly, lz])
        return np.array([*(np.asarray(pos, float) - off), th])

    def joint_targets_along(self, start, delta, s: np.ndarray, yaw: float) -> np.ndarray:
        """Gantry targets (one row per ``s``) for TCP positions ``start + delta * s`` at one ``yaw``: the rows
        :meth:`joint_targets` gives for each, in one array operation."""
        q0 = self.joint_targets(np.zeros(3), yaw)
        rows = np.empty((len(s), 4))
        rows[:, :3] = (np.asarray(start, float) + np.asarray(delta, float) * np.asarray(s)[:, None]) + q0[:3]
        rows[:, 3] = q0[3]
        return rows

    def openings(self, widths_m: np.ndarray) -> np.ndarray:
        """Gripper actuator commands (a column) for a sequence of opening widths, as :meth:`set_opening` writes."""
        return np.clip(np.asarray(widths_m, float), 0.0, GRIPPER_MAX_WIDTH_M)[:, None]

    def opening(self) -> float:
        """The fingers' opening now [m]."""
        return float(sum(self.data.qpos[a] for a in self.finger_qadr))

    def teleport(self, pos, yaw: float, opening_m: float) -> None:
        """Put the gripper at a pose with the given opening, at rest (no physics step)."""
        q = self.joint_targets(pos, yaw)
        self.data.qpos[self.qadr] = q
        self.data.qvel[self.vadr] = 0.0
        self.data.ctrl[self.act] = q
        for adr in self.finger_qadr:
            self.data.qpos[adr] = opening_m / 2
        self.set_opening(opening_m)
        mujoco.mj_forward(self.model, self.data)

    def command(self, pos, yaw: float) -> None:
        """Set the gantry's position targets for a TCP pose (takes effect on the next steps)."""
        self.data.ctrl[self.act] = self.joint_targets(pos, yaw)

    def set_opening(self, width_m: float) -> None:
        self.data.ctrl[self.grip] = float(np.clip(width_m, 0.0, GRIPPER_MAX_WIDTH_M))

    def touching(self) -> set[int]:
        """Bodies (other than the gripper) in contact with both pads."""
        per_pad: dict[int, set[int]] = {g: set() for g in self.pad_geoms}
        m, d = self.model, self.data
        for i in range(d.ncon):
            c = d.contact[i]
            for a, b in ((c.geom1, c.geom2), (c.geom2, c.geom1)):
                if a in per_pad:
                    body = int(m.geom_bodyid[b])
                    if body not in self.gripper_bodies:
                        per_pad[a].add(body)
        left, right = per_pad.values()
        return left & right

    def collides(self, exclude_bodies=(), depth_m: float = 0.002) -> bool:
        """True if hand or fingers penetrate anything but ``exclude_bodies`` by more than ``depth_m``."""
        m, d = self.model, self.data
        for i in range(d.ncon):
            c = d.contact[i]
            b1, b2 = int(m.geom_bodyid[c.geom1]), int(m.geom_bodyid[c.geom2])
            if (b1 in self.gripper_bodies) != (b2 in self.gripper_bodies) and c.dist < -depth_m:
                other = b2 if b1 in self.gripper_bodies else b1
                if other not in exclude_bodies:
                    return True
        return False
