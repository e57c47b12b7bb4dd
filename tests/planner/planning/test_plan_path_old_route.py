"""plan_path's path kinematics solved once per grid change no plan and no refusal.

The path check and the toppra constraints take their grid's inverse
kinematics and Jacobian from one ``Robot.pose_kinematics``, and the force
constraint reaches toppra in one form for the whole grid; against the old
route (:mod:`tests.support.path_old_route`: the robot's public per-pose
calls, each solving its own, and the constraint per grid point), the plans
of ``bench_planning``'s five moves, moves through a via pose (a spline;
blended, between moving ends), both joint orders, a move within 0.2 mm of the
table edge and an acceleration-limited one whose grid is refined agree in
every sample column, the time law, the certificate and the statistics (but
wall times) to 1e-12, and the refusals (force, a boundary speed, the
singularity margin at a waypoint and on the way) name the same constraint,
place and amount.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pytest

from planner import Pose, Robot
from planner.errors import InfeasiblePlanError, PathOutsideWorkVolumeError, PlanningError
from planner.model.limits import Limits
from planner.model.pose import rotation_about
from planner.plan.paths import make_path
from planner.plan.plan import PLAN_ARRAYS, Plan
from planner.planning.path_check import check_path
from planner.planning.toppra.planner import plan_path
from tests.support.close import assert_close
from tests.support.path_old_route import old_check_path, old_path_route
from tests.support.poses import VARIANTS, unit

ROBOT = Robot.paper()
WALL_TIMES = ("terms_s", "toppra_s", "planning_s")


def _move(a: list[float], b: list[float], yaw: float = 0.0) -> list[Pose]:
    z = np.array([0.0, 0.0, 1.0])
    return [Pose(np.array(a), np.eye(3)), Pose(np.array(b), rotation_about(z, yaw))]


# benchmarks/path_timing.py's five moves (bench_planning.py --baseline).
BENCH_MOVES = {
    "translation 0.2 m": _move([-0.1, 0.0, 0.1414], [0.1, 0.0, 0.1414]),
    "rotation 57 deg": _move([0.0, 0.0, 0.1414], [0.0, 0.0, 0.1414], 1.0),
    "translation 0.30 m": _move([-0.15, -0.05, 0.12], [0.12, 0.08, 0.12]),
    "translation 0.04 m": _move([-0.02, 0.0, 0.13], [0.02, 0.0, 0.13]),
    "combined": _move([-0.08, -0.04, 0.13], [0.08, 0.05, 0.15], 0.6),
}
A = Pose(np.array([-0.08, 0.0, 0.13]), np.eye(3))
VIA = Pose(np.array([0.0, 0.04, 0.15]), rotation_about(np.array([1.0, 0, 0]), 0.1))
B = Pose(np.array([0.05, 0.05, 0.14]), rotation_about(np.array([0, 0, 1.0]), 0.3))
EDGE = _move([0.0, 0.0, 0.14], [0.212, 0.0, 0.14])  # motor 0 within 0.2 mm of the table edge
PLANS: dict[str, Callable[[], Plan]] = {
    **{name: (lambda poses=poses: plan_path(ROBOT, poses)) for name, poses in BENCH_MOVES.items()},
    "via pose": lambda: plan_path(ROBOT, [A, VIA, B]),
    "via pose, blended, moving ends": lambda: plan_path(
        ROBOT, [A, VIA, B], blend_radius=0.02, start_speed=0.1, end_speed=0.05
    ),
    **{
        f"combined, {variant}": (
            lambda variant=variant: plan_path(Robot.paper(variant), BENCH_MOVES["combined"])
        )
        for variant in VARIANTS
    },
    "edge of the work volume": lambda: plan_path(ROBOT, EDGE),
    "via pose, acceleration limit, coarse grid refined": lambda: plan_path(
        ROBOT, [A, VIA, B], Limits(acceleration=5.0), grid_points=8
    ),
}


def _both(fn: Callable[[], object]) -> tuple[object, object]:
    """``fn()`` on the new route, then on the old one."""
    new = fn()
    with old_path_route():
        old = fn()
    return new, old


@pytest.mark.parametrize("name", list(PLANS))
def test_every_plan_as_on_the_old_route(name: str) -> None:
    new, old = _both(PLANS[name])
    assert isinstance(new, Plan) and isinstance(old, Plan)
    assert new.duration == pytest.approx(old.duration, rel=1e-12, abs=0.0)
    for column in PLAN_ARRAYS:
        assert_close(getattr(new, column), getattr(old, column), column)
    assert_close(new.certificate, old.certificate, "certificate")
    assert_close(new.law.to_record(), old.law.to_record(), "law")
    stats = ({k: v for k, v in plan.stats.items() if k not in WALL_TIMES} for plan in (new, old))
    assert_close(*stats, "stats")
    if name == "edge of the work volume":
        assert 0 < new.stats["min_path_margin_m"] < 2e-4
    if "refined" in name:
        assert new.stats["refinements"] >= 1


REFUSED: dict[str, tuple[Callable[[], object], type[PlanningError]]] = {
    "force below the static load": (
        lambda: plan_path(ROBOT, BENCH_MOVES["translation 0.2 m"], Limits(force=1.0)),
        InfeasiblePlanError,
    ),
    "start speed too fast": (
        lambda: plan_path(ROBOT, BENCH_MOVES["translation 0.2 m"], start_speed=3.0),
        InfeasiblePlanError,
    ),
    # Reachable waypoints (a waypoint out of reach is refused before the path
    # check, by the IK): the start within the singularity margin, and a path
    # that enters it on its way (0.19 of 0.20 m), from seeded random poses.
    "singularity margin at the start": (
        lambda: plan_path(
            ROBOT,
            [
                Pose.from_quaternion(
                    np.array([0.0476, -0.0584, 0.0931]),
                    unit([0.1082, -0.1508, -0.1468, 0.9716]),
                ),
                Pose.from_quaternion(
                    np.array([-0.0499, 0.1078, 0.1495]),
                    unit([-0.0084, 0.1291, 0.0669, 0.9893]),
                ),
            ],
        ),
        PathOutsideWorkVolumeError,
    ),
    "singularity margin on the way": (
        lambda: plan_path(
            ROBOT,
            [
                Pose.from_quaternion(
                    np.array([-0.0047, 0.0958, 0.1176]),
                    unit([-0.1635, -0.0012, 0.2848, 0.9446]),
                ),
                Pose.from_quaternion(
                    np.array([-0.1135, 0.0535, 0.0948]),
                    unit([0.1785, 0.1265, -0.2664, 0.9387]),
                ),
            ],
        ),
        PathOutsideWorkVolumeError,
    ),
}


@pytest.mark.parametrize("name", list(REFUSED))
def test_every_refusal_as_on_the_old_route(name: str) -> None:
    fn, error = REFUSED[name]

    def refusal() -> PlanningError:
        with pytest.raises(error) as caught:
            fn()
        return caught.value

    new, old = _both(refusal)
    assert str(new) == str(old)
    fields = ("reason",) if error is InfeasiblePlanError else ("s", "waypoint", "violation")
    for field in fields:
        assert_close(getattr(new, field), getattr(old, field), field)


@pytest.mark.parametrize("variant", VARIANTS)
def test_path_check_as_on_the_old_route(variant: str) -> None:
    """Every field of the path check (its singularity minima are in no plan)."""
    robot = Robot.paper(variant)
    scale = robot.params.platform_radius
    for poses in [*BENCH_MOVES.values(), [A, VIA, B], EDGE]:
        path = make_path(Pose.stack(poses), rotation_scale=scale)
        new = check_path(robot, path, Limits())
        old = old_check_path(robot, path, Limits())
        assert_close(new, old, "check_path")
