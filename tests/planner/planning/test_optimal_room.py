"""Room re-solves for the work volume: a solution that leaves it between the nodes.

The optimal-control problem bounds the smooth work-volume constraints at its
nodes only. The move here (pair 2 of 20 seeded random reachable poses, numpy
seed 7) is one whose first optimal solution leaves the spherical joint's cone
between two nodes (by 0.7 mrad): without the work-volume room the planner
falls back to the path plan; with it, it re-solves with tighter bounds there
and the plan is optimal. Its work volume is checked independently: the
compiled kernel's margins (not the CasADi expressions the room uses) at every
pose of a 50 kHz grid of the plan's motion.
"""

from __future__ import annotations

import numpy as np
import pytest

from planner import Pose, Robot, plan_path, validate
from planner.kinematics._kernels import M_CONE, M_ELEVATION, M_PLATFORM_REVOLUTE, M_TABLE
from planner.kinematics.margins import apply_limit_margins
from planner.model.limits import Limits
from planner.planning.optimal import planner as optimal_planner
from planner.planning.optimal.planner import plan_time_optimal
from planner.planning.optimal.problem import smooth_bounds
from planner.planning.optimal.room import smooth_values
from tests.support.poses import random_poses, reachable_poses

DENSE_HZ = 50_000.0


@pytest.fixture(scope="module")
def robot() -> Robot:
    return Robot.paper()


@pytest.fixture(scope="module")
def move(robot: Robot) -> tuple[Pose, Pose]:
    poses = reachable_poses(robot, np.random.default_rng(7), 40)
    return poses[4], poses[5]


def _no_room(*_args: object) -> None:
    return None


def test_without_the_room_the_move_falls_back_on_the_cone(robot, move, monkeypatch) -> None:
    monkeypatch.setattr(optimal_planner, "work_volume_room", _no_room)
    plan = plan_time_optimal(robot, *move)
    assert plan.method == "path (optimal failed)"
    assert "cone_limit violated" in plan.stats["optimal_failure"]


def test_a_move_that_left_the_work_volume_between_nodes_is_optimal(robot, move) -> None:
    limits = Limits()
    plan = plan_time_optimal(robot, *move, limits)
    assert plan.method == "optimal", plan.stats.get("optimal_failure")
    assert any("work volume" in kind for kind in plan.stats["room_tightened"])
    assert 1 <= plan.stats["room_rounds"] <= optimal_planner.ROOM_ROUNDS
    assert plan.stats["room_iterations"] > 0 and plan.stats["fine_iterations"] > 0
    assert plan.duration < plan_path(robot, list(move), limits).duration
    validate(plan, robot, limits, rate_hz=1e4)  # raises if rejected
    # Independently: the kernel's margins at every pose of a 50 kHz grid.
    t = np.linspace(0.0, plan.duration, int(plan.duration * DENSE_HZ) + 1)
    pose = plan.motion.state(t).pose
    ik = robot.solve_inverse(pose)
    margins = apply_limit_margins(ik.margins, limits)
    assert np.all(np.asarray(ik.reachable))
    assert not np.any(np.isnan(margins))
    assert margins.min() >= 0.0


def test_rounds_exhausted_name_the_rejection_and_the_rounds(robot, move, monkeypatch) -> None:
    # A room that does not help: the bounds stay as they were, so every re-solve
    # finds the same solution and the validator rejects it again.
    def unhelpful(_robot, _limits, _motion, room: np.ndarray) -> np.ndarray:
        return room

    monkeypatch.setattr(optimal_planner, "work_volume_room", unhelpful)
    monkeypatch.setattr(optimal_planner, "force_room", _no_room)
    monkeypatch.setattr(optimal_planner, "ROOM_ROUNDS", 2)
    plan = plan_time_optimal(robot, *move)
    assert plan.method == "path (optimal failed)"
    failure = plan.stats["optimal_failure"]
    assert "link 0: cone_limit violated by" in failure
    assert "after 2 re-solve(s) with tighter bounds" in failure
    assert "work volume, work volume" in failure
    assert plan.stats["room_rounds"] == 2
    assert plan.stats["room_tightened"] == ["work volume", "work volume"]


@pytest.mark.parametrize("variant", ["revolute_at_motor", "spherical_at_motor"])
def test_the_room_measure_agrees_with_the_kernel(variant: str) -> None:
    """The room's rows are inside their bounds exactly where the kernel's margins are >= 0.

    Random poses near and beyond the work volume's edge (positions and tilts
    wider than the work volume); compared per link: the table (both axes),
    the elevation, the cone and, spherical at motor, the platform revolute
    joint. Poses where the kernel finds a link out of reach (NaN margins) are
    left out, and so are margins within 1e-9 of zero (rounding).
    """
    robot = Robot.paper(variant)
    poses = random_poses(np.random.default_rng(3), 4000, xy=0.3, z=(0.03, 0.3), tilt=0.8, yaw=1.5)
    margins = robot.solve_inverse(poses).margins  # (m, 7, 3)
    lo, hi = smooth_bounds(robot.params, tuple(int(v) for v in robot.mode), Limits())
    g = smooth_values(robot, poses.position, poses.rotation)  # (rows, m)
    inside = ((g >= lo[:, None]) & (g <= hi[:, None])).reshape(3, -1, len(poses.position))
    ours = {  # (3 links, m) each
        M_TABLE: inside[:, 0] & inside[:, 1],
        M_ELEVATION: inside[:, 2],
        M_CONE: inside[:, 4],
    }
    if inside.shape[1] == 6:
        ours[M_PLATFORM_REVOLUTE] = inside[:, 5]
    compared = 0
    for row, mine in ours.items():
        theirs = margins[:, row, :].T  # (3, m)
        clear = np.isfinite(theirs) & (np.abs(theirs) > 1e-9)
        np.testing.assert_array_equal(mine[clear], theirs[clear] >= 0, err_msg=str(row))
        assert np.any(mine[clear]) and not np.all(mine[clear])  # both sides are exercised
        compared += int(clear.sum())
    assert compared > 20_000
