"""Collision checking from the observation (real MuJoCo scenes, the real camera, IK and physics): what the camera
sees is rejected before execution; what it cannot see is executed and the physics records it as a collision."""

import dataclasses

import mujoco
import numpy as np
import pytest

from pipelines.picking import GraspPose, ObservedCollision, PlanResult, Round, RoundConfig, gripper_boxes
from pipelines.picking.protocol import MIN_TCP_Z_M
from robot.model import load_arm_spec
from scenes.noise import apply_depth_noise
from scenes.objects import GeomPart, ObjectSpec, add_object
from scenes.scene import Scene, SceneObject, add_environment

PLATE_TOP_M = 0.06  # [m] under the hand's underside (tcp + 4.5 cm) at the hidden grasp: the hand passes over it
PLATE_EDGE_Y_M = 0.14  # [m] the plate's outer edge; the camera (y = 0) cannot see the table just beyond it


def _overhang_scene() -> Scene:
    """A plate on a wall near the view's edge, a small box under its outer edge that the overhead camera cannot
    see (the plate hides it in perspective), and a box in the open."""
    spec = load_arm_spec()
    add_environment(spec)
    box = mujoco.mjtGeom.mjGEOM_BOX
    spec.worldbody.add_geom(name="plate", type=box, size=[0.08, 0.04, 0.0025],
                            pos=[0.52, PLATE_EDGE_Y_M - 0.04, PLATE_TOP_M - 0.0025])
    spec.worldbody.add_geom(name="wall", type=box, size=[0.08, 0.005, 0.0275], pos=[0.52, 0.065, 0.0275])
    hidden = ObjectSpec("hidden", "box", (GeomPart("box", (0.015, 0.014, 0.01)),), 0.1, (0.8, 0.2, 0.2, 1))
    seen = ObjectSpec("seen", "box", (GeomPart("box", (0.02, 0.02, 0.02)),), 0.1, (0.2, 0.8, 0.2, 1))
    add_object(spec, hidden, "obj0", (0.535, 0.132, 0.01))
    add_object(spec, seen, "obj1", (0.50, -0.08, 0.02))
    m = spec.compile()
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, m.key("home").id)
    objects = [SceneObject(hidden, "obj0"), SceneObject(seen, "obj1")]
    for o in objects:
        o.body_id = m.body(o.body_name).id
        o.qpos_adr = int(m.jnt_qposadr[m.body_jntadr[o.body_id]])
    for _ in range(100):
        mujoco.mj_step(m, d)
    d.qvel[:] = 0.0
    mujoco.mj_forward(m, d)
    return Scene("overhang", m, d, objects)


# One finger of each lands on a box: the seen one, or the hidden one (the other finger on the empty table).
ON_SEEN = GraspPose(np.array([0.47, -0.08, 0.03]), 0.0, 0.05, 1.0)
ON_HIDDEN = GraspPose(np.array([0.50, PLATE_EDGE_Y_M + 0.012, 0.02]), 0.0, 0.05, 1.0)
AROUND_SEEN = GraspPose(np.array([0.50, -0.08, 0.018]), 0.0, 0.064, 1.0)  # the seen box between the open pads


class _Fixed:
    """A network planner (not privileged) that proposes the same grasps every time."""

    name = "fixed"

    def __init__(self, grasps):
        self.grasps = list(grasps)

    def plan(self, frame, view, rng):
        return PlanResult(list(self.grasps))


def _round(grasps, collision_check=None) -> Round:
    cfg = RoundConfig(scene="single", planner="naive", seed=0, max_attempts=1, collision_check=collision_check)
    return Round(cfg, planner=_Fixed(grasps), scene=_overhang_scene())


def test_the_gripper_boxes_are_the_robot_models():
    boxes = {b.name: b for b in gripper_boxes()}
    assert set(boxes) == {"hand_box", "left_finger_box", "right_finger_box", "left_pad", "right_pad"}
    for w in (0.0, 0.03, 0.08):  # the pads' inner faces are the opening apart, as the gripper's ctrl says
        left, right = boxes["left_pad"], boxes["right_pad"]
        inner = (left.centre_m[1] + left.opens * w / 2 - left.half_m[1]) - (
            right.centre_m[1] + right.opens * w / 2 + right.half_m[1])
        assert inner == pytest.approx(w, abs=1e-9)
    assert boxes["left_pad"].centre_m[2] + boxes["left_pad"].half_m[2] == pytest.approx(0.01)  # 1 cm below the tcp


def test_a_finger_inside_an_object_the_camera_sees_is_rejected():
    rnd = _round([ON_SEEN])
    try:
        frame = rnd.observe()
        check = ObservedCollision(frame)
        assert all(check.collides(ON_SEEN, None, w) for w in (0.05, 0.065, 0.08))
        assert not check.collides(AROUND_SEEN, None, 0.064)  # not so conservative that nothing passes
        res = rnd.run()
    finally:
        rnd.close()
    assert not res.attempts and res.stop_reason.startswith("no feasible grasp") and "collision" in res.stop_reason
    assert res.collision_check == "observed" and not res.ceiling


def test_a_finger_on_an_object_hidden_under_an_overhang_is_executed_and_recorded_as_a_collision():
    rnd = _round([ON_SEEN, ON_HIDDEN])
    try:
        frame = rnd.observe()
        seg = rnd.camera.render(rnd.scene.data, segmentation=True).segmentation
        assert not np.any(seg == rnd.scene.objects[0].body_id)  # the camera does not see it
        assert not ObservedCollision(frame).collides(ON_HIDDEN, None, ON_HIDDEN.width_m)
        [(_, mo)] = rnd.executor.motions([ON_HIDDEN], rnd.arm.q(), collides=lambda g, q, w: False)
        assert rnd.arm.in_collision(mo.q_grasp, ON_HIDDEN.width_m)  # the simulator would have known
        res = rnd.run()
    finally:
        rnd.close()
    [att] = res.attempts
    assert att.candidates_tried == 2 and not att.success and att.reason == "missed"
    assert att.diagnosis == "collision-on-approach"
    assert (att.object, att.shape, att.attribution) == ("obj0", "box", "touched")


def test_the_simulator_rule_rejects_the_hidden_collision_as_before():
    rnd = _round([ON_SEEN, ON_HIDDEN], collision_check="simulator")
    try:
        res = rnd.run()
    finally:
        rnd.close()
    assert not res.attempts and res.stop_reason.startswith("no feasible grasp (2 candidates: 2 collision")
    assert res.collision_check == "simulator"


def test_the_table_is_a_plane_the_fingers_may_not_reach_and_its_noise_is_no_obstacle():
    rnd = _round([])
    try:
        frame = rnd.observe()
    finally:
        rnd.close()
    noisy = dataclasses.replace(frame, depth=apply_depth_noise(frame.depth, "gaussian", np.random.default_rng(3)))
    empty = np.array([0.42, -0.14])  # nothing within the hand's reach (20 x 5 cm along x) but the table
    for f in (frame, noisy):
        check = ObservedCollision(f)
        assert not check.collides(GraspPose(np.array([*empty, MIN_TCP_Z_M]), 0.0, 0.08, 1.0))
        assert check.collides(GraspPose(np.array([*empty, 0.008]), 0.0, 0.08, 1.0))  # the pads below the table
