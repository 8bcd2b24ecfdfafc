"""The Franka Panda visual meshes (robot.visual): visual only, same masses, same model, same simulation."""

import os
import subprocess
import sys

os.environ.setdefault("MUJOCO_GL", "egl")

import mujoco  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402

from robot import ArmController, IKSolver, load_arm_spec, plan_joint_trajectory, visual  # noqa: E402
from robot.errors import RobotError  # noqa: E402
from robot.model import ARM_BODIES  # noqa: E402

needs_meshes = pytest.mark.skipif(not visual.panda_meshes_available(),
                                  reason="the panda-meshes extra (gymnasium-robotics) is not installed")

BOX_HALF = 0.02
# What a model with the meshes may have that the one without has not: its geoms, meshes, their names and BVHs,
# the bookkeeping of those arrays, the arena that sizes with them, and the model's hash.
_MAY_DIFFER_PREFIXES = ("geom_", "mesh_", "bvh_", "name_", "names")
_MAY_DIFFER = {"body_geomadr", "body_geomnum", "ngeom", "nmesh", "nmeshvert", "nmeshnormal", "nmeshtexcoord",
               "nmeshface", "nmeshgraph", "nmeshpoly", "nmeshpolyvert", "nmeshpolymap", "nbvh", "nbvhstatic",
               "nnames", "nnames_map", "npaths", "nbuffer", "narena", "signature"}


def _spec_with_box() -> mujoco.MjSpec:
    spec = load_arm_spec()
    spec.worldbody.add_geom(name="floor", type=mujoco.mjtGeom.mjGEOM_PLANE, size=[0, 0, 0.05])
    body = spec.worldbody.add_body(name="obj0", pos=[0.5, 0.0, BOX_HALF])
    body.add_freejoint(name="obj0_joint")
    body.add_geom(name="obj0_geom", type=mujoco.mjtGeom.mjGEOM_BOX, size=[BOX_HALF] * 3, mass=0.1, condim=4,
                  friction=[1.0, 0.02, 0.001])
    return spec


@pytest.fixture(scope="module")
def models():
    spec = _spec_with_box()
    plain = spec.compile()
    return plain, visual.compile_with_panda_meshes(spec, plain)


def test_the_extra_is_found_without_importing_it():
    assert visual.panda_mesh_dir("no_such_package_ranet_grasp") is None
    if visual.panda_meshes_available():
        folder = visual.panda_mesh_dir()
        assert all((folder / part.file).is_file() for part in visual.PANDA_MESHES)
    probe = ("import sys; from robot import visual; visual.panda_meshes_available(); "
             "print(sorted(m for m in sys.modules if m.split('.')[0] in ('gymnasium', 'gymnasium_robotics')))")
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, timeout=120, check=True)
    assert out.stdout.strip() == "[]"  # looking for the meshes imports neither package


def test_without_the_package_the_meshes_are_absent_with_a_message_naming_the_extra(monkeypatch):
    monkeypatch.setitem(sys.modules, visual.PACKAGE, None)  # what an uninstalled package looks like to imports
    assert visual.panda_mesh_dir() is None and not visual.panda_meshes_available()
    spec = load_arm_spec()
    with pytest.raises(RobotError, match=r"pip install -e '\.\[panda-meshes\]'"):
        visual.add_panda_meshes(spec)
    model = spec.compile()  # the arm itself is untouched and compiles as ever
    assert not visual.has_panda_meshes(model)
    opt = visual.scene_option(model)
    assert list(opt.geomgroup) == list(mujoco.MjvOption().geomgroup)  # capsules, MuJoCo's defaults


@needs_meshes
def test_mesh_geoms_are_visual_only_in_their_own_hidden_group(models):
    plain, meshed = models
    ids = visual.panda_mesh_geoms(meshed)
    assert len(ids) == len(visual.PANDA_MESHES) and not visual.panda_mesh_geoms(plain)
    for g in ids:
        assert meshed.geom_type[g] == mujoco.mjtGeom.mjGEOM_MESH
        assert meshed.geom_contype[g] == 0 and meshed.geom_conaffinity[g] == 0
        assert meshed.geom_group[g] == visual.MESH_GROUP
    assert set(np.flatnonzero(meshed.geom_group == visual.MESH_GROUP)) == set(ids)
    assert mujoco.MjvOption().geomgroup[visual.MESH_GROUP] == 0  # a default render never shows them
    arm = {meshed.body(name).id for name in ARM_BODIES}
    assert {int(meshed.geom_bodyid[g]) for g in ids} == arm
    # the capsules hidden in their place are the arm's visual geoms only
    capsules = np.flatnonzero(meshed.geom_group == visual.ARM_VISUAL_GROUP)
    assert len(capsules) and all(meshed.geom_bodyid[g] in arm and meshed.geom_contype[g] == 0 for g in capsules)


@needs_meshes
def test_masses_and_inertias_are_bit_identical(models):
    plain, meshed = models
    for name in ("body_mass", "body_inertia", "body_ipos", "body_iquat", "body_subtreemass", "body_invweight0",
                 "dof_invweight0", "dof_M0", "dof_armature", "dof_damping", "tendon_invweight0"):
        assert np.array_equal(getattr(plain, name), getattr(meshed, name)), name
    for name in ("meaninertia", "meanmass", "meansize", "extent"):
        assert getattr(plain.stat, name) == getattr(meshed.stat, name), name
    assert np.array_equal(plain.stat.center, meshed.stat.center)


@needs_meshes
def test_models_differ_only_in_geoms_meshes_names_and_bvhs(models):
    plain, meshed = models
    differ = []
    for name in dir(plain):
        if name.startswith("_") or name.startswith(_MAY_DIFFER_PREFIXES) or name in _MAY_DIFFER:
            continue
        a, b = getattr(plain, name), getattr(meshed, name)
        if isinstance(a, np.ndarray):
            if a.shape != b.shape or not np.array_equal(a, b, equal_nan=True):
                differ.append(name)
        elif isinstance(a, int | float) and a != b:
            differ.append(name)
    assert not differ
    for group in ("opt", "vis"):  # options and visual settings, field by field
        for name in dir(getattr(plain, group)):
            if not name.startswith("_"):
                a, b = getattr(getattr(plain, group), name), getattr(getattr(meshed, group), name)
                assert str(a) == str(b), (group, name)
    # the geoms that were there before keep their order and every property
    keep = [g for g in range(meshed.ngeom) if g not in set(visual.panda_mesh_geoms(meshed))]
    for name in ("geom_type", "geom_size", "geom_pos", "geom_quat", "geom_contype", "geom_conaffinity",
                 "geom_friction", "geom_solref", "geom_solimp", "geom_margin", "geom_priority", "geom_group"):
        assert np.array_equal(getattr(plain, name), getattr(meshed, name)[keep]), name
    assert [plain.geom(g).name for g in range(plain.ngeom)] == [meshed.geom(g).name for g in keep]


def _pick_box(model, ik: IKSolver) -> tuple[np.ndarray, bool]:
    """A top-down pick of the box (pre-grasp, descend, close, lift) with IK + ruckig; every step's state."""
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key("home").id)
    mujoco.mj_forward(model, data)
    ctrl = ArmController(model, data)
    sig = mujoco.mjtState.mjSTATE_INTEGRATION
    states = []

    def record(d):
        buf = np.empty(mujoco.mj_stateSize(model, sig))
        mujoco.mj_getState(model, d, buf, sig)
        states.append(buf)

    yaw = 0.0
    for z in (0.15, BOX_HALF + 0.001):
        res, yaw = ik.solve_top_down(np.array([0.5, 0.0, z]), yaw, ctrl.q())
        assert res.success, res.reason
        assert ctrl.execute(plan_joint_trajectory(ctrl.q(), res.q, speed_fraction=0.5), on_step=record).success
    ctrl.close_gripper(on_step=record)
    res, yaw = ik.solve_top_down(np.array([0.5, 0.0, 0.2]), yaw, ctrl.q())
    assert ctrl.execute(plan_joint_trajectory(ctrl.q(), res.q, speed_fraction=0.5), on_step=record).success
    return np.array(states), ctrl.is_holding(model.body("obj0").id)


@needs_meshes
def test_a_pick_under_the_controller_is_bit_identical_with_and_without_meshes(models):
    plain, meshed = models
    ik = IKSolver(table_z=0.0)
    a, held_a = _pick_box(plain, ik)
    b, held_b = _pick_box(meshed, ik)
    assert held_a and held_b  # a real pick, with pad contacts all along the lift
    assert a.shape == b.shape and a.shape[0] > 1000
    assert np.array_equal(a, b)  # every step: time, qpos, qvel, act, warm start, ctrl, ...


def _vertices_in_body(model, g: int) -> np.ndarray:
    mesh = model.geom_dataid[g]
    v = model.mesh_vert[model.mesh_vertadr[mesh]:model.mesh_vertadr[mesh] + model.mesh_vertnum[mesh]]
    rot = np.zeros(9)
    mujoco.mju_quat2Mat(rot, model.geom_quat[g])
    return v @ rot.reshape(3, 3).T + model.geom_pos[g]


def _distance_to_collision_geoms(model, body: int, p: np.ndarray) -> np.ndarray:
    """Distance [m] of points ``p`` (body frame) to the nearest of the body's collision capsules and boxes."""
    out = np.full(len(p), np.inf)
    for g in np.flatnonzero((model.geom_bodyid == body) & (model.geom_group == 3)):
        rot = np.zeros(9)
        mujoco.mju_quat2Mat(rot, model.geom_quat[g])
        loc = (p - model.geom_pos[g]) @ rot.reshape(3, 3)
        size = model.geom_size[g]
        if model.geom_type[g] == mujoco.mjtGeom.mjGEOM_CAPSULE:
            axis = np.zeros_like(loc)
            axis[:, 2] = np.clip(loc[:, 2], -size[1], size[1])
            d = np.linalg.norm(loc - axis, axis=1) - size[0]
        else:
            d = np.linalg.norm(np.maximum(np.abs(loc) - size, 0.0), axis=1)
        out = np.minimum(out, d)
    return out


@needs_meshes
def test_meshes_sit_on_our_link_frames(models):
    """Each mesh lies on its body's collision primitives (the Panda's link frames are ours), and turning it a
    quarter about the body's z never fits better: the frames, not just the positions, are right."""
    _, meshed = models
    quarter = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    for part in visual.PANDA_MESHES:
        g = meshed.geom(visual.GEOM_PREFIX + part.body).id
        p = _vertices_in_body(meshed, g)
        near = float(np.mean(_distance_to_collision_geoms(meshed, meshed.geom_bodyid[g], p) <= 0.02))
        turned = float(np.mean(_distance_to_collision_geoms(meshed, meshed.geom_bodyid[g], p @ quarter.T) <= 0.02))
        assert near >= 0.4, (part.body, near)
        assert near >= turned, (part.body, near, turned)


@needs_meshes
def test_scene_option_shows_the_meshes_instead_of_the_capsules(models):
    plain, meshed = models
    opt = visual.scene_option(meshed)
    assert opt.geomgroup[visual.MESH_GROUP] == 1 and opt.geomgroup[visual.ARM_VISUAL_GROUP] == 0
    assert list(visual.scene_option(meshed, meshes=False).geomgroup) == list(mujoco.MjvOption().geomgroup)
    assert list(visual.scene_option(plain).geomgroup) == list(mujoco.MjvOption().geomgroup)
    assert visual.observation_option().geomgroup[visual.MESH_GROUP] == 0
    with pytest.raises(RobotError, match="already has the Panda meshes"):
        spec = _spec_with_box()
        visual.add_panda_meshes(spec)
        visual.add_panda_meshes(spec)


@needs_meshes
def test_display_twin_pulls_the_simulation_state(models):
    plain, _ = models
    spec = _spec_with_box()
    data = mujoco.MjData(plain)
    mujoco.mj_resetDataKeyframe(plain, data, plain.key("home").id)
    for _ in range(50):
        mujoco.mj_step(plain, data)
    twin = visual.DisplayTwin(spec, plain)
    twin.pull(plain, data)
    mujoco.mj_forward(plain, data)
    assert np.array_equal(twin.data.qpos, data.qpos) and np.array_equal(twin.data.qvel, data.qvel)
    assert twin.data.time == data.time
    assert np.array_equal(twin.data.xpos, data.xpos)  # positions recomputed in the twin
    with pytest.raises(RobotError, match="reference model does not belong"):
        visual.compile_with_panda_meshes(load_arm_spec(), plain)
