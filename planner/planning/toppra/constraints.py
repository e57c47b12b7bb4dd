"""The robot's limits as toppra constraints, evaluated in one batch over the grid.

toppra works in ``u = s_ddot`` and ``x = s_dot^2``. Along a path the motor
forces are ``f = a(s) u + b(s) x + c(s)`` (:func:`planner.dynamics.path_dynamics`)
and the motor velocities ``b_dot = (db/ds) s_dot`` with ``db/ds = J(s) xi_s``.
Both are computed here for every grid point at once, before toppra runs; toppra
then only reads arrays (no per-point callback into Python).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from toppra.constraint import DiscretizationType, LinearConstraint
from toppra.constraint.linear_constraint import canlinear_colloc_to_interpolate

from planner.dynamics import path_dynamics
from planner.model.limits import Limits
from planner.plan.paths import PathDerivatives
from planner.robot import Robot

__all__ = [
    "GridTerms",
    "MotorForceConstraint",
    "SpeedBoundConstraint",
    "ToppraPath",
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


class ToppraPath:
    """The minimal path object toppra's algorithm needs: its interval and dof."""

    def __init__(self, length: float) -> None:
        self.path_interval = np.array([0.0, length])
        self.dof = 6

    def __call__(self, s: np.ndarray, order: int = 0) -> np.ndarray:  # pragma: no cover
        """Not used: the constraints are precomputed."""
        raise NotImplementedError("constraints are precomputed; toppra never samples the path")


class MotorForceConstraint(LinearConstraint):
    """``|f_k| <= force_limit`` per motor axis, with precomputed coefficients.

    Interpolation discretization: stage ``i`` constrains the forces at grid
    point ``i`` and at ``i + 1`` under its own ``u_i`` (with
    ``x_{i+1} = x_i + 2 u_i ds_i``), so both sides of every knot of the time
    law are within the limit (toppra's ``canlinear_colloc_to_interpolate``
    stacks the rows).

    Viscous friction ``d s_dot`` cannot enter toppra's form; it is bounded by
    ``|d| sqrt(x_max)`` and taken off the force limit (conservative).
    Also the optional motor acceleration limit: ``b_ddot = (db/ds) u + (d2b/ds2) x``.

    The two-sided bounds ``-g <= a u + b x + c <= g`` are given to toppra as
    the one-sided rows ``(a, -a) u + (b, -b) x + (c - g, -c - g) <= 0`` under
    the identity, the same at every grid point (``identical``): toppra's seidel
    wrapper then forms its rows in one product instead of one per grid point,
    the same numbers in the same order as ``F = (I, -I)`` per point gives.

    Attributes
    ----------
    rows : tuple of 4 ndarray, each shape (N+1, m)
        ``a``, ``b``, ``c`` and the bound ``g`` of ``|a u + b x + c| <= g``
        (m = 6 motor axes, 12 with the acceleration limit).
    """

    def __init__(self, terms: GridTerms, limits: Limits, x_max: np.ndarray) -> None:
        super().__init__()
        self.discretization_type = DiscretizationType.Interpolation
        viscous = np.abs(terms.d) * np.sqrt(x_max)[:, None]
        rows_a = [terms.a]
        rows_b = [terms.b]
        rows_c = [terms.c]
        rows_g = [limits.force - viscous]
        if limits.acceleration is not None:
            rows_a.append(terms.db_ds)
            rows_b.append(terms.d2b_ds2)
            rows_c.append(np.zeros_like(terms.c))
            rows_g.append(np.full_like(terms.c, limits.acceleration))
        a, b, c, g = (np.concatenate(r, axis=1) for r in (rows_a, rows_b, rows_c, rows_g))
        self.rows = (a, b, c, g)
        self.identical = True
        self._a = np.concatenate([a, -a], axis=1)
        self._b = np.concatenate([b, -b], axis=1)
        self._c = np.concatenate([c - g, -c - g], axis=1)
        self._F = np.eye(self._a.shape[1])
        self._g = np.zeros(self._a.shape[1])
        self.dof = 6

    def compute_constraint_params(
        self, path: object, gridpoints: np.ndarray, *args: object, **kwargs: object
    ) -> tuple[np.ndarray | None, ...]:
        """The canonical linear form, interpolated over each stage (toppra's interface)."""
        return canlinear_colloc_to_interpolate(
            self._a, self._b, self._c, self._F, self._g, None, None, np.asarray(gridpoints),
            identical=True,
        )  # fmt: skip


class SpeedBoundConstraint(LinearConstraint):
    """``0 <= x <= x_max(s)``: motor velocities and platform speeds."""

    def __init__(self, x_max: np.ndarray) -> None:
        super().__init__()
        self._xbound = np.column_stack([np.zeros_like(x_max), x_max])
        self.dof = 6

    def compute_constraint_params(
        self, path: object, gridpoints: np.ndarray, *args: object, **kwargs: object
    ) -> tuple[np.ndarray | None, ...]:
        """The bounds of ``x`` at the grid (toppra's interface)."""
        return None, None, None, None, None, None, self._xbound
