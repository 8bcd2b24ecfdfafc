"""Hard kills: SIGKILL of pick leaves a log whose flushed chunks replay; SIGKILL of evaluate, make_dataset and
train, then the same command resumed, gives what an uninterrupted run gives (figures and files)."""

from __future__ import annotations

import hashlib
import json
import os
import pathlib
import signal
import subprocess
import sys
import time

ROOT = pathlib.Path(__file__).resolve().parents[1]
ENV = {**{k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}, "MUJOCO_GL": "egl"}


def _run(module: str, *args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", module, *args], capture_output=True, text=True, timeout=300,
                          env=ENV, cwd=ROOT)


def _kill_when(module: str, args: list[str], ready, timeout_s: float = 120.0) -> None:
    """Start ``module``, SIGKILL it as soon as ``ready()`` holds (polled), and wait for it to die."""
    p = subprocess.Popen([sys.executable, "-m", module, *args], cwd=ROOT, env=ENV, stdout=subprocess.DEVNULL,
                         stderr=subprocess.DEVNULL)
    t_end = time.time() + timeout_s
    try:
        while time.time() < t_end and p.poll() is None and not ready():
            time.sleep(0.05)
        assert p.poll() is None, "the command ended before it could be killed"
        p.send_signal(signal.SIGKILL)
    finally:
        p.wait(timeout=60)
    assert p.returncode == -signal.SIGKILL


def _lines(path: pathlib.Path) -> int:
    return len(path.read_bytes().splitlines()) if path.is_file() else 0


def test_sigkill_of_pick_leaves_a_log_that_replays(tmp_path):
    from pipelines.recording import read_log

    log = tmp_path / "clutter_oracle_seed1.mcap"
    _kill_when("pipelines.pick", ["--scene", "clutter", "--planner", "oracle", "--seed", "1", "--log-dir",
                                  str(tmp_path)], lambda: log.is_file() and log.stat().st_size > 1_500_000)
    ep = read_log(str(log))
    assert ep.truncated and len(ep.steps) > 100
    r = _run("pipelines.replay", str(log), "--summary")
    assert r.returncode == 0 and "truncated" in r.stderr, r.stderr
    r = _run("pipelines.replay", str(log), "--verify")
    assert r.returncode == 0 and "verify: OK" in r.stdout, (r.stdout, r.stderr)


def _figures(summary_path: pathlib.Path) -> dict:
    s = json.loads(summary_path.read_text())
    clock = ("wall", "time", "resumed", "per_s", "_s_", "timings")  # what depends on the clock, not the rounds
    # provenance names the checkout's commit and dirty state at the moment the summary is written, not a figure
    return {k: v for k, v in s.items() if not any(w in k for w in clock) and k != "provenance"}


def test_sigkill_of_evaluate_then_resume_equals_a_clean_run(tmp_path):
    base = ["--scene", "single", "--planner", "oracle", "--rounds", "6", "--seed", "40"]
    assert _run("pipelines.evaluate", *base, "--out", str(tmp_path / "clean")).returncode == 0
    out = tmp_path / "killed"
    _kill_when("pipelines.evaluate", [*base, "--out", str(out)], lambda: _lines(out / "episodes.jsonl") >= 2)
    r = _run("pipelines.evaluate", *base, "--out", str(out), "--resume")
    assert r.returncode == 0, r.stderr
    seeds = sorted(json.loads(ln)["seed"] for ln in (out / "episodes.jsonl").read_text().splitlines())
    assert seeds == list(range(40, 46))  # no round lost or counted twice
    assert _figures(out / "summary.json") == _figures(tmp_path / "clean" / "summary.json")


def _digest(folder: pathlib.Path) -> dict:
    return {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in sorted(folder.iterdir())
            if p.suffix in (".png", ".tiff", ".txt")}


def test_sigkill_of_make_dataset_then_rerun_writes_the_same_files(tmp_path):
    base = ["--scenes", "4", "--seed", "3", "--centres", "1", "--angles", "2", "--objects-per-scene", "2"]
    assert _run("pipelines.make_dataset", *base, "--out", str(tmp_path / "clean")).returncode == 0
    out = tmp_path / "killed"
    _kill_when("pipelines.make_dataset", [*base, "--out", str(out)],
               lambda: (out / "s000001_0_grasps.txt").is_file())
    assert _run("pipelines.make_dataset", *base, "--out", str(out)).returncode == 0
    assert _digest(out) == _digest(tmp_path / "clean")
    clean = json.loads((tmp_path / "clean" / "index.json").read_text())["scenes"]
    again = json.loads((out / "index.json").read_text())["scenes"]
    drop = ("cpu_s",)
    assert {k: {f: v for f, v in s.items() if f not in drop} for k, s in again.items()} == \
        {k: {f: v for f, v in s.items() if f not in drop} for k, s in clean.items()}


def test_sigkill_of_train_then_resume_gives_the_same_weights(tmp_path):
    from ranet.checkpoint import load_state
    from ranet.synthetic import write_synthetic_jacquard

    data = write_synthetic_jacquard(str(tmp_path / "syn"), 12, seed=3, size=64)
    base = ["--dataset", data, "--size", "64", "--base-width", "8", "--batch-size", "4", "--no-progress",
            "--epochs", "3", "--precision", "fp32"]
    assert _run("pipelines.train", *base, "--out", str(tmp_path / "clean")).returncode == 0
    out = tmp_path / "killed"
    _kill_when("pipelines.train", [*base, "--out", str(out)],
               lambda: (out / "metrics.json").is_file() and '"epoch": 1' in (out / "metrics.json").read_text())
    assert _run("pipelines.train", *base, "--out", str(out), "--resume").returncode == 0
    a, b = load_state(str(out / "last.safetensors")), load_state(str(tmp_path / "clean" / "last.safetensors"))
    assert a.keys() == b.keys() and all((a[k] == b[k]).all() for k in a)
    ma = json.loads((out / "metrics.json").read_text())["epochs"]
    mb = json.loads((tmp_path / "clean" / "metrics.json").read_text())["epochs"]
    assert [(e["epoch"], e["train_loss"], e["val_accuracy"]) for e in ma] == \
        [(e["epoch"], e["train_loss"], e["val_accuracy"]) for e in mb]
