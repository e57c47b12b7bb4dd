"""The validator's kinematics solved once per instant change nothing it finds or stores.

Against the old route (:mod:`tests.support.validator_old_route`: the robot's
public per-pose calls, each solving its own inverse kinematics and Jacobian,
a knot's second side from its own pose), on plans of every law (path,
control, jerk; with via poses and knots; a plan of ``plan_time_optimal``)
and on a rejected plan of each kind: every certificate field, every
rejection and every stored sample column agree to 1e-12 (relative, with
1e-15 absolute for zeros).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable

import numpy as np
import pytest

from planner import Pose, Robot
from planner.errors import PlanRejectedError, Rejection
from planner.model.limits import Limits
from planner.model.pose import rotation_about
from planner.plan.build import plan_from_motion
from planner.plan.motion import Motion
from planner.plan.plan import PLAN_ARRAYS, Plan
from planner.plan.validate import certified_plan, validate
from planner.planning.optimal.planner import plan_time_optimal
from planner.planning.toppra.planner import plan_path
from tests.support.close import assert_close
from tests.support.motions import control_motion, jerk_motion
from tests.support.poses import OPTIMAL_BENCHMARK_MOVES
from tests.support.validator_old_route import old_route

ROBOT = Robot.paper()
A = Pose(np.array([-0.08, 0.0, 0.13]), np.eye(3))
VIA = Pose(np.array([0.0, 0.04, 0.15]), rotation_about(np.array([1.0, 0, 0]), 0.1))
B = Pose(np.array([0.05, 0.05, 0.14]), rotation_about(np.array([0, 0, 1.0]), 0.3))


def _path_motion() -> Motion:
    """``plan_path`` through a via pose."""
    motion = plan_path(ROBOT, [A, VIA, B]).motion
    assert motion is not None
    return motion


def _control_motion() -> Motion:
    return control_motion(A)


def _jerk_motion() -> Motion:
    return jerk_motion(A)


def _optimal_motion() -> Motion:
    motion = plan_time_optimal(ROBOT, *OPTIMAL_BENCHMARK_MOVES["combined"]).motion
    assert motion is not None
    return motion


JERK_LIMITS = Limits(jerk=1e4, acceleration=20.0)
PLANS = {
    "path with a via pose": (_path_motion, Limits()),
    "control": (_control_motion, Limits()),
    "jerk": (_jerk_motion, JERK_LIMITS),
    "plan_time_optimal": (_optimal_motion, Limits()),
}


def _at(motion: Motion, t: float) -> Pose:
    state = motion.state(np.array([t]))
    return Pose(state.pose.position[0], state.pose.rotation[0])


def _both(fn: Callable[[], object]) -> tuple[object, object]:
    """``fn()`` on the new route, then on the old one."""
    new = fn()
    with old_route():
        old = fn()
    return new, old


def _rejections(fn: Callable[[], object]) -> tuple[Rejection, ...]:
    with pytest.raises(PlanRejectedError) as caught:
        fn()
    return caught.value.rejections


@pytest.mark.parametrize("name", list(PLANS))
def test_every_certificate_field_and_stored_column_as_on_the_old_route(name: str) -> None:
    make, limits = PLANS[name]
    motion = make()
    start, goal = _at(motion, 0.0), _at(motion, motion.duration)
    new, old = _both(lambda: certified_plan(ROBOT, limits, "m", motion, start=start, goal=goal))
    assert isinstance(new, Plan) and isinstance(old, Plan)
    for column in PLAN_ARRAYS:
        assert_close(getattr(new, column), getattr(old, column), column)
    assert_close(new.certificate, old.certificate, "certified_plan")
    assert new.certificate is not None and new.certificate.points > len(new.times) // 2
    # The samples of plan_from_motion (the build's motor state of each instant, once)
    # and validate of a plan given whole.
    built_new, built_old = _both(lambda: plan_from_motion(ROBOT, limits, "m", motion))
    for column in PLAN_ARRAYS:
        assert_close(getattr(built_new, column), getattr(built_old, column), f"built {column}")
    assert isinstance(built_old, Plan)
    checked = _both(lambda: validate(built_old, ROBOT, limits, start=start, goal=goal))
    assert_close(*checked, "validate")


def _tampered(plan: Plan) -> Plan:
    force = plan.motor_force.copy()
    force[len(force) // 2, 1, 0] += 0.5
    return dataclasses.replace(plan, motor_force=force)


REJECTED = {
    "force": (_control_motion, Limits(force=2.0), {}),
    "velocity": (_path_motion, Limits(velocity=0.05), {}),
    "work volume": (_control_motion, Limits(table_margin=0.093), {}),  # in mid-motion
    "singularity": (_path_motion, Limits(singularity_margin=0.5), {}),
    "ends": (_path_motion, Limits(), {"goal": A, "end_twist": np.full(6, 0.01)}),
    "jerk steps": (_control_motion, JERK_LIMITS, {}),
}
CHECKS = {
    "force": "force",
    "velocity": "velocity",
    "work volume": "work_volume",
    "singularity": "singularity",
    "ends": "goal",
    "jerk steps": "jerk",
}


@pytest.mark.parametrize("name", list(REJECTED))
def test_every_rejection_as_on_the_old_route(name: str) -> None:
    make, limits, ends = REJECTED[name]
    motion = make()

    def certify() -> Plan:
        return certified_plan(ROBOT, limits, "m", motion, **ends)

    new, old = _both(lambda: _rejections(certify))
    assert_close(new, old, "certified_plan")
    assert CHECKS[name] in {r.check for r in new}  # type: ignore[attr-defined]
    plan = plan_from_motion(ROBOT, Limits(), "m", motion)
    new, old = _both(lambda: _rejections(lambda: validate(plan, ROBOT, limits, **ends)))
    assert_close(new, old, "validate")


def test_a_tampered_column_rejected_as_on_the_old_route() -> None:
    plan = _tampered(plan_from_motion(ROBOT, Limits(), "m", _control_motion()))
    new, old = _both(lambda: _rejections(lambda: validate(plan, ROBOT, Limits())))
    assert_close(new, old, "validate")
    assert [r.check for r in new] == ["consistency"]  # type: ignore[attr-defined]
