"""robot: the arm of the grasping demo.

MJCF with Franka Panda kinematics and a parallel-jaw gripper (:mod:`robot.model`), IK with mink
(:mod:`robot.ik`), jerk-limited joint trajectories with ruckig (:mod:`robot.trajectory`) and the controller
that executes them in MuJoCo (:mod:`robot.controller`), and the Franka Panda's visual meshes for pictures
(:mod:`robot.visual`, optional extra ``panda-meshes``). Knows nothing about networks.
"""

from robot.controller import GRIPPER_SPEED_M_S, ArmController, ExecResult
from robot.errors import RobotError
from robot.ik import IKResult, IKSolver, top_down_quat
from robot.model import (
    ACCELERATION_LIMITS,
    ARM_ACTUATORS,
    ARM_BODIES,
    ARM_JOINTS,
    ARM_XML,
    FINGER_JOINTS,
    GRIPPER_ACTUATOR,
    GRIPPER_FORCE_N,
    GRIPPER_MAX_WIDTH_M,
    JERK_LIMITS,
    JOINT_LOWER,
    JOINT_UPPER,
    PAD_GEOMS,
    READY_Q,
    TCP_SITE,
    VELOCITY_LIMITS,
    add_table_plane,
    load_arm_spec,
)
from robot.trajectory import JointTrajectory, plan_joint_trajectory, plan_path_trajectory
from robot.visual import (
    DisplayTwin,
    add_panda_meshes,
    compile_with_panda_meshes,
    has_panda_meshes,
    panda_meshes_available,
)

__all__ = [
    "ACCELERATION_LIMITS",
    "ARM_ACTUATORS",
    "ARM_BODIES",
    "ARM_JOINTS",
    "ARM_XML",
    "ArmController",
    "DisplayTwin",
    "ExecResult",
    "FINGER_JOINTS",
    "GRIPPER_ACTUATOR",
    "GRIPPER_FORCE_N",
    "GRIPPER_MAX_WIDTH_M",
    "GRIPPER_SPEED_M_S",
    "IKResult",
    "IKSolver",
    "JERK_LIMITS",
    "JOINT_LOWER",
    "JOINT_UPPER",
    "JointTrajectory",
    "PAD_GEOMS",
    "READY_Q",
    "RobotError",
    "TCP_SITE",
    "VELOCITY_LIMITS",
    "add_panda_meshes",
    "add_table_plane",
    "compile_with_panda_meshes",
    "has_panda_meshes",
    "load_arm_spec",
    "panda_meshes_available",
    "plan_joint_trajectory",
    "plan_path_trajectory",
    "top_down_quat",
]
