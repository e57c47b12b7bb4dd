"""Kinematics solved once (``Robot.pose_kinematics``) give what the robot's separate calls give.

``motor_state_of`` against ``motor_state`` (each solving its own IK, Jacobian
and the central difference of the Jacobian), errors included; the singularity
measures are in ``test_jacobian.py``.
"""

from __future__ import annotations

import numpy as np
import pytest

from planner import Pose, Robot
from planner.errors import PoseError, UnreachablePoseError
from tests.support.poses import reachable_poses


def test_motor_state_of_is_motor_state(robot: Robot) -> None:
    rng = np.random.default_rng(13)
    poses = reachable_poses(robot, rng, 300)
    twist = rng.normal(scale=[0.3, 0.3, 0.3, 2.0, 2.0, 2.0], size=(300, 6))
    accel = rng.normal(scale=[5.0, 5.0, 5.0, 40.0, 40.0, 40.0], size=(300, 6))
    once = robot.motor_state_of(robot.pose_kinematics(poses), twist, accel)
    alone = robot.motor_state(poses, twist, accel)
    for name, a, b in zip(("motors", "velocity", "acceleration"), once, alone, strict=True):
        np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-15, err_msg=name)


def test_motor_state_of_refuses_what_motor_state_refuses(robot: Robot) -> None:
    home = robot.home_pose()
    poses = Pose(np.stack([home.position] * 3), np.stack([home.rotation] * 3))
    twist, accel = np.zeros((3, 6)), np.zeros((3, 6))
    twist[1, 4] = np.nan
    errors = []
    for call in (
        lambda: robot.motor_state(poses, twist, accel),
        lambda: robot.motor_state_of(robot.pose_kinematics(poses), twist, accel),
    ):
        with pytest.raises(PoseError) as caught:
            call()
        errors.append(str(caught.value))
    assert errors[0] == errors[1]
    far = Pose(np.array([[0.0, 0.0, 0.13], [0.6, 0.0, 0.13]]), np.stack([np.eye(3)] * 2))
    errors = []
    for call in (
        lambda: robot.motor_state(far, np.zeros((2, 6)), np.zeros((2, 6))),
        lambda: robot.motor_state_of(
            robot.pose_kinematics(far), np.zeros((2, 6)), np.zeros((2, 6))
        ),
    ):
        with pytest.raises(UnreachablePoseError) as unreachable:
            call()
        errors.append(str(unreachable.value))
    assert errors[0] == errors[1] and "pose 1" in errors[0]
