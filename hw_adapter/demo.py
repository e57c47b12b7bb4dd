"""The demo plan ``python -m hw_adapter.run`` executes: a gentle straight move (or loops)."""

from __future__ import annotations

import functools

import numpy as np

from planner.model.limits import Limits
from planner.model.pose import Pose
from planner.plan.plan import Plan
from planner.planning.toppra.planner import plan_path
from planner.robot import Robot

__all__ = ["DEMO_LIMITS", "demo_plan", "demo_waypoints"]

DEMO_LIMITS = Limits(velocity=0.25, acceleration=2.0)
"""Gentle limits: the demo plan lasts about half a second."""


def demo_waypoints(back_and_forth: int = 0) -> list[Pose]:
    """The demo plan's poses: a straight 10 cm at z = 0.14 m.

    With ``back_and_forth`` > 0, that many loops through a third pose, each back to the start.
    """
    a = Pose(np.array([-0.05, 0.0, 0.14]), np.eye(3))
    b = Pose(np.array([0.05, 0.02, 0.14]), np.eye(3))
    if not back_and_forth:
        return [a, b]
    c = Pose(np.array([0.0, -0.03, 0.14]), np.eye(3))
    return [a] + [b, c, a] * back_and_forth


@functools.cache
def demo_plan(back_and_forth: int = 0) -> Plan:
    """A straight move of 10 cm (``back_and_forth`` > 0: that many loops, longer).

    Cached: plan once per process.
    """
    return plan_path(Robot.paper(), demo_waypoints(back_and_forth), DEMO_LIMITS)
