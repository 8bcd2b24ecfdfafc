"""The comparison study's report: spreads, verdicts, correlations, the markdown tables and the plots."""

from __future__ import annotations

import math
import os

import numpy as np

from pipelines.study.variants import (
    FULL_ROW,
    NOT_PUBLISHED,
    PLOT_CLOSED_LOOP,
    PLOT_LATENCY,
    PUBLISHED,
    PUBLISHED_NOTE,
    SCOPES,
    SHIPPED,
    TABLE1,
    TABLE2,
    TRAINING_CURVES,
)


# -- numbers for the tables -------------------------------------------------------------------------------------
def _get(scores: dict, stage: str, key: str) -> float:
    v = scores.get(stage, {}).get(key)
    return float("nan") if v is None else float(v)


def _metric(results: dict, variant: str, stage: str, key: str, seed: int) -> float:
    run = results["variants"].get(variant, {}).get(str(seed))
    return float("nan") if run is None else _get(results["runs"][run]["scores"], stage, key)


def _pct(v: float) -> str:
    return "–" if v is None or math.isnan(v) else f"{100 * v:.1f}"


def _ms(v: float) -> str:
    return "–" if v is None or math.isnan(v) else f"{v:.1f}"


# The first study's closed-loop columns, for results written before the columns were part of the schedule.
_LEGACY_LOOPS = ({"stage": "single", "title": "single", "planner": "ranet"},
                 {"stage": "clutter", "title": "clutter", "planner": "ranet"},
                 {"stage": "clutter_raw", "title": "clutter, raw network grasps", "planner": "ranet-raw"})
RECT_STAGES = ("heldout", "fresh")


def _loops(results: dict) -> list[dict]:
    return list(results.get("closed_loop") or _LEGACY_LOOPS)


def _rect_label(results: dict, stage: str) -> str:
    if results.get("split") == "family":
        return {"heldout": "rectangle metric, family-wise (held-out families)",
                "fresh": "rectangle metric, image-wise (fresh scenes, seen families)"}[stage]
    return {"heldout": "rectangle metric, held-out", "fresh": "rectangle metric, fresh"}[stage]


def metrics_of(results: dict) -> list[tuple[str, str, str, str]]:
    """(stage, key, label, sample-size key) of every figure the claims are judged on. Grasp success counts only
    the attempts made: a network whose candidates all fail the pre-grasp collision check stops the round without
    an attempt, so the declutter rate (objects removed / objects) is the closed-loop figure that sees it; the
    raw-grasp columns report only it."""
    out = [(st, "accuracy", _rect_label(results, st), "images") for st in RECT_STAGES]
    for lp in _loops(results):
        if lp.get("planner") != "ranet-raw":
            out.append((lp["stage"], "grasp_success_rate", f"closed-loop grasp success, {lp['title']}", "attempts"))
        out.append((lp["stage"], "declutter_rate", f"closed-loop declutter, {lp['title']}", "objects"))
    return out


def spread(results: dict, stage: str, key: str) -> dict:
    """Values of the full RANET-RGBD row over the training seeds, their mean and range (max - min)."""
    vals = [_metric(results, FULL_ROW, stage, key, s) for s in results["seeds"]]
    vals = [v for v in vals if not math.isnan(v)]
    return {"values": vals, "mean": sum(vals) / len(vals) if vals else float("nan"),
            "range": (max(vals) - min(vals)) if len(vals) > 1 else float("nan")}


def _verdict(delta: float, margin: float) -> str:
    if math.isnan(delta):
        return "not measured"
    if delta > margin:
        return "holds"
    if delta < -margin:
        return "does not hold (reversed)"
    return "not resolved"


def _sampling_error(results: dict, a: str, b: str, stage: str, key: str, n_key: str, seed: int) -> float:
    """Two standard errors of the difference of two success fractions (of images, attempts or objects), unpaired;
    each fraction shrunk as (k + 1) / (n + 2) so that 0 / n and n / n do not claim zero error."""
    var = 0.0
    for v in (a, b):
        p, n = _metric(results, v, stage, key, seed), _metric(results, v, stage, n_key, seed)
        if math.isnan(p) or math.isnan(n) or n < 1:
            return float("nan")
        p = (p * n + 1) / (n + 2)
        var += p * (1 - p) / n
    return 2 * math.sqrt(var)


CLAIMS = [  # (claim, [(better, worse), ...]) each pair compared at the first seed
    ("HC helps", [("hc_mac_ca", "mac_ca"), ("hc_ca", "ca_only")]),
    ("MAC helps", [("hc_mac_ca", "hc_ca"), ("mac_ca", "ca_only")]),
    ("CA helps", [("mac_ca", "mac_only"), ("hc_ca", "hc_only")]),
    ("RGB-D > RGB", [("ranet_rgbd", "ranet_rgb")]),
    ("RGB > D", [("ranet_rgb", "ranet_d")]),
    ("RANET > GG-CNN-like", [("ranet_rgbd", "ggcnn2")]),
    ("RANET > GR-ConvNet-like", [("ranet_rgbd", "grconvnet")]),
]


def conclusions(results: dict) -> list[dict]:
    """Each paper claim judged per metric: every difference behind it against a margin, the larger of the full
    row's range over training seeds and two standard errors of the difference (the finite test set or rounds)."""
    seed = results["seeds"][0]
    out = []
    for claim, pairs in CLAIMS:
        for stage, key, label, n_key in metrics_of(results):
            noise = spread(results, stage, key)["range"]
            found = [(_metric(results, a, stage, key, seed) - _metric(results, b, stage, key, seed),
                      _sampling_error(results, a, b, stage, key, n_key, seed)) for a, b in pairs]
            found = [(d, se) for d, se in found if not math.isnan(d)]
            if not found:
                continue
            margins = [max([x for x in (noise, se) if not math.isnan(x)], default=0.0) for _, se in found]
            verdicts = [_verdict(d, m) for (d, _), m in zip(found, margins, strict=True)]
            verdict = verdicts[0] if len(set(verdicts)) == 1 else "mixed: " + " / ".join(verdicts)
            out.append({"claim": claim, "metric": label, "pairs": [list(p) for p in pairs],
                        "deltas": [d for d, _ in found], "seed_spread": noise,
                        "sampling_error": [se for _, se in found], "margins": margins, "verdict": verdict})
    return out


# -- outputs ----------------------------------------------------------------------------------------------------
def _with_ci(scores: dict, stage: str, key: str) -> str:
    v = _get(scores, stage, key)
    ci = scores.get(stage, {}).get({"grasp_success_rate": "grasp_success_ci95",
                                    "declutter_rate": "declutter_ci95"}[key])
    if math.isnan(v) or not ci:
        return _pct(v)
    return f"{_pct(v)} [{_pct(ci[0])}, {_pct(ci[1])}]"


def _row(results: dict, variant: str, label: str, seed: int) -> str:
    run = results["variants"].get(variant, {}).get(str(seed))
    if run is None:
        return ""
    s = results["runs"][run]["scores"]
    cells = [label, f"`{run}`", "–" if variant == SHIPPED else str(seed), _pct(_get(s, "heldout", "accuracy"))]
    if results.get("fresh_dataset"):
        cells.append(_pct(_get(s, "fresh", "accuracy")))
    for lp in _loops(results):
        if lp.get("planner") != "ranet-raw":
            cells.append(_with_ci(s, lp["stage"], "grasp_success_rate"))
        cells.append(_with_ci(s, lp["stage"], "declutter_rate"))
    cells += [_ms(_get(s, "latency", "fp32_ms")), _ms(_get(s, "latency", "bf16_ms")),
              PUBLISHED.get(variant, NOT_PUBLISHED)]
    return "| " + " | ".join(cells) + " |\n"


def _header(results: dict) -> str:
    cols = ["variant", "run", "seed", _rect_label(results, "heldout").replace("rectangle metric, ", "rect. ") + " %"]
    if results.get("fresh_dataset"):
        cols.append(_rect_label(results, "fresh").replace("rectangle metric, ", "rect. ") + " %")
    for lp in _loops(results):
        if lp.get("planner") != "ranet-raw":
            cols.append(f"{lp['title']}: grasp success % [95 % CI]")
        cols.append(f"{lp['title']}: declutter % [95 % CI]")
    cols += ["fp32 ms", "bf16 ms", PUBLISHED_NOTE]
    return "| " + " | ".join(cols) + " |\n|" + "---|" * len(cols) + "\n"


def _shown(text: str) -> str:
    """Paths under the working directory written relative to it, so the commands are copyable from a checkout."""
    return text.replace(os.getcwd() + os.sep, "")


def correlations(results: dict) -> dict[str, dict]:
    """Pearson r, over every run, between the held-out rectangle metric and each closed-loop figure."""
    out = {}
    for stage, key, label, _ in metrics_of(results):
        if stage in RECT_STAGES:
            continue
        pairs = [(_get(r["scores"], "heldout", "accuracy"), _get(r["scores"], stage, key))
                 for r in results["runs"].values()]
        pairs = [(x, y) for x, y in pairs if not (math.isnan(x) or math.isnan(y))]
        xy = np.array(pairs, dtype=float).reshape(-1, 2)
        constant = len(xy) < 3 or np.ptp(xy[:, 0]) == 0 or np.ptp(xy[:, 1]) == 0
        out[label] = {"pearson_r": float("nan") if constant else float(np.corrcoef(xy.T)[0, 1]), "runs": len(xy)}
    return out


def _glance(results: dict) -> list[str]:
    """One row per claim, one column per metric: the verdict and the difference(s) in points."""
    short = {"holds": "**holds**", "does not hold (reversed)": "**reversed**", "not resolved": "not resolved"}
    by = {(c["claim"], c["metric"]): c for c in results["conclusions"]}
    labels = [m[2] for m in metrics_of(results) if any(k[1] == m[2] for k in by)]
    if not labels:
        return []
    out = ["| claim | " + " | ".join(labels) + " |\n", "|---|" + "---|" * len(labels) + "\n"]
    for claim, _ in CLAIMS:
        if not any((claim, lab) in by for lab in labels):
            continue
        cells = []
        for lab in labels:
            c = by.get((claim, lab))
            cells.append("–" if c is None else f"{short.get(c['verdict'], c['verdict'])} "
                                                f"({', '.join(f'{100 * d:+.1f}' for d in c['deltas'])})")
        out.append(f"| {claim} | " + " | ".join(cells) + " |\n")
    return out


def _closed_loop_text(results: dict) -> str:
    """What the closed-loop columns are: scene, objects, seeds, rows, runtime."""
    p = results["schedule_params"]
    parts = []
    for lp in _loops(results):
        if "scene" not in lp:  # results written before the columns were part of the schedule
            continue
        what = f"`{lp['scene']}`" + (f" with `--families {lp['families']}`" if lp.get("families") else "")
        if lp.get("objects"):
            what += f", {lp['objects']} objects"
        if lp.get("depth_noise", "none") != "none":
            what += f" and `--depth-noise {lp['depth_noise']}`"
        scope = lp.get("scope", "all")
        rows = "every row" if scope == "all" else SCOPES[scope][1]
        parts.append(f"*{lp['title']}*: {lp['rounds']} rounds of {what}, seeds {lp['seed']}.."
                     f"{lp['seed'] + lp['rounds'] - 1}, planner `{lp['planner']}`, for {rows}")
    runtime = p.get("runtime") or "the default"
    return ("Closed loop (each cell the same scenes for every row it has): " + "; ".join(parts) +
            f". Inference runtime `{runtime}`. The 95 % intervals are Wilson intervals over the attempts (grasp "
            "success) or the objects (declutter) of the cell. ")


def write_markdown(results: dict, path: str) -> None:
    p = results["schedule_params"]
    seed0 = results["seeds"][0]
    trained = [r for r in results["runs"].values() if r.get("training") != "shipped"]
    header = _header(results)
    family = results.get("split") == "family"
    weights = ("the **last** epoch's weights are scored (the validation split is the family-wise test set, so "
               "it must not choose the epoch)" if p.get("checkpoint") == "last" else
               "the best validation epoch's weights are scored")
    lines = [f"# RANET paper comparisons on our simulated benchmark ({results['schedule']} schedule)\n\n",
             f"**Every figure below was produced by the `{results['schedule']}` schedule**: {p['doc']}. "
             f"Training: {p['epochs']} epoch(s), batch {p['batch_size']}, lr {p['lr']} ({p['lr_schedule']}), "
             f"{p['max_train_images'] or 'all'} training images, base width {p['base_width']}, "
             f"{p['size']} px input, bf16 autocast; {weights}. Training curves: `{TRAINING_CURVES}`.\n\n",
             f"Command: `{_shown(results['command'])}`. Training time summed over the {len(trained)} trainings: "
             f"{sum(r['train_time_s'] for r in trained) / 60:.0f} min on this machine "
             f"({os.cpu_count()} cores).\n\n"]
    missing = results.get("counts", {}).get("missing")
    if missing:
        lines.append(f"**Not yet trained** (the study resumes with the same command): {', '.join(missing)}; "
                     "their rows and the claims that need them are absent.\n\n")
    if family:
        lines.append(f"Dataset `{_shown(results['dataset'])}`, family split: trained on the images of the seen "
                     f"families only; the *family-wise* column scores the images whose objects all belong to the "
                     f"held-out families ({', '.join(results.get('holdout_families', []))}), never seen in "
                     "training. " + (f"The *image-wise* column scores `{_shown(results['fresh_dataset'])}`, fresh "
                                     "scenes of the seen families (every object instance is new, so it is also "
                                     "the object-wise figure).\n\n" if results.get("fresh_dataset") else "\n\n"))
    else:
        lines.append(f"Dataset `{_shown(results['dataset'])}`; held-out split `{results['split']}` (the training's "
                     "own validation split, same seed as the training). Our simulated scenes have unique object "
                     "instances, so the held-out images are also object-disjoint: the held-out score is both the "
                     "image-wise and the object-wise figure. " +
                     (f"Fresh dataset `{_shown(results['fresh_dataset'])}`, every image.\n\n"
                      if results["fresh_dataset"] else "No fresh dataset given.\n\n"))
    lines += [_closed_loop_text(results),
              "Latency: median network forward (BN folded, batch 1) over "
              f"{p['latency_runs']} runs on this machine, measured while the rest of the comparison ran: "
              "compare within the table, not with docs/bench.json.\n\n",
              "The last column quotes the RANET paper's published figures (`Table 1` ablation accuracy, `Table 2` "
              "Cornell image-wise / object-wise accuracy and speed, `Table 3` Jacquard accuracy): **Cornell and "
              "Jacquard, not this benchmark** (real images, human-labelled rectangles, the authors' 50-epoch "
              "schedule on a V100). Compare the *order* of the rows, not the numbers.\n\n",
              f"## Table 1: ablation (HC, MAC, CA), {results['schedule']} schedule\n\n", header]
    lines += [_row(results, v, lab, seed0) for v, lab in TABLE1]
    lines += [f"\n## Table 2: input modality and baselines, {results['schedule']} schedule\n\n", header]
    lines += [_row(results, v, lab, seed0) for v, lab in TABLE2]
    lines += [f"\n## Spread of the full RANET-RGBD row over training seeds, {results['schedule']} schedule\n\n",
              header]
    lines += [_row(results, FULL_ROW, f"RANET, RGB-D (seed {s})", s) for s in results["seeds"]]
    lines += ["\n"]
    for stage, key, label, _ in metrics_of(results):
        sp = spread(results, stage, key)
        if sp["values"]:
            lines.append(f"- {label}: {', '.join(_pct(v) for v in sp['values'])} % "
                         f"(mean {_pct(sp['mean'])}, range {_pct(sp['range'])} points)\n")
    lines += ["\n## What to conclude\n\n",
              "Rows are compared at training seed "
              f"{seed0}. A difference *holds* when it exceeds its margin: the larger of (a) the range of the full "
              f"RANET-RGBD row over {len(results['seeds'])} training seeds (what retraining alone changes; the "
              "image-wise split also changes with the seed) and (b) two standard errors of the difference from the "
              "finite number of test images or grasp attempts. It is *reversed* below minus the margin and *not "
              "resolved* in between; a claim with several comparisons is *mixed* when they disagree. With the "
              "quick or tiny schedule, networks are under-trained and few closed-loop rounds are run: read "
              "\"not resolved\" as \"this benchmark run cannot tell\".\n\n"]
    lines += _glance(results)
    lines += ["\nEvery comparison:\n\n",
              "| claim | metric | difference(s), points | margin(s), points (seed range; 2 SE) | verdict |\n"
              "|---|---|---|---|---|\n"]
    for c in results["conclusions"]:
        margins = ", ".join(f"{100 * m:.1f}" for m in c["margins"])
        ses = ", ".join(_pct(x) for x in c["sampling_error"])
        lines.append(f"| {c['claim']} | {c['metric']} | {', '.join(f'{100 * d:+.1f}' for d in c['deltas'])} | "
                     f"{margins} ({_pct(c['seed_spread'])}; {ses}) | {c['verdict']} |\n")
    if not results["conclusions"]:
        lines.append("| (no claim: the selected variants do not form any of the comparisons) | | | | |\n")
    lines += ["\n## Does a better rectangle score mean more objects picked?\n\n",
              "Pearson correlation, over every run above, between the held-out rectangle-metric accuracy and each "
              "closed-loop figure (`rect_vs_closed_loop.png` plots them). Grasp success counts only the attempts "
              "made: the harness checks each candidate for collisions before it moves and the planner re-aligns "
              "grasps on the depth image, so a weak network more often ends a round with *no feasible grasp* "
              "than with a failed attempt. The declutter rate sees both.\n\n",
              "| closed-loop figure | Pearson r with the rectangle metric | runs |\n|---|---|---|\n"]
    for label, c in results.get("correlations", {}).items():
        r = c["pearson_r"]
        lines.append(f"| {label} | {'–' if math.isnan(r) else f'{r:+.2f}'} | {c['runs']} |\n")
    lines += ["\n## How each figure was produced\n\n"]
    for name, r in results["runs"].items():
        if r.get("training") == "shipped":
            lines.append(f"### `{name}` (the shipped weights `{r.get('checkpoint')}`, not trained by the study)\n\n")
        else:
            lines.append(f"### `{name}` (variants: {', '.join(r['variants'])}; training seed {r['seed']})\n\n")
            ckpt = str(r.get("checkpoint", name))
            scored = (f"the last epoch's weights `{ckpt}` are scored (best validation epoch {r['best_epoch']}, "
                      "not used)" if ckpt.endswith("last.safetensors")
                      else f"the best validation epoch ({r['best_epoch']}) is scored, `{ckpt}`")
            lines.append(f"- training ({r['training']}; {scored}): `{_shown(r['train_command'])}`\n")
        for stage, s in r["scores"].items():
            if "command" in s:
                lines.append(f"- {stage}: `{_shown(s['command'])}`\n")
        lines.append("\n")
    lines.append(f"Plots: `{PLOT_LATENCY}`, `{PLOT_CLOSED_LOOP}`, `{TRAINING_CURVES}`. Raw figures: `results.json`.\n")
    with open(path, "w") as f:
        f.writelines(lines)


def _limits(values: list[float]) -> tuple[float, float]:
    """Axis limits around fractions, padded, within [0, 1] plus room for markers at 1.0."""
    vals = [v for v in values if not math.isnan(v)]
    lo = max(0.0, min(vals, default=0.0) - 0.05)
    return lo - 0.01, 1.02


def write_plots(results: dict, out: str) -> None:
    """Accuracy vs latency, and rectangle accuracy vs closed-loop success; one colour per run (legend)."""
    from matplotlib import colormaps
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    names = list(results["runs"])
    colours = {n: colormaps["tab20"](i % 20) for i, n in enumerate(names)}
    scores = {n: results["runs"][n]["scores"] for n in names}
    acc = {n: _get(scores[n], "heldout", "accuracy") for n in names}
    tag = f"{results['schedule']} schedule"

    fig = Figure(figsize=(9, 4.8), dpi=100)
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(1, 1, 1)
    for n in names:
        ax.scatter([_get(scores[n], "latency", "bf16_ms")], [acc[n]], color=colours[n], marker="o", label=n)
        ax.scatter([_get(scores[n], "latency", "fp32_ms")], [acc[n]], color=colours[n], marker="x")
    ax.set_xlabel("latency per image [ms] (network forward, batch 1): o bf16, x fp32")
    ax.set_ylabel("rectangle-metric accuracy, held-out")
    ax.set_ylim(*_limits(list(acc.values())))
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="center left", bbox_to_anchor=(1.01, 0.5))
    ax.set_title(f"accuracy vs latency ({tag})", fontsize=10)
    fig.tight_layout()
    fig.savefig(os.path.join(out, PLOT_LATENCY), format="png")

    fig = Figure(figsize=(12, 4.8), dpi=100)
    FigureCanvasAgg(fig)
    panels = (("grasp_success_rate", "grasp success rate (per attempt)"),
              ("declutter_rate", "declutter rate (objects removed)"))
    loops = _loops(results)
    markers = "o^sDvP*X"
    closed = [_get(scores[n], lp["stage"], key) for n in names for lp in loops for key, _ in panels]
    for col, (key, what) in enumerate(panels):
        ax = fig.add_subplot(1, 2, col + 1)
        shown = [(i, lp) for i, lp in enumerate(loops) if key == "declutter_rate" or lp.get("planner") != "ranet-raw"]
        for n in names:
            for j, (i, lp) in enumerate(shown):
                ax.scatter([acc[n]], [_get(scores[n], lp["stage"], key)], color=colours[n],
                           marker=markers[i % len(markers)], label=n if col == 1 and j == 0 else None)
        ax.plot([0, 1], [0, 1], "k:", lw=0.8)
        ax.set_xlim(*_limits(list(acc.values())))
        ax.set_ylim(*_limits(closed))
        ax.grid(alpha=0.3)
        ax.set_xlabel(_rect_label(results, "heldout"))
        ax.set_ylabel(f"closed-loop {what}")
        ax.set_title(f"{what.split(' (')[0]}: " + ", ".join(f"{markers[i % len(markers)]} {lp['title']}"
                                                            for i, lp in shown), fontsize=8)
    fig.legend(fontsize=7, loc="center right")
    fig.suptitle(f"rectangle metric vs closed loop ({tag})", fontsize=10)
    fig.tight_layout(rect=(0, 0, 0.86, 1))
    fig.savefig(os.path.join(out, PLOT_CLOSED_LOOP), format="png")


def write_training_curves(results: dict, out: str) -> None:
    """Validation accuracy (held-out split) and training loss per epoch, one line per training."""
    from matplotlib import colormaps
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    runs = {n: r["epochs"] for n, r in results["runs"].items() if r.get("epochs")}
    fig = Figure(figsize=(12, 4.8), dpi=100)
    FigureCanvasAgg(fig)
    axes = (fig.add_subplot(1, 2, 1), fig.add_subplot(1, 2, 2))
    for i, (n, epochs) in enumerate(runs.items()):
        colour = colormaps["tab20"](i % 20)
        ep = [e["epoch"] for e in epochs]
        axes[0].plot(ep, [e.get("val_accuracy") for e in epochs], "-o", color=colour, ms=3, label=n)
        axes[1].plot(ep, [e.get("train_loss") for e in epochs], "-o", color=colour, ms=3)
    axes[0].set_ylabel(_rect_label(results, "heldout").replace("rectangle metric", "rectangle-metric accuracy"))
    axes[1].set_ylabel("training loss")
    axes[1].set_yscale("log")
    for ax in axes:
        ax.set_xlabel("epoch")
        ax.grid(alpha=0.3)
    fig.legend(fontsize=7, loc="center right")
    fig.suptitle(f"training curves ({results['schedule']} schedule)", fontsize=10)
    fig.tight_layout(rect=(0, 0, 0.86, 1))
    fig.savefig(os.path.join(out, TRAINING_CURVES), format="png")
