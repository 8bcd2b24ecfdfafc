"""The twin carved by other looks at the same moment (issue 25, rounds 17 and 19): an orbit camera sees the scene
where its pose says, the space under an arch's top is emptied by the views that see through it, what stands on the
table stays, and the carved twin still renders the overhead depth image it was built from. A look from under the table
sees the objects' undersides alone, and the grasped object's own look carves what lies under it from its twin."""

import math

import mujoco
import numpy as np
import pytest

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


# round 19 (docs/under): the true scene seen from under the table, through it
UNDER = (0.0, 89.0, 0.45, (0.5, 0.0, 0.0))  # as docs/under/run.py: 45 cm under the workspace centre, looking up


def _under(scene, bodies):
    cam = Camera.orbit(scene.model, *UNDER, 320, 320)
    depth = cam.render_depth(scene.data, bodies)
    view = View(depth, cam.K, cam.fixed_pose, np.ones(depth.shape, dtype=bool))
    cam.close()
    return view


def test_a_look_from_under_the_table_sees_the_objects_undersides_alone():
    scene, _ = _arch()
    body = scene.objects[0].body_id
    everything = _under(scene, None)  # the table's underside hides the rest
    pts = deproject_image(everything.depth, everything.K, everything.T_world_cam)
    centre = np.abs(pts[..., :2] - (0.5, 0.0)).max(axis=-1) < 0.15
    assert np.abs(pts[centre][:, 2] - (TABLE_TOP_Z - 0.05)).max() < 1e-3
    arch = _under(scene, [body])
    hit = arch.depth < 0.9 * arch.depth.max()  # elsewhere the far plane: nothing there
    pts = deproject_image(arch.depth, arch.K, arch.T_world_cam)[hit]
    assert 2000 < hit.sum() < 6000  # 100 x 40 mm at about 1.2 mm a pixel
    assert abs(np.percentile(pts[:, 2], 5) - TABLE_TOP_Z) < 2e-3  # the legs' feet
    assert abs(np.median(pts[:, 2]) - 0.040) < 2e-3  # the top's underside, 40 mm up, over most of it
    R = scene.data.xmat[body].reshape(3, 3)
    local = (pts - scene.data.xpos[body]) @ R
    assert np.abs(local[:, 0]).max() < 0.052 and np.abs(local[:, 1]).max() < 0.022  # where the arch stands


def test_the_under_look_carves_the_arch_to_its_top_and_legs():
    scene, frame = _arch()
    pts = deproject_image(frame.depth, frame.K, frame.T_world_cam)
    labels = segment(pts[..., 2], 0.015)
    xy, _, h = _columns(pts, pts[..., 2], labels > 0, frame.depth / frame.K[0, 0], 2)
    body = scene.objects[0].body_id
    R = scene.data.xmat[body].reshape(3, 3)
    local = (np.c_[xy, np.full(len(xy), TABLE_TOP_Z)] - scene.data.xpos[body]) @ R
    middle, legs = np.abs(local[:, 0]) < 0.035, np.abs(local[:, 0]) > 0.042
    runs = carve(xy, h, [_under(scene, [o.body_id for o in scene.objects])])
    for k in np.flatnonzero(middle):  # the look from under sees all 40 mm under the top: the top alone is left
        assert len(runs[k]) == 1 and runs[k][0][0] > 0.035 and runs[k][0][1] == h[k], runs[k]
    solid = [runs[k] == [(0.0, h[k])] for k in np.flatnonzero(legs)]
    # over the legs: solid to the table (a perspective look from 45 cm nicks a few columns at their edges, where a
    # level projects past the leg)
    assert np.mean(solid) > 0.9, np.mean(solid)
    for k in np.flatnonzero(legs):
        assert runs[k][0][0] == 0.0 and sum(hi - lo for lo, hi in runs[k]) > 0.8 * h[k], runs[k]


def test_the_under_look_puts_each_pixels_foot_on_the_arch_underside_and_its_sloped_twin_weighs_so():
    """``view_underside`` (round 22b): per overhead pixel, the height of the underside the look from under saw on its
    ray: 40 mm under the arch's top, on the table under its legs, the top less a millimetre where the look shows
    nothing (another object's pixels). The arch's sloped twin with that look weighs its top and legs, not the block."""
    from pipelines.picking.planners.twin import MIN_THICKNESS_M, TwinConfig, view_underside

    scene, frame = _arch()
    pts = deproject_image(frame.depth, frame.K, frame.T_world_cam)
    mask = segment(pts[..., 2], 0.015) > 0
    body = scene.objects[0].body_id
    local = (pts - scene.data.xpos[body]) @ scene.data.xmat[body].reshape(3, 3)
    middle = mask & (np.abs(local[..., 0]) < 0.035) & (np.abs(local[..., 1]) < 0.015)
    legs = mask & (np.abs(local[..., 0]) > 0.044) & (np.abs(local[..., 1]) < 0.015)
    look = _under(scene, [body])
    foot = view_underside(pts, mask, [look])
    assert np.median(foot[middle]) == pytest.approx(0.040, abs=2e-3)
    assert np.median(foot[legs]) < 2e-3 and foot[~mask].max() == 0.0
    nothing = View(np.full_like(look.depth, 1e3), look.K, look.T_world_cam, look.known)
    none = view_underside(pts, mask, [nothing])
    np.testing.assert_allclose(none[mask], np.maximum(pts[..., 2][mask] - TABLE_TOP_Z - MIN_THICKNESS_M, 0.0))
    u, v = np.argwhere(middle)[len(np.argwhere(middle)) // 2][::-1]
    mass = {}
    for name, views in (("table", None), ("look", [look])):
        twin, target = build_twin(frame, frame.depth, float(u), float(v), TwinConfig(columns="slope"), (), views)
        mass[name] = float(twin.model.body_subtreemass[target])
    assert mass["look"] < 0.6 * mass["table"]  # the block of air under the top is gone


PLATE = ObjectSpec("plate", "box", (GeomPart("box", (0.05, 0.05, 0.004)),), 0.05, (0.7, 0.5, 0.5, 1))
BLOCK = ObjectSpec("block", "box", (GeomPart("box", (0.02, 0.02, 0.015)),), 0.05, (0.5, 0.7, 0.5, 1))


def test_the_grasped_objects_own_look_carves_what_lies_under_it_from_its_twin():
    scene = build_scene("clutter", 3, objects=[PLATE, BLOCK])
    plate, block = scene.objects  # a 100 x 100 x 8 mm plate lying flat on a 40 x 40 x 30 mm block
    for o, z in ((plate, 0.034), (block, 0.015)):
        scene.data.qpos[o.qpos_adr:o.qpos_adr + 7] = [0.5, 0.0, TABLE_TOP_Z + z, 1.0, 0.0, 0.0, 0.0]
    scene.data.qvel[:] = 0.0
    mujoco.mj_forward(scene.model, scene.data)
    cam = Camera(scene.model, CAMERA_NAME, IMAGE_SIZE, IMAGE_SIZE)
    frame = cam.render(scene.data, segmentation=True)
    cam.close()
    assert not np.isin(frame.segmentation, [block.body_id]).any()  # the camera sees the plate alone
    u, v = np.argwhere(frame.segmentation == plate.body_id).mean(axis=0)[::-1]
    both, alone = _under(scene, [plate.body_id, block.body_id]), _under(scene, [plate.body_id])
    kg = []
    for views, target_views in (((), None), ([both], None), ([both], [alone])):
        twin, target = build_twin(frame, frame.depth, float(u), float(v), views=views, target_views=target_views)
        kg.append(float(twin.model.body_subtreemass[target]))
    solid, enveloped, own = kg
    assert enveloped < 0.6 * solid  # the look at both empties the space under the plate beside the block
    assert own < 0.85 * enveloped  # and the plate's own look the block's column too


ROD = ObjectSpec("rod", "cylinder", (GeomPart("cylinder", (0.02, 0.05), (0.0, 0.0, 0.0), (0.7071068, 0.7071068, 0.0,
                                                                                           0.0)),), 0.05, (0.6,) * 4)


def test_a_convex_twin_with_its_feet_on_the_seen_underside_is_round_where_the_rod_is():
    from pipelines.picking.planners.twin import TwinConfig

    scene = build_scene("clutter", 3, objects=[ROD])
    rod = scene.objects[0]  # a 40 mm rod lying along y at the workspace centre
    scene.data.qpos[rod.qpos_adr:rod.qpos_adr + 7] = [0.5, 0.0, TABLE_TOP_Z + 0.02, 1.0, 0.0, 0.0, 0.0]
    scene.data.qvel[:] = 0.0
    mujoco.mj_forward(scene.model, scene.data)
    cam = Camera(scene.model, CAMERA_NAME, IMAGE_SIZE, IMAGE_SIZE)
    frame = cam.render(scene.data, segmentation=True)
    cam.close()
    u, v = np.argwhere(frame.segmentation == rod.body_id).mean(axis=0)[::-1]
    look = _under(scene, [rod.body_id])
    feet = []  # the height [m] of the twin's lowest material, per 4 mm band across the rod, without and with the look
    for views in ((), [look]):
        twin, target = build_twin(frame, frame.depth, float(u), float(v), TwinConfig(columns="convex"), views=views)
        m, d = twin.model, twin.data
        [k] = [k for k in range(m.ngeom) if m.geom(k).name == "twin_hull"]
        mesh = m.geom_dataid[k]
        local = m.mesh_vert[m.mesh_vertadr[mesh]:m.mesh_vertadr[mesh] + m.mesh_vertnum[mesh]]
        world = local @ d.geom_xmat[k].reshape(3, 3).T + d.geom_xpos[k]
        band = np.floor((world[:, 0] - 0.5) / 0.004).astype(int)
        feet.append({b: float(world[band == b, 2].min()) for b in range(-5, 5) if (band == b).any()})
    flat, round_ = feet
    assert len(round_) >= 9 and max(flat.values()) < 1e-3, flat  # without the look: a flat bottom on the table
    for b, z in round_.items():  # with it: the rod's own underside across its width (less the 3 mm carving margin
        inner = min(abs(b), abs(b + 1)) * 0.004  # and a 2 mm level), lowest at the band's side nearest the axis
        true = 0.02 - math.sqrt(max(0.02 ** 2 - inner ** 2, 0.0))
        assert true - 0.0065 < z < true + 0.001, (b, z, true)
    assert min(round_[-5], round_[4]) > 0.0015  # at its sides its material starts well above the table
