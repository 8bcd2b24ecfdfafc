"""IK with mink: top-down targets in the workspace, unreachable targets, table clearance, yaw symmetry."""

import math
import os

os.environ.setdefault("MUJOCO_GL", "egl")

import mujoco  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402

from robot import READY_Q, IKSolver, RobotError, top_down_quat  # noqa: E402
from robot.model import JOINT_LOWER, JOINT_UPPER  # noqa: E402


@pytest.fixture(scope="module")
def solver():
    return IKSolver(table_z=0.0)


def _random_targets(rng, n):
    for _ in range(n):
        pos = np.array([rng.uniform(0.35, 0.65), rng.uniform(-0.15, 0.15), rng.uniform(0.02, 0.30)])
        yield pos, rng.uniform(-np.pi, np.pi)


def test_model_is_arm_only(solver):
    assert not any(solver.model.jnt_type == mujoco.mjtJoint.mjJNT_FREE)
    assert solver.model.nq == 9  # 7 arm joints + 2 fingers


@pytest.mark.parametrize("yaw", [0.0, 0.7, -2.0, np.pi])
def test_top_down_quat_axes(yaw):
    mat = np.empty(9)
    mujoco.mju_quat2Mat(mat, top_down_quat(yaw))
    mat = mat.reshape(3, 3)
    np.testing.assert_allclose(mat[:, 2], [0, 0, -1], atol=1e-12)
    np.testing.assert_allclose(mat[:, 1], [np.cos(yaw), np.sin(yaw), 0], atol=1e-12)
    assert np.linalg.det(mat) == pytest.approx(1.0)


def test_random_top_down_targets_reach_tolerance(solver):
    rng = np.random.default_rng(0)
    for pos, yaw in _random_targets(rng, 40):
        result, used_yaw = solver.solve_top_down(pos, yaw)
        assert result.success, (pos, yaw, result.reason)
        assert result.reason == ""
        assert result.pos_err_m <= 1e-3 and result.rot_err_rad <= math.radians(0.5)
        assert math.isclose(abs(math.cos(used_yaw - yaw)), 1.0, abs_tol=1e-9)  # yaw or yaw + pi
        assert np.all(result.q >= JOINT_LOWER) and np.all(result.q <= JOINT_UPPER)
        pos_fk, rot_fk = solver.fk(result.q)
        np.testing.assert_allclose(pos_fk, pos, atol=1e-3)
        # the fingers close along +-(cos yaw, sin yaw, 0)
        assert abs(rot_fk[:, 1] @ [np.cos(yaw), np.sin(yaw), 0.0]) > np.cos(math.radians(0.5))


def test_solve_with_quaternion_and_warm_start(solver):
    pos = np.array([0.5, 0.05, 0.1])
    first = solver.solve(pos, top_down_quat(0.3))
    assert first.success
    again = solver.solve(pos, top_down_quat(0.3), q_init=first.q)
    assert again.success and again.iterations <= 2


def test_unreachable_target_reports_residual(solver):
    result = solver.solve([2.0, 0.0, 0.3], top_down_quat(0.0))
    assert not result.success
    assert result.reason.startswith("unreachable: residual")
    assert result.pos_err_m > 0.5
    assert result.q.shape == (7,)


def test_target_below_table_is_rejected(solver):
    result, _ = solver.solve_top_down(np.array([0.5, 0.0, -0.03]), 0.0)
    assert not result.success
    pos, _ = solver.fk(result.q)
    assert pos[2] > -0.03 + 1e-3  # the collision limit kept the fingers up


@pytest.mark.parametrize("q7_ref", [READY_Q[6], 2.7, -2.7])
def test_best_yaw_uses_the_pi_symmetry(solver, q7_ref):
    q_ref = READY_Q.copy()
    q_ref[6] = q7_ref
    pos = np.array([0.5, 0.0, 0.1])
    for yaw in np.linspace(-np.pi, np.pi, 9):
        best = solver.best_yaw(yaw, pos, q_ref)
        assert math.isclose(abs(math.cos(best - yaw)), 1.0, abs_tol=1e-9)
        result = solver.solve(pos, top_down_quat(best), q_init=q_ref)
        assert result.success, (yaw, result.reason)
        change = abs(result.q[6] - q7_ref)
        if abs(q7_ref) < 1.0:  # far from the limits: never more than a quarter turn of the wrist
            assert change <= np.pi / 2 + 0.2
        else:  # near a limit: the pi-equivalent yaw keeps joint 7 inside its range
            assert change <= np.pi + 0.2


def test_bad_inputs_raise(solver):
    with pytest.raises(RobotError, match="shape"):
        solver.solve([0.5, 0.0], top_down_quat(0.0))
    with pytest.raises(RobotError, match="q_init"):
        solver.solve([0.5, 0.0, 0.1], top_down_quat(0.0), q_init=np.zeros(6))
    with pytest.raises(RobotError, match="invalid target"):
        solver.solve([0.5, 0.0, 0.1], [0.0, 0.0, 0.0, 0.0])


def test_line_path_keeps_the_tcp_on_the_line(solver):
    """A top-down descent of 12 cm: the knots' tcps lie on the vertical line, and so does the trajectory through
    them; one joint-space move between the same ends bows off it by millimetres."""
    from robot import plan_joint_trajectory, plan_path_trajectory

    rng = np.random.default_rng(3)
    bows = []
    for pos, yaw in list(_random_targets(rng, 4)):
        pos[2] = min(pos[2], 0.1)
        pre, yaw = solver.solve_top_down(pos + [0, 0, 0.12], yaw, READY_Q)
        grasp = solver.solve(pos, top_down_quat(yaw), pre.q)
        assert pre.success and grasp.success
        knots = solver.line_path(pre.q, grasp.q, step_m=0.01)
        assert knots.shape == (13, 7)
        np.testing.assert_array_equal(knots[0], pre.q)
        np.testing.assert_array_equal(knots[-1], grasp.q)
        traj = plan_path_trajectory(knots, speed_fraction=0.6)
        for q in traj.q[::10]:
            p, R = solver.fk(q)
            assert np.linalg.norm(p[:2] - pos[:2]) < 3e-4
            assert R[2, 2] == pytest.approx(-1.0, abs=1e-4)
        joint = plan_joint_trajectory(pre.q, grasp.q, speed_fraction=0.6)
        bows.append(max(np.linalg.norm(solver.fk(q)[0][:2] - pos[:2]) for q in joint.q[::10]))
    assert max(bows) > 3e-3


def test_line_path_reports_an_unreachable_line(solver):
    start = solver.solve_top_down(np.array([0.5, 0.0, 0.2]), 0.0, READY_Q)[0].q
    end = start.copy()
    end[1] += 1.2  # the tcp at the far end is below the table: the line crosses it
    assert solver.line_path(start, end) is None
    with pytest.raises(RobotError, match="step_m"):
        solver.line_path(start, start, step_m=0.0)
    with pytest.raises(RobotError, match="shape"):
        solver.line_path(start[:6], start)
