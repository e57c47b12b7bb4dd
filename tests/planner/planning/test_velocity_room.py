"""Room re-solves for the motor velocities: a velocity that peaks between the checked points.

The optimal-control problem bounds the motor velocities at its nodes and at
the middle of every interval (:data:`planner.planning.optimal.problem.INTERIOR`);
between them a velocity can go over (the Jacobian turns while the rates grow
linearly). The combined benchmark move on 20 intervals is one whose solution
does, by 0.19 %: without the velocity room the planner falls back to the path
plan on it; with it, the interval's bounds are tightened and the plan is
optimal. Its motor velocities and forces are checked independently: finite
differences of the inverse kinematics of its poses on a 50 kHz grid
(:mod:`tests.support.dense`), not the Jacobian the room and the solver use.
"""

from __future__ import annotations

import numpy as np
import pytest

from planner import Robot, validate
from planner.model.limits import Limits
from planner.plan.control_law import ControlMotion
from planner.planning.optimal import planner as optimal_planner
from planner.planning.optimal.planner import plan_time_optimal
from planner.planning.optimal.problem import INTERIOR, cached_problem
from planner.planning.optimal.room import interior, velocity_room
from tests.support.dense import dense_motion
from tests.support.poses import OPTIMAL_BENCHMARK_MOVES

DENSE_HZ = 50_000.0
MOVE = OPTIMAL_BENCHMARK_MOVES["combined"]
INTERVALS = 20


@pytest.fixture(scope="module")
def robot() -> Robot:
    return Robot.paper()


def _no_room(*_args: object) -> None:
    return None


def test_without_the_room_the_move_falls_back_on_a_velocity(robot, monkeypatch) -> None:
    monkeypatch.setattr(optimal_planner, "velocity_room", _no_room)
    plan = plan_time_optimal(robot, *MOVE, intervals=INTERVALS)
    assert plan.method == "path (optimal failed)"
    assert "velocity at t =" in plan.stats["optimal_failure"]


def test_a_move_whose_velocity_peaked_between_the_points_is_optimal(robot) -> None:
    limits = Limits()
    plan = plan_time_optimal(robot, *MOVE, limits, intervals=INTERVALS)
    assert plan.method == "optimal", plan.stats.get("optimal_failure")
    assert any("velocity" in kind for kind in plan.stats["room_tightened"])
    assert plan.duration < plan.stats["path_duration"]
    dense = dense_motion(plan, robot, DENSE_HZ)
    assert np.abs(dense.motor_velocity).max() <= limits.velocity * 1.001
    assert np.abs(dense.motor_force).max() <= limits.force * 1.001
    validate(plan.resample(337.0), robot, limits)  # and at another rate


def _motion(rates: np.ndarray, n: int) -> ControlMotion:
    """A motion on ``n`` intervals of 0.02 s from rest at the table centre, under ``rates``."""
    start = np.r_[0.0, 0.0, 0.13, np.zeros(9)]
    return ControlMotion.integrate(start, np.tile(rates, (n, 1)), 0.02 * n, np.eye(3))


def test_the_velocity_room_acts_only_beyond_what_the_validator_accepts(robot) -> None:
    limits = Limits()
    n = 4
    motion = _motion(np.r_[2.0, 0.0, 0.0, 0.0, 0.0, 0.0], n)  # along x, speeding up
    inside = interior(motion)
    speeds = np.abs(robot.motor_velocities(inside.states.pose, inside.states.twist))
    peak = speeds.reshape(n, -1, 6).max(axis=1).T  # (6, n), from the kinematics' Jacobian
    ones = np.ones((6, n))
    # The limit just above the largest speed, and 0.05 % below it: nothing to do.
    for factor in (1.01, 1 / 1.0005):
        assert velocity_room(robot, Limits(velocity=peak.max() * factor), inside, ones) is None
    # 2 % below it: every interval and axis above the limit shrinks by its excess.
    tight = Limits(velocity=peak.max() / 1.02)
    scale = velocity_room(robot, tight, inside, 0.9 * ones)
    assert scale is not None
    over = peak > tight.velocity
    assert over.any() and not over.all()
    np.testing.assert_allclose(scale[over], 0.9 * (2.0 - peak[over] / tight.velocity), rtol=1e-9)
    np.testing.assert_array_equal(scale[~over], 0.9)
    assert limits.velocity > peak.max()  # the default limit is not reached by this motion


def test_velocity_factors_bound_the_interval_and_both_its_nodes(robot) -> None:
    limits = Limits()
    n = 4
    problem = cached_problem(robot.params, robot.mode, limits, n)
    start, goal = np.r_[0.0, 0.0, 0.13, np.zeros(9)], np.r_[0.05, 0.0, 0.13, np.zeros(9)]
    factors = np.ones((6, n))
    factors[2, 1] = 0.9  # motor 1 x, interval 1 (nodes 1 and 2)
    factors[2, 2] = 0.95  # and interval 2 (nodes 2 and 3)
    plain = problem.bounds(limits, start, goal, [], np.eye(3), 0.2)
    room = problem.bounds(limits, start, goal, [], np.eye(3), 0.2, velocity_scale=factors)
    ends = np.cumsum([0] + [r * c for r, c in problem.block_shapes])
    node = slice(ends[2], ends[3])  # the node velocities: (6, n + 1), node by node
    node_hi = room.ubg[node].reshape(n + 1, 6).T / limits.velocity
    expected = np.ones((6, n + 1))
    expected[2, 1], expected[2, 2], expected[2, 3] = 0.9, 0.9, 0.95
    np.testing.assert_allclose(node_hi, expected)
    np.testing.assert_allclose(room.lbg[node], -room.ubg[node])
    first_inner = len(problem.block_shapes) - len(INTERIOR)  # no speed rows here
    inner = slice(ends[first_inner], ends[first_inner + 1])
    np.testing.assert_allclose(room.ubg[inner].reshape(n, 6).T / limits.velocity, factors)
    # Everything else is as without the room.
    same = np.ones(len(plain.ubg), dtype=bool)
    same[node] = same[inner] = False
    np.testing.assert_array_equal(room.ubg[same], plain.ubg[same])
    np.testing.assert_array_equal(room.lbg[same], plain.lbg[same])
