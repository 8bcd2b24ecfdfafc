"""Headless batch evaluation of grasp success rate.

Rounds are seeded ``seed + i`` so any one can be rerun alone with ``pipelines.pick --seed``.
``--seed-blocks K`` runs K blocks of ``--rounds`` consecutive seeds (the field's protocol: 100 rounds x 5 seeds);
the summary pools every round with Wilson 95 % intervals and adds each block and the mean +- std over blocks.
Each finished round is appended to ``OUT/episodes.jsonl`` at once (fsync'd, so a crash loses nothing already written);
``OUT/summary.json`` holds the totals and ``OUT/success.png`` plots the grasp success rate per object shape and
per attempt index.

A round whose worker fails (an exception, or the worker process dying) is retried once; if the retry fails too,
the round is written as an error entry (``"error"``, no attempts), counted under ``errors`` in the summary, and
the batch goes on. ``--resume`` skips the seeds that already have a line in ``OUT/episodes.jsonl``.

Examples::

    python -m pipelines.evaluate --scene single --planner oracle --rounds 100 --workers 2 --out runs/eval_single
    python -m pipelines.evaluate --scene clutter --planner oracle --rounds 20 --seed 1000 --out runs/eval_clutter
    python -m pipelines.evaluate --scene single --rounds 100 --workers 2 --out runs/eval_single --resume
    python -m pipelines.evaluate --scene pile --objects 5 --planner oracle --rounds 100 --seed-blocks 5 \
        --seed 1000000 --workers 2 --out runs/eval_pile_blocks      # 500 rounds, mean +- std over 5 blocks
    python -m pipelines.evaluate --scene single --rounds 5 --log --out runs/eval_logged   # MCAPs in OUT/logs/
    pip install -e '.[cluster]' && python -m pipelines.evaluate --backend ray --workers 8 --out runs/eval_ray
"""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Sequence

from pipelines._cli import ArgumentParser, Progress, add_config_flags, config_kwargs, run_cli
from pipelines.batch import SUMMARY_FILE, EvaluateConfig, evaluate
from pipelines.picking import RoundConfig

DEFAULT_SCENE = "single"


def build_parser() -> argparse.ArgumentParser:
    p = ArgumentParser(prog="python -m pipelines.evaluate", description=__doc__.split("\n")[0])
    add_config_flags(p, RoundConfig, defaults={"scene": DEFAULT_SCENE})
    add_config_flags(p, EvaluateConfig)
    p.set_defaults(out=None)
    return p


def run(cfg: EvaluateConfig) -> dict:
    """Evaluate with a progress bar (stderr, once the inputs are checked) and warnings above it."""
    with Progress("rounds") as bar:
        def on_round(_ep: dict, finished: list[dict]) -> None:
            n = sum(len(e["attempts"]) for e in finished)
            s = sum(e["successes"] for e in finished)
            errs = sum("error" in e for e in finished)
            bar.advance(len(finished), success=f"{s}/{n}", **({"errors": errs} if errs else {}))

        return evaluate(cfg, on_round=on_round, warn=bar.warn, on_start=bar.on_start)


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.out is None:
        parser.error("the following arguments are required: --out")
    cfg = EvaluateConfig(round=RoundConfig(**config_kwargs(args, RoundConfig)), **config_kwargs(args, EvaluateConfig))
    choice = cfg.round.inference_choice()
    if choice is not None:
        print(choice.line())
    s = run(cfg)
    print(summary_line(s, os.path.join(args.out, SUMMARY_FILE)))
    return 0


def _pct(rate: float, ci: Sequence[float]) -> str:
    return f"{100 * rate:.1f}% [{100 * ci[0]:.1f}, {100 * ci[1]:.1f}]"


def summary_line(s: dict, path: str) -> str:
    """The final line: counts, rates with their Wilson 95 % intervals, mean +- std over blocks (K > 1)."""
    errors = f", {s['errors']} errors (seeds {s['error_seeds']})" if s["errors"] else ""
    blocks = ""
    if s.get("seed_blocks", 1) > 1:
        (gm, gs), (dm, ds) = s["block_mean_std"]["grasp_success_rate"], s["block_mean_std"]["declutter_rate"]
        blocks = (f"; mean ± std over {s['seed_blocks']} blocks: grasp success {100 * gm:.1f} ± "
                  f"{100 * gs:.1f}%, declutter {100 * dm:.1f} ± {100 * ds:.1f}%")
    return (f"{s['scene']} / {s['planner']}: {s['successes']}/{s['attempts']} grasps, grasp success "
            f"{_pct(s['grasp_success_rate'], s['grasp_success_ci95'])}, declutter "
            f"{_pct(s['declutter_rate'], s['declutter_ci95'])}{blocks}, {s['rounds']} rounds{errors} "
            f"in {s['wall_s']:.1f}s -> {path}")


if __name__ == "__main__":
    sys.exit(run_cli(main))
