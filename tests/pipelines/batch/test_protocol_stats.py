"""The field's protocol in the batch: Wilson 95 % intervals, stop-reason counts, seed blocks and their resume."""

import json
import math
import statistics

import pytest

from pipelines import batch as ev
from pipelines import evaluate as evaluate_cli
from pipelines.picking import RoundConfig

Z = 1.959964

# Summary keys of the batch before the protocol's figures were added: they keep their values.
OLD_KEYS = ("scene", "planner", "rounds", "errors", "error_seeds", "objects", "attempts", "successes",
            "grasp_success_rate", "declutter_rate", "failure_reasons", "success_per_shape",
            "success_per_attempt_index", "mean_round_wall_s", "mean_round_sim_s", "sim_to_wall",
            "mean_attempt_timings_s", "wall_s", "resumed", "seed", "workers", "backend", "config")
NEW_KEYS = ("blocks", "block_mean_std", "seed_blocks", "rounds_per_block")


def _quadratic_wilson(k: int, n: int, z: float = Z) -> tuple[float, float]:
    """The Wilson bounds as the roots of (p_hat - p)^2 = z^2 p (1 - p) / n: an independent closed form."""
    p_hat, z2 = k / n, z * z
    a, b, c = 1 + z2 / n, -(2 * p_hat + z2 / n), p_hat * p_hat
    disc = math.sqrt(b * b - 4 * a * c)
    return (-b - disc) / (2 * a), (-b + disc) / (2 * a)


@pytest.mark.parametrize("k, n, expected", [
    (0, 10, (0.0, Z * Z / (10 + Z * Z))),  # 0/10: the upper bound is z^2 / (n + z^2) = 0.27753
    (10, 10, (10 / (10 + Z * Z), 1.0)),  # 10/10: the lower bound is n / (n + z^2) = 0.72247
    (97, 100, (0.915481, 0.989745)),
    (5, 10, (0.236593, 0.763407)),
    (0, 0, (0.0, 1.0)),  # no trial: nothing is known
])
def test_wilson_interval_on_known_counts(k, n, expected):
    lo, hi = ev.wilson_interval(k, n)
    assert (lo, hi) == pytest.approx(expected, abs=1e-6)
    if n:
        assert (lo, hi) == pytest.approx(_quadratic_wilson(k, n), abs=1e-12)
        assert lo <= k / n <= hi


def test_wilson_interval_is_monotonic_contains_the_estimate_and_narrows_with_n():
    bounds = [ev.wilson_interval(k, 50) for k in range(51)]
    assert all(a[0] < b[0] and a[1] < b[1] for a, b in zip(bounds[:-1], bounds[1:], strict=True))
    assert all(0.0 <= lo <= k / 50 <= hi <= 1.0 for k, (lo, hi) in enumerate(bounds))
    widths = [hi - lo for lo, hi in (ev.wilson_interval(n // 2, n) for n in (10, 40, 160, 640))]
    assert widths == sorted(widths, reverse=True)
    with pytest.raises(ValueError):
        ev.wilson_interval(11, 10)


def _ep(seed, successes, attempts, objects, stop, **kw) -> dict:
    tries = [{"index": i, "success": i < successes, "reason": "ok" if i < successes else "missed", "shape": "box",
              "timings": {}} for i in range(attempts)]
    return {"seed": seed, "scene": "pile", "planner": "oracle", "objects": objects, "removed": successes,
            "successes": successes, "attempts": tries, "stop_reason": stop, "wall_s": 1.0, "sim_s": 2.0,
            "shapes": ["box"] * objects, **kw}


def test_summary_adds_intervals_and_stop_counts_and_keeps_the_old_keys():
    cfg = ev.EvaluateConfig(out="unused", round=RoundConfig(scene="pile", planner="oracle", seed=0), rounds=4)
    eps = [_ep(0, 5, 5, 5, "table clear"), _ep(1, 3, 5, 5, "2 failures in a row"),
           _ep(2, 2, 2, 5, "no feasible grasp (12 candidates: unreachable 12)"),
           ev.error_entry(RoundConfig(scene="pile", planner="oracle", seed=3), "RuntimeError: x", 2)]
    s = ev.summarize(cfg, eps, 1.0)
    assert (s["attempts"], s["successes"], s["objects"]) == (12, 10, 15)  # the error entry is not counted
    assert s["grasp_success_rate"] == 10 / 12 and s["declutter_rate"] == 10 / 15
    assert s["grasp_success_ci95"] == pytest.approx(list(ev.wilson_interval(10, 12)))
    assert s["declutter_ci95"] == pytest.approx(list(ev.wilson_interval(10, 15)))
    assert s["no_feasible_grasp_stops"] == 1 and s["rounds_cleared"] == 1
    assert s["cleared_rate"] == 1 / 3 and s["cleared_ci95"] == pytest.approx(list(ev.wilson_interval(1, 3)))
    assert all(isinstance(x, float) for k in ("grasp_success_ci95", "declutter_ci95", "cleared_ci95") for x in s[k])
    # one block: no per-block list; mean +- std is the pooled rate +- 0
    assert "blocks" not in s and s["block_mean_std"] == {"grasp_success_rate": [10 / 12, 0.0],
                                                         "declutter_rate": [10 / 15, 0.0]}
    assert all(k in s for k in OLD_KEYS) and s["rounds"] == 4 and s["errors"] == 1 and s["error_seeds"] == [3]
    assert s["failure_reasons"] == {"missed": 2}


def _cfg(out, **kw) -> ev.EvaluateConfig:
    return ev.EvaluateConfig(out=str(out), round=RoundConfig(scene="single", planner="naive", seed=70), **kw)


def _strip_wall(ep: dict) -> dict:
    return dict(ep, wall_s=None, attempts=[dict(a, timings=None) for a in ep["attempts"]])


def test_seed_blocks_pool_like_a_plain_run_and_resume_across_blocks(tmp_path):
    plain = ev.evaluate(_cfg(tmp_path / "plain", rounds=4))  # seeds 70..73
    ev.evaluate(_cfg(tmp_path / "blocks", rounds=2))  # the first block only, as if the run had stopped there
    ran: list[int] = []
    cfg = _cfg(tmp_path / "blocks", rounds=2, seed_blocks=2, resume=True)
    assert cfg.seeds == [70, 71, 72, 73] and cfg.blocks == [[70, 71], [72, 73]]
    s = ev.evaluate(cfg, on_round=lambda ep, _f: ran.append(ep["seed"]))
    assert ran == [72, 73] and s["resumed"] == 2  # the second block only
    lines = (tmp_path / "blocks" / "episodes.jsonl").read_text()
    eps = [json.loads(x) for x in lines.splitlines()]
    plain_eps = [json.loads(x) for x in (tmp_path / "plain" / "episodes.jsonl").read_text().splitlines()]
    assert [_strip_wall(e) for e in eps] == [_strip_wall(e) for e in plain_eps]
    # pooled figures: those of the plain run over the same seeds
    skip = set(ev.WALL_TIME_KEYS) | {"resumed", *NEW_KEYS}
    assert {k: v for k, v in s.items() if k not in skip} == {k: v for k, v in plain.items() if k not in skip}
    # per block: seeds, counts that add up to the pooled ones, rates, and mean +- std (ddof=1) over blocks
    b = s["blocks"]
    assert [x["seeds"] for x in b] == ["70..71", "72..73"] and [x["rounds"] for x in b] == [2, 2]
    assert sum(x["attempts"] for x in b) == s["attempts"] and sum(x["successes"] for x in b) == s["successes"]
    for block, seeds in zip(b, cfg.blocks, strict=True):
        mine = [e for e in eps if e["seed"] in seeds]
        n = sum(len(e["attempts"]) for e in mine)
        assert block["grasp_success_rate"] == (sum(e["successes"] for e in mine) / n if n else 0.0)
        assert block["declutter_rate"] == sum(e["removed"] for e in mine) / sum(e["objects"] for e in mine)
    for key in ("grasp_success_rate", "declutter_rate"):
        rates = [x[key] for x in b]
        assert s["block_mean_std"][key] == pytest.approx([statistics.mean(rates), statistics.stdev(rates)])
    assert s["seed_blocks"] == 2 and s["rounds_per_block"] == 2 and s["rounds"] == 4
    # resuming the finished blocks runs nothing and leaves the file as it is
    again = ev.evaluate(cfg, on_round=lambda ep, _f: ran.append(ep["seed"]))
    assert ran == [72, 73] and again["resumed"] == 4
    assert (tmp_path / "blocks" / "episodes.jsonl").read_text() == lines
    assert {k: v for k, v in again.items() if k not in skip} == {k: v for k, v in s.items() if k not in skip}


@pytest.mark.parametrize("k", [0, -1])
def test_seed_blocks_below_one_is_refused_with_the_value(tmp_path, k):
    with pytest.raises(ev.BatchError, match=rf"--seed-blocks must be an integer >= 1, got {k}"):
        _cfg(tmp_path, rounds=2, seed_blocks=k)


def test_evaluate_cli_takes_seed_blocks_and_prints_intervals_and_block_spread(tmp_path, capsys):
    assert evaluate_cli.build_parser().parse_args(["--out", "x", "--seed-blocks", "5"]).seed_blocks == 5
    assert evaluate_cli.build_parser().parse_args(["--out", "x"]).seed_blocks == 1
    s = {"scene": "pile", "planner": "ranet", "successes": 487, "attempts": 500, "grasp_success_rate": 0.974,
         "grasp_success_ci95": [0.9551, 0.9848], "declutter_rate": 0.95, "declutter_ci95": [0.93, 0.97],
         "seed_blocks": 5, "block_mean_std": {"grasp_success_rate": [0.974, 0.012], "declutter_rate": [0.95, 0.02]},
         "rounds": 500, "errors": 0, "wall_s": 3.0}
    line = evaluate_cli.summary_line(s, "OUT/summary.json")
    assert "grasp success 97.4% [95.5, 98.5]" in line and "declutter 95.0% [93.0, 97.0]" in line
    assert "mean ± std over 5 blocks: grasp success 97.4 ± 1.2%, declutter 95.0 ± 2.0%" in line
    assert "blocks" not in evaluate_cli.summary_line(dict(s, seed_blocks=1), "x")
    rc = evaluate_cli.run_cli(evaluate_cli.main, ["--planner", "oracle", "--rounds", "1", "--seed-blocks", "0",
                                                  "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and "--seed-blocks" in err[0] and not (tmp_path / "out").exists()
