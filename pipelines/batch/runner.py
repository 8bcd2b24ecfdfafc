"""Running rounds: in this process, in a pool of worker processes, or as Ray tasks; retries and isolation.

A round whose worker fails (an exception, or the worker process dying) is retried once; if the retry fails too,
it is recorded as an error entry (``"error"``, no attempts) and the batch goes on. A user error inside a round
(a bad checkpoint...) stops the batch with that error.
"""

from __future__ import annotations

import multiprocessing as mp
import os
from collections import deque
from collections.abc import Callable
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass

from pipelines.batch.errors import BatchError
from pipelines.errors import PipelineError
from pipelines.picking import RoundConfig, make_planner, run_round
from ranet.errors import RanetError
from robot.errors import RobotError
from scenes.errors import SceneError

BACKENDS = ("local", "ray")
MAX_TRIES = 2  # a failed round is retried once
RAY_HINT = "--backend ray needs Ray, which is not installed: pip install -e '.[cluster]'"
USER_ERRORS = (PipelineError, RanetError, RobotError, SceneError)


# -- the worker ------------------------------------------------------------------------------------------------
def _one_line(exc: BaseException) -> str:
    msg = " ".join(str(exc).split())
    return f"{type(exc).__name__}: {msg}" if msg else type(exc).__name__


def _init_worker(workers: int) -> None:
    """Share the cores between the worker processes: each torch gets cores // workers threads (at least one),
    instead of every worker spinning a thread per core (oversubscribed oneDNN runs slower than one worker)."""
    import torch

    torch.set_num_threads(max(1, (os.cpu_count() or 1) // workers))


_PLANNERS: dict = {}  # this process's planners, built once: a worker imports, loads the network once, then plays


def _checkpoint_stamp(path: str | None) -> float | None:
    try:
        return os.path.getmtime(path) if path else None
    except OSError:
        return None


def planner_for(cfg: RoundConfig):
    """The planner of ``cfg``, built once per process and reused by every later round with the same planner and
    checkpoint (planners keep nothing of a round; a custom ``module:factory`` sees each round's config, so it
    is built anew)."""
    if ":" in cfg.planner:
        return None
    key = (cfg.planner, cfg.checkpoint, _checkpoint_stamp(cfg.checkpoint), cfg.runtime)
    if key not in _PLANNERS:
        _PLANNERS.clear()  # one network at a time in memory
        _PLANNERS[key] = make_planner(cfg.planner, cfg.checkpoint, cfg)
    return _PLANNERS[key]


def _run_one(cfg: RoundConfig, log_path: str | None = None, tries: int = 0, in_worker: bool = False) -> dict:
    """Run one round; returns ``{"ok": episode}``, ``{"error": line}`` or ``{"fatal": line}`` (a user error).

    ``tries``: how many times this round already failed; ``in_worker``: True in a pool process or Ray task.
    """
    try:
        return {"ok": run_round(cfg, log_path=log_path, planner=planner_for(cfg)).to_dict()}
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
class Job:
    cfg: RoundConfig
    log_path: str | None
    tries: int = 0  # failed tries so far
    isolate: bool = False  # run alone: it was in flight when a worker died, culprit unknown


@dataclass
class Batch:
    """Pending rounds plus what to do with each outcome (record it, retry it, or write an error entry)."""

    jobs: deque
    record: Callable[[dict], None]
    warn: Callable[[str], None]

    def handle(self, job: Job, out: dict) -> None:
        if "ok" in out:
            self.record(out["ok"])
            return
        if "fatal" in out:
            raise BatchError(out["fatal"])
        job.tries += 1
        job.isolate = False
        if job.tries < MAX_TRIES:
            self.warn(f"warning: round seed={job.cfg.seed} failed ({out['error']}); retrying")
            self.jobs.append(job)
        else:
            self.warn(f"warning: round seed={job.cfg.seed} failed {job.tries} times ({out['error']}); "
                      "written as an error entry")
            self.record(error_entry(job.cfg, out["error"], job.tries))


def _run_inline(batch: Batch) -> None:
    while batch.jobs:
        job = batch.jobs.popleft()
        batch.handle(job, _run_one(job.cfg, job.log_path, job.tries, in_worker=False))


def _run_pool(batch: Batch, workers: int) -> None:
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
        raise BatchError(RAY_HINT) from None
    return ray


def _run_ray(batch: Batch, workers: int) -> None:
    """The same rounds as Ray tasks (one CPU each). Joins ``RAY_ADDRESS`` if set, else starts a local Ray with
    ``workers`` CPUs. Every task is its own process, so a dead worker only fails its own round."""
    ray = _import_ray()
    started = False
    if not ray.is_initialized():
        kwargs: dict = {} if os.environ.get("RAY_ADDRESS") else {"num_cpus": workers}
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


def run_jobs(batch: Batch, workers: int, backend: str) -> None:
    """Run every job of ``batch`` with ``backend`` (``local``: in this process for one worker, else a pool)."""
    if backend == "ray":
        _run_ray(batch, workers)
    elif workers == 1:
        _run_inline(batch)
    else:
        _run_pool(batch, workers)
