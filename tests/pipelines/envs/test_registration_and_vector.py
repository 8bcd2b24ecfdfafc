"""Finding the environments through Gymnasium, running two in an AsyncVectorEnv, and the benchmark command."""

import json
import os
import subprocess
import sys

import gymnasium
import numpy as np
import pytest

from pipelines.envs import ENTRY_POINT, ENV_IDS, EnvError, PickEnv, RandomPolicy, make_vector_env
from pipelines.envs.bench import BenchEnvConfig, bench_env

FRESH = """
import gymnasium
env = gymnasium.make("pipelines.envs:RanetPickWorld-v0", scene="single", objects=1)
obs, info = env.reset(seed=1)
print(env.spec.id, env.spec.entry_point, env.spec.kwargs["action"], obs["rgb"].shape, info["seed"])
"""


def test_gymnasium_make_finds_the_installed_package_from_a_fresh_interpreter():
    out = subprocess.run([sys.executable, "-c", FRESH], capture_output=True, text=True, timeout=120,
                         env={**os.environ, "MUJOCO_GL": "egl"}, cwd="/")  # the installed package, not the cwd
    assert out.returncode == 0, out.stderr
    assert out.stdout.split() == ["RanetPickWorld-v0", ENTRY_POINT, "world", "(224,", "224,", "3)", "1"]


def test_both_ids_are_registered_once_imported():
    for env_id, action in ENV_IDS.items():
        spec = gymnasium.spec(env_id)
        assert (spec.entry_point, spec.kwargs) == (ENTRY_POINT, {"action": action})
    env = gymnasium.make("RanetPick-v0", scene="single")
    assert env.unwrapped.actions.name == "pixel" and env.action_space.shape == (4,)
    env.close()


def test_async_vector_env_of_two_runs_the_rounds_of_one_env():
    with pytest.raises(EnvError, match="num_envs must be an integer >= 1"):
        make_vector_env(0, scene="single")
    envs = make_vector_env(2, scene="single", timings=False)
    single = PickEnv(scene="single", timings=False)
    try:
        obs, info = envs.reset(seed=[3, 4])
        assert obs["rgb"].shape == (2, 224, 224, 3) and obs["depth"].dtype == np.float32
        assert list(info["seed"]) == [3, 4]
        ref, _ = single.reset(seed=4)
        assert all(np.array_equal(obs[k][1], ref[k]) for k in ref)  # sub-env 1 is the round of seed 4
        policies = [RandomPolicy(envs.single_action_space, np.random.default_rng(i)) for i in range(2)]
        for _ in range(3):
            actions = np.stack([p({}, {}) for p in policies])
            obs, reward, term, trunc, info = envs.step(actions)
            assert reward.shape == term.shape == trunc.shape == (2,)
            ref, ref_reward, ref_term, _, ref_info = single.step(actions[1])  # the same step in one env
            assert all(np.array_equal(obs[k][1], ref[k]) for k in ref) and reward[1] == ref_reward
            assert (info["reason"][1], info["attempts"][1]) == (ref_info["reason"], ref_info["attempts"])
            if ref_term:
                break
    finally:
        envs.close()
        single.close()


def test_bench_env_reports_rounds_per_second_of_both_set_ups(tmp_path):
    from pipelines.bench_env import main

    out = tmp_path / "bench_env.json"
    assert main(["--rounds", "2", "--json", str(out)]) == 0
    s = json.loads(out.read_text())
    assert [(r["mode"], r["envs"], r["rounds"], r["seeds"]) for r in s["results"]] == [
        ("env", 1, 2, [0, 1]), ("async", 2, 2, [0, 1])]
    assert all(r["rounds_per_s"] > 0 and r["steps"] >= r["attempts"] for r in s["results"])
    # both set-ups play the same actions in the same rounds
    assert s["results"][0]["attempts"] == s["results"][1]["attempts"]
    assert s["speedup"] == pytest.approx(s["results"][1]["rounds_per_s"] / s["results"][0]["rounds_per_s"], rel=1e-2)
    with pytest.raises(EnvError, match="unknown policy 'greedy'; valid policies: random, ranet"):
        bench_env(BenchEnvConfig(policy="greedy"))


def test_bench_env_user_mistake_is_one_line_and_exit_2():
    out = subprocess.run([sys.executable, "-m", "pipelines.bench_env", "--rounds", "0"], capture_output=True,
                         text=True, timeout=120, env={**os.environ, "MUJOCO_GL": "egl"})
    assert out.returncode == 2 and out.stderr.strip() == "error: --rounds must be an integer >= 1, got 0"
