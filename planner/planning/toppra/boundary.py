"""Which boundary path speed makes a toppra problem infeasible, and the largest feasible one.

toppra's reachability analysis gives the answer in squared path speeds
``x = s_dot^2`` (Pham and Pham, "A new approach to time-optimal path
parameterization based on reachability analysis", 2018):

* the *controllable* sets ``K_i``, computed backwards from the end speed: the
  speeds at ``s_i`` from which the rest of the path can be followed within the
  limits, ending at the requested end speed. ``sqrt(max K_0)`` is the largest
  feasible start speed;
* the *reachable* sets ``L_i``, computed forwards from the start speed: the
  speeds reachable at ``s_i``. ``sqrt(max L_N)`` is the largest feasible end
  speed.

toppra does not bound the speed at the last grid point by the constraints
(each stage constrains its own point and the next one's reach only), so the
speed bound there is applied here.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from planner.errors import Infeasibility

if TYPE_CHECKING:  # toppra is imported where a path is timed (planner.planning.toppra.forms)
    import toppra.algorithm as ta

__all__ = ["boundary_infeasibility"]


def _valid(sets: np.ndarray | None) -> bool:
    return sets is not None and len(sets) > 0 and not np.isnan(sets).any()


def _start_too_fast(s: np.ndarray, start: float, largest_x: float) -> Infeasibility | None:
    if start**2 <= largest_x:
        return None
    largest = float(np.sqrt(max(largest_x, 0.0)))
    return Infeasibility("boundary_speed", float(s[0]), None, "", start, largest, None, "start")


def _end_too_fast(s: np.ndarray, end: float, largest_x: float) -> Infeasibility:
    largest = float(np.sqrt(max(largest_x, 0.0)))
    return Infeasibility("boundary_speed", float(s[-1]), None, "", end, largest, None, "end")


def boundary_infeasibility(
    algo: ta.TOPPRA,
    s: np.ndarray,
    x_max: np.ndarray,
    start: float,
    end: float,
    controllable: np.ndarray | None,
) -> Infeasibility | None:
    """The boundary speed that cannot be met, with the largest feasible one; None if both can.

    Parameters
    ----------
    algo : toppra.algorithm.TOPPRA
        The problem that returned no profile.
    s : ndarray, shape (N+1,)
        Its grid, m (of the path parameter).
    x_max : ndarray, shape (N+1,)
        The squared path-speed bound at each grid point, (m/s)^2.
    start, end : float
        The requested path speeds, m/s of the path parameter.
    controllable : ndarray, shape (N+1, 2), optional
        The controllable sets toward ``end`` that toppra computed, when it did.

    Returns
    -------
    Infeasibility or None
        ``constraint = "boundary_speed"``, ``boundary`` ``"start"`` or ``"end"``,
        ``required`` the requested speed and ``limit`` the largest feasible one
        (given the other end's requested speed), m/s; None when neither
        boundary speed is the cause.
    """
    # The end speed against the speed bound at the last point.
    if end**2 > x_max[-1]:
        top = float(x_max[-1])
        if start**2 <= x_max[0]:
            reach = algo.compute_reachable_sets(start, start)
            if _valid(reach):
                top = min(top, float(reach[-1, 1]))
        return _end_too_fast(s, end, top)
    if _valid(controllable):
        assert controllable is not None
        low, high = float(controllable[0, 0]), float(controllable[0, 1])
        if start**2 > high:
            return _start_too_fast(s, start, high)
        if start**2 >= low:
            return None  # both ends are feasible: another constraint is the cause
    # The requested end speed cannot be reached from the start speed (too slow
    # a start to reach it, or no start reaches it at all).
    reach = algo.compute_reachable_sets(start, start)
    if _valid(reach):
        if end**2 > reach[-1, 1]:
            return _end_too_fast(s, end, float(reach[-1, 1]))
        return None
    # Even with any end speed the start speed cannot be brought down in time.
    anywhere = algo.compute_controllable_sets(0.0, float(np.sqrt(x_max[-1])))
    if _valid(anywhere):
        return _start_too_fast(s, start, float(anywhere[0, 1]))
    return None
