"""plan_path against the exact bang-bang optimum, its motion between samples, and errors."""

from __future__ import annotations

import math

import numpy as np
import pytest

from planner import Pose, Robot
from planner.errors import (
    InfeasiblePlanError,
    PathOutsideWorkVolumeError,
    PlanningError,
    PlanTooLongError,
    UnreachablePoseError,
)
from planner.model.limits import Limits
from planner.model.pose import rotation_about
from planner.planning.toppra.planner import plan_path
from tests.support.oracles import bang_bang_duration
from tests.support.poses import unit

TRANSLATIONS = [
    ([-0.1, 0.0, 0.1414], [0.1, 0.0, 0.1414]),
    ([-0.15, -0.05, 0.12], [0.12, 0.08, 0.12]),
    ([0.0, -0.1, 0.16], [0.0, 0.1, 0.16]),
    ([-0.02, 0.0, 0.13], [0.02, 0.0, 0.13]),  # too short to reach the speed limit
]


@pytest.mark.parametrize(("a", "b"), TRANSLATIONS)
@pytest.mark.parametrize("variant", ["revolute_at_motor", "spherical_at_motor"])
def test_translation_matches_exact_bang_bang(variant: str, a: list, b: list) -> None:
    robot = Robot.paper(variant)
    limits = Limits()
    start, goal = Pose(np.array(a), np.eye(3)), Pose(np.array(b), np.eye(3))
    exact = bang_bang_duration(robot, start, goal, limits)
    plan = plan_path(robot, [start, goal], limits)
    assert plan.duration == pytest.approx(exact, rel=1e-4)
    assert plan.duration >= exact * (1 - 1e-6)  # never faster than the optimum
    cert = plan.certificate
    assert cert is not None
    assert cert.ratio("force").bound <= 1.001 and cert.ratio("velocity").bound <= 1.001


def test_dense_reevaluation_of_a_curved_plan() -> None:
    robot = Robot.paper()
    waypoints = [
        Pose(np.array([-0.1, -0.05, 0.13]), np.eye(3)),
        Pose(np.array([0.0, 0.06, 0.15]), rotation_about([0, 0, 1.0], 0.4)),
        Pose(np.array([0.1, 0.0, 0.12]), rotation_about([1.0, 0, 0], 0.2)),
    ]
    plan = plan_path(robot, waypoints)
    # 50 kHz between the stored samples: within 0.1 % of the limits.
    t = np.linspace(0.0, plan.duration, int(plan.duration * 50_000) + 1)
    smp = plan.sample(t)
    assert np.abs(smp.motor_force).max() <= 13.0 * 1.001
    assert np.abs(smp.motor_velocity).max() <= 1.0 * 1.001
    # The motion is one motion: the positions' central differences are its
    # velocities, the velocities' its accelerations (away from the knots).
    dt = t[1] - t[0]
    knots = plan.motion.knots
    near = np.abs(t[1:-1, None] - knots[None, :]).min(axis=1) <= dt
    # ... and away from the spline's knots, where the jerk steps.
    s = plan.motion.law.evaluate(t)[0]
    for sw in plan.motion.path.waypoint_s[1:-1]:
        near |= (s[:-2] <= sw) & (s[2:] >= sw)
    dp = (smp.pose.position[2:] - smp.pose.position[:-2]) / (2 * dt)
    np.testing.assert_allclose(dp[~near], smp.twist[1:-1, :3][~near], atol=1e-7)
    dv = (smp.twist[2:] - smp.twist[:-2]) / (2 * dt)
    np.testing.assert_allclose(dv[~near], smp.accel[1:-1][~near], atol=1e-3)
    np.testing.assert_allclose(
        plan.positions[[0, -1]], [waypoints[0].position, waypoints[-1].position], atol=1e-12
    )
    np.testing.assert_allclose(plan.twists[[0, -1]], 0.0, atol=1e-9)
    # Some limit binds: the plan is as fast as the limits allow somewhere.
    assert (
        max(plan.certificate.ratio("force").ratio, plan.certificate.ratio("velocity").ratio) > 0.99
    )


def test_boundary_speed() -> None:
    robot = Robot.paper()
    a, b = (Pose(np.array(p), np.eye(3)) for p in TRANSLATIONS[0])
    plan = plan_path(robot, [a, b], start_speed=0.3, end_speed=0.2)
    np.testing.assert_allclose(np.linalg.norm(plan.twists[0, :3]), 0.3, rtol=1e-9)
    np.testing.assert_allclose(np.linalg.norm(plan.twists[-1, :3]), 0.2, rtol=1e-9)
    with pytest.raises(InfeasiblePlanError) as info:
        plan_path(robot, [a, b], start_speed=3.0)
    assert info.value.reason.constraint == "boundary_speed"
    assert info.value.reason.boundary == "start"
    assert info.value.reason.limit == pytest.approx(1.0)  # the velocity limit binds here
    text = str(info.value)
    assert "start speed 3 m/s is above the largest feasible 1 m/s at s = 0 m" in text, text


def test_force_limit_below_gravity_load_explains_smallest_feasible() -> None:
    robot = Robot.paper()
    a, b = (Pose(np.array(p), np.eye(3)) for p in TRANSLATIONS[0])
    with pytest.raises(InfeasiblePlanError) as info:
        plan_path(robot, [a, b], Limits(force=1.0))
    reason = info.value.reason
    assert reason.constraint == "force"
    static = np.abs(robot.inverse_dynamics(a, np.zeros(6), np.zeros(6))).max()
    assert reason.required == pytest.approx(static, rel=1e-6)
    assert reason.smallest_feasible == pytest.approx(static, rel=2e-3)
    assert "motor" in reason.motor_axis
    text = str(info.value)
    assert f"needs {static:.5g} N, limit 1 N; feasible from a limit of" in text, text
    assert text.endswith(" N"), text
    # And the smallest feasible limit is indeed feasible.
    plan_path(robot, [a, b], Limits(force=reason.smallest_feasible))


def test_a_waypoint_off_the_table_is_named_with_its_own_violation() -> None:
    # Not where the path first crosses the edge on its way there (0.37 mm past it
    # at s = 0.208 m, as plan_path used to say), but the waypoint itself.
    robot = Robot.paper()
    a = Pose(np.array([0.0, 0.0, 0.14]), np.eye(3))
    b = Pose(np.array([0.4, 0.0, 0.14]), np.eye(3))
    with pytest.raises(UnreachablePoseError) as info:
        plan_path(robot, [a, b])
    err = info.value
    assert err.failed_indices == (1,)
    violation = err.failures[0].violations[0]
    assert violation.constraint.value == "table" and "motor 0" in str(err)
    # The motor is past the edge by about the distance the platform is past the
    # last reachable x at this height (0.21 m, found by bisection without the planner).
    lo, hi = 0.0, 0.4
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        reachable = robot.solve_inverse(Pose(np.array([mid, 0.0, 0.14]), np.eye(3))).reachable
        lo, hi = (mid, hi) if bool(np.all(reachable)) else (lo, mid)
    assert abs(violation.margin) == pytest.approx(0.4 - lo, rel=0.1)


def test_singularity_margin_blocks_the_path() -> None:
    # Both waypoints are reachable (the IK holds no singularity margin), but the
    # start is within the direct-singularity margin: the path check refuses it.
    robot = Robot.paper()
    a = Pose.from_quaternion(
        np.array([0.0476, -0.0584, 0.0931]), unit([0.1082, -0.1508, -0.1468, 0.9716])
    )
    b = Pose.from_quaternion(
        np.array([-0.0499, 0.1078, 0.1495]), unit([-0.0084, 0.1291, 0.0669, 0.9893])
    )
    assert np.all(robot.solve_inverse(Pose.stack([a, b])).reachable)
    with pytest.raises(PathOutsideWorkVolumeError) as info:
        plan_path(robot, [a, b], Limits(singularity_margin=0.02))
    assert info.value.violation.constraint.value == "direct_singularity"
    assert info.value.waypoint == 0
    # The message names the measure and the margin it is below (the measure of
    # the start pose by the robot's own public call).
    measure = float(robot.singularity(a).direct_measure)
    assert measure < 0.02
    assert f"measure is {measure:.4g} there, below limits.singularity_margin = 0.02" in str(
        info.value
    )


def test_a_goal_beyond_the_cone_limit_is_named_as_the_waypoint() -> None:
    robot = Robot.paper()
    a = Pose(np.array([0.0, 0.0, 0.14]), np.eye(3))
    b = Pose(np.array([0.0, 0.0, 0.14]), rotation_about([0, 0, 1.0], math.radians(89)))
    with pytest.raises(UnreachablePoseError, match="waypoint 1: link 0: cone_limit") as info:
        plan_path(robot, [a, b])
    assert info.value.failed_indices == (1,)


def test_bad_requests() -> None:
    robot = Robot.paper()
    a = Pose(np.array([0.0, 0.0, 0.14]), np.eye(3))
    with pytest.raises(PlanningError, match="at least two"):
        plan_path(robot, [a])
    with pytest.raises(PlanningError, match="coincide"):
        plan_path(robot, [a, a])
    with pytest.raises(PlanningError, match="rate_hz"):
        plan_path(robot, [a, Pose(np.array([0.1, 0.0, 0.14]), np.eye(3))], rate_hz=0)


CROSSING = (
    Pose(np.array([-0.1, 0.0, 0.14]), np.eye(3)),
    Pose(np.array([0.1, 0.05, 0.13]), np.eye(3)),
)


def test_limits_far_below_what_the_path_needs_are_refused_before_anything_is_sampled(
    monkeypatch,
) -> None:
    """A velocity limit of 1 um/s on a 0.2 m move: a plan of days, whose samples at 1 kHz
    asked for gigabytes until a MemoryError (or the kernel's kill). It is refused with
    its duration, which is at least the largest motor-axis travel over the limit (a
    bound from the end poses' inverse kinematics alone), and nothing is sampled; the
    optimal planner refuses it from its path law, without a solve."""
    import planner.plan.build as build
    from planner.plan.sampling import MAX_PLAN_DURATION_S
    from planner.planning.optimal.planner import plan_time_optimal

    def sampled(*args: object, **kwargs: object) -> None:
        raise AssertionError("a motion beyond the bound was sampled")

    monkeypatch.setattr(build, "stored_times", sampled)
    robot = Robot.paper()
    start, goal = CROSSING
    travel = np.abs(robot.inverse_kinematics(goal) - robot.inverse_kinematics(start)).max()
    for v in (1e-6, 1e-4):
        with pytest.raises(PlanTooLongError) as info:
            plan_path(robot, [start, goal], Limits(velocity=v))
        assert info.value.duration >= travel / v * (1 - 1e-9), (info.value.duration, travel / v)
        assert info.value.max_duration == MAX_PLAN_DURATION_S == 120.0
        assert "longer than a plan may last (120 s)" in str(info.value)
    with pytest.raises(PlanTooLongError):
        plan_time_optimal(robot, start, goal, Limits(velocity=1e-4))


def test_the_duration_bound_is_on_the_plans_own_duration(monkeypatch) -> None:
    """With the bound just above a plan's duration it plans; just below, it is refused."""
    import planner.plan.sampling as sampling

    robot = Robot.paper()
    duration = plan_path(robot, list(CROSSING)).duration
    monkeypatch.setattr(sampling, "MAX_PLAN_DURATION_S", duration * 1.001)
    assert plan_path(robot, list(CROSSING)).duration == pytest.approx(duration, rel=1e-9)
    monkeypatch.setattr(sampling, "MAX_PLAN_DURATION_S", duration * 0.999)
    with pytest.raises(PlanTooLongError) as info:
        plan_path(robot, list(CROSSING))
    assert info.value.duration == pytest.approx(duration, rel=1e-9)
