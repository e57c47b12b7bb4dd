"""``certified_plan`` gives the plan and certificate of ``plan_from_motion`` then ``validate``.

It evaluates each instant once (the stored samples come from the validator's
own evaluation of the motion), so the two routes must agree: every column to
rounding, the certificate exactly, and the same rejections.
"""

from __future__ import annotations

import numpy as np
import pytest

from planner import Pose, Robot
from planner.errors import PlanRejectedError
from planner.model.limits import Limits
from planner.model.pose import rotation_about
from planner.plan.build import plan_from_motion
from planner.plan.motion import Motion
from planner.plan.plan import PLAN_ARRAYS
from planner.plan.validate import certified_plan, validate
from planner.planning.toppra.planner import plan_path
from tests.support.motions import control_motion, jerk_motion

ROBOT = Robot.paper()
A = Pose(np.array([-0.08, 0.0, 0.13]), np.eye(3))
B = Pose(np.array([0.05, 0.05, 0.14]), rotation_about(np.array([0, 0, 1.0]), 0.3))


def _path_motion() -> Motion:
    return plan_path(ROBOT, [A, B]).motion


def _control_motion() -> Motion:
    return control_motion(A)


def _jerk_motion() -> Motion:
    return jerk_motion(A)


@pytest.mark.parametrize(
    ("make", "limits"),
    [
        (_path_motion, Limits()),
        (_control_motion, Limits()),
        (_jerk_motion, Limits(jerk=1e4, acceleration=20.0)),
    ],
)
@pytest.mark.parametrize("rate_hz", [250.0, 1000.0])
def test_the_same_plan_and_certificate_as_building_then_validating(make, limits, rate_hz) -> None:
    motion = make()
    end = motion.state(np.array([motion.duration]))
    goal = Pose(end.pose.position[0], end.pose.rotation[0])
    built = plan_from_motion(ROBOT, limits, "m", motion, rate_hz, {"k": 1})
    expected = validate(built, ROBOT, limits, rate_hz=1000.0, start=A, goal=goal)
    plan = certified_plan(
        ROBOT, limits, "m", motion, rate_hz, {"k": 1}, check_rate_hz=1000.0, start=A, goal=goal
    )
    for name in PLAN_ARRAYS:
        np.testing.assert_allclose(
            getattr(plan, name), getattr(built, name), rtol=1e-12, atol=1e-15
        )
    assert plan.certificate == expected
    assert (plan.method, plan.stats, plan.law, plan.limits) == ("m", {"k": 1}, motion, limits)


def test_the_same_rejections() -> None:
    motion, tight = _control_motion(), Limits(force=2.0)
    built = plan_from_motion(ROBOT, tight, "m", motion, 1000.0)
    with pytest.raises(PlanRejectedError) as expected:
        validate(built, ROBOT, tight, goal=A)
    with pytest.raises(PlanRejectedError) as got:
        certified_plan(ROBOT, tight, "m", motion, 1000.0, goal=A)
    assert got.value.rejections == expected.value.rejections
    assert {r.check for r in got.value.rejections} >= {"force", "goal"}
