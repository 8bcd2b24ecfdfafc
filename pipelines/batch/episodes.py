"""``episodes.jsonl``: one JSON line per finished round, fsync'd; partial lines survive a crash and are rerun."""

from __future__ import annotations

import json
import os
from collections.abc import Callable, Sequence

from pipelines.batch.errors import BatchError

EPISODES_FILE = "episodes.jsonl"


def append_episode(f, ep: dict) -> None:
    """Append one episode line to the open file ``f`` and make it durable before returning. A write that fails
    (disk full, file size limit) leaves no partial line: the file is cut back to its last complete line."""
    line = (json.dumps(ep) + "\n").encode()
    f.flush()
    fd = f.fileno()
    start = os.lseek(fd, 0, os.SEEK_END)
    try:
        written = os.write(fd, line)
        while written < len(line):
            written += os.write(fd, line[written:])
        os.fsync(fd)
    except OSError as exc:
        os.ftruncate(fd, start)
        raise OSError(exc.errno, exc.strerror, getattr(f, "name", None)) from None


def read_episodes(path: str) -> tuple[list[bytes], list[dict], int]:
    """Complete lines of ``path`` (raw bytes and parsed) and the number of lines ignored (partial or corrupt)."""
    try:
        with open(path, "rb") as f:
            data = f.read()
    except OSError as exc:
        raise BatchError(f"cannot read {path!r}: {exc.strerror}") from None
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


def prepare_resume(cfg, path: str, warn: Callable[[str], None]) -> list[dict]:
    """Episodes already in ``path`` (of ``cfg``, an :class:`EvaluateConfig`); drops partial lines from the file
    so that new lines can be appended."""
    if not os.path.exists(path):
        return []
    raws, eps, bad = read_episodes(path)
    for ep in eps:
        if (ep.get("scene"), ep.get("planner")) != (cfg.round.scene, cfg.round.planner):
            raise BatchError(
                f"{path} holds rounds of scene={ep.get('scene')} planner={ep.get('planner')}; --resume needs the "
                f"same scene and planner (here {cfg.round.scene} / {cfg.round.planner}), or use another --out")
        rule = ep.get("collision_check", "simulator")  # rounds from before the rule was recorded: the simulator's
        if rule != cfg.round.resolved_collision_check():
            raise BatchError(f"{path} holds rounds under the {rule!r} collision check; --resume needs the same "
                             f"--collision-check (here {cfg.round.resolved_collision_check()!r}), or use another --out")
        noise = ep.get("depth_noise", "none")
        if noise != getattr(cfg.round, "depth_noise", "none"):
            raise BatchError(f"{path} holds rounds with depth noise {noise!r}; --resume needs the same --depth-noise "
                             f"(here {cfg.round.depth_noise!r}), or use another --out")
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


def select_episodes(episodes: list[dict], seeds: Sequence[int]) -> list[dict]:
    """This config's episodes, one per seed (the first line of a seed wins), sorted by seed."""
    wanted, by_seed = set(seeds), {}
    for ep in episodes:
        if ep["seed"] in wanted:
            by_seed.setdefault(ep["seed"], ep)
    return [by_seed[s] for s in sorted(by_seed)]
