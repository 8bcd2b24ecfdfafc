r"""Issue 25, round 19: how far a perfect picture of the hidden undersides could take the twin (a privileged ceiling).

Rounds 15-18 found that the twin's picture of the objects limits it: every column of the overhead depth image is
solid down to the table, and neither 45-degree looks (round 17) nor free neighbours (round 18) changed that. A
learned shape prior would predict, per pixel, where the material under the seen surface ends. Before building one,
this asks what the best such prediction would give. Before each executed grasp of round 16's rounds (the default
loop, ``docs/armlabels/rows``: the same seeds, planner and rule, so the same attempts), the true scene is seen from
under the table, through it (:data:`UNDER`: the table, the floor and the arm hidden):

- ``under``: every object: the bottom envelope of the material, what a 2.5D underside prior could at best predict;
- ``target``: the object under the grasp alone (the true scene's segmentation there): its own underside, even where
  it lies on another object, and nothing of the objects the overhead image merged with it.

Each round's attempts are stored as ``docs/calib/collect.py collect --store`` stores them (the filled depth image,
the camera, the executed grasp, the plan's best candidates, the outcome), with the two looks beside them
(``under_depth``, ``target_depth``, ``under_K``, ``under_T``), and (round 20) the true mass of the object under the
grasp (``target_mass`` [kg], 0 where there is none). ``docs/twin/score.py --under under|target`` then checks
each attempt on the twin carved by them. Resumable per round; a round whose attempts differ from the committed rows
stops the run.

    python docs/under/run.py SET DIR [--part K/N] [--rounds N] [--seeds-of ROUNDS.jsonl]    # SET: heldout heldoutB seen
"""

import argparse
import json
import os
import sys

os.environ.setdefault("MUJOCO_GL", "egl")
ROOT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..")
sys.path.insert(0, ROOT)
sys.path.insert(0, os.path.join(ROOT, "docs", "calib"))

UNDER = (0.0, 89.0, 0.45, (0.5, 0.0, 0.0))
"""(azimuth [deg], elevation [deg], distance [m], look-at point [m]) of the look from under the table: 45 cm below
the workspace centre, looking up (1 degree off vertical, where MuJoCo's free camera is defined), so that its 45-degree
field of view spans the camera's 36 cm square on the table; declared before any check was scored."""
UNDER_PX = 320  # about 1.2 mm per pixel on the table


def main() -> None:
    import numpy as np
    import torch
    from collect import (
        ROUND16_SETS,
        STORED_CANDIDATES,
        claim_settings,
        default_round,
        round16,
        same_as_round16,
        store_round,
        trace_round,
    )

    from pipelines.picking.trials import CAMERA_NAME, IMAGE_SIZE, render_observation
    from scenes.camera import Camera

    sys.path.insert(0, os.path.join(ROOT, "docs", "twin"))
    from ceiling import under_grasp

    p = argparse.ArgumentParser()
    p.add_argument("set", choices=("heldout", "heldoutB", "seen"))
    p.add_argument("dir")
    p.add_argument("--part", default="0/1")
    p.add_argument("--rounds", type=int, default=0, help="only the first ROUNDS rounds of the set (0: all)")
    p.add_argument("--seeds-of", default="", help="only the rounds (seeds) this JSON-lines file has")
    a = p.parse_args()
    torch.set_num_threads(1)
    os.makedirs(a.dir, exist_ok=True)
    claim_settings(os.path.join(a.dir, "settings.json"), {"under": UNDER, "under_px": UNDER_PX}, a.dir)
    committed, seeds = round16(a.set, a.rounds, a.part, lambda s: os.path.exists(os.path.join(a.dir, f"{s}.npz")))
    if a.seeds_of:
        keep = {json.loads(line)["seed"] for line in open(a.seeds_of) if line.strip()}
        seeds = [s for s in seeds if s in keep]
    for seed in seeds:
        rnd = default_round(seed, ROUND16_SETS[a.set])
        az, el, dist, lookat = UNDER
        cam = Camera.orbit(rnd.scene.model, az, el, dist, lookat, UNDER_PX, UNDER_PX)
        over = Camera(rnd.scene.model, CAMERA_NAME, IMAGE_SIZE, IMAGE_SIZE)
        stored, looks = [], []

        def before(at, cam=cam, over=over, looks=looks):
            scene = at.rnd.scene
            target = under_grasp(render_observation(scene, over), at.chosen.grasp)  # the true object under it
            looks.append((cam.render_depth(scene.data, [o.body_id for o in scene.objects]),
                          cam.render_depth(scene.data, [target] if target > 0 else []),
                          float(scene.model.body_mass[target]) if target > 0 else 0.0))
            return {}

        def after(at, res, stored=stored):
            stored.append((at.frame, at.depth, at.chosen.grasp, at.plan[:STORED_CANDIDATES], not res.reason))
            return {}

        rows = trace_round(rnd, seed, before, after)
        cam.close()
        over.close()
        same_as_round16(rows, committed, a.set, seed)
        store_round(os.path.join(a.dir, f"{seed}.npz"), stored,
                    under_depth=np.array([u for u, _, _ in looks], dtype=np.float32).reshape(-1, UNDER_PX, UNDER_PX),
                    target_depth=np.array([t for _, t, _ in looks], dtype=np.float32).reshape(-1, UNDER_PX, UNDER_PX),
                    target_mass=np.array([m for _, _, m in looks], dtype=np.float64),
                    under_K=cam.K, under_T=cam.fixed_pose)
        print(seed, len(rows), sum(r["success"] for r in rows), flush=True)


if __name__ == "__main__":
    main()
