"""Training loop: Huber loss summed over the four maps, Adam, per-epoch rectangle-metric validation.

A run folder holds ``model.safetensors`` + ``config.json`` (best validation epoch so far), ``last.safetensors``
+ ``last.json`` + ``optimizer.safetensors`` (for ``resume``), ``metrics.json`` and ``training_curve.png``.
Same seed → same run (augmentation and shuffling use ``numpy.random.default_rng([seed, epoch])``).
"""

from __future__ import annotations

import json
import math
import os
import time
from dataclasses import asdict, dataclass

import numpy as np
import torch
import torch.nn.functional as F
from tqdm import tqdm

from ranet import INPUT_SIZE
from ranet.checkpoint import (
    load_optimizer,
    load_state,
    load_weights_into,
    read_config,
    resolve_paths,
    save_checkpoint,
    save_optimizer,
)
from ranet.cpu import PRECISION_CHOICES, resolve_precision
from ranet.data import (
    DEPTH_FILES,
    FORMATS,
    INPUTS,
    MAX_SIZE,
    MIN_SIZE,
    SPLITS,
    Augmentation,
    Normalization,
    Sample,
    open_dataset,
    prepare,
    split_entries,
)
from ranet.errors import RanetError
from ranet.grasp import grasp_match
from ranet.model import ARCHS, MAX_BASE_WIDTH, RanetConfig, build_model
from ranet.postprocess import PostprocessConfig, detect_grasps
from ranet.provenance import provenance
from ranet.ranking import rank_auc
from ranet.targets import make_targets, quality_weights

PRECISIONS = PRECISION_CHOICES


LR_SCHEDULES = ("constant", "cosine")
SELECT_ON = {"accuracy": "val_accuracy", "quality_auc": "val_quality_auc"}  # what chooses the epoch -> its row key
VAL_FROM = {"test": "the split's test side (as the rectangle-metric papers do)",
            "train": "an object-wise test_fraction of the split's training side (e.g. seen families of the family "
                     "split); the test side is scored every epoch (test_accuracy) but never chooses the epoch"}


def epoch_lr(cfg: TrainConfig, epoch: int) -> float:
    """Learning rate of 1-based ``epoch``: a pure function of the epoch, so ``--resume`` needs no state."""
    if cfg.lr_schedule == "cosine":
        return cfg.lr * 0.5 * (1.0 + math.cos(math.pi * (epoch - 1) / cfg.epochs))
    return cfg.lr


@dataclass
class TrainConfig:
    dataset: str  # dataset folder
    out: str  # run folder (created)
    format: str = "jacquard"  # "jacquard" or "cornell"
    split: str = "image"  # "image", "object", "family" or "all" (train and validate on everything)
    holdout_families: tuple[str, ...] = ()  # the test side of the family split
    init: str | None = None  # start from this checkpoint's weights (fine-tuning; same model config)
    input: str = "rgbd"  # "d", "rgb" or "rgbd"
    epochs: int = 10
    batch_size: int = 8
    lr: float = 1e-4  # Adam learning rate
    lr_schedule: str = "constant"  # "constant" or "cosine" (decays to 0 at the last epoch; resumable)
    arch: str = "ranet"  # "ranet", "ggcnn2" or "grconvnet"
    base_width: int = 24
    hc: bool = True
    mac: bool = True
    ca: bool = True
    seed: int = 0
    precision: str = "auto"  # bf16 autocast where the CPU has native bf16 (ranet.cpu), else fp32; or force one
    negative_weight: float = 4.0  # quality-loss weight of explicit negatives (failed trials); 1: as unlabelled
    val_from: str = "test"  # where the epoch is chosen: VAL_FROM
    select_on: str = "accuracy"  # what chooses the epoch: SELECT_ON (quality_auc needs explicit negatives)
    patience: int | None = None  # stop once the chosen metric has not improved for this many epochs
    resume: bool = False  # continue from out/last.safetensors
    depth: str = "perfect_depth"  # Jacquard depth file: "perfect_depth" or "stereo_depth"
    test_fraction: float = 0.2
    augment: bool = True  # random rotation / zoom / shift of training images
    size: int = INPUT_SIZE  # network input side [px]
    max_train_images: int | None = None  # use only the first N training images (quick runs)
    num_threads: int | None = None  # torch threads (default: all cores)
    progress: bool = True  # tqdm progress bar

    def __post_init__(self) -> None:
        for name, value, valid in (("format", self.format, FORMATS), ("split", self.split, SPLITS),
                                   ("input", self.input, tuple(INPUTS)), ("arch", self.arch, ARCHS),
                                   ("precision", self.precision, PRECISIONS), ("depth", self.depth, DEPTH_FILES)):
            if value not in valid:
                raise RanetError(f"unknown {name} {value!r}; choose one of {', '.join(valid)}")
        if not 0.0 < self.test_fraction < 1.0:
            raise RanetError(f"--val-fraction must be in (0, 1), got {self.test_fraction}")
        if self.epochs < 1 or self.batch_size < 1:
            raise RanetError(f"epochs and batch size must be >= 1, got {self.epochs} and {self.batch_size}")
        if self.batch_size > 1 and self.batch_size % 2:
            raise RanetError(f"batch size must be 1 or even, got {self.batch_size} (odd mini-batches of 3 or more "
                             "crash oneDNN's AVX-512 1x1 backward convolution: see ranet.train.epoch_batches)")
        if not (math.isfinite(self.negative_weight) and self.negative_weight >= 0):
            raise RanetError(f"negative weight must be a finite number >= 0, got {self.negative_weight}")
        if not self.lr > 0:
            raise RanetError(f"learning rate must be > 0, got {self.lr}")
        if self.val_from not in VAL_FROM:
            raise RanetError(f"unknown validation {self.val_from!r}; choose one of {', '.join(VAL_FROM)}")
        if self.select_on not in SELECT_ON:
            raise RanetError(f"unknown selection metric {self.select_on!r}; choose one of {', '.join(SELECT_ON)}")
        if self.patience is not None and self.patience < 1:
            raise RanetError(f"patience must be >= 1 epoch, got {self.patience}")
        if self.lr_schedule not in LR_SCHEDULES:
            raise RanetError(f"unknown lr schedule {self.lr_schedule!r}; choose one of {', '.join(LR_SCHEDULES)}")
        if self.size % 8 or not MIN_SIZE <= self.size <= MAX_SIZE:
            raise RanetError(f"input size must be a multiple of 8 in [{MIN_SIZE}, {MAX_SIZE}], got {self.size}")
        if self.seed < 0:
            raise RanetError(f"seed must be >= 0, got {self.seed}")
        if not 4 <= self.base_width <= MAX_BASE_WIDTH:
            raise RanetError(f"base width must be in [4, {MAX_BASE_WIDTH}], got {self.base_width}")
        if self.max_train_images is not None and self.max_train_images < 1:
            raise RanetError(f"max train images must be >= 1, got {self.max_train_images}")


def _batch(samples: list[Sample], norm: Normalization, rng: np.random.Generator | None,
           aug: Augmentation | None, negative_weight: float = 1.0
           ) -> tuple[torch.Tensor, torch.Tensor, list, torch.Tensor | None]:
    """Inputs, targets, ground-truth grasps and the quality-loss weights (None: no explicit negatives in the
    batch, every pixel weighs 1)."""
    xs, ys, gts, ws = [], [], [], []
    shape = (norm.size, norm.size)
    for s in samples:
        p = prepare(s, norm, rng, aug)
        xs.append(p.x)
        ys.append(make_targets(p.grasps, shape))
        gts.append(p.grasps)
        ws.append(quality_weights(p.grasps, p.negatives, shape, negative_weight) if p.negatives else None)
    weights = None
    if negative_weight != 1.0 and any(w is not None for w in ws):
        weights = torch.from_numpy(np.stack([np.ones(shape, np.float32) if w is None else w for w in ws]))[:, None]
    return torch.from_numpy(np.stack(xs)), torch.from_numpy(np.stack(ys)), gts, weights


def grasp_loss(pred, target: torch.Tensor, quality_weight: torch.Tensor | None = None) -> torch.Tensor:
    """Sum over the four maps of the mean smooth-L1 (Huber) loss; ``quality_weight`` (B, 1, H, W) weighs the
    quality map's pixels (explicit negatives), normalised by the pixel count so that weights of 1 are the
    unweighted loss."""
    losses = []
    for i, p in enumerate(pred):
        if i == 0 and quality_weight is not None:
            losses.append((F.smooth_l1_loss(p.float(), target[:, :1], reduction="none") * quality_weight).mean())
        else:
            losses.append(F.smooth_l1_loss(p.float(), target[:, i:i + 1]))
    return sum(losses)


@torch.no_grad()
def validate(model: torch.nn.Module, samples: list[Sample], norm: Normalization, precision: str = "auto",
             batch_size: int = 8, postprocess: PostprocessConfig | None = None) -> dict:
    """One pass over ``samples`` (never augmented): ``accuracy``, the rectangle-metric accuracy of the best grasp
    per image, and ``quality_auc``, the AUC of the predicted quality at the centres of the trialled grasps that
    held (the positives) vs failed (the explicit negatives) — does the quality rank the trials? (None without
    both kinds of label), with ``positives`` and ``negatives`` counted."""
    if not samples:
        return {"accuracy": float("nan"), "quality_auc": None, "positives": 0, "negatives": 0}
    precision = resolve_precision(precision)[0]
    postprocess = postprocess or PostprocessConfig()
    model.eval()
    correct = 0
    scores, held = [], []
    for i in range(0, len(samples), batch_size):
        chunk = samples[i:i + batch_size]
        x, _, gts, _ = _batch(chunk, norm, None, None)
        with torch.autocast("cpu", dtype=torch.bfloat16, enabled=precision == "bf16"):
            out = model(x.contiguous(memory_format=torch.channels_last) if precision == "bf16" else x)
        maps = torch.cat([t.float() for t in out], dim=1).numpy()
        for m, gt, s in zip(maps, gts, chunk, strict=True):
            found = detect_grasps(m[0], m[1], m[2], m[3], postprocess, max_grasps=1)
            correct += bool(found) and grasp_match(found[0], gt)
            negatives = prepare(s, norm).negatives if s.negatives else []
            for ok, labels in ((True, gt), (False, negatives)):
                for g in labels:
                    u, v = (min(max(int(round(c)), 0), norm.size - 1) for c in g.center)
                    scores.append(float(m[0, v, u]))
                    held.append(ok)
    return {"accuracy": correct / len(samples), "quality_auc": rank_auc(scores, held),
            "positives": int(sum(held)), "negatives": len(held) - int(sum(held))}


def evaluate(model: torch.nn.Module, samples: list[Sample], norm: Normalization, precision: str = "auto",
             batch_size: int = 8, postprocess: PostprocessConfig | None = None) -> float:
    """Rectangle-metric accuracy of the best grasp per image (never augmented)."""
    return validate(model, samples, norm, precision, batch_size, postprocess)["accuracy"]


def _plot(history: list[dict], path: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ep = [h["epoch"] for h in history]
    fig, ax1 = plt.subplots(figsize=(6, 3.5))
    ax1.plot(ep, [h["train_loss"] for h in history], "b-o", label="train loss")
    ax1.set_xlabel("epoch")
    ax1.set_ylabel("train loss", color="b")
    ax2 = ax1.twinx()
    ax2.plot(ep, [h["val_accuracy"] for h in history], "r-s", label="val accuracy")
    if any(h.get("val_quality_auc") is not None for h in history):
        ax2.plot(ep, [np.nan if h.get("val_quality_auc") is None else h["val_quality_auc"] for h in history], "m-d",
                 label="val quality AUC")
    if any("test_accuracy" in h for h in history):
        ax2.plot(ep, [h.get("test_accuracy", float("nan")) for h in history], "g--^", label="test (not used)")
    if len(ax2.lines) > 1:
        ax2.legend(loc="lower right", fontsize=8)
    ax2.set_ylabel("validation accuracy", color="r")
    ax2.set_ylim(0, 1)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def _score(row: dict, select_on: str) -> float:
    """The selection metric of an epoch's row; a missing or NaN value ranks below every real one."""
    value = row.get(SELECT_ON[select_on])
    return -1.0 if value is None or math.isnan(value) else float(value)


def epoch_batches(order: np.ndarray, batch_size: int) -> list[np.ndarray]:
    """``order`` cut into batches of ``batch_size``; an odd last batch of 3 or more leaves its last image out
    (for this epoch only: the order is reshuffled every epoch).

    Why: oneDNN's AVX-512 1×1 backward-weights convolution (``jit_avx512_common_1x1_convolution_bwd_weights_t``
    in fp32, ``jit_bf16_1x1:avx512_core`` for emulated bf16; torch 2.13.0) jumps to a null kernel on
    channels-last tensors with few channels when a mini-batch of 3, 5, 7 ... is split over several threads
    (gdb backtrace in docs/inference.md). Batches of 1, 2, 4, 6 run, so batches are kept even on every CPU —
    the same batches, and so the same run, whatever kernels the CPU takes."""
    batches = [order[i:i + batch_size] for i in range(0, len(order), batch_size)]
    if batches and len(batches[-1]) % 2 and len(batches[-1]) > 1:
        batches[-1] = batches[-1][:-1]
    return batches


def train(cfg: TrainConfig) -> dict:
    """Train (or resume) a run; returns the metrics written to ``out/metrics.json``."""
    if cfg.num_threads:
        torch.set_num_threads(cfg.num_threads)
    torch.manual_seed(cfg.seed)
    dataset = open_dataset(cfg.dataset, cfg.format, cfg.depth)
    train_entries, val_entries = split_entries(dataset.entries, cfg.split, cfg.seed, cfg.test_fraction,
                                               cfg.holdout_families)
    test_entries: list = []
    if cfg.val_from == "train":  # choose the epoch on images of the training side; the test side is only scored
        test_entries = val_entries
        train_entries, val_entries = split_entries(train_entries, "object", cfg.seed, cfg.test_fraction)
    if cfg.max_train_images:
        train_entries = train_entries[: cfg.max_train_images]
    if not train_entries:
        raise RanetError(f"the {cfg.split!r} split of {cfg.dataset!r} left no training images")
    train_samples = [dataset.load(e) for e in train_entries]
    val_samples = [dataset.load(e) for e in val_entries]
    test_samples = [dataset.load(e) for e in test_entries]
    norm = Normalization(input=cfg.input, size=cfg.size)
    model_cfg = RanetConfig(in_channels=INPUTS[cfg.input], base_width=cfg.base_width, hc=cfg.hc, mac=cfg.mac,
                            ca=cfg.ca, arch=cfg.arch)
    model = build_model(model_cfg)
    if cfg.init is not None and not cfg.resume:
        init_weights, init_config = resolve_paths(cfg.init)
        init_cfg, _, _ = read_config(init_config)
        if init_cfg != model_cfg:
            raise RanetError(f"cannot start from {cfg.init!r}: it is a {init_cfg}, not a {model_cfg}")
        load_weights_into(model, load_state(init_weights), init_weights)
    optimizer = torch.optim.Adam(model.parameters(), lr=cfg.lr)
    os.makedirs(cfg.out, exist_ok=True)
    metrics_path = os.path.join(cfg.out, "metrics.json")
    history: list[dict] = []
    if cfg.resume:
        last = os.path.join(cfg.out, "last.safetensors")
        if not (os.path.isfile(last) and os.path.isfile(metrics_path)):
            raise RanetError(f"cannot resume: {cfg.out!r} has no last.safetensors / metrics.json")
        saved_cfg, _, _ = read_config(os.path.join(cfg.out, "last.json"))
        if saved_cfg != model_cfg:
            raise RanetError(f"cannot resume: run {cfg.out!r} was trained with {saved_cfg}, not {model_cfg}")
        load_weights_into(model, load_state(last), last)
        load_optimizer(os.path.join(cfg.out, "optimizer.safetensors"), optimizer)
        with open(metrics_path) as f:
            history = json.load(f)["epochs"]
    model = model.to(memory_format=torch.channels_last)
    aug = Augmentation(enabled=cfg.augment)
    best = max(history, key=lambda h: _score(h, cfg.select_on), default=None)
    precision, why = resolve_precision(cfg.precision)
    if cfg.progress:
        tqdm.write(f"training precision {precision}: {why}")
    info = {"config": asdict(cfg), "train_images": len(train_samples), "val_images": len(val_samples),
            "test_images": len(test_samples), "validation": VAL_FROM[cfg.val_from],
            "precision": precision, "precision_why": why, "provenance": provenance(precision=precision)}
    first = len(history) + 1
    if cfg.patience is not None and best is not None and len(history) - best["epoch"] >= cfg.patience:
        first = cfg.epochs + 1  # a resumed run that had already stopped: its curve has flattened
    for epoch in range(first, cfg.epochs + 1):
        t0 = time.perf_counter()
        rng = np.random.default_rng([cfg.seed, epoch])
        torch.manual_seed(cfg.seed * 1000 + epoch)
        for group in optimizer.param_groups:
            group["lr"] = epoch_lr(cfg, epoch)
        order = rng.permutation(len(train_samples))
        batches = epoch_batches(order, cfg.batch_size)
        model.train()
        total, n = 0.0, 0
        bar = tqdm(batches, desc=f"epoch {epoch}/{cfg.epochs}", disable=not cfg.progress, leave=False)
        for idx in bar:
            x, y, _, qw = _batch([train_samples[i] for i in idx], norm, rng, aug, cfg.negative_weight)
            x = x.contiguous(memory_format=torch.channels_last)
            with torch.autocast("cpu", dtype=torch.bfloat16, enabled=precision == "bf16"):
                pred = model(x)
            loss = grasp_loss(pred, y, qw)
            optimizer.zero_grad(set_to_none=True)
            loss.backward()
            optimizer.step()
            total += loss.item() * len(idx)
            n += len(idx)
            bar.set_postfix(loss=f"{total / n:.4f}")
        val = validate(model, val_samples, norm, precision, cfg.batch_size)
        val_acc = val["accuracy"]
        test_acc = evaluate(model, test_samples, norm, precision, cfg.batch_size) if test_samples else None
        row = {"epoch": epoch, "lr": epoch_lr(cfg, epoch), "train_loss": total / n, "val_accuracy": val_acc,
               "val_quality_auc": val["quality_auc"], "time_s": round(time.perf_counter() - t0, 2)}
        if test_acc is not None:
            row["test_accuracy"] = test_acc  # reported, never used to choose the epoch
        history.append(row)
        if cfg.progress:
            auc = "n/a" if val["quality_auc"] is None else f"{val['quality_auc']:.3f}"
            tqdm.write(f"epoch {epoch}: loss {row['train_loss']:.4f}, val accuracy {val_acc:.3f}, quality AUC {auc} "
                       f"({len(val_samples)} images), {row['time_s']:.1f} s")
        training = {**info, "epoch": epoch, "val_accuracy": val_acc, "val_quality_auc": val["quality_auc"]}
        save_checkpoint(cfg.out, model, norm, training, "last.safetensors", "last.json")
        save_optimizer(os.path.join(cfg.out, "optimizer.safetensors"), optimizer)
        if best is None or _score(row, cfg.select_on) > _score(best, cfg.select_on) \
                or not os.path.isfile(os.path.join(cfg.out, "model.safetensors")):
            best = row
            save_checkpoint(cfg.out, model, norm, training)
        stalled = epoch - best["epoch"]
        stop = cfg.patience is not None and stalled >= cfg.patience and epoch < cfg.epochs
        metrics = {"epochs": history, "best_epoch": best["epoch"], "best_val_accuracy": best["val_accuracy"],
                   "best_val_quality_auc": best.get("val_quality_auc"), "selected_on": cfg.select_on,
                   "stopped_early": stop, "split": cfg.split, "format": cfg.format, **info}
        with open(metrics_path + ".tmp", "w") as f:
            json.dump(metrics, f, indent=2)
        os.replace(metrics_path + ".tmp", metrics_path)
        _plot(history, os.path.join(cfg.out, "training_curve.png"))
        if stop:
            if cfg.progress:
                tqdm.write(f"stopping: validation {cfg.select_on} has not improved for {stalled} epochs "
                           f"(best at epoch {best['epoch']})")
            break
    with open(metrics_path) as f:
        return json.load(f)
