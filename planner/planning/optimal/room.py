"""Room for limits that peak between the nodes: tighter node bounds where a solution went over.

The optimal-control problem bounds the forces and the smooth work-volume
constraints at its nodes, and the motor velocities at its nodes and the middle
of each interval (:mod:`planner.planning.optimal.problem`); between them the
motion can go over. When the validator rejects a solution, each
interval of its motion is sampled once at :data:`ROOM_SAMPLES` interior points
(:func:`interior`) and, where a bound is exceeded there, the bounds of that
row at the interval's two ends are tightened by the excess, and the planner
re-solves warm
(:func:`planner.planning.optimal.planner.plan_time_optimal`). Heuristics to
steer the solver: the validator stays the judge.
"""

from __future__ import annotations

import functools
from typing import NamedTuple

import casadi as ca
import numpy as np

from planner.kinematics.casadi_form import casadi_inverse_kinematics, smooth_constraints
from planner.model.limits import Limits
from planner.model.params import RobotParams
from planner.plan.interval_law import IntervalLaw
from planner.plan.motion import MotionState
from planner.plan.validate import TOLERANCES
from planner.planning.optimal.problem import FORCE_TIGHTENING, smooth_bounds
from planner.robot import Robot

__all__ = [
    "ROOM_SAMPLES",
    "WORK_VOLUME_OVERSHOOT",
    "Interior",
    "force_room",
    "interior",
    "jerk_force_room",
    "smooth_values",
    "velocity_room",
    "work_volume_room",
]

ROOM_SAMPLES = 16
"""Interior samples per interval when looking for limits that peak between nodes."""
WORK_VOLUME_OVERSHOOT = 2.0
"""A work-volume bound is tightened by this many times the excess found between nodes."""
VELOCITY_OVERSHOOT = 1.0
"""A motor-velocity bound is tightened by this many times the relative excess found
between the checked points."""


class Interior(NamedTuple):
    """A motion sampled inside its intervals, once for every room it is searched for.

    Attributes
    ----------
    states : MotionState
        The motion at ``segments * ROOM_SAMPLES`` interior times, interval by
        interval (:data:`ROOM_SAMPLES` per interval).
    segments : int
        The motion's number of intervals ``n``.
    """

    states: MotionState
    segments: int


def interior(motion: IntervalLaw) -> Interior:
    """``motion`` at :data:`ROOM_SAMPLES` evenly spread points inside each interval."""
    n = motion.segments
    h = np.diff(motion.knots)
    frac = (np.arange(ROOM_SAMPLES) + 0.5) / ROOM_SAMPLES
    seg = np.repeat(np.arange(n), ROOM_SAMPLES)
    t = motion.knots[seg] + np.tile(frac, n) * h[seg]
    return Interior(motion.state(t, segment=seg), n)


def _force_shrink(robot: Robot, limits: Limits, inside: Interior) -> np.ndarray | None:
    """Per interval and axis (6, n), the factor that brings its peak force to the bound.

    The solver's bound (the limit times FORCE_TIGHTENING); 1 where the peak is
    within it. None when no force goes over the limit itself.
    """
    st, n = inside
    f = np.abs(robot.inverse_dynamics(st.pose, st.twist, st.accel).reshape(n, ROOM_SAMPLES, 6))
    peak = f.max(axis=1).T  # (6, n)
    if not np.any(peak > limits.force):
        return None  # within the limit itself: the solution was rejected for something else
    ratio = peak / (limits.force * FORCE_TIGHTENING)
    return np.where(ratio > 1.0, 1.0 / ratio, 1.0)


def force_room(
    robot: Robot, limits: Limits, inside: Interior, scale: np.ndarray
) -> np.ndarray | None:
    """Tighter force-bound factors (12, n+1) where a force peaks between nodes, or None.

    Only when some force inside an interval goes over the limit itself (a
    solution rejected for something else gets no force room: tighter forces
    could not help it). Then, wherever an axis goes over the solver's bound
    (the limit times
    :data:`~planner.planning.optimal.problem.FORCE_TIGHTENING`) inside an
    interval, that axis's bound at the interval's two ends (its outgoing
    force at the first node, its incoming one at the second) shrinks by the
    excess ratio.

    Parameters
    ----------
    inside : Interior
        The solved motion inside its ``n`` intervals (:func:`interior`).
    scale : ndarray, shape (12, n+1)
        The factors of the solve that gave the motion (1 where untouched).
    """
    shrink = _force_shrink(robot, limits, inside)
    if shrink is None:
        return None
    out = scale.copy()
    out[6:12, :-1] *= shrink  # outgoing force at the interval's first node
    out[0:6, 1:] *= shrink  # incoming force at its second node
    return out


def jerk_force_room(
    robot: Robot, limits: Limits, inside: Interior, scale: np.ndarray
) -> np.ndarray | None:
    """Tighter force-bound factors (6, points) of the jerk-limited problem, or None.

    As :func:`force_room`, for
    :class:`~planner.planning.optimal.jerk_problem.JerkProblem`, whose force
    variables sit at the ``n + 1`` nodes and then at each of
    :data:`~planner.planning.optimal.jerk_problem.DYNAMIC_INTERIOR` of every
    interval: wherever an axis goes over the solver's bound inside an
    interval, that axis's bound at all of the interval's force points (its two
    nodes and its interior points) shrinks by the excess ratio.

    Parameters
    ----------
    inside : Interior
        The solved motion inside its ``n`` intervals (:func:`interior`).
    scale : ndarray, shape (6, points)
        The factors of the solve that gave the motion (1 where untouched).
    """
    shrink = _force_shrink(robot, limits, inside)
    if shrink is None:
        return None
    n = inside.segments
    out = scale.copy()
    out[:, :n] *= shrink  # the interval's first node
    out[:, 1 : n + 1] *= shrink  # its second node
    for start in range(n + 1, scale.shape[1], n):  # each interior fraction, interval by interval
        out[:, start : start + n] *= shrink
    return out


def velocity_room(
    robot: Robot, limits: Limits, inside: Interior, scale: np.ndarray
) -> np.ndarray | None:
    """Tighter motor-velocity factors (6, n) where a velocity peaks between checked points.

    Only when some motor velocity inside an interval goes over the limit by
    more than the validator's tolerance (``TOLERANCES["velocity"]``; the
    problem bounds the velocities at the nodes and at
    :data:`~planner.planning.optimal.problem.INTERIOR` fractions of each
    interval). Then, for every interval and axis whose peak ``v`` is above
    the limit ``V``, the factor on that interval's velocity bounds (its
    interior rows and its two nodes, :meth:`Problem.bounds
    <planner.planning.optimal.problem.Problem.bounds>`) shrinks by
    :data:`VELOCITY_OVERSHOOT` times the relative excess ``v / V - 1``: the
    re-solved peak settles about on the limit, within the tolerance (twice
    the excess, acting on any excess above the limit, cost the combined move
    on 20 intervals 1.5e-4 of its duration against 0.8e-4).

    Parameters
    ----------
    inside : Interior
        The solved motion inside its ``n`` intervals (:func:`interior`).
    scale : ndarray, shape (6, n)
        The factors of the solve that gave the motion (1 where untouched).
    """
    st, n = inside
    v = np.abs(robot.motor_velocities(st.pose, st.twist).reshape(n, ROOM_SAMPLES, 6))
    ratio = v.max(axis=1).T / limits.velocity  # (6, n)
    if not np.any(ratio > 1.0 + TOLERANCES["velocity"]):
        return None  # within what the validator accepts: rejected for something else
    shrink = np.where(ratio > 1.0, 1.0 - VELOCITY_OVERSHOOT * (ratio - 1.0), 1.0)
    return scale * shrink


@functools.lru_cache(maxsize=8)
def _smooth_function(params: RobotParams, mode: tuple[int, ...]) -> ca.Function:
    """``g(p (3,), R (3, 3))``: the problem's smooth work-volume expressions of one pose."""
    p = ca.SX.sym("p", 3)
    r = ca.SX.sym("R", 3, 3)
    legs = casadi_inverse_kinematics(params, p, r, mode)  # type: ignore[arg-type]
    return ca.Function("smooth", [p, r], [smooth_constraints(params, legs, r, Limits())[0]])


def smooth_values(robot: Robot, position: np.ndarray, rotation: np.ndarray) -> np.ndarray:
    """The smooth work-volume expressions (rows, m) of ``m`` poses.

    Parameters
    ----------
    position : ndarray, shape (m, 3)
        m.
    rotation : ndarray, shape (m, 3, 3)
    """
    fn = _smooth_function(robot.params, tuple(int(v) for v in robot.mode))
    rot = np.ascontiguousarray(np.transpose(rotation, (1, 0, 2)).reshape(3, -1))
    return np.asarray(fn(position.T, rot))


def work_volume_room(
    robot: Robot, limits: Limits, inside: Interior, room: np.ndarray
) -> np.ndarray | None:
    """Tighter work-volume bounds (2, rows, n+1) where the motion leaves them between nodes.

    Inside each interval the smooth work-volume expressions (the problem's
    own, :func:`planner.kinematics.casadi_form.smooth_constraints`, with the
    margins of ``limits`` in their bounds) are evaluated; where a row goes
    below its lower or above its upper bound, that row's bound at the
    interval's two ends is tightened by :data:`WORK_VOLUME_OVERSHOOT` times
    the excess (in the row's unit: m, a sine or cosine, rad; by the excess
    alone the peak settles on the tightened bound, round after round). A
    node between two such intervals takes the larger excess. A link out of
    reach inside an interval (NaN expressions) gives no room there.

    Parameters
    ----------
    inside : Interior
        The solved motion inside its ``n`` intervals (:func:`interior`).
    room : ndarray, shape (2, rows, n+1)
        How far the solve that gave the motion had raised each lower bound
        (``room[0]``) and lowered each upper bound (``room[1]``), per node.

    Returns
    -------
    ndarray or None
        ``room`` plus this motion's excesses, or None where no row went over.
    """
    st, n = inside
    g = smooth_values(robot, st.pose.position, st.pose.rotation)  # (rows, n * S)
    lo, hi = smooth_bounds(robot.params, tuple(int(v) for v in robot.mode), limits)
    rows = len(lo)
    below = (lo[:, None] - g).reshape(rows, n, ROOM_SAMPLES).max(axis=2)  # (rows, n)
    above = (g - hi[:, None]).reshape(rows, n, ROOM_SAMPLES).max(axis=2)
    excess = np.maximum(np.stack([below, above]), 0.0)  # (2, rows, n)
    if not np.any(excess > 0.0):
        return None
    excess *= WORK_VOLUME_OVERSHOOT
    at_nodes = np.zeros_like(room)
    at_nodes[:, :, :-1] = excess  # the interval's first node
    at_nodes[:, :, 1:] = np.maximum(at_nodes[:, :, 1:], excess)  # and its second
    return room + at_nodes
