"""Batch evaluator: resume, fault tolerance, determinism, logs, plot, backends (short oracle rounds)."""

import importlib.util
import json
from dataclasses import replace

import pytest

from pipelines import batch as ev
from pipelines import evaluate as evaluate_cli
from pipelines.picking import RoundConfig
from tests.pipelines.batch import faulty_planner

HAS_RAY = importlib.util.find_spec("ray") is not None


def _cfg(tmp_path, seed=10, rounds=2, planner="oracle", **kw) -> ev.EvaluateConfig:
    return ev.EvaluateConfig(out=str(tmp_path), round=RoundConfig(scene="single", planner=planner, seed=seed),
                             rounds=rounds, **kw)


def _faults(monkeypatch, tmp_path, spec: str) -> str:
    marks = tmp_path / "fault_marks"
    marks.mkdir()
    monkeypatch.setenv(faulty_planner.FAULT_ENV, spec)
    monkeypatch.setenv(faulty_planner.MARKS_ENV, str(marks))
    return faulty_planner.PLANNER


def _lines(tmp_path) -> list[dict]:
    return [json.loads(x) for x in (tmp_path / "episodes.jsonl").read_text().splitlines()]


def _figures(summary: dict) -> dict:
    # provenance names the checkout's state when the summary is written, not a figure of the rounds
    return {k: v for k, v in summary.items() if k not in ev.WALL_TIME_KEYS and k != "provenance"}


def _strip_wall(ep: dict) -> dict:
    ep = dict(ep, wall_s=None)
    ep["attempts"] = [dict(a, timings=None) for a in ep["attempts"]]
    return ep


def test_resume_skips_finished_rounds_and_rewrites_a_partial_last_line(tmp_path):
    ev.evaluate(_cfg(tmp_path, rounds=2))
    path = tmp_path / "episodes.jsonl"
    first, second = path.read_text().splitlines()
    path.write_text(first + "\n" + second[: len(second) // 2])  # a crash in the middle of writing seed 11
    s = ev.evaluate(_cfg(tmp_path, rounds=3, resume=True))
    lines = path.read_text().splitlines()
    assert lines[0] == first  # seed 10 kept verbatim: not run again
    assert [json.loads(x)["seed"] for x in lines] == [10, 11, 12]  # 11 (partial) and 12 ran, appended
    assert s["resumed"] == 1 and s["rounds"] == 3 and s["errors"] == 0
    # resuming a finished batch runs nothing and still summarises every line
    s2 = ev.evaluate(_cfg(tmp_path, rounds=3, resume=True))
    assert path.read_text().splitlines() == lines
    assert s2["resumed"] == 3 and _figures(s2) | {"resumed": 1} == _figures(s)
    # without --resume the file is replaced
    ev.evaluate(_cfg(tmp_path, seed=12, rounds=1))
    assert [e["seed"] for e in _lines(tmp_path)] == [12]


def test_resume_refuses_another_planners_file(tmp_path):
    ev.evaluate(_cfg(tmp_path, seed=12, rounds=1))
    other = ev.EvaluateConfig(out=str(tmp_path), round=RoundConfig(scene="single", planner="naive", seed=12),
                              rounds=1, resume=True)
    with pytest.raises(ev.BatchError, match="same scene and planner"):
        ev.evaluate(other)


def test_crash_and_kill_faults_are_retried_and_every_finished_line_is_kept(tmp_path, monkeypatch):
    # seed 20 crashes on every try -> error entry; seed 21's worker is SIGKILLed once -> retried, succeeds
    planner = _faults(monkeypatch, tmp_path, "crash:20,kill:21:1")
    s = ev.evaluate(_cfg(tmp_path / "out", seed=20, rounds=3, workers=2, planner=planner))
    by_seed = {e["seed"]: e for e in _lines(tmp_path / "out")}
    assert sorted(by_seed) == [20, 21, 22]  # one line per round, nothing lost
    assert by_seed[20]["attempts"] == [] and "injected crash fault" in by_seed[20]["error"]
    assert by_seed[20]["tries"] == ev.MAX_TRIES and "\n" not in by_seed[20]["error"]
    assert "error" not in by_seed[21] and by_seed[21]["attempts"]
    assert "error" not in by_seed[22] and by_seed[22]["attempts"]
    assert s["errors"] == 1 and s["error_seeds"] == [20] and s["rounds"] == 3
    assert s["attempts"] == len(by_seed[21]["attempts"]) + len(by_seed[22]["attempts"])
    # the retried round gives the same result as a clean in-process run of its seed (same planner, no fault)
    monkeypatch.delenv(faulty_planner.FAULT_ENV)
    ev.evaluate(_cfg(tmp_path / "clean", seed=21, rounds=1, planner=planner))
    assert _strip_wall(_lines(tmp_path / "clean")[0]) == _strip_wall(by_seed[21])


def test_crash_in_process_is_retried_once(tmp_path, monkeypatch):
    planner = _faults(monkeypatch, tmp_path, "crash:30:1,kill:31:1")  # kill acts as a crash in this process
    s = ev.evaluate(_cfg(tmp_path / "out", seed=30, rounds=2, workers=1, planner=planner))
    assert [("error" in e, bool(e["attempts"])) for e in _lines(tmp_path / "out")] == [(False, True), (False, True)]
    assert len(list((tmp_path / "fault_marks").iterdir())) == 2  # each fault fired once
    assert s["errors"] == 0


def test_same_seeds_give_identical_figures_and_log_writes_one_mcap_per_round(tmp_path):
    a = ev.evaluate(_cfg(tmp_path / "a", seed=40, rounds=2, log=True))
    b = ev.evaluate(_cfg(tmp_path / "b", seed=40, rounds=2))
    assert _figures(a) == _figures(b)
    assert [_strip_wall(e) for e in _lines(tmp_path / "a")] == [_strip_wall(e) for e in _lines(tmp_path / "b")]
    logs = sorted(p.name for p in (tmp_path / "a" / "logs").iterdir())
    assert logs == ["single_oracle_seed40.mcap", "single_oracle_seed41.mcap"]
    assert all((tmp_path / "a" / "logs" / n).stat().st_size > 0 for n in logs)
    assert not (tmp_path / "b" / "logs").exists()
    png = (tmp_path / "a" / "success.png").read_bytes()
    assert png.startswith(b"\x89PNG\r\n\x1a\n") and len(png) > 1000


def test_summary_is_sorted_by_seed_whatever_the_completion_order(tmp_path):
    cfg = _cfg(tmp_path, seed=0, rounds=2)
    eps = [ev.error_entry(replace(cfg.round, seed=1), "RuntimeError: x", 2),
           {"seed": 0, "scene": "single", "planner": "oracle", "objects": 1, "removed": 0, "successes": 0,
            "wall_s": 1.0, "sim_s": 2.0, "shapes": ["box"], "stop_reason": "x",
            "attempts": [{"index": 0, "success": False, "reason": "missed", "shape": None, "timings": {}},
                         {"index": 1, "success": False, "reason": "slipped", "shape": "box", "timings": {}}]}]
    assert _figures(ev.summarize(cfg, eps, 1.0)) == _figures(ev.summarize(cfg, eps[::-1], 2.0))
    s = ev.summarize(cfg, eps, 1.0)
    assert s["success_per_shape"] == {"box": {"attempts": 2, "successes": 0, "rate": 0.0}}  # missed -> its target
    assert list(s["success_per_attempt_index"]) == ["0", "1"] and s["error_seeds"] == [1]


def test_unknown_shape_bar_when_the_target_is_ambiguous():
    ep = {"shapes": ["box", "cylinder"], "attempts": [{"index": 0, "success": False, "shape": None},
                                                      {"index": 1, "success": True, "shape": "box"},
                                                      {"index": 2, "success": False, "shape": None}]}
    assert ev.attempt_shapes(ep) == ["unknown", "box", "cylinder"]


def test_planner_default_follows_pick():
    from pipelines.pick import DEFAULT_PLANNER

    args = evaluate_cli.build_parser().parse_args(["--out", "x"])
    assert args.planner == DEFAULT_PLANNER and args.backend == "local" and not args.resume and not args.log


def test_ray_backend_without_ray_exits_2_with_one_line(tmp_path, capsys, monkeypatch):
    import importlib.util

    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *a: None if name == "ray" else real(name, *a))
    rc = evaluate_cli.run_cli(evaluate_cli.main, ["--planner", "oracle", "--rounds", "1", "--backend", "ray",
                                                  "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and "pip install -e '.[cluster]'" in err[0]
    assert not (tmp_path / "out").exists()


@pytest.mark.skipif(not HAS_RAY, reason="ray is not installed (pip install -e '.[cluster]')")
def test_ray_backend_gives_the_local_results_and_retries_a_killed_worker(tmp_path, monkeypatch):
    planner = _faults(monkeypatch, tmp_path, "kill:51:1")  # seed 51's Ray worker is SIGKILLed on its first try
    monkeypatch.setenv(faulty_planner.KILL_ENV, "1")  # a Ray worker has no multiprocessing parent
    ev.evaluate(_cfg(tmp_path / "ray", seed=50, rounds=2, workers=2, backend="ray", planner=planner))
    monkeypatch.delenv(faulty_planner.FAULT_ENV)
    ev.evaluate(_cfg(tmp_path / "local", seed=50, rounds=2, planner=planner))
    local = sorted((_strip_wall(e) for e in _lines(tmp_path / "local")), key=lambda e: e["seed"])
    ray = sorted((_strip_wall(e) for e in _lines(tmp_path / "ray")), key=lambda e: e["seed"])
    assert local == ray and all("error" not in e for e in ray)
    assert len(list((tmp_path / "fault_marks").iterdir())) == 1  # the kill fired once, the retry succeeded


def test_kill_storm_loses_no_round_and_changes_no_figure(tmp_path):
    """Workers SIGKILLed every ~3 s while 8 rounds run on 2 workers: each seed once, the clean run's summary."""
    from pipelines.fuzzing.storm import StormConfig, kill_storm

    r = kill_storm(StormConfig(out=str(tmp_path), rounds=8, interval_s=3.0, seed=310000))
    assert r["kills"] >= 1 and r["exit_code"] == 0
    assert r["lost"] == [] and r["duplicated"] == [] and r["summary_equal"], r
