"""Platform poses: position of K* in N and rotation of K in N, single or batched.

Quaternions are scalar-last ``[x, y, z, w]``. Roll-pitch-yaw follows the usual
robotics convention (rotations about the fixed x, y, z axes of N, in that
order: ``R = Rz(yaw) @ Ry(pitch) @ Rx(roll)``). Note that the paper calls the
rotation about the vertical axis "roll"; this code calls it yaw.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from planner.errors import PoseError
from planner.model import so3

__all__ = [
    "UNIT_QUATERNION_TOLERANCE",
    "Pose",
    "rotation_about",
    "rotation_from_quaternion",
    "rotation_from_rpy",
]

_ORTHO_TOL = 1e-8

UNIT_QUATERNION_TOLERANCE = 1e-6
"""Largest ``abs(|q| - 1)`` :meth:`Pose.from_quaternion` accepts (then normalises).

A quaternion computed in float64 is unit to 1e-15, one computed in float32
to 1e-7; one that is further off was not meant as a rotation ([0, 0, 0, 2],
or angles typed into it: [0, 0, 90, 1]) or was rounded when printed (four
decimals leave up to 1e-4): normalise it first. The HTTP API checks its
quaternions against this one.
"""


@dataclass(frozen=True, eq=False)
class Pose:
    """Pose of the platform frame K in the table frame N.

    Attributes
    ----------
    position : ndarray, shape (3,) or (N, 3)
        Position of K* in N, m.
    rotation : ndarray, shape (3, 3) or (N, 3, 3)
        Rotation matrix of K in N (columns are K's axes expressed in N).

    A batch is the same type with a leading dimension; ``len(pose)`` is the
    batch size and ``pose[i]`` one pose of it.
    """

    position: np.ndarray
    rotation: np.ndarray

    def __post_init__(self) -> None:
        p = np.array(self.position, dtype=float)
        r = np.array(self.rotation, dtype=float)
        if p.shape[-1:] != (3,) or p.ndim not in (1, 2):
            raise PoseError(f"position must have shape (3,) or (N, 3), got {p.shape}")
        if r.shape != (*p.shape[:-1], 3, 3):
            raise PoseError(
                f"rotation must have shape {(*p.shape[:-1], 3, 3)} to match position, got {r.shape}"
            )
        if not np.isfinite(p).all():
            raise PoseError(f"position is not finite at {_first_bad(p)}")
        if not np.isfinite(r).all():
            raise PoseError(f"rotation is not finite at {_first_bad(r)}")
        err = np.abs(np.swapaxes(r, -1, -2) @ r - np.eye(3)).max(axis=(-1, -2))
        det = np.linalg.det(r)
        bad = (err > _ORTHO_TOL) | (det < 0)
        if np.any(bad):
            idx = int(np.flatnonzero(np.atleast_1d(bad))[0])
            e = float(np.atleast_1d(err)[idx])
            d = float(np.atleast_1d(det)[idx])
            where = "" if p.ndim == 1 else f" at pose {idx}"
            raise PoseError(
                f"rotation{where} is not a proper rotation matrix "
                f"(|R^T R - I| = {e:.3g}, det = {d:.6g})"
            )
        p.setflags(write=False)
        r.setflags(write=False)
        object.__setattr__(self, "position", p)
        object.__setattr__(self, "rotation", r)

    @classmethod
    def _trusted(cls, position: np.ndarray, rotation: np.ndarray) -> Pose:
        """A pose from arrays already known to be valid (kernel output); no checks."""
        pose = object.__new__(cls)
        position.setflags(write=False)
        rotation.setflags(write=False)
        object.__setattr__(pose, "position", position)
        object.__setattr__(pose, "rotation", rotation)
        return pose

    # Constructors -------------------------------------------------------

    @classmethod
    def from_quaternion(cls, position: np.ndarray, quaternion: np.ndarray) -> Pose:
        """Pose from a position (m) and a scalar-last unit quaternion ``[x, y, z, w]``.

        Parameters
        ----------
        position : array_like, shape (3,) or (N, 3)
            Position of K* in N, m.
        quaternion : array_like, shape (4,) or (N, 4)
            Rotation of K in N, scalar last, unit length within
            :data:`UNIT_QUATERNION_TOLERANCE` (1e-6, the round-off of
            float arithmetic); normalised here.

        Raises
        ------
        PoseError
            (a ``ValueError``) a quaternion whose norm is further than 1e-6
            from 1, naming ``|q|``: it is refused, never silently normalised.
        """
        q = np.array(quaternion, dtype=float)
        if q.shape[-1:] == (4,) and q.ndim in (1, 2) and np.isfinite(q).all():
            norm = np.atleast_1d(np.linalg.norm(q, axis=-1))
            off = (np.abs(norm - 1.0) > UNIT_QUATERNION_TOLERANCE) & (norm >= 1e-9)  # 0: below
            if off.any():
                i = int(np.flatnonzero(off)[0])
                where = "" if q.ndim == 1 else f" {i}"
                raise PoseError(
                    f"quaternion{where} is not unit length (|q| = {norm[i]:.7g}); give "
                    f"[x, y, z, w] with |q| within {UNIT_QUATERNION_TOLERANCE:g} of 1 "
                    "(normalise it, q / |q|, if it was rounded), or angles with Pose.from_rpy"
                )
        return cls(position, rotation_from_quaternion(q))

    @classmethod
    def from_rpy(cls, position: np.ndarray, rpy: np.ndarray) -> Pose:
        """Pose from a position (m) and roll, pitch, yaw about N's x, y, z (rad).

        Parameters
        ----------
        position : array_like, shape (3,) or (N, 3)
            Position of K* in N, m.
        rpy : array_like, shape (3,) or (N, 3)
            Roll, pitch, yaw, rad: ``R = Rz(yaw) @ Ry(pitch) @ Rx(roll)``;
            each within one turn, ``|angle| <= 2 pi``.

        Raises
        ------
        PoseError
            (a ``ValueError``) an angle over one turn: no rotation needs one,
            and degrees given as radians are (30 rad is 1719 deg); the message
            gives the reading in degrees and ``np.radians`` of the input.
        """
        a = np.array(rpy, dtype=float)
        if a.shape[-1:] == (3,) and a.ndim in (1, 2) and np.isfinite(a).all():
            over = np.abs(a) > 2 * np.pi
            if over.any():
                k = tuple(int(i) for i in np.argwhere(over)[0])
                row = a if a.ndim == 1 else a[k[0]]
                where = "" if a.ndim == 1 else f" of pose {k[0]}"
                name = ("roll", "pitch", "yaw")[k[-1]]
                shown = ", ".join(f"{v:g}" for v in row)
                raise PoseError(
                    f"rpy are in radians, each within one turn (2 pi): {name}{where} = "
                    f"{row[k[-1]]:g} rad ({np.degrees(row[k[-1]]):.0f} deg); if [{shown}] is in "
                    f"degrees, give np.radians([{shown}])"
                )
        return cls(position, rotation_from_rpy(a))

    @classmethod
    def stack(cls, poses: list[Pose]) -> Pose:
        """Batch of single poses, shape (N, ...)."""
        if not poses:
            raise PoseError("cannot stack an empty list of poses")
        return cls(
            np.stack([np.asarray(p.position) for p in poses]),
            np.stack([np.asarray(p.rotation) for p in poses]),
        )

    # Views --------------------------------------------------------------

    @property
    def is_batch(self) -> bool:
        """True when the pose carries a leading batch dimension."""
        return self.position.ndim == 2

    def __len__(self) -> int:
        if not self.is_batch:
            raise TypeError("a single Pose has no length")
        return self.position.shape[0]

    def __getitem__(self, index: int | slice | np.ndarray) -> Pose:
        if not self.is_batch:
            raise TypeError("a single Pose cannot be indexed")
        return Pose(self.position[index], self.rotation[index])

    @property
    def quaternion(self) -> np.ndarray:
        """Scalar-last unit quaternion ``[x, y, z, w]`` with ``w >= 0``, shape (4,) or (N, 4)."""
        return quaternion_from_rotation(self.rotation)

    @property
    def rpy(self) -> np.ndarray:
        """Roll, pitch, yaw about N's x, y, z (rad), shape (3,) or (N, 3)."""
        r = self.rotation
        pitch = np.arcsin(np.clip(-r[..., 2, 0], -1.0, 1.0))
        roll = np.arctan2(r[..., 2, 1], r[..., 2, 2])
        yaw = np.arctan2(r[..., 1, 0], r[..., 0, 0])
        return np.stack([roll, pitch, yaw], axis=-1)

    def joint_positions(self, joints_in_platform: np.ndarray) -> np.ndarray:
        """Points fixed in K expressed in N (eq. 3: ``p_i = q + R p_i^p``).

        Parameters
        ----------
        joints_in_platform : ndarray, shape (3, 3)
            Points in K, one per row, m.

        Returns
        -------
        ndarray, shape (3, 3) or (N, 3, 3)
            The points in N, m.
        """
        return self.position[..., None, :] + np.einsum(
            "...ij,kj->...ki", self.rotation, joints_in_platform
        )

    def __repr__(self) -> str:
        if self.is_batch:
            return f"Pose(batch of {len(self)})"
        return (
            f"Pose(position={np.round(self.position, 6).tolist()}, "
            f"quaternion={np.round(self.quaternion, 6).tolist()})"
        )


def _first_bad(a: np.ndarray) -> tuple[int, ...]:
    return tuple(int(i) for i in np.argwhere(~np.isfinite(a))[0])


def rotation_from_quaternion(quaternion: np.ndarray) -> np.ndarray:
    """Rotation matrices from scalar-last quaternions.

    Parameters
    ----------
    quaternion : array_like, shape (4,) or (N, 4)
        ``[x, y, z, w]``; normalized here.

    Returns
    -------
    ndarray, shape (3, 3) or (N, 3, 3)
    """
    q = np.array(quaternion, dtype=float)
    if q.shape[-1:] != (4,) or q.ndim not in (1, 2):
        raise PoseError(f"quaternion must have shape (4,) or (N, 4), got {q.shape}")
    if not np.isfinite(q).all():
        raise PoseError("quaternion is not finite")
    norm = np.linalg.norm(q, axis=-1, keepdims=True)
    if np.any(norm < 1e-9):
        raise PoseError("quaternion has zero norm")
    x, y, z, w = np.moveaxis(q / norm, -1, 0)
    return np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)], -1),
            np.stack([2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)], -1),
            np.stack([2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], -1),
        ],
        axis=-2,
    )


def quaternion_from_rotation(rotation: np.ndarray) -> np.ndarray:
    """Scalar-last unit quaternions (``w >= 0``) from rotation matrices.

    Parameters
    ----------
    rotation : ndarray, shape (3, 3) or (N, 3, 3)

    Returns
    -------
    ndarray, shape (4,) or (N, 4)
    """
    r = np.asarray(rotation, dtype=float)
    single = r.ndim == 2
    r = r.reshape(-1, 3, 3)
    tr = np.trace(r, axis1=1, axis2=2)
    diag = np.diagonal(r, axis1=1, axis2=2)
    # Shepperd's method: pick the largest of w^2, x^2, y^2, z^2 for stability.
    choices = np.concatenate([tr[:, None], diag], axis=1)
    k = np.argmax(choices, axis=1)
    q = np.empty((r.shape[0], 4))
    for case in range(4):
        m = k == case
        if not np.any(m):
            continue
        rr = r[m]
        if case == 0:
            s = 2 * np.sqrt(1 + tr[m])
            q[m] = np.stack(
                [
                    (rr[:, 2, 1] - rr[:, 1, 2]) / s,
                    (rr[:, 0, 2] - rr[:, 2, 0]) / s,
                    (rr[:, 1, 0] - rr[:, 0, 1]) / s,
                    s / 4,
                ],
                -1,
            )
        else:
            i = case - 1
            j, kk = (i + 1) % 3, (i + 2) % 3
            s = 2 * np.sqrt(1 + rr[:, i, i] - rr[:, j, j] - rr[:, kk, kk])
            v = np.empty((rr.shape[0], 4))
            v[:, i] = s / 4
            v[:, j] = (rr[:, j, i] + rr[:, i, j]) / s
            v[:, kk] = (rr[:, kk, i] + rr[:, i, kk]) / s
            v[:, 3] = (rr[:, kk, j] - rr[:, j, kk]) / s
            q[m] = v
    q *= np.where(q[:, 3:4] < 0, -1.0, 1.0)
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    return q[0] if single else q


def rotation_about(axis: np.ndarray, angle: np.ndarray) -> np.ndarray:
    """Rotation matrices about a fixed axis (Rodrigues' formula).

    Parameters
    ----------
    axis : array_like, shape (3,) or (N, 3)
        Rotation axis, normalized here.
    angle : array_like, shape () or (N,)
        Rotation angle, rad, right-handed about ``axis``.

    Returns
    -------
    ndarray, shape (3, 3) or (N, 3, 3)
    """
    a = np.asarray(axis, dtype=float)
    a = a / np.linalg.norm(a, axis=-1, keepdims=True)
    t = np.asarray(angle, dtype=float)
    shape = np.broadcast_shapes(a.shape[:-1], t.shape)
    a = np.broadcast_to(a, (*shape, 3))
    t = np.broadcast_to(t, shape)
    k = so3.hat(a)
    s = np.sin(t)[..., None, None]
    c = np.cos(t)[..., None, None]
    return np.eye(3) + s * k + (1 - c) * (k @ k)


def rotation_from_rpy(rpy: np.ndarray) -> np.ndarray:
    """Rotation matrices ``Rz(yaw) @ Ry(pitch) @ Rx(roll)``.

    Parameters
    ----------
    rpy : array_like, shape (3,) or (N, 3)
        Roll, pitch, yaw, rad.

    Returns
    -------
    ndarray, shape (3, 3) or (N, 3, 3)
    """
    a = np.array(rpy, dtype=float)
    if a.shape[-1:] != (3,) or a.ndim not in (1, 2):
        raise PoseError(f"rpy must have shape (3,) or (N, 3), got {a.shape}")
    if not np.isfinite(a).all():
        raise PoseError("rpy is not finite")
    cr, cp, cy = np.cos(a[..., 0]), np.cos(a[..., 1]), np.cos(a[..., 2])
    sr, sp, sy = np.sin(a[..., 0]), np.sin(a[..., 1]), np.sin(a[..., 2])
    return np.stack(
        [
            np.stack([cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr], -1),
            np.stack([sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr], -1),
            np.stack([-sp, cp * sr, cp * cr], -1),
        ],
        axis=-2,
    )
