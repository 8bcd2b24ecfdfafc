"""Jerk-limited state-to-state joint trajectories with ruckig (offline ``Ruckig(7).calculate``).

Only local, offline calculation is used: no intermediate waypoints (ruckig's cloud service is never
contacted).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from ruckig import InputParameter, Result, Ruckig, Trajectory

from robot.errors import RobotError
from robot.model import (
    ACCELERATION_LIMITS,
    JERK_LIMITS,
    JOINT_LOWER,
    JOINT_UPPER,
    VELOCITY_LIMITS,
)

_DOF = 7


@dataclass(frozen=True)
class JointTrajectory:
    """A sampled joint trajectory.

    Attributes:
        t: Sample times (N,) [s], ``t[0] = 0`` and ``t[-1] = duration_s``.
        q: Joint positions (N, 7) [rad].
        qd: Joint velocities (N, 7) [rad/s].
        qdd: Joint accelerations (N, 7) [rad/s^2].
        duration_s: Duration of the trajectory [s].
        dt: Nominal sample period [s] (the last interval may be shorter).
    """

    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    duration_s: float
    dt: float

    def __len__(self) -> int:
        return int(self.t.shape[0])


def _as_joint_vector(value, name: str) -> np.ndarray:
    arr = np.asarray(value, dtype=float).reshape(-1)
    if arr.shape != (_DOF,):
        raise RobotError(f"{name} must have shape (7,), got {np.shape(value)}")
    if not np.all(np.isfinite(arr)):
        raise RobotError(f"{name} must be finite, got {arr}")
    return arr


def _check_rate(speed_fraction, dt) -> None:
    if not (isinstance(speed_fraction, int | float) and 0.0 < float(speed_fraction) <= 1.0):
        raise RobotError(f"speed_fraction must be in (0, 1], got {speed_fraction!r}")
    if not (np.isfinite(dt) and dt > 0.0):
        raise RobotError(f"dt must be a positive number of seconds, got {dt!r}")


def _timed(inp: InputParameter, dof: int, dt: float, what: str) -> tuple[Trajectory, np.ndarray]:
    """ruckig's trajectory for ``inp`` and its sample times every ``dt`` [s], the end included."""
    traj = Trajectory(dof)
    result = Ruckig(dof).calculate(inp, traj)
    if result not in (Result.Working, Result.Finished):
        raise RobotError(f"ruckig could not plan the {what}: {result.name}")
    duration = float(traj.duration)
    n = int(np.floor(duration / dt + 1e-9)) + 1
    times = np.arange(n) * dt
    if times[-1] < duration - 1e-12:
        times = np.append(times, duration)
    return traj, times


def plan_joint_trajectory(
    q0,
    q1,
    qd0=None,
    speed_fraction: float = 0.5,
    dt: float = 0.002,
) -> JointTrajectory:
    """Time-optimal jerk-limited trajectory from ``(q0, qd0, qdd=0)`` to ``(q1, 0, 0)``.

    Args:
        q0: Start joints (7,) [rad].
        q1: Goal joints (7,) [rad]; must lie inside the joint limits.
        qd0: Start velocities (7,) [rad/s], zero by default.
        speed_fraction: Scale in (0, 1] applied to the Panda velocity, acceleration and jerk limits.
        dt: Sample period [s] (> 0).

    Raises:
        RobotError: on invalid arguments or when ruckig cannot compute a trajectory.
    """
    _check_rate(speed_fraction, dt)
    q0 = _as_joint_vector(q0, "q0")
    q1 = _as_joint_vector(q1, "q1")
    qd0 = np.zeros(_DOF) if qd0 is None else _as_joint_vector(qd0, "qd0")
    bad = np.flatnonzero((q1 < JOINT_LOWER - 1e-9) | (q1 > JOINT_UPPER + 1e-9))
    if bad.size:
        j = int(bad[0])
        raise RobotError(f"goal joint{j + 1} = {q1[j]:.4f} rad is outside [{JOINT_LOWER[j]}, {JOINT_UPPER[j]}]")

    frac = float(speed_fraction)
    inp = InputParameter(_DOF)
    inp.current_position = q0.tolist()
    inp.current_velocity = qd0.tolist()
    inp.current_acceleration = [0.0] * _DOF
    inp.target_position = q1.tolist()
    inp.target_velocity = [0.0] * _DOF
    inp.target_acceleration = [0.0] * _DOF
    inp.max_velocity = (VELOCITY_LIMITS * frac).tolist()
    inp.max_acceleration = (ACCELERATION_LIMITS * frac).tolist()
    inp.max_jerk = (JERK_LIMITS * frac).tolist()

    traj, times = _timed(inp, _DOF, dt, "trajectory")
    duration = float(traj.duration)
    q = np.empty((times.size, _DOF))
    qd = np.empty_like(q)
    qdd = np.empty_like(q)
    for i, t in enumerate(times):
        pos, vel, acc = traj.at_time(float(t))
        q[i], qd[i], qdd[i] = pos, vel, acc
    return JointTrajectory(t=times, q=q, qd=qd, qdd=qdd, duration_s=duration, dt=float(dt))


def plan_path_trajectory(
    path_q,
    speed_fraction: float = 0.5,
    dt: float = 0.002,
) -> JointTrajectory:
    """Jerk-limited trajectory along a joint path given as knots, from rest at ``path_q[0]`` to rest at
    ``path_q[-1]``.

    The knots (K, 7) [rad] are joined by a C2 cubic spline in their cumulative joint-space arc length ``s``;
    a one-dimensional ruckig profile moves ``s`` from 0 to the path's length, under limits on ``ds/dt`` and its
    derivatives such that no joint exceeds ``speed_fraction`` of its Panda limits (the spline's largest slope
    ``|dq/ds|`` bounds each, and ``|d2q/ds2|`` the curvature term of the acceleration, given at most half of
    it; jerk keeps a 0.8 margin for its higher-order terms). Dense knots of
    a Cartesian line (:meth:`robot.ik.IKSolver.line_path`) give a tcp that follows the line, which a single
    state-to-state joint trajectory does not (a 12 cm descent bows by up to 8 mm).

    Raises:
        RobotError: on invalid arguments, knots outside the joint limits, or when ruckig cannot plan.
    """
    from scipy.interpolate import CubicSpline

    _check_rate(speed_fraction, dt)
    knots = np.asarray(path_q, dtype=float)
    if knots.ndim != 2 or knots.shape[1] != _DOF or knots.shape[0] < 2:
        raise RobotError(f"path_q must have shape (K >= 2, 7), got {np.shape(path_q)}")
    if not np.all(np.isfinite(knots)):
        raise RobotError("path_q must be finite")
    bad = np.argwhere((knots < JOINT_LOWER - 1e-9) | (knots > JOINT_UPPER + 1e-9))
    if bad.size:
        k, j = (int(x) for x in bad[0])
        raise RobotError(f"knot {k}: joint{j + 1} = {knots[k, j]:.4f} rad is outside "
                         f"[{JOINT_LOWER[j]}, {JOINT_UPPER[j]}]")
    seg = np.linalg.norm(np.diff(knots, axis=0), axis=1)
    keep = np.concatenate([[True], seg > 1e-9])
    knots = knots[keep]
    if knots.shape[0] < 2:  # already there
        return plan_joint_trajectory(knots[0], knots[0], speed_fraction=speed_fraction, dt=dt)
    s_knots = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(knots, axis=0), axis=1))])
    length = float(s_knots[-1])
    spline = CubicSpline(s_knots, knots, axis=0, bc_type="natural")
    s_dense = np.linspace(0.0, length, 64 * knots.shape[0])
    slope = np.maximum(np.max(np.abs(spline(s_dense, 1)), axis=0), 1e-9)  # (7,) max |dq_j/ds|
    curve = np.max(np.abs(spline(s_dense, 2)), axis=0)  # (7,) max |d2q_j/ds2|
    frac = float(speed_fraction)
    v_max, a_lim = VELOCITY_LIMITS * frac, ACCELERATION_LIMITS * frac
    v_s = float(np.min(v_max / slope))
    bent = curve > 1e-12  # q'' sdot^2 takes at most half of each joint's acceleration
    if bent.any():
        v_s = min(v_s, float(np.min(np.sqrt(0.5 * a_lim[bent] / curve[bent]))))
    a_s = float(np.min((a_lim - curve * v_s**2) / slope))
    inp = InputParameter(1)
    inp.current_position, inp.current_velocity, inp.current_acceleration = [0.0], [0.0], [0.0]
    inp.target_position, inp.target_velocity, inp.target_acceleration = [length], [0.0], [0.0]
    inp.max_velocity = [v_s]
    inp.max_acceleration = [a_s]
    inp.max_jerk = [0.8 * float(np.min(JERK_LIMITS * frac / slope))]
    traj, times = _timed(inp, 1, dt, "path")
    duration = float(traj.duration)
    sva = np.array([[v[0] for v in traj.at_time(float(t))] for t in times])  # (N, 3): s, ds/dt, d2s/dt2
    s = np.clip(sva[:, 0], 0.0, length)
    d1, d2 = spline(s, 1), spline(s, 2)
    q = spline(s)
    qd = d1 * sva[:, 1:2]
    qdd = d2 * sva[:, 1:2] ** 2 + d1 * sva[:, 2:3]
    q[0], q[-1] = knots[0], knots[-1]
    return JointTrajectory(t=times, q=q, qd=qd, qdd=qdd, duration_s=duration, dt=float(dt))
