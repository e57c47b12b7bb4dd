"""The forces a motor-space track needs, from its motor positions alone.

Nothing of the planner's motion is used: the platform is followed along the
motor positions by forward kinematics (Newton from a known pose, each sample
from the last), its twist is ``J^-1`` of the motor velocities by finite
differences of the positions, its acceleration the finite differences of that
twist (second-order ``np.gradient``: centred inside, one-sided at the ends),
and the motor forces are the robot's inverse dynamics there (gravity, the
coupling through the links, friction). Across an instant where the
acceleration steps, a centred difference averages the two sides, so the
forces found stay between the two sides' (they are affine in the
acceleration) up to O(h).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from planner import Pose, Robot

__all__ = ["TrackForces", "track_forces"]


@dataclass(frozen=True)
class TrackForces:
    """What a motor track needs, sample by sample.

    Attributes
    ----------
    poses : Pose
        Batch of N platform poses.
    twist, accel : ndarray, shape (N, 6)
        ``(v, omega)`` (m/s, rad/s) and ``(a, alpha)`` (m/s^2, rad/s^2) in N.
    force : ndarray, shape (N, 3, 2)
        Inverse dynamics at those, N.
    static : ndarray, shape (N, 3, 2)
        Inverse dynamics at rest at the same poses (what holds the robot), N.
    """

    poses: Pose
    twist: np.ndarray
    accel: np.ndarray
    force: np.ndarray
    static: np.ndarray

    @property
    def dynamic(self) -> np.ndarray:
        """The part beyond holding the robot (a force feed-forward), (N, 3, 2) N."""
        return self.force - self.static


def track_forces(robot: Robot, positions: np.ndarray, dt: float, first: Pose) -> TrackForces:
    """Follow motor positions ``(N, 3, 2)`` (m, every ``dt`` s) from the pose ``first``.

    ``first`` need only be near the pose of ``positions[0]`` (the tracking
    converges to the assembly continuous with it).
    """
    p = np.asarray(positions, dtype=float)
    n = len(p)
    poses, pose = [], first
    for k in range(n):
        pose = robot.track_forward_kinematics(p[k], pose)
        poses.append(pose)
    batch = Pose.stack(poses)
    velocity = np.gradient(p.reshape(n, 6), dt, axis=0, edge_order=2)
    twist = np.linalg.solve(robot.jacobian(batch), velocity[..., None])[..., 0]
    accel = np.gradient(twist, dt, axis=0, edge_order=2)
    rest = np.zeros((n, 6))
    force = np.asarray(robot.inverse_dynamics(batch, twist, accel)).reshape(n, 3, 2)
    static = np.asarray(robot.inverse_dynamics(batch, rest, rest)).reshape(n, 3, 2)
    return TrackForces(batch, twist, accel, force, static)
