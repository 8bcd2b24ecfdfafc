"""The figures of a batch: rates, failure reasons, per-shape and per-attempt tables, timings."""

from __future__ import annotations

from dataclasses import asdict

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


def summarize(cfg, episodes: list[dict], wall_s: float, resumed: int = 0) -> dict:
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
        "mean_attempt_timings_s": mean_timings(ok),
        "wall_s": wall_s,
        "resumed": resumed,  # rounds taken from an existing episodes.jsonl (--resume)
        "seed": cfg.round.seed,
        "workers": cfg.workers,
        "backend": cfg.backend,
        "config": asdict(cfg.round),
    }
