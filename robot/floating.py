"""A free-floating copy of the arm's gripper, for fast grasp trials (dataset labelling).

The floating gripper is built from the arm's own MJCF, so its hand, fingers, pads, tendon, coupling and grip
force are exactly those of the arm: the seven arm joints, their actuators and the link geoms are removed, and
``link0`` becomes a mocap body. Moving the mocap body moves the hand rigidly (kinematically), so a trial costs
a few hundred physics steps of a tiny model.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

from robot.model import ARM_ACTUATORS, ARM_JOINTS, GRIPPER_ACTUATOR, TCP_SITE, load_arm_spec

FLOATING_BASE = "link0"


def load_floating_gripper_spec() -> mujoco.MjSpec:
    """The arm's spec reduced to a mocap-driven hand with its fingers (no arm joints, no link geoms)."""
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
    spec.body(FLOATING_BASE).mocap = True
    return spec


def _pose_matrix(pos, R) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = pos
    return T


class FloatingGripper:
    """Drives the floating gripper of a compiled model built on :func:`load_floating_gripper_spec`.

    The TCP pose is set through the mocap body; ``yaw`` [rad] is the world yaw of the closing direction and
    the approach is top-down (TCP z axis = world -z), the same convention as :func:`robot.ik.top_down_quat`.
    """

    def __init__(self, model: mujoco.MjModel, data: mujoco.MjData):
        self.model, self.data = model, data
        base = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, FLOATING_BASE)
        self.mocap_id = int(model.body_mocapid[base])
        self.tcp = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, TCP_SITE)
        self.act = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, GRIPPER_ACTUATOR)
        self.pad_geoms = {
            mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, n) for n in ("left_pad", "right_pad")
        }
        self.finger_bodies = {
            mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, n) for n in ("hand", "left_finger", "right_finger")
        }
        # Fixed transform base -> TCP (no joints between them but the fingers').
        d = mujoco.MjData(model)
        d.mocap_pos[self.mocap_id] = 0.0
        d.mocap_quat[self.mocap_id] = (1, 0, 0, 0)
        mujoco.mj_forward(model, d)
        self._T_base_tcp = _pose_matrix(d.site_xpos[self.tcp], d.site_xmat[self.tcp].reshape(3, 3))
        self._T_tcp_base = np.linalg.inv(self._T_base_tcp)

    @staticmethod
    def top_down_rotation(yaw: float) -> np.ndarray:
        """TCP rotation (3x3) for a top-down grasp closing along (cos yaw, sin yaw, 0)."""
        c = np.array([math.cos(yaw), math.sin(yaw), 0.0])  # closing direction = tcp y
        z = np.array([0.0, 0.0, -1.0])  # approach = tcp z
        x = np.cross(c, z)
        return np.stack([x, c, z], axis=1)

    def set_tcp(self, pos, yaw: float) -> None:
        """Place the TCP at ``pos`` [m] with closing yaw ``yaw`` [rad] (kinematic, takes effect next step)."""
        T = _pose_matrix(np.asarray(pos, float), self.top_down_rotation(yaw)) @ self._T_tcp_base
        q = np.zeros(4)
        mujoco.mju_mat2Quat(q, T[:3, :3].reshape(9))
        self.data.mocap_pos[self.mocap_id] = T[:3, 3]
        self.data.mocap_quat[self.mocap_id] = q

    def tcp_pos(self) -> np.ndarray:
        return self.data.site_xpos[self.tcp].copy()

    def set_opening(self, width_m: float) -> None:
        self.data.ctrl[self.act] = float(np.clip(width_m, 0.0, 0.08))

    def touching(self) -> set[int]:
        """Bodies (other than the gripper) in contact with both pads."""
        per_pad: dict[int, set[int]] = {g: set() for g in self.pad_geoms}
        m, d = self.model, self.data
        for i in range(d.ncon):
            c = d.contact[i]
            for a, b in ((c.geom1, c.geom2), (c.geom2, c.geom1)):
                if a in per_pad:
                    body = int(m.geom_bodyid[b])
                    if body not in self.finger_bodies:
                        per_pad[a].add(body)
        sets = list(per_pad.values())
        return sets[0] & sets[1]

    def gripper_collides(self, exclude_bodies=()) -> bool:
        """True if hand or fingers (not the pads' target) penetrate anything, e.g. the table or a neighbour."""
        m, d = self.model, self.data
        for i in range(d.ncon):
            c = d.contact[i]
            b1, b2 = int(m.geom_bodyid[c.geom1]), int(m.geom_bodyid[c.geom2])
            if (b1 in self.finger_bodies) != (b2 in self.finger_bodies) and c.dist < -0.002:
                other = b2 if b1 in self.finger_bodies else b1
                if other not in exclude_bodies:
                    return True
        return False
