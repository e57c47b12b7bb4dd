"""One IPOPT solve of a benchmark move on a cached optimal-control problem, for tests."""

from __future__ import annotations

import numpy as np

from planner import Limits, Robot, plan_path
from planner.model import so3
from planner.planning.optimal.planner import _initial_guess
from planner.planning.optimal.problem import Problem, cached_problem
from tests.support.poses import OPTIMAL_BENCHMARK_MOVES


def solve_move(
    robot: Robot, limits: Limits, move: str, intervals: int, condensed: bool = False
) -> tuple[Problem, np.ndarray, dict]:
    """Solve ``move`` (a key of ``OPTIMAL_BENCHMARK_MOVES``) once from the path's time law.

    The law slowed down by 1 %, as the planner's coarse start. Returns the
    problem, IPOPT's decision vector and the solver's stats.
    """
    a, b = OPTIMAL_BENCHMARK_MOVES[move]
    path = plan_path(robot, [a, b], limits)
    problem = cached_problem(robot.params, robot.mode, limits, intervals, condensed=condensed)
    guess = _initial_guess(robot, path.motion, intervals, 1.01)
    start = np.concatenate([a.position, np.zeros(9)])
    goal = np.concatenate([b.position, so3.log(b.rotation @ a.rotation.T), np.zeros(6)])
    bounds = problem.bounds(limits, start, goal, [], a.rotation, path.duration)
    solver = problem.solver()
    result = solver(
        x0=problem.join(guess.duration, guess.x, guess.u, guess.forces),
        lbx=bounds.lbx,
        ubx=bounds.ubx,
        lbg=bounds.lbg,
        ubg=bounds.ubg,
        p=bounds.p,
    )
    return problem, np.asarray(result["x"]).ravel(), solver.stats()
