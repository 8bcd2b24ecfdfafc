"""How well the network's quality ranks the grasps the loop executed: AUC and reliability diagram per family.

Examples::

    python -m pipelines.calibration docs/honest/runs/pile_heldout_ranet_observed --png reliability.png
    python -m pipelines.calibration runs/eval/episodes.jsonl --json calibration.json
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from pipelines._cli import ArgumentParser, run_cli
from pipelines.batch.calibration import calibration, executed, plot_reliability, read_episodes, stop_threshold
from pipelines.batch.errors import BatchError
from pipelines.common.files import relative_path, write_json_atomic
from ranet.provenance import provenance


def build_parser() -> argparse.ArgumentParser:
    p = ArgumentParser(prog="python -m pipelines.calibration", description=__doc__.split("\n")[0])
    p.add_argument("episodes", help="an evaluate output folder or its episodes.jsonl")
    p.add_argument("--png", default=None, help="write the reliability diagram here")
    p.add_argument("--json", default=None, help="write the figures here")
    p.add_argument("--stop-rate", type=float, default=None,
                   help="also print the calibrated stop rule's quality: below it the executed grasps held less than "
                   "this often (isotonic fit); pass it to pick/evaluate as --stop-below")
    return p


def _f(x) -> str:
    return "–" if x is None else f"{x:.3f}"


def main(argv: Sequence[str] | None = None) -> int:
    a = build_parser().parse_args(argv)
    if a.stop_rate is not None and not 0 < a.stop_rate < 1:
        raise BatchError(f"--stop-rate must be in (0, 1), got {a.stop_rate}")
    episodes = read_episodes(a.episodes)
    cal = calibration(episodes)
    print(f"{'family':<14} {'attempts':>8} {'success':>8} {'AUC':>6} {'median q ok':>12} {'median q fail':>13}")
    for name, b in [("all", cal["all"]), *cal["per_family"].items()]:
        rate = b["successes"] / b["attempts"] if b["attempts"] else 0.0
        print(f"{name:<14} {b['attempts']:>8} {rate:>8.1%} {_f(b['auc']):>6} {_f(b['median_quality_success']):>12} "
              f"{_f(b['median_quality_failure']):>13}")
    if a.stop_rate is not None:
        rows = executed(episodes)
        q = stop_threshold([r[0] for r in rows], [r[1] for r in rows], a.stop_rate)
        cal["stop_rule"] = {"rate": a.stop_rate, "stop_below": q}
        print(f"stop rule: grasps below quality {_f(q)} held less than {a.stop_rate:.0%} of the time"
              if q is not None else f"stop rule: every quality bin held at least {a.stop_rate:.0%}: nothing to stop")
    if a.png:
        print(f"reliability diagram: {plot_reliability(cal, a.png, a.episodes)}")
    if a.json:
        out = {"episodes": relative_path(a.episodes), **cal, "provenance": provenance()}
        print(f"figures: {write_json_atomic(a.json, out)}")
    return 0


if __name__ == "__main__":
    sys.exit(run_cli(main))
