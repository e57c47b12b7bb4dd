"""Robot parameters and poses: the paper's figures, validation, conversions."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from planner import JointOrder, ParameterError, Pose, PoseError, Robot, RobotParams
from planner.model.pose import quaternion_from_rotation, rotation_about


def test_paper_prototype_figures() -> None:
    p = Robot.paper().params
    assert p.joint_order is JointOrder.REVOLUTE_AT_MOTOR
    assert (p.link_length, p.platform_radius) == (0.200, 0.060)
    assert p.table_size == (0.93, 0.66)
    assert p.mass_motor == 0.450
    assert p.total_moving_mass == pytest.approx(0.673)
    np.testing.assert_allclose(np.degrees(p.joint_angles), [0, 120, 240])
    np.testing.assert_allclose(np.degrees(p.link_yaw), [180, 300, 420])
    np.testing.assert_allclose(np.degrees(p.elevation_limits), [5, 85])
    assert math.degrees(p.cone_half_angle) == pytest.approx(50)
    # Uniform disk and rod, computed by hand.
    np.testing.assert_allclose(
        np.diag(p.inertia_platform), [0.493 * 0.06**2 / 4] * 2 + [0.493 * 0.06**2 / 2]
    )
    rod = 0.06 * (3 * 0.005**2 + 0.2**2) / 12
    np.testing.assert_allclose(np.diag(p.inertia_link), [0.06 * 0.005**2 / 2, rod, rod])


def test_second_joint_order() -> None:
    r = Robot.paper(variant="spherical_at_motor")
    assert r.params.joint_order is JointOrder.SPHERICAL_AT_MOTOR
    # Revolute axes in K, tangent to the joint circle.
    axes = r.params.revolute_axes
    np.testing.assert_allclose(np.einsum("ij,ij->i", axes, r.params.joints_in_platform), 0)
    with pytest.raises(ParameterError, match="variant"):
        Robot.paper(variant="delta")


@pytest.mark.parametrize(
    ("field", "value", "message"),
    [
        ("link_length", -0.2, "positive"),
        ("link_length", float("nan"), "finite"),
        ("mass_motor", 0.0, "positive"),
        ("joint_angles", (0.0, 1.0), "3 entries"),
        ("table_size", (0.93, "wide"), "number"),
        ("motor_footprint", (1.0, 1.0), "smaller than the table"),
        ("elevation_limits", (1.0, 0.5), "low < high"),
        ("cone_half_angle", 4.0, "exceeds pi"),
        ("inertia_platform", np.eye(2), "shape"),
        ("inertia_platform", np.diag([1.0, 1.0, 3.0]), "triangle"),
        ("inertia_link", -np.eye(3), "positive definite"),
        ("home_elevation", 2.0, "between 0 and pi/2"),
        ("joint_order", "sideways", "joint_order"),
        ("gravity", -9.81, "non-negative"),
    ],
)
def test_parameters_are_validated(field: str, value: object, message: str) -> None:
    with pytest.raises(ParameterError, match=message) as info:
        RobotParams(**{field: value})  # type: ignore[arg-type]
    assert info.value.name == field


def test_params_replace_and_dict() -> None:
    p = RobotParams()
    q = p.replace(mass_platform=1.0)
    assert q.mass_platform == 1.0
    assert q.inertia_platform[2, 2] == pytest.approx(0.06**2 / 2)
    with pytest.raises(ParameterError, match="not a robot parameter"):
        p.replace(colour="red")
    d = p.to_dict()
    assert d["joint_order"] == "revolute_at_motor" and d["link_length"] == 0.2
    assert RobotParams(**{**d, "inertia_platform": None}).inertia_platform.shape == (3, 3)


def test_params_are_immutable() -> None:
    p = RobotParams()
    with pytest.raises(AttributeError):
        p.link_length = 0.3  # type: ignore[misc]
    with pytest.raises(ValueError):
        p.inertia_platform[0, 0] = 1.0


@settings(max_examples=200, deadline=None)
@given(
    st.lists(st.floats(-1, 1, allow_nan=False), min_size=4, max_size=4).filter(
        lambda q: np.linalg.norm(q) > 1e-3
    )
)
def test_quaternion_round_trip(q: list[float]) -> None:
    q = np.asarray(q) / np.linalg.norm(q)
    pose = Pose.from_quaternion(np.zeros(3), q)
    back = pose.quaternion
    assert np.allclose(back, q) or np.allclose(back, -q)
    # Against Rodrigues' formula: axis-angle of the same quaternion.
    angle = 2 * math.atan2(np.linalg.norm(q[:3]), q[3])
    if np.linalg.norm(q[:3]) > 1e-6:
        np.testing.assert_allclose(pose.rotation, rotation_about(q[:3], angle), atol=1e-12)


def test_rpy_convention_and_round_trip() -> None:
    rng = np.random.default_rng(3)
    rpy = rng.uniform([-3, -1.5, -3], [3, 1.5, 3], size=(500, 3))
    pose = Pose.from_rpy(np.zeros((500, 3)), rpy)
    np.testing.assert_allclose(pose.rpy, rpy, atol=1e-9)
    r, p, y = 0.1, 0.2, 0.3
    expected = (
        rotation_about([0, 0, 1], y) @ rotation_about([0, 1, 0], p) @ rotation_about([1, 0, 0], r)
    )
    np.testing.assert_allclose(Pose.from_rpy(np.zeros(3), [r, p, y]).rotation, expected, atol=1e-15)


def test_quaternion_scalar_last() -> None:
    s = math.sqrt(0.5)
    pose = Pose.from_quaternion([0, 0, 0], [0, 0, s, s])  # 90 deg about z
    np.testing.assert_allclose(pose.rotation @ [1, 0, 0], [0, 1, 0], atol=1e-15)
    np.testing.assert_allclose(quaternion_from_rotation(pose.rotation), [0, 0, s, s])


@pytest.mark.parametrize(
    ("q", "norm"),
    [([0, 0, 0, 2], "2"), ([0, 0, 90, 1], "90.00556"), ([0, 0, 0, 1 + 2e-6], "1.000002"),
     ([0.1082, -0.1508, -0.1468, 0.9716 + 1e-4], "1.0001")],
)  # fmt: skip
def test_a_quaternion_off_unit_length_is_refused_naming_its_norm(q: list, norm: str) -> None:
    """It was normalised silently: [0, 0, 0, 2] was the identity (HTTP refused it)."""
    with pytest.raises(PoseError, match=rf"^quaternion is not unit length \(\|q\| = {norm}\)"):
        Pose.from_quaternion([0, 0, 0.13], q)
    batch = [[0, 0, 0, 1], q]
    with pytest.raises(ValueError, match=rf"^quaternion 1 is not unit length \(\|q\| = {norm}\)"):
        Pose.from_quaternion([[0, 0, 0.13]] * 2, batch)


def test_a_quaternion_within_round_off_of_unit_length_is_normalised() -> None:
    """float32 arithmetic leaves |q| - 1 near 1e-7: accepted, and the rotation is proper."""
    s = math.sqrt(0.5)
    for scale in (1 + 9e-7, 1 - 9e-7):
        pose = Pose.from_quaternion([0, 0, 0.13], np.array([0, 0, s, s]) * scale)
        np.testing.assert_allclose(pose.rotation @ [1, 0, 0], [0, 1, 0], atol=1e-15)
    q32 = np.array([0.1082, -0.1508, -0.1468, 0.9716], dtype=np.float32)
    Pose.from_quaternion(np.zeros(3), q32 / np.linalg.norm(q32))


@pytest.mark.parametrize(
    ("position", "rotation", "message"),
    [
        ([0, 0], np.eye(3), "shape"),
        ([0, 0, float("nan")], np.eye(3), "not finite"),
        ([0, 0, 0], np.eye(3) * 2, "proper rotation"),
        ([0, 0, 0], np.diag([1.0, 1.0, -1.0]), "proper rotation"),
        ([[0, 0, 0]], np.eye(3), "shape"),
    ],
)
def test_pose_is_validated(position: object, rotation: object, message: str) -> None:
    with pytest.raises(PoseError, match=message):
        Pose(position, rotation)  # type: ignore[arg-type]


def test_batch_pose_indexing_and_errors() -> None:
    pose = Pose(np.zeros((4, 3)), np.tile(np.eye(3), (4, 1, 1)))
    assert len(pose) == 4 and pose[1].position.shape == (3,)
    rot = np.tile(np.eye(3), (4, 1, 1))
    rot[2] *= -1
    with pytest.raises(PoseError, match="at pose 2"):
        Pose(np.zeros((4, 3)), rot)
    with pytest.raises(PoseError, match="zero norm"):
        Pose.from_quaternion([0, 0, 0], [0, 0, 0, 0])
