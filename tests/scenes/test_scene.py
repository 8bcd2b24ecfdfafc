import math

import mujoco
import numpy as np
import pytest

from scenes.camera import (
    Camera,
    deproject,
    deproject_image,
    image_angle_to_world_yaw,
    intrinsics_from_fovy,
    mask_extent,
    mask_extents,
    project,
    world_height_image,
    world_yaw_to_image_angle,
)
from scenes.errors import SceneError
from scenes.objects import generate_object
from scenes.scene import CAMERA_NAME, IMAGE_SIZE, SCENES, TABLE_TOP_Z, build_scene


@pytest.mark.parametrize("name", sorted(SCENES))
def test_every_scene_compiles_and_steps_one_second_without_warnings(name):
    scene = build_scene(name, rng=np.random.default_rng(0), n_objects=None if name == "single" else 2)
    m, d = scene.model, scene.data
    for _ in range(int(1.0 / m.opt.timestep)):
        mujoco.mj_step(m, d)
    assert all(d.warning[i].number == 0 for i in range(len(d.warning))), [
        (mujoco.mjtWarning(i).name, d.warning[i].number) for i in range(len(d.warning)) if d.warning[i].number
    ]
    assert np.all(np.isfinite(d.qpos))
    assert all(scene.on_table(o) for o in scene.objects)


def test_unknown_scene_lists_valid_names():
    with pytest.raises(SceneError, match="valid scenes: clutter, packed, pile, single"):
        build_scene("kitchen")


@pytest.mark.parametrize("n", [0, -1])
def test_non_positive_object_count_is_rejected(n):
    with pytest.raises(SceneError, match="positive"):
        build_scene("clutter", n_objects=n)


def test_clutter_places_requested_number_of_objects_in_workspace():
    scene = build_scene("clutter", rng=3, n_objects=3)
    assert len(scene.objects) == 3
    for o in scene.objects:
        p, _ = scene.object_pose(o)
        assert abs(p[0] - 0.5) < 0.2 and abs(p[1]) < 0.2 and p[2] > TABLE_TOP_Z - 0.01


def test_same_seed_gives_identical_scene():
    a = build_scene("clutter", rng=7, n_objects=3)
    b = build_scene("clutter", rng=7, n_objects=3)
    np.testing.assert_array_equal(a.data.qpos, b.data.qpos)


def test_intrinsics_from_fovy():
    K = intrinsics_from_fovy(90.0, 200, 100)
    assert K[0, 0] == pytest.approx(50.0)
    assert K[1, 1] == pytest.approx(50.0)
    assert K[0, 2] == pytest.approx(99.5)


def test_deprojecting_object_centre_pixel_lands_near_truth():
    box = generate_object(np.random.default_rng(1), shape="box")
    scene = build_scene("single", rng=0, objects=[box])
    cam = Camera(scene.model, CAMERA_NAME, IMAGE_SIZE, IMAGE_SIZE)
    frame = cam.render(scene.data, segmentation=True)
    obj = scene.objects[0]
    p, R = scene.object_pose(obj)
    pts = np.asarray(box.points_local) @ R.T + p
    top = pts[:, 2].max()
    u, v = project(np.array([[p[0], p[1], top]]), frame.K, frame.T_world_cam)[0]
    ui, vi = int(round(u)), int(round(v))
    assert frame.segmentation[vi, ui] == obj.body_id
    q = deproject(u, v, float(frame.depth[vi, ui]), frame.K, frame.T_world_cam)
    # The box's top face is flat: the deprojected point must be the top centre within a few mm.
    assert np.linalg.norm(q[:2] - p[:2]) < 0.004
    assert abs(q[2] - top) < 0.004
    assert frame.rgb.dtype == np.uint8 and frame.rgb.shape == (IMAGE_SIZE, IMAGE_SIZE, 3)
    assert frame.depth.dtype == np.float32
    cam.close()


def test_arm_in_observe_pose_is_out_of_view_and_image_axes_match_convention():
    from pipelines.picking import OBSERVE_Q
    from robot.controller import ArmController
    from robot.model import ARM_BODIES

    scene = build_scene("single", rng=0)
    arm = ArmController(scene.model, scene.data)
    arm.set_q(np.asarray(OBSERVE_Q))
    mujoco.mj_forward(scene.model, scene.data)
    cam = Camera(scene.model, CAMERA_NAME, IMAGE_SIZE, IMAGE_SIZE)
    frame = cam.render(scene.data, segmentation=True)
    arm_bodies = {mujoco.mj_name2id(scene.model, mujoco.mjtObj.mjOBJ_BODY, n) for n in ARM_BODIES}
    assert not np.isin(frame.segmentation, list(arm_bodies)).any()
    # image u grows towards world -y, v towards world -x
    a = deproject(100, 100, 0.7, frame.K, frame.T_world_cam)
    b = deproject(110, 100, 0.7, frame.K, frame.T_world_cam)
    c = deproject(100, 110, 0.7, frame.K, frame.T_world_cam)
    assert b[1] < a[1] and abs(b[0] - a[0]) < 1e-9
    assert c[0] < a[0] and abs(c[1] - a[1]) < 1e-9
    cam.close()


@pytest.mark.parametrize("yaw", [0.0, 0.3, -1.2, math.pi / 2])
def test_image_angle_world_yaw_round_trip(yaw):
    scene = build_scene("single", rng=0)
    cam = Camera(scene.model, CAMERA_NAME, IMAGE_SIZE, IMAGE_SIZE)
    frame = cam.render(scene.data)
    ang = world_yaw_to_image_angle(yaw, frame.T_world_cam)
    assert -math.pi / 2 < ang <= math.pi / 2
    back = image_angle_to_world_yaw(ang, frame.T_world_cam)
    assert math.isclose(math.cos(2 * back), math.cos(2 * yaw), abs_tol=1e-9)
    assert math.isclose(math.sin(2 * back), math.sin(2 * yaw), abs_tol=1e-9)
    # a world direction projected into the image agrees with the angle's convention
    p0 = np.array([0.5, 0.0, 0.0])
    p1 = p0 + 0.05 * np.array([math.cos(yaw), math.sin(yaw), 0.0])
    (u0, v0), (u1, v1) = project(np.stack([p0, p1]), frame.K, frame.T_world_cam)
    img_dir = math.atan2(-(v1 - v0), u1 - u0)
    assert math.isclose(math.cos(2 * img_dir), math.cos(2 * ang), abs_tol=1e-6)
    cam.close()


def test_viewpoint_cameras_see_what_the_free_cameras_see():
    """The MJCF's perspective and side cameras render exactly the free cameras of the same parameters (replay's
    fallback for older logs)."""
    import mujoco

    from pipelines.recording.views import VIRTUAL_CAMERAS, View
    from scenes.scene import SCENE_VIEWS

    scene = build_scene("single", 0)
    renderer = mujoco.Renderer(scene.model, 60, 80)
    try:
        for name in SCENE_VIEWS:
            cam = mujoco.mj_name2id(scene.model, mujoco.mjtObj.mjOBJ_CAMERA, name)
            assert cam > 0  # the overhead camera stays camera 0
            View(name, cam_id=cam).update(renderer, scene.data)
            fixed = renderer.render().astype(int)
            View(name, free=VIRTUAL_CAMERAS[name]).update(renderer, scene.data)
            assert np.abs(fixed - renderer.render().astype(int)).max() <= 2
            assert fixed.std() > 5
    finally:
        renderer.close()


def _walk(mask, u, v, du, dv, max_px):
    """The boundary walk written out step by step (the definition mask_extents vectorises)."""
    H, W = mask.shape
    out = []
    for sgn in (1.0, -1.0):
        t = 0.0
        while t < max_px:
            x, y = int(round(u + sgn * (t + 0.5) * du)), int(round(v + sgn * (t + 0.5) * dv))
            if not (0 <= x < W and 0 <= y < H) or not mask[y, x]:
                break
            t += 0.5
        out.append(t)
    return out


def test_height_image_and_mask_extents_on_a_rendered_clutter_scene():
    scene = build_scene("clutter", rng=3)
    cam = Camera(scene.model, CAMERA_NAME, IMAGE_SIZE, IMAGE_SIZE)
    frame = cam.render(scene.data)
    cam.close()
    z = world_height_image(frame.depth, frame.K, frame.T_world_cam)
    np.testing.assert_allclose(z, deproject_image(frame.depth, frame.K, frame.T_world_cam)[..., 2], atol=1e-12)
    above = z > TABLE_TOP_Z + 0.004
    assert 0 < above.sum() < above.size
    rng = np.random.default_rng(0)
    vs, us = np.nonzero(above)
    angles = np.linspace(-math.pi / 2, math.pi / 2, 37)
    for i in rng.choice(len(us), 12, replace=False):
        u, v = float(us[i]) + rng.uniform(-0.5, 0.5), float(vs[i]) + rng.uniform(-0.5, 0.5)
        ext = mask_extents(above, u, v, np.cos(angles), -np.sin(angles), 40)
        for k, a in enumerate(angles):
            assert list(ext[k]) == _walk(above, u, v, math.cos(a), -math.sin(a), 40)
    # at the border and off the mask
    assert mask_extent(above, -3.0, -3.0, 1.0, 0.0, 40) == (0.0, 0.0)
    full = np.ones((20, 20), bool)
    assert mask_extent(full, 10.0, 10.0, 1.0, 0.0, 4) == (4.0, 4.0)  # capped at max_px
    assert mask_extent(full, 10.0, 10.0, 1.0, 0.0, 40) == tuple(_walk(full, 10.0, 10.0, 1.0, 0.0, 40))
