r"""One-off diagnosis (issue 25, round 6): does the arm's attempt agree with the floating-gripper trial of the same
grasp in the same state? The trials are every label of the network and the critic; where the two disagree, the label
is wrong for the arm. Round 7 trials each grasp a second time with the arm's lift timing (``trial_arm_lift``,
``pipelines.picking.trials.ARM_LIFT_S``) and a third time with that lift and the arm's 0.3 s hold
(``trial_arm_lift_hold``), and reports the three agreements.

Before each attempt of an ``evaluate``-like round (the shipped network and critic, ``--collision-check observed``), the
objects' poses and velocities are copied into a floating-gripper scene built from the same seed (the same objects),
and the chosen grasp is trialled there as ``make_dataset`` trials it (``exact`` physics, plus 4 trials jittered by
up to 2 mm and 0.05 rad). Then the arm executes it. It wraps ``GraspExecutor.execute`` for that, so it is a
diagnosis, not part of the loop.

Usage (two processes, the rows of both go into one summary)::

    python docs/labels/label_agreement.py run pile held-out 2000000 60 /tmp/agree0.jsonl
    python docs/labels/label_agreement.py run pile held-out 2000060 60 /tmp/agree1.jsonl
    python docs/labels/label_agreement.py summary docs/labels/agreement_pile_heldout.json \
        /tmp/agree0.jsonl /tmp/agree1.jsonl
"""

import collections
import json
import os
import sys

os.environ.setdefault("MUJOCO_GL", "egl")
sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", ".."))

import mujoco  # noqa: E402
import numpy as np  # noqa: E402

from pipelines.picking import execute as ex  # noqa: E402
from pipelines.picking.config import RoundConfig  # noqa: E402
from pipelines.picking.round import Round  # noqa: E402
from pipelines.picking.trials import ARM_LIFT_S, GraspTrials, TrialTiming, build_trial_scene  # noqa: E402


def run(scene: str, families: str, seed0: int, rounds: int, path: str, critic: str | None = None) -> None:
    rows, ctx = [], {}
    execute = ex.GraspExecutor.execute

    def traced(self, mo, t=None):
        ts, arm = ctx["trial_scene"], self.scene
        for o, o2 in zip(arm.objects, ts.objects, strict=True):
            ts.data.qpos[o2.qpos_adr:o2.qpos_adr + 7] = arm.data.qpos[o.qpos_adr:o.qpos_adr + 7]
            d1 = arm.model.jnt_dofadr[arm.model.body_jntadr[o.body_id]]
            d2 = ts.model.jnt_dofadr[ts.model.body_jntadr[o2.body_id]]
            ts.data.qvel[d2:d2 + 6] = arm.data.qvel[d1:d1 + 6]
        mujoco.mj_forward(ts.model, ts.data)
        target, _ = self._target(mo.grasp)
        rec = {}
        if target is not None:
            body = ts.objects[arm.objects.index(target)].body_id
            g, trials, rng = mo.grasp, GraspTrials(ts, physics="exact"), np.random.default_rng(0)
            # both start from this state: a GraspTrials keeps the state it was made in as the one every trial resets to
            arm_timed = GraspTrials(ts, TrialTiming(lift_s=ARM_LIFT_S), physics="exact")  # round 7's labels
            arm_held = GraspTrials(ts, TrialTiming(lift_s=ARM_LIFT_S, hold_s=ex.HOLD_S), physics="exact")
            r = trials.trial(np.asarray(g.position), g.yaw, g.width_m, body)
            rec["trial"] = [bool(r.success), str(r.reason)]
            rec["jittered"] = [bool(trials.trial(np.asarray(g.position) + np.r_[rng.uniform(-0.002, 0.002, 2), 0.0],
                                                 g.yaw + rng.uniform(-0.05, 0.05), g.width_m, body).success)
                               for _ in range(4)]
            r = arm_timed.trial(np.asarray(g.position), g.yaw, g.width_m, body)
            rec["trial_arm_lift"] = [bool(r.success), str(r.reason)]
            r = arm_held.trial(np.asarray(g.position), g.yaw, g.width_m, body)  # and the arm's hold after it
            rec["trial_arm_lift_hold"] = [bool(r.success), str(r.reason)]
        out = execute(self, mo, t)
        rec.update(arm=bool(out.success), cause=out.diagnosis, quality=float(mo.grasp.quality),
                   shape=out.target.spec.shape if out.target is not None else None)
        rows.append(rec)
        return out

    ex.GraspExecutor.execute = traced
    with open(path, "w") as f:
        for s in range(seed0, seed0 + rounds):
            cfg = RoundConfig(scene=scene, families=families, seed=s, collision_check="observed", critic=critic)
            ctx["trial_scene"] = build_trial_scene(np.random.default_rng(s), cfg.n_objects, scene=scene,
                                                   families=families)
            rnd = Round(cfg)
            try:
                rnd.run()
            finally:
                rnd.close()
            for r in rows:
                f.write(json.dumps({**r, "seed": s}) + "\n")
            f.flush()
            rows.clear()


def summary(out: str, paths: list[str]) -> dict:
    from ranet.provenance import provenance

    rows = [json.loads(line) for p in paths for line in open(p)]
    rows = [r for r in rows if "trial" in r]
    pair = collections.Counter(f"arm {'held' if r['arm'] else 'missed'}, trial {'held' if r['trial'][0] else 'failed'}"
                               for r in rows)
    misses = collections.Counter(f"{r['cause']}: trial {'held' if r['trial'][0] else r['trial'][1]}"
                                 for r in rows if not r["arm"])
    s = {"attempts": len(rows), "arm_held": sum(r["arm"] for r in rows), "trial_held": sum(r["trial"][0] for r in rows),
         "pairs": dict(pair.most_common()), "arm_misses_by_cause_and_trial": dict(misses.most_common()),
         "arm_held_trial_failed_by_trial_verdict": dict(collections.Counter(
             r["trial"][1] for r in rows if r["arm"] and not r["trial"][0]).most_common()),
         "arm_missed_trial_held_jittered_held_of_4": [sum(r["jittered"]) for r in rows
                                                      if not r["arm"] and r["trial"][0]],
         "agreement": {key: sum(r["arm"] == r[key][0] for r in rows if key in r) / max(1, sum(key in r for r in rows))
                       for key in ("trial", "trial_arm_lift", "trial_arm_lift_hold")},
         **{f"pairs_{key}": dict(collections.Counter(
             f"arm {'held' if r['arm'] else 'missed'}, trial {'held' if r[key][0] else r[key][1]}"
             for r in rows if key in r).most_common()) for key in ("trial_arm_lift", "trial_arm_lift_hold")},
         "rows": paths, "provenance": provenance()}
    with open(out, "w") as f:
        json.dump(s, f, indent=2)
    return s


if __name__ == "__main__":
    if sys.argv[1] == "run":
        run(sys.argv[2], sys.argv[3], int(sys.argv[4]), int(sys.argv[5]), sys.argv[6],
            sys.argv[7] if len(sys.argv) > 7 else None)
    else:
        print(json.dumps(summary(sys.argv[2], sys.argv[3:]), indent=2))
