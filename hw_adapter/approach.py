"""The approach move: from where the motors are to a plan's start, as a certified plan.

An approach is planned like any plan, never improvised in motor space:

1. :func:`hw_adapter.assembly.assembly_of` finds the platform pose the measured motors hold: every
   real assembly (forward kinematics), those whose inverse kinematics in the
   robot's mode puts the motors back within :data:`FK_TOLERANCE`, the one in
   the work volume nearest the plan's start (refused when another such one is
   in the work volume too: the motors cannot tell which the robot is in);
2. :func:`approach_plan` plans the move from that pose to the plan's start
   pose, rest to rest, under the limits the plan is validated against: with
   the path planner (:func:`~planner.planning.toppra.planner.plan_path`:
   gravity, the coupling through the links and friction in its force
   constraints; certified in continuous time), or, when ``limits.jerk`` is
   set, which the path planner cannot hold, with the time-optimal planner
   (:func:`~planner.planning.optimal.planner.plan_time_optimal`, through
   ``plan_jerk_limited``: constant platform jerks per interval, the motor
   jerk certified in continuous time, no fallback to a path plan); and
   validates it with its ends (:func:`~planner.plan.validate.validate`,
   ``start=`` the measured pose, ``goal=`` the plan's start, at rest).

Every failure is a :class:`~hw_adapter.errors.Refusal` ``"approach"`` that
names what failed (no assembly, the planner's own message); nothing moves.
:func:`hw_adapter.safety.preflight` samples the plan like any other
(``plan_track``: set-points with the force feed-forward) and joins it to the
plan's first set-point (:data:`JOIN_TOLERANCE`).
"""

from __future__ import annotations

import numpy as np

from hw_adapter.assembly import assembly_of, pose_distance
from hw_adapter.errors import ExecutionRefusedError, Refusal
from planner.errors import PlanarRobotError, PlanRejectedError
from planner.model.limits import Limits
from planner.model.pose import Pose
from planner.plan.plan import Plan
from planner.plan.validate import validate
from planner.planning.optimal.planner import plan_time_optimal
from planner.planning.toppra.planner import plan_path
from planner.robot import Robot

__all__ = [
    "FK_TOLERANCE",
    "JOIN_TOLERANCE",
    "approach_plan",
]

FK_TOLERANCE = 1e-6
"""Largest distance, m, of a motor centre from where the inverse kinematics (the
robot's mode) of the pose found for the measured motors puts it back."""

JOIN_TOLERANCE = 1e-9
"""Largest distance, m, of the approach's last set-point from the plan's first:
both are the inverse kinematics of one pose (the path's end is its goal
waypoint), so they agree to rounding."""


def _refused(detail: str) -> ExecutionRefusedError:
    return ExecutionRefusedError((Refusal("approach", detail),))


def approach_plan(
    robot: Robot, limits: Limits, measured: np.ndarray, start: Pose, rate_hz: float
) -> Plan:
    """The certified move, rest to rest, from the pose of ``measured`` to ``start``.

    Parameters
    ----------
    robot : Robot
    limits : Limits
        The limits the plan is validated against (the approach is held to them).
    measured : ndarray, shape (3, 2)
        Measured motor centres, m (finite).
    start : Pose
        The plan's first pose (single).
    rate_hz : float
        Stream rate, Hz: the plan's stored samples.

    Returns
    -------
    Plan
        Made by ``plan_path`` (``plan_time_optimal`` when ``limits.jerk`` is
        set: a jerk-limited plan, several seconds of CPU where ``plan_path``
        takes some 10 ms) from the measured pose to ``start`` and validated
        against ``limits`` with those ends at rest; ``plan.certificate`` holds
        its largest ratio of each limit in continuous time.

    Raises
    ------
    ExecutionRefusedError
        One refusal ``"approach"``: the motors form no pose of the robot's mode
        (naming the gap) or two in the work volume (naming how far apart), or
        the planner's message (unreachable, singular, limits that cannot be
        met), or the validator's reasons.
    """
    m = np.asarray(measured, dtype=float).reshape(3, 2)
    try:
        found = assembly_of(robot, m, start, FK_TOLERANCE)
    except PlanarRobotError as exc:
        raise _refused(f"no pose for the measured motors: {exc}") from None
    if found.pose is None:
        raise _refused(found.describe(m, robot.mode, FK_TOLERANCE))
    here = found.pose
    if found.others:  # planned from the wrong one, the motors would move another motion
        apart = pose_distance(found.others[0], here, robot.params.platform_radius)
        raise _refused(
            f"the measured motors hold {1 + len(found.others)} poses of the robot's IK mode "
            f"{robot.mode} in the work volume (the nearest to the plan's start at "
            f"{np.round(here.position, 4).tolist()} m, another {apart:.3g} m from it): "
            "which one the robot is in cannot be told from the motors"
        )
    try:
        if limits.jerk is None:
            plan = plan_path(robot, [here, start], limits, rate_hz=rate_hz)
        else:  # the path planner refuses a jerk limit (JerkNotLimitedError)
            plan = plan_time_optimal(robot, here, start, limits, rate_hz=rate_hz)
        validate(plan, robot, limits, start=here, goal=start)
    except PlanRejectedError as exc:
        reasons = "; ".join(r.describe() for r in exc.rejections[:4])
        raise _refused(f"the approach plan was rejected: {reasons}") from None
    except PlanarRobotError as exc:
        raise _refused(f"no approach from the measured pose to the plan's start: {exc}") from None
    return plan
