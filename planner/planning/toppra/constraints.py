"""The robot's limits along a path for toppra, evaluated in one batch over the grid.

toppra works in ``u = s_ddot`` and ``x = s_dot^2``. Along a path the motor
forces are ``f = a(s) u + b(s) x + c(s)`` (:func:`planner.dynamics.path_dynamics`)
and the motor velocities ``b_dot = (db/ds) s_dot`` with ``db/ds = J(s) xi_s``.
Both are computed here for every grid point at once, before toppra runs; toppra
then only reads arrays (no per-point callback into Python). toppra's constraint
classes that carry them are in :mod:`planner.planning.toppra.forms`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from planner.dynamics import path_dynamics
from planner.model.limits import Limits
from planner.plan.paths import PathDerivatives
from planner.robot import Robot

__all__ = [
    "GridTerms",
    "grid_terms",
    "motor_path_rates",
    "speed_bounds",
]


@dataclass(frozen=True, eq=False)
class GridTerms:
    """Everything the constraints need at the grid points.

    Attributes
    ----------
    samples : PathDerivatives
        Path at the N+1 grid points.
    a, b, c, d : ndarray, shape (N+1, 6)
        Force coefficients: ``f = a u + b x + c + d s_dot`` (N s^2, N s^2, N, N s).
    db_ds : ndarray, shape (N+1, 6)
        Motor velocity per unit path speed, ``J xi_s`` (m per m of s).
    d2b_ds2 : ndarray, shape (N+1, 6)
        Its derivative along s.
    """

    samples: PathDerivatives
    a: np.ndarray
    b: np.ndarray
    c: np.ndarray
    d: np.ndarray
    db_ds: np.ndarray
    d2b_ds2: np.ndarray


def grid_terms(robot: Robot, samples: PathDerivatives) -> GridTerms:
    """Force and motor-velocity coefficients at every grid point (one batch)."""
    pd = path_dynamics(robot.params, robot.mode, samples.pose, samples.first, samples.second)
    n = len(samples.s)
    db, d2b = motor_path_rates(robot, samples)
    return GridTerms(
        samples,
        pd.a.reshape(n, 6),
        pd.b.reshape(n, 6),
        pd.c.reshape(n, 6),
        pd.d.reshape(n, 6),
        db.reshape(n, 6),
        d2b.reshape(n, 6),
    )


def motor_path_rates(robot: Robot, samples: PathDerivatives) -> tuple[np.ndarray, np.ndarray]:
    """``db/ds`` and ``d2b/ds2`` at every grid point, each (N+1, 3, 2) (m per m of s, and per m^2).

    The motor velocity and acceleration of the motion with twist ``xi_s`` and
    acceleration ``xi_ss``, from the grid poses' inverse kinematics and
    Jacobian solved once (:meth:`planner.robot.Robot.pose_kinematics`; only
    the poses a step ahead and behind along ``xi_s`` are solved besides, for
    the Jacobian's rate). Raises ``UnreachablePoseError`` as
    :meth:`~planner.robot.Robot.motor_state`.
    """
    kin = robot.pose_kinematics(samples.pose)
    _, db, d2b = robot.motor_state_of(kin, samples.first, samples.second)
    return db, d2b


def speed_bounds(terms: GridTerms, limits: Limits) -> np.ndarray:
    """Upper bound of ``x = s_dot^2`` at each grid point from the first-order limits.

    Motor velocity per axis, and the optional platform linear and angular speeds.

    Returns
    -------
    ndarray, shape (N+1,)
    """
    with np.errstate(divide="ignore"):
        bound = limits.velocity**2 / np.max(terms.db_ds**2, axis=1)
        first = terms.samples.first
        if limits.platform_speed is not None:
            bound = np.minimum(bound, limits.platform_speed**2 / np.sum(first[:, :3] ** 2, axis=1))
        if limits.platform_angular_speed is not None:
            bound = np.minimum(
                bound, limits.platform_angular_speed**2 / np.sum(first[:, 3:] ** 2, axis=1)
            )
    return np.where(np.isfinite(bound), bound, 1e12)
