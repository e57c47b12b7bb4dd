"""Seeded random poses around the home pose, and the two joint orders."""

from __future__ import annotations

import numpy as np

from planner import Pose, Robot
from planner.model.pose import rotation_about, rotation_from_rpy

__all__ = ["OPTIMAL_BENCHMARK_MOVES", "VARIANTS", "random_poses", "reachable_poses", "unit"]

VARIANTS = ("revolute_at_motor", "spherical_at_motor")

_YAW_40 = np.deg2rad(40.0)
OPTIMAL_BENCHMARK_MOVES = {
    "x 0.2 m at z 0.12": (
        Pose(np.array([-0.1, 0.0, 0.12]), np.eye(3)),
        Pose(np.array([0.1, 0.0, 0.12]), np.eye(3)),
    ),
    "yaw -40 to +40 deg": (
        Pose(np.array([0.0, 0.0, 0.14]), rotation_about([0, 0, 1.0], -_YAW_40)),
        Pose(np.array([0.0, 0.0, 0.14]), rotation_about([0, 0, 1.0], _YAW_40)),
    ),
    "combined": (
        Pose(np.array([-0.1, 0.0, 0.14]), np.eye(3)),
        Pose(np.array([0.1, 0.05, 0.13]), rotation_about([0, 0, 1.0], 0.5)),
    ),
}
"""Issue 11's three moves for plan_time_optimal (start, goal): the suite's size sweep and
``benchmarks/bench_optimal.py``."""


def unit(q: list[float]) -> np.ndarray:
    """A quaternion printed to a few decimals made unit again (``Pose.from_quaternion``
    refuses one more than 1e-6 off)."""
    a = np.asarray(q, dtype=float)
    return a / np.linalg.norm(a)


def random_poses(
    rng: np.random.Generator,
    n: int,
    *,
    xy: float = 0.12,
    z: tuple[float, float] = (0.09, 0.18),
    tilt: float = 0.35,
    yaw: float = 0.6,
) -> Pose:
    """Poses around the home pose: position box (m) and roll/pitch/yaw bounds (rad)."""
    position = np.column_stack(
        [rng.uniform(-xy, xy, n), rng.uniform(-xy, xy, n), rng.uniform(*z, n)]
    )
    rpy = np.column_stack(
        [rng.uniform(-tilt, tilt, n), rng.uniform(-tilt, tilt, n), rng.uniform(-yaw, yaw, n)]
    )
    return Pose(position, rotation_from_rpy(rpy))


def reachable_poses(robot: Robot, rng: np.random.Generator, n: int, **kw: object) -> Pose:
    """``n`` random poses inside the robot's work volume (rejection sampling)."""
    kept: list[Pose] = []
    count = 0
    while count < n:
        batch = random_poses(rng, 4 * n, **kw)  # type: ignore[arg-type]
        ok = np.atleast_1d(robot.solve_inverse(batch).reachable)
        kept.append(batch[ok])
        count += int(ok.sum())
    return Pose(
        np.concatenate([p.position for p in kept])[:n],
        np.concatenate([p.rotation for p in kept])[:n],
    )


def straight_quintic(
    start: Pose, goal: Pose, duration: float, n: int
) -> tuple[np.ndarray, Pose, np.ndarray, np.ndarray]:
    """A rest-to-rest straight move at the start's orientation, quintic in time.

    ``s(u) = 10 u^3 - 15 u^4 + 6 u^5`` with ``u = t / duration``, sampled at
    ``n`` uniform times: the times (s), poses, twists and accelerations
    ((n, 6), in N) of a plan that carries no planner's law.
    """
    t = np.linspace(0.0, duration, n)
    u = t / duration
    s = 10 * u**3 - 15 * u**4 + 6 * u**5
    ds = (30 * u**2 - 60 * u**3 + 30 * u**4) / duration
    dds = (60 * u - 180 * u**2 + 120 * u**3) / duration**2
    dp = goal.position - start.position
    pose = Pose(start.position + s[:, None] * dp, np.repeat(start.rotation[None], n, axis=0))
    twist, accel = np.zeros((n, 6)), np.zeros((n, 6))
    twist[:, :3], accel[:, :3] = ds[:, None] * dp, dds[:, None] * dp
    return t, pose, twist, accel
