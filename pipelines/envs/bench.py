"""Rounds per second of the environment: one :class:`~pipelines.envs.PickEnv` in this process against an
``AsyncVectorEnv`` of several, on the same rounds (seeds ``seed ... seed + rounds - 1``) with the same policy.

Each round's random policy draws from ``Generator([seed, round seed])``, so both set-ups play the same actions
in the same rounds; the ``ranet`` policy plans in this process for every sub-environment (one network). The
vector runs with autoreset disabled: a finished sub-environment is reset with the next seed at once, and when no
seed is left it plays a spare round that is not counted (the tail of the batch is in the wall time).
"""

from __future__ import annotations

import os
import time
from dataclasses import asdict, dataclass, field

import numpy as np

from pipelines.common.flags import flag
from pipelines.envs.actions import ACTIONS, PIXEL
from pipelines.envs.errors import EnvError
from pipelines.envs.policies import PlannerPolicy, RandomPolicy

POLICIES = ("random", "ranet")


@dataclass
class BenchEnvConfig:
    """One benchmark. Fields with ``flag(...)`` are ``python -m pipelines.bench_env``'s flags."""

    rounds: int = field(default=20, metadata=flag("rounds per set-up (seeded seed + i)"))
    envs: int = field(default=2, metadata=flag("sub-environments of the AsyncVectorEnv"))
    policy: str = field(default="random", metadata=flag("the agent", choices=lambda: POLICIES))
    scene: str = field(default="single", metadata=flag("registered scene"))
    objects: int | None = field(default=None, metadata=flag("number of objects (default: the scene's)", type=int))
    action: str = field(default=PIXEL, metadata=flag("action space", choices=lambda: ACTIONS))
    seed: int = field(default=0, metadata=flag("first round's seed"))
    json: str | None = field(default=None, metadata=flag("write the figures here", metavar="OUT"))

    def __post_init__(self):
        for name in ("rounds", "envs"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise EnvError(f"--{name} must be an integer >= 1, got {v!r}")
        if self.policy not in POLICIES:
            raise EnvError(f"unknown policy {self.policy!r}; valid policies: {', '.join(POLICIES)}")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise EnvError(f"--seed must be an integer >= 0, got {self.seed!r}")

    def env_kwargs(self) -> dict:
        return {"scene": self.scene, "objects": self.objects, "action": self.action}


class _Agents:
    """One policy per sub-environment, renewed at every round (its random stream is the round's)."""

    def __init__(self, cfg: BenchEnvConfig, action_space, planner):
        self.cfg, self.space, self.planner = cfg, action_space, planner

    def new(self, round_seed: int):
        rng = np.random.default_rng([self.cfg.seed, round_seed])
        if self.planner is not None:
            return PlannerPolicy(self.planner, rng, action=self.cfg.action)
        return RandomPolicy(self.space, rng)


def _planner(cfg: BenchEnvConfig):
    if cfg.policy != "ranet":
        return None
    from pipelines.picking import make_planner

    return make_planner("ranet")


def _figures(mode: str, n_envs: int, rounds: list[dict], steps: int, wall_s: float) -> dict:
    return {"mode": mode, "envs": n_envs, "rounds": len(rounds), "wall_s": round(wall_s, 3),
            "rounds_per_s": round(len(rounds) / wall_s, 4), "steps": steps, "steps_per_s": round(steps / wall_s, 2),
            "attempts": sum(r["attempts"] for r in rounds), "successes": sum(r["successes"] for r in rounds),
            "seeds": sorted(r["seed"] for r in rounds)}


def _one_env(cfg: BenchEnvConfig, planner) -> dict:
    from pipelines.envs.pick_env import PickEnv

    env = PickEnv(**cfg.env_kwargs(), timings=False)
    agents = _Agents(cfg, env.action_space, planner)
    rounds, steps = [], 0
    t0 = time.perf_counter()
    try:
        for s in range(cfg.seed, cfg.seed + cfg.rounds):
            obs, info = env.reset(seed=s)
            agent = agents.new(s)
            done = False
            while not done:
                obs, _r, term, trunc, info = env.step(agent(obs, info))
                steps += 1
                done = term or trunc
            rounds.append(info)
    finally:
        env.close()
    return _figures("env", 1, rounds, steps, time.perf_counter() - t0)


def _row(batch: dict, i: int) -> dict:
    """Sub-environment ``i``'s entries of a vector env's batched info (those it has: ``_key`` masks the others)."""
    return {k: v[i] for k, v in batch.items()
            if not k.startswith("_") and ("_" + k not in batch or batch["_" + k][i])}


def _vector(cfg: BenchEnvConfig, planner) -> dict:
    from pipelines.envs.vector import make_vector_env

    n, end = cfg.envs, cfg.seed + cfg.rounds
    envs = make_vector_env(n, autoreset_mode="Disabled", **cfg.env_kwargs(), timings=False)
    agents = _Agents(cfg, envs.single_action_space, planner)
    seeds_left = iter(range(cfg.seed, 2**31 - 1))  # seeds from ``end`` on are spare rounds, not counted
    rounds, steps = [], 0
    t0 = time.perf_counter()
    try:
        seeds = [next(seeds_left) for _ in range(n)]
        obs, batch = envs.reset(seed=seeds)
        infos = [_row(batch, i) for i in range(n)]
        agent = [agents.new(s) for s in seeds]
        while True:
            actions = np.stack([agent[i]({k: v[i] for k, v in obs.items()}, infos[i]) for i in range(n)])
            obs, _r, term, trunc, batch = envs.step(actions)
            steps += n
            infos = [_row(batch, i) for i in range(n)]
            done = np.logical_or(term, trunc)
            for i in np.flatnonzero(done):
                if seeds[i] < end:
                    rounds.append(infos[i])
                seeds[i] = next(seeds_left)
                agent[i] = agents.new(seeds[i])
            if len(rounds) >= cfg.rounds:
                break
            if done.any():
                obs, batch = envs.reset(seed=seeds, options={"reset_mask": done})
                for i in np.flatnonzero(done):
                    infos[i] = _row(batch, i)
    finally:
        envs.close()
    return _figures("async", n, rounds, steps, time.perf_counter() - t0)


def bench_env(cfg: BenchEnvConfig) -> dict:
    """The figures of both set-ups and the vector's speed-up in rounds per second."""
    from ranet.provenance import provenance

    planner = _planner(cfg)
    single = _one_env(cfg, planner)
    vector = _vector(cfg, planner)
    choice = getattr(getattr(planner, "detector", None), "choice", None)
    return {"config": asdict(cfg), "results": [single, vector],
            "speedup": round(vector["rounds_per_s"] / single["rounds_per_s"], 3), "cpu_cores": os.cpu_count(),
            "provenance": provenance(choice and choice.name, choice and choice.precision)}


def format_rows(summary: dict) -> str:
    """One line per set-up and the speed-up."""
    lines = [f"{'set-up':<22} {'rounds':>6} {'wall s':>8} {'rounds/s':>9} {'steps/s':>8} {'attempts':>8}"]
    for r in summary["results"]:
        name = "1 env (this process)" if r["mode"] == "env" else f"AsyncVectorEnv x{r['envs']}"
        lines.append(f"{name:<22} {r['rounds']:>6} {r['wall_s']:>8.2f} {r['rounds_per_s']:>9.3f} "
                     f"{r['steps_per_s']:>8.1f} {r['attempts']:>8}")
    c = summary["config"]
    lines.append(f"speed-up x{summary['speedup']:.2f} ({c['policy']} policy, {c['scene']}, {summary['cpu_cores']} "
                 "cores)")
    return "\n".join(lines)
