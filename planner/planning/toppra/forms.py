"""The robot's limits in toppra's constraint classes (the one module that imports toppra).

:mod:`planner.planning.toppra.constraints` computes the terms over the grid
with NumPy alone; the classes here hand them to toppra's reachability
algorithm. toppra is imported only when a path is timed
(:func:`planner.planning.toppra.planner.time_path` imports this module):
importing toppra costs about 0.5-1 s of CPU (it imports ``matplotlib.pyplot``
and ``scipy.interpolate``), which ``import planner`` and the processes that
never time a path (the simulator, the adapter until its first approach) then
do not pay.
"""

from __future__ import annotations

import numpy as np
import toppra.algorithm
from toppra.constraint import DiscretizationType, LinearConstraint
from toppra.constraint.linear_constraint import canlinear_colloc_to_interpolate

from planner.model.limits import Limits
from planner.planning.toppra.constraints import GridTerms

__all__ = ["MotorForceConstraint", "SpeedBoundConstraint", "ToppraPath", "reachability"]


def reachability(
    constraints: list[LinearConstraint], length: float, grid: np.ndarray
) -> toppra.algorithm.TOPPRA:
    """The TOPPRA reachability algorithm (seidel solver) over ``grid``, a path ``length`` m long."""
    return toppra.algorithm.TOPPRA(
        constraints, ToppraPath(length), gridpoints=grid, solver_wrapper="seidel"
    )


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
