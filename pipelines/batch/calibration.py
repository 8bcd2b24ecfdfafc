"""Does the network's quality rank the grasps it executes? AUC and reliability from executed attempts.

Every executed attempt of an ``episodes.jsonl`` has the quality the network gave its grasp and an outcome.
The AUC is the probability that a successful attempt had a higher quality than a failed one (Mann-Whitney U,
ties count one half: 0.5 = no ranking, 1 = perfect); the reliability table bins the quality and gives the
success rate of each bin with its Wilson 95 % interval. Both overall and per object family (the object an
attempt counts for, ``pipelines.picking`` attribution). ``python -m pipelines.calibration`` writes them.
"""

from __future__ import annotations

import json
import math
import os

import numpy as np

from pipelines.batch.errors import BatchError
from pipelines.batch.stats import wilson_interval
from ranet.ranking import rank_auc

BINS = (0.0, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 1.0)  # quality bin edges of the reliability table


def executed(episodes: list[dict]) -> list[tuple[float, bool, str]]:
    """(quality, success, family) of every executed attempt that carries its grasp's quality."""
    out = []
    for e in episodes:
        for a in e.get("attempts", []):
            q = (a.get("grasp") or {}).get("quality")
            if q is not None and math.isfinite(q):
                out.append((float(q), bool(a["success"]), a.get("shape") or "unknown"))
    return out


def auc(quality: np.ndarray, success: np.ndarray) -> float | None:
    """P(quality of a success > quality of a failure), ties one half; None without both outcomes."""
    return rank_auc(quality, success)


def isotonic(quality: np.ndarray, success: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The success rate as a non-decreasing function of quality (pool-adjacent-violators): the sorted
    qualities and the fitted rate at each. Ties in quality share one rate."""
    q = np.asarray(quality, float)
    levels, inverse, counts = np.unique(q, return_inverse=True, return_counts=True)
    sums = np.bincount(inverse, weights=np.asarray(success, float), minlength=len(levels))
    pools: list[list[float]] = []  # [successes, attempts, quality levels pooled], left to right
    for k, n in zip(sums, counts, strict=True):
        pools.append([float(k), float(n), 1])
        while len(pools) > 1 and pools[-2][0] / pools[-2][1] > pools[-1][0] / pools[-1][1]:
            k2, n2, m2 = pools.pop()
            pools[-1] = [pools[-1][0] + k2, pools[-1][1] + n2, pools[-1][2] + m2]
    rate_per_level = np.concatenate([np.full(int(m), k / n) for k, n, m in pools]) if pools else np.zeros(0)
    return np.sort(q), np.repeat(rate_per_level, counts)


def stop_threshold(quality: np.ndarray, success: np.ndarray, rate: float = 0.5) -> float | None:
    """The calibrated stop rule's quality: below it the isotonic success rate of executed attempts is under
    ``rate`` (a grasp there is more likely to fail than to hold for ``rate`` 0.5). None: no quality that low
    (every fitted rate reaches ``rate``, the rule never stops)."""
    q, fit = isotonic(quality, success)
    below = np.nonzero(fit < rate)[0]
    if len(below) == 0:
        return None
    above = q[below[-1] + 1:]
    return float(above[0]) if len(above) else float("inf")


def reliability(quality: np.ndarray, success: np.ndarray, bins=BINS) -> list[dict]:
    """Per quality bin: attempts, success rate and its Wilson 95 % interval (empty bins left out)."""
    quality, success = np.asarray(quality, float), np.asarray(success, bool)
    out = []
    for lo, hi in zip(bins[:-1], bins[1:], strict=True):
        sel = (quality >= lo) & ((quality < hi) if hi < bins[-1] else (quality <= hi))
        n, k = int(sel.sum()), int(success[sel].sum())
        if n:
            out.append({"quality": [lo, hi], "attempts": n, "successes": k, "rate": k / n,
                        "ci95": list(wilson_interval(k, n)), "mean_quality": float(quality[sel].mean())})
    return out


def calibration(episodes: list[dict]) -> dict:
    """AUC, median quality of successes and failures, reliability table: overall and per family."""
    rows = executed(episodes)

    def block(sel: list[tuple[float, bool, str]]) -> dict:
        q = np.array([r[0] for r in sel])
        s = np.array([r[1] for r in sel], bool)
        return {"attempts": len(sel), "successes": int(s.sum()), "auc": auc(q, s),
                "median_quality_success": float(np.median(q[s])) if s.any() else None,
                "median_quality_failure": float(np.median(q[~s])) if (~s).any() else None,
                "reliability": reliability(q, s)}

    families = sorted({r[2] for r in rows})
    return {"all": block(rows), "per_family": {f: block([r for r in rows if r[2] == f]) for f in families}}


def read_episodes(path: str) -> list[dict]:
    """The rounds of an ``episodes.jsonl`` (or of the one inside a batch folder); bad lines are an error."""
    if os.path.isdir(path):
        path = os.path.join(path, "episodes.jsonl")
    try:
        with open(path) as f:
            lines = [ln for ln in f if ln.strip()]
    except OSError as exc:
        raise BatchError(f"cannot read episodes {path!r}: {exc.strerror}") from None
    try:
        return [json.loads(ln) for ln in lines]
    except ValueError as exc:
        raise BatchError(f"{path!r} is not an episodes.jsonl (one JSON round per line): {exc}") from None


def plot_reliability(cal: dict, path: str, title: str = "") -> str:
    """Reliability diagram: success rate per quality bin (with intervals) overall and per family."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(7, 4.5), dpi=100)
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(1, 1, 1)
    ax.plot([0, 1], [0, 1], color="0.7", lw=1, ls="--", label="calibrated")
    for name, blk, style in [("all", cal["all"], dict(color="k", lw=2.5))] + \
            [(f, b, dict(lw=1, alpha=0.8)) for f, b in cal["per_family"].items() if b["attempts"] >= 20]:
        rel = blk["reliability"]
        if not rel:
            continue
        x = [r["mean_quality"] for r in rel]
        y = [r["rate"] for r in rel]
        a = blk["auc"]
        line = ax.plot(x, y, marker="o", label=f"{name} (AUC {a:.2f}, n={blk['attempts']})" if a is not None
                       else f"{name} (n={blk['attempts']})", **style)[0]
        if name == "all":
            lo = [r["rate"] - r["ci95"][0] for r in rel]
            hi = [r["ci95"][1] - r["rate"] for r in rel]
            ax.errorbar(x, y, yerr=[lo, hi], fmt="none", ecolor=line.get_color(), capsize=3)
    ax.set_xlim(0, 1)
    ax.set_ylim(0, 1.05)
    ax.set_xlabel("network quality of the executed grasp (bin mean)")
    ax.set_ylabel("grasp success rate")
    ax.set_title(title or "reliability of the network's quality")
    ax.legend(fontsize=7, loc="lower right")
    fig.tight_layout()
    fig.savefig(path)
    return path
