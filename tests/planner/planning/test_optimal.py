"""Path-free minimum-time planning: never slower than the path plan or the exact
bang-bang optimum of a translation, always validated, failures fall back loudly."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from planner import Pose, Robot, plan_path, validate
from planner.errors import PlanningError
from planner.kinematics.casadi_form import casadi_inverse_kinematics
from planner.model.limits import Limits
from planner.model.pose import rotation_about
from planner.planning.optimal.planner import plan_time_optimal
from tests.support.oracles import bang_bang_duration
from tests.support.poses import OPTIMAL_BENCHMARK_MOVES as BENCHMARK_MOVES
from tests.support.poses import reachable_poses


@pytest.mark.parametrize("variant", ["revolute_at_motor", "spherical_at_motor"])
def test_casadi_inverse_kinematics_matches_the_kernel(variant: str) -> None:
    robot = Robot.paper(variant)
    p = ca.SX.sym("p", 3)
    r = ca.SX.sym("r", 3, 3)
    legs = casadi_inverse_kinematics(robot.params, p, r, robot.mode)
    fn = ca.Function("ik", [p, r], [ca.horzcat(*[leg.motor for leg in legs]).T])
    poses = reachable_poses(robot, np.random.default_rng(41), 200)
    expected = robot.inverse_kinematics(poses)
    for k in range(len(poses)):
        got = np.array(fn(poses.position[k], poses.rotation[k]))
        np.testing.assert_allclose(got, expected[k], atol=1e-13)


def test_translation_no_slower_than_bang_bang_and_path() -> None:
    robot = Robot.paper()
    a = Pose(np.array([-0.1, 0.0, 0.1414]), np.eye(3))
    b = Pose(np.array([0.1, 0.0, 0.1414]), np.eye(3))
    plan = plan_time_optimal(robot, a, b)
    exact = bang_bang_duration(robot, a, b, Limits())
    assert plan.duration <= exact * (1 + 1e-6)
    assert plan.duration <= plan.stats["path_duration"] * (1 + 1e-9)
    validate(plan, robot, Limits())
    assert plan.stats["solver_status"] and plan.stats["iterations"] > 0
    np.testing.assert_allclose(plan.positions[[0, -1]], [a.position, b.position], atol=1e-9)
    np.testing.assert_allclose(plan.twists[[0, -1]], 0.0, atol=1e-9)


def test_rotation_is_faster_than_along_the_path() -> None:
    robot = Robot.paper()
    a = Pose(np.array([0.0, 0.0, 0.1414]), rotation_about([0, 0, 1.0], -0.5))
    b = Pose(np.array([0.0, 0.0, 0.1414]), rotation_about([0, 0, 1.0], 0.5))
    plan = plan_time_optimal(robot, a, b)
    path = plan_path(robot, [a, b])
    assert plan.method == "optimal", plan.stats.get("optimal_failure")
    assert plan.duration < path.duration
    cert = validate(plan, robot, Limits())
    assert cert.ratio("force").ratio <= 1.01
    np.testing.assert_allclose(plan.rotations[-1], b.rotation, atol=1e-9)


def test_solver_failure_returns_the_path_plan_marked() -> None:
    robot = Robot.paper()
    a = Pose(np.array([-0.05, 0.0, 0.14]), np.eye(3))
    b = Pose(np.array([0.05, 0.03, 0.14]), rotation_about([0, 0, 1.0], 0.3))
    plan = plan_time_optimal(robot, a, b, max_cpu_time=1e-3)
    assert plan.method == "path (optimal failed)"
    assert "IPOPT" in plan.stats["optimal_failure"]
    validate(plan, robot, Limits())


def test_a_failed_warm_start_falls_back_to_the_cold_solve(monkeypatch) -> None:
    """The warm-started fine solve is allowed no iteration, so IPOPT fails there;
    the fine problem is then solved from the path plan, to the same optimum."""
    import planner.planning.optimal.planner as optimal

    robot = Robot.paper()
    a = Pose(np.array([0.0, 0.0, 0.1414]), rotation_about([0, 0, 1.0], -0.5))
    b = Pose(np.array([0.0, 0.0, 0.1414]), rotation_about([0, 0, 1.0], 0.5))
    warm = plan_time_optimal(robot, a, b)
    monkeypatch.setattr(optimal, "_WARM_START", (*optimal._WARM_START, ("max_iter", 0)))
    cold = plan_time_optimal(robot, a, b)
    assert warm.method == cold.method == "optimal", cold.stats.get("optimal_failure")
    assert "IPOPT" in cold.stats["coarse_to_fine_failure"]
    assert "coarse_to_fine_failure" not in warm.stats
    validate(cold, robot, Limits())
    assert cold.duration == pytest.approx(warm.duration, rel=1e-4)


@pytest.mark.slow
def test_spherical_at_motor_and_a_via_point() -> None:
    robot = Robot.paper("spherical_at_motor")
    a = Pose(np.array([-0.06, 0.0, 0.14]), np.eye(3))
    via = Pose(np.array([0.0, 0.04, 0.15]), rotation_about([0, 0, 1.0], 0.2))
    b = Pose(np.array([0.06, 0.0, 0.14]), rotation_about([0, 0, 1.0], 0.4))
    plan = plan_time_optimal(robot, a, b, via=[via])
    assert plan.duration <= plan.stats["path_duration"] * (1 + 1e-9)
    validate(plan, robot, Limits())
    if plan.method == "optimal":
        d = np.linalg.norm(plan.positions - via.position, axis=1).min()
        assert d < 1e-6


@pytest.mark.slow
# 20 (the smallest), 80 (twice the default); the default runs in every other
# test, and the full sweep to 200 in benchmarks/bench_optimal.py --all-sizes.
@pytest.mark.parametrize("intervals", [20, 80])
@pytest.mark.parametrize("move", list(BENCHMARK_MOVES))
def test_the_solve_succeeds_at_every_size(move: str, intervals: int) -> None:
    """Issue 11: 20 and 160 intervals used to fail. Each plan is re-checked by the
    validator on a resampling (continuous-time limits) and against plan_path."""
    robot = Robot.paper()
    a, b = BENCHMARK_MOVES[move]
    plan = plan_time_optimal(robot, a, b, intervals=intervals)
    assert plan.method == "optimal", plan.stats.get("optimal_failure")
    assert plan.motion.segments == intervals
    assert plan.duration <= plan_path(robot, [a, b]).duration * (1 + 1e-9)
    validate(plan.resample(4000.0), robot, Limits())
    np.testing.assert_allclose(plan.positions[[0, -1]], [a.position, b.position], atol=1e-9)


@pytest.mark.slow
def test_a_refinement_step_comes_within_0_1_percent_of_200_intervals() -> None:
    robot = Robot.paper()
    a, b = BENCHMARK_MOVES["yaw -40 to +40 deg"]
    default = plan_time_optimal(robot, a, b)
    refined = plan_time_optimal(robot, a, b, refine_intervals=160)
    finest = plan_time_optimal(robot, a, b, intervals=200)
    assert refined.stats["refined_from"] == 40, refined.stats.get("refine_failure")
    assert refined.motion.segments == 160
    validate(refined.resample(4000.0), robot, Limits())
    assert refined.duration <= default.duration
    assert abs(refined.duration / finest.duration - 1) <= 1e-3
    # The default alone is not converged this far (it is about 0.5 % above).
    assert default.duration > finest.duration * (1 + 1e-3)


def test_one_built_problem_serves_other_limits() -> None:
    """Limits are bounds: a second Limits with the same optional limits reuses the
    built problem, and its plan honours the new limits (checked by validate)."""
    from planner.planning.optimal.problem import _build

    robot = Robot.paper()
    a, b = BENCHMARK_MOVES["yaw -40 to +40 deg"]
    plan_time_optimal(robot, a, b, Limits(force=13.0), intervals=12)
    built = _build.cache_info().misses
    slower = Limits(force=9.0, velocity=0.8)
    plan = plan_time_optimal(robot, a, b, slower, intervals=12)
    assert _build.cache_info().misses == built
    assert plan.method == "optimal", plan.stats.get("optimal_failure")
    validate(plan, robot, slower)
    assert plan.duration <= plan_path(robot, [a, b], slower).duration * (1 + 1e-9)


def test_refine_intervals_must_exceed_intervals() -> None:
    robot = Robot.paper()
    a, b = BENCHMARK_MOVES["yaw -40 to +40 deg"]
    with pytest.raises(PlanningError, match="refine_intervals"):
        plan_time_optimal(robot, a, b, intervals=40, refine_intervals=40)
