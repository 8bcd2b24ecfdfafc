"""Kill storm: evaluate while its workers are SIGKILLed at random, then compare with a clean run of the same seeds
(no round lost or counted twice, the same summary figures). Exit code 1 if they differ.

Examples::

    python -m pipelines.kill_storm --out runs/storm --rounds 200 --interval 3
    python -m pipelines.kill_storm --out /tmp/storm --rounds 20 --interval 1 --scene clutter
"""

from __future__ import annotations

import sys
from collections.abc import Sequence

from pipelines._cli import ArgumentParser, run_cli
from pipelines.fuzzing.storm import StormConfig, kill_storm


def build_parser() -> ArgumentParser:
    p = ArgumentParser(prog="python -m pipelines.kill_storm", description=__doc__.split("\n")[0])
    p.add_argument("--out", required=True, help="folder for the two evaluations and storm.json")
    p.add_argument("--rounds", type=int, default=200)
    p.add_argument("--scene", default="single")
    p.add_argument("--planner", default="oracle")
    p.add_argument("--seed", type=int, default=300000, help="first round seed")
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--interval", dest="interval_s", type=float, default=3.0, help="mean seconds between kills")
    p.add_argument("--storm-seed", type=int, default=0, help="which worker is killed when")
    return p


def main(argv: Sequence[str] | None = None) -> int:
    a = build_parser().parse_args(argv)
    r = kill_storm(StormConfig(**vars(a)), log=print)
    print(f"{r['kills']} kills, {r['episodes']} episodes, lost {len(r['lost'])}, duplicated {len(r['duplicated'])}, "
          f"{r['retries']} rounds retried, summary {'equal' if r['summary_equal'] else 'DIFFERENT'} "
          f"-> {a.out}/storm.json")
    return 0 if r["ok"] else 1


if __name__ == "__main__":
    sys.exit(run_cli(main))
