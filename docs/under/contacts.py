r"""Issue 25, round 24a: how the pads touch the grasped object, on the true state and on its columns (a privileged
diagnostic, paired on the same attempts).

Round 21 found that the arm's check falls from 0.95 to 0.74 when the grasped object alone is replaced by its
privileged columns, and that grasps which slip out of the true object in the lift (turning a median 37 degrees in the
pads) hold on the columns (6 degrees). Rounds 22-23 found that neither the slope of the columns' sides, nor their
feet, nor the hidden parts, nor the slab is the reason. One thing the columns change that none of those did is the
contact itself: a pad closing on a wall of tile pieces touches it at many points spread over the pad, which resists a
turn about the pad's normal with the whole friction times the lever of the spread; a pad on a rounded or slanted true
side touches at one point or along one line. This measures that: before each executed grasp of round 16's held-out
rounds with a miss (the same attempts as rounds 20b-23), the arm's trial as planned is made on ``true`` and on
``columns`` (:mod:`hybrid`'s worlds), and once the fingers have closed, and again at the end of the hold, the
contacts between each pad and the grasped object are counted and their spread on the pad's face measured (the
largest distance between two of them, in the face's plane). One JSON line per attempt (resumable per round).

    python docs/under/contacts.py run heldout|heldoutB OUT.jsonl [--rounds N] [--worlds true,columns]
    python docs/under/contacts.py summary OUT.json ROWS.jsonl... [--worlds true,columns]
"""

import argparse
import json
import os
import sys

os.environ.setdefault("MUJOCO_GL", "egl")
HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
import hybrid  # noqa: E402  (puts the project and docs/calib, docs/twin on the path)

WORLDS = ("true", "columns")  # round 24b: --worlds true,parts (the few convex parts in round 21's world)


def pad_touch(m, d, pads, body: int) -> dict:
    """The contacts between each pad geom of ``pads`` and the body ``body``: their count, and the largest distance
    [mm] between two of them in the plane of the pad's face (its two longest axes), per pad (a list, left first),
    and the summed normal force [N]."""
    import mujoco
    import numpy as np

    counts, spreads, force = [], [], 0.0
    f6 = np.zeros(6)
    for pad in pads:
        R = d.geom_xmat[pad].reshape(3, 3)
        face = np.argsort(m.geom_size[pad])[1:]  # the thin axis is the pad's normal
        pts = []
        for i in range(d.ncon):
            c = d.contact[i]
            other = c.geom2 if c.geom1 == pad else c.geom1 if c.geom2 == pad else -1
            if other >= 0 and m.geom_bodyid[other] == body:
                pts.append((R.T @ (c.pos - d.geom_xpos[pad]))[face])
                mujoco.mj_contactForce(m, d, i, f6)
                force += float(f6[0])
        counts.append(len(pts))
        p = np.asarray(pts).reshape(-1, 2)
        spreads.append(float(1000.0 * max((np.linalg.norm(a - b) for a in p for b in p), default=0.0)))
    return {"n": counts, "spread_mm": spreads, "force_n": force}


def traced_trial(trials, body: int, grasp) -> dict:
    """The arm's trial of ``grasp`` as planned on ``trials``' scene, with :func:`pad_touch` once the fingers have
    closed (``closed``) and at the end of the hold (``held``)."""
    import math

    arm, seen = trials.arm, {}
    close, hold = arm.close_gripper, arm.hold

    def closed(*args, **kwargs):
        out = close(*args, **kwargs)
        seen["closed"] = pad_touch(trials.m, trials.d, arm._pads, body)
        return out

    def held(*args, **kwargs):
        out = hold(*args, **kwargs)
        seen["held"] = pad_touch(trials.m, trials.d, arm._pads, body)
        return out

    arm.close_gripper, arm.hold = closed, held
    try:
        res = trials.trial(grasp.position, float(grasp.yaw), float(grasp.width_m), body)
    finally:
        arm.close_gripper, arm.hold = close, hold
    return {"held_trial": bool(res.success), "turn_deg": None if res.turn_rad is None else math.degrees(res.turn_rad),
            **seen}


def run(a) -> None:
    import torch
    from collect import ROUND16_SETS, default_round, round16, same_as_round16, trace_round

    torch.set_num_threads(1)
    keep = {json.loads(line)["seed"] for line in open(hybrid.MISS_ROUNDS) if json.loads(line)["set"] == a.set}
    done = {json.loads(line)["seed"] for line in open(a.out)} if os.path.exists(a.out) else set()
    committed, seeds = round16(a.set, 200, "0/1", lambda s: s not in keep or s in done)
    for seed in seeds[:a.rounds or None]:
        rnd = default_round(seed, ROUND16_SETS[a.set])
        looks = hybrid.Looks(rnd.scene.model)

        def before(at, looks=looks):
            worlds = hybrid.built_worlds(at, looks, a.worlds.split(","))
            return {w: traced_trial(t, body, at.chosen.grasp) if body > 0 else None for w, (t, body) in worlds.items()}

        rows = trace_round(rnd, seed, before)
        looks.close()
        same_as_round16(rows, committed, a.set, seed)
        with open(a.out, "a") as f:
            for r in rows:
                f.write(json.dumps({"set": a.set, **r}) + "\n")
        print(seed, len(rows), flush=True)


def summary(a) -> None:
    import numpy as np

    from pipelines.common.files import write_json_atomic
    from ranet.provenance import provenance

    rows = [json.loads(line) for p in a.rows for line in open(p)]
    worlds = a.worlds.split(",")
    rows = [r for r in rows if all(r.get(w) and "closed" in r[w] for w in worlds)]

    def stats(sel):
        out = {"attempts": len(sel)}
        for w in worlds:
            for when in ("closed", "held"):
                got = [r[w][when] for r in sel if when in r[w]]
                if not got:
                    continue
                out[f"{w} {when}: contacts per pad (median)"] = float(np.median([np.mean(g["n"]) for g in got]))
                out[f"{w} {when}: spread on the pad [mm] (median)"] = float(
                    np.median([np.mean(g["spread_mm"]) for g in got]))
                out[f"{w} {when}: normal force [N] (median)"] = float(np.median([g["force_n"] for g in got]))
            turns = [r[w]["turn_deg"] for r in sel if r[w]["turn_deg"] is not None]
            out[f"{w}: turn [deg] (median)"] = float(np.median(turns)) if turns else None
            out[f"{w}: the trial holds"] = float(np.mean([r[w]["held_trial"] for r in sel]))
        return out

    slipped = [r for r in rows if not r["success"] and r["diagnosis"] == "slipped-in-lift"]
    result = {"the loop's successes": stats([r for r in rows if r["success"]]),
              "the loop's misses": stats([r for r in rows if not r["success"]]),
              "the loop's misses that slipped in the lift": stats(slipped),
              "provenance": provenance()}
    write_json_atomic(a.out, result)
    print(json.dumps(result, indent=1))


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    sub = p.add_subparsers(dest="cmd", required=True)
    r = sub.add_parser("run")
    r.add_argument("set", choices=hybrid.SETS)
    r.add_argument("out")
    r.add_argument("--rounds", type=int, default=0, help="only the first ROUNDS rounds with a miss (0: all)")
    s = sub.add_parser("summary")
    s.add_argument("out")
    s.add_argument("rows", nargs="+")
    for q in (r, s):
        q.add_argument("--worlds", default=",".join(WORLDS), help=f"some of {', '.join(hybrid.WORLDS)}")
    a = p.parse_args()
    if any(w not in hybrid.WORLDS for w in a.worlds.split(",")):
        p.error(f"--worlds: some of {', '.join(hybrid.WORLDS)}")
    {"run": run, "summary": summary}[a.cmd](a)


if __name__ == "__main__":
    main()
