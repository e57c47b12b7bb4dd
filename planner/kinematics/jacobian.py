"""Velocity Jacobian and singularity measures.

The twist is ``xi = (v, omega)``: linear velocity of K* and angular velocity of
K, both in N (m/s, rad/s). The motor velocities stack as
``(b0x, b0y, b1x, b1y, b2x, b2y)`` (m/s) and ``b_dot = J(pose) @ xi``.

Differentiating the two constraints of each link (fixed length, and the link
lying in its revolute joint's plane) gives ``Q_i b_dot_i = W_i xi`` with
``W_i`` two Plücker lines (the link's axis, and the revolute axis through the
platform joint) and ``Q_i`` the horizontal parts of the link direction and the
revolute axis. Hence the two kinds of singularity:

* **inverse** (``det Q_i = 0``): the two IK branches of link ``i`` merge and
  ``J`` is unbounded; in the paper's joint order, the link is vertical. A
  horizontal link is reported beside it: it lies in the table plane, the bound
  of the elevation range.
* **direct** (``W`` singular): with the motors locked the platform can still
  move (an uncontrolled freedom). Measured by the inverse condition number of
  ``W`` with moments scaled by the platform radius.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from planner.kinematics import _kernels
from planner.kinematics.geometry import KinematicGeometry
from planner.kinematics.inverse import InverseKinematicsSolution
from planner.model.pose import Pose

__all__ = [
    "JACOBI_FLOOR",
    "SingularityMeasures",
    "jacobian_terms",
    "measures_from_terms",
    "motor_jacobian",
    "singularity_measures",
]

JACOBI_FLOOR = 1e-3
"""Direct measure below which :func:`measures_from_terms` takes LAPACK's singular values
even when asked for Jacobi's (they agree to 1e-12 relative only above about 1e-5)."""


@dataclass(frozen=True, eq=False)
class SingularityMeasures:
    """How far a pose is from the robot's singularities (leading ``N`` for a batch).

    Attributes
    ----------
    inverse_measure : ndarray, shape (3,) or (N, 3)
        ``|det Q_i|`` per link, in [0, 1]; 0 at an inverse singularity (paper's
        order: ``|cos beta_i|``).
    to_vertical : ndarray, shape (3,) or (N, 3)
        Angle from each link to the nearest inverse singularity (branch merge), rad.
    to_horizontal : ndarray, shape (3,) or (N, 3)
        Unsigned angle of each link above or below the table plane, rad.
    direct_measure : ndarray, shape () or (N,)
        ``sigma_min / sigma_max`` of the scaled constraint-line matrix W, in [0, 1];
        0 at a direct singularity.
    direct_sigma_min : ndarray, shape () or (N,)
        Smallest singular value of the scaled W (dimensionless).
    """

    inverse_measure: np.ndarray
    to_vertical: np.ndarray
    to_horizontal: np.ndarray
    direct_measure: np.ndarray
    direct_sigma_min: np.ndarray

    @property
    def inverse_margin(self) -> np.ndarray:
        """Smallest of ``to_vertical`` and ``to_horizontal`` over links, rad; shape () or (N,)."""
        return np.minimum(self.to_vertical, self.to_horizontal).min(axis=-1)


def jacobian_terms(
    geom: KinematicGeometry, pose: Pose, ik: InverseKinematicsSolution
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One pass of the Jacobian kernel: ``J``, the constraint lines ``W`` and ``det Q``.

    Parameters
    ----------
    geom : KinematicGeometry
    pose : Pose
        Single or batched pose (``N`` = 1 for a single one).
    ik : InverseKinematicsSolution
        The inverse kinematics of ``pose``.

    Returns
    -------
    jacobian, wrench : ndarray, shape (N, 6, 6)
        ``J`` (see :func:`motor_jacobian`) and ``W`` (rows per link: the link's
        axis, then the revolute axis through the platform joint).
    detq : ndarray, shape (N, 3)
        ``det Q_i`` per link.
    """
    rot = np.ascontiguousarray(pose.rotation.reshape(-1, 3, 3))
    n = rot.shape[0]
    link_dir = np.ascontiguousarray(ik.link_directions.reshape(n, 3, 3))
    jac = np.empty((n, 6, 6))
    wrench = np.empty((n, 6, 6))
    detq = np.empty((n, 3))
    with np.errstate(divide="ignore", invalid="ignore"):
        _kernels.jacobian(
            rot,
            geom.joints_k,
            link_dir,
            geom.axes,
            geom.variant,
            geom.link_length,
            jac,
            wrench,
            detq,
        )
    return jac, wrench, detq


def motor_jacobian(
    geom: KinematicGeometry, pose: Pose, ik: InverseKinematicsSolution
) -> np.ndarray:
    """``J`` with ``b_dot = J @ (v, omega)``.

    Parameters
    ----------
    geom : KinematicGeometry
    pose : Pose
        Single or batched pose.
    ik : InverseKinematicsSolution
        The inverse kinematics of ``pose`` (same mode).

    Returns
    -------
    ndarray, shape (6, 6) or (N, 6, 6)
        Rows ``(b0x, b0y, b1x, b1y, b2x, b2y)`` in m/s, columns ``(v, omega)`` per
        m/s and rad/s. Infinite or NaN entries at an inverse singularity.
    """
    jac, _, _ = jacobian_terms(geom, pose, ik)
    return jac if pose.is_batch else jac[0]


def singularity_measures(
    geom: KinematicGeometry, pose: Pose, ik: InverseKinematicsSolution, length_scale: float
) -> SingularityMeasures:
    """Distances to the inverse and direct singularities.

    Parameters
    ----------
    geom : KinematicGeometry
    pose : Pose
    ik : InverseKinematicsSolution
        Inverse kinematics of ``pose``.
    length_scale : float
        Length dividing the moment parts of W, m (the platform radius).
    """
    _, wrench, detq = jacobian_terms(geom, pose, ik)
    return measures_from_terms(wrench, detq, ik, length_scale, pose.is_batch)


def measures_from_terms(
    wrench: np.ndarray,
    detq: np.ndarray,
    ik: InverseKinematicsSolution,
    length_scale: float,
    batch: bool = True,
    jacobi: bool = False,
) -> SingularityMeasures:
    """:func:`singularity_measures` from the Jacobian kernel's outputs (:func:`jacobian_terms`).

    Parameters
    ----------
    wrench : ndarray, shape (N, 6, 6)
        The constraint lines ``W``.
    detq : ndarray, shape (N, 3)
        ``det Q_i`` per link.
    ik : InverseKinematicsSolution
        Inverse kinematics of the same poses.
    length_scale : float
        Length dividing the moment parts of W, m (the platform radius).
    batch : bool
        The poses are a batch (else ``N`` = 1 and the measures are unbatched).
    jacobi : bool
        The extreme singular values of ``W`` by the one-sided Jacobi kernel
        (:func:`planner.kinematics._kernels.extreme_singular_values`, about half
        the cost of LAPACK's batched SVD), LAPACK's only where the measure is
        below :data:`JACOBI_FLOOR`: the two agree to about 1e-13 relative above
        it, less closely (each to its own rounding) near a direct singularity.
    """
    scaled = wrench.copy()
    scaled[:, :, 3:] /= length_scale
    finite = np.isfinite(scaled).all(axis=(1, 2))
    sigma = np.full((scaled.shape[0], 2), np.nan)  # (smallest, largest)
    lapack = finite
    if np.any(finite) and jacobi:
        extremes = np.empty((int(np.count_nonzero(finite)), 2))
        _kernels.extreme_singular_values(np.ascontiguousarray(scaled[finite]), extremes)
        sigma[finite] = extremes
        lapack = finite & ~(sigma[:, 0] >= JACOBI_FLOOR * sigma[:, 1])
    if np.any(lapack):
        sigma[lapack] = np.linalg.svd(scaled[lapack], compute_uv=False)[:, [-1, 0]]
    measure = sigma[:, 0] / sigma[:, 1]
    to_vertical = np.asarray(ik.branch_margin)
    to_horizontal = np.arcsin(np.clip(np.abs(ik.link_directions[..., 2]), 0.0, 1.0))
    if batch:
        return SingularityMeasures(np.abs(detq), to_vertical, to_horizontal, measure, sigma[:, 0])
    return SingularityMeasures(np.abs(detq[0]), to_vertical, to_horizontal, measure[0], sigma[0, 0])
