"""The closed loop at the field's protocol: the sim-oracle's look-ahead, the memory of failed grasps, depth
noise, the diagnosis of misses (small real scenes, real MuJoCo, real IK and trajectories)."""

import dataclasses

import mujoco
import numpy as np
import pytest

from pipelines.picking import (
    FailedGrasp,
    GraspPose,
    PickingError,
    PlanResult,
    Round,
    RoundConfig,
    SimOraclePlanner,
    SimulatorWorld,
)
from pipelines.picking.memory import REPEATED
from scenes import GAUSSIAN_SIGMA_M


def _full_state(rnd: Round) -> np.ndarray:
    m, d = rnd.scene.model, rnd.scene.data
    sig = mujoco.mjtState.mjSTATE_INTEGRATION
    out = np.empty(mujoco.mj_stateSize(m, sig))
    mujoco.mj_getState(m, d, out, sig)
    return out


def test_sim_oracle_leaves_the_real_world_untouched_and_the_real_grasp_does_what_it_foresaw():
    planner = SimOraclePlanner(network=False)
    rnd = Round(RoundConfig(scene="clutter", objects=2, planner="oracle", seed=4), planner=planner)
    try:
        before = _full_state(rnd)
        removed = [o.removed for o in rnd.scene.objects]
        frame = rnd.observe()
        plan = planner.plan(frame, SimulatorWorld(rnd.scene, rnd.executor), rnd.rng)
        assert planner.lookaheads >= 1 and plan.verified and len(plan.grasps) == 1
        np.testing.assert_array_equal(_full_state(rnd), before)  # bit for bit: the look-ahead ran on a copy
        assert [o.removed for o in rnd.scene.objects] == removed
        res = rnd.run()
    finally:
        rnd.close()
    assert res.attempts and all(a.success for a in res.attempts) and res.stop_reason == "table clear"


def test_sim_oracle_outside_a_round_is_a_clear_error():
    with pytest.raises(PickingError, match="inside a Round"):
        SimOraclePlanner(network=False).plan(None, None, None)


class _SameGraspPlanner:
    """Always proposes one grasp on an empty patch of table: it misses, and must not be proposed twice."""

    name = "same-grasp"

    def plan(self, frame, scene, rng):
        return PlanResult([GraspPose(np.array([0.62, 0.12, 0.016]), 0.3, 0.05, 1.0)])


def test_a_failed_grasp_is_not_proposed_again_while_nothing_moved():
    rnd = Round(RoundConfig(scene="single", planner="oracle", seed=2), planner=_SameGraspPlanner())
    try:
        res = rnd.run()
    finally:
        rnd.close()
    assert len(res.attempts) == 1 and res.attempts[0].reason == "missed"
    assert res.attempts[0].diagnosis == "off-object"  # nothing was under it
    assert REPEATED in res.stop_reason and res.stop_reason.startswith("no feasible grasp")


def test_failed_grasp_memory_sees_motion_in_the_depth_and_not_in_the_noise():
    rng = np.random.default_rng(0)
    K = np.array([[300.0, 0, 112], [0, 300.0, 112], [0, 0, 1]])
    T = np.eye(4)
    T[:3, :3] = np.diag([1.0, -1.0, -1.0])
    T[:3, 3] = (0.5, 0.0, 0.7)
    depth = np.full((224, 224), 0.7, np.float32)
    depth[100:125, 100:125] = 0.66  # an object
    frame = dataclasses.make_dataclass("F", ["rgb", "depth", "K", "T_world_cam"])(None, depth, K, T)
    g = GraspPose(np.array([0.5, 0.0, 0.03]), 0.2, 0.05, 1.0)
    failed = FailedGrasp.of(g, frame)
    assert failed.same_grasp(dataclasses.replace(g, position=g.position + [0.003, 0, 0], yaw=0.3))
    assert not failed.same_grasp(dataclasses.replace(g, position=g.position + [0.02, 0, 0]))
    assert not failed.same_grasp(dataclasses.replace(g, yaw=0.2 + np.radians(30)))
    noisy = dataclasses.replace(frame, depth=depth + rng.normal(0, GAUSSIAN_SIGMA_M, depth.shape).astype(np.float32))
    assert not failed.moved(noisy)
    pushed = depth.copy()
    pushed[100:125, 100:125] = 0.7
    pushed[100:125, 108:133] = 0.66  # the object slid 8 px
    assert failed.moved(dataclasses.replace(frame, depth=pushed))


def test_depth_noise_changes_the_depth_and_nothing_else():
    rounds = {k: Round(RoundConfig(scene="single", planner="oracle", seed=3, depth_noise=k))
              for k in ("none", "gaussian", "stereo")}
    try:
        frames = {k: r.observe() for k, r in rounds.items()}
        clean = frames["none"]
        for k in ("gaussian", "stereo"):
            assert np.array_equal(frames[k].rgb, clean.rgb) and np.array_equal(frames[k].K, clean.K)
            assert not np.array_equal(frames[k].depth, clean.depth)
        diff = frames["gaussian"].depth.astype(np.float64) - clean.depth
        assert abs(diff.mean()) < 2e-4 and abs(diff.std() - GAUSSIAN_SIGMA_M) < 2e-4
        assert (frames["stereo"].depth == 0).any()  # the stereo model has holes
        # the round's own generator (scene, planner randomness) is untouched by the noise
        states = {k: r.rng.bit_generator.state["state"]["state"] for k, r in rounds.items()}
        assert len(set(states.values())) == 1
    finally:
        for r in rounds.values():
            r.close()
