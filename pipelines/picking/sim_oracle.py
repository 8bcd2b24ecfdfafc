"""The ``sim-oracle`` planner: the ceiling of this arm, gripper and physics.

For each candidate grasp (the oracle's from the true object poses, then the network's) it executes the grasp
in a copy of the current world, with the closed loop's own executor and protocol, and returns the first one
that lifts its object, alone. MuJoCo is deterministic, so the real attempt then
does exactly what the look-ahead did: a failure left over is one no candidate could avoid. When no candidate
lifts anything it returns no grasp, and the round stops. The real world is never touched.
"""

from __future__ import annotations

import numpy as np

from pipelines.picking.errors import PickingError
from pipelines.picking.planners import OraclePlanner, PlanResult, RanetPlanner
from scenes.camera import RgbdFrame
from scenes.scene import Scene

LOOKAHEAD_FAILED = "fails in look-ahead"


class SimOraclePlanner:
    """Privileged look-ahead over the oracle's and the network's candidates (see the module docstring)."""

    name = "sim-oracle"

    def __init__(self, checkpoint=None, max_lookahead: int = 12, network: bool = True, runtime: str | None = None):
        self.oracle = OraclePlanner()
        self.network = RanetPlanner(checkpoint, runtime=runtime) if network else None
        self.max_lookahead = max_lookahead  # executed look-aheads per observation, at most
        self.executor = None  # the round's GraspExecutor, set by bind()
        self.lookaheads = 0  # executed look-aheads so far (all observations)

    def bind(self, executor) -> None:
        """Called by the round: the executor whose world the look-ahead copies."""
        self.executor = executor

    def plan(self, frame: RgbdFrame, scene: Scene, rng: np.random.Generator) -> PlanResult:
        if self.executor is None:
            raise PickingError("the sim-oracle planner looks ahead in a round's world: run it inside a Round")
        own = self.oracle.plan(frame, scene, rng)
        net = self.network.plan(frame, scene, rng) if self.network is not None else PlanResult([])
        candidates = own.grasps + net.grasps
        rejected = {k: own.rejected.get(k, 0) + net.rejected.get(k, 0) for k in {**own.rejected, **net.rejected}}
        q_obs = self.executor.arm.q()
        executed = 0
        for i, mo in self.executor.motions(candidates, q_obs, prefer_narrow=True):
            executed += 1
            self.lookaheads += 1
            if self.executor.shadow().execute(mo).success:
                # Only this grasp: the round executes exactly what the look-ahead did.
                return PlanResult([candidates[i]], net.maps, rejected, verified=True)
            rejected[LOOKAHEAD_FAILED] = rejected.get(LOOKAHEAD_FAILED, 0) + 1
            if executed >= self.max_lookahead:
                break
        return PlanResult([], net.maps, rejected, verified=True)
