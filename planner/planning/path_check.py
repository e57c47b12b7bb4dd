"""Check a geometric path against the work volume before any timing is computed."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from planner.errors import Constraint, PathOutsideWorkVolumeError, Violation
from planner.kinematics.inverse import InverseKinematicsSolution, violations_of
from planner.kinematics.jacobian import SingularityMeasures
from planner.kinematics.margins import ANGLE_ROWS, LENGTH_ROWS, apply_limit_margins, first_outside
from planner.model.limits import Limits
from planner.plan.paths import PathDerivatives, SE3Path
from planner.robot import Robot

__all__ = [
    "PathCheck",
    "check_path",
    "check_singularity_margin",
    "path_check_of",
    "sample_spacing",
    "work_volume_margins",
]


@dataclass(frozen=True, eq=False)
class PathCheck:
    """Margins along a path (dense samples).

    Attributes
    ----------
    samples : PathDerivatives
        The samples checked.
    ik : InverseKinematicsSolution
        Their inverse kinematics.
    min_length_margin : float
        Smallest margin of the length constraints, m.
    min_angle_margin : float
        Smallest margin of the joint limits, rad.
    min_direct_singularity : float
        Smallest direct-singularity measure.
    min_inverse_singularity : float
        Smallest angle of a link to an inverse singularity, rad.
    """

    samples: PathDerivatives
    ik: InverseKinematicsSolution
    min_length_margin: float
    min_angle_margin: float
    min_direct_singularity: float
    min_inverse_singularity: float


def sample_spacing(path: SE3Path) -> np.ndarray:
    """Path parameters for a dense check: at most 0.5 mm apart, at least 200 samples."""
    n = int(np.clip(np.ceil(path.length / 5e-4), 200, 20000)) + 1
    return np.linspace(0.0, path.length, n)


def check_path(
    robot: Robot, path: SE3Path, limits: Limits, s: np.ndarray | None = None
) -> PathCheck:
    """Check every sample of a path against the work volume and the singularity margin.

    Each sample's inverse kinematics and Jacobian are solved once
    (:meth:`planner.robot.Robot.pose_kinematics`) and serve the work-volume
    margins and the singularity measures (:meth:`~planner.robot.Robot.singularity_of`).

    Parameters
    ----------
    robot : Robot
    path : SE3Path
    limits : Limits
        Its ``table_margin`` and ``singularity_margin`` apply.
    s : ndarray, shape (N,), optional
        Path parameters to check; :func:`sample_spacing` by default.

    Raises
    ------
    PathOutsideWorkVolumeError
        At the first sample (in path order) that violates a constraint, naming
        the path parameter, the nearest waypoint, the constraint and the margin.
    """
    if s is None:
        s = sample_spacing(path)
    samples = path.evaluate(s)
    kin = robot.pose_kinematics(samples.pose)  # the IK and Jacobian of every sample, once
    margins = work_volume_margins(path, s, kin.ik, limits)
    sing = robot.singularity_of(kin)
    check_singularity_margin(path, s, sing, limits)
    return path_check_of(samples, kin.ik, margins, sing)


def work_volume_margins(
    path: SE3Path, s: np.ndarray, ik: InverseKinematicsSolution, limits: Limits
) -> np.ndarray:
    """The samples' work-volume margins, ``limits.table_margin`` applied (N, rows, 3).

    Raises ``PathOutsideWorkVolumeError`` at the first sample (in path order)
    outside the work volume (an unreachable one included).
    """
    margins = apply_limit_margins(ik.margins, limits)
    k = first_outside(margins)
    if k is not None:
        violation = violations_of(margins[k])[0]
        raise PathOutsideWorkVolumeError(
            float(s[k]), path.nearest_waypoint(float(s[k])), violation, path.length
        )
    return margins


def check_singularity_margin(
    path: SE3Path, s: np.ndarray, sing: SingularityMeasures, limits: Limits
) -> None:
    """Refuse a path that comes closer to a singularity than ``limits.singularity_margin``.

    Raises ``PathOutsideWorkVolumeError`` at the first sample (in path order)
    closer than the margin to a direct or an inverse singularity.
    """
    to_inverse = sing.to_vertical.min(axis=1)
    direct = sing.direct_measure
    m = limits.singularity_margin
    close = (direct < m) | (to_inverse < m)
    if np.any(close):
        k = int(np.flatnonzero(close)[0])
        if direct[k] < m:
            violation = Violation(Constraint.DIRECT_SINGULARITY, (0, 1, 2), float(direct[k] - m))
            detail = (
                f"the direct-singularity measure is {direct[k]:.4g} there, below "
                f"limits.singularity_margin = {m:g}"
            )
        else:
            link = int(np.argmin(sing.to_vertical[k]))
            violation = Violation(
                Constraint.INVERSE_SINGULARITY, (link,), float(sing.to_vertical[k, link] - m)
            )
            detail = (
                f"link {link} is {sing.to_vertical[k, link]:.4g} rad from vertical there, "
                f"closer than limits.singularity_margin = {m:g} rad"
            )
        raise PathOutsideWorkVolumeError(
            float(s[k]), path.nearest_waypoint(float(s[k])), violation, path.length, detail
        )


def path_check_of(
    samples: PathDerivatives,
    ik: InverseKinematicsSolution,
    margins: np.ndarray,
    sing: SingularityMeasures,
) -> PathCheck:
    """The :class:`PathCheck` of samples that passed both checks."""
    return PathCheck(
        samples,
        ik,
        float(np.nanmin(margins[:, list(LENGTH_ROWS)])),
        float(np.nanmin(margins[:, list(ANGLE_ROWS)])),
        float(sing.direct_measure.min()),
        float(sing.to_vertical.min()),
    )
