"""Headless batch evaluation: many seeded rounds, crash-safe episode file, summary and plot.

Rounds are seeded ``seed + i`` so any one can be rerun alone with ``pipelines.pick --seed``. With
``seed_blocks`` K > 1 the batch is K blocks of ``rounds`` consecutive seeds (the field's "100 rounds x 5 seeds"):
the summary pools every round (Wilson 95 % intervals) and adds each block's figures and their mean +- std. Each finished
round is appended to ``OUT/episodes.jsonl`` at once (fsync'd, so a crash loses nothing already written);
``OUT/summary.json`` holds the totals and ``OUT/success.png`` plots the grasp success rate per object shape and
per attempt index. ``resume`` skips the seeds that already have a line in ``OUT/episodes.jsonl``.
"""

from __future__ import annotations

import importlib.util
import os
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field, replace

from pipelines.batch.episodes import EPISODES_FILE, append_episode, prepare_resume, select_episodes
from pipelines.batch.errors import BatchError
from pipelines.batch.plots import plot_success
from pipelines.batch.runner import BACKENDS, RAY_HINT, Batch, Job, run_jobs
from pipelines.batch.stats import summarize
from pipelines.common.files import ensure_writable_dir, folder_lock, write_json_atomic
from pipelines.common.flags import flag
from pipelines.picking import RoundConfig, log_file_name, make_planner
from ranet.checkpoint import checkpoint_sha256
from ranet.provenance import provenance
from scenes.objects import load_mesh_objects

SUMMARY_FILE = "summary.json"
PLOT_FILE = "success.png"
LOG_DIR = "logs"  # under OUT, with log=True


@dataclass
class EvaluateConfig:
    """A batch of rounds. Fields with ``flag(...)`` are ``pipelines.evaluate``'s own flags."""

    out: str = field(metadata=flag("output folder", metavar="OUT"))
    round: RoundConfig = field(default_factory=RoundConfig)  # template round; its seed is the first round's seed
    rounds: int = field(default=10, metadata=flag("number of rounds (per seed block), seeded seed + i"))
    seed_blocks: int = field(default=1, metadata=flag(
        "K blocks of --rounds consecutive seeds each (K x rounds rounds); the summary adds per-block figures "
        "and their mean +- std", metavar="K"))
    workers: int = field(default=1, metadata=flag("processes (local) or concurrent Ray tasks"))
    resume: bool = field(default=False, metadata=flag("skip the seeds already in OUT/episodes.jsonl"))
    log: bool = field(default=False, metadata=flag("keep every round's MCAP log under OUT/logs/"))
    backend: str = field(default="local", metadata=flag(
        "local process pool, or Ray tasks (pip install -e '.[cluster]')", choices=BACKENDS))

    def __post_init__(self):
        if self.rounds < 1:
            raise BatchError(f"--rounds must be >= 1, got {self.rounds}")
        if isinstance(self.seed_blocks, bool) or not isinstance(self.seed_blocks, int) or self.seed_blocks < 1:
            raise BatchError(f"--seed-blocks must be an integer >= 1, got {self.seed_blocks!r}")
        if self.workers < 1:
            raise BatchError(f"--workers must be >= 1, got {self.workers}")
        if self.backend not in BACKENDS:
            raise BatchError(f"unknown backend {self.backend!r}; valid backends: {', '.join(BACKENDS)}")
        if self.backend == "ray" and importlib.util.find_spec("ray") is None:
            raise BatchError(RAY_HINT)

    @property
    def seeds(self) -> list[int]:
        """Every round's seed, all blocks: ``seed ... seed + seed_blocks * rounds - 1``."""
        return [self.round.seed + i for i in range(self.rounds * self.seed_blocks)]

    @property
    def blocks(self) -> list[list[int]]:
        """The seeds of each block: block b has ``seed + b * rounds ... seed + (b + 1) * rounds - 1``."""
        seeds = self.seeds
        return [seeds[b * self.rounds:(b + 1) * self.rounds] for b in range(self.seed_blocks)]


def evaluate(cfg: EvaluateConfig, on_round: Callable[[dict, list[dict]], None] | None = None,
             warn: Callable[[str], None] | None = None, on_start: Callable[[int, int], None] | None = None) -> dict:
    """Run (or resume) the batch; returns the summary (also written to ``OUT/summary.json``).

    ``on_start(rounds, resumed)`` (``rounds``: every block's) is called once the inputs are checked, before the
    first round; ``on_round(episode, finished)`` after each round is written (``finished``: this batch's episodes
    so far, resumed ones included); ``warn(message)`` receives retries and skipped lines.
    """
    warn = warn or (lambda _msg: None)
    out = ensure_writable_dir(cfg.out)
    with folder_lock(out, "evaluate", BatchError):
        return _evaluate(cfg, out, on_round, warn, on_start)


def _evaluate(cfg: EvaluateConfig, out: str, on_round, warn, on_start) -> dict:
    make_planner(cfg.round.planner, cfg.round.checkpoint, cfg.round)  # a bad checkpoint fails here, first
    if cfg.round.objects_dir is not None:  # and so does a bad mesh, before the first round
        load_mesh_objects(cfg.round.objects_dir, scale=cfg.round.object_scale)
    log_dir = ensure_writable_dir(os.path.join(os.path.abspath(out), LOG_DIR)) if cfg.log else None
    path = os.path.join(out, EPISODES_FILE)
    existing = prepare_resume(cfg, path, warn) if cfg.resume else []
    done = {e["seed"] for e in select_episodes(existing, cfg.seeds)}
    configs = [replace(cfg.round, seed=s) for s in cfg.seeds if s not in done]
    episodes: list[dict] = list(existing)
    if on_start is not None:
        on_start(len(cfg.seeds), len(done))
    t0 = time.perf_counter()
    with open(path, "a" if cfg.resume else "w") as f:

        def record(ep: dict) -> None:
            episodes.append(ep)
            append_episode(f, ep)
            if on_round is not None:
                on_round(ep, select_episodes(episodes, cfg.seeds))

        jobs = deque(Job(rc, os.path.join(log_dir, log_file_name(rc)) if log_dir else None) for rc in configs)
        run_jobs(Batch(jobs, record, warn), cfg.workers, cfg.backend)
    summary = summarize(cfg, select_episodes(episodes, cfg.seeds), time.perf_counter() - t0, resumed=len(done))
    choice = cfg.round.inference_choice()
    summary["provenance"] = provenance(choice and choice.name, choice and choice.precision)
    if choice is not None:  # the network's exact weights
        summary["checkpoint_sha256"] = checkpoint_sha256(cfg.round.checkpoint)
    critic = cfg.round.resolved_critic()
    if critic is not None:  # and the critic's that ordered its candidates
        from ranet.critic import critic_sha256

        summary["critic_sha256"] = critic_sha256(critic)
    cal = cfg.round.resolved_calibrator()
    if cal is not None:  # and the calibrator's that gave the recorded quality
        from pipelines.recording.writer import file_sha256

        summary["calibrator_sha256"] = file_sha256(cal)
    write_json_atomic(os.path.join(out, SUMMARY_FILE), summary)
    plot_success(summary, os.path.join(out, PLOT_FILE))
    return summary
