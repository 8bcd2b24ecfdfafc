"""Re-run the RANET paper's comparisons on our simulated benchmark, by rectangle metric *and* closed loop.

Trains every variant of the paper's Table 1 (HC / MAC / CA ablation, GG-CNN-like baseline), RANET with D / RGB /
RGB-D input and the GR-ConvNet-like baseline on the same dataset, split and seed (plus a second training seed
for the full RANET-RGBD row), then scores each run by the rectangle metric on the held-out split (and on an
optional freshly generated dataset), by closed-loop grasp success (``single`` and ``clutter`` scenes, fresh
seeds, planner ``ranet`` with that checkpoint) and by latency (fp32, bf16).

Examples::

    python -m pipelines.compare --dataset data/fam --split family --fresh-dataset data/seen_test \\
        --schedule protocol --seeds 0,1,2 --workers 2 --out docs/results      # the held-out-family protocol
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

import os
from collections.abc import Sequence

from pipelines._cli import ArgumentParser, PipelineError, families_arg, run_cli
from pipelines.study.compare import SCHEDULES, CompareConfig, compare
from pipelines.study.variants import RESULTS_MD, VARIANTS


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
    p.add_argument("--split", default="image", choices=("image", "object", "family"),
                   help="held-out split of --dataset: the training's validation split and the first rectangle "
                        "column (family: train on the seen families, score the held-out ones; default: image)")
    p.add_argument("--holdout-families", type=families_arg, default=(),
                   help="the held-out families of --split family (default: scenes.objects.HELD_OUT_FAMILIES)")
    p.add_argument("--no-shipped", dest="shipped", action="store_false",
                   help="leave out the row of the shipped weights (ranet/weights)")
    p.add_argument("--report-only", action="store_true",
                   help="train and score nothing: tabulate what the run folders already hold")
    p.add_argument("--no-progress", dest="progress", action="store_false")
    args = p.parse_args(argv)
    variants = [v.strip() for v in args.variants.split(",") if v.strip()] if args.variants is not None else None
    try:
        seeds = tuple(int(x) for x in args.seeds.split(",") if x.strip())
    except ValueError:
        raise PipelineError(f"--seeds must be comma-separated integers, got {args.seeds!r}") from None
    cfg = CompareConfig(dataset=args.dataset, out=args.out, schedule=args.schedule, fresh_dataset=args.fresh_dataset,
                        workers=args.workers, variants=variants, seeds=seeds, split=args.split,
                        holdout_families=args.holdout_families, shipped=args.shipped, report_only=args.report_only,
                        progress=args.progress)
    r = compare(cfg)
    c = r["counts"]
    if c.get("missing"):
        print(f"not trained yet (left out of the tables): {', '.join(c['missing'])}")
    print(f"{len(r['runs'])} runs ({len(c['trained'])} trained, {len(c['resumed'])} resumed, "
          f"{len(c['cached_runs'])} reused), {c['scores_computed']} scores computed, {c['scores_cached']} cached, "
          f"{r['schedule']} schedule -> {os.path.join(args.out, RESULTS_MD)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(run_cli(main))
