"""The validator compares a plan's ends with the requested ones (``start``, ``goal``, twists).

Each plan here is a real, valid plan of another request: a path plan from a
start 0.1 mm away, to a goal 0.1 mm away, from an orientation 1 mrad away,
or ending with a path speed where rest is asked. Only the request given to
the validator differs, so nothing but the end check can reject it. The
expected gaps come from the requests themselves (the shift, the angle, the
path speed along a straight translation), not from the planner.
"""

from __future__ import annotations

import numpy as np
import pytest

from planner import Pose, Robot
from planner.errors import PlanRejectedError, Rejection
from planner.model.limits import Limits
from planner.model.pose import rotation_about
from planner.plan.plan import Certificate, Plan
from planner.plan.validate import END_TOLERANCES, validate
from planner.planning.dispatch import plan_waypoints
from planner.planning.toppra.planner import plan_path

ROBOT = Robot.paper()
A = Pose(np.array([-0.06, 0.0, 0.13]), np.eye(3))
B = Pose(np.array([0.06, 0.02, 0.13]), np.eye(3))


def _shifted(pose: Pose, dx: float = 0.0, angle: float = 0.0) -> Pose:
    rotation = rotation_about(np.array([0.0, 0.0, 1.0]), angle) @ pose.rotation
    return Pose(pose.position + np.array([dx, 0.0, 0.0]), rotation)


def _rejection(plan: Plan, **ends: object) -> Rejection:
    with pytest.raises(PlanRejectedError) as info:
        validate(plan, ROBOT, Limits(), **ends)  # type: ignore[arg-type]
    (only,) = info.value.rejections
    return only


@pytest.fixture(scope="module")
def plan() -> Plan:
    return plan_path(ROBOT, [A, B])


def test_a_real_plan_passes_and_its_certificate_says_how_close(plan: Plan) -> None:
    certificate = validate(plan, ROBOT, Limits(), start=A, goal=B)
    start, goal = certificate.ends
    assert (start.end, goal.end) == ("start", "goal")
    for gap in (start, goal):
        assert gap.position is not None and gap.position < 1e-12
        assert gap.rotation is not None and gap.rotation < 1e-12
        assert gap.velocity < 1e-12 and gap.angular_velocity < 1e-12
    assert Certificate.from_dict(certificate.to_dict()) == certificate
    # Without ends nothing is compared, as before.
    assert validate(plan, ROBOT, Limits()).ends == ()


def test_the_planners_certificates_carry_the_requested_ends(plan: Plan) -> None:
    assert plan.certificate is not None and [g.end for g in plan.certificate.ends] == [
        "start",
        "goal",
    ]
    dispatched = plan_waypoints(ROBOT, [A, B], Limits(), "path")
    assert dispatched.certificate is not None and len(dispatched.certificate.ends) == 2


@pytest.mark.parametrize("end", ["start", "goal"])
def test_a_plan_shifted_a_tenth_of_a_millimetre_is_rejected_naming_the_end(end: str) -> None:
    a, b = (_shifted(A, dx=1e-4), B) if end == "start" else (A, _shifted(B, dx=-1e-4))
    shifted = plan_path(ROBOT, [a, b])
    validate(shifted, ROBOT, Limits(), start=a, goal=b)  # valid for its own request
    rejection = _rejection(shifted, start=A, goal=B)
    assert rejection.check == end
    assert rejection.time == (0.0 if end == "start" else shifted.duration)
    assert rejection.sample == (0 if end == "start" else len(shifted.times) - 1)
    assert f"the motion's {end} differs from the requested {end} in position by 0.0001 m" in (
        rejection.detail
    )
    assert rejection.ratio == pytest.approx(1e-4 / END_TOLERANCES["position"], rel=1e-6)


def test_a_start_rotated_one_milliradian_is_rejected() -> None:
    a = _shifted(A, angle=1e-3)
    rotated = plan_path(ROBOT, [a, B])
    rejection = _rejection(rotated, start=A, goal=B)
    assert rejection.check == "start"
    assert "rotation by 0.001 rad (tolerance 1e-05 rad)" in rejection.detail
    assert "position" not in rejection.detail


def test_an_end_moving_where_rest_was_asked_is_rejected() -> None:
    speed = 0.02  # m/s of the path parameter: along a translation, the platform's speed
    moving = plan_path(ROBOT, [A, B], end_speed=speed)
    rejection = _rejection(moving, start=A, goal=B)
    assert rejection.check == "goal"
    assert "velocity by 0.02 m/s (tolerance 1e-05 m/s)" in rejection.detail
    assert "rest requested" in rejection.detail
    # The twist the request implies, from the geometry alone, is accepted.
    direction = (B.position - A.position) / np.linalg.norm(B.position - A.position)
    twist = np.concatenate([speed * direction, np.zeros(3)])
    certificate = validate(moving, ROBOT, Limits(), start=A, goal=B, end_twist=twist)
    assert certificate.ends[1].velocity < 1e-12
    # ... and a twist asked where the plan stops is rejected the other way round.
    stopping = _rejection(plan_path(ROBOT, [A, B]), goal=B, end_twist=twist)
    assert stopping.check == "goal" and "velocity by 0.02 m/s" in stopping.detail


def test_gaps_within_the_tolerance_pass() -> None:
    near = plan_path(ROBOT, [_shifted(A, dx=0.5 * END_TOLERANCES["position"]), B])
    certificate = validate(near, ROBOT, Limits(), start=A, goal=B)
    assert certificate.ends[0].position == pytest.approx(0.5 * END_TOLERANCES["position"])


def test_malformed_ends_are_refused(plan: Plan) -> None:
    with pytest.raises(ValueError, match="start must be a single Pose"):
        validate(plan, ROBOT, Limits(), start=Pose.stack([A, B]))
    with pytest.raises(ValueError, match="end_twist must be 6 finite numbers"):
        validate(plan, ROBOT, Limits(), goal=B, end_twist=np.array([0.0, np.nan, 0, 0, 0, 0]))
