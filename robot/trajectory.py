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
    if not (isinstance(speed_fraction, int | float) and 0.0 < float(speed_fraction) <= 1.0):
        raise RobotError(f"speed_fraction must be in (0, 1], got {speed_fraction!r}")
    if not (np.isfinite(dt) and dt > 0.0):
        raise RobotError(f"dt must be a positive number of seconds, got {dt!r}")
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

    traj = Trajectory(_DOF)
    result = Ruckig(_DOF).calculate(inp, traj)
    if result not in (Result.Working, Result.Finished):
        raise RobotError(f"ruckig could not plan the trajectory: {result.name}")

    duration = float(traj.duration)
    n = int(np.floor(duration / dt + 1e-9)) + 1
    times = np.arange(n) * dt
    if times[-1] < duration - 1e-12:
        times = np.append(times, duration)
    q = np.empty((times.size, _DOF))
    qd = np.empty_like(q)
    qdd = np.empty_like(q)
    for i, t in enumerate(times):
        pos, vel, acc = traj.at_time(float(t))
        q[i], qd[i], qdd[i] = pos, vel, acc
    return JointTrajectory(t=times, q=q, qd=qd, qdd=qdd, duration_s=duration, dt=float(dt))
