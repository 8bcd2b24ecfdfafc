"""The look-ahead ceilings: ``sim-oracle`` (the ceiling of this arm, gripper and physics) and ``ranet-lookahead``
(the ceiling of the network's own candidates).

Each executes candidate grasps in a copy of the current world, with the closed loop's own executor and protocol
(:meth:`GraspExecutor.shadow`), and returns the first one that lifts its object, alone. MuJoCo is deterministic,
so the real attempt then does exactly what the look-ahead did: a failure left over is one no candidate could
avoid. When no candidate lifts anything it returns no grasp, and the round stops. The real world is never
touched. ``sim-oracle`` tries the oracle's candidates (from the true object poses), then the network's, those
needing no full opening first; ``ranet-lookahead`` tries the network's candidates, all of them, in the order the
round tries them for ``ranet``. So the gap network -> ``ranet-lookahead`` is the network's ranking, and
``ranet-lookahead`` -> ``sim-oracle`` its candidates. Both are privileged: they read the simulator.

Both are called with a :class:`~pipelines.picking.information.SimulatorWorld`: the round's Scene and its
:class:`~pipelines.picking.execute.GraspExecutor`, whose world the look-ahead copies (the
:class:`~pipelines.picking.round.Round` passes its own at every call, so one planner serves many rounds).
"""

from __future__ import annotations

import numpy as np

from pipelines.picking.errors import PickingError
from pipelines.picking.information import SimulatorWorld, network_frame, planner_view
from pipelines.picking.planners.base import PlanResult
from pipelines.picking.planners.oracle import OraclePlanner
from pipelines.picking.planners.ranet import RanetPlanner
from scenes.camera import RgbdFrame

LOOKAHEAD_FAILED = "fails in look-ahead"


def require_world(world) -> SimulatorWorld:
    """``world``, or the error of a look-ahead planner that was given no world to copy."""
    if not isinstance(world, SimulatorWorld):
        raise PickingError("the look-ahead planners run in a round's world: run them inside a Round "
                           f"(plan needs a SimulatorWorld, got {type(world).__name__})")
    return world


def first_that_lifts(executor, candidates, maps, rejected: dict, prefer_narrow: bool,
                     max_lookahead: int | None) -> tuple[PlanResult, int]:
    """Execute ``candidates`` (their executable motions, in order) in copies of ``executor``'s world until one
    lifts: that one alone as a verified plan, and the number of look-aheads executed."""
    rejected = dict(rejected)
    executed = 0
    for i, mo in executor.motions(candidates, executor.arm.q(), prefer_narrow=prefer_narrow):
        executed += 1
        if executor.shadow().execute(mo).success:
            # Only this grasp: the round executes exactly what the look-ahead did.
            return PlanResult([candidates[i]], maps, rejected, verified=True), executed
        rejected[LOOKAHEAD_FAILED] = rejected.get(LOOKAHEAD_FAILED, 0) + 1
        if max_lookahead is not None and executed >= max_lookahead:
            break
    return PlanResult([], maps, rejected, verified=True), executed


def _merged(*plans: PlanResult) -> dict[str, int]:
    out: dict[str, int] = {}
    for p in plans:
        for k, n in p.rejected.items():
            out[k] = out.get(k, 0) + n
    return out


class SimOraclePlanner:
    """Privileged look-ahead over the oracle's and the network's candidates (see the module docstring)."""

    name = "sim-oracle"
    privileged = True

    def __init__(self, checkpoint=None, max_lookahead: int = 12, network: bool = True, runtime: str | None = None):
        self.oracle = OraclePlanner()
        self.network = RanetPlanner(checkpoint, runtime=runtime) if network else None
        self.max_lookahead = max_lookahead  # executed look-aheads per observation, at most
        self.lookaheads = 0  # executed look-aheads so far (all observations)

    def plan(self, frame: RgbdFrame, world: SimulatorWorld, rng: np.random.Generator) -> PlanResult:
        executor = require_world(world).executor
        own = self.oracle.plan(frame, world, rng)
        net = PlanResult([])
        if self.network is not None:  # the network gets what a network planner may know, nothing more
            net = self.network.plan(network_frame(frame), planner_view(executor.arm.q()), rng)
        plan, n = first_that_lifts(executor, own.grasps + net.grasps, net.maps, _merged(own, net), True,
                                   self.max_lookahead)
        self.lookaheads += n
        return plan


class RanetLookaheadPlanner:
    """Privileged look-ahead over the network's own candidates, all of them, in their order (the module docstring)."""

    name = "ranet-lookahead"
    privileged = True

    def __init__(self, checkpoint=None, runtime: str | None = None, max_lookahead: int | None = None,
                 network: RanetPlanner | None = None):
        self.network = network if network is not None else RanetPlanner(checkpoint, runtime=runtime)
        self.max_lookahead = max_lookahead  # executed look-aheads per observation, at most (None: every candidate)
        self.lookaheads = 0  # executed look-aheads so far (all observations)

    def plan(self, frame: RgbdFrame, world: SimulatorWorld, rng: np.random.Generator) -> PlanResult:
        executor = require_world(world).executor
        net = self.network.plan(network_frame(frame), planner_view(executor.arm.q()), rng)
        plan, n = first_that_lifts(executor, net.grasps, net.maps, net.rejected, False, self.max_lookahead)
        self.lookaheads += n
        return plan
