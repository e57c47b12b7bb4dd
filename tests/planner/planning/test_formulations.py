"""Two formulations of the optimal-control problem reach one optimum.

The default problem keeps the twelve motor forces of each node as variables tied
to the state by Kane's equations ``J^T f = M a + c + g`` (residual rows, linear
in ``f``); the force-free one (``cached_problem(..., condensed=True)``, kept for
``benchmarks/bench_condensed.py``) bounds the solved inverse dynamics
``f = J^-T (M a + c + g) + friction`` directly. Different expressions, different
variables, different rows: the same move must give the same duration and
motion, and the default's force variables must be the numeric inverse dynamics
(``Robot.inverse_dynamics``, not the CasADi form) of its motion.
"""

from __future__ import annotations

import numpy as np
import pytest

from planner import Limits, Robot
from planner.planning.optimal.planner import _node_forces
from planner.planning.optimal.problem import Problem
from tests.support.optimal import solve_move
from tests.support.poses import OPTIMAL_BENCHMARK_MOVES

_INTERVALS = 6  # small: each formulation is built (SX expansion) for this test
_MOVE = "yaw -40 to +40 deg"


def _solve(robot: Robot, limits: Limits, condensed: bool) -> tuple[Problem, np.ndarray, dict]:
    return solve_move(robot, limits, _MOVE, _INTERVALS, condensed=condensed)


@pytest.mark.slow
def test_the_force_free_formulation_reaches_the_same_optimum() -> None:
    robot, limits = Robot.paper(), Limits()
    kane, w_kane, stats_kane = _solve(robot, limits, condensed=False)
    free, w_free, stats_free = _solve(robot, limits, condensed=True)
    assert not kane.condensed and free.condensed
    assert stats_kane["success"] and stats_free["success"]
    t_kane, x_kane, u_kane, f_kane = kane.split(w_kane)
    t_free, x_free, u_free, f_free = free.split(w_free)
    assert f_free is None and f_kane is not None
    # One optimum, to IPOPT's tolerance (the roll and pitch accelerations of a
    # yaw move are nearly flat in the cost); the duration far closer.
    assert t_free == pytest.approx(t_kane, rel=1e-6)
    for mine, theirs in ((x_free, x_kane), (u_free, u_kane)):
        scale = float(np.abs(theirs).max())
        np.testing.assert_allclose(mine, theirs, rtol=0, atol=1e-4 * scale)
    # The default's force variables are the numeric inverse dynamics of its
    # motion, at each node under the incoming and the outgoing acceleration.
    r0 = OPTIMAL_BENCHMARK_MOVES[_MOVE][0].rotation
    numeric = _node_forces(robot, x_kane, u_kane, r0)
    np.testing.assert_allclose(f_kane, numeric, rtol=0, atol=1e-6 * limits.force)
    # And the force-free optimum is at the force limit where the default is.
    f_free_numeric = _node_forces(robot, x_free, u_free, r0)
    peak = float(np.abs(numeric).max())
    assert float(np.abs(f_free_numeric).max()) == pytest.approx(peak, rel=1e-4)
