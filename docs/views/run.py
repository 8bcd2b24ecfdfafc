r"""Issue 25, round 17: the twin carved by more looks at the same moment (a wrist camera's, as VGN's robot takes).

Round 15 found that the twin's picture of the hidden objects is what limits it: every column of the overhead depth
image is taken as solid down to the table. Here, before each executed grasp of round 16's rounds (the default loop,
``docs/armlabels/rows``: the same seeds, planner and rule, so the same attempts), the scene is also seen from
:data:`VIEWS` (free cameras around the workspace, looking down at 45 degrees, 320 px; the arm's pixels count as
unknown), and the twin of the loop's own depth image is carved by them (:func:`pipelines.picking.planners.twin.carve`:
what a view saw through is empty). Then the twin check runs as round 14's (the floating gripper, 7 trials, the same
seeds of the moved copies). One JSON line per attempt (``twin``, ``twin_slip_mm``, the outcome), as
``docs/twin/score.py`` writes, so ``docs/calib/collect.py fit|score --twin`` read them; ``cpu_s`` is the looks' and the
check's (the committed rows of round 17, written before ``trace_round``, also counted the grasp's execution).
Resumable per round.

    python docs/views/run.py SET OUT.jsonl [--part K/N] [--rounds N] [--views 0]    # SET: heldout heldoutB seen

``--views 0`` gives the plain (round 14) twin of the same attempts, for comparison.
"""

import argparse
import json
import os
import sys
import time
from dataclasses import asdict

os.environ.setdefault("MUJOCO_GL", "egl")
ROOT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..")
sys.path.insert(0, ROOT)
sys.path.insert(0, os.path.join(ROOT, "docs", "calib"))

LOOKAT = (0.5, 0.0, 0.03)  # [m] the workspace centre, a little above the table
VIEWS = [(azimuth, -45.0, 0.7) for azimuth in (45.0, 135.0, 225.0, 315.0)]
"""(azimuth [deg], elevation [deg], distance [m]) of each extra look, around :data:`LOOKAT`; declared before any
check was scored."""
VIEW_PX = 320


def main() -> None:
    import mujoco
    import numpy as np
    import torch
    from collect import ROUND16_SETS, claim_settings, default_round, round16, same_as_round16, trace_round

    from pipelines.picking.planners.twin import TwinConfig, View, twin_check, twin_rng
    from ranet.calibrator import twin_record
    from scenes.camera import Camera

    p = argparse.ArgumentParser()
    p.add_argument("set", choices=("heldout", "heldoutB", "seen"))
    p.add_argument("out")
    p.add_argument("--part", default="0/1")
    p.add_argument("--rounds", type=int, default=0, help="only the first ROUNDS rounds of the set (0: all)")
    p.add_argument("--views", type=int, default=len(VIEWS), help=f"how many of the {len(VIEWS)} views (0: none)")
    a = p.parse_args()
    torch.set_num_threads(1)
    cfg, views = TwinConfig(), VIEWS[:a.views]
    claim_settings(a.out + ".settings.json", {"twin": asdict(cfg), "views": views, "lookat": LOOKAT,
                                              "view_px": VIEW_PX}, a.out)
    done = {json.loads(line)["seed"] for line in open(a.out) if line.strip()} if os.path.exists(a.out) else set()
    committed, seeds = round16(a.set, a.rounds, a.part, done.__contains__)
    with open(a.out, "a") as out:
        for seed in seeds:
            rnd = default_round(seed, ROUND16_SETS[a.set])
            model = rnd.scene.model
            cams = [Camera.orbit(model, az, el, dist, LOOKAT, VIEW_PX, VIEW_PX) for az, el, dist in views]
            table = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "table")

            def before(at, cams=cams, table=table):
                t0, w0 = time.process_time(), time.perf_counter()
                scene = at.rnd.scene
                bodies = [o.body_id for o in scene.objects] + [table]
                looks = []
                for c in cams:  # the true scene at this moment, seen from elsewhere
                    depth = c.render_depth(scene.data)
                    known = np.isin(c.render_segmentation(scene.data), bodies)
                    looks.append(View(depth, c.K, c.fixed_pose, known))
                views_s = time.process_time() - t0
                check = twin_check(at.frame, at.depth, at.chosen.grasp, twin_rng(at.depth), cfg, looks)
                return {**twin_record(check), "quality": float(at.chosen.grasp.quality),
                        "cpu_s": time.process_time() - t0, "views_cpu_s": views_s, "wall_s": time.perf_counter() - w0}

            rows = trace_round(rnd, seed, before)
            for c in cams:
                c.close()
            same_as_round16(rows, committed, a.set, seed)
            for r in rows:
                out.write(json.dumps(r) + "\n")
            out.flush()
            print(seed, len(rows), sum(r["success"] for r in rows), flush=True)


if __name__ == "__main__":
    main()
