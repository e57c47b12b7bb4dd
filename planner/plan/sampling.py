"""The one uniform grid rule, and the stored grid of a plan (the uniform grid and its knots).

Every uniform set-point grid in the project comes from :func:`uniform_times`:
``Plan.resample``, the service's ``GET /v1/plans/{id}/trajectory?rate_hz=``,
the validator's first pass, the motor profiles and the hardware adapter's
set-point track. The rule:

    ``t_k = k / rate_hz`` for ``k = 0, 1, ...`` while ``t_k`` is before the
    duration, then the duration itself. A grid time within
    :data:`END_SNAP` of a step of the duration is the duration (so a duration
    of a whole number of steps gives exactly ``duration * rate_hz + 1`` times,
    and the last step is never shorter than ``END_SNAP`` steps).

The grid starts at 0, ends exactly at the duration, and never goes past it.
"""

from __future__ import annotations

import math

import numpy as np

from planner.errors import PlanTooLongError

__all__ = [
    "END_SNAP",
    "MAX_PLAN_DURATION_S",
    "check_plan_duration",
    "knot_sides",
    "stored_times",
    "uniform_count",
    "uniform_times",
]

END_SNAP = 1e-6
"""A last grid time closer than this many steps to the duration is replaced by it."""
MAX_PLAN_DURATION_S = 120.0
"""The longest a plan may last, s. The robot crosses its work volume in well under a
second at its motors' limits; a plan of minutes comes from limits far below what its
path needs. A plan's planning and validation take about 4.5 kB of memory per stored
sample (a 106 s plan at 1 kHz: 470 MB, 19 s): this keeps one plan within about
0.6 GB, where a velocity limit of 1 um/s asked for gigabytes before."""


def _check(duration: float, rate_hz: float) -> None:
    if not (math.isfinite(duration) and duration >= 0):
        raise ValueError(f"duration must be finite and non-negative, got {duration}")
    if not (math.isfinite(rate_hz) and rate_hz > 0):
        raise ValueError(f"rate_hz must be positive, got {rate_hz}")


def _steps(duration: float, rate_hz: float) -> tuple[int, bool]:
    """Whole steps before the end, and whether a shorter last step follows."""
    whole = duration * rate_hz
    n = math.floor(whole + END_SNAP)
    return n, whole - n > END_SNAP


def uniform_count(duration: float, rate_hz: float) -> int:
    """How many times :func:`uniform_times` gives (without making them)."""
    _check(duration, rate_hz)
    n, extra = _steps(duration, rate_hz)
    return n + 1 + int(extra) if duration > 0 else 1


def uniform_times(duration: float, rate_hz: float) -> np.ndarray:
    """The uniform grid from 0 to ``duration`` at ``rate_hz`` (see the module's rule).

    Parameters
    ----------
    duration : float
        s, >= 0.
    rate_hz : float
        Hz, > 0.

    Returns
    -------
    ndarray, shape (T,)
        Strictly increasing times, s: ``t[0] = 0`` and ``t[-1] = duration``.
    """
    _check(duration, rate_hz)
    if duration == 0:
        return np.zeros(1)
    n, extra = _steps(duration, rate_hz)
    times = np.arange(n + 1 + int(extra), dtype=float) / rate_hz
    times[-1] = duration
    return times


def check_plan_duration(duration: float, rate_hz: float) -> None:
    """Refuse a motion longer than :data:`MAX_PLAN_DURATION_S`, before anything is sampled.

    Parameters
    ----------
    duration : float
        s.
    rate_hz : float
        The rate its samples would be stored at, Hz (for the message).

    Raises
    ------
    PlanTooLongError
    """
    if duration > MAX_PLAN_DURATION_S:
        raise PlanTooLongError(duration, MAX_PLAN_DURATION_S, rate_hz)


def stored_times(duration: float, rate_hz: float, knots: np.ndarray) -> np.ndarray:
    """The samples a plan stores: the uniform grid and both sides of every interior knot.

    Grid times within 1e-9 s of a knot give way to it. Each interior knot
    appears twice (its left side, then its right side: see :func:`knot_sides`).

    Parameters
    ----------
    duration : float
        s.
    rate_hz : float
        Rate of the uniform part, Hz.
    knots : ndarray, shape (K+1,)
        Segment boundaries from 0 to the duration, s.

    Returns
    -------
    ndarray, shape (T,)
        Non-decreasing times, s.
    """
    grid = uniform_times(duration, rate_hz)
    knots = np.asarray(knots, dtype=float)
    near = np.searchsorted(knots, grid)
    lo = np.abs(grid - knots[np.clip(near - 1, 0, len(knots) - 1)])
    hi = np.abs(grid - knots[np.clip(near, 0, len(knots) - 1)])
    grid = grid[np.minimum(lo, hi) > 1e-9]
    inner = knots[1:-1]
    return np.sort(np.concatenate([grid, knots[[0, -1]], inner, inner]), kind="stable")


def knot_sides(times: np.ndarray) -> np.ndarray:
    """Which side of a knot each stored sample is: -1 left, +1 right.

    The first of two samples at the same time is the left side of that
    instant (the end of the segment before it), the second its right side;
    a sample alone at its time is its right side, except the last sample,
    which ends the last segment.

    Parameters
    ----------
    times : ndarray, shape (T,)
        Non-decreasing, s.

    Returns
    -------
    ndarray of int, shape (T,)
    """
    times = np.asarray(times, dtype=float)
    side = np.ones(len(times), dtype=int)
    pair = np.flatnonzero(np.diff(times) == 0)
    side[pair] = -1
    if len(times):
        side[-1] = -1
    return side
