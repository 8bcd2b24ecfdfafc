"""The twin carved by other looks at the same moment (issue 25, round 17): an orbit camera sees the scene where its
pose says, the space under an arch's top is emptied by the views that see through it, what stands on the table
stays, and the carved twin still renders the overhead depth image it was built from."""

import mujoco
import numpy as np

from pipelines.picking.planners.twin import View, _columns, build_twin, carve, segment
from scenes.camera import Camera, deproject_image
from scenes.objects import GeomPart, ObjectSpec
from scenes.scene import CAMERA_NAME, IMAGE_SIZE, TABLE_TOP_Z, build_scene

# legs 10 x 40 x 40 mm at x = +-45 mm under a 100 x 40 x 8 mm top: 40 mm of empty space under the top's middle
ARCH = ObjectSpec("arch", "box", (GeomPart("box", (0.05, 0.02, 0.004), (0.0, 0.0, 0.044)),
                                  GeomPart("box", (0.005, 0.02, 0.02), (-0.045, 0.0, 0.02)),
                                  GeomPart("box", (0.005, 0.02, 0.02), (0.045, 0.0, 0.02))), 0.1, (0.5, 0.5, 0.5, 1))
LOOKAT = (0.5, 0.0, 0.03)


def _arch():
    scene = build_scene("clutter", 3, objects=[ARCH])
    o = scene.objects[0]  # standing on its legs at the workspace centre, turned by 20 degrees
    scene.data.qpos[o.qpos_adr:o.qpos_adr + 7] = [0.5, 0.01, TABLE_TOP_Z, np.cos(0.175), 0.0, 0.0, np.sin(0.175)]
    scene.data.qvel[:] = 0.0
    mujoco.mj_forward(scene.model, scene.data)
    cam = Camera(scene.model, CAMERA_NAME, IMAGE_SIZE, IMAGE_SIZE)
    frame = cam.render(scene.data, segmentation=True)
    cam.close()
    return scene, frame


def _looks(scene, elevation=-30.0):
    table = mujoco.mj_name2id(scene.model, mujoco.mjtObj.mjOBJ_BODY, "table")
    bodies = [o.body_id for o in scene.objects] + [table]
    out = []
    for azimuth in (0.0, 45.0, 90.0, 135.0, 180.0, 225.0, 270.0, 315.0):
        cam = Camera.orbit(scene.model, azimuth, elevation, 0.6, LOOKAT, 256, 256)
        frame = cam.render(scene.data, segmentation=True)
        cam.close()
        out.append((frame, View(frame.depth, frame.K, frame.T_world_cam,
                                np.isin(frame.segmentation, bodies)), table))
    return out


def test_an_orbit_camera_sees_the_table_and_the_object_where_its_pose_says():
    scene, top = _arch()
    body = scene.objects[0].body_id
    for frame, _, table in _looks(scene):
        pts = deproject_image(frame.depth, frame.K, frame.T_world_cam)
        on_table = frame.segmentation == table
        assert on_table.mean() > 0.3
        assert np.abs(pts[on_table][:, 2] - TABLE_TOP_Z).max() < 1e-4  # the table plane lies at its height
        seen = pts[frame.segmentation == body]
        assert len(seen) > 100  # and the arch is in the view, near where it stands
        assert np.linalg.norm(np.median(seen[:, :2], axis=0) - scene.data.xpos[body][:2]) < 0.05
        assert seen[:, 2].max() < 0.05 + 1e-3


def test_the_views_empty_the_space_under_the_arch_and_keep_its_legs_and_its_top():
    scene, frame = _arch()
    body = scene.objects[0].body_id
    pts = deproject_image(frame.depth, frame.K, frame.T_world_cam)
    labels = segment(pts[..., 2], 0.015)
    xy, _, h = _columns(pts, pts[..., 2], labels > 0, frame.depth / frame.K[0, 0], 2)
    assert abs(np.median(h) - 0.048) < 2e-3  # the camera sees the top at 48 mm
    R = scene.data.xmat[body].reshape(3, 3)
    local = (np.c_[xy, np.full(len(xy), TABLE_TOP_Z)] - scene.data.xpos[body]) @ R  # in the arch's frame
    middle, legs = np.abs(local[:, 0]) < 0.025, np.abs(local[:, 0]) > 0.042
    assert middle.sum() > 20 and legs.sum() > 10
    views = [v for _, v, _ in _looks(scene)]
    assert carve(xy, h, []) == [[(0.0, float(x))] for x in h]  # without views: solid to the table
    runs = carve(xy, h, views)
    for k in np.flatnonzero(middle):  # under the top's middle: the top alone (what a 30-degree look sees of the
        # 40 mm under it: up to 28 mm at its middle)
        assert len(runs[k]) == 1 and runs[k][0][0] > 0.02 and runs[k][0][1] == h[k], runs[k]
    for k in np.flatnonzero(legs):  # over a leg: solid down to the table
        assert runs[k][0][0] == 0.0 and sum(hi - lo for lo, hi in runs[k]) > 0.04, runs[k]
    kept = sum(hi - lo for r in runs for lo, hi in r) / h.sum()
    assert kept < 0.6  # of 48 mm columns, 8 mm top and 40 mm legs


def test_the_carved_twin_renders_the_overhead_depth_and_weighs_less():
    scene, frame = _arch()
    views = [v for _, v, _ in _looks(scene)]
    body = scene.objects[0].body_id
    u, v = np.argwhere(frame.segmentation == body).mean(axis=0)[::-1]
    volumes = []  # (mass [kg], height of the centre of mass [m]) without and with the views
    for looks in ([], views):
        twin, target = build_twin(frame, frame.depth, float(u), float(v), views=looks)
        cam = Camera(twin.model, CAMERA_NAME, IMAGE_SIZE, IMAGE_SIZE)
        seen = cam.render(twin.data)
        cam.close()
        diff = np.abs(seen.depth - frame.depth)
        assert np.median(diff) < 1e-4 and np.percentile(diff, 90) < 2e-3
        mujoco.mj_forward(twin.model, twin.data)
        volumes.append((float(twin.model.body_subtreemass[target]), float(twin.data.xipos[target][2])))
    (solid_kg, solid_z), (carved_kg, carved_z) = volumes
    assert carved_kg < 0.75 * solid_kg  # the twin weighs what is left of its volume (600 kg/m^3)
    assert carved_z > solid_z + 0.005  # and its centre of mass rises towards the top, where the material is


def test_a_calibrator_whose_twin_was_carved_by_views_is_refused_by_the_loop():
    import pytest

    from pipelines.picking.errors import PickingError
    from pipelines.picking.planners.twin import twin_config

    with pytest.raises(PickingError, match=r"cal\.json: its twin was carved by more looks"):
        twin_config({"copies": 6, "views": [[45.0, -45.0, 0.7]]}, "cal.json")
    assert twin_config({"copies": 2}, "cal.json").copies == 2
