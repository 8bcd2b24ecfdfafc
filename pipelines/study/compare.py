"""The comparison study: train every variant of the paper's tables on one dataset and split, score each by the
rectangle metric, the closed loop and latency, and tabulate (``python -m pipelines.compare`` shows examples).

Results go to ``OUT/results.md|json`` and plots; each training has its run folder ``OUT/runs/<variant>_seed<k>``
with its scores in ``scores.json``, so a rerun resumes (finished trainings and scores are read back).
"""

from __future__ import annotations

import os
import shlex
import time
from dataclasses import asdict, dataclass, field

from pipelines.common.files import ensure_writable_dir, read_json, relative_path, write_json_atomic
from pipelines.common.timing import median_ms
from pipelines.study.errors import StudyError
from pipelines.study.report import (
    conclusions,
    correlations,
    metrics_of,
    spread,
    write_markdown,
    write_plots,
    write_training_curves,
)
from pipelines.study.variants import (  # noqa: F401 - re-exported for users of the study
    CLUTTER_SEED,
    FULL_ROW,
    MAIN_ROWS,
    PLOT_CLOSED_LOOP,
    PLOT_LATENCY,
    PROTOCOL_SEED,
    PUBLISHED,
    RESULTS_JSON,
    RESULTS_MD,
    SCOPES,
    SCORES_FILE,
    SHIPPED,
    SINGLE_SEED,
    TABLE1,
    TABLE2,
    VARIANTS,
)
from ranet import INPUT_SIZE
from ranet.provenance import provenance

# Training keys that must match for a run folder to be reused (the rest are bookkeeping or may grow).
_RUN_BOOKKEEPING = ("out", "resume", "progress", "num_threads", "epochs")


@dataclass(frozen=True)
class ClosedLoop:
    """One closed-loop column of the tables: the same rounds (scene, seeds, objects) for every run it covers."""

    stage: str  # key in scores.json and results.json
    title: str  # what the column headers say
    scene: str
    rounds: int
    seed: int  # first round seed
    families: str | None = None  # RoundConfig.families ("held-out", ...); None: the scene's default objects
    depth_noise: str = "none"
    planner: str = "ranet"
    objects: int | None = None  # objects per round (None: the scene's default, 5 for pile and packed)
    scope: str = "all"  # "all" runs, or a key of SCOPES: the first-seed runs of those variants

    def applies_to(self, run_variants: list[str], seed: int, first_seed: int) -> bool:
        if self.scope == "all":
            return True
        return seed == first_seed and any(v in SCOPES[self.scope][0] for v in run_variants)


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
    closed_loop: tuple[ClosedLoop, ...]  # the closed-loop columns
    latency_runs: int  # timed forward passes per precision
    latency_warmup: int
    doc: str
    checkpoint: str = "best"  # scored weights: "best" (best validation epoch) or "last" (the final epoch)
    runtime: str | None = None  # closed-loop inference runtime (None: the default one)


def _single_and_clutter_loops(single: int, clutter: int) -> tuple[ClosedLoop, ...]:
    """The closed-loop columns of the ``quick`` and ``tiny`` schedules (the study's first columns, before the
    clutter-removal protocol): ``single`` and ``clutter`` rounds, and the clutter rounds with raw grasps."""
    loops = [ClosedLoop("single", "single", "single", single, SINGLE_SEED)]
    if clutter:
        loops += [ClosedLoop("clutter", "clutter", "clutter", clutter, CLUTTER_SEED),
                  ClosedLoop("clutter_raw", "clutter, raw network grasps", "clutter", clutter, CLUTTER_SEED,
                             planner="ranet-raw")]
    return tuple(loops)


def _protocol_loops(rounds: int, objects: int | None = None) -> tuple[ClosedLoop, ...]:
    """The clutter-removal protocol on object families the networks never saw (docs/protocol.md)."""
    return (ClosedLoop("pile_heldout", "pile, held-out", "pile", rounds, PROTOCOL_SEED, "held-out",
                       objects=objects),
            ClosedLoop("packed_heldout", "packed, held-out", "packed", rounds, PROTOCOL_SEED, "held-out",
                       objects=objects, scope="main"),
            ClosedLoop("pile_heldout_noise", "pile, held-out, noisy depth", "pile", rounds,
                       PROTOCOL_SEED, "held-out", depth_noise="gaussian", objects=objects, scope="noise"))


SCHEDULES: dict[str, Schedule] = {
    "protocol": Schedule(epochs=6, batch_size=8, lr=1e-3, lr_schedule="cosine", max_train_images=None,
                         base_width=24, size=INPUT_SIZE, closed_loop=_protocol_loops(300), latency_runs=20,
                         latency_warmup=5,
                         checkpoint="last", runtime="torch_bf16",
                         doc="about 4 hours of a 2-core CPU: every training image, 6 epochs, batch 8, cosine lr; "
                             "300 rounds per closed-loop cell of the clutter-removal protocol on held-out object "
                             "families. Still far shorter than the paper's 50 epochs of batch 64"),
    "full": Schedule(epochs=50, batch_size=64, lr=1e-3, lr_schedule="cosine", max_train_images=None, base_width=24,
                     size=INPUT_SIZE, closed_loop=_protocol_loops(500), latency_runs=50, latency_warmup=10,
                     checkpoint="last", runtime="torch_bf16",
                     doc="the paper's training schedule (batch 64, 50 epochs), all training images; for a "
                         "machine with a GPU or many cores"),
    "quick": Schedule(epochs=4, batch_size=8, lr=1e-3, lr_schedule="cosine", max_train_images=1000, base_width=24,
                      size=INPUT_SIZE, closed_loop=_single_and_clutter_loops(100, 20), latency_runs=20,
                      latency_warmup=5,
                      doc="fits one working session on a 2-core CPU: the first 1000 training images, 4 epochs, "
                          "batch 8, cosine lr; 100 single + 20 clutter rounds per run. Far shorter than the paper's "
                          "schedule: the networks are under-trained and small differences are noise"),
    "tiny": Schedule(epochs=1, batch_size=4, lr=1e-3, lr_schedule="constant", max_train_images=4, base_width=8,
                     size=64,
                     closed_loop=_single_and_clutter_loops(1, 1), latency_runs=2, latency_warmup=1,
                     doc="plumbing test only (4 images, 1 epoch, width 8, 64 px): the figures mean nothing"),
    "tiny-protocol": Schedule(epochs=1, batch_size=4, lr=1e-3, lr_schedule="constant", max_train_images=4,
                              base_width=8, size=64, closed_loop=_protocol_loops(1, objects=2), latency_runs=2,
                              latency_warmup=1, checkpoint="last", runtime="torch_fp32",
                              doc="plumbing test of the protocol schedule only (4 images, 1 epoch, width 8, 64 px; "
                                  "1 round of 2 objects per cell): the figures mean nothing"),
}


@dataclass
class CompareConfig:
    dataset: str  # Jacquard-layout dataset folder (e.g. from pipelines.make_dataset)
    out: str = "docs/results"  # results folder (run folders under OUT/runs)
    schedule: str = "quick"  # "protocol", "quick", "full" or "tiny" (see SCHEDULES)
    fresh_dataset: str | None = None  # optional second dataset, scored on all its images
    workers: int = 1  # processes for the closed-loop rounds
    variants: list[str] | None = None  # restrict to these names of VARIANTS (None: all)
    seeds: tuple[int, ...] = (0, 1)  # training seeds of the full RANET-RGBD row (other rows: the first)
    split: str = "image"  # held-out split (training's validation split, same seed): image, object or family
    holdout_families: tuple[str, ...] = ()  # the test side of the family split (default: HELD_OUT_FAMILIES)
    shipped: bool = True  # also score the shipped weights (ranet/weights) as a row
    report_only: bool = False  # train and score nothing: tabulate what the run folders already hold
    progress: bool = True  # training progress bars
    command: str | None = None  # the command line recorded in the outputs (default: rebuilt from the config)

    def __post_init__(self) -> None:
        if self.schedule not in SCHEDULES:
            raise StudyError(f"unknown schedule {self.schedule!r}; choose one of {', '.join(SCHEDULES)}")
        if self.workers < 1:
            raise StudyError(f"--workers must be >= 1, got {self.workers}")
        if self.variants is not None:
            unknown = [v for v in self.variants if v not in VARIANTS]
            if unknown or not self.variants:
                raise StudyError(f"unknown variant(s) {', '.join(unknown) or '(none given)'}; "
                                    f"choose from {', '.join(VARIANTS)}")
        if not self.seeds or len(set(self.seeds)) != len(self.seeds):
            raise StudyError(f"seeds must be distinct and at least one, got {self.seeds}")
        if self.split not in ("image", "object", "family"):
            raise StudyError(f"held-out split must be 'image', 'object' or 'family', got {self.split!r}")
        if self.split == "family" and not self.holdout_families:
            from scenes.objects import HELD_OUT_FAMILIES

            self.holdout_families = tuple(HELD_OUT_FAMILIES)

    @property
    def plan(self) -> Schedule:
        return SCHEDULES[self.schedule]


@dataclass
class _Run:
    """One distinct training (config + seed) and the variants that share it; or the shipped weights."""

    name: str  # folder name under OUT/runs
    overrides: dict
    seed: int
    variants: list[str] = field(default_factory=list)

    @property
    def trained_here(self) -> bool:
        return self.name != SHIPPED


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
    out = list(runs.values())
    if cfg.shipped:
        out.append(_Run(SHIPPED, {}, cfg.seeds[0], [SHIPPED]))

    def priority(run: _Run) -> int:  # a study stopped early has its main rows first, then the seed spread
        if not run.trained_here:
            return -1  # no training: its scores come first
        if run.seed == cfg.seeds[0] and any(v in MAIN_ROWS for v in run.variants):
            return 0
        return 1 if FULL_ROW in run.variants else 2

    return sorted(out, key=priority)


def _train_config(cfg: CompareConfig, run: _Run):
    from ranet.train import TrainConfig

    p = cfg.plan
    return TrainConfig(dataset=relative_path(cfg.dataset), out=os.path.join(cfg.out, "runs", run.name),
                       split=cfg.split, epochs=p.epochs, batch_size=p.batch_size, lr=p.lr, lr_schedule=p.lr_schedule,
                       base_width=p.base_width,
                       size=p.size, max_train_images=p.max_train_images, seed=run.seed, progress=cfg.progress,
                       holdout_families=tuple(cfg.holdout_families), **run.overrides)


def _train_command(tc) -> str:
    parts = ["python -m pipelines.train", "--dataset", tc.dataset, "--out", tc.out, "--split", tc.split,
             "--input", tc.input, "--arch", tc.arch, "--epochs", tc.epochs, "--batch-size", tc.batch_size,
             "--lr", tc.lr, "--lr-schedule", tc.lr_schedule,
             "--base-width", tc.base_width, "--size", tc.size, "--seed", tc.seed]
    if tc.max_train_images:
        parts += ["--max-train-images", tc.max_train_images]
    if tc.split == "family":
        parts += ["--holdout-families", ",".join(tc.holdout_families)]
    parts += [f"--no-{m}" for m in ("hc", "mac", "ca") if not getattr(tc, m)]
    return " ".join(shlex.quote(str(x)) if i else str(x) for i, x in enumerate(parts))


# -- training ---------------------------------------------------------------------------------------------------
def ensure_trained(tc) -> tuple[dict, str]:
    """Train ``tc`` unless its run folder already holds every epoch; returns (metrics, "cached"|"resumed"|"trained")."""
    from ranet.train import train

    metrics = read_json(os.path.join(tc.out, "metrics.json"))
    if metrics is not None:
        saved, wanted = dict(metrics.get("config", {})), asdict(tc)
        defaults = {"holdout_families": [], "init": None}  # runs written before these settings existed

        def same(k):  # JSON has lists where the config has tuples
            v = wanted[k]
            return saved.get(k, defaults.get(k)) == (list(v) if isinstance(v, tuple) else v)

        diff = [k for k in wanted if k not in _RUN_BOOKKEEPING and not same(k)]
        if diff:
            raise StudyError(f"run folder {tc.out!r} was trained with other settings ({', '.join(diff)}); "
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
def _rect(checkpoint: str, dataset: str, split: str, seed: int, holdout: tuple[str, ...] = ()) -> dict:
    from pipelines.study.detection import DetectConfig, score

    holdout = holdout if split == "family" else ()
    r = score(DetectConfig(checkpoint=checkpoint, dataset=dataset, split=split, seed=seed,
                           holdout_families=holdout))
    extra = f" --holdout-families {','.join(holdout)}" if holdout else ""
    return {"accuracy": r["accuracy"], "correct": r["correct"], "images": r["images"], "split": split,
            "seed": seed, "dataset": r["dataset"],
            "command": f"python -m pipelines.detect --dataset {shlex.quote(r['dataset'])} --split {split} "
                       f"--seed {seed}{extra} --checkpoint {shlex.quote(relative_path(checkpoint))}"}


def _closed_loop(checkpoint: str, run_dir: str, loop: ClosedLoop, workers: int, resume: bool,
                 runtime: str | None) -> dict:
    from pipelines.batch import EvaluateConfig, evaluate
    from pipelines.picking import RoundConfig

    out = os.path.join(run_dir, f"eval_{loop.stage}")
    ckpt = relative_path(checkpoint)
    s = evaluate(EvaluateConfig(out=out, round=RoundConfig(scene=loop.scene, planner=loop.planner, seed=loop.seed,
                                                           checkpoint=ckpt, families=loop.families,
                                                           objects=loop.objects, depth_noise=loop.depth_noise,
                                                           runtime=runtime),
                                rounds=loop.rounds, workers=workers, resume=resume))
    flags = "".join(f" --{k} {v}" for k, v in (("families", loop.families), ("objects", loop.objects),
                                                ("runtime", runtime)) if v)
    if loop.depth_noise != "none":
        flags += f" --depth-noise {loop.depth_noise}"
    return {"grasp_success_rate": s["grasp_success_rate"], "declutter_rate": s["declutter_rate"],
            "grasp_success_ci95": s.get("grasp_success_ci95"), "declutter_ci95": s.get("declutter_ci95"),
            "attempts": s["attempts"], "successes": s["successes"], "objects": s["objects"], "rounds": s["rounds"],
            "errors": s["errors"], "seed": loop.seed, "seeds": f"{loop.seed}..{loop.seed + loop.rounds - 1}",
            "planner": loop.planner, "scene": loop.scene, "families": loop.families, "depth_noise": loop.depth_noise,
            "runtime": runtime,
            "command": f"python -m pipelines.evaluate --scene {loop.scene} --planner {loop.planner}{flags} "
                       f"--checkpoint {shlex.quote(ckpt)} --rounds {loop.rounds} --seed {loop.seed} "
                       f"--workers {workers} --out {shlex.quote(relative_path(out))} --resume"}


def _latency(checkpoint: str, runs: int, warmup: int) -> dict:
    import torch

    from ranet.detector import GraspDetector

    out = {"runs": runs, "torch_threads": torch.get_num_threads()}
    for precision in ("fp32", "bf16"):
        det = GraspDetector(checkpoint, precision=precision)
        size = det.normalization.size
        x = torch.randn(1, det.config.in_channels, size, size, generator=torch.Generator().manual_seed(1))
        out[f"{precision}_ms"], out[f"{precision}_p90_ms"] = median_ms(lambda d=det, t=x: d.forward(t), runs, warmup)
    out["size"] = size
    return out


def _scored_checkpoint(cfg: CompareConfig, run: _Run) -> str:
    """The weights a run is scored with: the shipped file, or the run's best or last epoch (see Schedule)."""
    if not run.trained_here:
        from ranet.checkpoint import DEFAULT_CHECKPOINT

        return DEFAULT_CHECKPOINT
    run_dir = os.path.join(cfg.out, "runs", run.name)
    return os.path.join(run_dir, "last.safetensors") if cfg.plan.checkpoint == "last" else run_dir


def _shipped_fingerprint(path: str) -> dict:
    import hashlib

    with open(path, "rb") as f:
        return {"sha256": hashlib.sha256(f.read()).hexdigest()}


def score_run(cfg: CompareConfig, run: _Run, metrics: dict | None, counts: dict) -> dict:
    """Every score of one run, each read from ``scores.json`` when already computed for this checkpoint. With
    ``cfg.report_only`` nothing is computed: the scores not on disk are left out."""
    run_dir = os.path.join(cfg.out, "runs", run.name)
    os.makedirs(run_dir, exist_ok=True)
    path = os.path.join(run_dir, SCORES_FILE)
    checkpoint = _scored_checkpoint(cfg, run)
    fp = _fingerprint(metrics) if metrics is not None else _shipped_fingerprint(checkpoint)
    fp = {**fp, "weights": cfg.plan.checkpoint if run.trained_here else "shipped"}
    saved = read_json(path) or {}
    old_fp = dict(saved.get("checkpoint") or {})
    old_fp.setdefault("weights", "best")  # scores written before the choice existed used the best epoch
    same_checkpoint = old_fp == fp
    stages = saved.get("stages", {}) if same_checkpoint else {}
    p = cfg.plan
    holdout = tuple(cfg.holdout_families)
    wanted = {"heldout": ({"dataset": relative_path(cfg.dataset), "split": cfg.split, "seed": run.seed,
                           **({"holdout_families": list(holdout)} if cfg.split == "family" else {})},
                          lambda: _rect(checkpoint, cfg.dataset, cfg.split, run.seed, holdout))}
    if cfg.fresh_dataset:
        wanted["fresh"] = ({"dataset": relative_path(cfg.fresh_dataset), "split": "all"},
                           lambda: _rect(checkpoint, cfg.fresh_dataset, "all", 0))
    for loop in p.closed_loop:
        if loop.applies_to(run.variants, run.seed, cfg.seeds[0]):
            key = {"rounds": loop.rounds, "seed": loop.seed, "scene": loop.scene, "families": loop.families,
                   "objects": loop.objects, "depth_noise": loop.depth_noise, "planner": loop.planner,
                   "runtime": p.runtime}
            wanted[loop.stage] = (key, lambda lp=loop: _closed_loop(checkpoint, run_dir, lp, cfg.workers,
                                                                    same_checkpoint, p.runtime))
    wanted["latency"] = ({"runs": p.latency_runs}, lambda: _latency(checkpoint, p.latency_runs, p.latency_warmup))
    result = {}
    for stage, (key, compute) in wanted.items():
        old = stages.get(stage)
        if old is not None and _same_key(old.get("key"), key):
            result[stage] = old["value"]
            counts["scores_cached"] += 1
        elif not cfg.report_only:
            result[stage] = compute()
            stages[stage] = {"key": key, "value": result[stage]}
            counts["scores_computed"] += 1
            write_json_atomic(path, {"checkpoint": fp, "stages": stages})  # after each stage: a crash loses one
    if not cfg.report_only:
        write_json_atomic(path, {"checkpoint": fp, "stages": stages})
    return result


def _same_key(saved: dict | None, wanted: dict) -> bool:
    """A saved stage matches when every key it recorded agrees (stages saved before a key existed had its
    default: no families, no depth noise, planner ranet, default runtime)."""
    if saved is None:
        return False
    defaults = {"families": None, "objects": None, "depth_noise": "none", "planner": "ranet", "runtime": None}
    return all(saved.get(k, defaults.get(k)) == v for k, v in wanted.items() if k != "scene") and \
        saved.get("scene", wanted.get("scene")) == wanted.get("scene")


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
    if cfg.split != "image":
        parts += ["--split", cfg.split]
    if not cfg.shipped:
        parts += ["--no-shipped"]
    return " ".join(shlex.quote(str(x)) if i else str(x) for i, x in enumerate(parts))


# -- the comparison ---------------------------------------------------------------------------------------------
def compare(cfg: CompareConfig) -> dict:
    """Train (or resume), score and tabulate every selected variant; returns what ``results.json`` holds."""
    if not os.path.isdir(cfg.dataset):
        raise StudyError(f"dataset folder {cfg.dataset!r} does not exist")
    if cfg.fresh_dataset is not None and not os.path.isdir(cfg.fresh_dataset):
        raise StudyError(f"fresh dataset folder {cfg.fresh_dataset!r} does not exist")
    out = ensure_writable_dir(cfg.out)
    ensure_writable_dir(os.path.join(out, "runs"))
    t0 = time.perf_counter()
    counts = {"trained": [], "resumed": [], "cached_runs": [], "scores_computed": 0, "scores_cached": 0}
    runs = {}
    for run in plan_runs(cfg):
        if not run.trained_here:
            runs[run.name] = {"variants": run.variants, "seed": run.seed, "overrides": {}, "training": "shipped",
                              "train_command": None, "best_epoch": None, "best_val_accuracy": None,
                              "train_images": None, "val_images": None, "train_time_s": 0.0,
                              "checkpoint": relative_path(_scored_checkpoint(cfg, run)),
                              "scores": score_run(cfg, run, None, counts)}
            continue
        tc = _train_config(cfg, run)
        if cfg.report_only:
            metrics = read_json(os.path.join(tc.out, "metrics.json"))
            if metrics is None or len(metrics.get("epochs", [])) < tc.epochs:
                counts.setdefault("missing", []).append(run.name)
                continue
            how = "cached"
        else:
            metrics, how = ensure_trained(tc)
        counts["cached_runs" if how == "cached" else how].append(run.name)
        runs[run.name] = {"variants": run.variants, "seed": run.seed, "overrides": run.overrides,
                          "training": how, "train_command": _train_command(tc),
                          "best_epoch": metrics["best_epoch"], "best_val_accuracy": metrics["best_val_accuracy"],
                          "train_images": metrics.get("train_images"), "val_images": metrics.get("val_images"),
                          "train_time_s": round(sum(e.get("time_s", 0.0) for e in metrics["epochs"]), 1),
                          "epochs": [{k: e.get(k) for k in ("epoch", "train_loss", "val_loss", "val_accuracy")}
                                     for e in metrics["epochs"]],
                          "checkpoint": relative_path(_scored_checkpoint(cfg, run)),
                          "scores": score_run(cfg, run, metrics, counts)}
    variants: dict[str, dict[str, str]] = {}
    for name, r in runs.items():
        for v in r["variants"]:
            variants.setdefault(v, {})[str(r["seed"])] = name
    results = {"schedule": cfg.schedule, "schedule_params": asdict(cfg.plan), "command": cfg.command or _command(cfg),
               "dataset": relative_path(cfg.dataset),
               "fresh_dataset": relative_path(cfg.fresh_dataset) if cfg.fresh_dataset else None,
               "split": cfg.split, "holdout_families": list(cfg.holdout_families) if cfg.split == "family" else [],
               "seeds": list(cfg.seeds), "closed_loop": [asdict(lp) for lp in cfg.plan.closed_loop],
               "published": PUBLISHED, "variants": variants, "runs": runs, "counts": counts}
    results["spread"] = {label: spread(results, stage, key) for stage, key, label, _ in metrics_of(results)}
    results["conclusions"] = conclusions(results)
    results["correlations"] = correlations(results)
    results["wall_s"] = round(time.perf_counter() - t0, 1)
    results["provenance"] = provenance(cfg.plan.runtime)
    write_json_atomic(os.path.join(out, RESULTS_JSON), results)
    write_markdown(results, os.path.join(out, RESULTS_MD))
    write_plots(results, out)
    write_training_curves(results, out)
    return results
