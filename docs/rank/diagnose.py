r"""One-off diagnosis (issue 25, round 9): other ways to rank the candidates, and what the loop's misses are.

``offline``: on a dataset's trials (positives and ``_negatives.txt``), the AUC of the critic at the grasp, of the
critic combined with the network's pixel quality (logit P + a logit q), of a robust score (the critic averaged, or
the minimum, over the grasp moved ``--px`` px along and across the jaw and turned ± ``--deg``), and the success rate
by contact tilt: the larger angle between the depth outline's normal at either contact and the closing direction
(the outline of the pixels no deeper than 2 cm below the grasp's top, smoothed by a 1.5 px Gaussian).

``replay``: re-runs the rounds of an ``evaluate`` folder that had a miss of ``CAUSE`` (same seeds, planner,
critic, rule: the same rounds) and records, for every attempt of those rounds, the target's family, where the
grasp sits against the target's centre of mass along the jaw (in units of the target's half-extent there), the
chosen grasp's P and, after the close, the contact normals of both pads. It wraps ``GraspExecutor.execute``.

``stop``: the calibrated stop rule replayed on ``evaluate`` folders' episodes: a round is the same up to the first
attempt whose grasp's quality is below Q, where the rule would end it, so this is exact.

Usage::

    python docs/rank/diagnose.py offline data/seen_test ranet/weights/candidates/critic_c6.safetensors \
        docs/rank/offline_seen_test_c6.json
    python docs/rank/diagnose.py replay docs/context/runs/pile_heldout slipped-in-lift docs/rank/replay_slips_c6.json
    python docs/rank/diagnose.py stop docs/rank/stop_rule.json 0.265 \
        shipped=docs/depth/runs,docs/relabel/runs_shipped_more critic6=docs/context/runs,docs/context/runs_more
"""

import json
import math
import os
import sys

os.environ.setdefault("MUJOCO_GL", "egl")
sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", ".."))

import numpy as np  # noqa: E402

from ranet.provenance import provenance  # noqa: E402
from ranet.ranking import rank_auc  # noqa: E402


def _write(path: str, result: dict) -> None:
    from pipelines.common.files import write_json_atomic

    write_json_atomic(path, {**result, "provenance": provenance()})
    print(json.dumps({k: v for k, v in result.items() if k != "attempts"}, indent=1))


def _logit(p: np.ndarray) -> np.ndarray:
    p = np.clip(p, 1e-6, 1 - 1e-6)
    return np.log(p / (1 - p))


def contact_tilts(depth: np.ndarray, grasps, band_m: float = 0.02, sigma_px: float = 1.5) -> np.ndarray:
    """Per grasp (u, v, angle, width_px) the larger angle [deg] between the outline normal at either contact and
    the closing direction; NaN where the centre is off the image or not on the outline's inside."""
    from scipy.ndimage import gaussian_filter

    from scenes.camera import mask_extents

    H, W = depth.shape
    out = np.full(len(grasps), np.nan)
    for i, (u, v, a, _) in enumerate(grasps):
        ui, vi = int(round(u)), int(round(v))
        if not (0 <= ui < W and 0 <= vi < H):
            continue
        top = float(depth[max(vi - 3, 0):vi + 4, max(ui - 3, 0):ui + 4].min())
        mask = depth < top + band_m
        if not mask[vi, ui]:
            continue
        d = np.array([math.cos(a), -math.sin(a)])  # the closing direction in the image
        ext = mask_extents(mask, u, v, d[:1], d[1:], 120)[0]
        gy, gx = np.gradient(gaussian_filter(mask.astype(np.float32), sigma_px))
        worst = 0.0
        for sgn, e in ((1.0, ext[0]), (-1.0, ext[1])):
            x, y = (np.clip(np.rint(np.array([u, v]) + sgn * (e - 0.5) * d), 0, [W - 1, H - 1])).astype(int)
            n = -np.array([gx[y, x], gy[y, x]])  # outward
            if np.linalg.norm(n) > 1e-6:
                c = float(np.dot(n / np.linalg.norm(n), sgn * d))
                worst = max(worst, math.degrees(math.acos(min(max(c, -1.0), 1.0))))
        out[i] = worst
    return out


def offline(dataset: str, critic_path: str, out: str, px: float = 3.0, deg: float = 10.0) -> None:
    from pipelines.study.detection import _quality_at
    from ranet.critic import Critic
    from ranet.data import open_dataset
    from ranet.detector import GraspDetector

    ds = open_dataset(dataset, "jacquard", "perfect_depth")
    det = GraspDetector("ranet/weights/ranet_rgbd.safetensors")
    critic = Critic(critic_path)
    offs = [(0, 0, 0), (px, 0, 0), (-px, 0, 0), (0, px, 0), (0, -px, 0), (0, 0, deg), (0, 0, -deg)]
    Y, Q, P, T = [], [], [], []
    for e in ds.entries:
        s = ds.load(e)
        maps = det.predict_maps(s.rgb, s.depth)
        for label, gs in ((True, s.grasps), (False, s.negatives)):
            if not gs:
                continue
            g = [(*x.center, x.angle, x.width_px) for x in gs]
            moved = []
            for u, v, a, w in g:
                c, sn = math.cos(a), -math.sin(a)  # along the closing direction, and across it (the jaw)
                moved += [(u + dc * c - dj * sn, v + dc * sn + dj * c, a + math.radians(da), w) for dc, dj, da in offs]
            P.append(critic.score(s.depth, moved, s.rgb).reshape(len(g), len(offs)))
            Q += [_quality_at(maps, x.center) for x in gs]
            T += contact_tilts(s.depth, g).tolist()
            Y += [label] * len(g)
    P, Q, T, Y = np.concatenate(P), np.array(Q), np.array(T), np.array(Y, bool)
    lp, at = _logit(P), P[:, 0]
    ok = ~np.isnan(T)
    bins = [(0, 20), (20, 40), (40, 181)]
    result = {
        "dataset": dataset, "critic": critic_path, "labels": int(len(Y)), "held": int(Y.sum()),
        "auc": {"critic": rank_auc(at, Y), "network_quality": rank_auc(Q, Y),
                **{f"critic_plus_{a}_network": rank_auc(lp[:, 0] + a * _logit(Q), Y) for a in (0.25, 0.5, 1.0, 2.0)},
                f"robust_mean_logit_{px:g}px_{deg:g}deg": rank_auc(lp.mean(1), Y),
                f"robust_min_{px:g}px_{deg:g}deg": rank_auc(P.min(1), Y),
                "minus_tilt": rank_auc(-T[ok], Y[ok])},
        "tilt_bins_deg": [{"tilt": [lo, hi], "trials": int((m := ok & (T >= lo) & (T < hi)).sum()),
                           "held": float(Y[m].mean()) if m.any() else None,
                           "trials_p_over_0.9": int((m9 := m & (at > 0.9)).sum()),
                           "held_p_over_0.9": float(Y[m9].mean()) if m9.any() else None} for lo, hi in bins],
    }
    _write(out, result)


def _replay_round(cfg: dict, seed: int) -> list[dict]:
    """One round of an ``evaluate`` folder's config again, each attempt traced (see the module docstring)."""
    from pipelines.picking.config import RoundConfig
    from pipelines.picking.round import Round

    rnd = Round(RoundConfig(scene=cfg["scene"], planner=cfg["planner"], seed=seed, families=cfg["families"],
                            checkpoint=cfg["checkpoint"], critic=cfg["critic"], collision_check=cfg["collision_check"]))
    d, arm, rows = rnd.scene.data, rnd.arm, []
    execute, close = rnd.executor.execute, arm.close_gripper

    def normals_after_close(*a, **kw):
        width = close(*a, **kw)
        pads = [int(p) for p in arm._pads]
        rows[-1]["pad_normals"] = [[side, np.round(c.frame[:3], 2).tolist()] for c in d.contact[:d.ncon]
                                   for side, p in zip("LR", pads, strict=True) if p in (int(c.geom1), int(c.geom2))]
        return width

    def traced(chosen, t):
        g = chosen.grasp
        target, _ = rnd.executor._target(g)
        jaw = np.array([-math.sin(g.yaw), math.cos(g.yaw), 0.0])  # across the closing direction
        p, R = rnd.scene.object_pose(target)
        along = (np.asarray(target.spec.points_local) @ R.T + p - g.position) @ jaw
        com = float((d.xipos[target.body_id] - g.position) @ jaw)
        half = float(along.max() - along.min()) / 2
        rows.append({"seed": seed, "attempt": len(rows), "shape": target.spec.shape,
                     "quality": round(float(g.quality), 4), "tcp_z": round(float(g.position[2]), 4),
                     "com_along_jaw_m": round(com, 4), "half_extent_m": round(half, 4),
                     "com_offset": round(abs(com) / max(half, 1e-6), 3)})
        arm.close_gripper = normals_after_close
        try:
            res = execute(chosen, t)
        finally:
            arm.close_gripper = close
        rows[-1].update(success=not res.reason, diagnosis=res.diagnosis)
        return res

    rnd.executor.execute = traced
    try:
        rnd.run()
    finally:
        rnd.close()
    return rows


def replay(run: str, cause: str, out: str) -> None:
    cfg = json.load(open(os.path.join(run, "summary.json")))["config"]
    episodes = [json.loads(line) for line in open(os.path.join(run, "episodes.jsonl"))]
    seeds = [e["seed"] for e in episodes if any(a.get("diagnosis") == cause for a in e["attempts"])]
    rows = []
    for seed in seeds:
        rows += _replay_round(cfg, seed)
        print(seed, [(r["success"], r["diagnosis"]) for r in rows if r["seed"] == seed], flush=True)
    by = {}
    for r in rows:
        key = "held" if r["success"] else r["diagnosis"]
        by.setdefault(r["shape"], {}).setdefault(key, []).append(r["com_offset"])
    result = {"run": run, "cause": cause, "rounds": len(seeds),
              "median_com_offset": {s: {k: float(np.median(v)) for k, v in kinds.items()} for s, kinds in by.items()},
              "attempts": rows}
    _write(out, result)


def stop(out: str, q: float, *cells: str) -> None:
    from pipelines.batch.stats import wilson_interval

    result = {"stop_below": q, "cells": {}}
    for cell in cells:
        name, folders = cell.split("=")
        for key in ("pile_heldout", "packed_heldout"):
            files = [os.path.join(f, key, "episodes.jsonl") for f in folders.split(",")]
            row = {"episodes": [f for f in files if os.path.isfile(f)]}
            for rule, thr in (("without", None), ("with", q)):
                k = n = objects = 0
                for f in row["episodes"]:
                    for line in open(f):
                        e = json.loads(line)
                        objects += e["objects"]
                        for a in e["attempts"]:
                            if thr is not None and a["grasp"]["quality"] < thr:
                                break
                            n, k = n + 1, k + bool(a["success"])
                row[rule] = {"attempts": n, "successes": k, "grasp_success": k / n,
                             "grasp_success_ci95": wilson_interval(k, n), "declutter": k / objects}
            result["cells"][f"{name} {key}"] = row
    _write(out, result)


if __name__ == "__main__":
    cmd, *args = sys.argv[1:]
    {"offline": offline, "replay": replay, "stop": lambda out, q, *c: stop(out, float(q), *c)}[cmd](*args)
