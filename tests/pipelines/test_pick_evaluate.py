import json
import os
import subprocess
import sys

import numpy as np
import pytest

from pipelines import evaluate as evaluate_mod
from pipelines import pick as pick_mod
from pipelines.picking import RoundConfig, run_round
from scenes.objects import generate_object
from scenes.scene import build_scene


def _cli(module: str, *args: str) -> subprocess.CompletedProcess:
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    return subprocess.run([sys.executable, "-m", module, *args], capture_output=True, text=True, timeout=120,
                          env=env)


def test_oracle_pick_of_a_box_succeeds():
    box = generate_object(np.random.default_rng(5), shape="box")
    scene = build_scene("single", rng=0, objects=[box])
    res = run_round(RoundConfig(scene="single", planner="oracle", seed=0), scene=scene)
    assert res.attempts, "no attempt was made"
    assert res.attempts[0].success, res.attempts[0]
    assert res.removed == 1 and res.stop_reason == "table clear"


def test_pick_prints_one_line_per_attempt_and_a_summary(capsys):
    cfg = pick_mod.PickConfig(scene="clutter", objects=2, planner="oracle", seed=1, log_dir=None)
    res = pick_mod.pick(cfg)
    out = capsys.readouterr().out.strip().splitlines()
    assert sum(line.startswith("attempt ") for line in out) == len(res.attempts)
    assert out[-1].startswith("round seed=1")


def test_evaluate_two_rounds_writes_valid_json(tmp_path):
    cfg = evaluate_mod.EvaluateConfig(out=str(tmp_path), round=RoundConfig(scene="single", planner="oracle", seed=10),
                                      rounds=2, workers=1)
    s = evaluate_mod.evaluate(cfg)
    summary = json.loads((tmp_path / "summary.json").read_text())
    for key in ("scene", "planner", "rounds", "objects", "attempts", "successes", "grasp_success_rate",
                "declutter_rate", "wall_s", "seed"):
        assert key in summary
    assert summary == json.loads(json.dumps(s))
    lines = (tmp_path / "episodes.jsonl").read_text().splitlines()
    assert len(lines) == 2
    assert sorted(json.loads(x)["seed"] for x in lines) == [10, 11]
    assert summary["rounds"] == 2 and summary["objects"] == 2
    assert 0.0 <= summary["grasp_success_rate"] <= 1.0


@pytest.mark.parametrize(
    "args, needle",
    [
        (["--scene", "kitchen"], "valid scenes: clutter, packed, pile, single"),
        (["--objects", "0"], "positive"),
        (["--objects", "-3"], "positive"),
        (["--planner", "magic"], "valid planners"),
        (["--objects-dir", "/nonexistent/meshes"], "does not exist"),
        (["--viewer"], "needs a display"),
    ],
)
def test_pick_bad_input_exits_2_with_one_line(args, needle):
    r = _cli("pipelines.pick", *args)
    assert r.returncode == 2, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and needle in lines[0], r.stderr
    assert "Traceback" not in r.stderr


def test_dir_without_meshes_exits_2(tmp_path):
    (tmp_path / "readme.txt").write_text("no meshes here")
    r = _cli("pipelines.pick", "--scene", "single", "--objects-dir", str(tmp_path))
    assert r.returncode == 2
    assert len(r.stderr.strip().splitlines()) == 1 and ".obj" in r.stderr


def test_evaluate_unwritable_out_exits_2(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    r = _cli("pipelines.evaluate", "--planner", "oracle", "--rounds", "1", "--out", str(blocker / "sub"))
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1


def test_logged_oracle_round_replays_exactly(tmp_path):
    from mcap.reader import make_reader

    from pipelines.replay import main as replay_main

    cfg = pick_mod.PickConfig(scene="clutter", objects=2, planner="oracle", seed=4, log_dir=str(tmp_path))
    res = pick_mod.pick(cfg)
    log = tmp_path / "clutter_oracle_seed4.mcap"
    assert log.is_file() and res.successes >= 1
    with open(log, "rb") as f:
        names = {s.name for s in make_reader(f).get_summary().schemas.values()}
    assert {"foxglove.RawImage", "foxglove.CameraCalibration", "foxglove.FrameTransforms"} <= names
    # the round includes parking picked objects (direct state writes): replay must still match exactly
    assert replay_main([str(log), "--verify"]) == 0


def test_refine_grasp_aligns_with_the_narrow_side_of_a_rotated_box():
    import math

    import cv2

    from pipelines.picking import refine_grasp

    above = np.zeros((120, 120), np.uint8)
    box = cv2.boxPoints(((60.0, 60.0), (50.0, 30.0), 25.0))  # 50 x 30 px, rotated 25 deg on screen
    cv2.fillPoly(above, [box.astype(np.int32)], 1)
    above = above.astype(bool)
    # the narrow (30 px) side's normal, as an image angle (counter-clockwise on screen, v down)
    normal = math.radians(-25.0 - 90.0)
    u, v, angle, width = refine_grasp(above, 62.0, 58.0, normal + math.radians(20), 20.0, margin_px=10.0)
    d = abs((angle - normal + math.pi / 2) % math.pi - math.pi / 2)
    assert d <= math.radians(4), math.degrees(d)
    assert 28 <= width - 10.0 <= 34  # the box's 30 px across plus the margin
    assert math.hypot(u - 60.0, v - 60.0) < 4.0
    # off the object: unchanged
    assert refine_grasp(above, 5.0, 5.0, 0.3, 20.0, margin_px=10.0) == (5.0, 5.0, 0.3, 20.0)



def test_ranet_planner_world_grasps_are_the_deprojected_image_grasps():
    # every candidate (peaks, refined grasps, fall-backs) is its image grasp deprojected one at a time
    import math

    from pipelines.picking.planners import RanetPlanner
    from pipelines.picking.planners.ranet import GRASP_ABOVE_TABLE_M
    from pipelines.picking.protocol import GRIPPER_MAX_OPENING_M, tcp_height_for
    from scenes.camera import Camera, deproject, image_angle_to_world_yaw
    from scenes.scene import CAMERA_NAME, IMAGE_SIZE, TABLE_TOP_Z

    scene = build_scene("clutter", rng=4)
    cam = Camera(scene.model, CAMERA_NAME, IMAGE_SIZE, IMAGE_SIZE)
    frame = cam.render(scene.data)
    cam.close()
    plan = RanetPlanner(runtime="torch_fp32").plan(frame, scene, np.random.default_rng(0))
    assert len(plan.grasps) > 10
    H, W = frame.depth.shape
    for g in plan.grasps:
        u, v, angle, width_px = (g.image[k] for k in ("u", "v", "angle", "width_px"))
        ui, vi = int(round(min(max(u, 0), W - 1))), int(round(min(max(v, 0), H - 1)))
        z = float(np.min(frame.depth[max(0, vi - 3) : vi + 4, max(0, ui - 3) : ui + 4]))
        p = deproject(u, v, z, frame.K, frame.T_world_cam)
        assert p[2] >= TABLE_TOP_Z + GRASP_ABOVE_TABLE_M
        np.testing.assert_allclose(g.position, [p[0], p[1], tcp_height_for(p[2])], atol=1e-9)
        assert g.yaw == pytest.approx(image_angle_to_world_yaw(angle, frame.T_world_cam), abs=1e-9)
        assert g.width_m == pytest.approx(min(max(width_px * z / frame.K[0, 0], 0.02), GRIPPER_MAX_OPENING_M))
        assert -math.pi / 2 < g.yaw <= math.pi / 2
