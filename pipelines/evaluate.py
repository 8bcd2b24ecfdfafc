"""Headless batch evaluation of grasp success rate.

Rounds are seeded ``seed + i`` so any one can be rerun alone with ``pipelines.pick --seed``. Each finished
round is appended to ``OUT/episodes.jsonl`` at once (flushed, so a crash loses nothing already written);
``OUT/summary.json`` holds the totals and ``OUT/success.png`` plots the grasp success rate per object shape and
per attempt index.

A round whose worker fails (an exception, or the worker process dying) is retried once; if the retry fails too,
the round is written as an error entry (``"error"``, no attempts), counted under ``errors`` in the summary, and
the batch goes on. ``--resume`` skips the seeds that already have a line in ``OUT/episodes.jsonl``.

Examples::

    python -m pipelines.evaluate --scene single --planner oracle --rounds 100 --workers 2 --out runs/eval_single
    python -m pipelines.evaluate --scene clutter --planner oracle --rounds 20 --seed 1000 --out runs/eval_clutter
    python -m pipelines.evaluate --scene single --rounds 100 --workers 2 --out runs/eval_single --resume
    python -m pipelines.evaluate --scene single --rounds 5 --log --out runs/eval_logged   # MCAPs in OUT/logs/
    pip install -e '.[cluster]' && python -m pipelines.evaluate --backend ray --workers 8 --out runs/eval_ray
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import multiprocessing as mp
import os
import signal
import sys
import time
from collections import deque
from collections.abc import Callable, Sequence
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import asdict, dataclass, replace

from tqdm import tqdm

from pipelines._cli import USER_ERRORS, ArgumentParser, PipelineError, ensure_writable_dir, run_cli
from pipelines.episode import RoundConfig, log_file_name, run_round
from pipelines.pick import DEFAULT_PLANNER, add_round_args, round_kwargs
from pipelines.planners import PLANNERS, make_planner

BACKENDS = ("local", "ray")
MAX_TRIES = 2  # a failed round is retried once
EPISODES_FILE = "episodes.jsonl"
SUMMARY_FILE = "summary.json"
PLOT_FILE = "success.png"
LOG_DIR = "logs"  # under OUT, with --log
RAY_HINT = "--backend ray needs Ray, which is not installed: pip install -e '.[cluster]'"

# Test-only fault injection, read inside the worker: a comma-separated list of ``KIND:SEED[:TRIES]``.
# KIND ``crash`` raises inside run_round (at the round's first attempt); ``kill`` SIGKILLs the worker process
# there (in-process rounds, i.e. --workers 1 with the local backend, raise instead, so the evaluator survives).
# Without TRIES the fault fires on every try of that seed; with it, only on the first TRIES tries.
FAULT_ENV = "RANET_EVAL_FAULT"
# Summary keys that are wall-clock measurements: the only ones that may differ between two runs of one seed.
WALL_TIME_KEYS = ("wall_s", "mean_round_wall_s", "sim_to_wall", "mean_attempt_timings_s")


@dataclass
class EvaluateConfig:
    out: str  # output folder for episodes.jsonl, summary.json, success.png (and logs/ with log=True)
    round: RoundConfig  # template round; its seed is the first round's seed
    rounds: int = 10  # number of rounds, seeded seed + i
    workers: int = 1  # processes (local) or concurrent tasks (ray); 1 with local runs in this process
    resume: bool = False  # skip seeds already in OUT/episodes.jsonl (append); False replaces the file
    log: bool = False  # keep every round's MCAP log under OUT/logs/
    backend: str = "local"  # local (process pool) | ray (Ray tasks; needs the `cluster` extra)

    def __post_init__(self):
        if self.rounds < 1:
            raise PipelineError(f"--rounds must be >= 1, got {self.rounds}")
        if self.workers < 1:
            raise PipelineError(f"--workers must be >= 1, got {self.workers}")
        if self.round.planner not in PLANNERS:
            raise PipelineError(f"unknown planner {self.round.planner!r}; valid planners: {', '.join(PLANNERS)}")
        if self.round.objects_dir is not None and not os.path.isdir(self.round.objects_dir):
            raise PipelineError(f"objects dir {self.round.objects_dir!r} does not exist")
        if self.backend not in BACKENDS:
            raise PipelineError(f"unknown backend {self.backend!r}; valid backends: {', '.join(BACKENDS)}")
        if self.backend == "ray" and importlib.util.find_spec("ray") is None:
            raise PipelineError(RAY_HINT)

    @property
    def seeds(self) -> list[int]:
        return [self.round.seed + i for i in range(self.rounds)]


# -- the worker ----------------------------------------------------------------------------------------------
def _one_line(exc: BaseException) -> str:
    msg = " ".join(str(exc).split())
    return f"{type(exc).__name__}: {msg}" if msg else type(exc).__name__


def _fault(seed: int, tries: int) -> str | None:
    """The injected fault (``crash`` | ``kill``) for this seed and try, from ``RANET_EVAL_FAULT`` (test-only)."""
    for part in os.environ.get(FAULT_ENV, "").split(","):
        fields = part.strip().split(":")
        if len(fields) not in (2, 3) or fields[0] not in ("crash", "kill"):
            continue
        try:
            if int(fields[1]) == seed and (len(fields) == 2 or tries < int(fields[2])):
                return fields[0]
        except ValueError:
            continue
    return None


def _fire(kind: str, seed: int, in_worker: bool) -> None:
    if kind == "kill" and in_worker:
        os.kill(os.getpid(), signal.SIGKILL)
    raise RuntimeError(f"injected {kind} fault ({FAULT_ENV}) in round seed={seed}")


def _init_worker(workers: int) -> None:
    """Share the cores between the worker processes: each torch gets cores // workers threads (at least one),
    instead of every worker spinning a thread per core (oversubscribed oneDNN runs slower than one worker)."""
    import torch

    torch.set_num_threads(max(1, (os.cpu_count() or 1) // workers))


def _run_one(cfg: RoundConfig, log_path: str | None = None, tries: int = 0, in_worker: bool = False) -> dict:
    """Run one round; returns ``{"ok": episode}``, ``{"error": line}`` or ``{"fatal": line}`` (a user error).

    ``tries``: how many times this round already failed; ``in_worker``: True in a pool process or Ray task.
    """
    fault = _fault(cfg.seed, tries)
    fired = False

    def on_attempt(_att) -> None:
        nonlocal fired
        if fault and not fired:
            fired = True
            _fire(fault, cfg.seed, in_worker)

    try:
        ep = run_round(cfg, on_attempt=on_attempt, log_path=log_path).to_dict()
        if fault and not fired:  # a round without any attempt still gets its fault
            _fire(fault, cfg.seed, in_worker)
        return {"ok": ep}
    except USER_ERRORS as exc:
        return {"fatal": str(exc)}
    except Exception as exc:
        return {"error": _one_line(exc)}


def error_entry(cfg: RoundConfig, error: str, tries: int) -> dict:
    """The episodes.jsonl line of a round that failed on every try."""
    return {"scene": cfg.scene, "planner": cfg.planner, "seed": cfg.seed, "objects": cfg.n_objects,
            "attempts": [], "removed": 0, "stop_reason": "error", "wall_s": 0.0, "sim_s": 0.0, "shapes": [],
            "successes": 0, "error": error, "tries": tries}


# -- scheduling and retries ------------------------------------------------------------------------------------
@dataclass
class _Job:
    cfg: RoundConfig
    log_path: str | None
    tries: int = 0  # failed tries so far
    isolate: bool = False  # run alone: it was in flight when a worker died, culprit unknown


@dataclass
class _Batch:
    """Pending rounds plus what to do with each outcome (record it, retry it, or write an error entry)."""

    jobs: deque
    record: Callable[[dict], None]
    warn: Callable[[str], None]

    def handle(self, job: _Job, out: dict) -> None:
        if "ok" in out:
            self.record(out["ok"])
            return
        if "fatal" in out:
            raise PipelineError(out["fatal"])
        job.tries += 1
        job.isolate = False
        if job.tries < MAX_TRIES:
            self.warn(f"warning: round seed={job.cfg.seed} failed ({out['error']}); retrying")
            self.jobs.append(job)
        else:
            self.warn(f"warning: round seed={job.cfg.seed} failed {job.tries} times ({out['error']}); "
                      "written as an error entry")
            self.record(error_entry(job.cfg, out["error"], job.tries))


def _run_inline(batch: _Batch) -> None:
    while batch.jobs:
        job = batch.jobs.popleft()
        batch.handle(job, _run_one(job.cfg, job.log_path, job.tries, in_worker=False))


def _run_pool(batch: _Batch, workers: int) -> None:
    """Process pool with at most ``workers`` rounds in flight; a dead worker breaks the pool, which is rebuilt.

    The rounds in flight when a worker died are suspects: alone, the one is charged with the failure; several are
    rerun one at a time, so a further death names its round and no other round is charged for it.
    """
    ctx = mp.get_context("spawn")
    pool = ProcessPoolExecutor(workers, mp_context=ctx, initializer=_init_worker, initargs=(workers,))
    inflight: dict = {}
    try:
        while batch.jobs or inflight:
            while batch.jobs and len(inflight) < workers:
                if inflight and (batch.jobs[0].isolate or any(j.isolate for j in inflight.values())):
                    break
                job = batch.jobs.popleft()
                inflight[pool.submit(_run_one, job.cfg, job.log_path, job.tries, True)] = job
            done, _ = wait(inflight, return_when=FIRST_COMPLETED)
            if any(isinstance(f.exception(), BrokenProcessPool) for f in done):
                wait(inflight)  # a broken pool fails every future it holds
                done = set(inflight)
            suspects = []
            for fut in sorted(done, key=lambda f: inflight[f].cfg.seed):
                job = inflight.pop(fut)
                exc = fut.exception()
                if isinstance(exc, BrokenProcessPool):
                    suspects.append(job)
                else:
                    batch.handle(job, fut.result() if exc is None else {"error": _one_line(exc)})
            if suspects:
                pool.shutdown(wait=True, cancel_futures=True)
                pool = ProcessPoolExecutor(workers, mp_context=ctx, initializer=_init_worker, initargs=(workers,))
                if len(suspects) == 1:
                    batch.handle(suspects[0], {"error": "worker process died (BrokenProcessPool)"})
                else:
                    batch.warn(f"warning: a worker died during rounds seed={[j.cfg.seed for j in suspects]}; "
                               "rerunning them one at a time")
                    for job in reversed(suspects):
                        job.isolate = True
                        batch.jobs.appendleft(job)
    finally:
        pool.shutdown(wait=False, cancel_futures=True)


def _import_ray():
    try:
        import ray
    except ImportError:
        raise PipelineError(RAY_HINT) from None
    return ray


def _run_ray(batch: _Batch, workers: int) -> None:
    """The same rounds as Ray tasks (one CPU each). Joins ``RAY_ADDRESS`` if set, else starts a local Ray with
    ``workers`` CPUs. Every task is its own process, so a dead worker only fails its own round."""
    ray = _import_ray()
    started = False
    if not ray.is_initialized():
        kwargs: dict = {} if os.environ.get("RAY_ADDRESS") else {"num_cpus": workers}
        if os.environ.get(FAULT_ENV):
            kwargs["runtime_env"] = {"env_vars": {FAULT_ENV: os.environ[FAULT_ENV]}}
        ray.init(include_dashboard=False, **kwargs)
        started = True
    task = ray.remote(num_cpus=1, max_retries=0)(_run_one)
    inflight: dict = {}
    try:
        while batch.jobs or inflight:
            while batch.jobs:
                job = batch.jobs.popleft()
                inflight[task.remote(job.cfg, job.log_path, job.tries, True)] = job
            ready, _ = ray.wait(list(inflight), num_returns=1)
            for ref in ready:
                job = inflight.pop(ref)
                try:
                    out = ray.get(ref)
                except Exception as exc:  # the worker died (WorkerCrashedError...) or the task could not run
                    out = {"error": _one_line(exc)}
                batch.handle(job, out)
    finally:
        for ref in inflight:
            ray.cancel(ref, force=True)
        if started:
            ray.shutdown()


# -- episodes.jsonl --------------------------------------------------------------------------------------------
def read_episodes(path: str) -> tuple[list[bytes], list[dict], int]:
    """Complete lines of ``path`` (raw bytes and parsed) and the number of lines ignored (partial or corrupt)."""
    try:
        with open(path, "rb") as f:
            data = f.read()
    except OSError as exc:
        raise PipelineError(f"cannot read {path!r}: {exc.strerror}") from None
    raws, eps, bad = [], [], 0
    for raw in data.split(b"\n"):
        if not raw.strip():
            continue
        try:
            ep = json.loads(raw)
        except ValueError:
            bad += 1
            continue
        if not isinstance(ep, dict) or not isinstance(ep.get("seed"), int) or not isinstance(ep.get("attempts"), list):
            bad += 1
            continue
        raws.append(raw)
        eps.append(ep)
    return raws, eps, bad


def _prepare_resume(cfg: EvaluateConfig, path: str, warn: Callable[[str], None]) -> list[dict]:
    """Episodes already in ``path``; drops partial lines from the file so that new lines can be appended."""
    if not os.path.exists(path):
        return []
    raws, eps, bad = read_episodes(path)
    for ep in eps:
        if (ep.get("scene"), ep.get("planner")) != (cfg.round.scene, cfg.round.planner):
            raise PipelineError(
                f"{path} holds rounds of scene={ep.get('scene')} planner={ep.get('planner')}; --resume needs the "
                f"same scene and planner (here {cfg.round.scene} / {cfg.round.planner}), or use another --out")
    with open(path, "rb") as f:
        clean = f.read() == b"".join(r + b"\n" for r in raws)
    if not clean:
        if bad:
            warn(f"warning: ignored {bad} incomplete line(s) in {path}; their rounds are run again")
        tmp = path + ".tmp"
        with open(tmp, "wb") as f:
            f.writelines(r + b"\n" for r in raws)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    return eps


def _select(episodes: list[dict], seeds: Sequence[int]) -> list[dict]:
    """This config's episodes, one per seed (the first line of a seed wins), sorted by seed."""
    wanted, by_seed = set(seeds), {}
    for ep in episodes:
        if ep["seed"] in wanted:
            by_seed.setdefault(ep["seed"], ep)
    return [by_seed[s] for s in sorted(by_seed)]


# -- summary and plot ------------------------------------------------------------------------------------------
def attempt_shapes(ep: dict) -> list[str]:
    """The shape each attempt of an episode went for.

    ``attempt["shape"]`` when the attempt touched an object; otherwise (e.g. ``missed``) the shape of the objects
    still on the table if they all share one (always so with one object), else ``unknown``.
    """
    remaining = list(ep.get("shapes") or [])
    out = []
    for a in ep["attempts"]:
        shape = a.get("shape") or a.get("target_shape")
        if not shape:
            shape = remaining[0] if remaining and len(set(remaining)) == 1 else "unknown"
        out.append(shape)
        if a.get("success") and a.get("shape") in remaining:
            remaining.remove(a["shape"])
    return out


def success_tables(episodes: list[dict]) -> tuple[dict, dict]:
    """``{shape: {attempts, successes, rate}}`` and the same per attempt index (as a string key), sorted."""
    per_shape: dict[str, list[int]] = {}
    per_index: dict[int, list[int]] = {}
    for ep in episodes:
        for a, shape in zip(ep["attempts"], attempt_shapes(ep), strict=True):
            for table, key in ((per_shape, shape), (per_index, int(a["index"]))):
                row = table.setdefault(key, [0, 0])
                row[0] += 1
                row[1] += bool(a["success"])

    def fmt(table: dict) -> dict:
        return {str(k): {"attempts": n, "successes": s, "rate": s / n} for k, (n, s) in sorted(table.items())}

    return fmt(per_shape), fmt(per_index)


def _mean_timings(episodes: list[dict]) -> dict:
    keys = ("render", "inference", "ik", "plan", "sim", "total")
    rows = [a["timings"] for e in episodes for a in e["attempts"]]
    return {k: sum(r.get(k, 0.0) for r in rows) / len(rows) for k in keys} if rows else {}


def summarize(cfg: EvaluateConfig, episodes: list[dict], wall_s: float, resumed: int = 0) -> dict:
    """Totals over ``episodes`` (sorted by seed here, so the figures do not depend on completion order)."""
    episodes = sorted(episodes, key=lambda e: e["seed"])
    ok = [e for e in episodes if "error" not in e]
    errors = [e for e in episodes if "error" in e]
    attempts = sum(len(e["attempts"]) for e in ok)
    successes = sum(e["successes"] for e in ok)
    objects = sum(e["objects"] for e in ok)
    removed = sum(e["removed"] for e in ok)
    reasons: dict[str, int] = {}
    for e in ok:
        for a in e["attempts"]:
            if not a["success"]:
                reasons[a["reason"]] = reasons.get(a["reason"], 0) + 1
    per_shape, per_index = success_tables(ok)
    wall = sum(e["wall_s"] for e in ok)
    return {
        "scene": cfg.round.scene,
        "planner": cfg.round.planner,
        "rounds": len(episodes),  # lines of this config's seeds, error entries included
        "errors": len(errors),  # rounds that failed on every try (not in the figures below)
        "error_seeds": [e["seed"] for e in errors],
        "objects": objects,
        "attempts": attempts,
        "successes": successes,
        "grasp_success_rate": successes / attempts if attempts else 0.0,
        "declutter_rate": removed / objects if objects else 0.0,
        "failure_reasons": dict(sorted(reasons.items())),
        "success_per_shape": per_shape,
        "success_per_attempt_index": per_index,
        "mean_round_wall_s": wall / max(1, len(ok)),
        "mean_round_sim_s": sum(e["sim_s"] for e in ok) / max(1, len(ok)),
        "sim_to_wall": sum(e["sim_s"] for e in ok) / max(1e-9, wall),
        "mean_attempt_timings_s": _mean_timings(ok),
        "wall_s": wall_s,
        "resumed": resumed,  # rounds taken from an existing episodes.jsonl (--resume)
        "seed": cfg.round.seed,
        "workers": cfg.workers,
        "backend": cfg.backend,
        "config": asdict(cfg.round),
    }


def plot_success(summary: dict, path: str) -> str:
    """Bar charts of the grasp success rate per object shape and per attempt index, counts annotated."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg  # no pyplot: no global backend state
    from matplotlib.figure import Figure

    fig = Figure(figsize=(11, 4.2), dpi=100)
    FigureCanvasAgg(fig)
    panels = (("success_per_shape", "object shape"), ("success_per_attempt_index", "attempt index (0 = first)"))
    for i, (key, xlabel) in enumerate(panels):
        ax = fig.add_subplot(1, 2, i + 1)
        table = summary[key]
        names = list(table)
        rates = [table[n]["rate"] for n in names]
        bars = ax.bar(range(len(names)), rates, color="tab:blue")
        for bar, n in zip(bars, names, strict=True):
            ax.annotate(f"{table[n]['successes']}/{table[n]['attempts']}", (bar.get_x() + bar.get_width() / 2,
                        bar.get_height()), ha="center", va="bottom", fontsize=8, xytext=(0, 2),
                        textcoords="offset points")
        ax.set_xticks(range(len(names)), names, rotation=30 if i == 0 else 0, ha="right" if i == 0 else "center")
        ax.set_ylim(0, 1.12)
        ax.set_xlabel(xlabel)
        ax.set_ylabel("grasp success rate")
        if not names:
            ax.text(0.5, 0.5, "no attempts", ha="center", va="center", transform=ax.transAxes)
    fig.suptitle(f"{summary['scene']} / {summary['planner']}: {summary['successes']}/{summary['attempts']} grasps, "
                 f"{summary['rounds']} rounds" + (f", {summary['errors']} errors" if summary["errors"] else ""))
    fig.tight_layout()
    fig.savefig(path, format="png")
    return path


def _write_json(path: str, obj: dict) -> None:
    tmp = path + ".tmp"
    with open(tmp, "w") as f:
        json.dump(obj, f, indent=2)
    os.replace(tmp, path)


def _warn(msg: str) -> None:
    tqdm.write(msg, file=sys.stderr)


# -- the evaluation --------------------------------------------------------------------------------------------
def evaluate(cfg: EvaluateConfig) -> dict:
    out = ensure_writable_dir(cfg.out)
    make_planner(cfg.round.planner, cfg.round.checkpoint)  # a bad checkpoint fails here, before anything runs
    log_dir = ensure_writable_dir(os.path.join(os.path.abspath(out), LOG_DIR)) if cfg.log else None
    path = os.path.join(out, EPISODES_FILE)
    existing = _prepare_resume(cfg, path, _warn) if cfg.resume else []
    done = {e["seed"] for e in _select(existing, cfg.seeds)}
    configs = [replace(cfg.round, seed=s) for s in cfg.seeds if s not in done]
    episodes: list[dict] = list(existing)
    t0 = time.perf_counter()
    with open(path, "a" if cfg.resume else "w") as f, tqdm(
        total=cfg.rounds, initial=len(done), desc="rounds", unit="round", file=sys.stderr
    ) as bar:

        def record(ep: dict) -> None:
            episodes.append(ep)
            f.write(json.dumps(ep) + "\n")
            f.flush()
            os.fsync(f.fileno())
            mine = _select(episodes, cfg.seeds)
            n = sum(len(e["attempts"]) for e in mine)
            s = sum(e["successes"] for e in mine)
            errs = sum("error" in e for e in mine)
            bar.set_postfix(success=f"{s}/{n}", **({"errors": errs} if errs else {}))
            bar.update(1)

        jobs = deque(_Job(rc, os.path.join(log_dir, log_file_name(rc)) if log_dir else None) for rc in configs)
        batch = _Batch(jobs, record, _warn)
        if cfg.backend == "ray":
            _run_ray(batch, cfg.workers)
        elif cfg.workers == 1:
            _run_inline(batch)
        else:
            _run_pool(batch, cfg.workers)
    summary = summarize(cfg, _select(episodes, cfg.seeds), time.perf_counter() - t0, resumed=len(done))
    _write_json(os.path.join(out, SUMMARY_FILE), summary)
    plot_success(summary, os.path.join(out, PLOT_FILE))
    return summary


def build_parser() -> argparse.ArgumentParser:
    p = ArgumentParser(prog="python -m pipelines.evaluate", description=__doc__.split("\n")[0])
    add_round_args(p)
    p.set_defaults(scene="single", planner=DEFAULT_PLANNER)
    p.add_argument("--rounds", type=int, default=10)
    p.add_argument("--workers", type=int, default=1, help="processes (local) or concurrent Ray tasks")
    p.add_argument("--out", required=True, help="output folder")
    p.add_argument("--resume", action="store_true", help="skip the seeds already in OUT/episodes.jsonl")
    p.add_argument("--log", action="store_true", help="keep every round's MCAP log under OUT/logs/")
    p.add_argument("--backend", choices=BACKENDS, default="local",
                   help="local process pool (default) or Ray tasks (pip install -e '.[cluster]')")
    return p


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    cfg = EvaluateConfig(out=args.out, round=RoundConfig(**round_kwargs(args)), rounds=args.rounds,
                         workers=args.workers, resume=args.resume, log=args.log, backend=args.backend)
    s = evaluate(cfg)
    errors = f", {s['errors']} errors (seeds {s['error_seeds']})" if s["errors"] else ""
    print(
        f"{s['scene']} / {s['planner']}: {s['successes']}/{s['attempts']} grasps "
        f"({100 * s['grasp_success_rate']:.1f}%), declutter {100 * s['declutter_rate']:.1f}%, "
        f"{s['rounds']} rounds{errors} in {s['wall_s']:.1f}s -> {os.path.join(args.out, SUMMARY_FILE)}"
    )
    return 0


if __name__ == "__main__":
    sys.exit(run_cli(main))
