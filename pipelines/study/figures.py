"""The README's measured tables, written from the committed JSON: figures are generated, never copied.

A table lives in the README between ``<!-- figures:NAME -->`` and ``<!-- /figures:NAME -->``; :data:`BLOCKS`
maps each name to the function that writes it from its source files. ``python -m pipelines.figures`` rewrites
every block; ``--check`` (and ``tests/test_readme_figures.py``) fails when a block differs from its sources.
"""

from __future__ import annotations

import json
import os
import re
from collections.abc import Callable

from pipelines.study.errors import StudyError

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
HONEST_RUNS = "docs/honest/runs"
BENCH = "docs/bench.json"
_BLOCK = re.compile(r"(<!-- figures:(?P<name>[a-z0-9-]+) -->\n)(?P<body>.*?)(<!-- /figures:(?P=name) -->)", re.S)


def _load(root: str, rel: str) -> dict:
    path = os.path.join(root, rel)
    try:
        with open(path) as f:
            return json.load(f)
    except (OSError, ValueError) as exc:
        raise StudyError(f"cannot read {rel!r} for the README's figures: {exc}") from None


def _pct(rate, ci=None) -> str:
    if rate is None:
        return "–"
    s = f"{100 * rate:.1f}"
    return s + (f" [{100 * ci[0]:.1f}, {100 * ci[1]:.1f}]" if ci else "")


def cpu_kinds(root: str) -> str:
    """Inference on every CPU kind docs/bench.json has seen: the default runtime against the fastest."""
    kinds = _load(root, BENCH).get("by_cpu_kind") or {}
    rows = ["| CPU kind (`ranet.cpu`) | default runtime (precision) | network, default | fastest installed | default / "
            "fastest | frame to world grasps | every runtime's network median |",
            "|---|---|---|---|---|---|---|"]
    for kind in sorted(kinds):
        r = kinds[kind]
        d = r.get("default_runtime") or {}
        every = ", ".join(f"{n} {ms:.1f}" for n, ms in sorted(r["ranet_ms"].items(), key=lambda kv: kv[1]))
        rows.append(f"| {kind} | {d.get('name', '–')} ({d.get('precision', '–')}) | {d.get('median_ms', 0):.1f} ms | "
                    f"{r['ranet_best_runtime']} {r['ranet_best_ms']:.1f} ms | {r.get('default_runtime_ratio', 0):.2f}x"
                    f" | {r['frame_to_grasps_ms']:.1f} ms ({r['frame_to_grasps']['runtime']}) | {every} ms |")
    return "\n".join(rows) + "\n"


def _suite_rows(r: dict) -> list[tuple[str, str, str]]:
    """(figure, measured, goal) rows of one full run of the benchmark suite."""
    goals = r.get("goals", {})

    def goal(key):
        g = goals.get(key)
        return "—" if g is None else f"{g['goal']}: {'met' if g['met'] else '**not met**'}"

    ftg, ag = r["frame_to_grasps"], r["agreement"]
    every = " / ".join(f"{n} {ms:.1f}" for n, ms in r["ranet_ms"].items())
    return [
        ("RANET-RGBD torch fp32 median / p90", f"{r['ranet_fp32_ms']:.1f} / {r['ranet_fp32_p90_ms']:.1f} ms", "—"),
        ("RANET-RGBD torch bf16 channels-last median / p90",
         f"{r['ranet_bf16_ms']:.1f} / {r['ranet_bf16_p90_ms']:.1f} ms", goal("ranet_bf16_ms")),
        ("GR-ConvNet-like / GG-CNN2-like torch bf16", f"{r['grconvnet_bf16_ms']:.1f} / {r['ggcnn2_bf16_ms']:.1f} ms",
         "—"),
        ("every installed runtime, network median (taken in turns)", every + " ms", "—"),
        ("fastest runtime", f"{r['ranet_best_runtime']} {r['ranet_best_ms']:.1f} ms", goal("ranet_best_ms")),
        ("frame to world grasps (the loop's planner, best of 3 per frame)",
         f"{ftg['median_ms']:.1f} ms ({ftg['runtime']}), network {ftg['network_median_ms']:.1f} ms",
         goal("frame_to_grasps_ms")),
        ("best grasp of every runtime = torch fp32's (lowest; 2 px / 10°)",
         f"{100 * r['best_grasp_agreement']:.1f} % of {ag['scenes']} scenes", goal("best_grasp_agreement")),
        ("RANET GFLOP per pass; bf16 matmul peak in the same run; share of it",
         f"{r['ranet_gflop']:.2f}; {r['peak_gflops']:.0f} GFLOP/s; {100 * r['fraction_of_peak']:.1f} %", "—"),
        ("IK median / trajectory planning median", f"{r['ik_median_ms']:.2f} / {r['trajectory_median_ms']:.2f} ms",
         "—"),
        ("simulation (5-object clutter scene)", f"{r['sim_steps_per_s']:,.0f} steps/s", "—"),
        ("one clutter round (RANET)", f"{r['clutter_round_s']:.2f} s", goal("clutter_round_s")),
        ("evaluator, 2 workers over 1 (steady / with start-up)",
         f"{r['eval_speedup_2_workers']:.2f}x / {r['eval_speedup_2_workers_with_startup']:.2f}x",
         goal("eval_speedup_2_workers")),
        ("Ray evaluator, 2 workers over 1 (steady / with start-up)",
         f"{r['ray_speedup_2_workers']:.2f}x / {r.get('ray_speedup_2_workers_with_startup', 0):.2f}x",
         goal("ray_speedup_2_workers")),
    ]


def bench_suite(root: str) -> str:
    """The benchmark suite's last full run on every CPU kind, a column each."""
    kinds = _load(root, BENCH).get("by_cpu_kind") or {}
    names = sorted(kinds)
    per = {k: _suite_rows(kinds[k]) for k in names}
    rows = ["| figure | " + " | ".join(f"{k}: measured | goal" for k in names) + " |",
            "|---|" + "---|---|" * len(names)]
    for i, (label, _, _) in enumerate(per[names[0]] if names else []):
        rows.append(f"| {label} | " + " | ".join(f"{per[k][i][1]} | {per[k][i][2]}" for k in names) + " |")
    return "\n".join(rows) + "\n"


HONEST_CELLS = (("pile_primitive", "`pile`, primitives"), ("packed_primitive", "`packed`, primitives"),
                ("single", "`single`, primitives"), ("pile_heldout", "`pile`, held-out household families"),
                ("packed_heldout", "`packed`, held-out household families"))
"""The re-measured cells (``docs/honest/measure.sh``) in table order."""


SIM_ORACLE = {"pile_primitive": "docs/protocol/summaries/protocol_pile_sim-oracle_none.json",
              "packed_primitive": "docs/protocol/summaries/protocol_packed_sim-oracle_none.json",
              "single": "docs/protocol/summaries/simoracle_single_500.json",
              "pile_heldout": "docs/families/pile_simoracle.json",
              "packed_heldout": "docs/families/packed_simoracle.json"}
"""The sim-oracle ceiling of each cell: its committed runs from the same first seed (it reads the simulator by
definition, so the collision rule does not change it; not re-run)."""


def _summary(root: str, name: str) -> dict | None:
    cell, _, planner = name.rpartition("_")
    rel = SIM_ORACLE[cell] if planner == "sim-oracle" and cell in SIM_ORACLE else \
        os.path.join(HONEST_RUNS, name, "summary.json")
    return _load(root, rel) if os.path.isfile(os.path.join(root, rel)) else None


def honest(root: str) -> str:
    """Every closed-loop cell: the network under the observed collision check, the two ceilings, the gap split
    into ranking and candidates, and the network under the simulator's check beside them."""
    head = ("| cell (rounds) | RANET, observed check: GSR % [95 % CI] | DR % | **ceiling** ranet-lookahead GSR / DR"
            " | **ceiling** sim-oracle GSR / DR | gap: ranking / candidates (DR points) | RANET, simulator check "
            "(earlier rule): GSR / DR |")
    rows = [head, "|---|---|---|---|---|---|---|"]
    for key, label in HONEST_CELLS:
        s = {p: _summary(root, f"{key}_{p}") for p in ("ranet_observed", "ranet-lookahead", "sim-oracle",
                                                        "ranet_simulator")}
        net = s["ranet_observed"]
        if net is None:
            rows.append(f"| {label} | not measured | | | | | |")
            continue

        def both(x):
            return "–" if x is None else (f"{_pct(x['grasp_success_rate'], x['grasp_success_ci95'])} / "
                                          f"{_pct(x['declutter_rate'], x['declutter_ci95'])} ({x['rounds']})")

        la, so = s["ranet-lookahead"], s["sim-oracle"]
        gap = "–"
        if la is not None and so is not None:
            gap = (f"{100 * (la['declutter_rate'] - net['declutter_rate']):+.1f} / "
                   f"{100 * (so['declutter_rate'] - la['declutter_rate']):+.1f}")
        rows.append(f"| {label} ({net['rounds']}) | {_pct(net['grasp_success_rate'], net['grasp_success_ci95'])} | "
                    f"{_pct(net['declutter_rate'], net['declutter_ci95'])} | {both(la)} | {both(so)} | {gap} | "
                    f"{both(s['ranet_simulator'])} |")
    return "\n".join(rows) + "\n"


def per_family(root: str) -> str:
    """Grasp success per object family on the held-out household families (`pile`, RANET under the observed
    check): every attempt counts for the object it touched or, for a miss, the object nearest its centre."""
    cols = (("ranet_observed", "RANET, observed check"), ("ranet_simulator", "RANET, simulator check"),
            ("ranet-lookahead", "ranet-lookahead (ceiling)"), ("sim-oracle", "sim-oracle (ceiling)"))
    sums = {k: _summary(root, f"pile_heldout_{k}") for k, _ in cols}
    shapes = sorted({s for v in sums.values() if v for s in v.get("success_per_shape", {})})
    rows = ["| family | " + " | ".join(f"{label}: successes / attempts (%)" for _, label in cols) + " |",
            "|---|" + "---|" * len(cols)]
    for shape in shapes:
        cells = []
        for k, _ in cols:
            r = (sums[k] or {}).get("success_per_shape", {}).get(shape)
            cells.append("–" if r is None else f"{r['successes']} / {r['attempts']} ({100 * r['rate']:.0f})")
        rows.append(f"| {shape} | " + " | ".join(cells) + " |")
    return "\n".join(rows) + "\n"


ENGINE_RUNS = "docs/engine/runs"
"""The data engine's network on the honest cells' seeds and rule (``docs/engine/run.sh eval``)."""


def _auc(s: dict) -> str:
    a = ((s.get("quality_calibration") or {}).get("all") or {}).get("auc")
    return "–" if a is None else f"{a:.2f}"


def _run_summary(root: str, rel: str) -> dict | None:
    return _load(root, rel) if os.path.isfile(os.path.join(root, rel)) else None


def _engine_table(root: str, old_of: Callable[[str], dict | None], new_runs: str, name: str = "engine",
                  old_name: str = "shipped") -> str:
    rows = [f"| cell (rounds) | {old_name}: GSR % [95 % CI] | {name}: GSR % [95 % CI] | {old_name} / {name} DR % | "
            f"quality AUC {old_name} / {name} | GSR intervals |", "|---|---|---|---|---|---|"]
    for key, label in HONEST_CELLS:
        old = old_of(key)
        new = _run_summary(root, os.path.join(new_runs, key, "summary.json"))
        if old is None or new is None:
            rows.append(f"| {label} | {'–' if old is None else _pct(old['grasp_success_rate'])} | not measured "
                        "| | | |")
            continue
        lo_o, hi_o = old["grasp_success_ci95"]
        lo_n, hi_n = new["grasp_success_ci95"]
        verdict = "overlap" if lo_n <= hi_o and lo_o <= hi_n else (f"{name} higher" if lo_n > hi_o else
                                                                     f"{name} lower")
        rows.append(f"| {label} ({new['rounds']}) | {_pct(old['grasp_success_rate'], old['grasp_success_ci95'])} | "
                    f"{_pct(new['grasp_success_rate'], new['grasp_success_ci95'])} | "
                    f"{_pct(old['declutter_rate'])} / {_pct(new['declutter_rate'])} | {_auc(old)} / {_auc(new)} | "
                    f"{verdict} |")
    return "\n".join(rows) + "\n"


def engine(root: str) -> str:
    """Shipped RANET against the data engine's network, cell by cell, on the same seeds under the observed
    check: grasp success and declutter with their intervals, the quality AUC of the executed attempts, and
    whether the intervals of grasp success overlap."""
    return _engine_table(root, lambda key: _summary(root, f"{key}_ranet_observed"), ENGINE_RUNS)


ENGINE3_RUNS = "docs/engine/runs3"
ENGINE3_SHIPPED_RUNS = "docs/engine/runs3_shipped"
"""Round 3's network and the shipped one, both measured on one machine (``CK=... RUNS=... run.sh eval``)."""


def engine3(root: str) -> str:
    """As :func:`engine` for round 3's network, against the shipped network run on the same machine."""
    return _engine_table(root, lambda key: _run_summary(root, os.path.join(ENGINE3_SHIPPED_RUNS, key,
                                                                           "summary.json")), ENGINE3_RUNS)


CRITIC_RUNS = "docs/critic/runs"
"""The shipped network with the shipped grasp critic ordering its candidates (``docs/critic/run.sh eval``)."""


def critic(root: str) -> str:
    """As :func:`engine3` for the shipped network + the grasp critic, against the shipped network alone run on the
    same machine (the quality of the critic's rows is its P(success))."""
    return _engine_table(root, lambda key: _run_summary(root, os.path.join(ENGINE3_SHIPPED_RUNS, key,
                                                                           "summary.json")), CRITIC_RUNS, "critic")


LINE_RUNS = "docs/line/runs"
"""The shipped network and critic with the straight vertical descent and lift (``RUNS=docs/line/runs
docs/critic/run.sh eval``)."""


def line(root: str) -> str:
    """The shipped network + critic with the straight descent and lift, against the same weights with the earlier
    joint-space descent (:data:`CRITIC_RUNS`), same seeds, rule and machine."""
    return _engine_table(root, lambda key: _run_summary(root, os.path.join(CRITIC_RUNS, key, "summary.json")),
                         LINE_RUNS, "straight", "joint-space")


DEPTH_RUNS = "docs/depth/runs"
"""The shipped network and critic with the TCP 12 mm below the grasp's top instead of 22 (``RUNS=docs/depth/runs
docs/critic/run.sh eval``)."""


def depth(root: str) -> str:
    """The shipped network + critic grasping 12 mm below the top, against the same weights at 22 mm with the same
    straight descent (:data:`LINE_RUNS`), same seeds, rule and machine."""
    return _engine_table(root, lambda key: _run_summary(root, os.path.join(LINE_RUNS, key, "summary.json")),
                         DEPTH_RUNS, "12 mm", "22 mm")


RELABEL_RUNS = (("shipped critic", DEPTH_RUNS), ("critic 4", "docs/relabel/runs"), ("critic 5", "docs/relabel/runs_c5"))
"""Round 7: the shipped network ordered by the shipped critic and by the critics fine-tuned on trials at the 12 mm
grasp depth (``RUNS=... CRITIC=... docs/critic/run.sh eval``), same seeds, rule and machine."""


def _critics_table(root: str, runs: tuple[tuple[str, str], ...]) -> str:
    """Grasp success [95 % CI] and the executed attempts' quality AUC of every (name, runs folder) of ``runs``,
    cell by cell; a critic whose cell was not run shows "not run"."""
    rows = ["| cell (rounds) | " + " | ".join(f"{name}: GSR % [95 % CI], AUC" for name, _ in runs) + " |",
            "|---|" + "---|" * len(runs)]
    for key, label in HONEST_CELLS:
        sums = [_run_summary(root, os.path.join(folder, key, "summary.json")) for _, folder in runs]
        if not any(sums):
            continue
        n = next(s["rounds"] for s in sums if s)
        cells = ["not run" if s is None else f"{_pct(s['grasp_success_rate'], s['grasp_success_ci95'])}, {_auc(s)}"
                 for s in sums]
        rows.append(f"| {label} ({n}) | " + " | ".join(cells) + " |")
    return "\n".join(rows) + "\n"


def relabel(root: str) -> str:
    """The critics of :data:`RELABEL_RUNS`, cell by cell (:func:`_critics_table`)."""
    return _critics_table(root, RELABEL_RUNS)


CONTEXT_RUNS = (("shipped critic", DEPTH_RUNS), ("critic 5", "docs/relabel/runs_c5"),
                ("critic 6 (context)", "docs/context/runs"), ("critic 7 (context, round 5)", "docs/context/runs_c7"))
"""Round 8: critic 5, the same critic with the context channel (``docs/critic/run.sh train6``) and that one
fine-tuned on its own choices (``mine5``, ``train7``), same seeds, rule and machine as :data:`RELABEL_RUNS`."""


def context(root: str) -> str:
    """The critics of :data:`CONTEXT_RUNS`, cell by cell (:func:`_critics_table`)."""
    return _critics_table(root, CONTEXT_RUNS)


RECT_CRITICS = (("shipped critic", "docs/relabel/rect_{}_shipped.json", "docs/rect/{}_shipped.json"),
                ("critic 6", "docs/context/rect_{}_c6.json", "docs/rect/{}_c6.json"),
                ("critic 7", "docs/context/rect_{}_c7.json", "docs/rect/{}_c7.json"))
"""Round 9: (name, scores on the sparse test labels of rounds 6-8, scores on the dense ones of ``docs/rect/run.sh``);
``{}`` is ``family_wise`` or ``image_wise``."""


def _rect_cell(root: str, rel: str | None, split: str, why: bool) -> str:
    s = _run_summary(root, rel.format(split)) if rel else None
    if s is None:
        return "not run"
    cell = f"{100 * s['accuracy']:.1f} ({s['correct']}/{s['images']})"
    if why and "wrong_on_failed_trial" in s:
        cell += f"; wrong: {s['wrong_on_failed_trial']} failed trial, {s['wrong_unlabelled']} no trial"
    return cell


def rect(root: str) -> str:
    """The rectangle metric of each critic of :data:`RECT_CRITICS` on the sparse and the dense test labels, with
    what the wrong top grasps matched (dense only: the sparse scores predate ``top_label``), and the critic's AUC
    on the dense trials."""
    rows = ["| critic | family-wise, 4 × 4 labels / object | family-wise, 12 × 8 | image-wise, 4 × 4 "
            "| image-wise, 12 × 8 | critic AUC on the 12 × 8 trials, held-out / seen |", "|---|---|---|---|---|---|"]
    for name, sparse, dense in RECT_CRITICS:
        cells = [_rect_cell(root, rel, split, rel is dense) for split in ("family_wise", "image_wise")
                 for rel in (sparse, dense)]
        aucs = [(_run_summary(root, dense.format(split)) or {}).get("critic_auc") for split in ("family_wise",
                                                                                               "image_wise")]
        auc = " / ".join("–" if a is None else f"{a:.3f}" for a in aucs)
        rows.append(f"| {name} | " + " | ".join(cells) + f" | {auc} |")
    return "\n".join(rows) + "\n"


POOLED_RUNS = (("shipped critic", (DEPTH_RUNS, "docs/relabel/runs_shipped_more")),
               ("critic 6", ("docs/context/runs", "docs/context/runs_more")),
               ("critic 7", ("docs/context/runs_c7", "docs/context/runs_c7_more")),
               ("critics 6 + 7 (ensemble)", ("docs/ensemble/runs",)))
"""Round 9: each critic's held-out cells on every seed set run (seeds 2000000 and, in the second folder, 2000300
for the ``pile`` and 2000200 for the ``packed``), pooled."""


def _pooled_run(root: str, rel) -> dict | None:
    """The summary of an ``evaluate`` folder, or for a tuple of them the pooled figures :func:`pooled` and
    :func:`default_planner` show (None if any is missing): rates with Wilson intervals over every attempt / object,
    the AUC over every executed attempt."""
    if rel is None:
        return None
    if isinstance(rel, str):
        return _run_summary(root, os.path.join(rel, "summary.json"))
    import numpy as np

    from pipelines.batch.calibration import auc, executed, read_episodes
    from pipelines.batch.stats import wilson_interval

    sums = [_run_summary(root, os.path.join(r, "summary.json")) for r in rel]
    if any(x is None for x in sums):
        return None
    k, n = sum(x["successes"] for x in sums), sum(x["attempts"] for x in sums)
    removed = sum(round(x["declutter_rate"] * x["objects"]) for x in sums)
    objects = sum(x["objects"] for x in sums)
    ex = [r for d in rel for r in executed(read_episodes(os.path.join(root, d, "episodes.jsonl")))]
    a = auc(np.array([r[0] for r in ex]), np.array([r[1] for r in ex], bool))
    return {"rounds": sum(x["rounds"] for x in sums), "grasp_success_rate": k / n,
            "grasp_success_ci95": wilson_interval(k, n), "declutter_rate": removed / objects,
            "declutter_ci95": wilson_interval(removed, objects), "seed_blocks": 1,
            "rounds_cleared": sum(x["rounds_cleared"] for x in sums), "quality_calibration": {"all": {"auc": a}}}


def pooled(root: str) -> str:
    """Grasp success [Wilson 95 % CI] and executed-attempt quality AUC of each critic of :data:`POOLED_RUNS`, its
    held-out ``pile`` and ``packed`` rounds pooled over the seed sets run (the rounds in brackets)."""
    rows = ["| critic | held-out `pile`: GSR % [95 % CI] (rounds), AUC | held-out `packed`: GSR % [95 % CI] (rounds), "
            "AUC | both: AUC |", "|---|---|---|---|"]
    for name, folders in POOLED_RUNS:
        cells, both = [], ()
        for key in ("pile_heldout", "packed_heldout"):
            rel = tuple(os.path.join(f, key) for f in folders if os.path.isfile(os.path.join(root, f, key,
                                                                                            "summary.json")))
            s = _pooled_run(root, rel) if rel else None
            if s is None:
                cells.append("not run")
                continue
            both += rel
            cells.append(f"{_pct(s['grasp_success_rate'], s['grasp_success_ci95'])} ({s['rounds']}), "
                         f"{s['quality_calibration']['all']['auc']:.3f}")
        a = _pooled_run(root, both)["quality_calibration"]["all"]["auc"] if both else None
        rows.append(f"| {name} | " + " | ".join(cells) + f" | {'–' if a is None else f'{a:.3f}'} |")
    return "\n".join(rows) + "\n"


DENSE_RUNS = (("ranet, shipped critic", DEPTH_RUNS), ("ranet, critic 6", "docs/context/runs"),
              ("ranet-dense, shipped critic", "docs/dense/runs"), ("ranet-dense, critic 6", "docs/dense/runs_c6"))
"""Round 9: ``--planner ranet-dense`` (a grid of grasps where few candidates convince the critic) against ``ranet``,
each with the shipped critic and critic 6, same seeds, rule and machine."""


def dense(root: str) -> str:
    """The planners and critics of :data:`DENSE_RUNS`, cell by cell: grasp success [95 % CI], declutter and the
    executed attempts' quality AUC; the cells both planners ran with the shipped critic (the runs shared the CPU
    unevenly, so their timings are not compared here)."""
    rows = ["| cell (rounds) | " + " | ".join(f"{name}: GSR % [95 % CI], DR %, AUC" for name, _ in DENSE_RUNS)
            + " |", "|---|" + "---|" * len(DENSE_RUNS)]
    for key, label in HONEST_CELLS:
        sums = [_run_summary(root, os.path.join(folder, key, "summary.json")) for _, folder in DENSE_RUNS]
        if sums[0] is None or sums[2] is None:  # ranet against ranet-dense, both with the shipped critic
            continue
        cells = ["not run" if s is None else
                 f"{_pct(s['grasp_success_rate'], s['grasp_success_ci95'])}, {_pct(s['declutter_rate'])}, {_auc(s)}"
                 + ("" if s["rounds"] == sums[0]["rounds"] else f" ({s['rounds']} rounds)") for s in sums]
        rows.append(f"| {label} ({sums[0]['rounds']}) | " + " | ".join(cells) + " |")
    return "\n".join(rows) + "\n"


DEFAULT_CELLS = (("`pile`, primitives", f"{DEPTH_RUNS}/pile_primitive", "docs/default/runs/pile_primitive"),
                 ("`packed`, primitives", f"{DEPTH_RUNS}/packed_primitive", "docs/default/runs/packed_primitive"),
                 ("`single`, primitives", f"{DEPTH_RUNS}/single", "docs/default/runs/single"),
                 ("`pile`, held-out household families", f"{DEPTH_RUNS}/pile_heldout", "docs/dense/runs/pile_heldout"),
                 ("`pile`, held-out household families, seeds 2000300…",
                  "docs/relabel/runs_shipped_more/pile_heldout", "docs/default/runs_more/pile_heldout"),
                 ("`pile`, held-out household families, both seed sets",
                  (f"{DEPTH_RUNS}/pile_heldout", "docs/relabel/runs_shipped_more/pile_heldout"),
                  ("docs/dense/runs/pile_heldout", "docs/default/runs_more/pile_heldout")),
                 ("`packed`, held-out household families", f"{DEPTH_RUNS}/packed_heldout",
                  "docs/dense/runs/packed_heldout"),
                 ("`clutter`, seeds 200000…", "docs/default/runs_ranet/clutter", "docs/default/runs/clutter"),
                 ("`clutter`, `make demo`'s scene (seeds 0–99)", "docs/default/runs_ranet/demo_scene",
                  "docs/default/runs/demo_scene"),
                 ("`pile`, primitives, gaussian depth noise", "docs/default/runs_ranet/pile_primitive_gaussian",
                  "docs/default/runs/pile_primitive_gaussian"),
                 ("`packed`, primitives, gaussian depth noise", "docs/default/runs_ranet/packed_primitive_gaussian",
                  "docs/default/runs/packed_primitive_gaussian"))
"""Round 10: ``ranet-dense``, the default planner since, against ``ranet`` (both with the shipped weights and
critic, the observed collision check; ``docs/default/measure.sh``; ``ranet`` with depth noise in round 11): (label,
``ranet`` run, ``ranet-dense`` run),
a run being an ``evaluate`` folder, a tuple of them (their rounds pooled) or None (not run)."""


def _interval_verdict(old: dict, new: dict) -> str:
    """Whether ``new``'s grasp-success interval is clear of ``old``'s (higher or lower) or overlaps it."""
    (lo_o, hi_o), (lo_n, hi_n) = old["grasp_success_ci95"], new["grasp_success_ci95"]
    return "clear, higher" if lo_n > hi_o else "clear, lower" if hi_n < lo_o else "overlap"


def default_planner(root: str) -> str:
    """Every cell of :data:`DEFAULT_CELLS`: grasp success [95 % CI] (rounds) and declutter of both planners, the
    mean +- std over seed blocks and the tables cleared of ``ranet-dense``, the executed attempts' quality AUC, and
    whether the grasp-success intervals overlap."""
    rows = ["| cell | `ranet`: GSR % [95 % CI] (rounds), DR % | `ranet-dense`: GSR % [95 % CI] (rounds) | "
            "`ranet-dense`: DR % [95 % CI] | `ranet-dense`: mean ± std over blocks (GSR / DR %) | "
            "`ranet-dense`: tables cleared | quality AUC `ranet` / `ranet-dense` | GSR intervals |",
            "|---|---|---|---|---|---|---|---|"]
    for label, old_rel, new_rel in DEFAULT_CELLS:
        old, new = _pooled_run(root, old_rel), _pooled_run(root, new_rel)
        if new is None:
            rows.append(f"| {label} | | not measured | | | | | |")
            continue
        was = "–" if old is None else (f"{_pct(old['grasp_success_rate'], old['grasp_success_ci95'])} "
                                       f"({old['rounds']}), {_pct(old['declutter_rate'])}")
        spread = "–" if new.get("seed_blocks", 1) < 2 else "{:.1f} ± {:.1f} / {:.1f} ± {:.1f}".format(
            *(100 * x for key in ("grasp_success_rate", "declutter_rate") for x in new["block_mean_std"][key]))
        verdict = "–" if old is None else _interval_verdict(old, new)
        rows.append(f"| {label} | {was} | {_pct(new['grasp_success_rate'], new['grasp_success_ci95'])} "
                    f"({new['rounds']}) | {_pct(new['declutter_rate'], new['declutter_ci95'])} | {spread} | "
                    f"{new['rounds_cleared']}/{new['rounds']} | {'–' if old is None else _auc(old)} / {_auc(new)} "
                    f"| {verdict} |")
    return "\n".join(rows) + "\n"


ROBUST_CELLS = (("`pile`, seeds 2000000…", "docs/dense/runs/pile_heldout", "docs/robust/runs/pile_heldout_2000000"),
                ("`pile`, seeds 2000300…", "docs/default/runs_more/pile_heldout",
                 "docs/robust/runs/pile_heldout_2000300"),
                ("`pile`, both seed sets", ("docs/dense/runs/pile_heldout", "docs/default/runs_more/pile_heldout"),
                 ("docs/robust/runs/pile_heldout_2000000", "docs/robust/runs/pile_heldout_2000300")),
                ("`packed`, seeds 2000000…", "docs/dense/runs/packed_heldout",
                 "docs/robust/runs/packed_heldout_2000000"))
"""Round 11: the held-out families with ``ranet-dense`` and the shipped critic against the robust critic (trained on
the share of moved re-tries that held; ``docs/robust/run.sh``): (label, shipped-critic run, robust-critic run)."""


def _two_runs(root: str, cells, old_name: str, new_name: str) -> str:
    """A table of ``cells`` ((label, old run, new run)): grasp success [95 % CI] (rounds), declutter and the executed
    attempts' quality AUC of each run, and whether the grasp-success intervals overlap."""
    rows = [f"| held-out families | {old_name}: GSR % [95 % CI] (rounds), DR %, AUC | {new_name}: GSR % "
            "[95 % CI] (rounds), DR %, AUC | GSR intervals |", "|---|---|---|---|"]
    for label, old_rel, new_rel in cells:
        runs = [_pooled_run(root, rel) for rel in (old_rel, new_rel)]
        cells_ = ["not run" if r is None else f"{_pct(r['grasp_success_rate'], r['grasp_success_ci95'])} "
                  f"({r['rounds']}), {_pct(r['declutter_rate'])}, {_auc(r)}" for r in runs]
        verdict = "–" if None in runs else _interval_verdict(*runs)
        rows.append(f"| {label} | {cells_[0]} | {cells_[1]} | {verdict} |")
    return "\n".join(rows) + "\n"


def robust_critic(root: str) -> str:
    """Every cell of :data:`ROBUST_CELLS` with the shipped and the robust critic (:func:`_two_runs`)."""
    return _two_runs(root, ROBUST_CELLS, "shipped critic", "robust critic")


CALIB_SCORE = "docs/calib/score.json"
CALIB_SCORES = (("quality", "the choosing critic's P (what the loop records without a calibrator)"),
                ("robust", "the robust critic as a judge (it did not choose)"),
                ("c7", "critic 7 as a judge"),
                ("quality + robust", "mean logit of the choosing critic and the robust one"),
                ("calibrated", "the calibrator (fitted on the seen rows: in-sample there)"))
"""Round 12: the AUC of each score of an executed grasp, success vs failure (``docs/calib/run.sh score``)."""


def _f3(x) -> str:
    return "–" if x is None else f"{x:.3f}"


def _parts(auc: dict) -> str:
    """An AUC cell: over all executed attempts, the grid's and the network's candidates."""
    return " / ".join(_f3(auc[part]) for part in ("all", "grid", "network"))


def _with_ci(auc: dict) -> str:
    """An AUC cell: over all executed attempts, with its 95 % interval over rounds."""
    lo, hi = auc["all_ci"]
    return f"{_f3(auc['all'])} [{lo:.2f}, {hi:.2f}]"


def _score_table(root: str, rel: str, scores, cell=_parts, what: str = "all / grid / network") -> str:
    """Every score of ``scores`` ((key, label), or (key, label, file) for a score of another file of the same rows)
    on the rows of ``rel`` (``docs/calib/collect.py score``'s json), per set of rows: by default the AUC over all
    executed attempts and over the grid's and the network's candidates apart (``cell`` formats another)."""
    files = {rel: _load(root, rel)}
    runs = files[rel]["runs"]
    head = " | ".join(f"{name} ({r['rounds']} rounds, {r['attempts']} attempts, {r['failures']} misses): {what}"
                      for name, r in runs.items())
    rows = [f"| score | {head} |", "|---|" + "---|" * len(runs)]
    for key, label, *other in scores:
        src = other[0] if other else rel
        if src not in files:
            files[src] = _load(root, src)
        rows.append(f"| {label} | " + " | ".join(cell(files[src]["runs"][name]["auc"][key]) for name in runs) + " |")
    return "\n".join(rows) + "\n"


def _ci_table(rel: str, scores) -> Callable[[str], str]:
    """The block of every score of ``scores`` on the rows of ``rel``, each AUC with its 95 % interval
    (:func:`_score_table`)."""
    return lambda root: _score_table(root, rel, scores, _with_ci, "AUC [95 % CI]")


def calibrator(root: str) -> str:
    """Every score of :data:`CALIB_SCORES` on the rows of :data:`CALIB_SCORE` (:func:`_score_table`)."""
    return _score_table(root, CALIB_SCORE, CALIB_SCORES)


CALIB_CELLS = (("`pile`, seeds 2000000…", "docs/dense/runs/pile_heldout", "docs/calib/runs/pile_heldout_2000000"),)
"""Round 12: the held-out families with ``ranet-dense`` and the shipped critic, without and with the seen-family
calibrator (``docs/calib/run.sh eval``): (label, run without, run with)."""


def calibrator_loop(root: str) -> str:
    """Every cell of :data:`CALIB_CELLS` without and with the calibrator (:func:`_two_runs`)."""
    return _two_runs(root, CALIB_CELLS, "critic's P", "calibrated")


TWIN_SCORE = "docs/twin/score.json"
TWIN_SCORES = (CALIB_SCORES[0], CALIB_SCORES[3],  # the critic's P, and its mean logit with the robust critic's
               ("twin", "the twin check: the share of its 7 trials on the twin that held"),
               ("twin, then quality", "the twin check, ties broken by the critic's P"),
               ("calibrated", "the calibrator the selection chose with the twin among the features (it left the "
                              "twin out: round 12's; fitted on the seen rows, in-sample there)"))
"""Round 13: the AUC of each score of an executed grasp with the twin check (``docs/twin/run.sh auc``)."""


def twin(root: str) -> str:
    """Every score of :data:`TWIN_SCORES` on the rows of :data:`TWIN_SCORE` (:func:`_score_table`)."""
    return _score_table(root, TWIN_SCORE, TWIN_SCORES)


TWIN_CEILING = "docs/twin/ceiling.json"
TWIN_CEILING_SCORES = (("quality", "the choosing critic's P"), ("twin", "the twin check (the depth image only)"),
                       ("twin, then quality", "the twin check, ties broken by the critic's P"),
                       ("true state", "the same check on the true state (privileged: shapes, poses, masses)"),
                       ("true state, then quality", "the true-state check, ties broken by the critic's P"))
"""Round 13: the twin check against the same check on the simulator's true state (``docs/twin/ceiling.py``)."""


def _ceiling_table(root: str, scores) -> tuple[dict, list[str]]:
    """The rows of a table of ``scores`` ((key, label)) over the ceiling's runs (:data:`TWIN_CEILING`)."""
    runs = _load(root, TWIN_CEILING)["runs"]
    names = {"seen": "seen", "heldout": "held-out"}
    head = " | ".join(f"{names.get(n, n)} ({r['rounds']} rounds with a miss, {r['attempts']} attempts, "
                      f"{r['failures']} misses)" for n, r in runs.items())
    rows = [f"| score | {head} |", "|---|" + "---|" * len(runs)]
    for key, label in scores:
        rows.append(f"| {label} | " + " | ".join(f"{r['auc'][key]:.3f}" for r in runs.values()) + " |")
    return runs, rows


def twin_ceiling(root: str) -> str:
    """The AUC of each score of :data:`TWIN_CEILING_SCORES` over the executed attempts of the rounds with a miss."""
    runs, rows = _ceiling_table(root, TWIN_CEILING_SCORES)
    rows.append("| the twin and the true state agree on whether all 7 trials hold | "
                + " | ".join(f"{100 * r['twin_agrees_all_held']:.0f} %" for r in runs.values()) + " |")
    return "\n".join(rows) + "\n"


TWIN_SLIP_SCORE = "docs/twin/score_slip.json"
TWIN_SLIP_SCORES = (("quality", "the choosing critic's P"), TWIN_SCORES[3],
                    ("twin slip", "the twin's slip alone (less is better)"),
                    ("calibrated", "1. the selection, the slip among the features (round 12's calibrator again)"),
                    ("calibrated", "2. its features and both twin features (declared before any held-out score)",
                     "docs/twin/score_slip_judges.json"),
                    ("calibrated", "3. the critic's P, the twin and the slip, no judge (declared after held-out's "
                                   "score of 2; before B)", "docs/twin/score_slip_physical.json"),
                    ("calibrated", "4. the selection without the judges (declared before B)",
                     "docs/twin/score_slip_nojudge.json"))
"""Round 14: the AUC of each score of an executed grasp with the twin's slip (``docs/twin/run.sh auc-slip``)."""


twin_slip = _ci_table(TWIN_SLIP_SCORE, TWIN_SLIP_SCORES)


TWIN_SLIP_CEILING_SCORES = (("twin slip", "the twin's slip (the depth image only)"),
                            ("true state slip", "the slip on the true state (privileged)"),
                            ("calibrated, twin", "the no-judge calibrator (critic's P, twin, slip) on the twin's "
                                                 "checks"),
                            ("calibrated, true state", "the same calibrator on the true state's checks"))
"""Round 14: the slip, and the no-judge calibrator, on the twin and on the true state (``docs/twin/run.sh
ceiling``)."""


def twin_slip_ceiling(root: str) -> str:
    """The AUC of each score of :data:`TWIN_SLIP_CEILING_SCORES` over the executed attempts of the rounds with a
    miss (:func:`twin_ceiling`'s rows)."""
    return "\n".join(_ceiling_table(root, TWIN_SLIP_CEILING_SCORES)[1]) + "\n"


TWIN_DENSITY = "docs/twin/density.json"
TWIN_DENSITY_SCORE = "docs/twin/score_density.json"
TWIN_DENSITY_SCORES = (("quality", "the choosing critic's P"),
                       ("twin, then quality", "the lighter twin's check, ties broken by the critic's P"),
                       ("twin slip", "the lighter twin's slip alone (less is better)"),
                       ("calibrated", "calibrator 2's features on the lighter twin (fitted on the seen rows)"),
                       ("calibrated", "round 14's calibrator 2 (600 kg/m^3), for comparison",
                        "docs/twin/score_slip_judges.json"))
"""Round 15: the twin's density chosen on the seen rows, and every score with the lighter twin's checks (``docs/twin/
run.sh choose score-density``)."""


def twin_density(root: str) -> str:
    """The seen rows' cross-validated AUC at each density of :data:`TWIN_DENSITY`, then every score of
    :data:`TWIN_DENSITY_SCORES` (:func:`_score_table`)."""
    d = _load(root, TWIN_DENSITY)
    cv = d["cv_auc_by_density"]
    rows = ["| the twin's density [kg/m^3] | " + " | ".join(f"{k}{' (chosen)' if int(k) == d['chosen'] else ''}"
                                                         for k in cv) + " |",
            "|---|" + "---|" * len(cv),
            "| calibrator 2's features: 5-fold cross-validated AUC on the seen rows | "
            + " | ".join(f"{v:.3f}" for v in cv.values()) + " |"]
    return "\n".join(rows) + "\n\n" + _score_table(root, TWIN_DENSITY_SCORE, TWIN_DENSITY_SCORES, _with_ci,
                                                   "AUC [95 % CI]")


TWIN_HANDS = "docs/twin/hands.json"
"""Round 15: the check with either hand, on the true state and on the twin (``docs/twin/run.sh hands``)."""


def twin_hands(root: str) -> str:
    """Per check of :data:`TWIN_HANDS` and set of rounds with a miss: the AUC of its held share and of its slip,
    with their 95 % intervals over rounds, and the misses that held in all 7 trials."""
    runs = _load(root, TWIN_HANDS)["runs"]
    names = {"seen": "seen", "heldout": "held-out"}
    head = " | ".join(f"{names.get(n, n)} ({r['rounds']} rounds with a miss, {r['attempts']} attempts, "
                      f"{r['failures']} misses): held / slip / misses held in all 7" for n, r in runs.items())
    rows = [f"| check | {head} |", "|---|" + "---|" * len(runs)]
    for label in next(iter(runs.values()))["checks"]:
        cells = []
        for r in runs.values():
            c = r["checks"][label]
            cells.append(f"{c['held']:.3f} [{c['held_ci'][0]:.2f}, {c['held_ci'][1]:.2f}] / {c['slip']:.3f} "
                         f"[{c['slip_ci'][0]:.2f}, {c['slip_ci'][1]:.2f}] / {c['misses_all_held']}")
        rows.append(f"| {label} | " + " | ".join(cells) + " |")
    rows.append("| the arm's trial as planned, on the true state, ends as the loop's grasp did | "
                + " | ".join(f"{100 * r['arm_nominal_as_loop']:.0f} %" for r in runs.values()) + " |")
    return "\n".join(rows) + "\n"


ARM_LABELS_SCORE = "docs/armlabels/score.json"
ARM_LABELS_SCORES = (("quality", "the choosing critic's P (the shipped critic)"),
                     ("robust", "the robust critic as a judge"), ("c7", "critic 7 as a judge"),
                     ("arm", "the arm critic as a judge (the shipped critic fine-tuned on the arm's own labels)"),
                     ("quality + robust", "the mean logit of the critic's P and the robust critic's"),
                     ("calibrated", "round 12's calibrator (fitted on round 12's seen rows)"),
                     ("calibrated", "a calibrator selected again on these seen rows, the arm critic among its judges",
                      "docs/armlabels/score_fit.json"))
"""Round 16: the executed attempts of the default loop judged by a critic trained on the arm's own trials, beside the
shipped critic and the other judges (``docs/armlabels/run.sh score``, and ``fit`` for the last row)."""


arm_labels = _ci_table(ARM_LABELS_SCORE, ARM_LABELS_SCORES)


VIEWS_SCORE = "docs/views/score_carved_judges.json"
VIEWS_SCORES = (("quality", "the choosing critic's P"),
                ("twin, then quality", "the plain twin's check, ties broken by the critic's P",
                 "docs/views/score_plain_judges.json"),
                ("twin, then quality", "the carved twin's check, ties broken by the critic's P"),
                ("twin slip", "the plain twin's slip alone (less is better)", "docs/views/score_plain_judges.json"),
                ("twin slip", "the carved twin's slip alone (less is better)"),
                ("calibrated", "calibrator 2's features (both judges, the previous grasp, the twin, the slip) on the "
                               "plain twin", "docs/views/score_plain_judges.json"),
                ("calibrated", "calibrator 2's features on the carved twin"),
                ("calibrated", "calibrator 3's features (the critic's P, the twin, the slip) on the plain twin",
                 "docs/views/score_plain_physical.json"),
                ("calibrated", "calibrator 3's features on the carved twin", "docs/views/score_carved_physical.json"))
"""Round 17: the twin of the overhead depth image against the twin carved by four more looks at the same moment, on
the same executed attempts, each calibrator fitted on the seen rows (``docs/views/run.sh fit score``)."""


twin_views = _ci_table(VIEWS_SCORE, VIEWS_SCORES)


PUSH_SCORE = "docs/push/score_judges.json"
PUSH_SCORES = (("quality", "the choosing critic's P"),
               ("twin, then quality", "the twin's check, ties broken by the critic's P"),
               ("twin slip", "the twin's slip alone (less is better)"),
               ("twin push", "the twin's push alone: how far its object moved before it was held (less is better)"),
               ("twin turn", "the twin's turn alone: how far its object turned in the pads (less is better)"),
               ("calibrated", "calibrator 2's features (both judges, the previous grasp, the twin, the slip), round 17",
                "docs/views/score_plain_judges.json"),
               ("calibrated", "calibrator 2's features with the push and the turn"),
               ("calibrated", "calibrator 3's features (the critic's P, the twin, the slip), round 17",
                "docs/views/score_plain_physical.json"),
               ("calibrated", "calibrator 3's features with the push and the turn", "docs/push/score_physical.json"),
               ("twin, then quality", "free neighbours: the twin's check, ties broken by the critic's P",
                "docs/push/score_free_judges.json"),
               ("twin slip", "free neighbours: the twin's slip alone", "docs/push/score_free_judges.json"),
               ("calibrated", "free neighbours: calibrator 2's features with the push and the turn",
                "docs/push/score_free_judges.json"),
               ("calibrated", "free neighbours: calibrator 3's features with the push and the turn",
                "docs/push/score_free_physical.json"))
"""Round 18: how the twin's object moves in the same trials (pushed before it is held, turned in the pads), and the
twin whose other objects are free bodies, on round 17's attempts, each calibrator fitted on the seen rows
(``docs/push/run.sh fit score``)."""


twin_push = _ci_table(PUSH_SCORE, PUSH_SCORES)


PUSH300_SCORE = "docs/push/score300_judges.json"
PUSH300_SCORES = (("quality", "the choosing critic's P"),
                  ("twin, then quality", "static neighbours: the twin's check, ties broken by the critic's P"),
                  ("twin, then quality", "free neighbours: the twin's check, ties broken by the critic's P",
                   "docs/push/score300_free_judges.json"),
                  ("calibrated", "static neighbours: calibrator 2's features with the push and the turn"),
                  ("calibrated", "static neighbours: calibrator 3's features with the push and the turn",
                   "docs/push/score300_physical.json"),
                  ("calibrated", "free neighbours: calibrator 2's features with the push and the turn",
                   "docs/push/score300_free_judges.json"),
                  ("calibrated", "free neighbours: calibrator 3's features with the push and the turn",
                   "docs/push/score300_free_physical.json"))
"""Round 18b: the same on all 300 rounds of each set, the calibrators fitted on the 300 seen rounds
(``docs/push/run.sh extend fit300 score300``)."""


twin_push300 = _ci_table(PUSH300_SCORE, PUSH300_SCORES)


UNDER_SCORE = "docs/under/score_under_judges.json"
UNDER_SCORES = (("quality", "the choosing critic's P"),
                ("twin, then quality", "the plain twin's check, ties broken by the critic's P",
                 "docs/views/score_plain_judges.json"),
                ("twin, then quality", "carved by the look at every object: the check, ties broken by the critic's P"),
                ("twin, then quality", "carved by the grasped object's own look: the check, ties broken by the "
                                       "critic's P", "docs/under/score_target_judges.json"),
                ("twin slip", "the plain twin's slip alone (less is better)", "docs/views/score_plain_judges.json"),
                ("twin slip", "carved by the look at every object: the slip alone"),
                ("twin slip", "carved by the grasped object's own look: the slip alone",
                 "docs/under/score_target_judges.json"),
                ("calibrated", "calibrator 2's features (both judges, the previous grasp, the twin, the slip) on the "
                               "plain twin", "docs/views/score_plain_judges.json"),
                ("calibrated", "calibrator 2's features, carved by the look at every object"),
                ("calibrated", "calibrator 2's features, carved by the grasped object's own look",
                 "docs/under/score_target_judges.json"),
                ("calibrated", "calibrator 3's features (the critic's P, the twin, the slip) on the plain twin",
                 "docs/views/score_plain_physical.json"),
                ("calibrated", "calibrator 3's features, carved by the look at every object",
                 "docs/under/score_under_physical.json"),
                ("calibrated", "calibrator 3's features, carved by the grasped object's own look",
                 "docs/under/score_target_physical.json"))
"""Round 19: the twin carved by the true scene seen from under the table (a ceiling of any learned underside prior),
on round 17's attempts, each calibrator fitted on the seen rows (``docs/under/run.sh run fit score``)."""


twin_under = _ci_table(UNDER_SCORE, UNDER_SCORES)


UNDER_MORE_SCORE = "docs/under/score_arm_under_judges.json"
UNDER_MORE_SCORES = (("quality", "the choosing critic's P"),
                     ("twin, then quality", "the floating gripper on the plain twin: the check, ties broken by the "
                                            "critic's P", "docs/views/score_plain_judges.json"),
                     ("twin, then quality", "the floating gripper on the twin carved from under",
                      "docs/under/score_under_judges.json"),
                     ("twin, then quality", "the arm on the twin carved from under"),
                     ("twin, then quality", "the floating gripper, the object one convex hull, its feet on the table",
                      "docs/under/score_convex_plain_judges.json"),
                     ("twin, then quality", "the floating gripper, the object one convex hull, its feet on its seen "
                                            "underside", "docs/under/score_convex_under_judges.json"),
                     ("twin slip", "the arm on the twin carved from under: the slip alone (less is better)"),
                     ("twin slip", "the convex hull on its seen underside: the slip alone",
                      "docs/under/score_convex_under_judges.json"),
                     ("calibrated", "calibrator 2's features, the arm on the twin carved from under"),
                     ("calibrated", "calibrator 2's features, the convex hull on the table",
                      "docs/under/score_convex_plain_judges.json"),
                     ("calibrated", "calibrator 2's features, the convex hull on its seen underside",
                      "docs/under/score_convex_under_judges.json"),
                     ("calibrated", "calibrator 3's features, the arm on the twin carved from under",
                      "docs/under/score_arm_under_physical.json"),
                     ("calibrated", "calibrator 3's features, the convex hull on its seen underside",
                      "docs/under/score_convex_under_physical.json"))
"""Rounds 19b-c: the same attempts with the arm as the twin's hand on the twin carved from under, and with the
grasped object one convex hull (``docs/under/run.sh arm fit-arm score-arm convex fit-convex score-convex``)."""


twin_under_more = _ci_table(UNDER_MORE_SCORE, UNDER_MORE_SCORES)


PHYSICS_SCORE = "docs/under/score_arm_free_plain_judges.json"
_CARVED_TRUE = "docs/under/score_arm_free_target_judges.json"
PHYSICS_SCORES = (("quality", "the choosing critic's P"),
                  ("twin, then quality", "the floating gripper on the plain twin (round 17): the check, ties broken "
                                         "by the critic's P", "docs/views/score_plain_judges.json"),
                  ("twin, then quality", "the arm and free neighbours on the plain twin"),
                  ("twin, then quality", "the arm, static neighbours, the twin carved from under (round 19b)",
                   "docs/under/score_arm_under_judges.json"),
                  ("twin, then quality", "the arm and free neighbours, the twin carved by the grasped object's own "
                                         "look, its true mass (privileged)", _CARVED_TRUE),
                  ("twin slip", "the arm and free neighbours on the plain twin: the slip alone (less is better)"),
                  ("twin slip", "the arm and free neighbours, carved, the true mass: the slip alone", _CARVED_TRUE),
                  ("calibrated", "calibrator 2's features, the floating gripper on the plain twin (round 17)",
                   "docs/views/score_plain_judges.json"),
                  ("calibrated", "calibrator 2's features, the arm and free neighbours on the plain twin"),
                  ("calibrated", "calibrator 2's features, the arm on the twin carved from under (round 19b)",
                   "docs/under/score_arm_under_judges.json"),
                  ("calibrated", "calibrator 2's features, the arm and free neighbours, carved, the true mass",
                   _CARVED_TRUE),
                  ("calibrated", "calibrator 3's features, the arm and free neighbours on the plain twin",
                   "docs/under/score_arm_free_plain_physical.json"),
                  ("calibrated", "calibrator 3's features, the arm and free neighbours, carved, the true mass",
                   "docs/under/score_arm_free_target_physical.json"))
"""Round 20: the same attempts with the arm and free neighbours together, on the plain twin and on the twin carved
by the grasped object's own look with its true mass (``docs/under/run.sh physics fit-physics score-physics``)."""


twin_physics = _ci_table(PHYSICS_SCORE, PHYSICS_SCORES)


FINE = "docs/under/fine.json"
"""Round 20b: round 20's two twins with 1 px columns against 2 px, on the held-out rounds with a miss
(``docs/under/run.sh fine fine-summary``)."""
HYBRID = "docs/under/hybrid.json"
"""Round 21: the arm's check on the true state, one twin approximation at a time, beside round 20's twins, on the
held-out rounds with a miss (``docs/under/run.sh hybrid hybrid-summary``)."""


def _check_table(root: str, rel, head: str) -> str:
    """Per row of ``rel`` (docs/under/fine.py's ``auc_block`` per set; several files: their rows in turn, each label
    once), on each set's rounds with a miss: the check with ties broken by the critic's P and the slip alone (AUC
    [95 % CI over rounds]), and the misses that hold in all 7 trials."""
    if isinstance(rel, str):
        d = _load(root, rel)
    else:
        d = {"heldout": {}, "heldoutB": {}}
        for part in (_load(root, r) for r in rel):  # each label from the first file that has it, in order
            for k, rows in d.items():
                for n, v in part[k].items():
                    rows.setdefault(n, v)
    sets = {"heldout": "held-out", "heldoutB": "held-out B"}
    cols = " | ".join(f"{label} ({d[k]['rounds']} rounds with a miss, {d[k]['attempts']} attempts, {d[k]['misses']} "
                      "misses): check / slip / misses held in all 7" for k, label in sets.items())
    rows = [f"| {head} | {cols} |", "|---|" + "---|" * len(sets)]
    for name in (k for k in d["heldout"] if isinstance(d["heldout"][k], dict)):
        cells = []
        for k in sets:
            r = d[k][name]
            c, sl = r["twin, then quality_ci"], r["twin slip_ci"]
            cells.append(f"{_f3(r['twin, then quality'])} [{c[0]:.2f}, {c[1]:.2f}] / {_f3(r['twin slip'])} "
                         f"[{sl[0]:.2f}, {sl[1]:.2f}] / {r['misses_held_in_all_7']}")
        rows.append(f"| {name} | " + " | ".join(cells) + " |")
    return "\n".join(rows) + "\n"


def twin_fine(root: str) -> str:
    """Round 20b's table: each twin at 2 px and 1 px."""
    return _check_table(root, FINE, "twin, columns")


def twin_hybrid(root: str) -> str:
    """Round 21's table: each world the arm's check was made on."""
    return _check_table(root, HYBRID, "the arm's check on")


SHAPE = ("docs/under/slope.json", "docs/under/hybrid_sloped.json", "docs/under/hybrid_amodal.json")
"""Round 22: sloped columns on the plain twin (``slope``), and in round 21's columns world with the true undersides
(``sloped``) or the whole top (``amodal``)."""
SLAB = ("docs/under/hybrid_noslab.json", "docs/under/slab.json")
"""Round 23: the twin object's slab touching the table alone, in round 21's columns world and on the plain twin."""


def twin_shape(root: str) -> str:
    """Round 22's table."""
    return _check_table(root, SHAPE, "the arm's check on")


def twin_slab(root: str) -> str:
    """Round 23's table."""
    return _check_table(root, SLAB, "the arm's check on")


CONTACTS = "docs/under/contacts.json"
"""Round 24a: how the pads touch the grasped object once closed, on the true state and on its privileged columns."""
PARTS = ("docs/under/hybrid_parts.json", "docs/under/parts.json")
"""Round 24b: the grasped object a few convex parts, in round 21's world and on the plain twin."""


BODY = ("docs/under/hybrid_truemesh.json", "docs/under/hybrid_inertia.json")
"""Rounds 24c-d: the true shapes collided as meshes, and the grasped object's mass distribution."""
FINER = ("docs/under/hybrid_finer.json", "docs/under/hybrid_standing.json", "docs/under/hybrid_boxparts.json",
         "docs/under/boxparts.json")
"""Rounds 24e-h: box columns, the looks at 3x the pixels, no slab, and box parts."""


def twin_body(root: str) -> str:
    """Rounds 24c-d's table."""
    return _check_table(root, BODY, "the arm's check on")


def twin_finer(root: str) -> str:
    """Rounds 24e-h's table."""
    return _check_table(root, FINER, "the arm's check on")


def twin_contacts(root: str) -> str:
    """Round 24a's table: per group of attempts and world, the pads' contacts once the fingers closed (median per
    pad), their spread on the pad's face, the turn in the pads at the end of the hold and how often the trial held."""
    d = _load(root, CONTACTS)
    worlds = {"true": "the true state", "columns": "the privileged twin's columns (round 21's world)"}
    rows = ["| attempts | world | contacts per pad, closed (median) | their spread on the pad [mm] (median) | turn in "
            "the pads [deg] (median) | the trial as planned holds |", "|---|---|---|---|---|---|"]
    for group, r in d.items():
        if group == "provenance":
            continue
        for w, label in worlds.items():
            n, spread = r[f"{w} closed: contacts per pad (median)"], r[f"{w} closed: spread on the pad [mm] (median)"]
            rows.append(f"| {group} ({r['attempts']}) | {label} | {n:.1f} | {spread:.1f} | "
                        f"{r[f'{w}: turn [deg] (median)']:.1f} | {100 * r[f'{w}: the trial holds']:.0f} % |")
    return "\n".join(rows) + "\n"


def twin_parts(root: str) -> str:
    """Round 24b's table."""
    return _check_table(root, PARTS, "the arm's check on")


BLOCKS: dict[str, Callable[[str], str]] = {"cpu-kinds": cpu_kinds, "bench-suite": bench_suite, "honest": honest,
                                           "per-family": per_family, "engine": engine, "engine3": engine3,
                                           "critic": critic, "line": line, "depth": depth,
                                           "relabel": relabel, "context": context, "rect": rect,
                                           "pooled": pooled, "dense": dense,
                                           "default-planner": default_planner, "robust-critic": robust_critic,
                                           "calibrator": calibrator, "calibrator-loop": calibrator_loop,
                                           "twin": twin, "twin-ceiling": twin_ceiling,
                                           "twin-slip": twin_slip, "twin-slip-ceiling": twin_slip_ceiling,
                                           "twin-density": twin_density, "twin-hands": twin_hands,
                                           "arm-labels": arm_labels, "twin-views": twin_views,
                                           "twin-push": twin_push, "twin-push-300": twin_push300,
                                           "twin-under": twin_under, "twin-under-more": twin_under_more,
                                           "twin-physics": twin_physics, "twin-fine": twin_fine,
                                           "twin-hybrid": twin_hybrid, "twin-shape": twin_shape,
                                           "twin-slab": twin_slab, "twin-contacts": twin_contacts,
                                           "twin-parts": twin_parts, "twin-body": twin_body,
                                           "twin-finer": twin_finer}


def render(text: str, root: str = ROOT) -> str:
    """``text`` with every figures block rewritten from its sources (unknown block names are an error)."""

    def fill(m: re.Match) -> str:
        name = m.group("name")
        if name not in BLOCKS:
            raise StudyError(f"unknown figures block {name!r}; known: {', '.join(BLOCKS)}")
        return m.group(1) + BLOCKS[name](root) + m.group(4)

    return _BLOCK.sub(fill, text)


def stale_blocks(text: str, root: str = ROOT) -> list[str]:
    """Names of the blocks of ``text`` whose figures differ from their sources."""
    return [m.group("name") for m in _BLOCK.finditer(text)
            if m.group("body") != BLOCKS.get(m.group("name"), lambda _r: None)(root)]
