r"""Issue 25, round 20b: does the shape inside a column's tile matter? The arm-and-free-neighbours twins of round 20
again with columns of 1 px (about 1.5 mm on the table) instead of 2, on the held-out rounds with a miss only (a paired
comparison on the same attempts; the finer twin costs about 2.7x the CPU).

    python docs/under/fine.py seeds OUT.jsonl      # the rounds with a miss among the first 200 of each set
    python docs/under/fine.py summary OUT.json     # each twin's AUC on those rounds' attempts, both tiles
    python docs/under/fine.py paired OUT.json LABEL=ROWS ...   # any twins' rows, on the first one's attempts
"""

import json
import os
import sys

ROOT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..")
sys.path.insert(0, ROOT)
sys.path.insert(0, os.path.join(ROOT, "docs", "calib"))

SETS = ("seen", "heldout", "heldoutB")
CHECKED = ("heldout", "heldoutB")  # the sets whose rounds with a miss were checked at 1 px (for time)
ROUNDS = 200
TWINS = {"arm_free_plain": "the arm and free neighbours on the plain twin",
         "arm_free_target": "the arm and free neighbours, carved by the grasped object's own look, its true mass"}


def _committed(name: str) -> list[dict]:
    rows = [json.loads(line) for line in open(os.path.join(ROOT, "docs", "armlabels", "rows", f"{name}.part0.jsonl"))]
    first = set(sorted({r["seed"] for r in rows})[:ROUNDS])
    return [r for r in rows if r["seed"] in first]


def seeds(out: str) -> None:
    with open(out, "w") as f:
        for name in SETS:
            for s in sorted({r["seed"] for r in _committed(name) if not r["success"]}):
                f.write(json.dumps({"seed": s, "set": name}) + "\n")


def _rows(pattern: str) -> dict:
    import glob

    return {(r["seed"], r["attempt"]): r for p in sorted(glob.glob(os.path.join(ROOT, pattern)))
            for r in map(json.loads, open(p))}


def auc_block(sources: dict, name: str, keys_of: str | None = None) -> dict:
    """On the attempts of the rows of ``sources[keys_of]`` (default: the first source), for each ``{label: pattern}``
    of ``sources`` (JSON-lines rows of twin checks): the check with ties broken by the critic's P and the slip alone
    (AUC, 95 % interval over rounds), the misses that hold in all 7 trials and the CPU per check. ``name`` (the set)
    names it in the error when a source does not cover those attempts."""
    import numpy as np
    from collect import _round_bootstrap

    from ranet.calibrator import logit
    from ranet.ranking import rank_auc

    rows = {label: _rows(pattern) for label, pattern in sources.items()}
    keys = sorted(rows[keys_of or next(iter(sources))])
    res = {"rounds": len({k[0] for k in keys}), "attempts": len(keys)}
    for label, have in rows.items():
        if any(k not in have for k in keys):
            sys.exit(f"{name}: the rows of {label!r} ({sources[label]}) do not cover the rounds with a miss")
        r = [have[k] for k in keys]
        ok = np.array([x["success"] for x in r])
        held = np.array([x["twin"] for x in r])
        z = held + 1e-3 * logit([x["quality"] for x in r]) / 20  # the twin, ties broken by the critic's P
        slip = -np.log1p([x["twin_slip_mm"] for x in r])
        res.setdefault("misses", int((~ok).sum()))
        res[label] = {
            "twin, then quality": rank_auc(z, ok), "twin, then quality_ci": _round_bootstrap(r, z, ok),
            "twin slip": rank_auc(slip, ok), "twin slip_ci": _round_bootstrap(r, slip, ok),
            "misses_held_in_all_7": int(((held == 1.0) & ~ok).sum()),
            "cpu_s_per_check": float(np.mean([x["cpu_s"] for x in r]))}
    return res


def summary(out: str) -> None:
    from pipelines.common.files import write_json_atomic
    from ranet.provenance import provenance

    result = {}
    for name in CHECKED:
        sources = {f"{label}, {tile}": f"docs/under/rows/{pre}{t}/{name}.jsonl"
                   for t, label in TWINS.items() for tile, pre in (("2 px", ""), ("1 px", "fine_"))}
        result[name] = auc_block(sources, name, keys_of=f"{next(iter(TWINS.values()))}, 1 px")
    write_json_atomic(out, {**result, "provenance": provenance()})
    print(json.dumps(result, indent=1))


def paired(out: str, *named: str) -> None:
    """``LABEL=ROWS`` for each twin: their :func:`auc_block` on each checked set, on the attempts of the first one's
    rows (``docs/under/rows/<ROWS>/<set>.jsonl``)."""
    from pipelines.common.files import write_json_atomic
    from ranet.provenance import provenance

    if not named or any("=" not in n for n in named):
        sys.exit("usage: python docs/under/fine.py paired OUT.json LABEL=ROWS ...")
    stems = dict(n.rsplit("=", 1) for n in named)
    result = {name: auc_block({label: f"docs/under/rows/{stem}/{name}.jsonl" for label, stem in stems.items()}, name)
              for name in CHECKED}
    write_json_atomic(out, {**result, "provenance": provenance()})
    print(json.dumps(result, indent=1))


if __name__ == "__main__":
    if len(sys.argv) < 3 or sys.argv[1] not in ("seeds", "summary", "paired") or (
            sys.argv[1] != "paired" and len(sys.argv) != 3):
        sys.exit("usage: python docs/under/fine.py seeds|summary OUT | paired OUT LABEL=ROWS ...")
    {"seeds": seeds, "summary": summary, "paired": paired}[sys.argv[1]](*sys.argv[2:])
