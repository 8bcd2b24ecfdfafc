"""pipelines.replay on hand-recorded logs: --summary, --verify, --video, truncated and foreign files."""

import subprocess
import sys

import cv2
import pytest

from pipelines import replay as replay_mod
from pipelines.recording import read_log
from tests.pipelines.recording.test_episode_log import record_demo


def _cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "pipelines.replay", *args], capture_output=True, text=True,
                          timeout=120)


@pytest.fixture(scope="module")
def logs(tmp_path_factory):
    d = tmp_path_factory.mktemp("replay")
    record_demo(d / "demo.mcap")
    record_demo(d / "silent.mcap", teleport="silent", state_every=5)
    return d


def test_verify_passes_exactly(logs):
    r = _cli(str(logs / "demo.mcap"), "--verify")
    assert r.returncode == 0, r.stderr
    assert "verify: OK: 200 steps re-simulated, 200 logged states compared, max abs difference 0" in r.stdout
    assert r.stderr == ""


def test_verify_survives_an_untracked_teleport(logs):
    res = replay_mod.verify(read_log(logs / "silent.mcap"))
    assert res.ok and res.max_abs_diff == 0.0 and res.unverified_steps == [102]  # teleported after step 101
    assert res.compared == 200 // 5


def test_verify_detects_a_wrong_control(logs):
    log = read_log(logs / "demo.mcap")
    log.steps[50].ctrl = log.steps[50].ctrl + 0.1
    res = replay_mod.verify(log)
    assert not res.ok and res.first_mismatch_step == 51 and res.max_abs_diff > 0


def test_video_has_frames(logs, tmp_path):
    out = tmp_path / "round.mp4"
    r = _cli(str(logs / "demo.mcap"), "--video", str(out), "--camera", "side", "--fps", "25")
    assert r.returncode == 0, r.stderr
    cap = cv2.VideoCapture(str(out))
    n = 0
    while cap.read()[0]:
        n += 1
    cap.release()
    assert n > 0 and n == int(r.stdout.split("(")[1].split()[0])


def test_bad_camera_lists_the_valid_ones(logs, tmp_path):
    r = _cli(str(logs / "demo.mcap"), "--video", str(tmp_path / "x.mp4"), "--camera", "nope")
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "overhead" in lines[0] and "side" in lines[0]


def test_summary(logs):
    r = _cli(str(logs / "demo.mcap"), "--summary")
    assert r.returncode == 0, r.stderr
    assert "scene=tiny planner=test seed=3" in r.stdout
    assert "attempt 0: success" in r.stdout and "attempt 1: failure (missed)" in r.stdout
    assert "result: 1/2 grasps succeeded" in r.stdout and "complete" in r.stdout


def test_truncated_copy_replays_with_a_warning(logs, tmp_path):
    data = (logs / "demo.mcap").read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: int(len(data) * 0.6)])
    r = _cli(str(cut), "--summary", "--verify", "--video", str(tmp_path / "cut.mp4"))
    assert r.returncode == 0, r.stderr
    warn = r.stderr.strip().splitlines()
    assert len(warn) == 1 and warn[0].startswith("warning:") and "truncated" in warn[0]
    assert "verify: OK" in r.stdout and "TRUNCATED" in r.stdout
    n = int(r.stdout.split("verify: OK: ")[1].split()[0])
    assert 0 < n < 200


@pytest.mark.parametrize("content", [b"", b"this is not an MCAP file\n" * 10], ids=["empty", "text"])
def test_not_mcap_is_one_line_exit_2(tmp_path, content):
    p = tmp_path / "bad.mcap"
    p.write_bytes(content)
    r = _cli(str(p), "--verify")
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error:") and "MCAP" in lines[0]


def test_foreign_mcap_is_one_line_exit_2(tmp_path):
    import foxglove

    p = tmp_path / "other.mcap"
    ctx = foxglove.Context()
    with foxglove.open_mcap(str(p), context=ctx):
        foxglove.Channel("/x", context=ctx).log({"a": 1})
    r = _cli(str(p))
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "not a ranet-grasp episode log" in lines[0]


def test_missing_file_exit_2(tmp_path):
    r = _cli(str(tmp_path / "nope.mcap"))
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1


@pytest.mark.parametrize("tolerance", ["nan", "-1", "inf"])
def test_a_tolerance_that_would_pass_anything_is_a_user_error(logs, tolerance):
    r = _cli(str(logs / "demo.mcap"), "--verify", "--tolerance", tolerance)
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "--tolerance must be a finite number >= 0" in lines[0]
