"""The comparison study's report: spreads, verdicts, correlations, the markdown tables and the plots."""

from __future__ import annotations

import math
import os

import numpy as np

from pipelines.study.variants import (
    CLUTTER_SEED,
    FULL_ROW,
    NOT_PUBLISHED,
    PLOT_CLOSED_LOOP,
    PLOT_LATENCY,
    PUBLISHED,
    SINGLE_SEED,
    TABLE1,
    TABLE2,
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


# (stage, key, label, sample-size key) of every figure the claims are judged on. Grasp success counts only the
# attempts made: a network whose candidates all fail the pre-grasp collision check stops the round without an
# attempt, so the declutter rate (objects removed / objects) is the closed-loop figure that sees it.
METRICS = (("heldout", "accuracy", "rectangle metric, held-out", "images"),
           ("fresh", "accuracy", "rectangle metric, fresh", "images"),
           ("single", "grasp_success_rate", "closed-loop grasp success, single", "attempts"),
           ("single", "declutter_rate", "closed-loop declutter, single", "objects"),
           ("clutter", "grasp_success_rate", "closed-loop grasp success, clutter", "attempts"),
           ("clutter", "declutter_rate", "closed-loop declutter, clutter", "objects"),
           ("clutter_raw", "declutter_rate", "closed-loop declutter, clutter, raw network grasps", "objects"))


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
        for stage, key, label, n_key in METRICS:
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
def _row(results: dict, variant: str, label: str, seed: int) -> str:
    run = results["variants"].get(variant, {}).get(str(seed))
    if run is None:
        return ""
    s = results["runs"][run]["scores"]
    cells = [label, f"`{run}`", str(seed), _pct(_get(s, "heldout", "accuracy")),
             _pct(_get(s, "fresh", "accuracy")) if "fresh" in s else "–",
             *(_pct(_get(s, scene, key)) for scene in ("single", "clutter")
               for key in ("grasp_success_rate", "declutter_rate")),
             _pct(_get(s, "clutter_raw", "declutter_rate")),
             _ms(_get(s, "latency", "fp32_ms")), _ms(_get(s, "latency", "bf16_ms")),
             PUBLISHED.get(variant, NOT_PUBLISHED)]
    return "| " + " | ".join(cells) + " |\n"


_HEADER = ("| variant | run | seed | rect. held-out % (image- = object-wise) | rect. fresh % | single success % | "
           "single declutter % | clutter success % | clutter declutter % | clutter declutter, raw grasps % | fp32 ms | "
           "bf16 ms | published, Cornell IW / OW % |\n"
           "|---|---|---|---|---|---|---|---|---|---|---|---|---|\n")


def _shown(text: str) -> str:
    """Paths under the working directory written relative to it, so the commands are copyable from a checkout."""
    return text.replace(os.getcwd() + os.sep, "")


def correlations(results: dict) -> dict[str, dict]:
    """Pearson r, over every run, between the held-out rectangle metric and each closed-loop figure."""
    out = {}
    for stage, key, label, _ in METRICS[2:]:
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
    labels = [m[2] for m in METRICS if any(k[1] == m[2] for k in by)]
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


def write_markdown(results: dict, path: str) -> None:
    p = results["schedule_params"]
    seed0 = results["seeds"][0]
    lines = [f"# RANET paper comparisons on our simulated benchmark ({results['schedule']} schedule)\n\n",
             f"**Every figure below was produced by the `{results['schedule']}` schedule**: {p['doc']}. "
             f"Training: {p['epochs']} epoch(s), batch {p['batch_size']}, lr {p['lr']}, "
             f"{p['max_train_images'] or 'all'} training images, base width {p['base_width']}, "
             f"{p['size']} px input, bf16 autocast.\n\n",
             f"Command: `{results['command']}`. Training time summed over the {len(results['runs'])} runs: "
             f"{sum(r['train_time_s'] for r in results['runs'].values()) / 60:.0f} min on this machine "
             f"({os.cpu_count()} cores).\n\n",
             f"Dataset `{_shown(results['dataset'])}`; held-out split `{results['split']}` (the training's own "
             "validation split, same seed as the training). Our simulated scenes have unique object instances, so the "
             "held-out images are also object-disjoint: the held-out score is both the image-wise and the "
             "object-wise figure. " + (f"Fresh dataset `{_shown(results['fresh_dataset'])}`, every image.\n\n"
                                       if results["fresh_dataset"] else "No fresh dataset given.\n\n"),
             f"Closed loop: planner `ranet` with each run's checkpoint; {p['single_rounds']} `single` rounds "
             f"(seeds {SINGLE_SEED}..{SINGLE_SEED + p['single_rounds'] - 1}) and {p['clutter_rounds']} `clutter` "
             f"rounds (seeds {CLUTTER_SEED}..{CLUTTER_SEED + max(p['clutter_rounds'], 1) - 1}); the same scenes "
             "for every run. The planner `ranet` re-aligns each network grasp on the depth image (and keeps the "
             "network's own as a fall-back); the *raw grasps* column reruns the same clutter rounds with planner "
             "`ranet-raw`, the network's grasps as they are, to show how much of the closed-loop figure is the "
             "network's. Latency: median network forward (BN folded, batch 1) over "
             f"{p['latency_runs']} runs on this machine, measured while the rest of the comparison ran: "
             "compare within the table, not with docs/ranet.md.\n\n",
             "The last column quotes published figures for reference only: they are on Cornell (real images, "
             "human-labelled rectangles, the authors' schedules), not on this benchmark, so compare the *order* "
             "of the rows, not the numbers. Only the figures quoted in this project's issues (RANET) and those "
             "of the baselines' own papers are given; the RANET paper's ablation and modality rows are not "
             "copied, since the paper's text is not at hand to check them.\n\n",
             f"## Table 1: ablation (HC, MAC, CA), {results['schedule']} schedule\n\n", _HEADER]
    lines += [_row(results, v, lab, seed0) for v, lab in TABLE1]
    lines += [f"\n## Table 2: input modality and baselines, {results['schedule']} schedule\n\n", _HEADER]
    lines += [_row(results, v, lab, seed0) for v, lab in TABLE2]
    lines += [f"\n## Spread of the full RANET-RGBD row over training seeds, {results['schedule']} schedule\n\n",
              _HEADER]
    lines += [_row(results, FULL_ROW, f"RANET, RGB-D (seed {s})", s) for s in results["seeds"]]
    lines += ["\n"]
    for stage, key, label, _ in METRICS:
        sp = spread(results, stage, key)
        lines.append(f"- {label}: {', '.join(_pct(v) for v in sp['values']) or '–'} % "
                     f"(mean {_pct(sp['mean'])}, range {_pct(sp['range'])} points)\n")
    lines += ["\n## What to conclude\n\n",
              "Rows are compared at training seed "
              f"{seed0}. A difference *holds* when it exceeds its margin: the larger of (a) the range of the full "
              f"RANET-RGBD row over {len(results['seeds'])} training seeds (what retraining alone changes; the "
              "seed also changes the held-out split) and (b) two standard errors of the difference from the "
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
        lines.append(f"### `{name}` (variants: {', '.join(r['variants'])}; training seed {r['seed']})\n\n")
        lines.append(f"- training ({r['training']}, best epoch {r['best_epoch']}): `{_shown(r['train_command'])}`\n")
        for stage, s in r["scores"].items():
            if "command" in s:
                lines.append(f"- {stage}: `{_shown(s['command'])}`\n")
        lines.append("\n")
    lines.append("Plots: `accuracy_vs_latency.png`, `rect_vs_closed_loop.png`. Raw figures: `results.json`.\n")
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
    closed = [_get(scores[n], scene, key) for n in names for scene in ("single", "clutter", "clutter_raw")
              for key, _ in panels]
    for col, (key, what) in enumerate(panels):
        ax = fig.add_subplot(1, 2, col + 1)
        for n in names:
            ax.scatter([acc[n]], [_get(scores[n], "single", key)], color=colours[n], marker="o",
                       label=n if col == 1 else None)
            ax.scatter([acc[n]], [_get(scores[n], "clutter", key)], color=colours[n], marker="^")
            if key == "declutter_rate":
                ax.scatter([acc[n]], [_get(scores[n], "clutter_raw", key)], color=colours[n], marker="s")
        ax.plot([0, 1], [0, 1], "k:", lw=0.8)
        ax.set_xlim(*_limits(list(acc.values())))
        ax.set_ylim(*_limits(closed))
        ax.grid(alpha=0.3)
        ax.set_xlabel("rectangle-metric accuracy, held-out")
        ax.set_ylabel(f"closed-loop {what}")
        ax.set_title(f"{what.split(' (')[0]}: o single, ^ clutter"
                     + (", s clutter with raw network grasps" if col else ""), fontsize=10)
    fig.legend(fontsize=7, loc="center right")
    fig.suptitle(f"rectangle metric vs closed loop ({tag})", fontsize=10)
    fig.tight_layout(rect=(0, 0, 0.86, 1))
    fig.savefig(os.path.join(out, PLOT_CLOSED_LOOP), format="png")
