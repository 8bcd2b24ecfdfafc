"""The environments' contract: Gymnasium's checker, the round of ``pick --seed``, rejected and no-grasp actions,
user errors (real MuJoCo, mink and ruckig throughout)."""

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from pipelines.envs import ENV_IDS, EnvError, PickEnv, PlannerPolicy, RandomPolicy, no_grasp
from pipelines.errors import PipelineError
from pipelines.picking import OraclePlanner
from pipelines.picking.round import Round
from scenes.errors import SceneError


@pytest.mark.parametrize("env_id", sorted(ENV_IDS))
def test_gymnasium_env_checker_passes(env_id):
    env = gymnasium.make(f"pipelines.envs:{env_id}", scene="single", timings=False)
    try:
        check_env(env.unwrapped)  # spaces, seeded resets, step determinism, fresh data, render, close
    finally:
        env.close()


@pytest.mark.parametrize("place", ["park", "bin"])
def test_reset_seed_builds_the_round_of_pick_seed(place):
    from pipelines.pick import PickConfig

    env = PickEnv(scene="pile", objects=3, place=place)
    obs, info = env.reset(seed=11)
    rnd = Round(PickConfig(scene="pile", objects=3, seed=11, place=place, log_dir=None), planner=OraclePlanner())
    try:
        frame = rnd.observe()
        assert info["seed"] == 11 and info["objects"] == 3
        for key in ("rgb", "depth", "K", "T_world_cam"):
            assert np.array_equal(obs[key], getattr(frame, key)), key
        assert np.array_equal(env.round.scene.data.qpos, rnd.scene.data.qpos)
        assert [o.spec.shape for o in env.round.scene.objects] == [o.spec.shape for o in rnd.scene.objects]
    finally:
        rnd.close()
        env.close()


def test_reset_without_seed_draws_the_next_round_from_the_env_generator():
    env = PickEnv(scene="single")
    try:
        env.reset(seed=4)
        a = env.reset()[1]["seed"]
        env.reset(seed=4)
        assert env.reset()[1]["seed"] == a != 4
    finally:
        env.close()


def test_rejected_actions_move_nothing_and_truncate_after_max_rejected():
    env = PickEnv(scene="single", max_rejected=3)
    try:
        obs0, _ = env.reset(seed=2)
        qpos = env.round.scene.data.qpos.copy()
        corner = np.array([0.0, 0.0, 0.0, 40.0])  # the table's corner: not above the table
        for k in (1, 2):
            obs, reward, term, trunc, info = env.step(corner)
            assert (reward, term, trunc, info["executed"], info["reason"]) == (0.0, False, False, False, "below table")
            assert info["rejected_in_a_row"] == k and info["attempts"] == 0
            assert all(np.array_equal(obs[key], obs0[key]) for key in obs0)
        assert np.array_equal(env.round.scene.data.qpos, qpos)
        _, _, term, trunc, info = env.step(corner)
        assert (term, trunc, info["stop"]) == (False, True, "3 actions in a row rejected")
        assert env.round_result().stop_reason == "3 actions in a row rejected"
        with pytest.raises(EnvError, match="the round is over"):
            env.step(corner)
    finally:
        env.close()


@pytest.mark.parametrize("action", ["pixel", "world"])
def test_the_no_grasp_action_ends_the_round_as_a_planner_without_grasps(action):
    env = PickEnv(scene="single", action=action)
    try:
        env.reset(seed=0)
        _, reward, term, trunc, info = env.step(no_grasp(env.actions))
        assert (reward, term, trunc, info["stop"], info["attempts"]) == (0.0, True, False, "no grasp left", 0)
    finally:
        env.close()


def test_user_mistakes_raise_the_projects_user_errors():
    with pytest.raises(SceneError, match="unknown scene 'heap'; valid scenes: clutter, packed, pile, single"):
        gymnasium.make("pipelines.envs:RanetPick-v0", scene="heap")
    with pytest.raises(EnvError, match="unknown action 'joint'; valid actions: pixel, world"):
        PickEnv(action="joint")
    with pytest.raises(EnvError, match="max_rejected must be an integer >= 1"):
        PickEnv(max_rejected=0)
    env = PickEnv(scene="single", action="world")
    try:
        with pytest.raises(EnvError, match="call reset"):
            env.step(np.zeros(5))
        with pytest.raises(EnvError, match="reset takes no options"):
            env.reset(seed=0, options={"objects": 3})
        env.reset(seed=0)
        with pytest.raises(EnvError, match=r"not in the world action space \(x in \[0\.32, 0\.68\]"):
            env.step(np.array([2.0, 0.0, 0.05, 0.0, 0.04]))
        with pytest.raises(EnvError, match="not in the world action space"):
            env.step(np.array([0.5, 0.0, np.nan, 0.0, 0.04]))
    finally:
        env.close()
    with pytest.raises(EnvError, match="reads the simulator"):
        PlannerPolicy(OraclePlanner(), np.random.default_rng(0))
    with pytest.raises(EnvError, match="numpy.random.Generator"):
        RandomPolicy(env.action_space, 0)
    assert issubclass(EnvError, PipelineError)
