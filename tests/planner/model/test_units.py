"""Mistyped units and conventions are named in the error, not only the violated constraints."""

from __future__ import annotations

import math

import numpy as np
import pytest

from planner import Pose, Robot, plan_path
from planner.errors import PoseError, UnreachablePoseError
from planner.model.params import RobotParams
from planner.model.units import position_misread, quaternion_misread

ROBOT = Robot.paper()
HOME = ROBOT.home_pose()


def test_a_waypoint_in_mm_is_named_as_not_metres() -> None:
    """It said only 'waypoint 0: link 0: height violated by 1.298e+05 mm'."""
    with pytest.raises(UnreachablePoseError) as info:
        plan_path(ROBOT, [Pose.from_rpy([0, 0, 130], [0, 0, 0]), HOME])
    message = str(info.value)
    assert message.startswith("1 of 2 waypoints unreachable: waypoint 0: link 0: height")
    assert "positions are in metres: z = 130 m is far outside" in message
    assert "(if [0, 0, 130] is in mm, it is [0, 0, 0.13] m)" in message
    assert info.value.failures[0].hint.startswith("positions are in metres")


def test_a_scalar_first_identity_is_named_as_scalar_first() -> None:
    """[1, 0, 0, 0] (the identity as [w, x, y, z]) gave only cone-limit violations."""
    with pytest.raises(UnreachablePoseError) as info:
        plan_path(ROBOT, [HOME, Pose.from_quaternion([0, 0, 0.13], [1, 0, 0, 0])])
    message = str(info.value)
    assert "cone_limit" in message
    assert "quaternions are scalar last, [x, y, z, w]: this rotation is [1, 0, 0, 0]" in message
    assert "if it was written [w, x, y, z], it is [0, 0, 0, 1]" in message


def test_a_scalar_first_yaw_is_named_with_the_quaternion_meant() -> None:
    yaw = math.radians(20)
    w, z = math.cos(yaw / 2), math.sin(yaw / 2)  # [w, x, y, z] = [w, 0, 0, z]
    with pytest.raises(UnreachablePoseError) as info:
        ROBOT.inverse_kinematics(Pose.from_quaternion([0, 0, 0.13], [w, 0, 0, z]))
    meant = Pose.from_quaternion([0, 0, 0.13], [0, 0, z, w])
    assert f"it is [0, 0, {z:.4g}, {w:.4g}]" in str(info.value)
    np.testing.assert_allclose(
        meant.rotation @ [1, 0, 0], [w * w - z * z, 2 * w * z, 0], atol=1e-15
    )


def test_a_pose_merely_out_of_reach_gets_no_hint() -> None:
    with pytest.raises(UnreachablePoseError) as info:
        ROBOT.inverse_kinematics(Pose.stack([HOME, Pose.from_rpy([0.4, 0, 0.14], [0, 0, 0.3])]))
    (failure,) = info.value.failures
    assert failure.index == 1 and failure.hint == "" and "(" not in str(info.value)


def test_the_position_rule_is_the_apis() -> None:
    params = RobotParams()  # table 0.93 x 0.66 m, K* at most 0.26 m high: every bound 1 m
    assert position_misread([1.0, -1.0, 1.0], params) is None
    assert position_misread([0, 0, 1.01], params) is not None
    assert position_misread([-20, 0, 0.13], params).startswith("positions are in metres: x = -20")
    assert quaternion_misread(np.eye(3)) is None
    assert quaternion_misread(Pose.from_quaternion([0, 0, 0], [0.8, 0, 0, 0.6]).rotation) is None


@pytest.mark.parametrize(
    ("rpy", "message"),
    [([0, 0, 30], "yaw = 30 rad (1719 deg); if [0, 0, 30] is in degrees, give np.radians("),
     ([-7, 0, 0], "roll = -7 rad (-401 deg)"),
     ([[0, 0, 0], [0, 90, 0]], "pitch of pose 1 = 90 rad (5157 deg)")],
)  # fmt: skip
def test_rpy_over_one_turn_is_refused_as_degrees_given_as_radians(rpy: list, message: str) -> None:
    position = np.zeros(np.shape(rpy))
    with pytest.raises(PoseError) as info:
        Pose.from_rpy(position, rpy)
    assert str(info.value).startswith("rpy are in radians, each within one turn (2 pi): ")
    assert message in str(info.value)


def test_rpy_within_one_turn_is_accepted() -> None:
    for angle in (2 * math.pi, -2 * math.pi, 3.0):
        pose = Pose.from_rpy([0, 0, 0.13], [0, 0, angle])
        np.testing.assert_allclose(
            pose.rotation[:2, 0], [math.cos(angle), math.sin(angle)], atol=1e-15
        )
