"""Benchmark the grasp trials that label datasets: CPU time and physics steps per trial for each trial physics
(``exact``: every body every step, every trial to its end; ``fast``: sleeping islands and early verdicts) on the
same candidates, and how many verdicts differ from ``exact``'s, next to the trial's own chaos (``exact`` with
every grasp shifted by 10 µm).

Examples::

    python -m pipelines.bench_trials
    python -m pipelines.bench_trials --scenes 24 --seed 7 --json docs/bench_trials.json
"""

from __future__ import annotations

from collections.abc import Sequence

from pipelines._cli import ArgumentParser, Progress, run_cli
from pipelines.common.files import write_json_atomic
from pipelines.dataset.bench import BenchTrialsConfig, bench_trials, format_table

__all__ = ["BenchTrialsConfig", "bench_trials", "main"]


def main(argv: Sequence[str] | None = None) -> int:
    p = ArgumentParser(prog="python -m pipelines.bench_trials", description=__doc__.split("\n")[0])
    p.add_argument("--scenes", type=int, default=12, help="settled scenes whose candidates are trialled (default 12)")
    p.add_argument("--seed", type=int, default=7)
    p.add_argument("--scene-types", default="pile,packed,clutter", help="layouts drawn per scene")
    p.add_argument("--objects", default="1-8", help="objects per scene: N or MIN-MAX (default 1-8)")
    p.add_argument("--families", default="seen", help="object families (default seen)")
    p.add_argument("--shift", type=float, default=1e-5, dest="shift_m",
                   help="the chaos probe's shift of every grasp [m] (default 1e-5)")
    p.add_argument("--json", dest="json_out", default=None, metavar="OUT", help="write the summary here")
    a = p.parse_args(argv)
    cfg = BenchTrialsConfig(scenes=a.scenes, seed=a.seed, scene_types=a.scene_types, objects=a.objects,
                            families=a.families, shift_m=a.shift_m)
    cfg.dataset_config()  # bad --objects, --scene-types or --families: exit 2 before the first scene
    with Progress("scenes", unit="scene") as bar:
        bar.on_start(cfg.scenes, 0)
        summary = bench_trials(cfg, on_scene=bar.advance)
    print(format_table(summary))
    if a.json_out is not None:
        write_json_atomic(a.json_out, summary)
        print(f"wrote {a.json_out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(run_cli(main))
