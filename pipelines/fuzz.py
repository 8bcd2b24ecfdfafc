"""Fuzz the entry points with mutated real inputs; every outcome must be a success, a warning with a partial
result or a one-line user error (exit 2): never a traceback, a hang or a half-written file.

Examples::

    python -m pipelines.fuzz --kind all --cases 1000 --seed 0 --json docs/fuzz.json --workers 2
    python -m pipelines.fuzz --kind mcap --cases 50 --seed 3 --json /tmp/mcap.json --keep-failures /tmp/fails
    python -m pipelines.fuzz --kind checkpoint --seed 0 --case 17      # rerun one case, print its stderr

Kinds: ``mcap`` (replay --summary/--verify/--video of a mutated log), ``checkpoint`` (detect with a mutated
model.safetensors or config.json), ``mesh`` (pick --objects-dir with a mutated OBJ/STL), ``dataset`` (detect
--dataset with a mutated Jacquard/Cornell file), ``args`` (mutated command lines of the entry points). Case I
of a kind under --seed S is always the same mutation of the same seed inputs (``--seeds DIR`` keeps them).
Exit code 1 if any case failed.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from tqdm import tqdm

from pipelines._cli import ArgumentParser, run_cli
from pipelines.fuzzing import DEFAULT_TIME_LIMIT_S, FAILURES, KINDS, OUTCOMES, CaseResult, FuzzError, run_campaign

_SHORT = {"success": "ok", "warning": "warn", "mismatch": "mism", "user_error": "usr", "traceback": "TB",
          "noisy_error": "NOISY", "bad_exit": "EXIT", "crash": "CRASH", "hang": "HANG", "half_written": "HALF"}


def build_parser() -> argparse.ArgumentParser:
    p = ArgumentParser(prog="python -m pipelines.fuzz", description=__doc__.split("\n")[0])
    p.add_argument("--kind", default="all", help=f"one of {', '.join(KINDS)}, all (or a comma-separated list)")
    p.add_argument("--cases", type=int, default=100, help="cases per kind (default 100)")
    p.add_argument("--seed", type=int, default=0, help="campaign seed (default 0)")
    p.add_argument("--case", type=int, default=None, help="run only this case index (reproduce one)")
    p.add_argument("--json", default=None, metavar="OUT.json", help="write the report here")
    p.add_argument("--keep-failures", default=None, metavar="DIR", help="copy each failing case's folder here")
    p.add_argument("--workers", type=int, default=1, help="cases run at the same time (default 1)")
    p.add_argument("--time-limit", type=float, default=DEFAULT_TIME_LIMIT_S,
                   help=f"seconds a case may run before it counts as a hang (default {DEFAULT_TIME_LIMIT_S:g})")
    p.add_argument("--seeds", default=None, metavar="DIR", help="folder of the seed inputs (written once, reused)")
    p.add_argument("--work", default=None, metavar="DIR", help="scratch folder (default: a temporary one)")
    p.add_argument("--no-progress", dest="progress", action="store_false")
    return p


def kinds_of(text: str) -> list[str]:
    names = [k.strip() for k in text.split(",") if k.strip()]
    if names == ["all"]:
        return list(KINDS)
    for k in names or [text]:
        if k not in KINDS:
            raise FuzzError(f"unknown fuzz kind {k!r}; valid kinds: {', '.join(KINDS)}, all")
    return names


def table(report: dict) -> list[str]:
    """The outcome table: one row per kind, a column per outcome, then the failures and the time."""
    cols = ["kind", "cases", *OUTCOMES, "wall s"]
    rows = [[k, v["cases"], *(v["outcomes"][o] for o in OUTCOMES), v["wall_s"]] for k, v in report["kinds"].items()]
    rows.append(["all", sum(r[1] for r in rows), *(report["totals"][o] for o in OUTCOMES), report["wall_s"]])
    out = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    out += ["| " + " | ".join(str(c) for c in r) + " |" for r in rows]
    return out


def main(argv: Sequence[str] | None = None) -> int:
    a = build_parser().parse_args(argv)
    kinds = kinds_of(a.kind)
    total = len(kinds) * (1 if a.case is not None else max(a.cases, 0))
    tqdm.monitor_interval = 0  # no monitor thread: the cases are forked from this process
    bars: list[tqdm] = []  # made at the first result: a bad request is one error line, without a bar
    failed: dict[str, int] = {}

    def on_result(res: CaseResult, done: int, _total: int) -> None:
        if not bars:
            bars.append(tqdm(total=total, desc="fuzz", unit="case", file=sys.stderr,
                             disable=not a.progress or a.case is not None))
        bar = bars[0]
        if res.failed:
            failed[res.outcome] = failed.get(res.outcome, 0) + 1
            c = res.case
            tqdm.write(f"{_SHORT[res.outcome]} {c.kind}#{c.index} {c.module} ({c.mutation[:90]}): "
                       f"{(res.stderr.strip().splitlines() or [''])[-1][:160]}", file=sys.stderr)
        if a.case is not None:
            print(f"{res.case.kind}#{res.case.index}: {res.outcome} (exit {res.rc}, {res.wall_s:.2f}s)\n"
                  f"  {res.case.module} {' '.join(res.case.argv)}\n  mutation: {res.case.mutation}")
            print("".join(f"  | {ln}\n" for ln in res.stderr.splitlines()), end="")
        bar.set_postfix(failed=sum(failed.values()))
        bar.update(1)

    try:
        report = run_campaign(kinds, a.cases, a.seed, run_cli, work=a.work, seeds_dir=a.seeds, workers=a.workers,
                              time_limit_s=a.time_limit, keep_failures=a.keep_failures, only_case=a.case,
                              on_result=on_result, json_path=a.json)
    finally:
        for bar in bars:
            bar.close()
    if a.case is None:
        print("\n".join(table(report)))
        print(f"{report['failed']} failing case(s) ({', '.join(FAILURES)}) of "
              f"{sum(k['cases'] for k in report['kinds'].values())} in {report['wall_s']:.0f} s "
              f"({report['cases_per_s']} cases/s)" + (f" -> {a.json}" if a.json else ""))
    return 1 if report["failed"] else 0


if __name__ == "__main__":
    sys.exit(run_cli(main))
