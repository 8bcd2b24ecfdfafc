r"""Issue 25, rounds 13-14: the twin check (:mod:`pipelines.picking.planners.twin`) of every stored executed attempt.

Reads the rounds ``docs/calib/collect.py collect --store DIR`` wrote (one ``<seed>.npz`` per round: the depth
image as the robot saw it, the camera, the executed grasp and its outcome) and writes one JSON line per attempt
with the twin's check: the share of its trials that held (``twin``) and how far the object slid in the pads
(``twin_slip_mm``). Resumable (rounds already in ``OUT`` are skipped); ``--part K/N`` for N processes.

    python docs/twin/score.py DIR OUT.jsonl [--part 0/2] [--tile-px 2] [--edge-m 0.015] [--copies 6]
                              [--hand floating|arm] [--neighbours static|free]
                              [--columns hull|box|convex|slope|parts|boxparts]
                              [--underside table|mirror] [--slab hand|table|none]
                              [--seeds-of CEILING.jsonl] [--seeds FIRST:END] [--under under|target] [--true-mass]

Round 19: ``--under`` carves the twin by the looks from under the table that ``docs/under/run.py`` stored beside
each attempt (a privileged ceiling: ``under``, the look at every object, carves every column; ``target``, the look
at the object under the grasp alone, carves that object's columns, ``under`` the others). Round 20: ``--true-mass``
gives the twin's object the true mass of the object under the grasp, which round 20's ``docs/under/run.py`` stored.
"""

import argparse
import glob
import json
import os
import sys
import time
from dataclasses import asdict
from types import SimpleNamespace

os.environ.setdefault("MUJOCO_GL", "egl")
sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", ".."))


def _seed(path: str) -> int:
    """The seed of a stored round's file (``<seed>.npz``)."""
    return int(os.path.basename(path).split(".")[0])


def stored_attempt(z, i: int):
    """The ``i``-th attempt of a stored round (``np.load`` of a ``--store`` file): (frame (K, T_world_cam), depth
    image, executed grasp (position, yaw, width_m, image point), the critic's P)."""
    import numpy as np

    x, y, zz, yaw, width, q, u, v, ang = z["grasp"][i]
    frame = SimpleNamespace(K=z["K"][i], T_world_cam=z["T_world_cam"][i])
    g = SimpleNamespace(position=np.array([x, y, zz]), yaw=yaw, width_m=width, image={"u": u, "v": v, "angle": ang})
    return frame, z["depth"][i], g, float(q)


UNDER = ("under", "target")


def under_views(z, i: int, which: str):
    """(views, target_views) of :func:`pipelines.picking.planners.twin.twin_check` for the ``i``-th attempt of a
    round ``docs/under/run.py`` stored: none (``which`` empty), the look at every object from under the table for
    every column (``under``), or that and the look at the grasped object alone for its columns (``target``)."""
    import numpy as np

    from pipelines.picking.planners.twin import View

    if not which:
        return (), None
    if "under_depth" not in z.files:
        sys.exit("--under needs rounds stored by docs/under/run.py (with under_depth); this one has none")

    def look(key):
        depth = z[key][i]
        return [View(depth, z["under_K"], z["under_T"], np.ones(depth.shape, dtype=bool))]

    return look("under_depth"), (look("target_depth") if which == "target" else None)


def main() -> None:
    import numpy as np

    from pipelines.common.files import write_json_atomic
    from pipelines.picking.errors import PickingError
    from pipelines.picking.planners.twin import (
        COLUMNS,
        HANDS,
        NEIGHBOURS,
        SLABS,
        UNDERSIDES,
        TwinConfig,
        twin_check,
        twin_config,
        twin_rng,
    )
    from ranet.calibrator import twin_record
    from ranet.provenance import provenance

    p = argparse.ArgumentParser()
    p.add_argument("dir")
    p.add_argument("out")
    p.add_argument("--part", default="0/1")
    p.add_argument("--tile-px", type=int, default=TwinConfig.tile_px)
    p.add_argument("--edge-m", type=float, default=TwinConfig.edge_m)
    p.add_argument("--density", type=float, default=TwinConfig.density)
    p.add_argument("--copies", type=int, default=TwinConfig.copies)
    p.add_argument("--columns", choices=COLUMNS, default=TwinConfig.columns)
    p.add_argument("--hand", choices=HANDS, default=TwinConfig.hand)
    p.add_argument("--neighbours", choices=NEIGHBOURS, default=TwinConfig.neighbours)
    p.add_argument("--slab", choices=SLABS, default=TwinConfig.slab,
                   help="what the slab a free twin object stands on touches besides the table (round 23), or none: "
                        "no slab (round 24)")
    p.add_argument("--underside", choices=UNDERSIDES, default=TwinConfig.underside,
                   help="with --columns slope, parts or boxparts: each pixel's material down to the table, or to its "
                        "mirror (round 22)")
    p.add_argument("--seeds-of", default="", help="only the rounds (seeds) this JSON-lines file has")
    p.add_argument("--seeds", default="", metavar="FIRST:END", help="only the rounds of seeds FIRST <= seed < END")
    p.add_argument("--limit", type=int, default=0)
    p.add_argument("--under", choices=UNDER, default="", help="carve the twin by the stored looks from under the table")
    p.add_argument("--true-mass", action="store_true",
                   help="give the twin's object the true mass that docs/under/run.py stored (round 20)")
    a = p.parse_args()
    cfg = TwinConfig(tile_px=a.tile_px, edge_m=a.edge_m, density=a.density, copies=a.copies, columns=a.columns,
                     hand=a.hand, neighbours=a.neighbours, underside=a.underside, slab=a.slab)
    try:
        twin_config(asdict(cfg), "docs/twin/score.py")
    except PickingError as e:
        sys.exit(str(e))
    settings = a.out + ".settings.json"  # what docs/calib/collect.py fit records in a calibrator
    if os.path.exists(settings):
        old = json.load(open(settings))
        if ({**asdict(TwinConfig()), **old["twin"]} != asdict(cfg) or old.get("views", "") != a.under  # (older:
                or old.get("true_mass", False) != a.true_mass):                                         # no ``hand``)
            sys.exit(f"{a.out} was scored with other twin settings ({settings}); use another OUT")
    else:
        write_json_atomic(settings, {"twin": asdict(cfg), **({"views": a.under} if a.under else {}),
                                     **({"true_mass": True} if a.true_mass else {}), "provenance": provenance()})
    done = set()
    if os.path.exists(a.out):
        done = {json.loads(line)["seed"] for line in open(a.out) if line.strip()}
    k, n = map(int, a.part.split("/"))
    files = sorted(glob.glob(os.path.join(a.dir, "*.npz")))
    if a.seeds_of:
        keep = {json.loads(line)["seed"] for line in open(a.seeds_of) if line.strip()}
        files = [f for f in files if _seed(f) in keep]
    if a.seeds:
        first, end = map(int, a.seeds.split(":"))
        files = [f for f in files if first <= _seed(f) < end]
    files = [f for i, f in enumerate(files) if i % n == k]
    if a.limit:
        files = files[:a.limit]
    with open(a.out, "a") as out:
        for f in files:
            seed = _seed(f)
            if seed in done:
                continue
            z = np.load(f)
            if a.true_mass and "target_mass" not in z.files:
                sys.exit(f"--true-mass needs rounds stored by round 20's docs/under/run.py (with target_mass); {f} "
                         "has none")
            for i in range(len(z["success"])):
                t0 = time.process_time()
                frame, depth, g, q = stored_attempt(z, i)
                mass = float(z["target_mass"][i]) if a.true_mass and z["target_mass"][i] > 0 else None
                c = twin_check(frame, depth, g, twin_rng(depth), cfg, *under_views(z, i, a.under), target_mass=mass)
                out.write(json.dumps({"seed": seed, "attempt": i, **twin_record(c), "quality": q,
                                      "success": bool(z["success"][i]),
                                      "cpu_s": time.process_time() - t0}) + "\n")
            out.flush()


if __name__ == "__main__":
    main()
