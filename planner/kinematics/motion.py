"""Motor positions, velocities and accelerations for a platform motion."""

from __future__ import annotations

import numpy as np

from planner.kinematics.geometry import geometry_of
from planner.kinematics.inverse import Mode, check_mode, solve_inverse_kinematics
from planner.kinematics.jacobian import motor_jacobian
from planner.model import so3
from planner.model.params import RobotParams
from planner.model.pose import Pose

__all__ = ["STEP", "motor_state"]

STEP = 1e-6
"""Central-difference step of the Jacobian's rate along the motion, s."""


def motor_state(
    params: RobotParams, mode: Mode, pose: Pose, twist: np.ndarray, accel: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Motor centres, velocities and accelerations of a batch of platform states.

    ``b_dot = J xi`` and ``b_ddot = J xi_dot + J_dot xi``; ``J_dot xi`` is a
    central difference of ``J`` along the motion (step 1e-6 s; relative error
    near 1e-10 away from singularities).

    Parameters
    ----------
    params : RobotParams
    mode : tuple of 3 int
        IK branch per link (``Robot.mode``).
    pose : Pose
        Batch of N poses.
    twist, accel : ndarray, shape (N, 6)
        ``(v, omega)`` and ``(a, alpha)`` in N.

    Returns
    -------
    motors, velocity, acceleration : ndarray, shape (N, 3, 2)
        m, m/s, m/s^2.

    Raises
    ------
    UnreachablePoseError
        Where a pose is outside the work volume.
    """
    geom, branch = geometry_of(params), check_mode(mode)
    twist = np.asarray(twist, dtype=float)
    accel = np.asarray(accel, dtype=float)
    sol = solve_inverse_kinematics(geom, pose, branch)
    sol.raise_if_unreachable()

    def jacobian(p: Pose) -> np.ndarray:
        return motor_jacobian(geom, p, solve_inverse_kinematics(geom, p, branch))

    def moved(step: float) -> Pose:
        rot = so3.exp(step * twist[:, 3:]) @ pose.rotation
        return Pose(pose.position + step * twist[:, :3], rot)

    jac = motor_jacobian(geom, pose, sol)
    jdot = (jacobian(moved(STEP)) - jacobian(moved(-STEP))) / (2 * STEP)
    vel = np.einsum("nij,nj->ni", jac, twist)
    acc = np.einsum("nij,nj->ni", jac, accel) + np.einsum("nij,nj->ni", jdot, twist)
    n = len(twist)
    return sol.motors, vel.reshape(n, 3, 2), acc.reshape(n, 3, 2)
