r"""Issue 25, round 19: what the looks from under the table change in the twin's verdicts (``docs/under/run.sh``).

For each set and each twin (plain: round 18's static rows of the same attempts; ``under``; ``target``): the attempts
and misses, the misses that hold in all 7 trials, the attempts whose all-7 verdict differs from the plain twin's,
the median slip of the misses and of the successes, and the check's CPU seconds.

    python docs/under/summary.py OUT.json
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


def _lines(pattern: str) -> dict:
    paths = sorted(glob.glob(os.path.join(ROOT, pattern)))
    return {(r["seed"], r["attempt"]): r for p in paths for r in map(json.loads, open(p))}


def main() -> None:
    import numpy as np

    from pipelines.common.files import write_json_atomic
    from ranet.provenance import provenance

    out = {}
    for s in PLAIN:
        carved = {t: _lines(CARVED[s].format(t)) for t in ("under", "target")}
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
    write_json_atomic(sys.argv[1], {**out, "provenance": provenance()})
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
