"""Headless batch evaluation of grasp success rate.

Rounds are seeded ``seed + i`` so any one can be rerun alone with ``pipelines.pick --seed``. Each finished
round is appended to ``OUT/episodes.jsonl`` at once; ``OUT/summary.json`` holds the totals.

Examples::

    python -m pipelines.evaluate --scene single --planner oracle --rounds 100 --workers 2 --out runs/eval_single
    python -m pipelines.evaluate --scene clutter --planner oracle --rounds 20 --seed 1000 --out runs/eval_clutter
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import os
import sys
import time
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import asdict, dataclass, replace

from tqdm import tqdm

from pipelines._cli import ArgumentParser, PipelineError, ensure_writable_dir, run_cli
from pipelines.episode import RoundConfig, run_round
from pipelines.pick import add_round_args, round_kwargs


@dataclass
class EvaluateConfig:
    out: str  # output folder for episodes.jsonl and summary.json
    round: RoundConfig  # template round; its seed is the first round's seed
    rounds: int = 10  # number of rounds, seeded seed + i
    workers: int = 1  # processes; 1 runs in this process

    def __post_init__(self):
        if self.rounds < 1:
            raise PipelineError(f"--rounds must be >= 1, got {self.rounds}")
        if self.workers < 1:
            raise PipelineError(f"--workers must be >= 1, got {self.workers}")
        if self.round.objects_dir is not None and not os.path.isdir(self.round.objects_dir):
            raise PipelineError(f"objects dir {self.round.objects_dir!r} does not exist")


def _run_one(cfg: RoundConfig) -> dict:
    return run_round(cfg).to_dict()


def _mean_timings(episodes: list[dict]) -> dict:
    keys = ("render", "inference", "ik", "plan", "sim", "total")
    rows = [a["timings"] for e in episodes for a in e["attempts"]]
    return {k: sum(r.get(k, 0.0) for r in rows) / len(rows) for k in keys} if rows else {}


def summarize(cfg: EvaluateConfig, episodes: list[dict], wall_s: float) -> dict:
    attempts = sum(len(e["attempts"]) for e in episodes)
    successes = sum(e["successes"] for e in episodes)
    objects = sum(e["objects"] for e in episodes)
    removed = sum(e["removed"] for e in episodes)
    reasons: dict[str, int] = {}
    for e in episodes:
        for a in e["attempts"]:
            if not a["success"]:
                reasons[a["reason"]] = reasons.get(a["reason"], 0) + 1
    return {
        "scene": cfg.round.scene,
        "planner": cfg.round.planner,
        "rounds": len(episodes),
        "objects": objects,
        "attempts": attempts,
        "successes": successes,
        "grasp_success_rate": successes / attempts if attempts else 0.0,
        "declutter_rate": removed / objects if objects else 0.0,
        "failure_reasons": reasons,
        "mean_round_wall_s": sum(e["wall_s"] for e in episodes) / max(1, len(episodes)),
        "mean_round_sim_s": sum(e["sim_s"] for e in episodes) / max(1, len(episodes)),
        "sim_to_wall": sum(e["sim_s"] for e in episodes) / max(1e-9, sum(e["wall_s"] for e in episodes)),
        "mean_attempt_timings_s": _mean_timings(episodes),
        "wall_s": wall_s,
        "seed": cfg.round.seed,
        "workers": cfg.workers,
        "config": asdict(cfg.round),
    }


def evaluate(cfg: EvaluateConfig) -> dict:
    out = ensure_writable_dir(cfg.out)
    # Validate the template round (unknown scene/planner...) before spawning anything.
    configs = [replace(cfg.round, seed=cfg.round.seed + i) for i in range(cfg.rounds)]
    episodes: list[dict] = []
    t0 = time.perf_counter()
    path = os.path.join(out, "episodes.jsonl")
    with open(path, "w") as f, tqdm(total=cfg.rounds, desc="rounds", unit="round", file=sys.stderr) as bar:

        def record(ep: dict) -> None:
            episodes.append(ep)
            f.write(json.dumps(ep) + "\n")
            f.flush()
            n = sum(len(e["attempts"]) for e in episodes)
            s = sum(e["successes"] for e in episodes)
            bar.set_postfix(success=f"{s}/{n}")
            bar.update(1)

        if cfg.workers == 1:
            for rc in configs:
                record(_run_one(rc))
        else:
            ctx = mp.get_context("spawn")
            with ProcessPoolExecutor(cfg.workers, mp_context=ctx) as pool:
                futures = [pool.submit(_run_one, rc) for rc in configs]
                for fut in as_completed(futures):
                    record(fut.result())
    episodes.sort(key=lambda e: e["seed"])
    summary = summarize(cfg, episodes, time.perf_counter() - t0)
    with open(os.path.join(out, "summary.json"), "w") as f:
        json.dump(summary, f, indent=2)
    return summary


def build_parser() -> argparse.ArgumentParser:
    p = ArgumentParser(prog="python -m pipelines.evaluate", description=__doc__.split("\n")[0])
    add_round_args(p)
    p.set_defaults(scene="single")
    p.add_argument("--rounds", type=int, default=10)
    p.add_argument("--workers", type=int, default=1)
    p.add_argument("--out", required=True, help="output folder")
    return p


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    cfg = EvaluateConfig(out=args.out, round=RoundConfig(**round_kwargs(args)), rounds=args.rounds,
                         workers=args.workers)
    s = evaluate(cfg)
    print(
        f"{s['scene']} / {s['planner']}: {s['successes']}/{s['attempts']} grasps "
        f"({100 * s['grasp_success_rate']:.1f}%), declutter {100 * s['declutter_rate']:.1f}%, "
        f"{s['rounds']} rounds in {s['wall_s']:.1f}s -> {os.path.join(args.out, 'summary.json')}"
    )
    return 0


if __name__ == "__main__":
    sys.exit(run_cli(main))
