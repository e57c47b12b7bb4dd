"""A batch's inverse kinematics and Jacobian, computed once, and what derives from them.

:func:`planner.kinematics.motion.motor_state` and
:func:`planner.kinematics.jacobian.singularity_measures` each solve the
inverse kinematics and run the Jacobian kernel of their poses again. A caller
that needs both at the same poses (the plan validator, at every checked
instant) solves them once here (:func:`pose_kinematics`) and passes the
result to :func:`motor_state_of` and :func:`singularity_of`, which give what
those two functions give: the same arithmetic on the same kernel outputs,
except the singular values of the constraint lines, taken by one-sided Jacobi
(equal to 1e-12 relative; see
:func:`planner.kinematics.jacobian.measures_from_terms`). The only kinematics
left per pose are those of the two poses a step of the twist ahead and behind
(the central difference of ``J``), solved in one batch.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from planner.kinematics.geometry import KinematicGeometry
from planner.kinematics.inverse import InverseKinematicsSolution, solve_inverse_kinematics
from planner.kinematics.jacobian import SingularityMeasures, jacobian_terms, measures_from_terms
from planner.kinematics.motion import STEP
from planner.model import so3
from planner.model.pose import Pose

__all__ = ["PoseKinematics", "motor_state_of", "pose_kinematics", "singularity_of"]


@dataclass(frozen=True, eq=False)
class PoseKinematics:
    """The inverse kinematics and Jacobian-kernel outputs of a batch of N poses.

    Attributes
    ----------
    pose : Pose
        The batch of N poses.
    ik : InverseKinematicsSolution
        Their inverse kinematics (batched; unreachable rows included).
    jacobian : ndarray, shape (N, 6, 6)
        ``J`` with ``b_dot = J @ (v, omega)``.
    wrench : ndarray, shape (N, 6, 6)
        The constraint lines ``W``.
    detq : ndarray, shape (N, 3)
        ``det Q_i`` per link.
    """

    pose: Pose
    ik: InverseKinematicsSolution
    jacobian: np.ndarray
    wrench: np.ndarray
    detq: np.ndarray


def pose_kinematics(geom: KinematicGeometry, pose: Pose, mode: np.ndarray) -> PoseKinematics:
    """Inverse kinematics and one pass of the Jacobian kernel for a batch of poses.

    Parameters
    ----------
    geom : KinematicGeometry
    pose : Pose
        Batch of N poses (checked already: a ``Pose``).
    mode : ndarray of int, shape (3,)
        IK branch per link (see :func:`planner.kinematics.inverse.check_mode`).
    """
    if not pose.is_batch:
        raise ValueError("pose_kinematics takes a batch of poses")
    ik = solve_inverse_kinematics(geom, pose, mode)
    jac, wrench, detq = jacobian_terms(geom, pose, ik)
    return PoseKinematics(pose, ik, jac, wrench, detq)


def motor_state_of(
    geom: KinematicGeometry,
    mode: np.ndarray,
    kin: PoseKinematics,
    twist: np.ndarray,
    accel: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`planner.kinematics.motion.motor_state` of the poses of ``kin``.

    Parameters
    ----------
    geom : KinematicGeometry
    mode : ndarray of int, shape (3,)
        The mode ``kin`` was solved in.
    kin : PoseKinematics
        Of N poses.
    twist, accel : ndarray, shape (N, 6)
        ``(v, omega)`` and ``(a, alpha)`` in N.

    Returns the motor centres (m), velocities (m/s) and accelerations
    (m/s^2), each (N, 3, 2), and raises ``UnreachablePoseError``, as
    ``motor_state`` does.
    """
    kin.ik.raise_if_unreachable()
    twist = np.asarray(twist, dtype=float)
    accel = np.asarray(accel, dtype=float)
    pose, n = kin.pose, len(twist)
    # The poses a step ahead and a step behind along the twist, one batch of 2N:
    # products of rotations, so proper rotations without a check, unless the
    # twist is not finite (then the check raises the PoseError motor_state does).
    steps = np.concatenate([np.full(n, STEP), np.full(n, -STEP)])[:, None]
    rotation = so3.exp(steps * np.concatenate([twist[:, 3:], twist[:, 3:]])) @ np.concatenate(
        [pose.rotation, pose.rotation]
    )
    position = np.concatenate([pose.position, pose.position]) + steps * np.concatenate(
        [twist[:, :3], twist[:, :3]]
    )
    around = (
        Pose._trusted(position, rotation) if np.isfinite(twist).all() else Pose(position, rotation)
    )
    jac_around, _, _ = jacobian_terms(geom, around, solve_inverse_kinematics(geom, around, mode))
    jdot = (jac_around[:n] - jac_around[n:]) / (2 * STEP)
    jac = kin.jacobian
    vel = np.einsum("nij,nj->ni", jac, twist)
    acc = np.einsum("nij,nj->ni", jac, accel) + np.einsum("nij,nj->ni", jdot, twist)
    return kin.ik.motors, vel.reshape(n, 3, 2), acc.reshape(n, 3, 2)


def singularity_of(kin: PoseKinematics, length_scale: float) -> SingularityMeasures:
    """:func:`planner.kinematics.jacobian.singularity_measures` of the poses of ``kin`` (batched).

    The singular values of the constraint lines by the one-sided Jacobi kernel
    (see :func:`planner.kinematics.jacobian.measures_from_terms`).

    Parameters
    ----------
    kin : PoseKinematics
    length_scale : float
        Length dividing the moment parts of W, m (the platform radius).
    """
    return measures_from_terms(kin.wrench, kin.detq, kin.ik, length_scale, batch=True, jacobi=True)
