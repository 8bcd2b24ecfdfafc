"""Quality calibration from executed attempts (issue 25): AUC, reliability, per family, the CLI."""

import json

import numpy as np
import pytest

from pipelines._cli import run_cli
from pipelines.batch.calibration import auc, calibration, reliability
from pipelines.calibration import main


def _episodes(rows):
    return [{"seed": i, "attempts": [{"success": s, "shape": f, "grasp": {"quality": q}}]}
            for i, (q, s, f) in enumerate(rows)]


def test_auc_is_the_probability_that_a_success_outranks_a_failure():
    assert auc([0.9, 0.8, 0.2, 0.1], [True, True, False, False]) == 1.0
    assert auc([0.1, 0.2, 0.8, 0.9], [True, True, False, False]) == 0.0
    assert auc([0.5, 0.5], [True, False]) == 0.5  # ties count one half
    assert auc([0.9, 0.3, 0.6], [True, False, False]) == 1.0
    assert auc([0.4, 0.6, 0.5], [True, True, False]) == 0.5
    assert auc([0.4], [True]) is None
    rng = np.random.default_rng(0)
    q = rng.random(400)
    s = rng.random(400) < q  # success more likely with quality: ranks
    brute = np.mean([(a > b) + 0.5 * (a == b) for a in q[s] for b in q[~s]])
    assert auc(q, s) == pytest.approx(brute)


def test_reliability_bins_count_every_attempt_once_with_intervals():
    q = np.array([0.05, 0.35, 0.36, 0.95, 1.0])
    s = np.array([False, True, False, True, True])
    rel = reliability(q, s)
    assert sum(r["attempts"] for r in rel) == 5
    top = rel[-1]
    assert top["quality"] == [0.8, 1.0] and top["attempts"] == 2 and top["rate"] == 1.0
    assert all(r["ci95"][0] <= r["rate"] <= r["ci95"][1] for r in rel)


def test_per_family_and_attempts_without_quality_left_out():
    eps = _episodes([(0.9, True, "cup"), (0.2, False, "cup"), (0.6, True, "lid"), (0.7, False, "lid")])
    eps.append({"seed": 9, "attempts": [{"success": True, "shape": "cup", "grasp": None}]})
    cal = calibration(eps)
    assert cal["all"]["attempts"] == 4
    assert cal["per_family"]["cup"]["auc"] == 1.0 and cal["per_family"]["lid"]["auc"] == 0.0


def test_cli_writes_figures_and_a_bad_file_is_one_line(tmp_path, capsys):
    path = tmp_path / "episodes.jsonl"
    path.write_text("\n".join(json.dumps(e) for e in _episodes([(0.9, True, "cup"), (0.1, False, "cup")])))
    assert run_cli(main, [str(tmp_path), "--json", str(tmp_path / "c.json"), "--png", str(tmp_path / "r.png")]) == 0
    assert json.loads((tmp_path / "c.json").read_text())["all"]["auc"] == 1.0
    assert (tmp_path / "r.png").stat().st_size > 0
    capsys.readouterr()
    (tmp_path / "bad.jsonl").write_text("{not json\n")
    assert run_cli(main, [str(tmp_path / "bad.jsonl")]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "episodes.jsonl" in err


def test_isotonic_rate_never_falls_with_quality_and_the_stop_threshold_is_where_it_reaches_the_rate():
    from pipelines.batch.calibration import isotonic, stop_threshold

    q = np.array([0.8, 0.1, 0.3, 0.2, 0.5, 0.6, 0.7, 0.4])
    ok = np.array([1, 0, 0, 1, 1, 1, 0, 0], bool)
    qs, fit = isotonic(q, ok)
    assert list(qs) == sorted(q) and np.all(np.diff(fit) >= 0)
    assert fit.sum() == ok.sum()  # pooling keeps the number of successes
    assert np.allclose(fit, [0.0, 1 / 3, 1 / 3, 1 / 3, 2 / 3, 2 / 3, 2 / 3, 1.0])
    assert stop_threshold(q, ok, 0.5) == 0.5  # below 0.5 a grasp held 1 time in 4
    assert stop_threshold(q, ok, 0.9) == 0.8
    assert stop_threshold(np.array([0.2, 0.9]), np.array([True, True]), 0.5) is None  # nothing to stop on
    assert stop_threshold(np.array([0.2, 0.9]), np.array([False, False]), 0.5) == float("inf")
    q2, fit2 = isotonic(np.array([0.5, 0.5, 0.5]), np.array([1, 0, 1], bool))  # ties share one rate
    assert np.allclose(fit2, 2 / 3)
