"""Benchmark suite: the grasp stack's speed on this machine, side by side, against the CPU's physical limit.

Measures, in one run: RANET-RGBD and the two baselines (fp32 and bf16 channels-last, median and p90 latency),
the agreement of bf16's best grasp with fp32's on rendered scenes, FLOPs of one forward pass against a bf16
matmul peak measured in the same run, IK and trajectory planning time, simulation steps per second, one clutter
round's wall time, and the batch evaluator's speed-up with 2 workers over 1. Every installed inference runtime
(torch fp32 / bf16, onnxruntime, OpenVINO fp32 / bf16: ``pip install -e '.[runtimes]'``) is timed side by side and
its best grasp compared with torch fp32's on the same rendered scenes.

Examples::

    python -m pipelines.bench --json docs/bench.json
    python -m pipelines.bench --json /tmp/bench.json --quick
"""

from __future__ import annotations

import sys
from collections.abc import Sequence

from pipelines._cli import ArgumentParser, run_cli
from pipelines.study.bench_suite import BenchSuiteConfig, bench_suite, format_table


def build_parser() -> ArgumentParser:
    p = ArgumentParser(prog="python -m pipelines.bench", description=__doc__.split("\n")[0])
    p.add_argument("--json", default=None, help="write the figures here")
    p.add_argument("--quick", action="store_true", help="fewer runs (smoke test, not the reported figures)")
    p.add_argument("--checkpoint", default=None, help="RANET checkpoint (default: the shipped one)")
    return p


def main(argv: Sequence[str] | None = None) -> int:
    a = build_parser().parse_args(argv)
    res = bench_suite(BenchSuiteConfig(json=a.json, quick=a.quick, checkpoint=a.checkpoint), log=print)
    print(format_table(res))
    return 0


if __name__ == "__main__":
    sys.exit(run_cli(main))
