"""Rectangle-metric scoring of a checkpoint on a dataset, and the paper's Fig. 8-like drawing of one image."""

from __future__ import annotations

import os
import time
from dataclasses import dataclass

import numpy as np

from pipelines.common.files import ensure_writable_dir, relative_path, require_file, write_json_atomic
from pipelines.study.errors import StudyError
from ranet.checkpoint import checkpoint_sha256
from ranet.critic import Critic, check_critic, critic_sha256, rerank
from ranet.data import DEPTH_FILES, FORMATS, SPLITS, open_dataset, read_depth, read_rgb, split_entries
from ranet.detector import PRECISIONS, GraspDetector
from ranet.grasp import grasp_match
from ranet.provenance import provenance
from ranet.ranking import rank_auc
from ranet.runtimes import check_runtime


@dataclass
class DetectConfig:
    checkpoint: str | None = None  # run folder or .safetensors (None: the shipped default)
    dataset: str | None = None  # score a dataset ...
    format: str = "jacquard"
    split: str = "image"
    depth: str = "perfect_depth"
    seed: int = 0  # split seed (the training run's)
    test_fraction: float = 0.2
    holdout_families: tuple[str, ...] = ()  # the test side of the family split
    json: str | None = None  # ... writing the scores here
    rgb: str | None = None  # or draw one image ...
    depth_image: str | None = None
    out: str | None = None  # ... into this PNG
    precision: str = "auto"  # bf16 only where the CPU has native bf16 (ranet.cpu)
    max_grasps: int = 3
    runtime: str | None = None  # inference runtime (ranet.runtimes.RUNTIMES; default ranet.runtimes.choose_runtime)
    critic: str | None = None  # the best grasp is the critic's choice among the network's peaks at 12 angles each
    critic_peaks: int = 8  # network peaks the critic chooses among

    def __post_init__(self) -> None:
        for name, value, valid in (("format", self.format, FORMATS), ("split", self.split, SPLITS),
                                   ("precision", self.precision, PRECISIONS), ("depth", self.depth, DEPTH_FILES)):
            if value not in valid:
                raise StudyError(f"unknown {name} {value!r}; choose one of {', '.join(valid)}")
        if self.runtime is not None:
            check_runtime(self.runtime)
        if self.critic is not None:
            check_critic(self.critic)  # a missing critic is named before any image is scored
        if (self.dataset is None) == (self.rgb is None and self.depth_image is None):
            raise StudyError("give either --dataset DIR (with --json) or --rgb/--depth (with --out)")


def score(cfg: DetectConfig) -> dict:
    """Rectangle-metric accuracy of the best grasp on the chosen split; writes ``cfg.json`` if given."""
    if not os.path.isdir(cfg.dataset):
        raise StudyError(f"dataset folder {cfg.dataset!r} does not exist")
    detector = GraspDetector(cfg.checkpoint, precision=cfg.precision, runtime=cfg.runtime)
    critic = Critic(cfg.critic) if cfg.critic is not None else None
    ds = open_dataset(cfg.dataset, cfg.format, cfg.depth)
    _, test = split_entries(ds.entries, cfg.split, cfg.seed, cfg.test_fraction, cfg.holdout_families)
    correct, t0, per_image = 0, time.perf_counter(), []
    kinds = dict.fromkeys(TOP_LABELS, 0)  # what each image's best grasp matches (top_label)
    scores, held = [], []  # the network's quality at each trialled grasp's centre, and whether it held
    critic_scores = []  # the critic's P(success) of each trialled grasp
    for e in test:
        s = ds.load(e)
        maps = detector.predict_maps(s.rgb, s.depth)
        if critic is None:
            found = detector.grasps_in_image(maps, max_grasps=1)
        else:
            found = rerank(critic, s.depth, detector.grasps_in_image(maps, max_grasps=cfg.critic_peaks),
                           rgb=s.rgb)
        kind = top_label(found[0] if found else None, s.grasps, s.negatives)
        ok = kind == "held"
        correct += ok
        kinds[kind] += 1
        per_image.append({"name": s.name, "correct": ok, "families": list(e.families), "top_label": kind,
                          "top": None if not found else [round(float(v), 3) for v in (*found[0].center, found[0].angle,
                                                                                     found[0].width_px,
                                                                                     found[0].quality)]})
        for label, grasps in ((True, s.grasps), (False, s.negatives)):
            for g in grasps:
                scores.append(_quality_at(maps, g.center))
                held.append(label)
            if critic is not None and grasps:
                critic_scores += critic.score(s.depth, [(*g.center, g.angle, g.width_px) for g in grasps],
                                              s.rgb).tolist()
    n_pos = int(sum(held))
    extra = {} if critic is None else {"critic": relative_path(cfg.critic), "critic_sha256": critic_sha256(cfg.critic),
                                       "critic_auc": rank_auc(critic_scores, held), "critic_peaks": cfg.critic_peaks}
    result = {"images": len(test), "correct": correct, "accuracy": correct / len(test) if test else float("nan"),
              # the wrong ones: on a trial that failed, or where no trial was made (a metric of sparse labels)
              "wrong_on_failed_trial": kinds["failed trial"], "wrong_unlabelled": kinds["no trial"],
              # does the quality rank the trials? (datasets with _negatives.txt; None without both outcomes)
              "quality_auc": rank_auc(scores, held), "positives": n_pos, "negatives": len(held) - n_pos, **extra,
              "split": cfg.split, **({"holdout_families": list(cfg.holdout_families)} if cfg.split == "family"
                                     else {}), "format": cfg.format, "dataset": relative_path(cfg.dataset),
              "depth": cfg.depth, "precision": detector.precision,
              "runtime": detector.runtime.name, "checkpoint": detector_path(cfg.checkpoint),
              "seconds": round(time.perf_counter() - t0, 2), "per_image": per_image,
              "provenance": provenance(detector.runtime.name, detector.precision),
              "checkpoint_sha256": checkpoint_sha256(cfg.checkpoint)}
    if cfg.json:
        ensure_writable_dir(os.path.dirname(os.path.abspath(cfg.json)))
        write_json_atomic(cfg.json, result)
    return result


TOP_LABELS = ("held", "failed trial", "no trial", "no grasp")
"""What an image's best grasp matches (:func:`top_label`)."""


def top_label(top, positives, negatives) -> str:
    """``held``: ``top`` matches a grasp whose trial held (the rectangle metric's correct); ``failed trial``: no such
    grasp but one whose trial failed; ``no trial``: neither, so the labels cannot say whether it would hold;
    ``no grasp``: ``top`` is None."""
    if top is None:
        return "no grasp"
    if grasp_match(top, positives):
        return "held"
    return "failed trial" if negatives and grasp_match(top, negatives) else "no trial"


def _quality_at(maps, center) -> float:
    """The filtered quality map (what the planner ranks by) at an original-image pixel."""
    q = maps.filtered.quality
    u, v, _ = maps.transform @ np.array([center[0], center[1], 1.0])
    return float(q[min(max(int(round(v)), 0), q.shape[0] - 1), min(max(int(round(u)), 0), q.shape[1] - 1)])


def detector_path(path: str | None) -> str:
    from ranet.checkpoint import DEFAULT_CHECKPOINT

    return relative_path(path) if path else relative_path(DEFAULT_CHECKPOINT)


def draw(cfg: DetectConfig) -> str:
    """A figure like the paper's Fig. 8: input, quality, angle and width maps, best grasps drawn."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    if not cfg.out:
        raise StudyError("--rgb/--depth need --out FIG.png")
    detector = GraspDetector(cfg.checkpoint, precision=cfg.precision, runtime=cfg.runtime)
    rgb = read_rgb(require_file(cfg.rgb, "rgb image")) if cfg.rgb else None
    depth = read_depth(require_file(cfg.depth_image, "depth image")) if cfg.depth_image else None
    if rgb is None and detector.normalization.input != "d":
        raise StudyError(f"this checkpoint takes {detector.normalization.input!r} input: give --rgb")
    if depth is None and detector.normalization.input != "rgb":
        raise StudyError(f"this checkpoint takes {detector.normalization.input!r} input: give --depth")
    maps = detector.predict_maps(rgb, depth)
    grasps = detector.grasps_in_image(maps, cfg.max_grasps)
    shown = rgb if rgb is not None else depth
    fig, axes = plt.subplots(1, 4, figsize=(16, 4.2))
    axes[0].imshow(shown, cmap=None if rgb is not None else "gray")
    for i, g in enumerate(grasps):
        r = np.vstack([g.rectangle(), g.rectangle()[:1]])
        axes[0].plot(r[:2, 0], r[:2, 1], "r-" if i == 0 else "y-", lw=2)  # opening edge
        axes[0].plot(r[1:, 0], r[1:, 1], "g-" if i == 0 else "y--", lw=1.5)
    axes[0].set_title(f"best grasps (q = {grasps[0].quality:.2f})" if grasps else "no grasp found")
    for ax, (title, img, cmap, lim) in zip(axes[1:], [
            ("quality", maps.filtered.quality, "jet", (0, 1)),
            ("angle [rad]", maps.filtered.angle, "hsv", (-np.pi / 2, np.pi / 2)),
            ("width [px, network input]", maps.filtered.width_px, "jet", (0, None))], strict=False):
        im = ax.imshow(img, cmap=cmap, vmin=lim[0], vmax=lim[1])
        ax.set_title(title)
        fig.colorbar(im, ax=ax, fraction=0.046)
    for ax in axes:
        ax.axis("off")
    fig.tight_layout()
    ensure_writable_dir(os.path.dirname(os.path.abspath(cfg.out)))
    fig.savefig(cfg.out, dpi=90)
    plt.close(fig)
    return cfg.out


def detect(cfg: DetectConfig) -> dict | str:
    """Dispatch: :func:`score` for ``--dataset``, :func:`draw` for ``--rgb/--depth``."""
    return score(cfg) if cfg.dataset is not None else draw(cfg)
