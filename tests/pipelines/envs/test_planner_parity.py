"""The RANET planner driven through the environments plays the rounds that ``evaluate`` plays: one step is the
loop's attempt, rejected actions are the candidates the loop passes over, the stop rules are the round's."""

import numpy as np
import pytest

from pipelines.batch import EPISODES_FILE, EvaluateConfig, evaluate, read_episodes
from pipelines.batch.runner import planner_for
from pipelines.envs import PickEnv, PlannerPolicy
from pipelines.picking import RoundConfig

# seeds 0-8 hold misses and attempts that pass over a candidate (on a 2-core AMD EPYC: seed 5 misses once, seed 8
# passes over one); nine rounds, so that other CPUs' physics (which differs in the last bits) still has both
ROUND = RoundConfig(scene="single", planner="ranet", seed=0, critic="none")
ROUNDS = 9


@pytest.fixture(scope="module")
def evaluated(tmp_path_factory):
    out = tmp_path_factory.mktemp("eval")
    evaluate(EvaluateConfig(out=str(out), round=ROUND, rounds=ROUNDS))
    return read_episodes(str(out / EPISODES_FILE))[1]


def _attempt(a: dict) -> tuple:
    g = a["grasp"]
    return (a["success"], a["reason"], a["diagnosis"], a["object"], a["shape"], a["attribution"],
            a["candidates_tried"], tuple(g["position"]), g["yaw"], g["width_m"])


def _play(env: PickEnv, policy: PlannerPolicy, seed: int) -> tuple[dict, list[dict]]:
    obs, info = env.reset(seed=seed)
    steps = [info]
    done = False
    while not done:
        obs, reward, term, trunc, info = env.step(policy(obs, info))
        assert reward == float(info["success"])
        steps.append(info)
        done = term or trunc
    assert not trunc
    return env.round_result().to_dict(), steps


@pytest.mark.parametrize("action", ["pixel", "world"])
def test_ranet_through_the_env_plays_evaluates_rounds(evaluated, action):
    assert [e["seed"] for e in evaluated] == list(range(ROUNDS))
    assert sum(len(e["attempts"]) for e in evaluated) > sum(e["successes"] for e in evaluated) > 0
    assert any(a["candidates_tried"] > 1 for e in evaluated for a in e["attempts"])
    policy = PlannerPolicy(planner_for(ROUND), np.random.default_rng(0), action=action)  # evaluate's planner
    env = PickEnv(scene="single", action=action)
    try:
        for ep in evaluated:
            res, steps = _play(env, policy, ep["seed"])
            assert [_attempt(a) for a in res["attempts"]] == [_attempt(a) for a in ep["attempts"]], ep["seed"]
            assert (res["successes"], res["removed"], res["stop_reason"]) == (
                ep["successes"], ep["removed"], ep["stop_reason"])
            executed = [s for s in steps if s["executed"]]
            assert [s["reason"] for s in executed] == [a["reason"] for a in ep["attempts"]]
            assert [s["object"] for s in executed] == [a["object"] or "" for a in ep["attempts"]]
            rejected = [s for s in steps[1:] if not s["executed"] and not s["stop"]]
            assert len(rejected) == sum(a["candidates_tried"] - 1 for a in ep["attempts"])
            for s in executed:  # the attempt's timings [s], as the loop keeps them
                t = s["timings"]
                assert set(t) == {"render", "inference", "ik", "plan", "sim", "total"}
                assert t["sim"] > 0 and t["ik"] > 0 and t["total"] >= t["render"] + t["ik"] + t["sim"]
    finally:
        env.close()
