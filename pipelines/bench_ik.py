"""Benchmark the arm's IK on random top-down grasp poses inside the workspace.

Poses: x in [0.35, 0.65] m, y in [-0.15, 0.15] m, z in [0.02, 0.30] m, yaw uniform in [-pi, pi); every solve
starts from the ready pose (as the first IK of a pick attempt does). Reports how many are reachable, the
largest position/orientation errors over the reachable ones and the median / p90 solve time.

Examples::

    python -m pipelines.bench_ik
    python -m pipelines.bench_ik --n 500 --seed 3 --json runs/bench_ik.json
"""

from __future__ import annotations

from collections.abc import Sequence

from pipelines._cli import ArgumentParser, PipelineError, run_cli
from pipelines.common.files import write_json_atomic
from pipelines.study.bench_ik import WORKSPACE_HIGH, WORKSPACE_LOW, BenchIKConfig, bench_ik, format_table

__all__ = ["WORKSPACE_HIGH", "WORKSPACE_LOW", "BenchIKConfig", "PipelineError", "bench_ik", "main"]


def main(argv: Sequence[str] | None = None) -> int:
    parser = ArgumentParser(prog="python -m pipelines.bench_ik", description=__doc__.split("\n")[0])
    parser.add_argument("--n", type=int, default=200, help="number of random poses (default 200)")
    parser.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    parser.add_argument("--json", dest="json_out", default=None, metavar="OUT", help="write the summary here")
    parser.add_argument("--table-z", type=float, default=0.0, help="table height [m] (default 0)")
    args = parser.parse_args(argv)
    cfg = BenchIKConfig(n=args.n, seed=args.seed, json_out=args.json_out, table_z=args.table_z)
    summary = bench_ik(cfg)
    print(format_table(summary))
    if cfg.json_out is not None:
        write_json_atomic(cfg.json_out, summary)
        print(f"wrote {cfg.json_out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(run_cli(main))
