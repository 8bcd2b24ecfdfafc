"""Train the grasp critic (:mod:`ranet.critic`) on the trial outcomes of Jacquard-layout datasets, or score one.

Examples::

    python -m pipelines.train_critic --dataset data/engine3 --out runs/critic --test data/fam/held_out
    python -m pipelines.train_critic --score runs/critic --dataset data/fam/held_out

Training writes ``critic.safetensors`` + ``critic.json`` (the epoch of the best object-wise validation AUC),
``metrics.json`` and ``training_curve.png`` into ``--out``; ``--test`` datasets are scored with the kept epoch,
never used to choose it. Use the critic in the loop with ``pick/evaluate --critic runs/critic``.
"""

from __future__ import annotations

import json
import os
from collections.abc import Sequence

from pipelines._cli import ArgumentParser, PipelineError, ensure_writable_dir, run_cli
from ranet.critic_train import SELECT_BY, CriticTrainConfig, score_datasets, train_critic
from ranet.data import DEPTH_FILES


def build_parser() -> ArgumentParser:
    p = ArgumentParser(prog="python -m pipelines.train_critic", description=__doc__.split("\n")[0])
    p.add_argument("--dataset", action="append", required=True,
                   help="Jacquard-layout dataset folder with _negatives.txt (repeat for several)")
    p.add_argument("--out", default=None, help="run folder (training)")
    p.add_argument("--score", default=None, metavar="CRITIC",
                   help="score this critic on --dataset instead of training one")
    p.add_argument("--test", action="append", default=[], help="dataset scored after training (repeatable)")
    p.add_argument("--epochs", type=int, default=10)
    p.add_argument("--batch-size", type=int, default=256)
    p.add_argument("--lr", type=float, default=2e-3, help="peak learning rate (one-cycle schedule)")
    p.add_argument("--val-fraction", type=float, default=0.1, help="object-wise validation share (default 0.1)")
    p.add_argument("--patience", type=int, default=3, help="stop after this many epochs without a better AUC")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--depth", default="perfect_depth", help=f"Jacquard depth file: {', '.join(DEPTH_FILES)}")
    p.add_argument("--threads", type=int, default=None, help="torch threads (default: torch's)")
    p.add_argument("--init", default=None, metavar="CRITIC", help="start from this critic's weights (fine-tuning)")
    p.add_argument("--rgb", action="store_true",
                   help="a critic that also reads the colour image around the grasp (the edges between objects); with "
                   "--init of a depth-only critic, that one gains the colour inputs (their weights zero at the start)")
    p.add_argument("--context-px", type=float, default=0.0, metavar="PX",
                   help="a critic that also reads the depth over a window this many image px wide around the grasp "
                   "(the whole of a long object; 0, the default: none); with --init of a critic without it, that one "
                   "gains the channel (its weights zero at the start)")
    p.add_argument("--select", default="val_auc", choices=SELECT_BY,
                   help="the validation AUC that chooses the epoch: val_auc (held vs failed, the default) or "
                   "val_auc_retried (the grasps with moved re-tries, make_dataset --repeats, by whether every trial "
                   "held)")
    return p


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    if args.depth not in DEPTH_FILES:
        raise PipelineError(f"unknown --depth {args.depth!r}; valid: {', '.join(DEPTH_FILES)}")
    for d in args.dataset + args.test:
        if not os.path.isdir(d):
            raise PipelineError(f"dataset folder {d!r} does not exist")
    if args.score is not None:
        print(json.dumps(score_datasets(args.score, args.dataset, args.depth), indent=2))
        return 0
    if args.out is None:
        raise PipelineError("--out is needed to train (or --score CRITIC to score one)")
    ensure_writable_dir(args.out)
    cfg = CriticTrainConfig(args.dataset, args.out, args.epochs, args.batch_size, args.lr,
                            val_fraction=args.val_fraction, patience=args.patience, seed=args.seed, depth=args.depth,
                            threads=args.threads, init=args.init, test=args.test, rgb=args.rgb,
                            context_px=args.context_px, select=args.select)
    metrics = train_critic(cfg, progress=lambda m: print(m, flush=True))
    print(f"best validation AUC {metrics['best_val_auc']:.3f} at epoch {metrics['best_epoch']}; run in {args.out}")
    if args.test:
        test = metrics["test"]
        print(f"test AUC {test['auc']:.3f} on {test['grasps']} grasps ({test['held']} held) of {', '.join(args.test)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(run_cli(main))
