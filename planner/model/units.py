"""Inputs in the wrong unit or convention, told apart from poses merely out of reach.

A pose typed in millimetres, or with a scalar-first quaternion, is refused
by the inverse kinematics like any unreachable pose ("height violated by
1.298e+05 mm", "cone_limit violated"), which does not say what went wrong.
These functions name the likely mistake, for the error's message:

- :func:`position_misread`: a coordinate that cannot be one in metres, by the
  HTTP API's rule (``api.poses.Reach.misread``): over 1 m and over twice the
  half table (x, y) or the highest K* can be (z);
- :func:`quaternion_misread`: a rotation of nearly a half turn about an axis
  near x, which is what a scalar-first quaternion ``[w, x, y, z]`` of a
  nearly level pose becomes read scalar last (``[1, 0, 0, 0]``: the identity
  written scalar first is a half turn about x).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from planner.errors import PoseFailure, UnreachablePoseError
from planner.model.params import RobotParams
from planner.model.pose import Pose, quaternion_from_rotation

__all__ = ["position_misread", "quaternion_misread", "with_hints"]

_AXES = "xyz"
SCALAR_FIRST_X = 0.9
"""Smallest ``|x|`` of a unit quaternion ``[x, y, z, w]`` called a likely scalar-first one
(a rotation of at least 2 acos(0.9) = 128 deg about an axis within 26 deg of x: no pose of
the robot's, whose joint cones are 50 deg)."""


def position_misread(position: Sequence[float] | np.ndarray, params: RobotParams) -> str | None:
    """Why ``position`` (K* in N, m) cannot be in metres, or None when it can.

    Parameters
    ----------
    position : sequence of 3 float
        m.
    params : RobotParams
        For the table's half size and the highest K* can be (link length
        plus platform radius).
    """
    half = (params.table_size[0] / 2, params.table_size[1] / 2)
    top = params.link_length + params.platform_radius
    p = [float(v) for v in position]
    far = [
        f"{axis} = {value:g} m"
        for axis, value, bound in zip(_AXES, p, (*half, top), strict=True)
        if abs(value) > max(1.0, 2 * bound)
    ]
    if not far:
        return None
    shown = ", ".join(f"{v:g}" for v in p)
    in_m = ", ".join(f"{v / 1000:g}" for v in p)
    return (
        f"positions are in metres: {', '.join(far)} is far outside the robot's reach "
        f"(if [{shown}] is in mm, it is [{in_m}] m); K* stays above the "
        f"{2 * half[0]:g} x {2 * half[1]:g} m table at most {top:g} m high"
    )


def quaternion_misread(rotation: np.ndarray) -> str | None:
    """A note when ``rotation`` (3, 3) looks like a scalar-first quaternion read scalar last."""
    q = quaternion_from_rotation(np.asarray(rotation, dtype=float))
    if abs(q[0]) < SCALAR_FIRST_X:
        return None
    q = q * np.sign(q[0])
    shown = ", ".join(f"{v:.4g}" for v in q + 0.0)
    meant = ", ".join(f"{v:.4g}" for v in np.array([q[1], q[2], q[3], q[0]]) + 0.0)
    return (
        f"quaternions are scalar last, [x, y, z, w]: this rotation is [{shown}], a turn of "
        f"{np.degrees(2 * np.arccos(min(1.0, abs(q[3])))):.0f} deg about an axis near x; "
        f"if it was written [w, x, y, z], it is [{meant}] (the level platform is [0, 0, 0, 1])"
    )


def with_hints(exc: UnreachablePoseError, pose: Pose, params: RobotParams) -> UnreachablePoseError:
    """``exc`` with each failure's :attr:`~planner.errors.PoseFailure.hint` filled in.

    Parameters
    ----------
    exc : UnreachablePoseError
        Raised for ``pose`` (its failures index the batch).
    pose : Pose
        Single or batch.
    params : RobotParams
    """
    failures = []
    for f in exc.failures:
        one = pose[f.index] if pose.is_batch else pose
        hints = [position_misread(one.position, params), quaternion_misread(one.rotation)]
        hint = "; ".join(h for h in hints if h)
        failures.append(PoseFailure(f.index, f.violations, hint) if hint else f)
    return UnreachablePoseError(tuple(failures), exc.batch_size, exc.noun)
