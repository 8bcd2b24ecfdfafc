r"""One-off diagnosis (issue 25, round 10): would a second critic, one the planner did not choose with, rank the
executed grasps better than the critic that chose them?

Re-runs rounds of an ``evaluate`` folder (same seeds, planner, critic, rule: the same rounds, checked against the
folder's episodes) and scores every executed grasp, on the depth image it was planned on, with each critic named
(``name=path``; a path may be an ensemble ``A,B``). The selecting critic's P is the one the round records. Picking
the best of many candidates by one critic biases that critic's P upwards on the chosen grasp (the winner's curse);
a critic that did not choose does not have that bias.

``perturb`` re-runs the rounds with a miss the same way and, before each executed grasp, executes it and ``K``
copies of it moved by up to ± 2 mm in x and y and turned by up to ± 3° in copies of the world
(``GraspExecutor.shadow``, as ``sim-oracle`` looks ahead): how many of the copies hold says whether an outcome
rests on a knife edge, which no critic reading a depth image could rank.

``grid`` reads an ``evaluate`` folder's episodes only: the grid's grasps against the network's candidates.

``summary`` pools such files: per critic (and for the mean logit of some), the AUC of its P for success vs failure
over the executed attempts, overall and for the grid's and the network's candidates apart.

Usage (round 10: the 31 rounds of the held-out ``pile`` run with a miss and every 8th of the others, in two
processes)::

    python docs/judge/replay.py run docs/dense/runs/pile_heldout OUT.json FIRST:STOP|SEED,SEED,... \
        c6=ranet/weights/candidates/critic_c6.safetensors c7=ranet/weights/candidates/critic_c7.safetensors
    python docs/judge/replay.py summary docs/judge/judges_pile_heldout.json docs/judge/replay_a.json \
        docs/judge/replay_b.json
    # the same 65 rounds, shipped critic and critics 6 and 7, each also robust (moved 3 px / turned 10 deg)
    python docs/judge/replay.py summary docs/judge/judges_robust_pile_heldout.json docs/judge/replay_robust.json
    python docs/judge/replay.py perturb docs/dense/runs/pile_heldout docs/judge/perturb_pile_heldout.json 6
    python docs/judge/replay.py perturb-summary docs/judge/perturb_pile_heldout.json OUT.json  # figures again
    python docs/judge/replay.py grid docs/dense/runs/pile_heldout docs/judge/grid_pile_heldout.json
"""

import json
import math
import os
import sys

os.environ.setdefault("MUJOCO_GL", "egl")
sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", ".."))

from ranet.provenance import provenance  # noqa: E402


def moved(u: float, v: float, a: float, w: float, px: float = 3.0, deg: float = 10.0) -> list[tuple]:
    """The grasp, then moved ``px`` along the closing direction and across it both ways, and turned ± ``deg``
    (as ``docs/rank/diagnose.py offline``'s robust score)."""
    c, s = math.cos(a), -math.sin(a)
    offs = [(0, 0, 0), (px, 0, 0), (-px, 0, 0), (0, px, 0), (0, -px, 0), (0, 0, deg), (0, 0, -deg)]
    return [(u + dc * c - dj * s, v + dc * s + dj * c, a + math.radians(da), w) for dc, dj, da in offs]


def _run_traced(cfg: dict, seed: int, traced, planned=None) -> None:
    """The round of an ``evaluate`` folder's ``cfg`` at ``seed``, with ``traced(rnd, execute, chosen, t)`` in place of
    its executor's ``execute`` and ``planned(plan, frame, view, rng)`` of its planner's ``plan``."""
    from pipelines.picking.config import RoundConfig
    from pipelines.picking.round import Round

    rnd = Round(RoundConfig(scene=cfg["scene"], planner=cfg["planner"], seed=seed, families=cfg["families"],
                            checkpoint=cfg["checkpoint"], critic=cfg["critic"], collision_check=cfg["collision_check"]))
    plan, execute = rnd.planner.plan, rnd.executor.execute
    rnd.executor.execute = lambda chosen, t=None: traced(rnd, execute, chosen, t)
    if planned is not None:
        rnd.planner.plan = lambda frame, view, rng: planned(plan, frame, view, rng)
    try:
        rnd.run()
    finally:
        rnd.close()


def replay_round(cfg: dict, seed: int, judges: dict) -> list[dict]:
    import numpy as np

    from pipelines.picking.planners.base import fill_depth_or_raise

    seen, rows = {}, []

    def planned(plan, frame, view, rng):
        seen["depth"], seen["rgb"] = fill_depth_or_raise(frame.depth), frame.rgb
        return plan(frame, view, rng)

    def traced(rnd, execute, chosen, t):
        g = chosen.grasp
        key = [(g.image["u"], g.image["v"], g.image["angle"], g.image["width_px"])]
        row = {"seed": seed, "quality": float(g.quality), "grid": g.image.get("network_quality", 1.0) == 0.0}
        for n, j in judges.items():  # at the grasp, then at it moved 3 px along and across the jaw and turned 10 deg
            p = j.score(seen["depth"], moved(*key[0]), seen["rgb"])
            z = np.log(np.clip(p, 1e-6, 1 - 1e-6) / np.clip(1 - p, 1e-6, 1))
            row.update({n: float(p[0]), f"{n}_robust_mean": float(1 / (1 + np.exp(-z.mean()))),
                        f"{n}_robust_min": float(p.min())})
        res = execute(chosen, t)
        rows.append({**row, "success": not res.reason, "diagnosis": res.diagnosis})
        return res

    _run_traced(cfg, seed, traced, planned)
    return rows


def run(run: str, out: str, span: str, *named: str) -> None:
    from pipelines.common.files import write_json_atomic
    from ranet.critic import Critic

    cfg = json.load(open(os.path.join(run, "summary.json")))["config"]
    episodes = {e["seed"]: e for e in map(json.loads, open(os.path.join(run, "episodes.jsonl")))}
    order = sorted(episodes)
    if ":" in span:
        first, stop = map(int, span.split(":"))
        seeds = order[first:stop]
    else:
        seeds = [int(x) for x in span.split(",")]
    judges = {n: Critic(p) for n, p in (s.split("=", 1) for s in named)}
    rows, same = [], 0
    for seed in seeds:
        got = replay_round(cfg, seed, judges)
        same += [r["success"] for r in got] == [a["success"] for a in episodes[seed]["attempts"]]
        rows += got
        print(seed, len(got), same, flush=True)
    write_json_atomic(out, {"run": run, "span": span, "judges": dict(s.split("=", 1) for s in named),
                            "rounds_same_outcomes": same, "attempts": rows, "provenance": provenance()})


def perturb(run: str, out: str, k: str) -> None:
    import dataclasses

    import numpy as np

    from pipelines.common.files import write_json_atomic

    cfg = json.load(open(os.path.join(run, "summary.json")))["config"]
    episodes = [json.loads(line) for line in open(os.path.join(run, "episodes.jsonl"))]
    seeds = [e["seed"] for e in episodes if not all(a["success"] for a in e["attempts"])]
    rng, rows = np.random.default_rng(0), []
    for seed in seeds:
        def traced(rnd, execute, chosen, t, seed=seed):
            g, held = chosen.grasp, []
            for j in range(int(k) + 1):  # j = 0: the grasp itself, which must do what the real attempt does
                dx, dy, dyaw = (0.0, 0.0, 0.0) if j == 0 else (*rng.uniform(-0.002, 0.002, 2),
                                                                 math.radians(rng.uniform(-3, 3)))
                moved = dataclasses.replace(g, position=g.position + np.array([dx, dy, 0.0]), yaw=g.yaw + dyaw)
                shadow = rnd.executor.shadow()
                mo = chosen if j == 0 else next(iter(shadow.motions([moved], rnd.arm.q())), (None, None))[1]
                held.append(None if mo is None else bool(shadow.execute(mo).success))
            res = execute(chosen, t)
            rows.append({"seed": seed, "quality": float(g.quality), "success": not res.reason,
                         "diagnosis": res.diagnosis, "shadow_same": held[0] == (not res.reason),
                         "moved_held": sum(h is True for h in held[1:]), "moved_tried": sum(h is not None
                                                                                          for h in held[1:])})
            return res

        _run_traced(cfg, seed, traced)
        print(seed, [(r["success"], r["moved_held"], r["moved_tried"]) for r in rows if r["seed"] == seed], flush=True)
    write_json_atomic(out, {**perturb_figures(run, len(seeds), int(k), rows), "provenance": provenance()})
    perturb_summary(out, out)


def perturb_figures(run: str, rounds: int, copies: int, rows: list[dict]) -> dict:
    """What ``perturb``'s rows say: how often the moved copies held after a success and after a failure, and the
    AUC for success vs failure of the fraction of copies that held (a score only the simulator can give) against
    that of the grasp's quality, on the same attempts."""
    import numpy as np

    from ranet.ranking import rank_auc

    ok = np.array([r["success"] for r in rows])
    frac = np.array([r["moved_held"] / max(r["moved_tried"], 1) for r in rows])
    return {"run": run, "rounds": rounds, "copies": copies, "attempts": len(rows),
            "shadow_same": sum(r["shadow_same"] for r in rows),
            "moved_held_after_success": float(frac[ok].mean()), "moved_held_after_failure": float(frac[~ok].mean()),
            "failures_whose_copies_mostly_hold": int((frac[~ok] >= 0.5).sum()), "failures": int((~ok).sum()),
            "auc_moved_held_fraction": rank_auc(frac, ok),
            "auc_quality": rank_auc(np.array([r["quality"] for r in rows]), ok), "rows": rows}


def perturb_summary(path: str, out: str) -> None:
    """``perturb``'s figures again from its rows (``path``), into ``out``."""
    from pipelines.common.files import write_json_atomic

    d = json.load(open(path))
    result = perturb_figures(d["run"], d["rounds"], d["copies"], d["rows"])
    write_json_atomic(out, {**result, "provenance": d["provenance"]})
    print(json.dumps({k: v for k, v in result.items() if k != "rows"}, indent=1))


def grid(run: str, out: str) -> None:
    """From an ``evaluate`` folder's episodes alone: how often ``ranet-dense``'s grid grasps (network quality 0) and
    the network's candidates held, their median P, and the AUC with the grid's logit lowered by a fixed offset."""
    import numpy as np

    from pipelines.common.files import write_json_atomic
    from ranet.ranking import rank_auc

    att = [a for line in open(os.path.join(run, "episodes.jsonl")) for a in json.loads(line)["attempts"]]
    ok = np.array([a["success"] for a in att])
    p = np.clip(np.array([a["grasp"]["quality"] for a in att]), 1e-6, 1 - 1e-6)
    g = np.array([a["grasp"].get("network_quality", 1.0) == 0.0 for a in att])
    z = np.log(p / (1 - p))
    result = {"run": run, "attempts": len(att), "grid_attempts": int(g.sum()),
              "grid_success": float(ok[g].mean()), "network_success": float(ok[~g].mean()),
              "grid_median_p": float(np.median(p[g])), "network_median_p": float(np.median(p[~g])),
              "auc_with_grid_offset": {str(d): rank_auc(z - d * g, ok) for d in (0.0, 0.5, 1.0, 2.0, 4.0)}}
    write_json_atomic(out, {**result, "provenance": provenance()})
    print(json.dumps(result, indent=1))


def summary(out: str, *parts: str) -> None:
    import numpy as np

    from pipelines.common.files import write_json_atomic
    from ranet.ranking import rank_auc

    docs = [json.load(open(p)) for p in parts]
    rows = [r for d in docs for r in d["attempts"]]
    ok, grid = np.array([r["success"] for r in rows]), np.array([r["grid"] for r in rows])

    def logit(k):
        p = np.clip(np.array([r[k] for r in rows]), 1e-6, 1 - 1e-6)
        return np.log(p / (1 - p))

    judges = ["quality", *(k for k in rows[0] if k not in ("seed", "quality", "grid", "success", "diagnosis"))]
    scores = {k: logit(k) for k in judges}
    for combo in (("quality", "c7"), ("quality", "c6"), ("c6", "c7"), ("quality", "c5", "c6", "c7"),
                  ("shipped", "robust")):
        if all(k in scores for k in combo):
            scores[" + ".join(combo)] = sum(logit(k) for k in combo) / len(combo)
    auc = {k: {"all": rank_auc(z, ok), "grid": rank_auc(z[grid], ok[grid]), "network": rank_auc(z[~grid], ok[~grid])}
           for k, z in scores.items()}
    result = {"run": docs[0]["run"], "judges": docs[0]["judges"], "note": "quality: the selecting critic's P",
              "rounds": len({r["seed"] for r in rows}),
              "rounds_same_outcomes": sum(d["rounds_same_outcomes"] for d in docs),
              "attempts": len(rows), "failures": int((~ok).sum()), "grid_attempts": int(grid.sum()),
              "grid_success": float(ok[grid].mean()), "network_success": float(ok[~grid].mean()), "auc": auc}
    write_json_atomic(out, {**result, "provenance": provenance()})
    print(json.dumps(result, indent=1))


if __name__ == "__main__":
    {"run": run, "summary": summary, "perturb": perturb, "perturb-summary": perturb_summary,
     "grid": grid}[sys.argv[1]](*sys.argv[2:])
