"""Latency, parameters and FLOPs of RANET and the two baselines at 224², batch 1, on this machine.

Examples::

    python -m pipelines.bench_detector
    python -m pipelines.bench_detector --json docs/bench_detector.json --runs 100

For each configuration: median latency of the network forward pass over ``--runs`` runs after warm-up, fp32
and bf16 channels-last (BN folded, ``torch.inference_mode``) side by side in the same process, and for
RANET-RGBD whether the best grasp (post-processed) is identical in both precisions on random-weight input.
"""

from __future__ import annotations

from collections.abc import Sequence

from pipelines._cli import ArgumentParser, run_cli
from pipelines.study.bench_detector import BenchConfig, bench, format_rows
from ranet import INPUT_SIZE

__all__ = ["BenchConfig", "bench", "main"]


def main(argv: Sequence[str] | None = None) -> int:
    p = ArgumentParser(prog="python -m pipelines.bench_detector", description=__doc__.split("\n")[0])
    p.add_argument("--json", default=None, help="write the figures here")
    p.add_argument("--runs", type=int, default=50)
    p.add_argument("--warmup", type=int, default=10)
    p.add_argument("--size", type=int, default=INPUT_SIZE)
    p.add_argument("--base-width", type=int, default=24)
    p.add_argument("--threads", type=int, default=None)
    p.add_argument("--no-ablations", dest="ablations", action="store_false")
    print(format_rows(bench(BenchConfig(**vars(p.parse_args(argv))))))
    return 0


if __name__ == "__main__":
    raise SystemExit(run_cli(main))
