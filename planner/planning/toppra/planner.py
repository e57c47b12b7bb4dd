"""Time-optimal motion along a geometric path with toppra (``plan_path``).

1. The waypoints become an SE(3) path (:mod:`planner.plan.paths`), checked against
   the work volume and the singularity margin at 0.5 mm spacing before any
   timing is computed.
2. On a grid of the path parameter, the motor forces
   ``f = a(s) s_ddot + b(s) s_dot^2 + c(s)`` (inverse dynamics) and the motor
   velocities ``(db/ds) s_dot`` are evaluated in one batch and handed to
   toppra's reachability algorithm (``seidel`` solver) as precomputed arrays.
3. The profile becomes a time law with constant ``s_ddot`` per interval; the
   plan carries it with the path (:class:`planner.plan.path_law.PathMotion`),
   so it is the planned motion at every instant. Its samples are the law at
   ``rate_hz`` and at both sides of every grid time; every sample's motor
   quantities come from the robot model. ``plan.resample(rate_hz)`` gives
   uniform set-points of the same motion.
4. :func:`planner.plan.validate.certified_plan` samples the motion and
   re-checks it in continuous time in one pass (as ``validate``), with the
   first and last waypoint and the twists of the path speeds as the
   requested ends. Where a limit is exceeded beyond its tolerance (the
   constraints hold at grid points only), the grid is refined and the plan
   recomputed.

Steps 1-2 are :func:`time_waypoints` (the law alone, which the optimal
planner starts from), steps 3-4 :func:`validated_path_plan`.
"""

from __future__ import annotations

import dataclasses
import logging
import time as _time
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from planner.errors import (
    Infeasibility,
    InfeasiblePlanError,
    PlanningError,
    PlanRejectedError,
    UnreachablePoseError,
)
from planner.model.labels import motor_axis
from planner.model.limits import Limits
from planner.model.pose import Pose
from planner.plan.path_law import PathMotion
from planner.plan.paths import SE3Path, make_path
from planner.plan.plan import Plan
from planner.plan.time_law import TimeLaw
from planner.plan.validate import certified_plan
from planner.planning.jerk import refuse_jerk
from planner.planning.path_check import PathCheck, check_path
from planner.planning.toppra.boundary import boundary_infeasibility
from planner.planning.toppra.constraints import GridTerms, grid_terms, speed_bounds
from planner.robot import Robot

__all__ = ["PathTiming", "plan_path", "time_path", "time_waypoints", "validated_path_plan"]

logger = logging.getLogger(__name__)

GRID_SPACING = 1e-3
"""Default spacing of the toppra grid along the path parameter, m."""
MIN_GRID = 100
MAX_GRID = 8000
MAX_REFINEMENTS = 3


def _as_waypoints(waypoints: Pose | Sequence[Pose]) -> Pose:
    if isinstance(waypoints, Pose):
        if not waypoints.is_batch:
            raise PlanningError("waypoints must be at least two poses")
        return waypoints
    items = list(waypoints)
    if len(items) < 2 or not all(isinstance(p, Pose) and not p.is_batch for p in items):
        raise PlanningError("waypoints must be a sequence of at least two single Poses")
    return Pose.stack(items)


def _explain(terms: GridTerms, limits: Limits) -> Infeasibility:
    """Which force constraint makes the toppra problem infeasible, where, and by how much."""
    s = terms.samples.s
    static = np.abs(terms.c)
    worst = np.unravel_index(int(np.argmax(static)), static.shape)
    if static[worst] >= limits.force:
        k, axis = int(worst[0]), int(worst[1])
        return Infeasibility(
            "force",
            float(s[k]),
            None,
            motor_axis(axis),
            float(static[worst]),
            limits.force,
            float(static.max()) * 1.001,
        )
    return Infeasibility("force", float(s[int(np.argmax(static.max(axis=1)))]), None, "", 0.0,
                         limits.force, None)  # fmt: skip


def time_path(
    robot: Robot,
    path: SE3Path,
    limits: Limits,
    *,
    start_speed: float = 0.0,
    end_speed: float = 0.0,
    grid_points: int | None = None,
) -> tuple[TimeLaw, GridTerms, dict[str, float]]:
    """Time-optimal time law along a path (toppra), without sampling or validation.

    Parameters
    ----------
    robot : Robot
    path : SE3Path
    limits : Limits
    start_speed, end_speed : float
        Path speed ``s_dot`` at the ends (>= 0), m/s of the path parameter ``s``
        (a length: metres of position plus the rotation scale times radians of
        rotation, :mod:`planner.plan.paths`); toppra's boundary velocities.
    grid_points : int, optional
        Number of grid intervals; by default one per 1 mm of path, 100 to 8000.

    Returns
    -------
    law : TimeLaw
    terms : GridTerms
        The constraint coefficients at the grid.
    stats : dict
        ``grid_points``, ``toppra_s`` (wall time of the solve), ``terms_s``.

    Raises
    ------
    InfeasiblePlanError
        With the binding constraint, where, and the smallest feasible limit;
        for a boundary speed above what the limits allow there (given the
        other end's speed), ``reason.boundary`` (``"start"`` or ``"end"``) and
        the largest feasible speed as ``reason.limit``.
    """
    for name, v in (("start_speed", start_speed), ("end_speed", end_speed)):
        if not (np.isfinite(v) and v >= 0):
            raise PlanningError(f"{name} must be a finite non-negative path speed, got {v}")
    n = grid_points or int(np.clip(np.ceil(path.length / GRID_SPACING), MIN_GRID, MAX_GRID))
    grid = np.linspace(0.0, path.length, n + 1)
    t0 = _time.perf_counter()
    terms = grid_terms(robot, path.evaluate(grid))
    x_max = speed_bounds(terms, limits)
    t1 = _time.perf_counter()
    # toppra is imported here, on the first path timed, not with the planner (forms).
    from planner.planning.toppra import forms

    constraints = [
        forms.SpeedBoundConstraint(x_max),
        forms.MotorForceConstraint(terms, limits, x_max),
    ]
    algo = forms.reachability(constraints, path.length, grid)
    _, sd, _, k_sets = algo.compute_parameterization(start_speed, end_speed, return_data=True)
    t2 = _time.perf_counter()
    if sd is None:
        grid_s = terms.samples.s
        static = _explain(terms, limits)
        if static.smallest_feasible is not None:  # the static load alone is over the limit
            raise InfeasiblePlanError(static)
        reason = boundary_infeasibility(algo, grid_s, x_max, start_speed, end_speed, k_sets)
        raise InfeasiblePlanError(reason or static)
    law = TimeLaw.from_profile(grid, sd)
    return law, terms, {"grid_points": n, "terms_s": t1 - t0, "toppra_s": t2 - t1}


def plan_path(
    robot: Robot,
    waypoints: Pose | Sequence[Pose],
    limits: Limits | None = None,
    *,
    start_speed: float = 0.0,
    end_speed: float = 0.0,
    rate_hz: float = 1000.0,
    grid_points: int | None = None,
    blend_radius: float | None = None,
) -> Plan:
    """The fastest motion along the path through ``waypoints`` within ``limits``.

    Parameters
    ----------
    robot : Robot
    waypoints : Pose (batch) or sequence of Pose
        At least two poses: the start, any intermediate poses, the goal. Two
        poses give a straight path (slerp in orientation), more a C2 spline.
    limits : Limits, optional
        Motor limits; ``Limits()`` (13 N, 1 m/s per axis) by default.
    start_speed, end_speed : float
        Path speed ``ds/dt`` at the ends (>= 0), m/s of the path parameter ``s``:
        a length, metres of position plus the platform radius times radians of
        rotation along a straight path (for a pure translation, the platform's
        speed); along a spline, its chordal parameter (the tangent
        ``dp/ds`` is not of unit length there). At rest by default. The plan
        starts exactly in that state: its first sample's twist is the path's
        tangent ``dp/ds, omega_s`` times ``start_speed``, its last
        the tangent times ``end_speed``.
    rate_hz : float
        Sample rate of the plan, Hz.
    grid_points : int, optional
        toppra grid size (see :func:`time_path`).
    blend_radius : float, optional
        With three or more waypoints: straight segments with the corners rounded
        within this distance (m) instead of a spline through the waypoints.

    Returns
    -------
    Plan
        Validated: ``plan.certificate`` holds the largest ratio of each limit.

    Raises
    ------
    UnreachablePoseError
        A waypoint is outside the work volume (``failed_indices`` are the
        waypoints' indices; each failure names the constraint and by how much).
    PathOutsideWorkVolumeError
        The path between reachable waypoints leaves the work volume (which
        constraint, where, by how much).
    InfeasiblePlanError
        No timing satisfies the limits (which constraint binds, where, and the
        smallest feasible limit where it can be computed). A boundary speed
        too fast to meet (a start that cannot be brought to the end speed
        within the limits, an end speed the limits cannot reach) names the
        largest feasible one: "start speed 0.9 m/s is above the largest feasible
        0.86 m/s at s = 0 m" (``reason.boundary``, ``reason.limit``).
    JerkNotLimitedError
        ``limits.jerk`` is set: this planner's accelerations step at its grid
        points, so it cannot hold a jerk limit.
    """
    limits = Limits() if limits is None else limits
    if not (np.isfinite(rate_hz) and rate_hz > 0):
        raise PlanningError(f"rate_hz must be positive, got {rate_hz}")
    timing = time_waypoints(
        robot,
        waypoints,
        limits,
        start_speed=start_speed,
        end_speed=end_speed,
        grid_points=grid_points,
        blend_radius=blend_radius,
    )
    return validated_path_plan(robot, limits, timing, rate_hz)


@dataclass(frozen=True, eq=False)
class PathTiming:
    """A path and toppra's first time law along it: a path plan before its samples and check.

    Attributes
    ----------
    path : SE3Path
    check : PathCheck
        The path against the work volume (it passed).
    motion : PathMotion
        The path under toppra's time law on the first grid, not validated.
    stats : dict
        :func:`time_path`'s statistics of that law.
    start_speed, end_speed : float
        The path speeds at the ends it was timed with, m/s of ``s``.
    start, goal : Pose
        The first and the last waypoint: the requested ends.
    started : float
        ``time.perf_counter()`` when the timing began (for ``planning_s``).
    """

    path: SE3Path
    check: PathCheck
    motion: PathMotion
    stats: dict[str, float]
    start_speed: float
    end_speed: float
    start: Pose
    goal: Pose
    started: float

    def end_twists(self) -> tuple[np.ndarray, np.ndarray]:
        """The twists the path speeds ask for at the ends: the path's tangent times each (6,)."""
        tangent = self.path.evaluate(np.array([0.0, self.path.length])).first
        return tangent[0] * self.start_speed, tangent[1] * self.end_speed


def time_waypoints(
    robot: Robot,
    waypoints: Pose | Sequence[Pose],
    limits: Limits,
    *,
    start_speed: float = 0.0,
    end_speed: float = 0.0,
    grid_points: int | None = None,
    blend_radius: float | None = None,
) -> PathTiming:
    """The path through ``waypoints``, checked, and its first toppra time law (no samples).

    The first half of :func:`plan_path` (same parameters and errors, except
    ``rate_hz``): what a caller needs that only wants the law (the optimal
    planner's initial guess), with :func:`validated_path_plan` for the plan.
    """
    refuse_jerk("plan_path", limits)
    started = _time.perf_counter()
    poses = _as_waypoints(waypoints)
    # A waypoint out of reach is named as such, not by where the path first
    # leaves the work volume on its way there (a fraction of a millimetre).
    try:
        robot.inverse_kinematics(poses)
    except UnreachablePoseError as exc:
        raise UnreachablePoseError(exc.failures, exc.batch_size, "waypoint") from None
    path = make_path(
        poses,
        rotation_scale=robot.params.platform_radius,
        blend_radius=blend_radius,
    )
    check = check_path(robot, path, limits)
    law, _, stats = time_path(
        robot, path, limits, start_speed=start_speed, end_speed=end_speed, grid_points=grid_points
    )
    motion = PathMotion(path, law)
    ends = poses[0], poses[len(poses) - 1]
    return PathTiming(path, check, motion, stats, start_speed, end_speed, *ends, started)


def validated_path_plan(
    robot: Robot, limits: Limits, timing: PathTiming, rate_hz: float = 1000.0
) -> Plan:
    """The validated path plan of a timing: the second half of :func:`plan_path`.

    The first law is sampled at ``rate_hz`` and validated (with the
    waypoints' first and last pose as the requested ends, and the twists of
    the path speeds there); where a limit is
    exceeded beyond its tolerance between grid points, the grid is refined
    and the limit tightened by the excess, at most :data:`MAX_REFINEMENTS`
    times. Raises as :func:`plan_path`.
    """
    path, law, stats = timing.path, timing.motion.law, timing.stats
    start_twist, end_twist = timing.end_twists()
    effective = limits  # tightened where the dense re-check finds a limit exceeded
    n = int(stats["grid_points"])
    last_error: PlanRejectedError | None = None
    for attempt in range(MAX_REFINEMENTS + 1):
        if attempt:
            law, _, stats = time_path(
                robot,
                path,
                effective,
                start_speed=timing.start_speed,
                end_speed=timing.end_speed,
                grid_points=n,
            )
        try:
            plan = certified_plan(
                robot,
                limits,
                "path",
                PathMotion(path, law),
                rate_hz,
                stats={
                    **stats,
                    "path_length": path.length,
                    "refinements": attempt,
                    "min_path_margin_m": timing.check.min_length_margin,
                },
                check_rate_hz=max(rate_hz, 1000.0),
                start=timing.start,
                goal=timing.goal,
                start_twist=start_twist,
                end_twist=end_twist,
            )
        except PlanRejectedError as exc:
            if not all(r.check in ("force", "velocity", "acceleration") for r in exc.rejections):
                raise
            last_error = exc
            # Between grid points a limit was exceeded beyond the tolerance:
            # refine the grid and tighten that limit by the excess.
            n = min(MAX_GRID * 4, 2 * int(stats["grid_points"]))
            changes = {
                r.check: getattr(effective, r.check) / max(r.ratio or 1.0, 1.0) * 0.999
                for r in exc.rejections
            }
            effective = dataclasses.replace(effective, **changes)
            logger.info("plan over a limit between grid points: %d points, %s", n, changes)
            continue
        return plan.with_stats(planning_s=_time.perf_counter() - timing.started)
    assert last_error is not None
    raise last_error
