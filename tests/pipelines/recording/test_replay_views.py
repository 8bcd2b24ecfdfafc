"""Replay viewpoints and overlays on the hand-recorded tiny log: --camera, --view, --follow, --overlay, --grid."""

import subprocess
import sys

import cv2
import mujoco
import numpy as np
import pytest

from pipelines.recording import (
    EpisodeRecorder,
    FreeView,
    LogError,
    attempt_spans,
    parse_view,
    read_log,
    render_still,
    still_time,
)
from pipelines.recording.overlay import grasp_corners_world
from pipelines.recording.views import project_points, rendered_camera, resolve_view
from tests.pipelines.recording.test_episode_log import TINY_XML, FakeAttempt, record_demo


def _cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "pipelines.replay", *args], capture_output=True, text=True,
                          timeout=120)


@pytest.fixture(scope="module")
def demo(tmp_path_factory):
    path = tmp_path_factory.mktemp("views") / "demo.mcap"
    record_demo(path)
    return path


@pytest.fixture(scope="module")
def bare(tmp_path_factory):
    """A log without frames, maps or candidates (as an old log, or a planner without them)."""
    path = tmp_path_factory.mktemp("views") / "bare.mcap"
    model = mujoco.MjModel.from_xml_string(TINY_XML)
    data = mujoco.MjData(model)
    with EpisodeRecorder(path, model, data, {"scene": "tiny"}) as rec:
        for _ in range(60):
            mujoco.mj_step(model, data)
            rec.step(data)
        rec.attempt(FakeAttempt(0, False, "missed"))
    return path


def test_bad_camera_lists_model_and_virtual_cameras(demo, tmp_path):
    r = _cli(str(demo), "--video", str(tmp_path / "x.mp4"), "--camera", "nope")
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "'nope'" in lines[0]
    assert "overhead" in lines[0] and "side" in lines[0] and "perspective" in lines[0]


def test_parse_view():
    assert parse_view("140,-28,1.45") == FreeView(140.0, -28.0, 1.45, None)
    assert parse_view(" 90, -5, 0.9, 0.5, 0, 0.1 ") == FreeView(90.0, -5.0, 0.9, (0.5, 0.0, 0.1))


@pytest.mark.parametrize("text, says", [
    ("1,2", "expected 3 or 6"), ("1,2,3,4", "expected 3 or 6"), ("a,-20,1", "azimuth 'a' is not a number"),
    ("0,-20,x", "distance 'x'"), ("0,-100,1", "elevation must be in [-90, 90]"),
    ("0,-20,0", "distance must be positive"),
    ("0,-20,1,0,0,inf", "lookat_z must be finite"),
])
def test_bad_views_name_the_bad_value(text, says):
    with pytest.raises(LogError) as e:
        parse_view(text)
    assert says in str(e.value) and repr(text) in str(e.value)


def test_bad_view_on_the_command_line_is_one_line(demo, tmp_path):
    r = _cli(str(demo), "--video", str(tmp_path / "x.mp4"), "--view", "10,abc,1")
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "--view '10,abc,1'" in lines[0] and "elevation" in lines[0]


def test_camera_and_view_do_not_mix_and_follow_needs_the_tcp_site(demo):
    m = read_log(demo).load_model()
    with pytest.raises(LogError, match="cannot be combined"):
        resolve_view(m, "overhead", "0,-20,1")
    with pytest.raises(LogError, match="'tcp'"):
        resolve_view(m, follow=True)
    assert resolve_view(m, "side").is_model_camera  # a model camera shadows the virtual one of that name
    assert not resolve_view(m, "perspective").is_model_camera


def test_free_camera_matrices_project_the_lookat_to_the_image_centre(demo):
    m = read_log(demo).load_model()
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    r = mujoco.Renderer(m, 48, 64)
    try:
        resolve_view(m, view="30,-40,1.2,0.1,0.2,0").update(r, d)
        K, T = rendered_camera(r, 64, 48)
    finally:
        r.close()
    uv, front = project_points([[0.1, 0.2, 0.0]], K, T)
    assert front.all() and np.allclose(uv[0], [31.5, 23.5], atol=1e-3)
    assert np.isclose(K[1, 1], 24.0 / np.tan(np.radians(m.vis.global_.fovy) / 2), rtol=1e-5)


def test_reader_keeps_the_plans_and_attempts_get_theirs(demo, bare):
    log = read_log(demo)
    assert len(log.candidates) == 4 and len(log.quality_maps) == 4 and log.calibration.camera == "overhead"
    assert [b.rank for b in log.candidates[0].boxes] == [0, 1] and log.candidates[0].boxes[0].quality == 0.9
    assert log.quality_maps[0].data.shape == (48, 64) and len(log.chosen) == 2
    spans = attempt_spans(log)  # the plan logged at the same sim time as an event belongs to the next attempt
    assert [s.index for s in spans] == [0, 1]
    assert np.isclose(spans[0].candidates.time, 0.1) and np.isclose(spans[1].candidates.time, 0.3)
    assert spans[0].success and spans[1].success is False
    old = read_log(bare)
    assert old.candidates == [] and old.quality_maps == [] and old.calibration is None
    assert [s.candidates for s in attempt_spans(old)] == [None]


def test_grid_video_has_the_expected_frames_and_size(demo, tmp_path):
    out = tmp_path / "grid.mp4"
    r = _cli(str(demo), "--video", str(out), "--grid", "--fps", "10", "--width", "160", "--height", "120")
    assert r.returncode == 0, r.stderr
    cap = cv2.VideoCapture(str(out))
    size = (int(cap.get(cv2.CAP_PROP_FRAME_WIDTH)), int(cap.get(cv2.CAP_PROP_FRAME_HEIGHT)))
    n = 0
    while cap.read()[0]:
        n += 1
    cap.release()
    assert size == (160, 120)
    assert n == 5 == int(r.stdout.split("(")[1].split()[0])  # t = 0, 0.1, 0.2, 0.3, 0.4 s of a 0.4 s log


def test_overlay_draws_the_chosen_grasp_on_the_overhead_frame(demo):
    log = read_log(demo)
    span, t = still_time(log, 0)
    assert span.start <= t <= span.end  # no tcp site in the tiny model: the middle of the attempt
    t0, plain = render_still(log, t, "overhead", 160, 120)
    t1, drawn = render_still(log, t, "overhead", 160, 120, overlay=True)
    assert t0 == t1 and plain.shape == drawn.shape == (120, 160, 3)
    m = log.load_model()
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    r = mujoco.Renderer(m, 120, 160)
    try:
        resolve_view(m, "overhead").update(r, d)
        K, T = rendered_camera(r, 160, 120)
    finally:
        r.close()
    corners, _ = project_points(grasp_corners_world(span.grasp), K, T)
    changed = np.any(plain.astype(int) != drawn.astype(int), axis=2)
    for u, v in np.round(corners).astype(int):  # the rectangle's corners are drawn
        assert changed[v - 1:v + 2, u - 1:u + 2].any(), (u, v)
    (u0, v0), (u1, v1) = np.floor(corners.min(0)).astype(int) - 1, np.ceil(corners.max(0)).astype(int) + 2
    box = changed[v0:v1, u0:u1]
    g = drawn[v0:v1, u0:u1][box].astype(int)
    assert box.mean() > 0.3 and (g[:, 1] > g[:, 0] + 40).mean() > 0.5  # the chosen grasp, in green


def test_overlay_and_still_on_a_log_without_plans(bare, tmp_path):
    out = tmp_path / "still.png"
    r = _cli(str(bare), "--frame-png", str(out), "--at-attempt", "0", "--overlay", "--width", "64", "--height", "48")
    assert r.returncode == 0, r.stderr
    assert cv2.imread(str(out)).shape == (48, 64, 3)
    r = _cli(str(bare), "--frame-png", str(out), "--at-attempt", "3")
    assert r.returncode == 2 and "attempts: 0" in r.stderr
