"""Full disk: writers under a file-size limit (RLIMIT_FSIZE, what a full filesystem looks like to a process)
stop with one stderr line and exit code 2, and what they wrote before stays valid."""

import json
import os
import resource
import signal
import subprocess
import sys

import pytest

from pipelines.picking import RoundConfig, log_file_name
from pipelines.recording import read_log
from ranet.checkpoint import load_checkpoint

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


def _limited(limit_bytes: int, *args: str) -> subprocess.CompletedProcess:
    def pre():  # a write past the limit fails with EFBIG instead of killing the process
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit_bytes, limit_bytes))

    return subprocess.run([sys.executable, "-m", *args], preexec_fn=pre, capture_output=True, text=True,
                          timeout=300, cwd=ROOT, env={**os.environ, "MUJOCO_GL": "egl"})


def _one_line(r: subprocess.CompletedProcess, needle: str) -> None:
    assert r.returncode == 2, r.stderr[-2000:]
    lines = [ln for ln in r.stderr.splitlines() if ln.strip() and "%|" not in ln]  # progress bars aside
    assert len(lines) == 1 and needle in lines[0] and "Traceback" not in r.stderr, r.stderr[-2000:]


def test_pick_log_cut_by_a_full_disk_replays(tmp_path):
    r = _limited(2_000_000, "pipelines.pick", "--scene", "clutter", "--seed", "1", "--log-dir", str(tmp_path))
    _one_line(r, "cannot write log")
    log = read_log(tmp_path / log_file_name(RoundConfig(scene="clutter", seed=1)))  # the default planner's name
    assert log.truncated and len(log.steps) > 100  # the chunks written before the limit are all there


def test_evaluate_keeps_whole_lines_and_resumes(tmp_path):
    out = tmp_path / "ev"
    r = _limited(2500, "pipelines.evaluate", "--scene", "single", "--planner", "oracle", "--rounds", "6",
                 "--out", str(out))
    _one_line(r, "episodes.jsonl")
    lines = (out / "episodes.jsonl").read_text().splitlines()
    assert 1 <= len(lines) < 6 and all(json.loads(ln)["seed"] < 6 for ln in lines)
    r = _limited(10**9, "pipelines.evaluate", "--scene", "single", "--planner", "oracle", "--rounds", "6",
                 "--out", str(out), "--resume")
    assert r.returncode == 0, r.stderr[-2000:]
    seeds = [json.loads(ln)["seed"] for ln in (out / "episodes.jsonl").read_text().splitlines()]
    assert sorted(seeds) == list(range(6))


def test_make_dataset_stops_with_a_valid_index(tmp_path):
    out = tmp_path / "ds"
    r = _limited(30_000, "pipelines.make_dataset", "--out", str(out), "--scenes", "3", "--centres", "1",
                 "--angles", "2")
    _one_line(r, "cannot write")
    index = json.loads((out / "index.json").read_text())
    assert isinstance(index["scenes"], dict)
    assert not [p for p in os.listdir(out) if ".tmp" in p]


@pytest.mark.parametrize("limit", [60_000])
def test_train_keeps_the_last_checkpoint(tmp_path, limit):
    from ranet.synthetic import write_synthetic_jacquard

    tiny_jacquard = write_synthetic_jacquard(str(tmp_path / "syn"), 12, seed=3, size=64)
    run = tmp_path / "run"
    args = ("pipelines.train", "--dataset", tiny_jacquard, "--out", str(run), "--size", "64", "--base-width", "8",
            "--batch-size", "4", "--no-progress", "--no-augment")
    assert _limited(10**9, *args, "--epochs", "1").returncode == 0
    before = (run / "last.safetensors").read_bytes()
    r = _limited(limit, *args, "--epochs", "2", "--resume")  # epoch 2's checkpoint does not fit
    _one_line(r, "cannot write checkpoint")
    assert (run / "last.safetensors").read_bytes() == before
    assert load_checkpoint(str(run / "last.safetensors")).model is not None
    assert not [p for p in os.listdir(run) if p.endswith(".tmp")]
