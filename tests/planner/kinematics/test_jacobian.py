"""Jacobian against central finite differences of the inverse kinematics, and
singularity measures against what a singularity means physically."""

from __future__ import annotations

import math

import numpy as np
import pytest

from planner import Pose, Robot
from planner.model.pose import rotation_about
from tests.support.poses import reachable_poses


def _displaced(pose: Pose, twist: np.ndarray, eps: float) -> Pose:
    """Pose moved for time ``eps`` at constant twist (omega in N: left multiply)."""
    w = twist[3:]
    angle = np.linalg.norm(w) * eps
    return Pose(pose.position + eps * twist[:3], rotation_about(w, angle) @ pose.rotation)


def test_jacobian_matches_finite_differences(robot: Robot) -> None:
    rng = np.random.default_rng(21)
    poses = reachable_poses(robot, rng, 200)
    jac = robot.jacobian(poses)
    worst = 0.0

    def central(pose: Pose, twist: np.ndarray, eps: float) -> np.ndarray:
        plus = robot.inverse_kinematics(_displaced(pose, twist, eps))
        minus = robot.inverse_kinematics(_displaced(pose, twist, -eps))
        return ((plus - minus) / (2 * eps)).ravel()

    for k in range(len(poses)):
        twist = rng.normal(size=6)
        # Richardson extrapolation of two central differences: error O(eps^4);
        # the step shrinks near an inverse singularity, where the IK curves hard.
        closeness = float(robot.singularity(poses[k]).to_vertical.min())
        eps = 1e-4 * min(1.0, closeness) ** 2
        fd = (4 * central(poses[k], twist, eps / 2) - central(poses[k], twist, eps)) / 3
        err = np.abs(fd - jac[k] @ twist).max() / max(1.0, np.abs(fd).max())
        worst = max(worst, err)
        assert err < 1e-8, (k, poses[k], twist)
    assert worst > 0  # the comparison compared something


def test_motor_velocities_shape_and_values(robot: Robot) -> None:
    pose = robot.home_pose()
    twist = np.array([0.1, 0.0, 0.0, 0.0, 0.0, 0.0])
    # Pure translation in x moves every motor by the same amount in x.
    np.testing.assert_allclose(robot.motor_velocities(pose, twist), [[0.1, 0.0]] * 3, atol=1e-15)


def test_inverse_singularity_when_link_vertical() -> None:
    robot = Robot.paper()
    for z in (0.15, 0.19, 0.199, 0.19999):
        s = robot.singularity(Pose(np.array([0.0, 0.0, z]), np.eye(3)))
        beta = math.asin(z / 0.2)
        np.testing.assert_allclose(s.inverse_measure, math.cos(beta), rtol=1e-12)
        np.testing.assert_allclose(s.to_vertical, math.pi / 2 - beta, rtol=1e-9)
    # Near vertical the Jacobian blows up like 1 / cos(beta).
    jac = robot.jacobian(Pose(np.array([0.0, 0.0, 0.19999]), np.eye(3)))
    assert np.abs(jac).max() > 50


def test_direct_singularity_has_a_motion_with_motors_locked(robot: Robot) -> None:
    # Platform level in the table plane: every link horizontal, every
    # constraint line horizontal, and the platform can rise with motors fixed.
    low = Pose(np.array([0.0, 0.0, 1e-9]), np.eye(3))
    s = robot.singularity(low)
    assert s.direct_measure < 1e-6
    # Away from it the measure is healthy.
    assert robot.singularity(robot.home_pose()).direct_measure > 0.1


def test_direct_measure_null_motion_is_second_order(robot: Robot) -> None:
    # At a near-singular pose, moving along the smallest singular vector of J^-1
    # changes the motors far less than a generic motion of the same size.
    pose = Pose(np.array([0.0, 0.0, 0.002]), np.eye(3))
    jac = robot.jacobian(pose)
    _, sv, vt = np.linalg.svd(jac)
    null = vt[0] if sv[0] < sv[-1] else vt[np.argmin(sv)]
    eps = 1e-4
    b0 = robot.inverse_kinematics(pose, check=False)
    db_null = np.abs(robot.inverse_kinematics(_displaced(pose, null, eps), check=False) - b0).max()
    generic = np.ones(6) / math.sqrt(6)
    db_gen = np.abs(
        robot.inverse_kinematics(_displaced(pose, generic, eps), check=False) - b0
    ).max()
    assert db_null < 0.05 * db_gen


@pytest.mark.parametrize("variant", ["revolute_at_motor", "spherical_at_motor"])
def test_yaw_ninety_degrees(variant: str) -> None:
    # The paper: the revolute-at-motor robot is singular at +-90 deg of rotation
    # about z; the spherical-at-motor variant is not.
    robot = Robot.paper(variant)
    pose = Pose(np.array([0.0, 0.0, 0.12]), rotation_about([0, 0, 1.0], math.pi / 2))
    s = robot.singularity(pose)
    if variant == "revolute_at_motor":
        assert s.direct_measure < 1e-9
    else:
        assert s.direct_measure > 0.05


def test_the_measures_from_kinematics_solved_once_are_those_of_singularity(robot: Robot) -> None:
    # Robot.singularity_of (the plan validator's route: IK and Jacobian solved
    # once, the singular values by one-sided Jacobi) against Robot.singularity
    # (LAPACK's SVD): random reachable poses, poses nearing the direct
    # singularity (platform toward the table plane, where the two SVDs part
    # below JACOBI_FLOOR), an inverse one (links vertical) and yaw 90 deg.
    rng = np.random.default_rng(8)
    reachable = reachable_poses(robot, rng, 400)
    special = [Pose(np.array([0.0, 0.0, z]), np.eye(3)) for z in (1e-9, 1e-6, 1e-4, 2e-3, 0.01)]
    special += [Pose(np.array([0.0, 0.0, 0.19999]), np.eye(3))]
    special += [
        Pose(np.array([0.0, 0.0, 0.12]), rotation_about([0, 0, 1.0], math.pi / 2 + d))
        for d in (0.0, 1e-6, 1e-3)
    ]
    poses = Pose(
        np.concatenate([reachable.position, Pose.stack(special).position]),
        np.concatenate([reachable.rotation, Pose.stack(special).rotation]),
    )
    once = robot.singularity_of(robot.pose_kinematics(poses))
    alone = robot.singularity(poses)
    for name in ("inverse_measure", "to_vertical", "to_horizontal", "direct_measure",
                 "direct_sigma_min"):  # fmt: skip
        np.testing.assert_allclose(
            getattr(once, name), getattr(alone, name), rtol=1e-12, atol=0.0, err_msg=name
        )
    assert alone.direct_measure.min() < 1e-6  # the singular side of the floor was checked
