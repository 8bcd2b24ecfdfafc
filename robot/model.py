"""The arm's MJCF and its constants (Franka Panda kinematics, limits from the public Franka docs).

Units: metres, radians, seconds.
"""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np

from robot.errors import RobotError

ASSETS_DIR = Path(__file__).resolve().parent / "assets"
ARM_XML = ASSETS_DIR / "panda.xml"

ARM_JOINTS: tuple[str, ...] = tuple(f"joint{i}" for i in range(1, 8))
ARM_ACTUATORS: tuple[str, ...] = tuple(f"actuator{i}" for i in range(1, 8))
FINGER_JOINTS: tuple[str, ...] = ("finger_joint1", "finger_joint2")
GRIPPER_ACTUATOR = "gripper"
TCP_SITE = "tcp"
PAD_GEOMS: tuple[str, ...] = ("left_pad", "right_pad")
ARM_BODIES: tuple[str, ...] = (
    *(f"link{i}" for i in range(8)),
    "hand",
    "left_finger",
    "right_finger",
)

READY_Q = np.array([0.0, -np.pi / 4, 0.0, -3 * np.pi / 4, 0.0, np.pi / 2, np.pi / 4])
"""Ready pose [rad]; the ``home`` keyframe puts the arm here with the gripper open."""

JOINT_LOWER = np.array([-2.8973, -1.7628, -2.8973, -3.0718, -2.8973, -0.0175, -2.8973])
JOINT_UPPER = np.array([2.8973, 1.7628, 2.8973, -0.0698, 2.8973, 3.7525, 2.8973])
VELOCITY_LIMITS = np.array([2.175, 2.175, 2.175, 2.175, 2.61, 2.61, 2.61])
"""Joint velocity limits [rad/s]."""
ACCELERATION_LIMITS = np.array([15.0, 7.5, 10.0, 12.5, 15.0, 20.0, 20.0])
"""Joint acceleration limits [rad/s^2]."""
JERK_LIMITS = np.array([7500.0, 3750.0, 5000.0, 6250.0, 7500.0, 10000.0, 10000.0])
"""Joint jerk limits [rad/s^3]."""

GRIPPER_MAX_WIDTH_M = 0.08
"""Maximum opening between the pads [m] (each finger slides 0 .. 0.04 m)."""
GRIPPER_FORCE_N = 70.0
"""Force limit of the gripper actuator, i.e. the force each pad presses with [N]."""


def load_arm_spec() -> mujoco.MjSpec:
    """Return a fresh, uncompiled :class:`mujoco.MjSpec` of the arm.

    Scenes add table, cameras, lights and objects to ``spec.worldbody`` and compile it. The ``home``
    keyframe keeps working after free joints are added (MuJoCo pads it with their default qpos).
    """
    if not ARM_XML.is_file():
        raise RobotError(f"arm MJCF {str(ARM_XML)!r} is missing; reinstall the package")
    return mujoco.MjSpec.from_file(str(ARM_XML))


def add_table_plane(spec: mujoco.MjSpec, table_z: float = 0.0, name: str = "table") -> mujoco.MjsGeom:
    """Add an infinite collision plane at height ``table_z`` [m] to ``spec`` (for IK models and tests)."""
    return spec.worldbody.add_geom(
        name=name,
        type=mujoco.mjtGeom.mjGEOM_PLANE,
        size=[0.0, 0.0, 0.05],
        pos=[0.0, 0.0, float(table_z)],
        rgba=[0.6, 0.6, 0.6, 1.0],
    )
