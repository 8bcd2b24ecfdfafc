r"""Issue 25, round 19: what the looks from under the table change in the twin's verdicts (``docs/under/run.sh``).

For each set and each twin (plain: round 18's static rows of the same attempts; ``under``; ``target``; and, where
their rows are there, ``arm_under``, ``convex_under`` and ``convex_plain`` of rounds 19b-c, ``arm_free_plain`` and
``arm_free_target`` of round 20): the attempts
and misses, the misses that hold in all 7 trials, the attempts whose all-7 verdict differs from the plain twin's,
the median slip of the misses and of the successes, and the check's CPU seconds. With ``--volume DIR`` (the rounds
``docs/under/run.py`` stored), also the share of the twin's column volume (all objects' columns, every
``--every``-th round) that the look at every object from under the table leaves.

    python docs/under/summary.py OUT.json [--volume data/under --every 4]
"""

import glob
import json
import os
import sys

ROOT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..")
sys.path.insert(0, ROOT)

PLAIN = {"seen": "docs/push/rows/seen.jsonl", "heldout": "docs/push/rows/heldout.part*.jsonl",
         "heldoutB": "docs/push/rows/heldoutB.jsonl"}
CARVED = {"seen": "docs/under/rows/{}/seen.part*.jsonl", "heldout": "docs/under/rows/{}/heldout.jsonl",
          "heldoutB": "docs/under/rows/{}/heldoutB.jsonl"}


TWINS = ("under", "target", "arm_under", "convex_under", "convex_plain", "arm_free_plain", "arm_free_target")


def _lines(pattern: str) -> dict:
    paths = sorted(glob.glob(os.path.join(ROOT, pattern)))
    return {(r["seed"], r["attempt"]): r for p in paths for r in map(json.loads, open(p))}


def kept_volume(path: str) -> tuple[float, float]:
    """(column volume of the stored round ``path``'s twins [m^3], the part the look from under leaves), summed over
    its attempts."""
    import numpy as np

    from pipelines.picking.planners.twin import TwinConfig, _columns, carve, segment
    from scenes.camera import deproject_image

    score = _score_module()
    z = np.load(path)
    total = kept = 0.0
    for i in range(len(z["success"])):
        frame, depth, _, _ = score.stored_attempt(z, i)
        pts = deproject_image(depth, frame.K, frame.T_world_cam)
        labels = segment(pts[..., 2], TwinConfig.edge_m)
        xy, half, h = _columns(pts, pts[..., 2], labels > 0, depth.astype(np.float64) / frame.K[0, 0],
                               TwinConfig.tile_px)
        area = (2 * half) ** 2
        runs = carve(xy, h, score.under_views(z, i, "under")[0])
        total += float((area * h).sum())
        kept += float(sum(a * sum(hi - lo for lo, hi in r) for a, r in zip(area, runs, strict=True)))
    return total, kept


def _score_module():
    sys.path.insert(0, os.path.join(ROOT, "docs", "twin"))
    import score

    return score


def main() -> None:
    import argparse

    import numpy as np

    from pipelines.common.files import write_json_atomic
    from ranet.provenance import provenance

    p = argparse.ArgumentParser()
    p.add_argument("out")
    p.add_argument("--volume", default="", help="the stored rounds' folder (data/under)")
    p.add_argument("--every", type=int, default=4)
    a = p.parse_args()
    out = {}
    for s in PLAIN:
        carved = {t: _lines(CARVED[s].format(t)) for t in TWINS}
        carved = {t: rows for t, rows in carved.items() if rows}
        keys = sorted(carved["under"])
        plain = _lines(PLAIN[s])
        twins = {"plain": plain, **carved}
        if any(k not in rows for rows in twins.values() for k in keys):
            sys.exit(f"{s}: the twins' rows do not cover the same attempts")
        ok = np.array([plain[k]["success"] for k in keys])
        if any(rows[k]["success"] != plain[k]["success"] for rows in carved.values() for k in keys):
            sys.exit(f"{s}: the rows' outcomes differ")
        held = {t: np.array([rows[k]["twin"] == 1.0 for k in keys]) for t, rows in twins.items()}
        out[s] = {"rounds": len({k[0] for k in keys}), "attempts": len(keys), "misses": int((~ok).sum())}
        for t, rows in twins.items():
            slip = np.array([rows[k]["twin_slip_mm"] for k in keys])
            out[s][t] = {"misses_held_in_all_7": int((held[t] & ~ok).sum()),
                         "successes_held_in_all_7": int((held[t] & ok).sum()),
                         "all_7_verdict_differs_from_plain": float((held[t] != held["plain"]).mean()),
                         "median_slip_mm_misses": float(np.median(slip[~ok])),
                         "median_slip_mm_successes": float(np.median(slip[ok])),
                         "cpu_s_per_check": float(np.mean([rows[k]["cpu_s"] for k in keys]))}
        if a.volume:
            seeds = sorted({k[0] for k in keys})[::a.every]
            vols = np.array([kept_volume(os.path.join(a.volume, s, f"{seed}.npz")) for seed in seeds])
            out[s]["under"]["column_volume_kept"] = float(vols[:, 1].sum() / vols[:, 0].sum())
            out[s]["under"]["column_volume_rounds"] = len(seeds)
    write_json_atomic(a.out, {**out, "provenance": provenance()})
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
