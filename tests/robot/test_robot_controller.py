"""ArmController on a small scene: pick a 4 cm box with IK + ruckig, hold it, and stay stable."""

import os

os.environ.setdefault("MUJOCO_GL", "egl")

import mujoco  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402

from robot import (  # noqa: E402
    GRIPPER_FORCE_N,
    GRIPPER_MAX_WIDTH_M,
    READY_Q,
    ArmController,
    IKSolver,
    RobotError,
    add_table_plane,
    load_arm_spec,
    plan_joint_trajectory,
)

BOX_HALF = 0.02


def make_scene():
    spec = load_arm_spec()
    add_table_plane(spec, 0.0, name="floor")
    body = spec.worldbody.add_body(name="obj0", pos=[0.5, 0.0, BOX_HALF])
    body.add_freejoint(name="obj0_joint")
    body.add_geom(
        name="obj0_geom",
        type=mujoco.mjtGeom.mjGEOM_BOX,
        size=[BOX_HALF] * 3,
        mass=0.1,
        condim=4,
        friction=[1.0, 0.02, 0.001],
        rgba=[0.8, 0.2, 0.2, 1.0],
    )
    model = spec.compile()
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key("home").id)
    return model, data


@pytest.fixture(scope="module")
def ik():
    return IKSolver(table_z=0.0)


def _move(ctrl, ik, pos, yaw, on_step=None):
    result, yaw = ik.solve_top_down(np.asarray(pos, dtype=float), yaw, ctrl.q())
    assert result.success, result.reason
    traj = plan_joint_trajectory(ctrl.q(), result.q, speed_fraction=0.5)
    out = ctrl.execute(traj, on_step=on_step)
    assert out.success, out.reason
    assert out.sim_time_s == pytest.approx(traj.duration_s, abs=2 * ctrl.model.opt.timestep)
    tcp, _ = ctrl.tcp_pose()
    assert np.linalg.norm(tcp - pos) < 1e-3  # tracked to within a millimetre
    return yaw


def test_pick_and_lift_box(ik):
    model, data = make_scene()
    ctrl = ArmController(model, data)
    ctrl.reset_home()
    box = model.body("obj0").id
    steps = []
    yaw = _move(ctrl, ik, [0.5, 0.0, 0.15], 0.0, on_step=lambda d: steps.append(d.time))
    assert steps and np.all(np.diff(steps) > 0)
    _move(ctrl, ik, [0.5, 0.0, BOX_HALF], yaw)
    width = ctrl.close_gripper()
    assert width == pytest.approx(2 * BOX_HALF, abs=2e-3)
    assert box in ctrl.pad_contacts()
    grip_force = -data.actuator_force[model.actuator("gripper").id]
    assert grip_force == pytest.approx(GRIPPER_FORCE_N, rel=0.02)  # full force on the box
    _move(ctrl, ik, [0.5, 0.0, BOX_HALF + 0.15], yaw)
    assert ctrl.settle(0.5)
    assert data.xpos[box][2] - BOX_HALF >= 0.10
    assert ctrl.is_holding(box)
    # the box sits between the pads
    left, right = (data.geom_xpos[model.geom(n).id] for n in ("left_pad", "right_pad"))
    mid = 0.5 * (left + right)
    assert np.linalg.norm(data.xpos[box] - mid) < 0.01
    assert ctrl.sim_time_s > 2.0
    assert all(w.number == 0 for w in data.warning)
    # releasing drops it
    assert ctrl.open_gripper() == pytest.approx(GRIPPER_MAX_WIDTH_M, abs=2e-3)
    assert not ctrl.is_holding(box)


def test_home_is_stable_and_objects_are_kept():
    model, data = make_scene()
    ctrl = ArmController(model, data)
    box_adr = model.joint("obj0_joint").qposadr[0]
    data.qpos[box_adr : box_adr + 3] = [0.45, 0.1, BOX_HALF]
    ctrl.reset_home()
    np.testing.assert_allclose(data.qpos[box_adr : box_adr + 3], [0.45, 0.1, BOX_HALF])
    np.testing.assert_allclose(ctrl.q(), READY_Q)
    start, _ = ctrl.tcp_pose()
    assert ctrl.settle(1.0)
    tcp, _ = ctrl.tcp_pose()
    assert np.linalg.norm(tcp - start) < 1e-3
    assert all(w.number == 0 for w in data.warning)
    assert ctrl.gripper_width() == pytest.approx(GRIPPER_MAX_WIDTH_M, abs=1e-3)
    assert ctrl.sim_time_s == pytest.approx(1.0)


def test_unstable_state_is_reported(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # MuJoCo appends the warning to ./MUJOCO_LOG.TXT
    model, data = make_scene()
    ctrl = ArmController(model, data)
    ctrl.reset_home()
    data.qvel[0] = np.nan
    traj = plan_joint_trajectory(ctrl.q(), ctrl.q() + 0.1)
    out = ctrl.execute(traj)
    assert not out.success
    assert out.reason.startswith("unstable")
    assert out.steps < len(traj)


def test_missing_names_are_listed():
    model = mujoco.MjModel.from_xml_string(
        "<mujoco><worldbody><body><joint name='j'/><geom size='0.1'/></body></worldbody></mujoco>"
    )
    with pytest.raises(RobotError, match="joint1.*'j'"):
        ArmController(model, mujoco.MjData(model))


def test_set_gripper_clips_and_rejects_nan():
    model, data = make_scene()
    ctrl = ArmController(model, data)
    ctrl.set_gripper(0.2)
    assert data.ctrl[model.actuator("gripper").id] == pytest.approx(GRIPPER_MAX_WIDTH_M)
    with pytest.raises(RobotError):
        ctrl.set_gripper(float("nan"))


def test_coarse_setpoints_are_held():
    model, data = make_scene()
    ctrl = ArmController(model, data)
    ctrl.reset_home()
    goal = READY_Q + np.array([0.2, 0.1, 0.0, 0.2, 0.0, -0.1, 0.3])
    traj = plan_joint_trajectory(ctrl.q(), goal, speed_fraction=0.3, dt=0.01)
    out = ctrl.execute(traj)
    assert out.success
    assert out.steps == pytest.approx(traj.duration_s / model.opt.timestep, abs=1)
    assert ctrl.settle(0.2)
    np.testing.assert_allclose(ctrl.q(), goal, atol=1e-3)


def test_blocked_motion_aborts():
    model, data = make_scene()
    ctrl = ArmController(model, data)
    ctrl.reset_home()
    result, _ = IKSolver(table_z=-1.0).solve_top_down(np.array([0.5, 0.0, -0.05]), 0.0)
    assert result.success  # reachable for a lower table, but our floor is at z = 0
    traj = plan_joint_trajectory(ctrl.q(), result.q)
    out = ctrl.execute(traj, abort_err_rad=0.05)
    assert not out.success and out.reason.startswith("tracking error")
    assert out.sim_time_s < traj.duration_s
    assert all(w.number == 0 for w in data.warning)


def test_gripper_closes_and_opens_on_nothing():
    model, data = make_scene()
    ctrl = ArmController(model, data)
    ctrl.reset_home()
    t0 = ctrl.sim_time_s
    assert ctrl.close_gripper() < 1e-3
    assert ctrl.sim_time_s - t0 < 0.8  # ~0.4 s at GRIPPER_SPEED_M_S
    assert ctrl.pad_contacts() == set()
    assert ctrl.open_gripper() == pytest.approx(GRIPPER_MAX_WIDTH_M, abs=1e-3)
    # the two fingers stay coupled
    qf = data.qpos[[model.joint(j).qposadr[0] for j in ("finger_joint1", "finger_joint2")]]
    assert qf[0] == pytest.approx(qf[1], abs=1e-4)


def test_trajectory_must_start_at_the_arm():
    model, data = make_scene()
    ctrl = ArmController(model, data)
    ctrl.reset_home()
    far = READY_Q + 0.3
    with pytest.raises(RobotError, match="plan it from"):
        ctrl.execute(plan_joint_trajectory(far, READY_Q))


def test_set_q_stable_and_collision_check(ik):
    model, data = make_scene()
    ctrl = ArmController(model, data)
    ctrl.reset_home()
    above, _ = ik.solve_top_down(np.array([0.5, 0.0, 0.15]), 0.0)
    into_box, _ = ik.solve_top_down(np.array([0.5, 0.0, 0.03]), np.pi / 2)
    qpos = data.qpos.copy()
    assert not ctrl.in_collision(above.q)
    assert ctrl.in_collision(into_box.q, width_m=0.03)  # pads inside the 4 cm box
    assert not ctrl.in_collision(into_box.q, width_m=0.08)  # open wide enough
    np.testing.assert_array_equal(data.qpos, qpos)  # state untouched
    ctrl.set_q(above.q)
    np.testing.assert_allclose(ctrl.q(), above.q)
    assert ctrl.hold(0.2) and ctrl.stable()
    np.testing.assert_allclose(ctrl.q(), above.q, atol=1e-3)
    assert ctrl.move_gripper(0.05) == pytest.approx(0.05, abs=1e-3)
