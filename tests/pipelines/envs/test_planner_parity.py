"""The RANET planner driven through the environments plays the rounds that ``evaluate`` plays: one step is the
loop's attempt, rejected actions are the candidates the loop passes over, the stop rules are the round's."""

from dataclasses import replace

import numpy as np
import pytest

from pipelines.batch import EPISODES_FILE, EvaluateConfig, evaluate, read_episodes
from pipelines.batch.runner import planner_for
from pipelines.envs import PickEnv, PlannerPolicy
from pipelines.picking import RoundConfig

# The rounds compared must hold a miss and an attempt that passes over a candidate. Which seeds do depends on the
# CPU (its physics differs in the last bits): with gaussian depth noise, seeds 0-8 hold both on a 2-core AMD EPYC
# with AVX2 only, so the fixture scans chunks of seeds until it has both (MAX_ROUNDS at most).
ROUND = RoundConfig(scene="single", planner="ranet", seed=0, critic="none", depth_noise="gaussian")
CHUNK, MAX_ROUNDS = 9, 45


def _misses(eps) -> int:
    return sum(len(e["attempts"]) - e["successes"] for e in eps)


def _passes_over(eps) -> int:
    return sum(a["candidates_tried"] > 1 for e in eps for a in e["attempts"])


@pytest.fixture(scope="module")
def evaluated(tmp_path_factory):
    eps = []
    for first in range(0, MAX_ROUNDS, CHUNK):
        out = tmp_path_factory.mktemp(f"eval{first}")
        evaluate(EvaluateConfig(out=str(out), round=replace(ROUND, seed=first), rounds=CHUNK))
        eps += read_episodes(str(out / EPISODES_FILE))[1]
        if _misses(eps) and _passes_over(eps):
            break
    return eps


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
    assert [e["seed"] for e in evaluated] == list(range(len(evaluated)))
    assert _misses(evaluated) and _passes_over(evaluated), f"no miss or no pass-over in {len(evaluated)} rounds"
    assert sum(e["successes"] for e in evaluated) > 0
    # the env plays the first round and every round with a miss or a pass-over
    rounds = [ep for k, ep in enumerate(evaluated) if k == 0 or _misses([ep]) or _passes_over([ep])]
    policy = PlannerPolicy(planner_for(ROUND), np.random.default_rng(0), action=action)  # evaluate's planner
    env = PickEnv(scene="single", action=action, depth_noise=ROUND.depth_noise)
    try:
        for ep in rounds:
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
