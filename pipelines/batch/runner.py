"""Running rounds: in this process, in a pool of worker processes, or as Ray tasks; retries and isolation.

A round whose planner or simulation fails (an exception) is retried once; a round whose worker process dies is
retried up to ``MAX_DEATHS`` times (the killer may be outside: the OOM killer, a kill storm); after that it is
recorded as an error entry (``"error"``, no attempts) and the batch goes on. A user error inside a round
(a bad checkpoint...) stops the batch with that error.
"""

from __future__ import annotations

import multiprocessing as mp
import os
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass

from pipelines.batch.errors import BatchError
from pipelines.errors import USER_ERRORS
from pipelines.picking import RoundConfig, make_planner, run_round

BACKENDS = ("local", "ray")
MAX_TRIES = 2  # a round whose planner or simulation fails is retried once
MAX_DEATHS = 8  # a round whose worker process died is retried this many times (the killer may be outside)
RAY_HINT = "--backend ray needs Ray, which is not installed: pip install -e '.[cluster]'"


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
    from ranet.critic import critic_members

    critic = cfg.resolved_critic()
    cal = cfg.resolved_calibrator()
    key = (cfg.planner, cfg.checkpoint, _checkpoint_stamp(cfg.checkpoint), cfg.runtime, critic,
           critic and tuple(_checkpoint_stamp(p) for p in critic_members(critic)), cal, _checkpoint_stamp(cal))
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
    tries: int = 0  # failed tries so far (exceptions)
    deaths: int = 0  # times its worker process died under it


@dataclass
class Batch:
    """Pending rounds plus what to do with each outcome (record it, retry it, or write an error entry)."""

    jobs: deque
    record: Callable[[dict], None]
    warn: Callable[[str], None]

    def died(self, job: Job, exitcode: int | None) -> None:
        """The worker running ``job`` died (exit code ``exitcode``; negative: the signal)."""
        job.deaths += 1
        why = f"worker process died ({'signal ' + str(-exitcode) if exitcode and exitcode < 0 else exitcode})"
        self._retry_or_record(job, why, job.deaths < MAX_DEATHS, f": {why}",
                              f": its worker died {job.deaths} times ({why})", job.tries + job.deaths, front=True)

    def handle(self, job: Job, out: dict) -> None:
        if "ok" in out:
            self.record(out["ok"])
            return
        if "fatal" in out:
            raise BatchError(out["fatal"])
        job.tries += 1
        err = out["error"]
        self._retry_or_record(job, err, job.tries < MAX_TRIES, f" failed ({err})",
                              f" failed {job.tries} times ({err})", job.tries, front=False)

    def _retry_or_record(self, job: Job, error: str, retry: bool, again: str, final: str, tries: int,
                         front: bool) -> None:
        """Queue ``job`` again (at the front: it was not to blame) or write its error entry, warning either way."""
        if retry:
            self.warn(f"warning: round seed={job.cfg.seed}{again}; retrying")
            (self.jobs.appendleft if front else self.jobs.append)(job)
        else:
            self.warn(f"warning: round seed={job.cfg.seed}{final}; written as an error entry")
            self.record(error_entry(job.cfg, error, tries))


def _run_inline(batch: Batch) -> None:
    while batch.jobs:
        job = batch.jobs.popleft()
        batch.handle(job, _run_one(job.cfg, job.log_path, job.tries, in_worker=False))


def _worker_main(conn, workers: int) -> None:
    """A pool worker: set up once (threads, imports; the planner is built at its first round and kept), say it is
    ready, then run the rounds it is sent until it is sent ``None``."""
    _init_worker(workers)
    conn.send("ready")
    while True:
        try:
            msg = conn.recv()
        except EOFError:  # the parent is gone
            return
        if msg is None:
            return
        conn.send(_run_one(*msg, in_worker=True))


@dataclass
class _Worker:
    process: object  # multiprocessing.Process
    conn: object  # the parent's end of its pipe
    ready: bool = False
    job: Job | None = None


def _start_worker(ctx, workers: int) -> _Worker:
    parent, child = ctx.Pipe()
    proc = ctx.Process(target=_worker_main, args=(child, workers), daemon=True)
    proc.start()
    child.close()
    return _Worker(proc, parent)


def _run_pool(batch: Batch, workers: int) -> None:
    """``workers`` long-lived worker processes, each running one round at a time. A worker that dies (a crash,
    the OOM killer, a kill storm) costs only its own round, which is retried (up to ``MAX_DEATHS`` deaths,
    then an error entry), and only that worker is restarted; a worker that dies while starting costs nothing."""
    from multiprocessing.connection import wait as wait_any

    ctx = mp.get_context("spawn")
    pool = [_start_worker(ctx, workers) for _ in range(workers)]
    try:
        while batch.jobs or any(w.job is not None for w in pool):
            for w in pool:
                if w.ready and w.job is None and batch.jobs:
                    w.job = batch.jobs.popleft()
                    try:
                        w.conn.send((w.job.cfg, w.job.log_path, w.job.tries))
                    except (BrokenPipeError, OSError):
                        pass  # it died: its sentinel says so below
            wait_any([w.conn for w in pool] + [w.process.sentinel for w in pool])
            for i, w in enumerate(pool):
                msg = None
                try:
                    if w.conn.poll():
                        msg = w.conn.recv()
                except (EOFError, OSError):
                    msg = None
                if msg == "ready":
                    w.ready = True
                elif msg is not None:
                    job, w.job = w.job, None
                    batch.handle(job, msg)
                elif not w.process.is_alive():
                    job, w.job = w.job, None
                    w.process.join()
                    w.conn.close()
                    pool[i] = _start_worker(ctx, workers)
                    if job is not None:
                        batch.died(job, w.process.exitcode)
    finally:
        for w in pool:
            try:
                w.conn.send(None)
            except (BrokenPipeError, OSError):
                pass
        for w in pool:
            w.process.join(timeout=5)
            if w.process.is_alive():
                w.process.kill()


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
                except ray.exceptions.WorkerCrashedError:  # its worker process died: like a local worker's death
                    batch.died(job, None)
                    continue
                except Exception as exc:  # the task could not run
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
