"""Jerk-limited time-optimal motion (issue 11, part 2), checked without the planner's code.

The plan's exact motion is sampled at 20 kHz and the motor jerk is taken as
the third differences of the IK motor positions: a third difference divided
by ``dt^3`` is the average of the jerk against a positive kernel of unit
mass (the quadratic B-spline), so it can never exceed the largest jerk of a
motion whose acceleration is continuous, and it finds an acceleration step
as a spike of ``step / dt``. Velocities come from first differences of the
same positions; forces from the model at the samples.
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from planner import Limits, Pose, Robot
from planner.errors import PlanRejectedError
from planner.plan.io import PlanFormatError
from planner.plan.jerk_law import JerkMotion
from planner.plan.plan import Plan
from planner.plan.validate import validate
from planner.planning.jerk import JerkLimitedPlanningError, JerkNotLimitedError
from planner.planning.optimal.planner import plan_time_optimal
from planner.planning.toppra.planner import plan_path
from tests.support.poses import OPTIMAL_BENCHMARK_MOVES

ROBOT = Robot.paper()
MOVE = OPTIMAL_BENCHMARK_MOVES["x 0.2 m at z 0.12"]
JERK = 1000.0  # m/s^3: binding on this move (the jerk-free plan's accelerations step by ~30 m/s^2)
RATE_HZ = 20_000.0
TOLERANCE = 1e-3  # the 0.1 %


@pytest.fixture(scope="module")
def free() -> Plan:
    return plan_time_optimal(ROBOT, *MOVE)


@pytest.fixture(scope="module")
def plan() -> Plan:
    return plan_time_optimal(ROBOT, *MOVE, Limits(jerk=JERK))


def _motor_positions(plan: Plan, dt: float) -> np.ndarray:
    """IK motor positions (N, 6) of the exact motion on a uniform grid of step ``dt``."""
    t = np.arange(int(plan.duration / dt) + 1) * dt
    return ROBOT.inverse_kinematics(plan.sample(t).pose).reshape(len(t), 6)


def test_the_motor_jerk_by_third_differences_stays_within_the_limit(plan: Plan) -> None:
    assert plan.method == "optimal" and isinstance(plan.law, JerkMotion)
    dt = 1.0 / RATE_HZ
    jerk = np.diff(_motor_positions(plan, dt), n=3, axis=0) / dt**3
    peak = np.abs(jerk).max()
    assert peak <= JERK * (1 + TOLERANCE), peak
    assert peak >= 0.95 * JERK  # the limit binds: the test can fail


def test_the_solve_starts_from_the_jerk_free_optimum(plan: Plan) -> None:
    assert plan.stats["guess"] == "jerk-free optimum"
    assert plan.stats["jerk_free_optimal_s"] > 0


def test_with_a_via_pose_the_smooth_step_starts_it_and_the_plan_passes_the_pose() -> None:
    # Via poses are reached at the smooth step's node times, not the jerk-free
    # optimum's: that guess is the one used, and its plan holds every limit.
    via = Pose(np.array([0.0, 0.02, 0.125]), np.eye(3))
    plan = plan_time_optimal(ROBOT, MOVE[0], MOVE[1], Limits(jerk=JERK), via=[via])
    assert plan.stats["guess"] == "smooth step"
    dt = 1.0 / RATE_HZ
    motors = _motor_positions(plan, dt)
    assert np.abs(np.diff(motors, n=3, axis=0)).max() / dt**3 <= JERK * (1 + TOLERANCE)
    assert np.abs(np.diff(motors, axis=0)).max() / dt <= Limits().velocity * (1 + TOLERANCE)
    t = np.arange(int(plan.duration / dt) + 1) * dt
    gap = np.linalg.norm(plan.sample(t).pose.position - via.position, axis=1).min()
    assert gap < 1e-4, gap  # at 20 kHz a sample lies within 0.1 mm of the via pose


@pytest.mark.slow
def test_forces_that_peak_between_check_points_get_a_tighter_re_solve() -> None:
    # On the combined move at 10000 m/s^3 the accelerations ramp within an
    # interval and the first solution's force peaks 0.78 % over the limit
    # between the force points: rejected, it used to end in an error. One
    # re-solve with that interval's force bounds shrunk gives a valid plan.
    robot, limits = ROBOT, Limits(jerk=10_000.0)
    plan = plan_time_optimal(robot, *OPTIMAL_BENCHMARK_MOVES["combined"], limits)
    assert plan.stats["room_rounds"] >= 1
    dt = 1.0 / 50_000.0
    t = np.arange(int(plan.duration / dt) + 1) * dt
    st = plan.sample(t)
    forces = robot.inverse_dynamics(st.pose, st.twist, st.accel)
    assert np.abs(forces).max() <= limits.force * (1 + TOLERANCE)
    motors = robot.inverse_kinematics(st.pose).reshape(len(t), 6)
    assert np.abs(np.diff(motors, n=3, axis=0)).max() / dt**3 <= limits.jerk * (1 + TOLERANCE)


def test_the_jerk_free_plan_fails_the_same_check(free: Plan) -> None:
    # The same check on the plan without a jerk limit sees its acceleration steps.
    dt = 1.0 / RATE_HZ
    jerk = np.diff(_motor_positions(free, dt), n=3, axis=0) / dt**3
    assert np.abs(jerk).max() > 20 * JERK


def test_accelerations_are_continuous_at_every_knot(plan: Plan) -> None:
    knots = plan.law.knots[1:-1]
    left, right = plan.sample(knots, side="left"), plan.sample(knots, side="right")
    for name in ("accel", "motor_acceleration"):
        a, b = getattr(left, name), getattr(right, name)
        assert np.abs(a - b).max() <= 1e-9 * max(1.0, np.abs(a).max()), name
    # ... and the motion starts and ends at rest with zero acceleration.
    ends = plan.sample(np.array([0.0, plan.duration]))
    assert np.abs(ends.twist).max() < 1e-9 and np.abs(ends.accel).max() < 1e-6


def test_forces_and_velocities_stay_within_their_limits(plan: Plan) -> None:
    limits = Limits(jerk=JERK)
    dt = 1.0 / RATE_HZ
    velocity = np.diff(_motor_positions(plan, dt), axis=0) / dt
    assert np.abs(velocity).max() <= limits.velocity * (1 + TOLERANCE)
    t = np.linspace(0.0, plan.duration, 50_001)
    force = plan.sample(t).motor_force
    assert np.abs(force).max() <= limits.force * (1 + TOLERANCE)


def test_the_certificate_holds_the_jerk_limit_in_continuous_time(plan: Plan) -> None:
    cert = plan.certificate
    assert cert is not None and cert.exact
    jerk = cert.ratio("jerk")
    assert jerk.ratio <= jerk.bound <= 1 + TOLERANCE
    # The validator re-checks any resample, and a lower limit is refused by name.
    for rate in (100.0, 1000.0, 20_000.0):
        validate(plan.resample(rate), ROBOT, Limits(jerk=JERK))
    with pytest.raises(PlanRejectedError, match="jerk limit"):
        validate(plan, ROBOT, Limits(jerk=0.97 * JERK))


def test_other_laws_are_still_refused_under_a_jerk_limit(free: Plan) -> None:
    # The jerk-free optimal law's accelerations step at its nodes: unbounded jerk.
    with pytest.raises(PlanRejectedError, match="unbounded"):
        validate(free, ROBOT, Limits(jerk=1e6))


def test_the_plan_round_trips_as_version_3(plan: Plan) -> None:
    doc = plan.to_dict()
    assert doc["version"] == 3 and doc["motion"]["kind"] == "jerk"
    t = np.linspace(0.0, plan.duration, 777)
    for back in (Plan.from_json(plan.to_json()), Plan.from_bytes(plan.to_bytes())):
        np.testing.assert_array_equal(back.sample(t).motor_force, plan.sample(t).motor_force)
    with pytest.raises(PlanFormatError, match="version 3"):
        Plan.from_dict({**doc, "version": 2})


def test_a_failed_solve_raises_naming_why() -> None:
    # No plan that ignores the limit: a solve cut short is an error, not a path plan.
    with pytest.raises(JerkLimitedPlanningError, match=r"limits\.jerk.*IPOPT") as info:
        plan_time_optimal(ROBOT, *MOVE, Limits(jerk=JERK), max_cpu_time=0.05)
    assert info.value.jerk == JERK and "IPOPT" in info.value.reason


def test_a_jerk_limit_from_a_moving_state_is_refused_before_any_solve() -> None:
    twist = np.array([0.1, 0.0, 0.0, 0.0, 0.0, 0.0])  # 0.1 m/s along x, well inside the limits
    with pytest.raises(JerkLimitedPlanningError, match="only between states at rest") as info:
        plan_time_optimal(ROBOT, *MOVE, Limits(jerk=JERK), start_twist=twist)
    assert info.value.reason == "moving boundary" and info.value.jerk == JERK


def test_plan_path_still_refuses_a_jerk_limit() -> None:
    with pytest.raises(JerkNotLimitedError, match="optimal"):
        plan_path(ROBOT, list(MOVE), Limits(jerk=JERK))


@pytest.mark.slow
def test_the_duration_falls_toward_the_jerk_free_one(free: Plan, plan: Plan) -> None:
    # Limits that bind on 40 intervals (above a few thousand m/s^3 the grid, not
    # the limit, sets how fast an acceleration can ramp: docs/planning.md).
    durations = {JERK: plan.duration}
    for jerk in (300.0, 3000.0):
        durations[jerk] = plan_time_optimal(ROBOT, *MOVE, Limits(jerk=jerk)).duration
    ordered = [durations[j] for j in sorted(durations)]
    assert all(a > b for a, b in itertools.pairwise(ordered)), durations
    assert ordered[-1] >= free.duration * (1 - TOLERANCE)
    assert ordered[-1] <= free.duration * 1.04, (ordered[-1], free.duration)
