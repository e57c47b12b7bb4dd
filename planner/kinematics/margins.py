"""The rows of the inverse kinematics' margin array, grouped by unit, and the limits' margins.

``InverseKinematicsSolution.margins`` has shape ``(N, 7, 3)``: one row per
constraint in the order of :class:`planner.errors.Constraint` (the kernel's
``M_*`` indices), one column per link. Length rows are in m, angle rows in rad.
"""

from __future__ import annotations

import numpy as np

from planner.kinematics import _kernels
from planner.model.limits import Limits

__all__ = ["ANGLE_ROWS", "LENGTH_ROWS", "apply_limit_margins", "first_outside"]

LENGTH_ROWS = (_kernels.M_HEIGHT, _kernels.M_TABLE, _kernels.M_OVERLAP, _kernels.M_INTERFERENCE)
"""Margins in m: height (reach), table, motor overlap, link interference."""
ANGLE_ROWS = (_kernels.M_ELEVATION, _kernels.M_CONE, _kernels.M_PLATFORM_REVOLUTE)
"""Margins in rad: elevation, spherical joint cone, platform revolute joint."""


def apply_limit_margins(margins: np.ndarray, limits: Limits) -> np.ndarray:
    """Margins with the limits' table margin taken off the table constraint.

    Parameters
    ----------
    margins : ndarray, shape (N, 7, 3)
        m and rad.
    limits : Limits
        Its ``table_margin`` applies.

    Returns
    -------
    ndarray, shape (N, 7, 3)
        A copy when the table margin is not zero.
    """
    if limits.table_margin == 0:
        return margins
    out = margins.copy()
    out[:, _kernels.M_TABLE] -= limits.table_margin
    return out


def first_outside(margins: np.ndarray) -> int | None:
    """The first row of a batch outside the work volume (a negative or NaN margin), or None.

    Parameters
    ----------
    margins : ndarray, shape (N, 7, 3)
        m and rad (NaN where a pose is unreachable).
    """
    bad = np.any(margins < 0, axis=(1, 2)) | np.any(np.isnan(margins), axis=(1, 2))
    return int(np.flatnonzero(bad)[0]) if np.any(bad) else None
