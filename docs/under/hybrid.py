r"""Issue 25, round 21: which of the twin's approximations costs the arm's check its ranking (a privileged ablation,
paired on the same attempts).

Round 15 found the arm's check on the true state ranking the held-out attempts of rounds with a miss far better than
any twin (0.952 on round 12's rounds), and round 20 that even the privileged twin (the arm and free neighbours, the
grasped object carved by its own look from under, its true mass) does not come close (0.78 and 0.72 on round 16's
held-out rounds with a miss), nor with 1 px columns (round 20b). Between the two, the twin changes three things: the
grasped object's shape (columns from the depth image, carved by the look from under it), the neighbours (columns of
the visible pixels, of a density's mass) and the grasped object's mass. Round 15's ablation of the last two stopped
after 35 attempts, and its masses were set without ``mj_setConst`` (round 20). So, before each executed grasp of
round 16's held-out rounds with a miss (``docs/under/rows/miss_rounds.jsonl``; the same seeds, planner and rule: the
same attempts), the arm's check (7 trials: as planned and 6 moved copies, the twin's generator of the depth image) is
made on four worlds:

- ``true``: the true state (the simulator's objects, poses, masses and shapes);
- ``static``: the true state with the other objects held still (their free joints damped by 1e5, as static columns);
- ``twinmass``: the true state with the grasped object given the mass of the plain twin's object
  (``TwinConfig(hand="arm", neighbours="free")``: its volume at the twin's density);
- ``columns``: the true state with the grasped object replaced by the privileged twin's object (its columns from the
  depth image, carved by the look at it alone from under the table, with its true mass): the true neighbours, the
  twin's shape (``build_twin(world=)``).

Round 22b (``--worlds sloped``): ``columns`` with the columns sloped across tiles (``TwinConfig(columns="slope")``),
each pixel's foot on the underside the look at it alone from under saw. Round 22c (``--worlds amodal``): ``columns``
built from the overhead camera's depth of the grasped object alone (its top where other objects hid it too). Round 23
(``--worlds noslab``): ``columns`` with the thin slab the twin's object stands on touching the table alone
(``TwinConfig(slab="table")``; it spans the footprint's bounding box, and so far the fingers touched it too). Round 24
(``--worlds parts``): the grasped object as a few convex hulls of the privileged twin's pixels, each pixel's foot on
the underside the look at it alone from under saw (``TwinConfig(columns="parts")``): the pads touch it at the few
points a primitive or mesh piece gives (round 24a, ``docs/under/contacts.py``: on the true state the loop's misses
touch each pad at one or two points, the columns at four or more). Round 24c (``--worlds twininertia,trueinertia``):
the true state with the grasped object's centre of mass and inertia (principal axes and moments, at its true mass)
those of the privileged twin's columns, and the columns with the true object's: the true objects' inertia is a third
to a half of their columns' on the first round looked at (a brush on top of another object). ``twincom``: the true
state with only the centre of mass moved to the columns'. Round 24d (``--worlds truemesh``): the true state with the
grasped object's primitives (boxes, cylinders, capsules) replaced by convex meshes of the same shapes, which MuJoCo
collides by its general convex routine (as every twin piece) instead of the primitives' own. Round 24e (``--worlds
boxes``): the privileged columns made of boxes (``TwinConfig(columns="box")``), which MuJoCo collides with the pads
by its box-box routine. Round 24f (``--worlds partsamodal,parts3x,plainparts3x``): the few convex parts of the
grasped object's whole top (the overhead camera's depth of it alone) and its own look from under, at the loop's
pixels and at :data:`FINE_SCALE` times them (both looks), and the plain twin of parts (deployable) from the whole
scene's depth at that many pixels. Round 24g (``--worlds standing``): the privileged columns with no slab
(``TwinConfig(slab="none")``), standing by their own columns on the table and on the true objects under them:
so far a twin object lying on another stood on a slab on the table under both, which held it up. Round 24h
(``--worlds boxpartsamodal``): ``partsamodal`` with each part the box primitive of its footprint's least-area
rectangle and its height range (``TwinConfig(columns="boxparts")``: a carton, a plate or a bracket's flanges as the
boxes the families make them of).

The privileged twin itself (``columns`` with the twin's neighbours in place of the true ones) is round 20's rows
(``docs/under/rows/arm_free_target``). One JSON line per attempt and world, in round 20's rows' format
(``docs/under/rows/hybrid_<world>/<set>.jsonl``), written per round (resumable; a round whose attempts differ from
round 16's stops the run).

    python docs/under/hybrid.py run heldout|heldoutB [--part K/N] [--rows DIR] [--rounds N] [--worlds W,...]
    python docs/under/hybrid.py summary OUT.json [--worlds W,...]
"""

import argparse
import json
import os
import sys
import time

os.environ.setdefault("MUJOCO_GL", "egl")
ROOT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..")
sys.path.insert(0, ROOT)
sys.path.insert(0, os.path.join(ROOT, "docs", "calib"))
sys.path.insert(0, os.path.join(ROOT, "docs", "twin"))
sys.path.insert(0, os.path.join(ROOT, "docs", "under"))

SETS = ("heldout", "heldoutB")
WORLDS = {"true": "the true state",
          "static": "the true state, the other objects held still",
          "twinmass": "the true state, the grasped object with the plain twin's mass",
          "columns": "the true state, the grasped object as the privileged twin's columns (its true mass)",
          "sloped": "the true state, the grasped object as the privileged twin's sloped columns (its true mass)",
          "amodal": "the true state, the grasped object as columns of its whole top and underside (its true mass)",
          "noslab": "the true state, the grasped object as the privileged twin's columns, its slab touching the table "
                    "alone (its true mass)",
          "parts": "the true state, the grasped object as a few convex parts of the privileged twin's pixels (its true "
                   "mass)",
          "twininertia": "the true state, the grasped object's centre of mass and inertia those of the privileged "
                         "twin's columns",
          "trueinertia": "the true state, the grasped object as the privileged twin's columns with the true object's "
                         "centre of mass and inertia",
          "twincom": "the true state, the grasped object's centre of mass that of the privileged twin's columns (its "
                     "own inertia)",
          "truemesh": "the true state, the grasped object's primitives as convex meshes of the same shapes",
          "boxes": "the true state, the grasped object as the privileged twin's columns made of boxes (its true mass)",
          "partsamodal": "the true state, the grasped object as a few convex parts of its whole top and underside (its "
                         "true mass)",
          "parts3x": "the true state, the grasped object as a few convex parts of its whole top and underside seen at "
                     "3x the pixels (its true mass)",
          "plainparts3x": "the plain twin of a few convex parts (the arm and free neighbours), from a depth image of "
                          "3x the pixels",
          "standing": "the true state, the grasped object as the privileged twin's columns with no slab, standing on "
                      "the table and on the others by its own columns (its true mass)",
          "boxpartsamodal": "the true state, the grasped object as the boxes of the convex parts of its whole top and "
                            "underside (its true mass)"}
ROUND21 = ("true", "static", "twinmass", "columns")  # 22b sloped, 22c amodal, 23 noslab, 24 parts, 24c-d the rest
ROUND20 = {"arm_free_target": "the privileged twin (round 20: the columns, the twin's free neighbours, the true mass)",
           "arm_free_plain": "the plain twin (round 20: the arm and free neighbours)"}
MISS_ROUNDS = os.path.join(ROOT, "docs", "under", "rows", "miss_rounds.jsonl")
STILL_DAMPING = 1e5  # [N s/m] the other objects' free joints in ``static`` (round 15's ablation)


ROWS = os.path.join(ROOT, "docs", "under", "rows")


def _out(world: str, name: str, rows: str = ROWS) -> str:
    return os.path.join(rows, f"hybrid_{world}", f"{name}.jsonl")


FINE_SCALE = 3  # round 24f: the finer looks' pixels per side, per pixel of the loop's camera and the look from under
MESH_SEGMENTS = 32  # the points around a round primitive's circles in ``truemesh``


def as_mesh(part):
    """``part`` (a ``GeomPart``) as a convex mesh part of the same shape in the object's frame: a box's corners, a
    cylinder's two rims, a capsule's rims and its hemispheres' rings, a sphere's or an ellipsoid's points on its
    surface (:data:`MESH_SEGMENTS` around; a round side is within 0.5 % of its radius); a mesh as it is."""
    import mujoco
    import numpy as np

    from scenes.meshes import convex_hull
    from scenes.objects import GeomPart

    if part.type == "mesh":
        return part
    a = 2 * np.pi * np.arange(MESH_SEGMENTS) / MESH_SEGMENTS
    ring = np.column_stack([np.cos(a), np.sin(a), np.zeros_like(a)])
    s = part.size
    if part.type == "box":
        pts = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], dtype=float) * s
    elif part.type == "cylinder":
        pts = np.vstack([ring * s[0] + (0, 0, z) for z in (-s[1], s[1])])
    else:
        lat = np.linspace(-np.pi / 2, np.pi / 2, MESH_SEGMENTS // 2 + 1)
        sphere = np.vstack([ring * np.cos(t) + (0, 0, np.sin(t)) for t in lat])
        if part.type == "capsule":
            pts = np.vstack([sphere[sphere[:, 2] <= 0] * s[0] - (0, 0, s[1]),
                             sphere[sphere[:, 2] >= 0] * s[0] + (0, 0, s[1])])
        else:  # sphere (one radius) or ellipsoid (three semi-axes)
            pts = sphere * (s if len(s) == 3 else s[0])
    R = np.empty(9)
    mujoco.mju_quat2Mat(R, np.asarray(part.quat, dtype=float) / np.linalg.norm(part.quat))
    vertices, faces, _, _ = convex_hull(pts @ R.reshape(3, 3).T + np.asarray(part.pos), "truemesh part")
    return GeomPart("mesh", vertices=vertices, faces=faces)


class Looks:
    """The two extra looks at a round's true scene the worlds are built with: from under the table
    (:data:`run.UNDER`) and the overhead camera (for its depth of the grasped object alone)."""

    def __init__(self, model):
        self.model = model
        self.over, self.under = self._cameras(1)
        self._fine = None

    def _cameras(self, scale: int):
        """(the overhead camera, the look from under :data:`run.UNDER`) at ``scale`` times their pixels per side."""
        from run import UNDER, UNDER_PX

        from pipelines.picking.trials import CAMERA_NAME, IMAGE_SIZE
        from scenes.camera import Camera

        az, el, dist, lookat = UNDER
        n, m = scale * IMAGE_SIZE, scale * UNDER_PX
        vis = self.model.vis.global_  # the offscreen buffer must hold them (a visual setting: no physics)
        vis.offwidth, vis.offheight = max(vis.offwidth, n, m), max(vis.offheight, n, m)
        return Camera(self.model, CAMERA_NAME, n, n), Camera.orbit(self.model, az, el, dist, lookat, m, m)

    def fine(self):
        """(the overhead camera, the look from under) at :data:`FINE_SCALE` times the pixels, made on first use."""
        if self._fine is None:
            self._fine = self._cameras(FINE_SCALE)
        return self._fine

    def close(self) -> None:
        self.under.close()
        self.over.close()
        for cam in self._fine or ():
            cam.close()


def built_worlds(at, looks: Looks, chosen) -> dict:
    """The ``chosen`` worlds (:data:`WORLDS`) just before the attempt ``at``: {world: (ArmTrials on it, the grasped
    object's body id there)}, with ``(None, 0)`` where there is no object under the grasp or no twin of it."""
    from types import SimpleNamespace

    import numpy as np
    from ceiling import under_grasp

    from pipelines.picking.planners.twin import (
        ArmTrials,
        TwinConfig,
        View,
        build_twin,
        set_body_inertia,
        set_body_mass,
        true_object_touch,
    )
    from pipelines.picking.trials import copy_scene, render_observation
    from scenes.camera import project
    from scenes.objects import add_object

    cfg = TwinConfig(hand="arm", neighbours="free")
    sloped = TwinConfig(hand="arm", neighbours="free", columns="slope")  # each pixel's foot where its look saw it
    noslab = TwinConfig(hand="arm", neighbours="free", slab="table")
    parts = TwinConfig(hand="arm", neighbours="free", columns="parts")  # each pixel's foot where its look saw it
    boxes = TwinConfig(hand="arm", neighbours="free", columns="box")  # each run of a column's material a box
    standing = TwinConfig(hand="arm", neighbours="free", slab="none")  # no slab: its own columns stand
    boxparts = TwinConfig(hand="arm", neighbours="free", columns="boxparts")  # each part's footprint box
    scene, g = at.rnd.scene, at.chosen.grasp
    target = under_grasp(render_observation(scene, looks.over), g)
    if target <= 0:
        return {w: (None, 0) for w in chosen}
    k = [o.body_id for o in scene.objects].index(target)
    true_mass = float(scene.model.body_mass[target])
    out = {}
    if "true" in chosen:
        copy = copy_scene(scene, True)
        out["true"] = ArmTrials(copy), copy.objects[k].body_id
    if "truemesh" in chosen:
        from dataclasses import replace

        specs = [o.spec for o in scene.objects]
        specs[k] = replace(specs[k], geoms=tuple(as_mesh(p) for p in specs[k].geoms))
        meshed = copy_scene(scene, True, specs)
        out["truemesh"] = ArmTrials(meshed), meshed.objects[k].body_id
    if "static" in chosen:
        still = copy_scene(scene, True)
        body = still.objects[k].body_id
        for o in still.objects:
            if o.body_id != body:
                adr = still.model.jnt_dofadr[still.model.body_jntadr[o.body_id]]
                still.model.dof_damping[adr:adr + 6] = STILL_DAMPING
        out["static"] = ArmTrials(still), body
    u, v = float(g.image["u"]), float(g.image["v"])
    if "twinmass" in chosen:
        plain = build_twin(at.frame, at.depth, u, v, cfg)
        if plain is None:
            out["twinmass"] = None, 0
        else:
            light = copy_scene(scene, True)
            body = light.objects[k].body_id
            set_body_mass(light, body, float(plain[0].model.body_mass[plain[1]]))
            out["twinmass"] = ArmTrials(light), body

    def world(spec, slab="hand"):
        for j, o in enumerate(scene.objects):
            if o.removed or j == k:
                continue
            q = scene.data.qpos[o.qpos_adr:o.qpos_adr + 7]
            for geom in add_object(spec, o.spec, f"true_object{j}", q[:3], q[3:]).geoms:
                geom.contype, geom.conaffinity = true_object_touch(cfg.hand, slab).values()

    def own_look(cam):  # the look ``cam`` from under the table at the grasped object alone, as the twin's views
        look = cam.render_depth(scene.data, [target])
        return [View(look, cam.K, cam.fixed_pose, np.ones(look.shape, dtype=bool))]

    own = own_look(looks.under)
    amodal = ("amodal", "partsamodal", "boxpartsamodal")  # the overhead camera's depth of the grasped object alone
    alone = looks.over.render_depth(scene.data, [target]) if set(amodal) & set(chosen) else None
    need = [*chosen, *(["columns"] if {"twininertia", "trueinertia", "twincom"} & set(chosen) else [])]
    for w, columns in (("columns", cfg), ("sloped", sloped), ("amodal", cfg), ("noslab", noslab), ("parts", parts),
                       ("boxes", boxes), ("partsamodal", parts), ("parts3x", parts), ("plainparts3x", parts),
                       ("standing", standing), ("boxpartsamodal", boxparts)):
        if w not in need:
            continue
        frame, views, neighbours, px = at.frame, own, lambda spec, slab=columns.slab: world(spec, slab), (u, v)
        depth = alone if w in amodal else at.depth  # amodal: its parts other objects hid too
        if w in ("parts3x", "plainparts3x"):  # the same looks at FINE_SCALE times the pixels
            over, under = looks.fine()
            frame = SimpleNamespace(K=over.K, T_world_cam=at.frame.T_world_cam)
            px = tuple(float(x) for x in project(np.asarray(g.position, dtype=float)[None, :], over.K,
                                                 at.frame.T_world_cam)[0])
            if w == "parts3x":
                depth, views = over.render_depth(scene.data, [target]), own_look(under)
            else:  # deployable: the whole scene as the finer camera sees it, the twin's own neighbours
                depth, views, neighbours = over.render_depth(scene.data), [], None
        built = build_twin(frame, depth, *px, columns, (), views, neighbours)
        if built is None:
            out[w] = None, 0
        else:
            if w != "plainparts3x":
                set_body_mass(built[0], built[1], true_mass)
            out[w] = ArmTrials(built[0]), built[1]

    def inertia(m, d, body):  # the centre of mass [m], principal axes and moments of ``body`` at its present pose
        return d.xipos[body].copy(), d.ximat[body].reshape(3, 3).copy(), m.body_inertia[body].copy()

    twin_trials, twin_body = out.get("columns", (None, 0))
    for w in ("twininertia", "twincom"):  # the true shape, the columns' centre of mass (and, twininertia, inertia)
        if w not in chosen:
            continue
        if twin_body <= 0:
            out[w] = None, 0
            continue
        moved = copy_scene(scene, True)
        body = moved.objects[k].body_id
        com, axes, moments = inertia(twin_trials.m, twin_trials.d, twin_body)
        if w == "twincom":
            _, axes, moments = inertia(moved.model, moved.data, body)
        set_body_inertia(moved, body, com, axes, moments)
        out[w] = ArmTrials(moved), body
    if "trueinertia" in chosen:
        if twin_body <= 0:
            out["trueinertia"] = None, 0
        else:
            again = build_twin(at.frame, at.depth, u, v, cfg, (), own, world)
            set_body_mass(again[0], again[1], true_mass)
            set_body_inertia(again[0], again[1], *inertia(scene.model, scene.data, target))
            out["trueinertia"] = ArmTrials(again[0]), again[1]
    return {w: out[w] for w in chosen}


def run(a) -> None:
    import torch
    from collect import ROUND16_SETS, default_round, round16, same_as_round16, trace_round

    from pipelines.picking.planners.twin import NOT_CHECKED, TwinConfig, check_trials, twin_rng
    from ranet.calibrator import twin_record

    torch.set_num_threads(1)
    keep = {json.loads(line)["seed"] for line in open(MISS_ROUNDS) if json.loads(line)["set"] == a.set}
    done = None
    chosen = a.worlds.split(",")
    for w in chosen:
        path = _out(w, a.set, a.rows)
        os.makedirs(os.path.dirname(path), exist_ok=True)
        have = {json.loads(line)["seed"] for line in open(path)} if os.path.exists(path) else set()
        done = have if done is None else done & have
    committed, seeds = round16(a.set, 200, a.part, lambda s: s not in keep or s in done)
    seeds = seeds[:a.rounds or None]

    cfg = TwinConfig(hand="arm", neighbours="free")

    def checked(trials, body, g, depth):
        t0 = time.process_time()
        c = check_trials(trials, body, g, twin_rng(depth), cfg) if body > 0 else NOT_CHECKED
        return {**twin_record(c), "cpu_s": time.process_time() - t0}

    for seed in seeds:
        rnd = default_round(seed, ROUND16_SETS[a.set])
        looks = Looks(rnd.scene.model)

        def before(at, looks=looks):
            g = at.chosen.grasp
            r = {"quality": float(g.quality)}
            for w, (trials, body) in built_worlds(at, looks, chosen).items():
                r[w] = checked(trials, body, g, at.depth)
            return r

        rows = trace_round(rnd, seed, before)
        looks.close()
        same_as_round16(rows, committed, a.set, seed)
        for w in chosen:
            with open(_out(w, a.set, a.rows), "a") as f:
                for r in rows:
                    f.write(json.dumps({"seed": r["seed"], "attempt": r["attempt"], **r[w], "quality": r["quality"],
                                        "success": r["success"]}) + "\n")
        print(seed, len(rows), sum(r["success"] for r in rows),
              " ".join(f"{w}={sum(r[w]['twin'] for r in rows):.1f}" for w in chosen), flush=True)


def summary(a) -> None:
    from fine import auc_block

    from pipelines.common.files import write_json_atomic
    from ranet.provenance import provenance

    result = {}
    for name in SETS:
        worlds = {WORLDS[w]: f"docs/under/rows/hybrid_{w}/{name}.jsonl" for w in a.worlds.split(",")}
        worlds.update({label: f"docs/under/rows/{t}/{name}.jsonl" for t, label in ROUND20.items()})
        result[name] = auc_block(worlds, name)
    write_json_atomic(a.out, {**result, "provenance": provenance()})
    print(json.dumps(result, indent=1))


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    sub = p.add_subparsers(dest="cmd", required=True)
    r = sub.add_parser("run")
    r.add_argument("set", choices=SETS)
    r.add_argument("--part", default="0/1")
    r.add_argument("--rows", default=ROWS, help="the folder of the rows (a smoke test's elsewhere)")
    r.add_argument("--rounds", type=int, default=0, help="only the first ROUNDS rounds with a miss (0: all)")
    for q in (r, s := sub.add_parser("summary")):
        q.add_argument("--worlds", default=",".join(ROUND21), help=f"some of {', '.join(WORLDS)}")
    s.add_argument("out")
    a = p.parse_args()
    if any(w not in WORLDS for w in a.worlds.split(",")):
        p.error(f"--worlds: some of {', '.join(WORLDS)}")
    {"run": run, "summary": summary}[a.cmd](a)


if __name__ == "__main__":
    main()
