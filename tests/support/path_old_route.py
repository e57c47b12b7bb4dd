"""plan_path's path kinematics by the old route: the robot's public per-pose calls, each alone.

Before the path check and the toppra constraints took their grid's
kinematics from one :meth:`planner.robot.Robot.pose_kinematics`, the path
check asked the robot for the inverse kinematics (the work-volume margins)
and then ``Robot.singularity`` (the inverse kinematics and the Jacobian
kernel again, LAPACK's SVD), and the constraints asked ``Robot.motor_state``
(its own inverse kinematics and Jacobian, and the central difference of the
Jacobian from two separately checked batches of poses); and the force
constraint was given to toppra per grid point (:class:`OldMotorForceConstraint`).
:func:`old_path_route` puts that route back for the duration of a ``with``
block, for the test that proves the new one changes no plan
(``tests/planner/planning/test_plan_path_old_route.py``); nothing else uses it.
The validator's own route is left as it is (see
:mod:`tests.support.validator_old_route`).
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from unittest import mock

import numpy as np
from toppra.constraint.linear_constraint import canlinear_colloc_to_interpolate

from planner.model.limits import Limits
from planner.plan.paths import PathDerivatives, SE3Path
from planner.planning import path_check
from planner.planning.path_check import PathCheck
from planner.planning.toppra import constraints, forms
from planner.planning.toppra import planner as toppra_planner
from planner.planning.toppra.constraints import GridTerms
from planner.robot import Robot

__all__ = ["OldMotorForceConstraint", "old_check_path", "old_motor_path_rates", "old_path_route"]


def old_check_path(
    robot: Robot, path: SE3Path, limits: Limits, s: np.ndarray | None = None
) -> PathCheck:
    """:func:`planner.planning.path_check.check_path` by ``solve_inverse`` and ``singularity``."""
    if s is None:
        s = path_check.sample_spacing(path)
    samples = path.evaluate(s)
    ik = robot.solve_inverse(samples.pose)
    margins = path_check.work_volume_margins(path, s, ik, limits)
    sing = robot.singularity(samples.pose)
    path_check.check_singularity_margin(path, s, sing, limits)
    return path_check.path_check_of(samples, ik, margins, sing)


def old_motor_path_rates(robot: Robot, samples: PathDerivatives) -> tuple[np.ndarray, np.ndarray]:
    """:func:`planner.planning.toppra.constraints.motor_path_rates` by ``Robot.motor_state``."""
    _, db, d2b = robot.motor_state(samples.pose, samples.first, samples.second)
    return db, d2b


@contextmanager
def old_path_route() -> Iterator[None]:
    """Check paths and build the toppra constraints by the old route inside the block."""
    with (
        mock.patch.object(toppra_planner, "check_path", old_check_path),
        mock.patch.object(constraints, "motor_path_rates", old_motor_path_rates),
        mock.patch.object(forms, "MotorForceConstraint", OldMotorForceConstraint),
    ):
        yield


class OldMotorForceConstraint(forms.MotorForceConstraint):
    """:class:`~planner.planning.toppra.forms.MotorForceConstraint` in toppra's per-point form.

    ``F = (I, -I)`` at each grid point.

    The form it had before the rows were given once for the whole grid
    (toppra's seidel wrapper then forms each grid point's rows by its own product).
    """

    def __init__(self, terms: GridTerms, limits: Limits, x_max: np.ndarray) -> None:
        super().__init__(terms, limits, x_max)
        self.identical = False

    def compute_constraint_params(
        self, path: object, gridpoints: np.ndarray, *args: object, **kwargs: object
    ) -> tuple[np.ndarray | None, ...]:
        """The per-point canonical form (``F`` tiled over the grid), interpolated."""
        a, b, c, g = self.rows
        m = a.shape[1]
        f = np.tile(np.vstack([np.eye(m), -np.eye(m)]), (len(g), 1, 1))
        g2 = np.concatenate([g, g], axis=1)
        return canlinear_colloc_to_interpolate(a, b, c, f, g2, None, None, np.asarray(gridpoints))
