"""Motor states of samples that repeat an instant: both sides of a knot, computed once.

A plan's samples hold both sides of every knot: two rows at one time with
the same pose and twist (the motion is continuous there) and different
accelerations. The motor positions and velocities depend on the pose and
the twist only, and the motor accelerations ``b_ddot = J xi_dot + J_dot xi``
are linear in the platform acceleration, so the second row of an instant
needs only ``J (xi_dot_2 - xi_dot_1)`` on top of the first row's, with the
first row's ``J``: each instant's kinematics are solved once
(:meth:`planner.robot.Robot.pose_kinematics`), and a caller that has them
already (the validator) passes them in.
Whether the pose and the twist really agree at a knot is the validator's
check, on the motion's own states (``planner.plan.validate``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from planner.kinematics.once import PoseKinematics
from planner.model.pose import Pose
from planner.robot import Robot

__all__ = ["Instants", "instants", "motor_state_once", "rows"]


@dataclass(frozen=True, eq=False)
class Instants:
    """Which rows of a batch share an instant.

    Attributes
    ----------
    first : ndarray of int, shape (U,)
        A row of each distinct time, in increasing time.
    inverse : ndarray of int, shape (N,)
        For each row, its instant (index into ``first``).
    again : ndarray of int, shape (R,)
        The rows that are not their instant's ``first`` row.
    """

    first: np.ndarray
    inverse: np.ndarray
    again: np.ndarray


def instants(times: np.ndarray) -> Instants:
    """The instants of a batch of times (s, shape (N,); any order)."""
    _, first, inverse = np.unique(np.asarray(times), return_index=True, return_inverse=True)
    inverse = inverse.ravel()
    again = np.flatnonzero(first[inverse] != np.arange(len(inverse)))
    return Instants(first, inverse, again)


def rows(pose: Pose, index: np.ndarray) -> Pose:
    """The poses of a batch at ``index`` (ndarray of int), without checking them again."""
    return Pose._trusted(pose.position[index], pose.rotation[index])


def motor_state_once(
    robot: Robot,
    pose: Pose,
    twist: np.ndarray,
    accel: np.ndarray,
    at: Instants,
    kinematics: PoseKinematics | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Motor centres (m), velocities (m/s), accelerations (m/s^2), each (N, 3, 2).

    As :meth:`planner.robot.Robot.motor_state` of the N rows, with the pose
    and twist of each instant taken from its first row (its Jacobian too,
    for the acceleration of the instant's other row).

    Parameters
    ----------
    robot : Robot
    pose : Pose
        Batch of N poses.
    twist, accel : ndarray, shape (N, 6)
        In N.
    at : Instants
        ``instants`` of the rows' times.
    kinematics : PoseKinematics, optional
        ``robot.pose_kinematics`` of the first rows (``pose`` at ``at.first``),
        when the caller has it already.
    """
    first, inverse, again = at.first, at.inverse, at.again
    kin = robot.pose_kinematics(rows(pose, first)) if kinematics is None else kinematics
    motors, vel, acc = robot.motor_state_of(kin, twist[first], accel[first])
    motors, vel, acc = motors[inverse], vel[inverse], acc[inverse]
    if len(again):
        jac = kin.jacobian[inverse[again]]
        step = accel[again] - accel[first[inverse[again]]]
        acc[again] += np.einsum("nij,nj->ni", jac, step).reshape(-1, 3, 2)
    return motors, vel, acc
