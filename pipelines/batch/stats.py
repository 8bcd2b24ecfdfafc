"""The figures of a batch: rates with Wilson 95 % intervals, failure reasons, stop reasons, per-block figures
(seed blocks), per-shape and per-attempt tables, timings."""

from __future__ import annotations

import math
from dataclasses import asdict

from pipelines.picking.planners import CEILINGS
from pipelines.picking.results import NO_WORTH_PREFIX

Z95 = 1.959964  # two-sided 95 % quantile of the standard normal
NO_FEASIBLE_PREFIX = "no feasible grasp"  # a round's stop_reason when the planner found nothing executable
TABLE_CLEAR = "table clear"  # a round's stop_reason when every object was removed

# Summary keys that are wall-clock measurements: the only ones that may differ between two runs of one seed.
WALL_TIME_KEYS = ("wall_s", "mean_round_wall_s", "sim_to_wall", "mean_attempt_timings_s")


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


def mean_timings(episodes: list[dict]) -> dict:
    keys = ("render", "inference", "ik", "plan", "sim", "total")
    rows = [a["timings"] for e in episodes for a in e["attempts"]]
    return {k: sum(r.get(k, 0.0) for r in rows) / len(rows) for k in keys} if rows else {}


def wilson_interval(successes: int, n: int, z: float = Z95) -> tuple[float, float]:
    """Wilson score interval of the proportion ``successes / n`` (``(0.0, 1.0)`` for ``n == 0``).

    Unlike the normal approximation it stays inside [0, 1] and is not empty at 0 % or 100 %.
    """
    if n <= 0:
        return 0.0, 1.0
    if not 0 <= successes <= n:
        raise ValueError(f"successes must be in [0, {n}], got {successes}")
    p = successes / n
    z2 = z * z
    denom = 1.0 + z2 / n
    centre = (p + z2 / (2 * n)) / denom
    half = z / denom * math.sqrt(p * (1 - p) / n + z2 / (4 * n * n))
    lo = 0.0 if successes == 0 else max(0.0, centre - half)
    hi = 1.0 if successes == n else min(1.0, centre + half)
    return lo, hi


def mean_std(values: list[float]) -> list[float]:
    """``[mean, std]`` with the sample standard deviation (ddof=1) that papers report; std 0.0 for one value."""
    if not values:
        return [0.0, 0.0]
    mean = sum(values) / len(values)
    if len(values) < 2:
        return [mean, 0.0]
    return [mean, math.sqrt(sum((v - mean) ** 2 for v in values) / (len(values) - 1))]


def _ci(successes: int, n: int) -> list[float]:
    return list(wilson_interval(successes, n))


def _counts(episodes: list[dict]) -> tuple[list[dict], int, int, int, int]:
    ok = [e for e in episodes if "error" not in e]
    return (ok, sum(len(e["attempts"]) for e in ok), sum(e["successes"] for e in ok),
            sum(e["objects"] for e in ok), sum(e["removed"] for e in ok))


def block_figures(episodes: list[dict], blocks: list[list[int]]) -> list[dict]:
    """Per seed block: its seed range ``"a..b"``, rounds (error entries included), attempts, successes, rates."""
    out = []
    for seeds in blocks:
        wanted = set(seeds)
        eps = [e for e in episodes if e["seed"] in wanted]
        _, attempts, successes, objects, removed = _counts(eps)
        out.append({"seeds": f"{seeds[0]}..{seeds[-1]}", "rounds": len(eps), "attempts": attempts,
                    "successes": successes, "grasp_success_rate": successes / attempts if attempts else 0.0,
                    "declutter_rate": removed / objects if objects else 0.0})
    return out


def summarize(cfg, episodes: list[dict], wall_s: float, resumed: int = 0) -> dict:
    """Totals over ``episodes`` (sorted by seed here, so the figures do not depend on completion order)."""
    episodes = sorted(episodes, key=lambda e: e["seed"])
    errors = [e for e in episodes if "error" in e]
    ok, attempts, successes, objects, removed = _counts(episodes)
    cleared = sum(e.get("stop_reason") == TABLE_CLEAR for e in ok)
    no_feasible = sum(str(e.get("stop_reason", "")).startswith(NO_FEASIBLE_PREFIX) for e in ok)
    not_worth = sum(str(e.get("stop_reason", "")).startswith(NO_WORTH_PREFIX) for e in ok)
    k = getattr(cfg, "seed_blocks", 1)
    blocks = getattr(cfg, "blocks", None) or [sorted(e["seed"] for e in episodes) or [cfg.round.seed]]
    per_block = block_figures(episodes, blocks)
    reasons: dict[str, int] = {}
    causes: dict[str, int] = {}
    for e in ok:
        for a in e["attempts"]:
            if not a["success"]:
                reasons[a["reason"]] = reasons.get(a["reason"], 0) + 1
                if a.get("diagnosis"):
                    causes[a["diagnosis"]] = causes.get(a["diagnosis"], 0) + 1
    per_shape, per_index = success_tables(ok)
    wall = sum(e["wall_s"] for e in ok)
    summary = {
        "scene": cfg.round.scene,
        "planner": cfg.round.planner,
        "collision_check": cfg.round.resolved_collision_check(),  # observed (the camera's) or simulator
        "ceiling": cfg.round.planner in CEILINGS,  # a privileged planner: reads the simulator
        "rounds": len(episodes),  # lines of this config's seeds, error entries included
        "errors": len(errors),  # rounds that failed on every try (not in the figures below)
        "error_seeds": [e["seed"] for e in errors],
        "objects": objects,
        "attempts": attempts,
        "successes": successes,
        "grasp_success_rate": successes / attempts if attempts else 0.0,
        "declutter_rate": removed / objects if objects else 0.0,
        "failure_reasons": dict(sorted(reasons.items())),
        "miss_causes": dict(sorted(causes.items())),  # failed grasps that closed, by cause (picking.execute)
        "success_per_shape": per_shape,
        "success_per_attempt_index": per_index,
        "mean_round_wall_s": wall / max(1, len(ok)),
        "mean_round_sim_s": sum(e["sim_s"] for e in ok) / max(1, len(ok)),
        "sim_to_wall": sum(e["sim_s"] for e in ok) / max(1e-9, wall),
        "mean_attempt_timings_s": mean_timings(ok),
        "wall_s": wall_s,
        "resumed": resumed,  # rounds taken from an existing episodes.jsonl (--resume)
        "seed": cfg.round.seed,
        "workers": cfg.workers,
        "backend": cfg.backend,
        "config": asdict(cfg.round),
        # the field's protocol: pooled Wilson 95 % intervals, stop reasons, seed blocks
        "grasp_success_ci95": _ci(successes, attempts),
        "declutter_ci95": _ci(removed, objects),
        "no_feasible_grasp_stops": no_feasible,
        "stop_rule_stops": not_worth,  # rounds the calibrated stop rule (--stop-below) ended
        "rounds_cleared": cleared,
        "cleared_rate": cleared / len(ok) if ok else 0.0,
        "cleared_ci95": _ci(cleared, len(ok)),
        "seed_blocks": k,
        "rounds_per_block": getattr(cfg, "rounds", len(episodes)),
        "block_mean_std": {key: mean_std([b[key] for b in per_block]) for key in ("grasp_success_rate",
                                                                                   "declutter_rate")},
    }
    if k > 1:
        summary["blocks"] = per_block
    from pipelines.batch.calibration import calibration  # (it imports this module)

    summary["quality_calibration"] = calibration(ok)  # does the network's quality rank its executed grasps?
    return summary
