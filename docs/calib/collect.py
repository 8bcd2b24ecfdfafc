r"""Issue 25, round 12: what the robot knows about each executed grasp, beside its P, and whether it held.

``collect`` runs closed-loop rounds (``ranet-dense``, the shipped network and critic, ``--collision-check observed``,
the same ``Round`` as ``evaluate``) and writes one JSON line per executed attempt: the choosing critic's P, the P of
other critics that did not choose (judges), and what the plan itself says (how many candidates, how many reached
P 0.9, the runner-up's P, where in the list the executed one was, whether it came from the grid), the grasp's
opening and height, the attempt's index in the round and the failures before it, and the outcome. Rounds already in
``OUT`` are skipped (resumable); ``--part K/N`` takes every N-th seed, for N processes.

``fit`` fits the calibrator (:mod:`ranet.calibrator`) on such files of the *seen* families and writes it.
``score`` gives, for files of any families, the AUC of the choosing critic's P, of each judge and of the calibrator.

Usage (``docs/calib/run.sh`` runs all of it)::

    python docs/calib/collect.py collect OUT.jsonl --families seen-household --first 3000000 --rounds 400 --part 0/2
    python docs/calib/collect.py fit CALIB.json SEEN.jsonl [SEEN2.jsonl ...]
    python docs/calib/collect.py score SCORE.json CALIB.json NAME=FILE.jsonl [NAME=FILE.jsonl ...]
"""

import argparse
import json
import math
import os
import sys
from typing import NamedTuple

os.environ.setdefault("MUJOCO_GL", "egl")
ROOT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..")
sys.path.insert(0, ROOT)

from ranet import INPUT_SIZE  # noqa: E402
from ranet.calibrator import CONVINCING_P, FEATURES, TWIN_FEATURES, feature_matrix, logit  # noqa: E402
from ranet.provenance import provenance  # noqa: E402

JUDGES = {"robust": "ranet/weights/candidates/critic_robust.safetensors",
          "c7": "ranet/weights/candidates/critic_c7.safetensors"}
SEEN_HOUSEHOLD = "bottle,bowl,vase,can,polygon,letter,plate,blob,card,coin,composite,shell"


def _judge_spec(text: str) -> dict[str, str]:
    """``NAME=CRITIC,...`` -> {NAME: CRITIC} (paths relative to the repository)."""
    out = {}
    for part in _paths(text):
        name, sep, path = part.partition("=")
        if not sep or not name or not path:
            raise argparse.ArgumentTypeError(f"expected NAME=CRITIC, got {part!r}")
        out[name] = path
    if not out:
        raise argparse.ArgumentTypeError("no judge given")
    return out


def collect(a) -> None:
    import numpy as np
    import torch

    from pipelines.picking.planners.geometry import grasp_geometry
    from pipelines.picking.planners.ranet import image_grasps
    from ranet.critic import Critic

    torch.set_num_threads(1)  # one process per core (as evaluate's workers)
    families = SEEN_HOUSEHOLD if a.families == "seen-household" else a.families
    judges = {n: Critic(os.path.join(ROOT, p)) for n, p in a.judges.items()}
    done = set()
    if os.path.exists(a.out):
        done = {json.loads(line)["seed"] for line in open(a.out) if line.strip()}
    k, n = map(int, a.part.split("/"))
    seeds = [s for i, s in enumerate(range(a.first, a.first + a.rounds)) if i % n == k and s not in done]
    with open(a.out, "a") as out:
        for seed in seeds:
            rnd = default_round(seed, families, a.scene)
            stored = []

            def before(at):
                g, cands = at.chosen.grasp, at.plan
                q = np.array([c.quality for c in cands])
                [key] = image_grasps([g])
                rank = next((i for i, c in enumerate(image_grasps(cands)) if c == key), -1)
                row = {"failures_before": sum(not r["success"] for r in at.earlier),
                       "quality": float(g.quality), "network_quality": float(g.image.get("network_quality", 1.0)),
                       "grid": g.image.get("network_quality", 1.0) == 0.0, "candidates": len(cands),
                       "convincing": int((q >= CONVINCING_P).sum()), "rank": rank,
                       "runner_up": float(np.delete(q, rank).max()) if rank >= 0 and len(q) > 1 else 0.0,
                       "grid_in_plan": any(c.image.get("network_quality", 1.0) == 0.0 for c in cands),
                       "width_m": float(g.width_m), "z": float(g.position[2]), "image": [float(x) for x in key],
                       **grasp_geometry(at.frame, at.depth, [key])[0]}
                for name, j in judges.items():
                    row[name] = float(j.score(at.depth, [key], at.frame.rgb)[0])
                return row

            def after(at, res, stored=stored):
                if a.store:
                    stored.append((at.frame, at.depth, at.chosen.grasp, at.plan[:STORED_CANDIDATES], not res.reason))
                return {"shape": (lambda o: o.spec.shape if o is not None else None)(res.attributed()[0])}

            rows = trace_round(rnd, seed, before, after)
            if a.store:
                store_round(os.path.join(a.store, f"{seed}.npz"), stored)
            for r in rows:
                out.write(json.dumps(r) + "\n")
            out.flush()
            print(seed, len(rows), sum(r["success"] for r in rows), flush=True)


ROUND16_SETS = {"heldout": "held-out", "heldoutB": "held-out", "seen": SEEN_HOUSEHOLD}
"""Round 16's three sets of 5-object ``pile`` rounds (``docs/armlabels/rows/<set>.part0.jsonl``): their families."""


def claim_settings(path: str, meta: dict, out: str) -> None:
    """Write ``meta`` (and the provenance) to the settings file ``path`` of the output ``out``, or exit if it holds
    other settings: a resumed run must make what it began with."""
    from pipelines.common.files import write_json_atomic

    if os.path.exists(path):
        if {k: json.load(open(path)).get(k) for k in meta} != json.loads(json.dumps(meta)):
            sys.exit(f"{out} was made with other settings ({path}); use another output")
    else:
        write_json_atomic(path, {**meta, "provenance": provenance()})


def round16(name: str, rounds: int = 0, part: str = "0/1", done=lambda seed: False):
    """Round 16's set ``name``: its outcomes {(seed, attempt): success} and the seeds of its first ``rounds`` rounds
    (0: all) that are this ``part`` ("K/N": every N-th from the K-th) and not ``done``."""
    committed = {}
    for line in open(os.path.join(ROOT, "docs", "armlabels", "rows", f"{name}.part0.jsonl")):
        r = json.loads(line)
        committed[(r["seed"], r["attempt"])] = r["success"]
    k, n = map(int, part.split("/"))
    seeds = sorted({s for s, _ in committed})[:rounds or None]
    return committed, [s for i, s in enumerate(seeds) if i % n == k and not done(s)]


def default_round(seed: int, families: str, scene: str = "pile"):
    """The round of the default loop (``ranet-dense``, the shipped network and critic, the observed collision check)
    at ``seed``, with the critic's own P (no calibrator)."""
    from pipelines.picking.config import RoundConfig
    from pipelines.picking.round import Round

    return Round(RoundConfig(scene=scene, planner="ranet-dense", seed=seed, families=families,
                             collision_check="observed", calibrator="none"))


def same_as_round16(rows, committed, name: str, seed: int) -> None:
    """Exit unless the round's ``rows`` end as round 16's did (the same attempts, the same outcomes)."""
    same = all(committed.get((r["seed"], r["attempt"])) == r["success"] for r in rows)
    if not same or len(rows) != sum(1 for s, _ in committed if s == seed):
        sys.exit(f"round {seed}: the attempts differ from docs/armlabels/rows/{name}: not the same rounds")


class Attempt(NamedTuple):
    """What the robot had before one executed grasp of a round :func:`trace_round` runs."""

    rnd: object  # the Round (its scene is the true world at this moment: for privileged diagnostics only)
    seed: int
    index: int  # the attempt's index in the round
    chosen: object  # the executor's candidate (``.grasp``)
    frame: object  # the RgbdFrame the plan was made from
    depth: object  # its filled depth image
    plan: tuple  # the plan's grasps, best first
    earlier: tuple  # the rows of the round's earlier attempts


def trace_round(rnd, seed: int, before, after=None) -> list[dict]:
    """Run the round ``rnd`` to its end (then close it) and give one row per executed attempt: ``{"seed",
    "attempt", **before(attempt), "success", "diagnosis", **after(attempt, result)}``. ``before`` (and ``after``)
    get the :class:`Attempt` just before the grasp is executed (and its ``ExecutionResult`` just after)."""
    from pipelines.picking.planners.base import fill_depth_or_raise

    plan, execute = rnd.planner.plan, rnd.executor.execute
    seen, rows = {}, []

    def planned(frame, view, rng):
        res = plan(frame, view, rng)
        seen.update(frame=frame, depth=fill_depth_or_raise(frame.depth), plan=tuple(res.grasps))
        return res

    def traced(chosen, t=None):
        at = Attempt(rnd, seed, len(rows), chosen, seen["frame"], seen["depth"], seen["plan"], tuple(rows))
        fields = before(at)
        res = execute(chosen, t)
        rows.append({"seed": seed, "attempt": at.index, **fields, "success": not res.reason,
                     "diagnosis": res.diagnosis, **(after(at, res) if after is not None else {})})
        return res

    rnd.executor.execute, rnd.planner.plan = traced, planned
    try:
        rnd.run()
    finally:
        rnd.close()
    return rows


STORED_CANDIDATES = 16
"""How many of a plan's best candidates ``--store`` keeps beside the executed grasp."""


def _grasp_array(grasps):
    """(N, 9): x, y, z, yaw, width_m, quality, u, v, angle of each grasp (image fields NaN when absent)."""
    import numpy as np

    return np.array([[*map(float, g.position), g.yaw, g.width_m, g.quality,
                      *(float(g.image.get(k, np.nan)) for k in ("u", "v", "angle"))] for g in grasps],
                    dtype=np.float64).reshape(-1, 9)


def store_round(path, stored, **extra) -> None:
    """One round's executed attempts as the robot saw them (``--store``): the filled depth image, the camera, the
    executed grasp, the plan's best candidates and the outcome, and ``extra`` arrays; written atomically."""
    import numpy as np

    os.makedirs(os.path.dirname(path), exist_ok=True)
    cands = np.full((len(stored), STORED_CANDIDATES, 9), np.nan)
    for i, s in enumerate(stored):
        cands[i, :len(s[3])] = _grasp_array(s[3])
    tmp = path + ".tmp.npz"
    depth = np.array([s[1] for s in stored], dtype=np.float32).reshape(-1, INPUT_SIZE, INPUT_SIZE)
    np.savez_compressed(tmp, depth=depth,
                        K=np.array([s[0].K for s in stored]).reshape(-1, 3, 3),
                        T_world_cam=np.array([s[0].T_world_cam for s in stored]).reshape(-1, 4, 4),
                        grasp=_grasp_array([s[2] for s in stored]), candidates=cands,
                        success=np.array([s[4] for s in stored], dtype=bool), **extra)
    os.replace(tmp, path)


def _rows(paths, twin_paths=(), twin_rounds=False):
    """The rows of ``paths``, each with ``previous_failed`` (the round's attempt before it failed) and, with
    ``twin_paths`` (``docs/twin/score.py``'s lines of the same attempts), its twin check (``twin`` and, where the
    lines have it, ``twin_slip_mm``); with ``twin_rounds``, only the rounds the twin lines have (every attempt of
    those rounds must be there)."""
    rows = [json.loads(line) for p in paths for line in open(p) if line.strip()]
    if twin_paths:
        twin = {(t["seed"], t["attempt"]): {k: t[k] for k in TWIN_FEATURES.values() if k in t}
                for p in twin_paths for t in map(json.loads, open(p))}
        if twin_rounds:
            seeds = {s for s, _ in twin}
            rows = [r for r in rows if r["seed"] in seeds]
        missing = [(r["seed"], r["attempt"]) for r in rows if (r["seed"], r["attempt"]) not in twin]
        if missing:
            sys.exit(f"{len(missing)} attempts have no twin check in {', '.join(twin_paths)}, e.g. {missing[0]}")
        rows = [{**r, **twin[r["seed"], r["attempt"]]} for r in rows]
    for prev, r in zip([None, *rows[:-1]], rows, strict=True):
        r["previous_failed"] = (prev is not None and prev["seed"] == r["seed"] and not prev["success"]
                                and r["attempt"] == prev["attempt"] + 1)
    return rows


def _features(rows):
    """The calibrator's features these rows have: the twin's only where their twin checks are joined."""
    return [f for f in FEATURES if f not in TWIN_FEATURES or (rows and TWIN_FEATURES[f] in rows[0])]


def _paths(spec):
    """The files of a comma-separated list (empty: none)."""
    return [p for p in (spec or "").split(",") if p]


def _twin_settings(spec):
    """The twin's settings that scored the files of ``spec`` (``docs/twin/score.py`` writes them beside each; a
    setting added since, such as ``neighbours``, has its default)."""
    from dataclasses import asdict

    from pipelines.picking.planners.twin import TwinConfig

    def settings(p):  # a twin carved by more looks (docs/views/run.py) keeps them: the loop cannot run that one
        d = json.load(open(p + ".settings.json"))
        return {**asdict(TwinConfig()), **d["twin"], **({"views": d["views"]} if d.get("views") else {})}

    found = {json.dumps(settings(p), sort_keys=True) for p in _paths(spec)}
    if len(found) != 1:
        sys.exit(f"the twin files {spec} were scored with different settings: {sorted(found)}")
    return json.loads(found.pop())


def _judge_p(r, judge):
    """The judge's P of a row: one critic's, or for ``a+b`` the mean logit of both (an ensemble, as ``Critic``)."""
    z = sum(float(logit(r[j])) for j in judge.split("+")) / len(judge.split("+"))
    return 1 / (1 + math.exp(-z))


def _with_judge(rows, judge):
    return [{**r, "judge": _judge_p(r, judge)} for r in rows]


def cv_auc(rows, features, l2, folds=5):
    """Mean AUC over ``folds`` folds of whole rounds (by seed) of the calibrator fitted on the other folds."""
    import numpy as np

    from ranet.calibrator import fit_calibrator
    from ranet.ranking import rank_auc

    fold = np.array([r["seed"] % folds for r in rows])
    ok = np.array([r["success"] for r in rows])
    z = np.zeros(len(rows))
    for k in range(folds):
        tr = [r for r, f in zip(rows, fold, strict=True) if f != k]
        cal = fit_calibrator(tr, features, l2)
        z[fold == k] = cal.logits([r for r, f in zip(rows, fold, strict=True) if f == k])
    return rank_auc(z, ok)


def fit(a) -> None:
    """Forward selection of the features by 5-fold (whole rounds) cross-validated AUC on the seen families' rows,
    one judge at a time; the best set is fitted on all of them. With ``--features``, no selection: those features
    (and ``--judge``) are fitted and their cross-validated AUC recorded."""
    from pipelines.common.files import write_json_atomic
    from ranet.calibrator import fit_calibrator

    rows0 = _rows(a.files, _paths(a.twin), a.twin_rounds)
    features = [f for f in _features(rows0) if f not in _paths(a.exclude)]
    forced = _paths(a.features)
    if set(forced) - set(features):
        sys.exit(f"--features: not features of these rows: {sorted(set(forced) - set(features))}; "
                 f"valid: {', '.join(features)}")
    path, best = [], None
    if forced:
        judge = a.judge
        s = cv_auc(_with_judge(rows0, judge), forced, a.l2)
        path.append({"judge": judge, "features": forced, "cv_auc": s, "forced": True})
        best = (judge, forced, s)
    for judge in [] if forced else [*a.judges, "+".join(a.judges)]:
        rows = _with_judge(rows0, judge)
        chosen, score = [], 0.5
        while True:
            trials = {f: cv_auc(rows, [*chosen, f], a.l2) for f in features if f not in chosen}
            f, s = max(trials.items(), key=lambda kv: kv[1])
            path.append({"judge": judge, "features": [*chosen, f], "cv_auc": s})
            print(judge, [*chosen, f], round(s, 4), flush=True)
            if s < score + a.min_gain:
                break
            chosen, score = [*chosen, f], s
        if best is None or score > best[2]:
            best = (judge, chosen, score)
    judge, chosen, score = best
    rows = _with_judge(rows0, judge)
    weights = os.path.dirname(os.path.abspath(a.out))  # the judge's path is relative to the calibrator's folder
    cal = fit_calibrator(rows, chosen, a.l2, judge=",".join(os.path.relpath(os.path.join(ROOT, a.judges[j]), weights)
                                                            for j in judge.split("+")) if "judge" in chosen else None,
                         twin=_twin_settings(a.twin) if set(chosen) & set(TWIN_FEATURES) else None)
    write_json_atomic(a.out, {**cal.to_json(), "cv_auc": score, "judge_name": judge, "l2": a.l2,
                              "selection": path, "fitted_on": [os.path.relpath(p, ROOT)
                                                               for p in [*a.files, *_paths(a.twin)]],
                              "attempts": len(rows), "failures": sum(not r["success"] for r in rows),
                              "provenance": provenance()})
    print(json.dumps(cal.to_json(), indent=1))


def judge(a) -> None:
    """Add each ``--judges`` critic's P of the executed grasps to rows collected with ``--store`` (their depth
    images as the robot saw them, and each row's image grasp): a critic trained after the rounds were collected
    judges the same attempts. Writes the rows again, atomically, with those fields set."""
    import numpy as np
    import torch

    from ranet.critic import Critic

    torch.set_num_threads(1)
    critics = {n: Critic(os.path.join(ROOT, p)) for n, p in a.judges.items()}
    for n, c in critics.items():
        if c.cfg.rgb:
            sys.exit(f"the judge {n} reads colour, which --store does not keep")
    for path in a.files:
        rows = [json.loads(line) for line in open(path) if line.strip()]
        by_seed = {}
        for r in rows:
            by_seed.setdefault(r["seed"], []).append(r)
        for seed, rs in by_seed.items():
            depth = np.load(os.path.join(a.store, f"{seed}.npz"))["depth"]
            if len(depth) != len(rs):
                sys.exit(f"{a.store}/{seed}.npz holds {len(depth)} attempts, {path} {len(rs)}")
            for r, d in zip(rs, depth, strict=True):
                if "image" not in r:
                    sys.exit(f"{path}: rows without their image grasp (collected before round 16)")
                for n, c in critics.items():
                    r[n] = float(c.score(d, [r["image"]])[0])
        tmp = path + ".tmp"
        with open(tmp, "w") as out:
            out.writelines(json.dumps(r) + "\n" for r in rows)
        os.replace(tmp, path)
        print(path, len(rows), flush=True)


def _round_bootstrap(rows, z, ok, n=2000):
    """The 95 % interval of the AUC of ``z`` over the rows, by resampling whole rounds (seeds) with replacement
    (percentiles of ``n`` resamples; its own generator, so the same rows give the same interval)."""
    import numpy as np

    from ranet.ranking import rank_auc

    seeds = np.array([r["seed"] for r in rows])
    uniq, inv = np.unique(seeds, return_inverse=True)
    members = [np.flatnonzero(inv == i) for i in range(len(uniq))]
    rng = np.random.default_rng(0)
    aucs = []
    for _ in range(n):
        idx = np.concatenate([members[i] for i in rng.integers(len(uniq), size=len(uniq))])
        v = rank_auc(z[idx], ok[idx])
        if v is not None:
            aucs.append(v)
    return [float(x) for x in np.percentile(aucs, [2.5, 97.5])]


def score(a) -> None:
    import numpy as np

    from pipelines.common.files import write_json_atomic
    from ranet.calibrator import Calibrator
    from ranet.ranking import rank_auc

    d = json.load(open(a.calibrator))
    cal = Calibrator.from_json(d)
    result = {}
    for spec in a.files:
        names, paths = spec.split("=", 1)
        files = _paths(paths)
        name, _, twin = names.partition("+")
        rows = _with_judge(_rows(files, _paths(twin), a.twin_rounds), d.get("judge_name") or "robust")
        features = _features(rows)
        ok = np.array([r["success"] for r in rows])
        grid = np.array([r["grid"] for r in rows])
        scores = {"quality": logit([r["quality"] for r in rows]),
                  **{j: logit([r[j] for r in rows]) for j in a.judges if j in rows[0]},
                  "calibrated": cal.logits(rows)}
        scores["quality + robust"] = (scores["quality"] + scores["robust"]) / 2
        if twin:
            scores["twin"] = np.array([r["twin"] for r in rows])
            scores["twin, then quality"] = scores["twin"] + 1e-3 * scores["quality"] / 20
            if "twin_slip_mm" in rows[0]:  # round 14: the slip in the pads, less is better
                scores["twin slip"] = -np.log1p([r["twin_slip_mm"] for r in rows])
                scores["twin, then slip"] = scores["twin"] + 1e-3 * scores["twin slip"] / 4
            for key, label in (("twin_push_mm", "twin push"), ("twin_turn_deg", "twin turn")):  # round 18: less
                # is better
                if key in rows[0]:
                    scores[label] = -np.log1p([r[key] for r in rows])
        if not twin and cal.needs_twin:
            del scores["calibrated"]
        x = feature_matrix(rows, features)
        result[name] = {"files": [os.path.relpath(p, ROOT) for p in files], "rounds": len({r["seed"] for r in rows}),
                        "attempts": len(rows), "failures": int((~ok).sum()),
                        "grid_attempts": int(grid.sum()), "grid_failures": int((~ok[grid]).sum()),
                        "feature_auc": {f: rank_auc(x[:, k], ok) for k, f in enumerate(features)},
                        "auc": {k: {"all": rank_auc(z, ok), "grid": rank_auc(z[grid], ok[grid]),
                                    "network": rank_auc(z[~grid], ok[~grid]),
                                    **({"all_ci": _round_bootstrap(rows, z, ok)} if a.ci else {})}
                                for k, z in scores.items()}}
    write_json_atomic(a.out, {"calibrator": os.path.relpath(a.calibrator, ROOT), "runs": result,
                              "provenance": provenance()})
    print(json.dumps(result, indent=1))


if __name__ == "__main__":
    p = argparse.ArgumentParser()
    sub = p.add_subparsers(dest="cmd", required=True)
    c = sub.add_parser("collect")
    c.add_argument("out")
    c.add_argument("--scene", default="pile")
    c.add_argument("--families", default="seen-household")
    c.add_argument("--first", type=int, required=True)
    c.add_argument("--rounds", type=int, required=True)
    c.add_argument("--part", default="0/1")
    c.add_argument("--store", default="", help="also write each round's observations to STORE/<seed>.npz")
    f = sub.add_parser("fit")
    f.add_argument("out")
    f.add_argument("files", nargs="+")
    f.add_argument("--l2", type=float, default=1.0)
    f.add_argument("--min-gain", type=float, default=0.005)
    f.add_argument("--twin", default="", help="docs/twin/score.py's files of the same attempts (comma-separated): "
                                               "the twin check becomes a feature")
    f.add_argument("--exclude", default="", help="features to leave out of the selection (comma-separated)")
    f.add_argument("--features", default="", help="fit exactly these features (comma-separated): no selection")
    f.add_argument("--judge", default=None, help="the judge of --features: one of --judges or all of them "
                                                 "joined by + (default)")
    s = sub.add_parser("score")
    s.add_argument("out")
    s.add_argument("calibrator")
    s.add_argument("files", nargs="+", help="NAME=ROWS[,ROWS...] or NAME+TWIN[,TWIN...]=ROWS[,...] (with the twin "
                                            "checks of the same attempts)")
    s.add_argument("--ci", action="store_true", help="also each AUC's 95 %% interval over all attempts, by "
                                                     "resampling whole rounds")
    j = sub.add_parser("judge")
    j.add_argument("store", help="the --store folder of the rows' rounds")
    j.add_argument("files", nargs="+")
    for sp in (f, s):
        sp.add_argument("--twin-rounds", action="store_true", help="only the rounds the twin files have (e.g. "
                                                                   "checks of the first 200 of 300 rounds)")
    for sp in (c, f, s, j):
        sp.add_argument("--judges", type=_judge_spec, default=JUDGES, metavar="NAME=CRITIC,...",
                        help="the judge critics (default: " + ",".join(f"{n}={p}" for n, p in JUDGES.items()) + ")")
    a = p.parse_args()
    if a.cmd == "fit":
        joined = "+".join(a.judges)
        a.judge = a.judge or joined
        if a.judge not in [*a.judges, joined]:
            p.error(f"--judge {a.judge!r}: choose one of {', '.join([*a.judges, joined])}")
    {"collect": collect, "fit": fit, "score": score, "judge": judge}[a.cmd](a)
