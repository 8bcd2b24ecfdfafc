"""ruckig trajectories: endpoints and Panda limits (checked by finite differences), argument checks."""

import numpy as np
import pytest

from robot import (
    ACCELERATION_LIMITS,
    JERK_LIMITS,
    JOINT_LOWER,
    JOINT_UPPER,
    READY_Q,
    VELOCITY_LIMITS,
    RobotError,
    plan_joint_trajectory,
)

TOL = 1.02  # sampled finite differences may overshoot the analytic limits slightly


@pytest.mark.parametrize("fraction", [0.25, 0.5, 1.0])
def test_limits_by_finite_differences(fraction):
    rng = np.random.default_rng(1)
    for _ in range(5):
        q0 = rng.uniform(JOINT_LOWER + 0.1, JOINT_UPPER - 0.1)
        q1 = rng.uniform(JOINT_LOWER + 0.1, JOINT_UPPER - 0.1)
        traj = plan_joint_trajectory(q0, q1, speed_fraction=fraction, dt=0.002)
        np.testing.assert_allclose(traj.q[0], q0, atol=1e-12)
        np.testing.assert_allclose(traj.q[-1], q1, atol=1e-9)
        np.testing.assert_allclose(traj.qd[-1], 0.0, atol=1e-9)
        assert traj.t[-1] == pytest.approx(traj.duration_s)
        dt = np.diff(traj.t)[:, None]
        vel = np.diff(traj.q, axis=0) / dt
        acc = np.diff(traj.qd, axis=0) / dt
        assert np.all(np.abs(vel) <= VELOCITY_LIMITS * fraction * TOL)
        assert np.all(np.abs(acc) <= ACCELERATION_LIMITS * fraction * TOL)
        assert np.all(np.abs(traj.qd) <= VELOCITY_LIMITS * fraction + 1e-9)
        jerk = np.diff(traj.qdd, axis=0) / dt
        assert np.all(np.abs(jerk) <= JERK_LIMITS * fraction * TOL)
        # velocities agree with the positions' finite differences (trapezoid error <= j dt^2 / 12)
        atol = JERK_LIMITS.max() * fraction * 0.002**2 / 6
        np.testing.assert_allclose(vel, 0.5 * (traj.qd[1:] + traj.qd[:-1]), atol=atol)


def test_slower_fraction_takes_longer():
    q1 = READY_Q + 0.5
    q1[3] = -1.5
    fast = plan_joint_trajectory(READY_Q, q1, speed_fraction=1.0)
    slow = plan_joint_trajectory(READY_Q, q1, speed_fraction=0.25)
    assert slow.duration_s > 2 * fast.duration_s


def test_initial_velocity():
    qd0 = np.full(7, 0.3)
    traj = plan_joint_trajectory(READY_Q, READY_Q + 0.2, qd0=qd0)
    np.testing.assert_allclose(traj.qd[0], qd0, atol=1e-12)


def test_zero_length_trajectory():
    traj = plan_joint_trajectory(READY_Q, READY_Q)
    assert traj.duration_s == pytest.approx(0.0)
    assert len(traj) == 1


@pytest.mark.parametrize("fraction", [0.0, -0.5, 1.5, float("nan")])
def test_bad_speed_fraction_raises(fraction):
    with pytest.raises(RobotError, match="speed_fraction"):
        plan_joint_trajectory(READY_Q, READY_Q + 0.1, speed_fraction=fraction)


def test_bad_inputs_raise():
    with pytest.raises(RobotError, match="shape"):
        plan_joint_trajectory(READY_Q[:6], READY_Q)
    goal = READY_Q.copy()
    goal[3] = 0.5  # joint 4 must stay below -0.0698
    with pytest.raises(RobotError, match="joint4"):
        plan_joint_trajectory(READY_Q, goal)
    with pytest.raises(RobotError, match="dt"):
        plan_joint_trajectory(READY_Q, READY_Q, dt=0.0)


def _bowed_path(n: int = 9) -> np.ndarray:
    """Knots on a bent joint-space path (not a straight line between its ends)."""
    s = np.linspace(0.0, 1.0, n)[:, None]
    q0, q1 = READY_Q, READY_Q + np.array([0.4, -0.3, 0.2, 0.5, -0.3, 0.4, 0.6])
    return q0 + s * (q1 - q0) + np.sin(np.pi * s) * np.array([0.0, 0.15, 0.0, -0.1, 0.0, 0.1, 0.0])


@pytest.mark.parametrize("fraction", [0.3, 1.0])
def test_path_trajectory_passes_its_knots_within_the_limits(fraction):
    from scipy.interpolate import CubicSpline

    from robot import plan_path_trajectory

    knots = _bowed_path()
    traj = plan_path_trajectory(knots, speed_fraction=fraction, dt=0.002)
    np.testing.assert_allclose(traj.q[0], knots[0], atol=1e-12)
    np.testing.assert_allclose(traj.q[-1], knots[-1], atol=1e-12)
    np.testing.assert_allclose(traj.qd[[0, -1]], 0.0, atol=1e-9)
    assert np.all(np.abs(traj.qd) <= VELOCITY_LIMITS * fraction + 1e-9)
    assert np.all(np.abs(traj.qdd) <= ACCELERATION_LIMITS * fraction * TOL)
    dt = np.diff(traj.t)[:, None]
    np.testing.assert_allclose(np.diff(traj.q, axis=0) / dt, 0.5 * (traj.qd[1:] + traj.qd[:-1]), atol=2e-3)
    # every sample lies on the spline through the knots: no corner is cut between them
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(knots, axis=0), axis=1))])
    spline = CubicSpline(s, knots, axis=0, bc_type="natural")
    dense = spline(np.linspace(0.0, s[-1], 4000))
    gap = np.min(np.linalg.norm(traj.q[:, None, :] - dense[None, ::4, :], axis=2), axis=1)
    assert gap.max() < 2e-3
    straight = plan_joint_trajectory(knots[0], knots[-1], speed_fraction=fraction)
    mid = straight.q[len(straight) // 2]
    assert np.min(np.linalg.norm(traj.q - mid, axis=1)) > 0.05  # the straight joint move leaves the path


def test_path_trajectory_rejects_bad_paths():
    from robot import plan_path_trajectory

    with pytest.raises(RobotError, match="shape"):
        plan_path_trajectory(np.zeros((1, 7)))
    with pytest.raises(RobotError, match="shape"):
        plan_path_trajectory(np.zeros((3, 6)))
    with pytest.raises(RobotError, match="finite"):
        plan_path_trajectory(np.full((3, 7), np.nan))
    bad = _bowed_path()
    bad[2, 3] = JOINT_UPPER[3] + 0.5
    with pytest.raises(RobotError, match="knot 2: joint4"):
        plan_path_trajectory(bad)
    with pytest.raises(RobotError, match="speed_fraction"):
        plan_path_trajectory(_bowed_path(), speed_fraction=0.0)
    rest = plan_path_trajectory(np.stack([READY_Q, READY_Q]))
    np.testing.assert_allclose(rest.q, READY_Q[None, :], atol=1e-12)
