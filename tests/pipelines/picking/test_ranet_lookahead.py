"""``ranet-lookahead``, the ceiling of the network's own candidates: it tries them in the network's order in copies
of the world and executes the first that lifts (a real round: MuJoCo, the shipped RANET, IK, trajectories)."""

import mujoco
import numpy as np
import pytest

from pipelines.picking import (
    CEILINGS,
    PickingError,
    RanetLookaheadPlanner,
    Round,
    RoundConfig,
    SimulatorWorld,
    planner_view,
)
from pipelines.picking.information import network_frame


def _state(rnd: Round) -> np.ndarray:
    m, d = rnd.scene.model, rnd.scene.data
    out = np.empty(mujoco.mj_stateSize(m, mujoco.mjtState.mjSTATE_INTEGRATION))
    mujoco.mj_getState(m, d, out, mujoco.mjtState.mjSTATE_INTEGRATION)
    return out


def _check_one_observation(rnd: Round) -> None:
    """The look-ahead's plan for the current world: the world untouched; its grasp the first of the network's own
    candidates, in the network's order, that lifts in a copy of the world (every executable one before it fails
    there, and the look-ahead executed exactly those and it)."""
    planner = rnd.planner
    before, n0 = _state(rnd), planner.lookaheads
    frame = rnd.observe()
    plan = planner.plan(frame, SimulatorWorld(rnd.scene, rnd.executor), rnd.rng)
    np.testing.assert_array_equal(_state(rnd), before)  # bit for bit: the look-ahead ran on copies
    [chosen] = plan.grasps
    assert plan.verified
    own = planner.network.plan(network_frame(frame), planner_view(rnd.arm.q()), rnd.rng).grasps
    k = next(i for i, g in enumerate(own) if np.array_equal(g.position, chosen.position)
             and (g.yaw, g.width_m) == (chosen.yaw, chosen.width_m))
    tried = [(i, mo) for i, mo in rnd.executor.motions(own, rnd.arm.q()) if i <= k]
    assert tried[-1][0] == k and planner.lookaheads - n0 == len(tried)
    assert not any(rnd.executor.shadow().execute(mo).success for _, mo in tried[:-1])


def test_ranet_lookahead_executes_the_first_of_the_networks_candidates_that_lifts():
    rnd = Round(RoundConfig(scene="pile", planner="ranet-lookahead", seed=1))
    try:
        planner = rnd.planner
        assert isinstance(planner, RanetLookaheadPlanner)
        assert planner.name in CEILINGS and rnd.privileged and rnd.collision_check == "simulator"
        attempts = []
        while rnd.scene.remaining():  # every observation of the round (one of them needs two look-aheads today)
            _check_one_observation(rnd)
            att = rnd.attempt(len(attempts))
            attempts.append(att)
            assert att.success and att.attribution == "held"  # the real attempt did what the look-ahead did
    finally:
        rnd.close()
    assert len(attempts) == len(rnd.scene.objects)


def test_ranet_lookahead_without_a_round_is_a_clear_error():
    with pytest.raises(PickingError, match="inside a Round"):
        RanetLookaheadPlanner().plan(None, None, None)


def test_one_lookahead_planner_serves_every_round_of_a_batch(tmp_path):
    from pipelines.batch import EvaluateConfig, evaluate

    # evaluate builds a process's planner once and passes it to every round: each call brings its own world
    s = evaluate(EvaluateConfig(out=str(tmp_path), round=RoundConfig(scene="single", planner="ranet-lookahead",
                                                                      seed=20), rounds=2, workers=1))
    assert s["errors"] == 0 and s["attempts"] >= 2 and s["successes"] == s["attempts"]
