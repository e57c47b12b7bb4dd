"""A solution whose controls do not reach the goal is refused, whatever IPOPT reported.

IPOPT calls a solve successful when its dynamics constraints hold to its
tolerance (to far less when "solved to an acceptable level"). The plan is the
motion integrated from the start under the solved controls, so a residual
shows as a gap between that motion's end and the goal node. Here a solver
whose controls leave such a gap is made by shifting the integrated motion's
start (the goal node and every control stay as solved): the planner must
refuse it and fall back to the path plan with the reason.
"""

from __future__ import annotations

import numpy as np
import pytest

from planner import Robot
from planner.plan.control_law import ControlMotion
from planner.planning.optimal import planner as optimal_planner
from planner.planning.optimal.boundary import END_TOLERANCE, end_state_gap
from tests.support.poses import OPTIMAL_BENCHMARK_MOVES


def test_the_gap_names_the_component_its_unit_and_size() -> None:
    solved = np.zeros(18)
    assert end_state_gap(solved + 0.5 * END_TOLERANCE, solved) is None
    for i, expected in [(1, "2e-05 m from the goal state in y "), (10, "rad/s from the goal")]:
        integrated = solved.copy()
        integrated[i] = 2e-5
        gap = end_state_gap(integrated, solved)
        assert gap is not None and expected in gap, gap
    integrated = solved.copy()
    integrated[14] = -3e-3
    assert "0.003 m/s^2 from the goal state in z_ddot" in str(end_state_gap(integrated, solved))
    integrated[4] = np.nan
    assert "nan rad from the goal state in phi_y" in str(end_state_gap(integrated, solved))


class _ShiftedStart:
    """``ControlMotion`` whose integration starts 0.1 mm off in y: the end misses by as much."""

    @staticmethod
    def integrate(x0: np.ndarray, *args: object) -> ControlMotion:
        shifted = np.array(x0, dtype=float)
        shifted[1] += 1e-4
        return ControlMotion.integrate(shifted, *args)  # type: ignore[arg-type]


@pytest.mark.slow
def test_controls_that_miss_the_goal_fall_back_with_the_reason(monkeypatch) -> None:
    robot = Robot.paper()
    a, b = OPTIMAL_BENCHMARK_MOVES["yaw -40 to +40 deg"]
    assert optimal_planner.plan_time_optimal(robot, a, b).method == "optimal"
    monkeypatch.setattr(optimal_planner, "ControlMotion", _ShiftedStart)
    plan = optimal_planner.plan_time_optimal(robot, a, b)
    assert plan.method == "path (optimal failed)"
    assert "ends 0.0001 m from the goal state in y " in plan.stats["optimal_failure"]


@pytest.mark.slow
def test_a_motion_that_misses_the_requested_start_is_refused_by_the_validator(monkeypatch) -> None:
    """The whole motion 0.1 mm off, continuous and self-consistent: only the ends show it.

    The end-state check compares the motion with the solver's own goal node,
    so it is switched off here; the validator, given the request's start and
    goal, must still refuse the plan, naming the start.
    """
    robot = Robot.paper()
    a, b = OPTIMAL_BENCHMARK_MOVES["yaw -40 to +40 deg"]
    monkeypatch.setattr(optimal_planner, "ControlMotion", _ShiftedStart)
    monkeypatch.setattr(optimal_planner, "end_state_gap", lambda *_: None)
    plan = optimal_planner.plan_time_optimal(robot, a, b)
    assert plan.method == "path (optimal failed)"
    failure = plan.stats["optimal_failure"]
    assert "solution rejected by validation" in failure
    expected = "start at sample 0, t = 0 s: the motion's start differs from the requested start"
    assert f"{expected} in position by 0.0001 m" in failure, failure
