r"""Issue 25, rounds 13-14: how well a perfect twin could rank the executed grasps (a privileged diagnostic).

For every round of round 12's rows with a miss (``docs/calib/rows/``), the round is re-run (the same seeds, planner
and rule: the same attempts) and, before each executed grasp, the grasp is tried with the floating gripper on the
*true* world state (the simulator's objects, their poses, masses and shapes), as planned and in 6 moved copies
(±2 mm, ±3°), with the twin's timing. That is the twin check with nothing unknown: its AUC bounds what a better twin
of the depth image could give. Nothing of this runs in a planner.

    python docs/twin/ceiling.py run seen|heldout OUT.jsonl        # resumable
    python docs/twin/ceiling.py summary OUT.json NAME=CEILING.jsonl ... [--calibrator CAL.json]

Round 14 keeps each check's slip (how far the object slid in the pads) too, and ``--calibrator`` gives a calibrator
fitted on the twin's checks the true state's in their place.

Round 15: ``run --hand arm`` makes the same checks with the arm itself (the twin's ``ArmTrials``: the loop's IK,
straight descent, close, lift and hold, from the pre-grasp pose) on the true state, and records whether the grasp as
planned held (``true_nominal``: does the trial reproduce the loop's outcome?). ``hands`` compares, on the same
attempts, the check of each hand on the true state and on the depth image's twin (``docs/twin/score.py --hand arm
--seeds-of CEILING.jsonl`` scores the twin's):

    python docs/twin/ceiling.py run seen|heldout OUT.jsonl --hand arm
    python docs/twin/ceiling.py hands OUT.json NAME=FLOATING_TRUE.jsonl,ARM_TRUE.jsonl,ARM_TWIN.jsonl ...
"""

import argparse
import glob
import json
import os
import sys

os.environ.setdefault("MUJOCO_GL", "egl")
ROOT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..")
sys.path.insert(0, ROOT)
sys.path.insert(0, os.path.join(ROOT, "docs", "calib"))

ROWS = {"seen": ("docs/calib/rows/seen_pile_3000000", "docs/twin/rows/seen.jsonl"),
        "heldout": ("docs/calib/rows/heldout_pile_2000000", "docs/twin/rows/heldout.jsonl")}


def _rows(name):
    stem, _ = ROWS[name]
    return [json.loads(line) for p in sorted(glob.glob(os.path.join(ROOT, stem + ".part*.jsonl"))) for line in open(p)]


def under_grasp(frame, grasp) -> int:
    """The body id the segmentation of ``frame`` shows under the grasp's image point (<= 0: none)."""
    seg = frame.segmentation
    u, v = int(round(grasp.image["u"])), int(round(grasp.image["v"]))
    return int(seg[v, u]) if 0 <= v < seg.shape[0] and 0 <= u < seg.shape[1] else -1


def each_attempt(name: str, out_path: str, check) -> None:
    """Re-run the rounds of ``name``'s rows with a miss (the same seeds, planner and rule: the same attempts) and,
    before each executed grasp, ``check(round, grasp, index)`` gives fields of its line; one JSON line per attempt,
    with its outcome, written per round (resumable: rounds already in ``out_path`` are skipped)."""
    import torch
    from collect import SEEN_HOUSEHOLD, default_round, trace_round

    torch.set_num_threads(1)
    families = "held-out" if name == "heldout" else SEEN_HOUSEHOLD
    seeds = sorted({r["seed"] for r in _rows(name) if not r["success"]})
    done = {json.loads(line)["seed"] for line in open(out_path)} if os.path.exists(out_path) else set()
    with open(out_path, "a") as out:
        for seed in (s for s in seeds if s not in done):
            rows = trace_round(default_round(seed, families), seed, lambda at: check(at.rnd, at.chosen.grasp, at.index))
            for r in rows:
                out.write(json.dumps(r) + "\n")
            out.flush()
            print(seed, len(rows), flush=True)


def run(a) -> None:
    import numpy as np

    from pipelines.picking.planners.twin import NOT_CHECKED, ArmTrials, TwinConfig, check_trials
    from pipelines.picking.trials import GraspTrials, TrialTiming, copy_scene, render_observation

    cfg = TwinConfig(hand=a.hand)
    arm = a.hand == "arm"

    def check(rnd, g, index):
        copy = copy_scene(rnd.scene, arm)
        body = under_grasp(render_observation(copy), g)
        result, each = NOT_CHECKED, []
        if body > 0:
            trials = ArmTrials(copy) if arm else GraspTrials(copy, TrialTiming(lift_s=cfg.lift_s, hold_s=cfg.hold_s))
            result = check_trials(trials, body, g, np.random.default_rng(index), cfg, each)
        nominal = bool(each) and each[0].success  # the grasp as planned
        return {"true_twin": result.held, "true_slip_mm": result.slip_mm,
                **({"true_nominal": nominal} if arm else {})}

    each_attempt(a.set, a.out, check)


def summary(a) -> None:
    import numpy as np

    from pipelines.common.files import write_json_atomic
    from ranet.provenance import provenance
    from ranet.ranking import rank_auc

    result = {}
    for spec in a.files:
        name, path = spec.split("=", 1)
        rows = {(r["seed"], r["attempt"]): r for r in _rows(name)}
        twin = {(t["seed"], t["attempt"]): t["twin"] for t in map(json.loads, open(os.path.join(ROOT, ROWS[name][1])))}
        got = [json.loads(line) for line in open(path)]
        same = all(rows[(c["seed"], c["attempt"])]["success"] == c["success"] for c in got)
        ok = np.array([c["success"] for c in got])
        keys = [(c["seed"], c["attempt"]) for c in got]
        q = np.array([rows[k]["quality"] for k in keys])
        tie = 1e-3 * np.clip(q, 0, 1)  # ties broken by the critic's P (below a 1/7 step)
        true_t, t = np.array([c["true_twin"] for c in got]), np.array([twin[k] for k in keys])
        result[name] = {"file": os.path.relpath(path, ROOT), "rounds": len({c["seed"] for c in got}),
                        "attempts": len(got), "failures": int((~ok).sum()), "outcomes_as_rows": same,
                        "auc": {"quality": rank_auc(q, ok), "twin": rank_auc(t, ok),
                                "twin, then quality": rank_auc(t + tie, ok), "true state": rank_auc(true_t, ok),
                                "true state, then quality": rank_auc(true_t + tie, ok)},
                        "twin_agrees_all_held": float(np.mean((t == 1) == (true_t == 1)))}
        if a.calibrator and "true_slip_mm" in got[0]:  # round 14: the slip, and the calibrator on either check
            from collect import _rows as calib_rows
            from collect import _with_judge

            from ranet.calibrator import Calibrator

            d = json.load(open(a.calibrator))
            cal = Calibrator.from_json(d, a.calibrator)
            stem = os.path.join(ROOT, ROWS[name][0])
            full = {(r["seed"], r["attempt"]): r for r in _with_judge(
                calib_rows(sorted(glob.glob(stem + ".part*.jsonl")), [os.path.join(ROOT, ROWS[name][1])]),
                d.get("judge_name") or "robust")}
            twin_rows = [full[k] for k in keys]
            true_rows = [{**full[k], "twin": c["true_twin"], "twin_slip_mm": c["true_slip_mm"]}
                         for k, c in zip(keys, got, strict=True)]
            result[name]["auc"].update({
                "twin slip": rank_auc(-np.array([r["twin_slip_mm"] for r in twin_rows]), ok),
                "true state slip": rank_auc(-np.array([c["true_slip_mm"] for c in got]), ok),
                "calibrated, twin": rank_auc(cal.logits(twin_rows), ok),
                "calibrated, true state": rank_auc(cal.logits(true_rows), ok)})
            result[name]["calibrator"] = os.path.relpath(a.calibrator, ROOT)
    write_json_atomic(a.out, {"runs": result, "provenance": provenance()})
    print(json.dumps(result, indent=1))


def hands(a) -> None:
    """The check of each hand on the true state and on the twin, on the attempts all three files have (the
    floating gripper's on the twin: ``docs/twin/rows``): AUC (held; slip, less is better) with its 95 % interval over
    rounds, how many misses held in all 7 trials, and how often the arm's trial as planned ends as the loop did."""
    import numpy as np
    from collect import _round_bootstrap

    from pipelines.common.files import write_json_atomic
    from ranet.provenance import provenance
    from ranet.ranking import rank_auc

    def load(path):
        return {(r["seed"], r["attempt"]): r for r in map(json.loads, open(path))}

    result = {}
    for spec in a.files:
        name, paths = spec.split("=", 1)
        true_f, true_a, twin_a = map(load, paths.split(","))
        twin_f = load(os.path.join(ROOT, ROWS[name][1]))
        keys = sorted(set(true_f) & set(true_a) & set(twin_a))
        ok = np.array([twin_f[k]["success"] for k in keys])
        if any(d[k]["success"] != twin_f[k]["success"] for d in (true_f, true_a, twin_a) for k in keys):
            sys.exit(f"{name}: the files disagree on an attempt's outcome: not the same rounds")
        checks = {"floating gripper, twin": [(twin_f[k]["twin"], twin_f[k]["twin_slip_mm"]) for k in keys],
                  "arm, twin": [(twin_a[k]["twin"], twin_a[k]["twin_slip_mm"]) for k in keys],
                  "floating gripper, true state": [(true_f[k]["true_twin"], true_f[k]["true_slip_mm"]) for k in keys],
                  "arm, true state": [(true_a[k]["true_twin"], true_a[k]["true_slip_mm"]) for k in keys]}
        rows = [{"seed": k[0]} for k in keys]
        out = {"rounds": len({k[0] for k in keys}), "attempts": len(keys), "failures": int((~ok).sum()), "checks": {}}
        for label, c in checks.items():
            held, slip = np.array(c).T
            out["checks"][label] = {
                "held": rank_auc(held, ok), "held_ci": _round_bootstrap(rows, held, ok),
                "slip": rank_auc(-slip, ok), "slip_ci": _round_bootstrap(rows, -slip, ok),
                "misses_all_held": int(((held == 1) & ~ok).sum()), "successes_all_held": int(((held == 1) & ok).sum())}
        out["arm_nominal_as_loop"] = float(np.mean([true_a[k]["true_nominal"] == true_a[k]["success"] for k in keys]))
        out["files"] = [os.path.relpath(p, ROOT) for p in paths.split(",")]
        result[name] = out
    write_json_atomic(a.out, {"runs": result, "provenance": provenance()})
    print(json.dumps(result, indent=1))


if __name__ == "__main__":
    from pipelines.picking.planners.twin import HANDS, TwinConfig

    p = argparse.ArgumentParser()
    sub = p.add_subparsers(dest="cmd", required=True)
    r = sub.add_parser("run")
    r.add_argument("set", choices=tuple(ROWS))
    r.add_argument("out")
    r.add_argument("--hand", choices=HANDS, default=TwinConfig.hand)
    h = sub.add_parser("hands")
    h.add_argument("out")
    h.add_argument("files", nargs="+")
    s = sub.add_parser("summary")
    s.add_argument("out")
    s.add_argument("files", nargs="+")
    s.add_argument("--calibrator", default="", help="also the AUC of this calibrator (with the twin's features) on "
                                                    "the twin's checks and on the true state's")
    a = p.parse_args()
    {"run": run, "summary": summary, "hands": hands}[a.cmd](a)
