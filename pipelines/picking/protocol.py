"""The grasp protocol: one definition of a top-down grasp, shared by the closed loop and the dataset's trials.

A grasp approaches from ``PRE_GRASP_HEIGHT_M`` above its TCP position (the arm; the floating gripper of the
grasp trials starts its descent ``TRIAL_DESCENT_M`` above, which is all its 0.15 s descent needs), closes,
lifts ``LIFT_HEIGHT_M`` and counts as a success when the object rose at least ``LIFT_SUCCESS_M`` and is held
between the pads (:func:`lift_verdict`, the one rule of the loop and the trials). Openings are the object's width
plus ``FINGER_CLEARANCE_M`` on each side, at most the gripper's stroke; objects wider than ``MAX_OBJECT_WIDTH_M``
across the grasp are not attempted.

Every way an attempt or a trial can fail is one :class:`Failure`.
"""

from __future__ import annotations

from enum import Enum

from robot.model import GRIPPER_MAX_WIDTH_M
from scenes.objects import MAX_GRASP_WIDTH
from scenes.scene import TABLE_TOP_Z

PRE_GRASP_HEIGHT_M = 0.12  # [m] the arm approaches from this far above the grasp
TRIAL_DESCENT_M = 0.06  # [m] the floating gripper of a grasp trial descends from this far above the grasp
LIFT_HEIGHT_M = 0.15  # [m] lift above the grasp
LIFT_SUCCESS_M = 0.10  # [m] the object must rise at least this much to count as grasped
GRIPPER_MAX_OPENING_M = GRIPPER_MAX_WIDTH_M  # [m] the gripper's full stroke (0.08)
FINGER_CLEARANCE_M = 0.012  # [m] extra opening beyond the object on each side (total margin: twice this)
MAX_OBJECT_WIDTH_M = MAX_GRASP_WIDTH  # [m] widest object width a grasp may close on (stroke minus margin)
WIDEN_STEP_M = 0.015  # [m] an opening that would put the open fingers into the object is widened by this first
# [m] how far the TCP (the pads' centre) goes below the object's top. The pads are 20 mm tall (± 10 mm about the
# TCP), so at 12 mm their upper edge is 2 mm below the top: a part whose material is all near its top (a bracket's
# raised plate, a rim) is between them. At the former 22 mm they spanned 12-32 mm below the top and closed under such
# plates on nothing (issue 25, round 6: README "The grasp depth").
GRASP_DEPTH_M = 0.012
MIN_TCP_Z_M = TABLE_TOP_Z + 0.014  # [m] the TCP never lower: the pads reach 1 cm below it, IK keeps 3 mm


class Failure(str, Enum):
    """Why an attempt (closed loop) or a trial (dataset) failed. Compares equal to its value (a ``str``)."""

    UNREACHABLE = "unreachable"  # no IK solution for pre-grasp, grasp or lift
    COLLISION = "collision"  # the open fingers would hit something at the grasp
    MISSED = "missed"  # nothing between the pads after the lift (closed on nothing, or it fell out)
    SLIPPED = "slipped"  # held between the pads, but the object did not rise enough
    WRONG_OBJECT = "wrong-object"  # the pads hold another object than the target (trials)
    UNSTABLE = "unstable"  # the simulation diverged (NaN state) or a trajectory could not be executed

    def __str__(self) -> str:
        return self.value

    def __format__(self, spec: str) -> str:
        return format(self.value, spec)


def lift_verdict(held: bool, rise_m: float, success_rise_m: float = LIFT_SUCCESS_M) -> Failure | str:
    """The verdict on a grasp after its lift and hold, one rule for the closed loop and the dataset's trials:
    ``''`` (success) when the object is held between both pads and rose at least ``success_rise_m`` [m];
    :attr:`Failure.SLIPPED` when it is held but rose less; :attr:`Failure.MISSED` when nothing is between the pads
    (whether the pads closed on air or the object fell out during the lift: the loop's
    :data:`~pipelines.picking.execute.MISS_CAUSES` tell these apart)."""
    if not held:
        return Failure.MISSED
    return "" if rise_m >= success_rise_m else Failure.SLIPPED


def opening_for(width_m: float) -> float:
    """Opening [m] to command for an object ``width_m`` wide across the grasp."""
    return min(float(width_m) + 2 * FINGER_CLEARANCE_M, GRIPPER_MAX_OPENING_M)


def openings_to_try(width_m: float) -> list[float]:
    """Openings [m] to try for a planned grasp, narrowest first: as planned, ``WIDEN_STEP_M`` wider, fully open."""
    w = float(width_m)
    return sorted({w, min(w + WIDEN_STEP_M, GRIPPER_MAX_OPENING_M), GRIPPER_MAX_OPENING_M})


def tcp_height_for(top_z: float) -> float:
    """Fingertip height [m] for an object whose top at the grasp is at ``top_z`` [m]."""
    return max(top_z - GRASP_DEPTH_M, MIN_TCP_Z_M)
