"""The validator's kinematics by the old route: the robot's public per-pose calls, each alone.

Before each instant's kinematics were solved once (``planner.kinematics.once``),
the validator's evaluation asked the robot model separately for the inverse
kinematics (the work-volume margins), ``Robot.motor_state`` (its own inverse
kinematics, Jacobian and the central difference of the Jacobian),
``Robot.singularity`` (the inverse kinematics and the Jacobian kernel again) and
``Robot.jacobian`` of a knot's second side. :func:`old_route` puts that route
back for the duration of a ``with`` block, for the tests that prove the new
one changes nothing and for ``benchmarks/bench_validate.py``; nothing else
uses it.
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from unittest import mock

import numpy as np

from planner.model.limits import Limits
from planner.model.pose import Pose
from planner.plan import build
from planner.plan import validate as validate_module
from planner.plan.instants import Instants
from planner.plan.motion import MotionState
from planner.robot import Robot

__all__ = ["old_kinematics", "old_motor_state_once", "old_route"]


def old_motor_state_once(
    robot: Robot, pose: Pose, twist: np.ndarray, accel: np.ndarray, at: Instants
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``Robot.motor_state`` of each instant's first row; ``Robot.jacobian`` of a second one."""
    first, inverse, again = at.first, at.inverse, at.again
    motors, vel, acc = robot.motor_state(pose[first], twist[first], accel[first])
    motors, vel, acc = motors[inverse], vel[inverse], acc[inverse]
    if len(again):
        jac = robot.jacobian(pose[again])
        step = accel[again] - accel[first[inverse[again]]]
        acc[again] += np.einsum("nij,nj->ni", jac, step).reshape(-1, 3, 2)
    return motors, vel, acc


def old_kinematics(
    robot: Robot, limits: Limits, t: np.ndarray, state: MotionState, at: Instants
) -> validate_module._InstantKinematics:
    """``planner.plan.validate._kinematics`` by the public per-pose calls of the robot."""
    once = state.pose[at.first]
    ik = robot.solve_inverse(once)
    margins = validate_module._inside_work_volume(ik.margins, limits, t, at)
    motors, vel, acc = old_motor_state_once(robot, state.pose, state.twist, state.accel, at)
    sing = robot.singularity(once)
    return validate_module._InstantKinematics(
        motors, vel, acc, margins, sing.direct_measure, sing.to_vertical
    )


@contextmanager
def old_route() -> Iterator[None]:
    """Validate, certify and build plans by the old route inside the block."""
    with (
        mock.patch.object(validate_module, "_kinematics", old_kinematics),
        mock.patch.object(build, "motor_state_once", old_motor_state_once),
    ):
        yield
