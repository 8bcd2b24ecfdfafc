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
(``under_depth``, ``target_depth``, ``under_K``, ``under_T``). ``docs/twin/score.py --under under|target`` then checks
each attempt on the twin carved by them. Resumable per round; a round whose attempts differ from the committed rows
stops the run.

    python docs/under/run.py SET DIR [--part K/N] [--rounds N]    # SET: heldout heldoutB seen
"""

import argparse
import json
import os
import sys

os.environ.setdefault("MUJOCO_GL", "egl")
ROOT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..")
sys.path.insert(0, ROOT)
sys.path.insert(0, os.path.join(ROOT, "docs", "calib"))

SETS = {"heldout": "held-out", "heldoutB": "held-out", "seen": "seen-household"}
UNDER = (0.0, 89.0, 0.45, (0.5, 0.0, 0.0))
"""(azimuth [deg], elevation [deg], distance [m], look-at point [m]) of the look from under the table: 45 cm below
the workspace centre, looking up (1 degree off vertical, where MuJoCo's free camera is defined), so that its 45-degree
field of view spans the camera's 36 cm square on the table; declared before any check was scored."""
UNDER_PX = 320  # about 1.2 mm per pixel on the table


def main() -> None:
    import numpy as np
    import torch
    from collect import SEEN_HOUSEHOLD, STORED_CANDIDATES, store_round, trace_round

    from pipelines.common.files import write_json_atomic
    from pipelines.picking.config import RoundConfig
    from pipelines.picking.round import Round
    from pipelines.picking.trials import CAMERA_NAME, IMAGE_SIZE, render_observation
    from ranet.provenance import provenance
    from scenes.camera import Camera

    sys.path.insert(0, os.path.join(ROOT, "docs", "twin"))
    from ceiling import under_grasp

    p = argparse.ArgumentParser()
    p.add_argument("set", choices=tuple(SETS))
    p.add_argument("dir")
    p.add_argument("--part", default="0/1")
    p.add_argument("--rounds", type=int, default=0, help="only the first ROUNDS rounds of the set (0: all)")
    a = p.parse_args()
    torch.set_num_threads(1)
    os.makedirs(a.dir, exist_ok=True)
    settings = os.path.join(a.dir, "settings.json")
    meta = {"under": UNDER, "under_px": UNDER_PX}
    if os.path.exists(settings):
        if {k: json.load(open(settings)).get(k) for k in meta} != json.loads(json.dumps(meta)):
            sys.exit(f"{a.dir} was made with other settings ({settings}); use another DIR")
    else:
        write_json_atomic(settings, {**meta, "provenance": provenance()})
    committed = {}
    for line in open(os.path.join(ROOT, "docs", "armlabels", "rows", f"{a.set}.part0.jsonl")):
        r = json.loads(line)
        committed[(r["seed"], r["attempt"])] = r["success"]
    families = SEEN_HOUSEHOLD if SETS[a.set] == "seen-household" else SETS[a.set]
    k, n = map(int, a.part.split("/"))
    seeds = sorted({s for s, _ in committed})[:a.rounds or None]
    seeds = [s for i, s in enumerate(seeds) if i % n == k and not os.path.exists(os.path.join(a.dir, f"{s}.npz"))]
    for seed in seeds:
        rnd = Round(RoundConfig(scene="pile", planner="ranet-dense", seed=seed, families=families,
                                collision_check="observed", calibrator="none"))
        az, el, dist, lookat = UNDER
        cam = Camera.orbit(rnd.scene.model, az, el, dist, lookat, UNDER_PX, UNDER_PX)
        over = Camera(rnd.scene.model, CAMERA_NAME, IMAGE_SIZE, IMAGE_SIZE)
        stored, looks = [], []

        def before(at, cam=cam, over=over, looks=looks):
            scene = at.rnd.scene
            target = under_grasp(render_observation(scene, over), at.chosen.grasp)  # the true object under it
            looks.append((cam.render_depth(scene.data, [o.body_id for o in scene.objects]),
                          cam.render_depth(scene.data, [target] if target > 0 else [])))
            return {}

        def after(at, res, stored=stored):
            stored.append((at.frame, at.depth, at.chosen.grasp, at.plan[:STORED_CANDIDATES], not res.reason))
            return {}

        rows = trace_round(rnd, seed, before, after)
        cam.close()
        over.close()
        same = all(committed.get((r["seed"], r["attempt"])) == r["success"] for r in rows)
        if not same or len(rows) != sum(1 for s, _ in committed if s == seed):
            sys.exit(f"round {seed}: the attempts differ from docs/armlabels/rows/{a.set}: not the same rounds")
        store_round(os.path.join(a.dir, f"{seed}.npz"), stored,
                    under_depth=np.array([u for u, _ in looks], dtype=np.float32).reshape(-1, UNDER_PX, UNDER_PX),
                    target_depth=np.array([t for _, t in looks], dtype=np.float32).reshape(-1, UNDER_PX, UNDER_PX),
                    under_K=cam.K, under_T=cam.fixed_pose)
        print(seed, len(rows), sum(r["success"] for r in rows), flush=True)


if __name__ == "__main__":
    main()
