"""The arm MJCF: kinematics against the Panda's modified DH parameters, names, limits, home keyframe."""

import os

os.environ.setdefault("MUJOCO_GL", "egl")

import mujoco  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402

from robot import model as rm  # noqa: E402

# (a_{i-1}, d_i, alpha_{i-1}) of joints 1..7 (Craig's modified DH).
DH = [
    (0.0, 0.333, 0.0),
    (0.0, 0.0, -np.pi / 2),
    (0.0, 0.316, np.pi / 2),
    (0.0825, 0.0, np.pi / 2),
    (-0.0825, 0.384, -np.pi / 2),
    (0.0, 0.0, np.pi / 2),
    (0.088, 0.0, np.pi / 2),
]


def _rot_x(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[1, 0, 0, 0], [0, c, -s, 0], [0, s, c, 0], [0, 0, 0, 1.0]])


def _rot_z(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0, 0], [s, c, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1.0]])


def _trans(x=0.0, z=0.0):
    t = np.eye(4)
    t[0, 3], t[2, 3] = x, z
    return t


def dh_tcp(q):
    """World pose (4x4) of the tcp from the DH chain, flange, hand rotation and tcp offset."""
    t = np.eye(4)
    for (a, d, alpha), qi in zip(DH, q, strict=True):
        t = t @ _rot_x(alpha) @ _trans(x=a) @ _rot_z(qi) @ _trans(z=d)
    return t @ _trans(z=0.107) @ _rot_z(-np.pi / 4) @ _trans(z=0.1034)


@pytest.fixture(scope="module")
def arm():
    model = mujoco.MjModel.from_xml_path(str(rm.ARM_XML))
    return model, mujoco.MjData(model)


def test_fk_matches_dh_chain(arm):
    model, data = arm
    rng = np.random.default_rng(0)
    tcp = model.site(rm.TCP_SITE).id
    for _ in range(20):
        q = rng.uniform(rm.JOINT_LOWER, rm.JOINT_UPPER)
        data.qpos[:7] = q
        mujoco.mj_kinematics(model, data)
        expected = dh_tcp(q)
        np.testing.assert_allclose(data.site_xpos[tcp], expected[:3, 3], atol=1e-6)
        np.testing.assert_allclose(data.site_xmat[tcp].reshape(3, 3), expected[:3, :3], atol=1e-6)


def test_ready_pose_is_top_down(arm):
    model, data = arm
    data.qpos[:7] = rm.READY_Q
    mujoco.mj_kinematics(model, data)
    rot = data.site_xmat[model.site("tcp").id].reshape(3, 3)
    np.testing.assert_allclose(rot[:, 2], [0, 0, -1], atol=1e-9)  # approach points down


def test_names_limits_and_actuators(arm):
    model, _ = arm
    for name in (*rm.ARM_BODIES,):
        assert model.body(name).id >= 0
    for i, name in enumerate(rm.ARM_JOINTS):
        np.testing.assert_allclose(model.joint(name).range, [rm.JOINT_LOWER[i], rm.JOINT_UPPER[i]])
    for name in rm.FINGER_JOINTS:
        np.testing.assert_allclose(model.joint(name).range, [0.0, 0.04])
    force = [model.actuator(a).forcerange[1] for a in rm.ARM_ACTUATORS]
    np.testing.assert_allclose(force, [87, 87, 87, 87, 12, 12, 12])
    grip = model.actuator(rm.GRIPPER_ACTUATOR)
    np.testing.assert_allclose(grip.ctrlrange, [0.0, rm.GRIPPER_MAX_WIDTH_M])
    assert grip.forcerange[1] == pytest.approx(rm.GRIPPER_FORCE_N)
    for pad in rm.PAD_GEOMS:
        assert model.geom(pad).condim[0] == 4
    assert model.opt.integrator == mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    assert model.opt.cone == mujoco.mjtCone.mjCONE_ELLIPTIC
    assert model.ngeom > 0 and not any(model.geom_type == mujoco.mjtGeom.mjGEOM_PLANE)


def test_home_keyframe(arm):
    model, _ = arm
    key = model.key("home")
    np.testing.assert_allclose(key.qpos[:7], rm.READY_Q, atol=1e-8)
    np.testing.assert_allclose(key.ctrl[:7], rm.READY_Q, atol=1e-8)
    assert key.ctrl[7] == pytest.approx(rm.GRIPPER_MAX_WIDTH_M)


def test_home_is_stable_for_one_second(arm):
    model, _ = arm
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key("home").id)
    mujoco.mj_forward(model, data)
    tcp = model.site("tcp").id
    start = data.site_xpos[tcp].copy()
    for _ in range(int(1.0 / model.opt.timestep)):
        mujoco.mj_step(model, data)
    mujoco.mj_kinematics(model, data)
    assert all(w.number == 0 for w in data.warning)
    assert np.linalg.norm(data.site_xpos[tcp] - start) < 1e-3
    np.testing.assert_allclose(data.qpos[:7], rm.READY_Q, atol=1e-3)
    assert sum(data.qpos[7:9]) == pytest.approx(rm.GRIPPER_MAX_WIDTH_M, abs=1e-3)


def test_spec_accepts_objects_and_keeps_home_keyframe():
    spec = rm.load_arm_spec()
    rm.add_table_plane(spec)
    body = spec.worldbody.add_body(name="obj0", pos=[0.5, 0.0, 0.02])
    body.add_freejoint(name="obj0_joint")
    body.add_geom(type=mujoco.mjtGeom.mjGEOM_BOX, size=[0.02] * 3, mass=0.1)
    model = spec.compile()
    key = model.key("home")
    assert key.qpos.shape == (model.nq,)
    np.testing.assert_allclose(key.qpos[9:12], [0.5, 0.0, 0.02])
