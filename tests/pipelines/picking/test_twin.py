"""The twin of a depth image: it looks like what the camera saw, it weighs what its volume says, and a grasp tried
on it holds where one on the real object would and misses where there is nothing to hold."""

import math
from types import SimpleNamespace

import numpy as np
import pytest

from pipelines.picking.planners.twin import (
    NOT_CHECKED,
    PART_FILL,
    TWIN_TARGET,
    ArmTrials,
    TwinConfig,
    build_twin,
    convex_parts,
    twin_check,
    twin_config,
    twin_rng,
    twin_score,
)
from scenes.camera import Camera, project
from scenes.objects import GeomPart, ObjectSpec
from scenes.scene import CAMERA_NAME, IMAGE_SIZE, TABLE_TOP_Z, build_scene

BAR = ObjectSpec("bar", "box", (GeomPart("box", (0.04, 0.012, 0.015)),), 0.1, (0.5, 0.5, 0.5, 1.0))  # 80x24x30 mm


def _two_bars():
    other = ObjectSpec("other", "box", (GeomPart("box", (0.02, 0.02, 0.01)),), 0.1, (0.5, 0.5, 0.5, 1.0))
    scene = build_scene("clutter", 3, objects=[BAR, other])
    cam = Camera(scene.model, CAMERA_NAME, IMAGE_SIZE, IMAGE_SIZE)
    frame = cam.render(scene.data)
    cam.close()
    return scene, frame


def _across(scene, frame, body, width_m=0.04):
    """A grasp closing across the bar's 24 mm at its centre, its pads 12 mm below the top (as the planners place
    them), with its image point."""
    centre = scene.data.xpos[body].copy()
    y_axis = scene.data.xmat[body].reshape(3, 3)[:, 1]
    u, v = project(centre[None, :], frame.K, frame.T_world_cam)[0]
    yaw = math.atan2(y_axis[1], y_axis[0])
    yaw = (yaw + math.pi / 2) % math.pi - math.pi / 2
    return SimpleNamespace(position=np.array([centre[0], centre[1], 0.030 - 0.012]), yaw=yaw, width_m=width_m,
                           image={"u": float(u), "v": float(v)})


def test_the_twin_renders_the_depth_it_was_built_from_and_weighs_its_volume():
    scene, frame = _two_bars()
    g = _across(scene, frame, scene.objects[0].body_id)
    for columns in ("hull", "box", "convex", "slope", "parts", "boxparts"):
        cfg = TwinConfig(columns=columns, density=500.0)
        twin, target = build_twin(frame, frame.depth, g.image["u"], g.image["v"], cfg)
        cam = Camera(twin.model, CAMERA_NAME, IMAGE_SIZE, IMAGE_SIZE)
        seen = cam.render(twin.data)
        cam.close()
        np.testing.assert_allclose(seen.K, frame.K)
        diff = np.abs(seen.depth - frame.depth)
        assert np.median(diff) < 1e-4 and np.percentile(diff, 90) < 2e-3, columns
        assert twin.model.body(target).name == TWIN_TARGET
        mass = twin.model.body_subtreemass[target]
        assert abs(mass - 500.0 * 0.08 * 0.024 * 0.03) < 0.2 * 500.0 * 0.08 * 0.024 * 0.03, (columns, mass)
        # the other box is static (world geoms), the bar alone is free
        import mujoco

        m = twin.model
        free = [m.jnt_bodyid[j] for j in range(m.njnt) if m.jnt_type[j] == mujoco.mjtJoint.mjJNT_FREE]
        assert free == [target]
        static = [k for k in range(m.ngeom) if m.geom(k).name.startswith("twin_static")]
        assert static and all(m.geom_bodyid[k] == 0 for k in static)


def test_a_grasp_across_the_bar_holds_on_its_twin_and_one_off_the_objects_or_too_narrow_does_not():
    scene, frame = _two_bars()
    g = _across(scene, frame, scene.objects[0].body_id)
    cfg = TwinConfig(copies=2)
    assert twin_score(frame, frame.depth, g, np.random.default_rng(0), cfg) == 1.0
    narrow = SimpleNamespace(**{**vars(g), "width_m": 0.015})  # the fingers land on the bar's top
    assert twin_score(frame, frame.depth, narrow, np.random.default_rng(0), cfg) == 0.0
    table = SimpleNamespace(**{**vars(g), "image": {"u": 2.0, "v": 2.0}})  # the image's corner: the table
    assert twin_score(frame, frame.depth, table, np.random.default_rng(0), cfg) == 0.0
    # the slip: the bar held across its middle barely moves in the pads; nothing under the grasp is the worst slip
    check = twin_check(frame, frame.depth, g, np.random.default_rng(0), cfg)
    assert check.held == 1.0 and 0.0 < check.slip_mm < 2.0
    nothing = twin_check(frame, frame.depth, table, np.random.default_rng(0), cfg)
    assert nothing == NOT_CHECKED == (0.0, 30.0, 30.0, 90.0)
    # the push and the turn: a grasp 1 cm off the bar's centre along the closing direction is pushed further by the
    # closing fingers before it is held than the centred one; neither turns the bar much in the pads
    closing = np.array([math.cos(g.yaw), math.sin(g.yaw), 0.0])
    off = twin_check(frame, frame.depth, SimpleNamespace(**{**vars(g), "position": g.position + 0.01 * closing}),
                     np.random.default_rng(0), cfg)
    assert 0.0 < check.push_mm < off.push_mm - 2.0 < 30.0
    assert check.turn_deg < 5.0 and off.turn_deg < 10.0
    # same depth image, same moved copies
    a, b = twin_rng(frame.depth, 1).random(3), twin_rng(frame.depth.copy(), 1).random(3)
    assert np.array_equal(a, b) and not np.array_equal(a, twin_rng(frame.depth, 0).random(3))


def test_bad_twin_settings_name_the_file_and_the_valid_ones():
    from pipelines.picking.errors import PickingError

    assert twin_config(None) == TwinConfig()
    assert twin_config({"copies": 2}).copies == 2
    with pytest.raises(PickingError, match=r"cal.json: unknown twin setting\(s\) colour; valid: tile_px"):
        twin_config({"colour": 1}, "cal.json")
    assert twin_config({"hand": "arm"}).hand == "arm"
    assert twin_config({"neighbours": "free"}).neighbours == "free"
    assert twin_config({"columns": "slope", "underside": "mirror"}).underside == "mirror"
    assert twin_config({"columns": "parts", "underside": "mirror"}).columns == "parts"  # round 24
    assert twin_config({"columns": "boxparts", "slab": "none"}).slab == "none"
    for bad in ({"columns": "spheres"}, {"copies": "two"}, {"tile_px": 0}, {"density": None}, {"hand": "claw"},
                {"neighbours": "loose"}, {"underside": "mirror"}, {"columns": "slope", "underside": "guess"},
                {"slab": "floor"}, {"columns": "box", "underside": "mirror"}):
        with pytest.raises(PickingError, match="cal.json: bad twin settings"):
            twin_config(bad, "cal.json")


def test_the_twins_mass_sits_where_its_volume_is():
    # a hammer lying flat: a 90 x 16 x 12 mm handle and a 20 x 44 x 26 mm head at one end
    hammer = ObjectSpec("hammer", "box", (GeomPart("box", (0.045, 0.008, 0.006), pos=(0.0, 0.0, -0.007)),
                                          GeomPart("box", (0.010, 0.022, 0.013), pos=(0.05, 0.0, 0.0))),
                        0.1, (0.5, 0.5, 0.5, 1.0))
    scene = build_scene("single", 5, objects=[hammer])
    cam = Camera(scene.model, CAMERA_NAME, IMAGE_SIZE, IMAGE_SIZE)
    frame = cam.render(scene.data)
    cam.close()
    body = scene.objects[0].body_id
    true_com = scene.data.xipos[body].copy()
    u, v = project(scene.data.xpos[body][None, :], frame.K, frame.T_world_cam)[0]
    for columns in ("hull", "box"):
        twin, target = build_twin(frame, frame.depth, u, v, TwinConfig(columns=columns))
        assert np.linalg.norm(twin.data.xipos[target][:2] - true_com[:2]) < 0.005, columns


def test_the_arm_itself_grasps_the_bar_on_its_twin_and_on_the_true_scene_as_the_floating_gripper_does():
    import mujoco

    scene, frame = _two_bars()
    body = scene.objects[0].body_id
    g = _across(scene, frame, body)
    cfg = TwinConfig(copies=1, hand="arm")
    twin, target = build_twin(frame, frame.depth, g.image["u"], g.image["v"], cfg)
    trials = ArmTrials(twin)
    mujoco.mj_collision(twin.model, twin.data)  # the arm at the observation pose touches nothing, not even itself
    pairs = {frozenset((twin.model.geom(c.geom1).name, twin.model.geom(c.geom2).name))
             for c in twin.data.contact[:twin.data.ncon]}
    assert pairs == {frozenset(("table_top", "twin_slab"))}
    res = trials.trial(g.position, g.yaw, g.width_m, target)
    assert res.success and res.rise_m > 0.1 and res.slip_m < 0.002
    assert not trials.trial(g.position, g.yaw, 0.015, target).success  # the fingers land on the bar's top
    check = twin_check(frame, frame.depth, g, np.random.default_rng(0), cfg)
    assert check.held == 1.0 and check.slip_mm < 2.0
    # the same trial on the true scene (built on the arm's spec): the bar rises in the pads; every trial starts over
    true = ArmTrials(scene)
    z0 = scene.data.xpos[body][2]
    for _ in range(2):
        res = true.trial(g.position, g.yaw, g.width_m, body)
        assert res.success and res.slip_m < 0.002
    beside = true.trial(g.position + np.array([0.0, 0.0, 0.05]), g.yaw, g.width_m, body)  # pads above the bar
    assert not beside.success and beside.reason == "missed"
    true.trial(g.position, g.yaw, g.width_m, body)
    mujoco.mj_setState(scene.model, scene.data, true._state0, true._spec)
    mujoco.mj_forward(scene.model, scene.data)
    assert scene.data.xpos[body][2] == pytest.approx(z0)


def test_free_neighbours_stand_still_until_the_target_pushes_them():
    """``neighbours="free"``: the other box is a free body of its own that stays put at rest and is shoved along
    when the target is driven into it; with static neighbours the target passes through the other's columns."""
    import mujoco

    scene, frame = _two_bars()
    g = _across(scene, frame, scene.objects[0].body_id)
    other = scene.data.xpos[scene.objects[1].body_id][:2]
    moved = {}
    for neighbours in ("static", "free"):
        twin, target = build_twin(frame, frame.depth, g.image["u"], g.image["v"], TwinConfig(neighbours=neighbours))
        m, d = twin.model, twin.data
        bodies = [b for b in range(m.nbody) if m.body(b).name.startswith("twin_neighbour")]
        assert len(bodies) == (neighbours == "free")
        p0 = d.xpos.copy()
        mujoco.mj_step(m, d, nstep=250)
        assert np.abs(d.xpos - p0).max() < 5e-4, neighbours  # at rest, nothing moves
        towards = other - d.xpos[target][:2]
        dist = float(np.linalg.norm(towards))
        adr = m.jnt_dofadr[m.body_jntadr[target]]
        for _ in range(int(dist / 0.3 / m.opt.timestep)):  # drive the bar at 0.3 m/s to where the box stands
            d.qvel[adr:adr + 2] = 0.3 * towards / dist
            mujoco.mj_step(m, d)
        assert np.linalg.norm(d.xpos[target][:2] - p0[target][:2]) > 0.8 * dist, neighbours
        moved[neighbours] = [float(np.linalg.norm(d.xpos[b] - p0[b])) for b in bodies]
    assert moved["static"] == [] and moved["free"][0] > 0.02
    # the bar's grasp holds on either twin
    for neighbours in ("static", "free"):
        cfg = TwinConfig(copies=1, neighbours=neighbours)
        assert twin_score(frame, frame.depth, g, np.random.default_rng(0), cfg) == 1.0


def test_the_twins_object_given_a_mass_slips_more_the_heavier_it_is():
    """``target_mass`` (round 20's privileged ablation: the true object's mass) replaces the volume's mass: the
    35 g bar holds in the floating pads; at 5 kg it slides further, at 30 kg not every trial holds."""
    from pipelines.picking.errors import PickingError

    scene, frame = _two_bars()
    g = _across(scene, frame, scene.objects[0].body_id)
    cfg = TwinConfig(copies=2)
    check = {m: twin_check(frame, frame.depth, g, np.random.default_rng(0), cfg, target_mass=m)
             for m in (None, 0.03, 5.0, 30.0)}
    assert check[None].held == check[0.03].held == check[5.0].held == 1.0
    assert check[0.03].slip_mm < 2.0 and abs(check[0.03].slip_mm - check[None].slip_mm) < 0.5
    assert check[5.0].slip_mm > 3 * check[0.03].slip_mm
    assert check[30.0].held < 1.0 and check[30.0].slip_mm > check[5.0].slip_mm
    with pytest.raises(PickingError, match="target_mass"):
        twin_check(frame, frame.depth, g, np.random.default_rng(0), cfg, target_mass=0.0)


def test_set_body_mass_keeps_the_scene_where_it_was():
    """``mj_setConst`` moves the data to ``qpos0``; ``set_body_mass`` puts a settled pile back as it was."""
    from pipelines.picking.planners.twin import set_body_mass

    scene = build_scene("pile", 3, n_objects=3)
    body = scene.objects[0].body_id
    qpos, xpos = scene.data.qpos.copy(), scene.data.xpos.copy()
    inertia = scene.model.body_inertia[body].copy()
    set_body_mass(scene, body, 2 * float(scene.model.body_mass[body]))
    np.testing.assert_array_equal(scene.data.qpos, qpos)
    np.testing.assert_allclose(scene.data.xpos, xpos, atol=1e-12)
    np.testing.assert_allclose(scene.model.body_inertia[body], 2 * inertia)


def test_set_body_inertia_moves_the_mass_not_the_body_and_a_bar_weighted_at_one_end_turns_in_the_pads():
    """``set_body_inertia`` (round 24c's privileged ablation) puts a body's centre of mass, principal axes and
    moments where it is told, at its present pose, and leaves the pile where it was. A 500 g bar grasped across its
    middle does not turn in the pads; with its centre of mass 3 cm along it (its moments kept), the same grasp turns
    it (a little: the pads hold its flat sides with their whole faces)."""
    from pipelines.picking.planners.twin import check_trials, set_body_inertia, set_body_mass
    from pipelines.picking.trials import GraspTrials, TrialTiming, copy_scene

    scene = build_scene("pile", 3, n_objects=3)
    body = scene.objects[1].body_id
    qpos = scene.data.qpos.copy()
    target = scene.data.xipos[body] + np.array([0.01, -0.005, 0.002])
    turn = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]) @ scene.data.ximat[body].reshape(3, 3)
    set_body_inertia(scene, body, target, turn, np.array([1e-5, 2e-5, 3e-5]))
    np.testing.assert_array_equal(scene.data.qpos, qpos)
    np.testing.assert_allclose(scene.data.xipos[body], target, atol=1e-12)
    np.testing.assert_allclose(scene.data.ximat[body].reshape(3, 3), turn, atol=1e-9)
    np.testing.assert_allclose(scene.model.body_inertia[body], [1e-5, 2e-5, 3e-5])

    turned = {}
    for off in (0.0, 0.03):
        scene = build_scene("single", 5, objects=[BAR])
        cam = Camera(scene.model, CAMERA_NAME, IMAGE_SIZE, IMAGE_SIZE)
        g = _across(scene, cam.render(scene.data), scene.objects[0].body_id)
        cam.close()
        scene = copy_scene(scene, False)  # on the floating gripper's spec
        bar = scene.objects[0].body_id
        set_body_mass(scene, bar, 0.5)
        if off:
            along = scene.data.xmat[bar].reshape(3, 3)[:, 0]
            set_body_inertia(scene, bar, scene.data.xipos[bar] + off * along, scene.data.ximat[bar].reshape(3, 3),
                             scene.model.body_inertia[bar].copy())
        cfg = TwinConfig(copies=0)
        each = []
        check_trials(GraspTrials(scene, TrialTiming(lift_s=cfg.lift_s, hold_s=cfg.hold_s)), bar, g,
                     np.random.default_rng(0), cfg, each)
        assert each[0].success, off
        turned[off] = math.degrees(each[0].turn_rad)
    assert turned[0.0] < 0.02 and turned[0.03] > 0.15, turned  # the pads' whole faces hold the bar: it turns little


def test_a_twin_of_1px_columns_has_the_larger_arena_and_holds_the_bar():
    from pipelines.picking.planners.twin import FINE_ARENA_BYTES

    scene, frame = _two_bars()
    g = _across(scene, frame, scene.objects[0].body_id)
    fine, _ = build_twin(frame, frame.depth, g.image["u"], g.image["v"], TwinConfig(tile_px=1))
    coarse, _ = build_twin(frame, frame.depth, g.image["u"], g.image["v"], TwinConfig())
    assert fine.model.narena == FINE_ARENA_BYTES > coarse.model.narena
    assert fine.model.ngeom > 2 * coarse.model.ngeom  # four times the columns, less the slabs and the hand
    assert twin_score(frame, frame.depth, g, np.random.default_rng(0), TwinConfig(tile_px=1, copies=0)) == 1.0


def test_a_twin_with_the_true_neighbours_lets_its_columns_shove_them_only_with_their_touch_bits():
    """``build_twin(world=)`` (round 21's privileged ablation): the true other box in place of the twin's columns of
    it stands still at rest; the twin's bar driven into it shoves it with its columns when the box's geoms carry
    ``true_object_touch``'s bits, never with the thin slab it stands on (without the bits only the slab touches it);
    a grasp whose finger comes down on the box collides there as on the true scene; static neighbours are refused."""
    import mujoco

    from pipelines.picking.planners.twin import check_trials, true_object_touch
    from pipelines.picking.protocol import Failure
    from scenes.objects import add_object

    scene, frame = _two_bars()
    g = _across(scene, frame, scene.objects[0].body_id)
    o = scene.objects[1]
    q = scene.data.qpos[o.qpos_adr:o.qpos_adr + 7].copy()
    cfg = TwinConfig(neighbours="free")

    def world(touch):
        def add(spec):
            for geom in add_object(spec, o.spec, "true_other", q[:3], q[3:]).geoms:
                if touch:
                    geom.contype, geom.conaffinity = true_object_touch(cfg.hand).values()
        return add

    for touch in (True, False):
        twin, target = build_twin(frame, frame.depth, g.image["u"], g.image["v"], cfg, world=world(touch))
        m, d = twin.model, twin.data
        other = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "true_other")
        assert not any(m.body(b).name.startswith("twin_neighbour") for b in range(m.nbody))
        p0 = d.xpos.copy()
        mujoco.mj_step(m, d, nstep=250)
        assert np.abs(d.xpos - p0).max() < 5e-4, touch  # at rest, nothing moves (the box stands on the table)
        towards = d.xpos[other][:2] - d.xpos[target][:2]
        dist = float(np.linalg.norm(towards))
        adr = m.jnt_dofadr[m.body_jntadr[target]]
        touched = set()  # the bar's geoms that touched the box
        for _ in range(int(dist / 0.3 / m.opt.timestep)):
            d.qvel[adr:adr + 2] = 0.3 * towards / dist
            mujoco.mj_step(m, d)
            for c in d.contact[:d.ncon]:
                bodies = {int(m.geom_bodyid[c.geom1]), int(m.geom_bodyid[c.geom2])}
                if bodies == {target, other}:
                    touched |= {m.geom(k).name for k in (c.geom1, c.geom2) if m.geom_bodyid[k] == target}
        assert np.linalg.norm(d.xpos[other] - p0[other]) > 0.01, touch
        if touch:
            assert touched and all(n.startswith("twin_column") for n in touched), touched
        else:
            assert touched == {"twin_slab"}, touched
    # the left finger comes down on the true box's edge (on the true scene too); the twin's columns of the box,
    # kept a tile away from the bar's pixels, let it through
    from pipelines.picking.trials import GraspTrials, TrialTiming, copy_scene

    one = TwinConfig(neighbours="free", copies=0)
    result = {}
    for name, (sc, body) in {"twin": build_twin(frame, frame.depth, g.image["u"], g.image["v"], cfg),
                             "true neighbour": build_twin(frame, frame.depth, g.image["u"], g.image["v"], cfg,
                                                          world=world(True)),
                             "true scene": (copy_scene(scene, False), 0)}.items():
        trials = GraspTrials(sc, TrialTiming(lift_s=cfg.lift_s, hold_s=cfg.hold_s))
        each = []
        check_trials(trials, body or sc.objects[0].body_id, g, np.random.default_rng(0), one, each)
        result[name] = each[0].reason
    assert result == {"twin": "", "true neighbour": Failure.COLLISION, "true scene": Failure.COLLISION}
    with pytest.raises(ValueError, match="free neighbours"):
        build_twin(frame, frame.depth, g.image["u"], g.image["v"], TwinConfig(), world=world(True))


def test_a_rods_sloped_twin_with_the_mirror_underside_weighs_its_round_section_and_a_bars_its_full_one():
    """``columns="slope"``, ``underside="mirror"`` (round 22): a rod lying on the table (a 24 mm capsule) is seen as
    its top half; mirrored about its crest, its twin weighs about its round section (pi/4 of the square one that feet
    on the table give) and its material at the rod's sides stops short of the table; a flat-topped bar keeps its full
    section either way. Both render the depth they were built from."""

    r = 0.012
    rod = ObjectSpec("rod", "capsule", (GeomPart("capsule", (r, 0.04), quat=(0.7071068, 0.0, 0.7071068, 0.0)),),
                     0.1, (0.5, 0.5, 0.5, 1.0))
    mass = {}
    for name, obj in (("rod", rod), ("bar", BAR)):
        scene = build_scene("single", 5, objects=[obj])
        cam = Camera(scene.model, CAMERA_NAME, IMAGE_SIZE, IMAGE_SIZE)
        frame = cam.render(scene.data)
        cam.close()
        u, v = project(scene.data.xpos[scene.objects[0].body_id][None, :], frame.K, frame.T_world_cam)[0]
        for underside in ("table", "mirror"):
            twin, target = build_twin(frame, frame.depth, u, v, TwinConfig(columns="slope", underside=underside,
                                                                    density=2000.0))
            mass[name, underside] = float(twin.model.body_subtreemass[target])
            cam = Camera(twin.model, CAMERA_NAME, IMAGE_SIZE, IMAGE_SIZE)
            diff = np.abs(cam.render(twin.data).depth - frame.depth)
            cam.close()
            assert np.median(diff) < 1e-4 and np.percentile(diff, 95) < 3e-3, (name, underside)
            if name == "rod" and underside == "mirror":  # the lowest point of each piece far from the rod's axis
                m, d = twin.model, twin.data
                g0 = scene.model.body_geomadr[scene.objects[0].body_id]
                centre, along = scene.data.geom_xpos[g0], scene.data.geom_xmat[g0].reshape(3, 3)[:, 2]
                for k in range(m.ngeom):
                    if m.geom_bodyid[k] == target and m.geom(k).name.startswith("twin_column"):
                        adr, n = m.mesh_vertadr[m.geom_dataid[k]], m.mesh_vertnum[m.geom_dataid[k]]
                        verts = m.mesh_vert[adr:adr + n] @ d.geom_xmat[k].reshape(3, 3).T + d.geom_xpos[k]
                        off = (verts - centre)[:, :2]
                        far = np.abs(off @ np.array([-along[1], along[0]]) / np.linalg.norm(along[:2])) > 0.8 * r
                        if far.any():
                            assert verts[far, 2].min() - TABLE_TOP_Z > 0.004, k
    assert mass["rod", "mirror"] == pytest.approx(math.pi / 4 * mass["rod", "table"], rel=0.15)
    assert mass["bar", "mirror"] == pytest.approx(mass["bar", "table"], rel=0.02)


def test_a_slab_of_the_table_alone_is_out_of_the_fingers_way_and_the_bar_still_stands_and_holds():
    """``slab="table"`` (round 23): the thin slab a free twin object stands on touches the table and nothing else,
    so fingers pushed down through it meet only the columns; with ``slab="hand"`` (as before) they meet the slab too.
    Either way the bar stands still at rest and its grasp holds; with no slab (``slab="none"``) it stands on the table
    by its own columns, as still, and its grasp holds too."""
    import mujoco

    from robot.floating import FloatingGripper

    scene, frame = _two_bars()
    g = _across(scene, frame, scene.objects[0].body_id)
    met = {}
    for slab in ("hand", "table"):
        cfg = TwinConfig(neighbours="free", slab=slab)
        twin, target = build_twin(frame, frame.depth, g.image["u"], g.image["v"], cfg)
        m, d = twin.model, twin.data
        p0 = d.xpos.copy()
        mujoco.mj_step(m, d, nstep=250)
        assert np.abs(d.xpos - p0).max() < 5e-4, slab
        slab_geom = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "twin_slab")
        hand = FloatingGripper(m, d)
        hand.teleport((*g.position[:2], TABLE_TOP_Z), g.yaw, 0.0)  # the closed fingers down on the table
        mujoco.mj_forward(m, d)
        met[slab] = {m.geom(c.geom1 if c.geom2 == slab_geom else c.geom2).name for c in d.contact[:d.ncon]
                     if slab_geom in (c.geom1, c.geom2)}
        assert twin_score(frame, frame.depth, g, np.random.default_rng(0), TwinConfig(copies=1, neighbours="free",
                                                                                      slab=slab)) == 1.0
    assert any("finger" in n or "pad" in n for n in met["hand"]), met["hand"]
    assert met["table"] <= {"table_top", "floor"}, met["table"]
    # slab="none" (round 24g): no slab; the bar's own columns stand on the table, still, and its grasp holds
    cfg = TwinConfig(neighbours="free", slab="none")
    twin, target = build_twin(frame, frame.depth, g.image["u"], g.image["v"], cfg)
    m, d = twin.model, twin.data
    assert mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "twin_slab") == -1
    p0 = d.xpos.copy()
    mujoco.mj_step(m, d, nstep=250)
    assert np.abs(d.xpos - p0).max() < 5e-4
    table = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "table_top")
    assert any(table in (c.geom1, c.geom2) and target in (m.geom_bodyid[c.geom1], m.geom_bodyid[c.geom2])
               for c in d.contact[:d.ncon])
    assert twin_score(frame, frame.depth, g, np.random.default_rng(0), TwinConfig(copies=1, neighbours="free",
                                                                                  slab="none")) == 1.0


def test_convex_parts_split_an_angle_into_its_plates_and_keep_a_box_whole():
    """``convex_parts`` (round 24): the pixels of an L bracket seen from above (a 60 x 30 mm plate 5 mm thick and,
    along one end, a 5 x 30 mm wall 40 mm tall) fill half their one hull, so they are split, until each part fills
    ``PART_FILL`` of its own: the wall and the plate apart. A box's pixels fill their hull and stay one part."""
    px = 0.001
    xs, ys = np.meshgrid(np.arange(60) * px, np.arange(30) * px, indexing="ij")
    top = np.stack([xs.ravel(), ys.ravel(), np.where(xs.ravel() < 0.005, 0.040, 0.005)], axis=1)
    foot = top * np.array([1.0, 1.0, 0.0])
    parts = convex_parts(top, foot, top[:, 2] * px * px)
    assert 2 <= len(parts) <= 4
    assert sorted(np.concatenate(parts).tolist()) == list(range(len(top)))  # each pixel in one part
    wall = top[:, 0] < 0.005
    assert all(wall[idx].all() or not wall[idx].any() for idx in parts)  # no part spans the wall and the plate
    box = top.copy()
    box[:, 2] = 0.02
    assert len(convex_parts(box, foot, box[:, 2] * px * px)) == 1
    assert PART_FILL > 0.5


def test_the_parts_twin_of_a_bar_is_one_hull_that_holds_and_of_a_bracket_several():
    """``columns="parts"`` (round 24): the bar's twin is one convex mesh, which a grasp across it lifts and a grasp
    too narrow for it misses (as on the tile columns); a low angle bracket's twin is more than one. With
    ``columns="boxparts"`` the bar's twin is one box of the bar's size, and the grasp holds."""
    import mujoco

    scene, frame = _two_bars()
    g = _across(scene, frame, scene.objects[0].body_id)
    cfg = TwinConfig(columns="parts", copies=2)

    def meshes(twin, target):
        m = twin.model
        mesh = mujoco.mjtGeom.mjGEOM_MESH
        return sum(1 for k in range(m.ngeom) if m.geom_bodyid[k] == target and m.geom_type[k] == mesh)

    assert meshes(*build_twin(frame, frame.depth, g.image["u"], g.image["v"], cfg)) == 1
    assert twin_score(frame, frame.depth, g, np.random.default_rng(0), cfg) == 1.0
    # boxparts (round 24h): that hull as the box of its footprint, the bar's own 80 x 24 x 30 mm within a pixel
    twin, target = build_twin(frame, frame.depth, g.image["u"], g.image["v"], TwinConfig(columns="boxparts"))
    m = twin.model
    boxes = [k for k in range(m.ngeom) if m.geom_bodyid[k] == target and m.geom(k).name.startswith("twin_column")]
    assert len(boxes) == 1 and m.geom_type[boxes[0]] == mujoco.mjtGeom.mjGEOM_BOX
    np.testing.assert_allclose(sorted(2 * m.geom_size[boxes[0]]), [0.024, 0.03, 0.08], atol=0.003)
    assert twin_score(frame, frame.depth, g, np.random.default_rng(0), TwinConfig(columns="boxparts", copies=2)) == 1.0
    narrow = SimpleNamespace(**{**vars(g), "width_m": 0.015})
    assert twin_score(frame, frame.depth, narrow, np.random.default_rng(0), cfg) == 0.0
    bracket = ObjectSpec("bracket", "box", (GeomPart("box", (0.03, 0.015, 0.0025), pos=(0.0, 0.0, -0.0035)),
                                            GeomPart("box", (0.0025, 0.015, 0.006), pos=(-0.0275, 0.0, 0.0))),
                         0.1, (0.5, 0.5, 0.5, 1.0))  # a 60 x 30 mm plate 5 mm thick, a 12 mm wall at one end (a
    # step lower than the twin's edge_m, so that the twin sees one object)
    scene = build_scene("single", 5, objects=[bracket])
    cam = Camera(scene.model, CAMERA_NAME, IMAGE_SIZE, IMAGE_SIZE)
    frame = cam.render(scene.data)
    cam.close()
    u, v = project(scene.data.xpos[scene.objects[0].body_id][None, :], frame.K, frame.T_world_cam)[0]
    assert meshes(*build_twin(frame, frame.depth, u, v, cfg)) >= 2
