"""Re-run the RANET paper's comparisons on our simulated benchmark, by rectangle metric *and* closed loop.

Trains every variant of the paper's Table 1 (HC / MAC / CA ablation, GG-CNN-like baseline), RANET with D / RGB /
RGB-D input and the GR-ConvNet-like baseline on the same dataset, split and seed (plus a second training seed
for the full RANET-RGBD row), then scores each run by the rectangle metric on the held-out split (and on an
optional freshly generated dataset), by closed-loop grasp success (``single`` and ``clutter`` scenes, fresh
seeds, planner ``ranet`` with that checkpoint) and by latency (fp32, bf16).

Examples::

    python -m pipelines.compare --dataset data/sim --out docs/results                       # quick schedule
    python -m pipelines.compare --dataset data/sim --fresh-dataset data/sim_test --out docs/results --workers 2
    python -m pipelines.compare --dataset data/sim --out runs/compare_full --schedule full  # a GPU-class machine
    python -m pipelines.compare --dataset data/sim --out /tmp/cmp --schedule tiny --variants ranet_rgbd,ggcnn2

Writes ``OUT/results.md``, ``OUT/results.json``, ``OUT/accuracy_vs_latency.png``, ``OUT/rect_vs_closed_loop.png``
and one run folder per distinct training ``OUT/runs/<variant>_seed<k>`` (the training run, ``eval_single/``,
``eval_clutter/`` and ``scores.json``). Re-running the same command resumes: finished trainings are not redone
(unfinished ones resume from their last epoch) and finished scores are read back from ``scores.json``.
"""

from __future__ import annotations

import json
import math
import os
import shlex
import time
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field

import numpy as np

from pipelines._cli import ArgumentParser, PipelineError, ensure_writable_dir, run_cli

SCORES_FILE = "scores.json"
RESULTS_MD = "results.md"
RESULTS_JSON = "results.json"
PLOT_LATENCY = "accuracy_vs_latency.png"
PLOT_CLOSED_LOOP = "rect_vs_closed_loop.png"
SINGLE_SEED = 500_000  # first closed-loop seed of the single-object rounds (never used to make datasets)
CLUTTER_SEED = 600_000  # first closed-loop seed of the clutter rounds

# name -> TrainConfig overrides. Identical configs (hc_mac_ca == ranet_rgbd) are trained once.
VARIANTS: dict[str, dict] = {
    "ranet_rgbd": {},
    "ranet_rgb": {"input": "rgb"},
    "ranet_d": {"input": "d"},
    "ggcnn2": {"arch": "ggcnn2"},
    "grconvnet": {"arch": "grconvnet"},
    "ca_only": {"hc": False, "mac": False},
    "mac_ca": {"hc": False},
    "hc_ca": {"mac": False},
    "hc_mac_ca": {},
    "mac_only": {"hc": False, "ca": False},
    "hc_only": {"mac": False, "ca": False},
}
FULL_ROW = "ranet_rgbd"  # trained with every seed of CompareConfig.seeds (the others with the first only)

# (variant, label) in the paper's row order.
TABLE1 = [("ggcnn2", "GG-CNN-like baseline"), ("ca_only", "CA"), ("mac_ca", "MAC + CA"), ("hc_ca", "HC + CA"),
          ("hc_mac_ca", "HC + MAC + CA (RANET)"), ("mac_only", "MAC"), ("hc_only", "HC")]
TABLE2 = [("ranet_d", "RANET, D"), ("ranet_rgb", "RANET, RGB"), ("ranet_rgbd", "RANET, RGB-D"),
          ("ggcnn2", "GG-CNN-like (GG-CNN2), RGB-D"), ("grconvnet", "GR-ConvNet-like, RGB-D")]

# Published figures for reference: Cornell rectangle-metric accuracy, image-wise / object-wise [%], and latency.
# Only figures this project's issues quote or that the baselines' own papers report; rows the RANET paper's
# ablation tables give (HC / MAC / CA, D / RGB) are not copied: the paper text is not available here to check them.
PUBLISHED: dict[str, str] = {
    "ranet_rgbd": "98.9 / 97.7, 17 ms on a V100 (RANET paper)",
    "hc_mac_ca": "98.9 / 97.7 (RANET paper)",
    "grconvnet": "97.7 / 96.6, Jacquard 94.6 (Kumra et al. 2020, GR-ConvNet RGB-D)",
    "ggcnn2": "73.0 / 69.0 (GG-CNN, Morrison et al. 2018, as tabulated by Kumra et al.); Jacquard 84 (GG-CNN2)",
}
NOT_PUBLISHED = "not copied (see the paper)"

# Training keys that must match for a run folder to be reused (the rest are bookkeeping or may grow).
_RUN_BOOKKEEPING = ("out", "resume", "progress", "num_threads", "epochs")


@dataclass(frozen=True)
class Schedule:
    """How long to train and how much to evaluate; one of :data:`SCHEDULES`."""

    epochs: int
    batch_size: int
    lr: float
    lr_schedule: str  # "constant" or "cosine" (ranet.train)
    max_train_images: int | None  # None: every training image
    base_width: int
    size: int  # network input side [px]
    single_rounds: int  # closed-loop rounds on the single-object scene, per run
    clutter_rounds: int  # closed-loop rounds on the clutter scene (0: skipped), per run
    latency_runs: int  # timed forward passes per precision
    latency_warmup: int
    doc: str


SCHEDULES: dict[str, Schedule] = {
    "full": Schedule(epochs=50, batch_size=64, lr=1e-3, lr_schedule="cosine", max_train_images=None, base_width=24,
                     size=224,
                     single_rounds=100, clutter_rounds=20, latency_runs=50, latency_warmup=10,
                     doc="the paper's training schedule (batch 64, 50 epochs), all training images; for a "
                         "machine with a GPU or many cores"),
    "quick": Schedule(epochs=4, batch_size=8, lr=1e-3, lr_schedule="cosine", max_train_images=1000, base_width=24,
                      size=224, single_rounds=100, clutter_rounds=20, latency_runs=20, latency_warmup=5,
                      doc="fits one working session on a 2-core CPU: the first 1000 training images, 4 epochs, "
                          "batch 8, cosine lr; 100 single + 20 clutter rounds per run. Far shorter than the paper's "
                          "schedule: the networks are under-trained and small differences are noise"),
    "tiny": Schedule(epochs=1, batch_size=4, lr=1e-3, lr_schedule="constant", max_train_images=4, base_width=8,
                     size=64,
                     single_rounds=1, clutter_rounds=1, latency_runs=2, latency_warmup=1,
                     doc="plumbing test only (4 images, 1 epoch, width 8, 64 px): the figures mean nothing"),
}


@dataclass
class CompareConfig:
    dataset: str  # Jacquard-layout dataset folder (e.g. from pipelines.make_dataset)
    out: str = "docs/results"  # results folder (run folders under OUT/runs)
    schedule: str = "quick"  # "quick", "full" or "tiny" (see SCHEDULES)
    fresh_dataset: str | None = None  # optional second dataset, scored on all its images
    workers: int = 1  # processes for the closed-loop rounds
    variants: list[str] | None = None  # restrict to these names of VARIANTS (None: all)
    seeds: tuple[int, ...] = (0, 1)  # training seeds of the full RANET-RGBD row (other rows: the first)
    split: str = "image"  # held-out split (training's validation split, same seed)
    progress: bool = True  # training progress bars
    command: str | None = None  # the command line recorded in the outputs (default: rebuilt from the config)

    def __post_init__(self) -> None:
        if self.schedule not in SCHEDULES:
            raise PipelineError(f"unknown schedule {self.schedule!r}; choose one of {', '.join(SCHEDULES)}")
        if self.workers < 1:
            raise PipelineError(f"--workers must be >= 1, got {self.workers}")
        if self.variants is not None:
            unknown = [v for v in self.variants if v not in VARIANTS]
            if unknown or not self.variants:
                raise PipelineError(f"unknown variant(s) {', '.join(unknown) or '(none given)'}; "
                                    f"choose from {', '.join(VARIANTS)}")
        if not self.seeds or len(set(self.seeds)) != len(self.seeds):
            raise PipelineError(f"seeds must be distinct and at least one, got {self.seeds}")
        if self.split not in ("image", "object"):
            raise PipelineError(f"held-out split must be 'image' or 'object', got {self.split!r}")

    @property
    def plan(self) -> Schedule:
        return SCHEDULES[self.schedule]


@dataclass
class _Run:
    """One distinct training (config + seed) and the variants that share it."""

    name: str  # folder name under OUT/runs
    overrides: dict
    seed: int
    variants: list[str] = field(default_factory=list)


# -- planning ---------------------------------------------------------------------------------------------------
def _canonical(overrides: dict) -> tuple:
    base = {"arch": "ranet", "input": "rgbd", "hc": True, "mac": True, "ca": True}
    return tuple(sorted({**base, **overrides}.items()))


def plan_runs(cfg: CompareConfig) -> list[_Run]:
    """The distinct trainings for the selected variants, in :data:`VARIANTS` order."""
    names = [n for n in VARIANTS if cfg.variants is None or n in cfg.variants]
    by_key: dict[tuple, _Run] = {}
    for name in VARIANTS:  # canonical name = first variant with that config, whether selected or not
        for seed in cfg.seeds:
            key = (_canonical(VARIANTS[name]), seed)
            if key not in by_key and (seed == cfg.seeds[0] or _canonical(VARIANTS[name]) ==
                                      _canonical(VARIANTS[FULL_ROW])):
                by_key[key] = _Run(f"{name}_seed{seed}", VARIANTS[name], seed)
    runs: dict[str, _Run] = {}
    for name in names:
        for seed in cfg.seeds:
            run = by_key.get((_canonical(VARIANTS[name]), seed))
            if run is not None:
                runs.setdefault(run.name, run)
    for run in runs.values():  # every variant with this config gets its figures, selected or not
        run.variants = [n for n in VARIANTS if _canonical(VARIANTS[n]) == _canonical(run.overrides)]
    return list(runs.values())


def _train_config(cfg: CompareConfig, run: _Run):
    from ranet.train import TrainConfig

    p = cfg.plan
    return TrainConfig(dataset=os.path.abspath(cfg.dataset), out=os.path.join(cfg.out, "runs", run.name),
                       split=cfg.split, epochs=p.epochs, batch_size=p.batch_size, lr=p.lr, lr_schedule=p.lr_schedule,
                       base_width=p.base_width,
                       size=p.size, max_train_images=p.max_train_images, seed=run.seed, progress=cfg.progress,
                       **run.overrides)


def _train_command(tc) -> str:
    parts = ["python -m pipelines.train", "--dataset", tc.dataset, "--out", tc.out, "--split", tc.split,
             "--input", tc.input, "--arch", tc.arch, "--epochs", tc.epochs, "--batch-size", tc.batch_size,
             "--lr", tc.lr, "--lr-schedule", tc.lr_schedule,
             "--base-width", tc.base_width, "--size", tc.size, "--seed", tc.seed]
    if tc.max_train_images:
        parts += ["--max-train-images", tc.max_train_images]
    parts += [f"--no-{m}" for m in ("hc", "mac", "ca") if not getattr(tc, m)]
    return " ".join(shlex.quote(str(x)) if i else str(x) for i, x in enumerate(parts))


# -- training ---------------------------------------------------------------------------------------------------
def _read_json(path: str) -> dict | None:
    try:
        with open(path) as f:
            return json.load(f)
    except (OSError, ValueError):
        return None


def _write_json(path: str, obj: dict) -> None:
    tmp = path + ".tmp"
    with open(tmp, "w") as f:
        json.dump(obj, f, indent=2, default=str)
    os.replace(tmp, path)


def ensure_trained(tc) -> tuple[dict, str]:
    """Train ``tc`` unless its run folder already holds every epoch; returns (metrics, "cached"|"resumed"|"trained")."""
    from ranet.train import train

    metrics = _read_json(os.path.join(tc.out, "metrics.json"))
    if metrics is not None:
        saved, wanted = dict(metrics.get("config", {})), asdict(tc)
        diff = [k for k in wanted if k not in _RUN_BOOKKEEPING and saved.get(k) != wanted[k]]
        if diff:
            raise PipelineError(f"run folder {tc.out!r} was trained with other settings ({', '.join(diff)}); "
                                "use another --out for another schedule or dataset")
        done = len(metrics.get("epochs", []))
        if done >= tc.epochs and os.path.isfile(os.path.join(tc.out, "model.safetensors")):
            return metrics, "cached"
        if os.path.isfile(os.path.join(tc.out, "last.safetensors")):
            tc.resume = True
            return train(tc), "resumed"
    return train(tc), "trained"


def _fingerprint(metrics: dict) -> dict:
    """What the scores of a run depend on: a retrained or extended run invalidates them."""
    return {"epochs": len(metrics["epochs"]), "best_epoch": metrics["best_epoch"],
            "best_val_accuracy": metrics["best_val_accuracy"]}


# -- scoring ----------------------------------------------------------------------------------------------------
def _rect(run_dir: str, dataset: str, split: str, seed: int) -> dict:
    from pipelines.detect import DetectConfig, score

    r = score(DetectConfig(checkpoint=run_dir, dataset=dataset, split=split, seed=seed))
    return {"accuracy": r["accuracy"], "correct": r["correct"], "images": r["images"], "split": split,
            "seed": seed, "dataset": r["dataset"],
            "command": f"python -m pipelines.detect --dataset {shlex.quote(r['dataset'])} --split {split} "
                       f"--seed {seed} --checkpoint {shlex.quote(os.path.abspath(run_dir))}"}


def _closed_loop(run_dir: str, scene: str, rounds: int, seed: int, workers: int, resume: bool,
                 planner: str = "ranet") -> dict:
    from pipelines.episode import RoundConfig
    from pipelines.evaluate import EvaluateConfig, evaluate

    out = os.path.join(run_dir, f"eval_{scene}" + ("_raw" if planner == "ranet-raw" else ""))
    ckpt = os.path.abspath(run_dir)
    s = evaluate(EvaluateConfig(out=out, round=RoundConfig(scene=scene, planner=planner, seed=seed,
                                                           checkpoint=ckpt),
                                rounds=rounds, workers=workers, resume=resume))
    return {"grasp_success_rate": s["grasp_success_rate"], "declutter_rate": s["declutter_rate"],
            "attempts": s["attempts"], "successes": s["successes"], "objects": s["objects"], "rounds": s["rounds"],
            "errors": s["errors"], "seed": seed, "seeds": f"{seed}..{seed + rounds - 1}",
            "planner": planner,
            "command": f"python -m pipelines.evaluate --scene {scene} --planner {planner} --checkpoint "
                       f"{shlex.quote(ckpt)} --rounds {rounds} --seed {seed} --workers {workers} "
                       f"--out {shlex.quote(os.path.abspath(out))} --resume"}


def _latency(run_dir: str, runs: int, warmup: int) -> dict:
    import torch

    from pipelines.bench_detector import _median_ms
    from ranet.detector import GraspDetector

    out = {"runs": runs, "torch_threads": torch.get_num_threads()}
    for precision in ("fp32", "bf16"):
        det = GraspDetector(run_dir, precision=precision)
        size = det.normalization.size
        x = torch.randn(1, det.config.in_channels, size, size, generator=torch.Generator().manual_seed(1))
        out[f"{precision}_ms"], out[f"{precision}_p90_ms"] = _median_ms(det, x, runs, warmup)
    out["size"] = size
    return out


def score_run(cfg: CompareConfig, run: _Run, metrics: dict, counts: dict) -> dict:
    """Every score of one run, each read from ``scores.json`` when already computed for this checkpoint."""
    run_dir = os.path.join(cfg.out, "runs", run.name)
    path = os.path.join(run_dir, SCORES_FILE)
    fp = _fingerprint(metrics)
    saved = _read_json(path) or {}
    same_checkpoint = saved.get("checkpoint") == fp
    stages = saved.get("stages", {}) if same_checkpoint else {}
    p = cfg.plan
    wanted = {
        "heldout": ({"dataset": os.path.abspath(cfg.dataset), "split": cfg.split, "seed": run.seed},
                    lambda: _rect(run_dir, cfg.dataset, cfg.split, run.seed)),
        "single": ({"rounds": p.single_rounds, "seed": SINGLE_SEED},
                   lambda: _closed_loop(run_dir, "single", p.single_rounds, SINGLE_SEED, cfg.workers,
                                        same_checkpoint)),
        "latency": ({"runs": p.latency_runs}, lambda: _latency(run_dir, p.latency_runs, p.latency_warmup)),
    }
    if cfg.fresh_dataset:
        wanted["fresh"] = ({"dataset": os.path.abspath(cfg.fresh_dataset), "split": "all"},
                           lambda: _rect(run_dir, cfg.fresh_dataset, "all", 0))
    if p.clutter_rounds:
        wanted["clutter"] = ({"rounds": p.clutter_rounds, "seed": CLUTTER_SEED},
                             lambda: _closed_loop(run_dir, "clutter", p.clutter_rounds, CLUTTER_SEED, cfg.workers,
                                                  same_checkpoint))
        # the same clutter scenes with the network's grasps as they are (no depth refinement by the planner)
        wanted["clutter_raw"] = ({"rounds": p.clutter_rounds, "seed": CLUTTER_SEED, "planner": "ranet-raw"},
                                 lambda: _closed_loop(run_dir, "clutter", p.clutter_rounds, CLUTTER_SEED, cfg.workers,
                                                      same_checkpoint, planner="ranet-raw"))
    result = {}
    for stage, (key, compute) in wanted.items():
        old = stages.get(stage)
        if old is not None and old.get("key") == key:
            result[stage] = old["value"]
            counts["scores_cached"] += 1
        else:
            result[stage] = compute()
            stages[stage] = {"key": key, "value": result[stage]}
            counts["scores_computed"] += 1
            _write_json(path, {"checkpoint": fp, "stages": stages})  # after each stage: a crash loses one
    _write_json(path, {"checkpoint": fp, "stages": stages})
    return result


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


def _command(cfg: CompareConfig) -> str:
    parts = ["python -m pipelines.compare", "--dataset", cfg.dataset, "--out", cfg.out, "--schedule", cfg.schedule]
    if cfg.fresh_dataset:
        parts += ["--fresh-dataset", cfg.fresh_dataset]
    if cfg.workers != 1:
        parts += ["--workers", cfg.workers]
    if cfg.variants:
        parts += ["--variants", ",".join(cfg.variants)]
    if cfg.seeds != CompareConfig.seeds:
        parts += ["--seeds", ",".join(str(x) for x in cfg.seeds)]
    return " ".join(shlex.quote(str(x)) if i else str(x) for i, x in enumerate(parts))


# -- the comparison ---------------------------------------------------------------------------------------------
def compare(cfg: CompareConfig) -> dict:
    """Train (or resume), score and tabulate every selected variant; returns what ``results.json`` holds."""
    if not os.path.isdir(cfg.dataset):
        raise PipelineError(f"dataset folder {cfg.dataset!r} does not exist")
    if cfg.fresh_dataset is not None and not os.path.isdir(cfg.fresh_dataset):
        raise PipelineError(f"fresh dataset folder {cfg.fresh_dataset!r} does not exist")
    out = ensure_writable_dir(cfg.out)
    ensure_writable_dir(os.path.join(out, "runs"))
    t0 = time.perf_counter()
    counts = {"trained": [], "resumed": [], "cached_runs": [], "scores_computed": 0, "scores_cached": 0}
    runs = {}
    for run in plan_runs(cfg):
        tc = _train_config(cfg, run)
        metrics, how = ensure_trained(tc)
        counts["cached_runs" if how == "cached" else how].append(run.name)
        runs[run.name] = {"variants": run.variants, "seed": run.seed, "overrides": run.overrides,
                          "training": how, "train_command": _train_command(tc),
                          "best_epoch": metrics["best_epoch"], "best_val_accuracy": metrics["best_val_accuracy"],
                          "train_images": metrics.get("train_images"), "val_images": metrics.get("val_images"),
                          "train_time_s": round(sum(e.get("time_s", 0.0) for e in metrics["epochs"]), 1),
                          "scores": score_run(cfg, run, metrics, counts)}
    variants: dict[str, dict[str, str]] = {}
    for name, r in runs.items():
        for v in r["variants"]:
            variants.setdefault(v, {})[str(r["seed"])] = name
    results = {"schedule": cfg.schedule, "schedule_params": asdict(cfg.plan), "command": cfg.command or _command(cfg),
               "dataset": os.path.abspath(cfg.dataset),
               "fresh_dataset": os.path.abspath(cfg.fresh_dataset) if cfg.fresh_dataset else None,
               "split": cfg.split, "seeds": list(cfg.seeds), "single_seed": SINGLE_SEED, "clutter_seed": CLUTTER_SEED,
               "published": PUBLISHED, "variants": variants, "runs": runs, "counts": counts}
    results["spread"] = {label: spread(results, stage, key) for stage, key, label, _ in METRICS}
    results["conclusions"] = conclusions(results)
    results["correlations"] = correlations(results)
    results["wall_s"] = round(time.perf_counter() - t0, 1)
    _write_json(os.path.join(out, RESULTS_JSON), results)
    write_markdown(results, os.path.join(out, RESULTS_MD))
    write_plots(results, out)
    return results


def main(argv: Sequence[str] | None = None) -> int:
    p = ArgumentParser(prog="python -m pipelines.compare", description=__doc__.split("\n")[0])
    p.add_argument("--dataset", required=True, help="training dataset folder (Jacquard layout)")
    p.add_argument("--out", default="docs/results", help="results folder (default: docs/results)")
    p.add_argument("--schedule", default="quick", help=f"one of {', '.join(SCHEDULES)} (default: quick)")
    p.add_argument("--fresh-dataset", default=None, help="second dataset, scored on all its images")
    p.add_argument("--workers", type=int, default=1, help="processes for the closed-loop rounds")
    p.add_argument("--variants", default=None, help=f"comma-separated subset of: {', '.join(VARIANTS)}")
    p.add_argument("--seeds", default="0,1",
                   help="comma-separated training seeds of the full RANET-RGBD row; the other rows use the first "
                        "(default: 0,1)")
    p.add_argument("--no-progress", dest="progress", action="store_false")
    args = p.parse_args(argv)
    variants = [v.strip() for v in args.variants.split(",") if v.strip()] if args.variants is not None else None
    try:
        seeds = tuple(int(x) for x in args.seeds.split(",") if x.strip())
    except ValueError:
        raise PipelineError(f"--seeds must be comma-separated integers, got {args.seeds!r}") from None
    cfg = CompareConfig(dataset=args.dataset, out=args.out, schedule=args.schedule, fresh_dataset=args.fresh_dataset,
                        workers=args.workers, variants=variants, seeds=seeds, progress=args.progress)
    r = compare(cfg)
    c = r["counts"]
    print(f"{len(r['runs'])} runs ({len(c['trained'])} trained, {len(c['resumed'])} resumed, "
          f"{len(c['cached_runs'])} reused), {c['scores_computed']} scores computed, {c['scores_cached']} cached, "
          f"{r['schedule']} schedule -> {os.path.join(args.out, RESULTS_MD)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(run_cli(main))
