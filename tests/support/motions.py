"""Small motions of each law with knots, from a start pose: for the validator's tests."""

from __future__ import annotations

import numpy as np

from planner.model.pose import Pose
from planner.plan.control_law import ControlMotion
from planner.plan.jerk_law import JerkMotion
from planner.plan.motion import Motion

__all__ = ["control_motion", "jerk_motion"]


def control_motion(start: Pose) -> Motion:
    """Bang-bang in x and a yaw rate, 12 intervals of constant accelerations, rest to rest."""
    u = np.zeros((12, 6))
    u[:6, 0], u[6:, 0] = 4.0, -4.0
    u[:6, 5], u[6:, 5] = 20.0, -20.0
    first = np.concatenate([start.position, np.zeros(9)])
    return ControlMotion.integrate(first, u, 0.24, start.rotation)


def jerk_motion(start: Pose) -> Motion:
    """Constant jerks in x and in yaw, +J, -J, -J, +J over 16 intervals, rest to rest."""
    u = np.zeros((16, 6))
    for k, sign in enumerate((1.0, -1.0, -1.0, 1.0)):
        u[4 * k : 4 * k + 4, 0] = sign * 50.0
        u[4 * k : 4 * k + 4, 5] = sign * 100.0
    first = np.concatenate([start.position, np.zeros(15)])
    return JerkMotion.integrate(first, u, 0.32, start.rotation)
