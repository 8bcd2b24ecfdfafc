r"""Issue 25, round 15: how often a dataset label would change if the arm made its trial, not the floating gripper.

Scenes as the dataset's (``build_trial_scene``: 5-object ``pile`` of the seen household families, settled with the
floating gripper parked), candidates as the dataset samples them (``sample_candidates``), each tried as planned with
the dataset's trial (``GraspTrials``, its default timing) and with the arm on the same objects at the same poses
(``ArmTrials``: the loop's IK, descent, close, lift and hold). Writes one line per candidate and a summary: the share
of verdicts that agree, and which way the others go.

    python docs/twin/labels_arm.py OUT.json [--scenes 40] [--per-scene 12] [--seed 5000000]
"""

import argparse
import json
import os
import sys
from collections import Counter

os.environ.setdefault("MUJOCO_GL", "egl")
ROOT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..")
sys.path.insert(0, ROOT)
sys.path.insert(0, os.path.join(ROOT, "docs", "calib"))
sys.path.insert(0, os.path.join(ROOT, "docs", "twin"))


def main() -> None:
    import numpy as np
    from collect import SEEN_HOUSEHOLD

    from pipelines.common.files import write_json_atomic
    from pipelines.picking.planners.twin import ArmTrials
    from pipelines.picking.trials import GraspTrials, build_trial_scene, render_observation, sample_candidates
    from ranet.provenance import provenance

    p = argparse.ArgumentParser()
    p.add_argument("out")
    p.add_argument("--scenes", type=int, default=40)
    p.add_argument("--per-scene", type=int, default=12)
    p.add_argument("--seed", type=int, default=5000000)
    a = p.parse_args()
    rows = []
    for k in range(a.scenes):
        rng = np.random.default_rng(a.seed + k)
        scene = build_trial_scene(rng, 5, scene="pile", families=SEEN_HOUSEHOLD)
        cands = sample_candidates(render_observation(scene), scene, rng)
        cands = [cands[i] for i in rng.choice(len(cands), size=min(a.per_scene, len(cands)), replace=False)]
        floating = GraspTrials(scene)
        arm = ArmTrials.on_objects_of(scene)
        for c in cands:
            f = floating.trial(c.position, c.yaw, c.opening_m, c.body)
            r = arm.trial(c.position, c.yaw, c.opening_m, c.body)
            rows.append({"scene": a.seed + k, "floating": bool(f.success), "floating_reason": str(f.reason),
                         "arm": bool(r.success), "arm_reason": str(r.reason)})
        print(k, len(rows), flush=True)
    f, r = np.array([x["floating"] for x in rows]), np.array([x["arm"] for x in rows])
    summary = {"scenes": a.scenes, "candidates": len(rows), "agree": float(np.mean(f == r)),
               "floating_held": int(f.sum()), "arm_held": int(r.sum()),
               "floating_held_arm_failed": int((f & ~r).sum()), "floating_failed_arm_held": int((~f & r).sum()),
               "arm_reasons_where_floating_held": dict(Counter(x["arm_reason"] for x in rows
                                                               if x["floating"] and not x["arm"])),
               "floating_reasons_where_arm_held": dict(Counter(x["floating_reason"] for x in rows
                                                               if x["arm"] and not x["floating"])),
               "seed": a.seed, "per_scene": a.per_scene, "provenance": provenance()}
    write_json_atomic(a.out, {**summary, "rows": rows})
    print(json.dumps(summary, indent=1))


if __name__ == "__main__":
    main()
