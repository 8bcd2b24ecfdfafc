"""The closed loop: one round (observe, plan, IK, trajectories, execute, verify), its options, the planners,
the grasp protocol and the simulated grasp trials that label the dataset with that same protocol.

    from pipelines.picking import RoundConfig, run_round
    result = run_round(RoundConfig(scene="clutter", planner="oracle", seed=3))
"""

from pipelines.picking.config import DEFAULT_PLANNER, RoundConfig, log_file_name
from pipelines.picking.errors import PickingError
from pipelines.picking.execute import MISS_CAUSES, GraspExecutor, Motion, Outcome
from pipelines.picking.information import (
    COLLISION_CHECKS,
    PlannerView,
    SimulatorWorld,
    is_privileged,
    planner_view,
)
from pipelines.picking.memory import FailedGrasp
from pipelines.picking.observed_collision import ObservedCollision, gripper_boxes
from pipelines.picking.planners import (
    CEILINGS,
    PLANNERS,
    GraspPose,
    NaivePlanner,
    OraclePlanner,
    Planner,
    PlanResult,
    RanetLookaheadPlanner,
    RanetPlanner,
    SimOraclePlanner,
    check_planner_name,
    fill_depth_or_raise,
    make_planner,
    refine_grasp,
)
from pipelines.picking.protocol import Failure
from pipelines.picking.round import OBSERVE_Q, Attempt, NoGrasp, Round, RoundResult, run_round

__all__ = ["CEILINGS", "COLLISION_CHECKS", "DEFAULT_PLANNER", "MISS_CAUSES", "OBSERVE_Q", "ObservedCollision",
           "PLANNERS", "PlannerView", "RanetLookaheadPlanner", "SimulatorWorld", "gripper_boxes", "is_privileged",
           "planner_view",
           "Attempt", "Failure", "GraspPose", "NaivePlanner", "NoGrasp", "OraclePlanner", "PickingError",
           "PlanResult", "Planner", "RanetPlanner", "Round", "RoundConfig", "RoundResult", "SimOraclePlanner",
           "GraspExecutor", "Motion", "Outcome", "FailedGrasp", "check_planner_name", "fill_depth_or_raise",
           "log_file_name", "make_planner", "refine_grasp", "run_round"]
