"""Assemble a :class:`~planner.plan.plan.Plan`: from a planner's motion, or from sampled states.

Motors, forces and provenance are added here: every motor quantity comes from
the robot model of the platform state.
"""

from __future__ import annotations

import dataclasses
from functools import cache
from importlib import metadata
from typing import Any

import numpy as np

from planner.model.limits import Limits
from planner.model.pose import Pose
from planner.plan.instants import instants, motor_state_once
from planner.plan.motion import Motion, MotionState
from planner.plan.plan import Plan
from planner.plan.sampling import check_plan_duration, knot_sides, stored_times
from planner.robot import Robot

__all__ = [
    "package_versions",
    "plan_from_motion",
    "plan_from_states",
    "stored_grid",
    "stored_states",
]

_PACKAGES = ("planar-robot", "numpy", "scipy", "numba", "toppra", "ruckig", "casadi")


@cache
def package_versions() -> dict[str, str]:
    """Versions of the packages that make plans (``"absent"`` where not installed)."""
    out = {}
    for name in _PACKAGES:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = "absent"
    return out


def plan_from_states(
    robot: Robot,
    limits: Limits,
    method: str,
    times: np.ndarray,
    pose: Pose,
    twist: np.ndarray,
    accel: np.ndarray,
    stats: dict[str, Any] | None = None,
) -> Plan:
    """A plan from sampled platform states, every motor quantity from the model.

    Parameters
    ----------
    robot : Robot
    limits : Limits
    method : str
        What made the states.
    times : ndarray, shape (T,)
        s.
    pose : Pose
        Batch of T poses.
    twist, accel : ndarray, shape (T, 6)
        In N.
    stats : dict, optional
        Solver statistics to keep.
    """
    motors, vel, acc = motor_state_once(robot, pose, twist, accel, instants(times))
    force = robot.inverse_dynamics(pose, twist, accel)
    return Plan(
        times=times,
        positions=pose.position,
        rotations=pose.rotation,
        twists=twist,
        accels=accel,
        motors=motors,
        motor_velocity=vel,
        motor_acceleration=acc,
        motor_force=force,
        method=method,
        params=robot.params,
        mode=robot.mode,
        limits=limits,
        stats=dict(stats or {}),
        versions=package_versions(),
    )


def stored_grid(motion: Motion, rate_hz: float = 1000.0) -> tuple[np.ndarray, np.ndarray]:
    """The times a plan of ``motion`` stores, and the segment each is taken from.

    The uniform grid at ``rate_hz`` and both sides of every interior knot
    (:func:`planner.plan.sampling.stored_times`), each side from its segment.

    Returns
    -------
    times : ndarray, shape (T,)
        s.
    segment : ndarray of int, shape (T,)
        The motion's segment of each time (the left one of a knot's first
        sample, the right one of its second).

    Raises
    ------
    PlanTooLongError
        The motion lasts longer than a plan may
        (:data:`~planner.plan.sampling.MAX_PLAN_DURATION_S`).
    """
    check_plan_duration(motion.duration, rate_hz)
    times = stored_times(motion.duration, rate_hz, motion.knots)
    sides = knot_sides(times)
    segment = np.where(
        sides > 0, motion.segment_of(times, "right"), motion.segment_of(times, "left")
    )
    return times, segment


def stored_states(motion: Motion, rate_hz: float = 1000.0) -> tuple[np.ndarray, MotionState]:
    """The times a plan of ``motion`` stores (:func:`stored_grid`), and the motion's states there.

    Returns
    -------
    times : ndarray, shape (T,)
        s.
    state : MotionState
        Poses, twists and accelerations at ``times``.
    """
    times, segment = stored_grid(motion, rate_hz)
    return times, motion.state(times, segment=segment)


def plan_from_motion(
    robot: Robot,
    limits: Limits,
    method: str,
    motion: Motion,
    rate_hz: float = 1000.0,
    stats: dict[str, Any] | None = None,
) -> Plan:
    """A plan that carries a planner's motion, sampled on its stored grid.

    The samples are the uniform grid at ``rate_hz`` and both sides of every
    interior knot (:func:`planner.plan.sampling.stored_times`).

    Parameters
    ----------
    robot : Robot
    limits : Limits
    method : str
        What made the motion.
    motion : Motion
        The planner's law.
    rate_hz : float
        Rate of the uniform part of the samples, Hz.
    stats : dict, optional
        Solver statistics to keep.
    """
    times, state = stored_states(motion, rate_hz)
    plan = plan_from_states(
        robot, limits, method, times, state.pose, state.twist, state.accel, stats
    )
    return dataclasses.replace(plan, law=motion)
