"""Rounds per second of the Gymnasium environment: one env in this process against an AsyncVectorEnv.

Examples::

    python -m pipelines.bench_env --rounds 40 --json docs/bench_env.json
    python -m pipelines.bench_env --policy ranet --scene pile --objects 3 --rounds 20 --envs 2

Both set-ups play the same rounds (seeds ``seed ... seed + rounds - 1``) with the same policy: ``random``
(uniform grasps over the action space, the round's own random stream) or ``ranet`` (the RANET planner, run in
this process for every sub-environment). Measure on otherwise idle cores: the vector's gain is the cores it finds.
"""

from __future__ import annotations

from collections.abc import Sequence

from pipelines._cli import ArgumentParser, add_config_flags, config_kwargs, run_cli
from pipelines.common.files import write_json_atomic
from pipelines.envs.bench import BenchEnvConfig, bench_env, format_rows

__all__ = ["BenchEnvConfig", "bench_env", "main"]


def main(argv: Sequence[str] | None = None) -> int:
    p = ArgumentParser(prog="python -m pipelines.bench_env", description=__doc__.split("\n")[0])
    add_config_flags(p, BenchEnvConfig)
    cfg = BenchEnvConfig(**config_kwargs(p.parse_args(argv), BenchEnvConfig))
    summary = bench_env(cfg)
    print(format_rows(summary))
    if cfg.json is not None:
        write_json_atomic(cfg.json, summary)
        print(f"wrote {cfg.json}")
    return 0


if __name__ == "__main__":
    raise SystemExit(run_cli(main))
