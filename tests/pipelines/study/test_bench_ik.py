"""pipelines.bench_ik on a handful of poses."""

import json
import os

os.environ.setdefault("MUJOCO_GL", "egl")

import pytest  # noqa: E402

from pipelines._cli import PipelineError  # noqa: E402
from pipelines.bench_ik import BenchIKConfig, bench_ik, main  # noqa: E402


def test_bench_ik_small(tmp_path, capsys):
    out = tmp_path / "bench.json"
    assert main(["--n", "10", "--seed", "1", "--json", str(out)]) == 0
    summary = json.loads(out.read_text())
    assert summary["poses"] == 10 and summary["reachable"] == 10
    assert summary["max_pos_err_mm"] <= 1.0 and summary["max_rot_err_deg"] <= 0.5
    assert summary["median_ms"] > 0
    assert "reachable" in capsys.readouterr().out


def test_bench_ik_is_seeded():
    a = bench_ik(BenchIKConfig(n=5, seed=3))
    b = bench_ik(BenchIKConfig(n=5, seed=3))
    assert a["max_pos_err_mm"] == b["max_pos_err_mm"]


def test_bad_config():
    with pytest.raises(PipelineError, match="--n"):
        BenchIKConfig(n=0)
