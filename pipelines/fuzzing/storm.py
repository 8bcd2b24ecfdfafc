"""Kill storms: an evaluation whose worker processes are SIGKILLed at random while it runs, compared with a
clean run of the same seeds. Every round must be in ``episodes.jsonl`` exactly once and ``summary.json`` must
give the clean run's figures (the evaluator retries a round whose worker died)."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass

import numpy as np

from pipelines.common.files import ensure_writable_dir, write_json_atomic
from pipelines.fuzzing.errors import FuzzError

CLOCK_KEYS = ("wall", "time", "resumed", "per_s", "_s_", "timings")  # summary keys that depend on the clock


@dataclass
class StormConfig:
    out: str  # folder: clean/ and storm/ evaluations, storm.json
    rounds: int = 200
    scene: str = "single"
    planner: str = "oracle"
    seed: int = 300000  # first round seed (both runs)
    workers: int = 2
    interval_s: float = 3.0  # mean time between kills (uniform in [0.5, 1.5] x this)
    storm_seed: int = 0  # which worker is killed when
    max_storm_factor: float = 4.0  # the killing stops after this many times the clean run's wall time (a storm
    # faster than a worker can start would otherwise never let the evaluation finish)

    def __post_init__(self):
        if self.rounds < 1 or self.workers < 1 or not self.interval_s > 0:
            raise FuzzError(f"--rounds and --workers must be >= 1 and --interval > 0, got {self.rounds}, "
                            f"{self.workers}, {self.interval_s}")


def comparable_figures(summary: dict) -> dict:
    """The summary without what depends on the clock (wall times, timings, rates per second)."""
    return {k: v for k, v in summary.items() if not any(w in k for w in CLOCK_KEYS)}


def _children(pid: int) -> list[int]:
    """Live child processes of ``pid`` (from /proc)."""
    out = []
    for d in os.listdir("/proc"):
        if d.isdigit():
            try:
                with open(f"/proc/{d}/stat") as f:
                    fields = f.read().rsplit(")", 1)[1].split()
            except OSError:
                continue
            if int(fields[1]) == pid and fields[0] != "Z" and b"resource_tracker" not in _cmdline(d):
                out.append(int(d))
    return out


def _cmdline(pid: str) -> bytes:
    try:
        with open(f"/proc/{pid}/cmdline", "rb") as f:
            return f.read()
    except OSError:
        return b""


def _evaluate_cmd(cfg: StormConfig, out: str) -> list[str]:
    return [sys.executable, "-m", "pipelines.evaluate", "--scene", cfg.scene, "--planner", cfg.planner,
            "--rounds", str(cfg.rounds), "--seed", str(cfg.seed), "--workers", str(cfg.workers), "--out", out]


def kill_storm(cfg: StormConfig, log: Callable[[str], None] | None = None) -> dict:
    """Run the clean and the stormed evaluation; returns (and writes to ``out/storm.json``) the comparison."""
    log = log or (lambda _line: None)
    out = ensure_writable_dir(cfg.out)
    env = {**os.environ, "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}
    clean, storm = os.path.join(out, "clean"), os.path.join(out, "storm")
    t0 = time.perf_counter()
    r = subprocess.run(_evaluate_cmd(cfg, clean), env=env, capture_output=True, text=True)
    if r.returncode != 0:
        raise FuzzError(f"the clean evaluation failed: {r.stderr.strip().splitlines()[-1:]}")
    clean_s = time.perf_counter() - t0
    log(f"clean run: {cfg.rounds} rounds in {clean_s:.0f} s")
    rng = np.random.default_rng(cfg.storm_seed)
    t0 = time.perf_counter()
    p = subprocess.Popen(_evaluate_cmd(cfg, storm), env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                         text=True)
    kills = 0
    storm_end = t0 + cfg.max_storm_factor * max(clean_s, 1.0)
    while p.poll() is None:
        deadline = time.perf_counter() + cfg.interval_s * rng.uniform(0.5, 1.5)
        while p.poll() is None and time.perf_counter() < deadline:
            time.sleep(0.05)
        workers = _children(p.pid)
        if p.poll() is None and workers and time.perf_counter() < storm_end:
            try:
                os.kill(workers[int(rng.integers(len(workers)))], signal.SIGKILL)
                kills += 1
            except ProcessLookupError:
                pass
    err = p.stderr.read() if p.stderr else ""
    storm_s = time.perf_counter() - t0
    log(f"storm run: {kills} workers killed, {storm_s:.0f} s, exit code {p.returncode}")
    lines = open(os.path.join(storm, "episodes.jsonl")).read().splitlines()
    seeds = [json.loads(ln)["seed"] for ln in lines]
    expected = list(range(cfg.seed, cfg.seed + cfg.rounds))
    with open(os.path.join(clean, "summary.json")) as f:
        a = comparable_figures(json.load(f))
    with open(os.path.join(storm, "summary.json")) as f:
        b = comparable_figures(json.load(f))
    report = {"config": asdict(cfg), "kills": kills, "exit_code": p.returncode, "clean_wall_s": clean_s,
              "storm_stopped_early": time.perf_counter() > storm_end,
              "storm_wall_s": storm_s, "episodes": len(lines),
              "lost": sorted(set(expected) - set(seeds)),
              "duplicated": sorted({s for s in seeds if seeds.count(s) > 1}),
              "summary_equal": a == b, "differing_keys": sorted(k for k in set(a) | set(b) if a.get(k) != b.get(k)),
              "retries": sum("retrying" in ln for ln in err.splitlines()),
              "stderr_tail": [ln for ln in err.strip().splitlines() if "%|" not in ln][-3:]}
    report["ok"] = (p.returncode == 0 and not report["lost"] and not report["duplicated"]
                    and report["summary_equal"])
    write_json_atomic(os.path.join(out, "storm.json"), report)
    return report
