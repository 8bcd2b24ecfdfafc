"""Train RANET (or a baseline) on a Cornell or Jacquard-layout dataset.

Examples::

    python -m pipelines.train --dataset data/sim --format jacquard --split image --input rgbd \
        --epochs 30 --batch-size 8 --out runs/ranet_rgbd
    python -m pipelines.train --dataset data/cornell --format cornell --split image --no-mac --out runs/no_mac
    python -m pipelines.train --dataset data/sim --arch grconvnet --epochs 5 --out runs/grconvnet
    python -m pipelines.train --dataset data/sim --out runs/ranet_rgbd --epochs 40 --resume
    python -m pipelines.train --dataset data/fam --split family --init ranet/weights --out runs/ranet_fam

Writes ``model.safetensors`` + ``config.json`` (best validation epoch), ``metrics.json``,
``training_curve.png`` and resume state into ``--out``.
"""

from __future__ import annotations

import argparse
import os
from collections.abc import Sequence

from pipelines._cli import ArgumentParser, PipelineError, ensure_writable_dir, families_arg, run_cli
from ranet import INPUT_SIZE
from ranet.data import DEPTH_FILES, FORMATS, INPUTS, SPLITS
from ranet.model import ARCHS
from ranet.train import TrainConfig, train
from scenes.objects import HELD_OUT_FAMILIES

__all__ = ["TrainConfig", "train", "main"]


def build_parser() -> argparse.ArgumentParser:
    p = ArgumentParser(prog="python -m pipelines.train", description=__doc__.split("\n")[0])
    p.add_argument("--dataset", required=True, help="dataset folder")
    p.add_argument("--format", default="jacquard", help=f"one of {', '.join(FORMATS)}")
    p.add_argument("--split", default="image", help=f"one of {', '.join(SPLITS)}")
    p.add_argument("--input", default="rgbd", help=f"one of {', '.join(INPUTS)}")
    p.add_argument("--epochs", type=int, default=10)
    p.add_argument("--batch-size", type=int, default=8)
    p.add_argument("--lr", type=float, default=1e-4)
    p.add_argument("--lr-schedule", default="constant", help="constant or cosine (decays to 0 at the last epoch)")
    p.add_argument("--out", required=True, help="run folder")
    p.add_argument("--arch", default="ranet", help=f"one of {', '.join(ARCHS)}")
    p.add_argument("--base-width", type=int, default=24)
    for name in ("hc", "mac", "ca"):
        p.add_argument(f"--{name}", action=argparse.BooleanOptionalAction, default=True,
                       help=f"{name.upper()} module on/off")
    p.add_argument("--holdout-families", type=families_arg, default=HELD_OUT_FAMILIES,
                   help=f"families on the test side of --split family (default {','.join(HELD_OUT_FAMILIES)})")
    p.add_argument("--init", default=None, help="start from this checkpoint's weights (fine-tuning)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--precision", default="auto", help="auto (bf16 autocast where the CPU has native bf16, else "
                   "fp32), bf16 or fp32")
    p.add_argument("--depth", default="perfect_depth", help=f"Jacquard depth file: {', '.join(DEPTH_FILES)}")
    p.add_argument("--val-from", default="test", help="where the best epoch is chosen: test (the split's test "
                   "side) or train (an object-wise part of the training side, e.g. seen families; the test side "
                   "is then only scored)")
    p.add_argument("--select-on", default="accuracy", help="what chooses the epoch: accuracy (rectangle metric) or "
                   "quality_auc (predicted quality of the trials that held vs failed; needs _negatives.txt)")
    p.add_argument("--patience", type=int, default=None,
                   help="stop once the chosen validation metric has not improved for this many epochs")
    p.add_argument("--negative-weight", type=float, default=4.0,
                   help="quality-loss weight of the explicit negatives (_negatives.txt: failed trials; 1: weighed "
                   "like unlabelled pixels)")
    p.add_argument("--no-augment", dest="augment", action="store_false", help="no training augmentation")
    p.add_argument("--size", type=int, default=INPUT_SIZE, help=f"network input side [px] (default {INPUT_SIZE})")
    p.add_argument("--max-train-images", type=int, default=None)
    p.add_argument("--val-fraction", type=float, default=0.2, dest="test_fraction",
                   help="share of the images (object-wise) held out for validation (default 0.2)")
    p.add_argument("--resume", action="store_true", help="continue the run in --out")
    p.add_argument("--no-progress", dest="progress", action="store_false")
    return p


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    cfg = TrainConfig(**vars(args))  # validates names before anything is written
    if not os.path.isdir(args.dataset):
        raise PipelineError(f"dataset folder {args.dataset!r} does not exist")
    ensure_writable_dir(args.out)
    metrics = train(cfg)
    print(f"best val accuracy {metrics['best_val_accuracy']:.3f} at epoch {metrics['best_epoch']}; "
          f"run in {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(run_cli(main))
