"""The closed loop: one round (observe, plan, IK, trajectories, execute, verify), its options, the planners,
the grasp protocol and the simulated grasp trials that label the dataset with that same protocol.

    from pipelines.picking import RoundConfig, run_round
    result = run_round(RoundConfig(scene="clutter", planner="oracle", seed=3))
"""

from pipelines.picking.config import DEFAULT_PLANNER, RoundConfig, log_file_name
from pipelines.picking.errors import PickingError
from pipelines.picking.execute import GraspExecutor, Motion, Outcome
from pipelines.picking.memory import FailedGrasp
from pipelines.picking.planners import (
    PLANNERS,
    GraspPose,
    NaivePlanner,
    OraclePlanner,
    PlanMaps,
    PlanResult,
    RanetPlanner,
    check_planner_name,
    fill_depth_or_raise,
    make_planner,
    refine_grasp,
)
from pipelines.picking.protocol import Failure
from pipelines.picking.round import OBSERVE_Q, Attempt, NoGrasp, Round, RoundResult, run_round
from pipelines.picking.sim_oracle import SimOraclePlanner

__all__ = ["DEFAULT_PLANNER", "OBSERVE_Q", "PLANNERS", "Attempt", "Failure", "GraspPose", "NaivePlanner", "NoGrasp",
           "OraclePlanner", "PickingError", "PlanMaps", "PlanResult", "RanetPlanner", "Round", "RoundConfig",
           "RoundResult", "SimOraclePlanner", "GraspExecutor", "Motion", "Outcome", "FailedGrasp",
           "check_planner_name", "fill_depth_or_raise", "log_file_name", "make_planner",
           "refine_grasp", "run_round"]
