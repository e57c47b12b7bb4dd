"""The platform pose a set of measured motor centres holds (forward kinematics, one assembly).

The links close in up to eight assemblies for given motor centres
(:meth:`planner.robot.Robot.forward_kinematics`); the robot is in one whose
inverse kinematics in the robot's IK mode puts the motors back, and of those
the one in the work volume and nearest a reference pose (the plan's start for
an approach, home for the twin) is taken.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from planner.model.pose import Pose
from planner.robot import Robot

__all__ = ["SAME_POSE", "Assembly", "assembly_of", "pose_distance"]

SAME_POSE = 1e-6
"""Candidates closer than this (:func:`pose_distance`, m) are one assembly (a repeated root
of the forward kinematics), not two."""


def pose_distance(a: Pose, b: Pose, rotation_scale: float) -> float:
    """Distance of two single poses: ``|p_a - p_b| + rotation_scale * angle(R_a^T R_b)``, m.

    ``rotation_scale`` (m per rad) is the path planner's: the platform radius.
    """
    chord = float(np.linalg.norm(a.rotation - b.rotation)) / (2.0 * np.sqrt(2.0))
    angle = 2.0 * np.arcsin(min(1.0, chord))  # accurate at small angles, unlike arccos
    return float(np.linalg.norm(a.position - b.position)) + rotation_scale * angle


@dataclass(frozen=True)
class Assembly:
    """The assembly chosen for a set of motor centres, or why there is none.

    Attributes
    ----------
    pose : Pose or None
        The pose (None: no assembly of the robot's mode within the tolerance).
    reachable : bool
        Whether ``pose`` is in the work volume (its inverse kinematics checks).
    assemblies : int
        How many real assemblies the links close in (any IK branch).
    gap : float
        Largest distance of a motor centre from where the inverse kinematics
        (the robot's mode) of the best candidate puts it back, m (inf when
        there is no candidate; for ``pose`` at most the tolerance).
    others : tuple of Pose
        The other assemblies of the robot's mode in the work volume, nearest
        ``near`` first: the motors alone cannot tell the robot is not in one
        of them (empty on every one of 300 random reachable poses around home).
    """

    pose: Pose | None
    reachable: bool
    assemblies: int
    gap: float
    others: tuple[Pose, ...] = ()

    def describe(self, motors: np.ndarray, mode: tuple[int, ...], tolerance: float) -> str:
        """Why no pose was found (for a refusal)."""
        where = np.round(np.asarray(motors, dtype=float), 6).tolist()
        if self.assemblies == 0:
            return f"the links cannot close at the motor centres {where} m: no assembly"
        return (
            f"the motor centres {where} m form no pose of the robot's IK mode {mode}: of "
            f"{self.assemblies} assemblies, the closest puts a motor back "
            f"{self.gap * 1e6:.3g} um away (tolerance {tolerance * 1e6:.3g} um)"
        )


def assembly_of(robot: Robot, motors: np.ndarray, near: Pose, tolerance: float) -> Assembly:
    """The pose the motors hold: in the robot's IK mode, in the work volume, nearest ``near``.

    Parameters
    ----------
    robot : Robot
    motors : array_like, shape (3, 2)
        Motor centres in N, m (finite).
    near : Pose
        Single pose; among the candidates the nearest (:func:`pose_distance`,
        the platform radius per radian) is chosen.
    tolerance : float
        Largest distance of a motor centre from where the inverse kinematics of
        a candidate puts it back, m.

    Returns
    -------
    Assembly
        Those in the work volume come before the others; ``pose`` is None when
        no assembly is within ``tolerance``.

    Raises
    ------
    DegenerateMotorsError
        Non-finite or coincident motors, or a wrong shape.
    """
    m = np.asarray(motors, dtype=float).reshape(3, 2)
    found = robot.forward_kinematics(m)
    scale = robot.params.platform_radius
    candidates: list[tuple[tuple[bool, float], Pose, bool]] = []
    closest = np.inf
    for pose in found:
        sol = robot.solve_inverse(pose)
        back = np.asarray(sol.motors, dtype=float)
        gap = float(np.linalg.norm(back - m, axis=1).max()) if np.isfinite(back).all() else np.inf
        closest = min(closest, gap)
        if not gap <= tolerance:
            continue  # another IK branch
        key = (not bool(sol.reachable), pose_distance(pose, near, scale))
        candidates.append((key, pose, bool(sol.reachable)))
    if not candidates:
        return Assembly(None, False, len(found), closest)
    candidates.sort(key=lambda c: c[0])
    _, pose, reachable = candidates[0]
    others = tuple(
        p
        for _, p, inside in candidates[1:]
        if inside and pose_distance(p, pose, scale) > SAME_POSE  # not a repeated root
    )
    return Assembly(pose, reachable, len(found), closest, others)
