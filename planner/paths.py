"""Geometric platform paths in SE(3), parametrized by a path parameter ``s``.

A path maps ``s`` in ``[0, length]`` to a pose, with first and second
derivatives with respect to ``s``:

* ``first[:, :3] = dp/ds`` (m per unit s) and ``first[:, 3:] = omega_s``, the
  angular velocity per unit s in N, defined by ``dR/ds = [omega_s]x R``;
* ``second[:, :3] = d2p/ds2`` and ``second[:, 3:] = d omega_s / ds``.

A time law ``s(t)`` turns them into the platform twist and acceleration:
``xi = first * s_dot`` and ``xi_dot = first * s_ddot + second * s_dot**2``.

The parameter ``s`` is a length, m: position distance plus
``rotation_scale`` (the platform radius by default) times the rotation angle.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.interpolate import CubicSpline

from planner import so3
from planner.errors import PlanningError
from planner.pose import Pose

__all__ = ["PathDerivatives", "PathError", "SE3Path", "SplinePath", "StraightPath", "make_path"]


class PathError(PlanningError, ValueError):
    """A path cannot be built from the given waypoints (too few, coincident, ...)."""


@dataclass(frozen=True, eq=False)
class PathDerivatives:
    """Pose and its s-derivatives at a batch of path parameters.

    Attributes
    ----------
    s : ndarray, shape (N,)
        Path parameters, m.
    pose : Pose
        Batch of N poses.
    first : ndarray, shape (N, 6)
        ``(dp/ds, omega_s)``, per unit s.
    second : ndarray, shape (N, 6)
        ``(d2p/ds2, d omega_s/ds)``, per unit s^2.
    """

    s: np.ndarray
    pose: Pose
    first: np.ndarray
    second: np.ndarray


class SE3Path:
    """Base class: a path with ``length`` and ``evaluate(s)``.

    Attributes
    ----------
    waypoints : Pose
        The poses the path was built from (batch).
    waypoint_s : ndarray, shape (W,)
        Path parameter of each waypoint, m.
    """

    waypoints: Pose
    waypoint_s: np.ndarray

    @property
    def length(self) -> float:
        """Path parameter at the end, m."""
        return float(self.waypoint_s[-1])

    def evaluate(self, s: np.ndarray) -> PathDerivatives:
        """Pose, first and second derivatives at ``s`` (shape (N,), m)."""
        raise NotImplementedError

    def nearest_waypoint(self, s: float) -> int:
        """Index of the waypoint closest to path parameter ``s``."""
        return int(np.argmin(np.abs(self.waypoint_s - s)))

    def _check_s(self, s: np.ndarray) -> np.ndarray:
        s = np.atleast_1d(np.asarray(s, dtype=float))
        if not np.isfinite(s).all():
            raise PathError("path parameter is not finite")
        return np.clip(s, 0.0, self.length)


def _segment_length(
    p0: np.ndarray, p1: np.ndarray, r0: np.ndarray, r1: np.ndarray, scale: float
) -> float:
    angle = float(np.linalg.norm(so3.log(r1 @ r0.T)))
    return float(np.linalg.norm(p1 - p0)) + scale * angle


class StraightPath(SE3Path):
    """Straight line in position and slerp in orientation (constant rotation axis in N).

    Parameters
    ----------
    start, goal : Pose
        Single poses.
    rotation_scale : float
        Length per radian used in the path parameter, m/rad.
    """

    def __init__(self, start: Pose, goal: Pose, rotation_scale: float = 0.06) -> None:
        if start.is_batch or goal.is_batch:
            raise PathError("start and goal must be single poses")
        length = _segment_length(
            start.position, goal.position, start.rotation, goal.rotation, rotation_scale
        )
        if length < 1e-9:
            raise PathError("start and goal coincide: there is no path to time")
        self.waypoints = Pose.stack([start, goal])
        self.waypoint_s = np.array([0.0, length])
        self._p0 = start.position
        self._dp = (goal.position - start.position) / length
        self._r0 = start.rotation
        self._w = so3.log(goal.rotation @ start.rotation.T) / length

    def evaluate(self, s: np.ndarray) -> PathDerivatives:
        """Pose and s-derivatives at ``s`` (shape (N,), m)."""
        s = self._check_s(s)
        n = len(s)
        position = self._p0 + s[:, None] * self._dp
        rotation = so3.exp(s[:, None] * self._w) @ self._r0
        first = np.tile(np.concatenate([self._dp, self._w]), (n, 1))
        return PathDerivatives(s, Pose(position, rotation), first, np.zeros((n, 6)))


class SplinePath(SE3Path):
    """C2 cubic spline through waypoints, in position and in rotation vectors.

    Orientation: ``R(s) = exp(phi(s)) R_0`` with ``phi`` a cubic spline through
    the rotation vectors of the waypoints relative to the first (in N), unwrapped
    so that consecutive rotation vectors do not jump. Knots are placed by the
    segment lengths (chordal parametrization).

    Parameters
    ----------
    waypoints : Pose
        Batch of at least two poses.
    rotation_scale : float
        Length per radian used in the path parameter, m/rad.

    Notes
    -----
    The ends are natural (zero second derivative in s), so a path through two
    waypoints is the straight line.
    """

    def __init__(self, waypoints: Pose, rotation_scale: float = 0.06) -> None:
        if not waypoints.is_batch or len(waypoints) < 2:
            raise PathError("a spline path needs at least two waypoints")
        p = waypoints.position
        r = waypoints.rotation
        seg = np.array(
            [
                _segment_length(p[i], p[i + 1], r[i], r[i + 1], rotation_scale)
                for i in range(len(p) - 1)
            ]
        )
        tiny = np.flatnonzero(seg < 1e-9)
        if tiny.size:
            i = int(tiny[0])
            raise PathError(f"waypoints {i} and {i + 1} coincide")
        knots = np.concatenate([[0.0], np.cumsum(seg)])
        phi = so3.log(r @ r[0].T)
        phi = _unwrap_rotation_vectors(phi)
        self.waypoints = waypoints
        self.waypoint_s = knots
        self._r0 = r[0]
        self._p = CubicSpline(knots, p, bc_type="natural")
        self._phi = CubicSpline(knots, phi, bc_type="natural")

    def evaluate(self, s: np.ndarray) -> PathDerivatives:
        """Pose and s-derivatives at ``s`` (shape (N,), m)."""
        s = self._check_s(s)
        phi = self._phi(s)
        dphi = self._phi(s, 1)
        ddphi = self._phi(s, 2)
        jl = so3.left_jacobian(phi)
        omega = np.einsum("nij,nj->ni", jl, dphi)
        # d/ds J_l(phi(s)) along the path by a central difference in phi
        # (J_l is analytic; the step keeps the error near 1e-10).
        h = 1e-5
        djl = (so3.left_jacobian(phi + h * dphi) - so3.left_jacobian(phi - h * dphi)) / (2 * h)
        domega = np.einsum("nij,nj->ni", jl, ddphi) + np.einsum("nij,nj->ni", djl, dphi)
        rotation = so3.exp(phi) @ self._r0
        pose = Pose(self._p(s), rotation)
        first = np.concatenate([self._p(s, 1), omega], axis=1)
        second = np.concatenate([self._p(s, 2), domega], axis=1)
        return PathDerivatives(s, pose, first, second)


def _unwrap_rotation_vectors(phi: np.ndarray) -> np.ndarray:
    """Choose, for each rotation vector, the equivalent one closest to its predecessor."""
    out = phi.copy()
    for i in range(1, len(out)):
        theta = np.linalg.norm(out[i])
        if theta < 1e-12:
            continue
        axis = out[i] / theta
        candidates = [out[i], axis * (theta - 2 * np.pi), axis * (theta + 2 * np.pi)]
        out[i] = min(candidates, key=lambda c: float(np.linalg.norm(c - out[i - 1])))
    return out


def make_path(waypoints: Pose, rotation_scale: float = 0.06) -> SE3Path:
    """Straight path for two waypoints, C2 spline for more."""
    if not waypoints.is_batch:
        raise PathError("waypoints must be a batch of poses")
    if len(waypoints) == 2:
        return StraightPath(waypoints[0], waypoints[1], rotation_scale)
    return SplinePath(waypoints, rotation_scale)
