"""A plan refused by validation: its refusals carry the worst ratio's axis, value, limit, time.

They used to carry ``motor_axis`` ``""`` and ``value``/``limit`` None while the
detail named "motor 2 x at 200 %". The oracle is a dense sampling of the plan
itself (no validator code): its largest |force| and |velocity| per motor axis.
"""

from __future__ import annotations

import numpy as np
import pytest

from hw_adapter.errors import ExecutionRefusedError
from hw_adapter.safety import SafetyConfig, preflight, validation_refusal
from planner import Limits, Robot, plan_path
from planner.errors import Rejection
from planner.model.labels import motor_axis
from planner.model.pose import Pose

ROBOT = Robot.paper()
MADE_WITH = Limits(force=26.0, velocity=2.0)
SERVICE = Limits(force=13.0, velocity=1.0)


def _goal() -> Pose:
    home = ROBOT.home_pose()
    return Pose(home.position + np.array([0.04, 0.02, 0.0]), home.rotation)


@pytest.fixture(scope="module")
def refusals():
    plan = plan_path(ROBOT, [ROBOT.home_pose(), _goal()], MADE_WITH)
    measured = np.asarray(ROBOT.inverse_kinematics(ROBOT.home_pose()))
    with pytest.raises(ExecutionRefusedError) as info:
        preflight(plan, ROBOT, SERVICE, measured, 1000.0, SafetyConfig())
    return plan, info.value.refusals


@pytest.mark.parametrize(
    ("name", "member"), [("force", "motor_force"), ("velocity", "motor_velocity")]
)
def test_a_limit_refusal_names_the_axis_value_limit_and_time(refusals, name, member):
    plan, found = refusals
    t = np.linspace(0.0, plan.duration, 40_001)
    values = np.abs(getattr(plan.sample(t), member)).reshape(len(t), 6)
    k, axis = np.unravel_index(int(np.argmax(values)), values.shape)
    peak = float(values[k, axis])
    limit = getattr(SERVICE, name)
    assert peak > 1.05 * limit  # the plan really goes over this limit
    (refusal,) = [r for r in found if f"of its {name} limit" in r.detail]
    assert refusal.check == "validate"
    assert refusal.motor_axis == motor_axis(int(axis)), refusal
    assert refusal.limit == limit
    # The continuous-time peak: at least the sampled one, and close to it.
    assert refusal.value is not None
    assert peak * (1 - 1e-9) <= refusal.value <= peak * 1.005, (refusal.value, peak)
    assert refusal.time is not None
    assert abs(refusal.time - float(t[k])) <= 0.01 * plan.duration, (refusal.time, t[k])
    assert refusal.motor_axis in refusal.detail


def test_other_refusals_keep_empty_structured_fields():
    """A rejection that is not a limit's ratio has no axis, value or limit to give."""
    singular = Rejection("singularity", 0.3, None, "direct measure 0.01, nearest inverse 0.5 rad")
    step = Rejection("jerk", 0.2, None, "motor 1 x acceleration steps by 3 m/s^2 at a knot", np.inf)
    for rejection in (singular, step):
        refusal = validation_refusal(rejection, SERVICE)
        assert (refusal.motor_axis, refusal.value, refusal.limit) == ("", None, None)
        assert refusal.time == rejection.time and refusal.detail == rejection.describe()
