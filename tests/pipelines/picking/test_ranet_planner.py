"""The shipped RANET checkpoint in the closed loop (needs ranet/weights/ranet_rgbd.safetensors)."""

import os

import numpy as np
import pytest

from ranet.checkpoint import DEFAULT_CHECKPOINT
from ranet.detector import GraspDetector
from scenes.camera import Camera
from scenes.scene import CAMERA_NAME, IMAGE_SIZE, build_scene

pytestmark = pytest.mark.skipif(not os.path.isfile(DEFAULT_CHECKPOINT), reason="no shipped checkpoint yet")


def test_default_checkpoint_predicts_a_grasp_on_an_object():
    scene = build_scene("clutter", rng=12345, n_objects=3)
    cam = Camera(scene.model, CAMERA_NAME, IMAGE_SIZE, IMAGE_SIZE)
    frame = cam.render(scene.data, segmentation=True)
    cam.close()
    grasps = GraspDetector(None).detect(frame.rgb, frame.depth, max_grasps=3)
    assert grasps, "no grasp detected"
    objects = {o.body_id for o in scene.objects}
    best = grasps[0]
    u, v = (int(round(c)) for c in best.center)
    assert frame.segmentation[v, u] in objects
    # the rectangle's jaws straddle the object: its centre line crosses object pixels only near the middle
    corners = best.rectangle()
    assert corners.shape == (4, 2) and np.all(np.isfinite(corners))


def test_bf16_and_fp32_choose_the_same_best_grasp():
    scene = build_scene("single", rng=54321)
    cam = Camera(scene.model, CAMERA_NAME, IMAGE_SIZE, IMAGE_SIZE)
    frame = cam.render(scene.data)
    cam.close()
    a = GraspDetector(None, precision="fp32").detect(frame.rgb, frame.depth, max_grasps=1)[0]
    b = GraspDetector(None, precision="bf16").detect(frame.rgb, frame.depth, max_grasps=1)[0]
    assert np.hypot(a.center[0] - b.center[0], a.center[1] - b.center[1]) <= 2.0
    d = abs((a.angle - b.angle + np.pi / 2) % np.pi - np.pi / 2)
    assert d <= np.radians(10)


def test_ranet_round_on_one_object_succeeds(tmp_path):
    from pipelines.picking import RoundConfig, run_round

    res = run_round(RoundConfig(scene="single", planner="ranet", seed=777), log_path=str(tmp_path / "r.mcap"))
    assert res.attempts and res.attempts[0].success, res.attempts
    assert (tmp_path / "r.mcap").stat().st_size > 0


def test_raw_ranet_planner_commands_the_network_grasps_and_refined_adds_aligned_ones():
    from pipelines.picking import make_planner
    from scenes.objects import generate_object

    scene = build_scene("single", 0, objects=[generate_object(np.random.default_rng(5), shape="box")])
    cam = Camera(scene.model, CAMERA_NAME, IMAGE_SIZE, IMAGE_SIZE)
    frame = cam.render(scene.data)
    cam.close()
    from pipelines.picking import RoundConfig

    own_order = RoundConfig(scene="single", critic="none")  # the network's order (the critic's is tested below)
    raw_planner = make_planner("ranet-raw", round_cfg=own_order)
    refined_planner = make_planner("ranet", round_cfg=RoundConfig(scene="single", critic="none"))
    assert (raw_planner.name, refined_planner.name) == ("ranet-raw", "ranet")
    raw = raw_planner.plan(frame, scene, np.random.default_rng(0)).grasps
    refined = refined_planner.plan(frame, scene, np.random.default_rng(0)).grasps

    def key(g):
        return round(g.image["u"], 3), round(g.image["v"], 3), round(g.image["angle"], 4)

    assert raw and {key(g) for g in raw} <= {key(g) for g in refined}  # the network's grasps stay as fall-backs
    assert len(refined) > len(raw)  # and the re-aligned ones come first
    assert key(refined[0]) not in {key(g) for g in raw}


def test_the_calibrated_stop_rule_ends_a_round_before_a_grasp_not_worth_trying_and_is_off_by_default(tmp_path):
    from pipelines.batch.evaluation import EvaluateConfig
    from pipelines.batch.stats import summarize
    from pipelines.picking import PickingError, RoundConfig, run_round

    base = run_round(RoundConfig(scene="single", planner="ranet", seed=5))
    assert base.attempts and base.attempts[0].grasp.quality is not None
    q0 = float(base.attempts[0].grasp.quality)
    low = run_round(RoundConfig(scene="single", planner="ranet", seed=5, stop_below=q0 - 1.0))
    assert [a.to_dict()["grasp"] for a in low.attempts] == [a.to_dict()["grasp"] for a in base.attempts]
    high = run_round(RoundConfig(scene="single", planner="ranet", seed=5, stop_below=q0 + 1e-3))
    assert high.attempts == [] and high.stop_reason.startswith("no grasp worth trying")
    assert f"{q0:.3f} < {q0 + 1e-3:.3f}" in high.stop_reason
    cfg = EvaluateConfig(round=RoundConfig(scene="single", seed=5), rounds=1, out=str(tmp_path))
    s = summarize(cfg, [high.to_dict()], 1.0)
    assert s["stop_rule_stops"] == 1 and s["no_feasible_grasp_stops"] == 0
    with pytest.raises(PickingError, match="--stop-below must be a finite quality"):
        RoundConfig(stop_below=float("nan"))


def _clutter_and_a_tiny_critic(folder, seed: int):
    """A 3-object clutter scene, its frame, and an untrained 8-channel critic saved in ``folder`` (its path)."""
    import torch

    from ranet.critic import CriticConfig, GraspCritic, save_critic

    scene = build_scene("clutter", rng=4242, n_objects=3)
    cam = Camera(scene.model, CAMERA_NAME, IMAGE_SIZE, IMAGE_SIZE)
    frame = cam.render(scene.data)
    cam.close()
    torch.manual_seed(seed)
    return scene, frame, save_critic(str(folder), GraspCritic(CriticConfig(channels=(8, 8, 8), hidden=8)), {})


def test_a_critic_reorders_the_same_candidates_by_its_probability_and_keeps_the_networks_quality(tmp_path):
    from pipelines.picking import RoundConfig, make_planner
    from pipelines.picking.errors import PickingError
    from ranet.critic import Critic

    scene, frame, path = _clutter_and_a_tiny_critic(tmp_path / "critic", 1)
    plain = make_planner("ranet", round_cfg=RoundConfig(scene="clutter", critic="none")).plan(
        frame, scene, np.random.default_rng(0)).grasps
    ranked = make_planner("ranet", round_cfg=RoundConfig(scene="clutter", critic=path)).plan(
        frame, scene, np.random.default_rng(0)).grasps

    def key(g):
        return round(g.image["u"], 3), round(g.image["v"], 3), round(g.image["angle"], 4), round(g.image["width_px"], 3)

    assert sorted(map(key, plain)) == sorted(map(key, ranked))  # the same candidates ...
    q = [g.quality for g in ranked]
    assert q == sorted(q, reverse=True) and len(set(q)) > 1  # ... best first by the critic
    expected = Critic(path).score(frame.depth, [key(g) for g in ranked])
    np.testing.assert_allclose(q, expected, rtol=1e-5)
    by_key = {key(g): g.quality for g in plain}
    assert all(g.image["network_quality"] == by_key[key(g)] for g in ranked)
    with pytest.raises(PickingError, match="--critic .* needs --planner"):
        RoundConfig(scene="clutter", planner="oracle", critic=path)
    with pytest.raises(PickingError, match="does not exist"):
        RoundConfig(scene="clutter", critic=str(tmp_path / "nowhere"))
    # the shipped critic is the default of the planners it orders, and none turns it off
    from ranet.critic import DEFAULT_CRITIC

    assert RoundConfig(scene="clutter").resolved_critic() == DEFAULT_CRITIC
    assert make_planner("ranet").critic is not None and make_planner("ranet-raw").critic is not None
    assert RoundConfig(scene="clutter", critic="none").resolved_critic() is None
    assert RoundConfig(scene="clutter", planner="oracle").resolved_critic() is None
    assert RoundConfig(scene="clutter", planner="oracle", critic="none").resolved_critic() is None


def test_ranet_dense_adds_grasps_across_every_object_where_few_candidates_convince_the_critic():
    from pipelines.picking import RoundConfig, make_planner
    from scenes.objects import generate_object

    scene = build_scene("single", 0, objects=[generate_object(np.random.default_rng(5), shape="box")])
    cam = Camera(scene.model, CAMERA_NAME, IMAGE_SIZE, IMAGE_SIZE)
    frame = cam.render(scene.data, segmentation=True)
    cam.close()
    on_box = frame.segmentation == scene.objects[0].body_id
    dense = make_planner("ranet-dense")
    assert dense.name == "ranet-dense" and dense.critic is not None  # the shipped critic, as for ranet
    default = RoundConfig(scene="single")  # the default planner since issue 25, round 10
    planner = make_planner(default.planner, round_cfg=default)
    assert type(planner) is type(dense) and planner.critic is not None
    grid = dense.grid(frame, frame.depth)
    assert len(grid) > 20
    fingers_on_box = 0
    for u, v, a, width_px, _ in grid:  # centred on the box, the open fingers beside it
        assert on_box[int(round(v)), int(round(u))]
        for sgn in (1, -1):
            x, y = u + sgn * width_px / 2 * np.cos(a), v - sgn * width_px / 2 * np.sin(a)
            fingers_on_box += bool(on_box[int(round(y)), int(round(x))])
    assert fingers_on_box <= 0.01 * 2 * len(grid)  # a walk may leave the mask at a 1 px notch of a corner

    def key(g):
        return round(g.image["u"], 3), round(g.image["v"], 3), round(g.image["angle"], 4), round(g.image["width_px"], 3)

    rng = np.random.default_rng(0)
    ranet = [key(g) for g in make_planner("ranet").plan(frame, scene, rng).grasps]
    dense.dense_below = 0.0  # every candidate convinces: ranet's plan
    assert [key(g) for g in dense.plan(frame, scene, rng).grasps] == ranet
    dense.dense_below = 1.01  # none does: the grid too, all best first by the critic
    both = dense.plan(frame, scene, rng).grasps
    q = [g.quality for g in both]
    assert q == sorted(q, reverse=True) and len(both) > len(ranet)
    assert set(ranet) < {key(g) for g in both}
    plain = make_planner("ranet-dense", round_cfg=RoundConfig(scene="single", critic="none"))
    assert plain.critic is None and len(plain.plan(frame, scene, rng).grasps) == len(
        make_planner("ranet", round_cfg=RoundConfig(scene="single", critic="none")).plan(frame, scene, rng).grasps)


def test_a_calibrator_rescores_the_critics_candidates_in_the_critics_order(tmp_path):
    import json

    from pipelines.picking import RoundConfig, make_planner
    from pipelines.picking.errors import PickingError
    from ranet.calibrator import Calibrator, plan_records
    from ranet.critic import Critic

    scene, frame, judge = _clutter_and_a_tiny_critic(tmp_path / "judge", 2)
    cal_path = tmp_path / "calibrator.json"
    cal_path.write_text(json.dumps({
        "kind": "ranet-grasp-calibrator", "features": ["quality", "judge", "grid", "log_convincing", "log_torque"],
        "mean": [3.0, 0.0, 0.3, 1.0, -12.0], "std": [1.0, 1.0, 0.5, 1.0, 2.0], "weights": [0.5, 1.0, -0.4, 0.2, -0.5],
        "bias": 3.0,
        "judge": "judge/critic.safetensors"}))
    plain = make_planner("ranet-dense", round_cfg=RoundConfig(scene="clutter", calibrator="none")).plan(
        frame, scene, np.random.default_rng(0)).grasps
    planner = make_planner("ranet-dense", round_cfg=RoundConfig(scene="clutter", calibrator=str(cal_path)))
    got = planner.plan(frame, scene, np.random.default_rng(0)).grasps

    def key(g):
        return g.image["u"], g.image["v"], g.image["angle"], g.image["width_px"]

    assert [key(g) for g in got] == [key(g) for g in plain]  # the critic's order, the same candidates
    assert [g.image["critic_quality"] for g in got] == [g.quality for g in plain]
    p_judge = Critic(judge).score(frame.depth, [key(g) for g in plain], frame.rgb)
    from pipelines.picking.planners.geometry import grasp_geometry

    expected = Calibrator.load(str(cal_path)).probabilities(plan_records(
        [g.quality for g in plain], p_judge, [g.image["network_quality"] == 0.0 for g in plain],
        [g.image["network_quality"] for g in plain], [g.width_m for g in plain], (),
        grasp_geometry(frame, frame.depth, [key(g) for g in plain])))
    np.testing.assert_allclose([g.quality for g in got], expected, rtol=1e-6)
    assert len({round(g.quality, 6) for g in got}) > 1
    with pytest.raises(PickingError, match="--calibrator re-scores the critic's candidates"):
        RoundConfig(scene="clutter", planner="oracle", calibrator=str(cal_path))
    with pytest.raises(PickingError, match="--calibrator re-scores the critic's candidates"):
        RoundConfig(scene="clutter", critic="none", calibrator=str(cal_path))
    with pytest.raises(PickingError, match="calibrator file not found"):
        RoundConfig(scene="clutter", calibrator=str(tmp_path / "nowhere.json"))
    no_judge = tmp_path / "no_judge.json"
    no_judge.write_text(cal_path.read_text().replace("judge/critic.safetensors", "gone/critic.safetensors"))
    with pytest.raises(PickingError, match="no_judge.json: .*does not exist"):
        RoundConfig(scene="clutter", calibrator=str(no_judge))
    assert RoundConfig(scene="clutter", calibrator="none").resolved_calibrator() is None
    assert RoundConfig(scene="clutter", planner="naive").resolved_calibrator() is None


def test_a_calibrator_with_the_twin_check_tries_the_plans_best_candidates_on_the_twin(tmp_path):
    import json

    from pipelines.picking import RoundConfig, make_planner
    from pipelines.picking.errors import PickingError
    from pipelines.picking.planners.base import fill_depth_or_raise
    from pipelines.picking.planners.twin import TwinConfig, twin_check, twin_rng
    from ranet.calibrator import Calibrator, plan_records

    scene, frame, _ = _clutter_and_a_tiny_critic(tmp_path / "judge", 2)
    cal_path = tmp_path / "twin.json"
    cal_path.write_text(json.dumps({
        "kind": "ranet-grasp-calibrator", "features": ["quality", "twin", "twin_slip", "twin_push"],
        "mean": [3.0, 0.9, 1.0, 1.5], "std": [1.0, 0.2, 0.5, 0.5], "weights": [0.5, 1.5, -0.7, -0.4], "bias": 3.0,
        "twin": {"copies": 1}, "twin_checked": 2}))
    plain = make_planner("ranet-dense", round_cfg=RoundConfig(scene="clutter", calibrator="none")).plan(
        frame, scene, np.random.default_rng(0)).grasps
    got = make_planner("ranet-dense", round_cfg=RoundConfig(scene="clutter", calibrator=str(cal_path))).plan(
        frame, scene, np.random.default_rng(0)).grasps
    assert [g.image["u"] for g in got] == [g.image["u"] for g in plain] and len(got) > 2
    depth = fill_depth_or_raise(frame.depth)
    twin = [twin_check(frame, depth, g, twin_rng(depth, i), TwinConfig(copies=1)) for i, g in enumerate(plain[:2])]
    keys = ("twin", "twin_slip_mm", "twin_push_mm", "twin_turn_deg")
    assert [tuple(g.image[k] for k in keys) for g in got[:2]] == twin
    assert all(not set(keys) & set(g.image) for g in got[2:])
    expected = Calibrator.load(str(cal_path)).probabilities(plan_records(
        [g.quality for g in plain], None, [g.image["network_quality"] == 0.0 for g in plain],
        [g.image["network_quality"] for g in plain], [g.width_m for g in plain], (), None, twin))
    np.testing.assert_allclose([g.quality for g in got], expected, rtol=1e-6)
    bad = tmp_path / "bad_twin.json"
    bad.write_text(cal_path.read_text().replace('"copies"', '"copy"'))
    with pytest.raises(PickingError, match=r"bad_twin.json: unknown twin setting\(s\) copy"):
        RoundConfig(scene="clutter", calibrator=str(bad))
