"""Path-free minimum-time motion by direct optimal control (CasADi Opti + IPOPT).

The problem (its variables and constraints) is built in
:mod:`planner.planning.optimal.problem`. The start and the goal are at rest,
or move with given twists (:mod:`planner.planning.optimal.boundary`): the first
and the last node's velocities are fixed to them.
The problem is initialized from toppra's time law along the straight (or
via-point) path (:func:`planner.planning.toppra.planner.time_waypoints`, the
first half of ``plan_path``: no samples, no validation):
first on ``N // 5`` intervals (from the law slowed down by 1 %, inside the
force limits), then on ``N`` from that solution and its multipliers, resampled
(IPOPT warm start). If that fails in IPOPT or in the validation, the ``N``
interval problem is solved from the law directly. The solution is sampled,
built into a :class:`~planner.plan.plan.Plan` and validated independently; if IPOPT
fails, the validation rejects the solution, or it is not faster, the validated
path plan (:func:`~planner.planning.toppra.planner.validated_path_plan`, built
only then) is returned with ``method = "path (optimal failed)"`` and the reason in
``stats``: never a silently infeasible result. "Not faster" is against the
law's duration and, when the solution is slower than the law, against the
validated path plan's (the law itself, or a refinement of it, docs/planning.md).
Between moving boundary states there is no path plan to return (it starts and
ends at rest):
:class:`~planner.errors.BoundaryStateUnmetError` instead.
"""

from __future__ import annotations

import dataclasses
import functools
import logging
import time as _time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from planner.errors import (
    BoundaryStateUnmetError,
    PlanningError,
    PlanRejectedError,
    PlanTooLongError,
)
from planner.model import so3
from planner.model.limits import Limits
from planner.model.pose import Pose
from planner.plan.build import stored_states
from planner.plan.control_law import ControlMotion
from planner.plan.motion import Motion
from planner.plan.plan import Plan
from planner.plan.sampling import MAX_PLAN_DURATION_S
from planner.plan.validate import certified_plan
from planner.planning.jerk import JerkLimitedPlanningError
from planner.planning.optimal.boundary import (
    boundary_state,
    check_boundary_twist,
    end_state_gap,
    largest_motor_speed,
    twist_or_rest,
)
from planner.planning.optimal.jerk_planner import plan_jerk_limited
from planner.planning.optimal.problem import Problem, cached_problem
from planner.planning.optimal.room import force_room, interior, velocity_room, work_volume_room
from planner.planning.toppra.planner import time_waypoints, validated_path_plan
from planner.robot import Robot

__all__ = ["DEFAULT_INTERVALS", "plan_time_optimal"]

logger = logging.getLogger(__name__)

DEFAULT_INTERVALS = 40
# The problem is first solved on intervals // COARSE_DIVISOR intervals (from the
# path plan slowed down by COARSE_STRETCH, so that it starts inside the force
# limits), and that solution with its multipliers starts the fine problem.
COARSE_DIVISOR = 5
COARSE_STRETCH = 1.01
_MODEL_KEYS = ("t_wall_nlp_f", "t_wall_nlp_g", "t_wall_nlp_grad_f", "t_wall_nlp_jac_g",
               "t_wall_nlp_hess_l")  # fmt: skip
CPU_TIME_PER_INTERVAL = 0.25
"""IPOPT's default time budget per solve and interval, s (the work grows with the size)."""
ROOM_ROUNDS = 3
"""Re-solves with tighter force, velocity or work-volume bounds where the motion went over
between nodes (:mod:`planner.planning.optimal.room`)."""
# IPOPT options of the fine problem, started close to its solution. The start is
# pushed 1e-3 (relative) off the bounds: at 1e-5 the iterates stayed against them for
# tens of short steps (alpha_pr 1e-3..1e-1). On the three benchmark moves, the
# suite's translation and 8 seeded random moves, 1e-3 took 19 % fewer fine iterations
# (511 -> 412) to the same durations (1e-7); 1e-2 took more (docs/planning.md).
_WARM_START = (
    ("warm_start_bound_push", 1e-3),
    ("warm_start_init_point", "yes"),
    ("warm_start_mult_bound_push", 1e-3),
)


@dataclass(frozen=True, eq=False)
class _Solution:
    """What IPOPT found: nodes (12, n+1), controls (6, n), forces (12, n+1), duration (s).

    ``duals`` are ``(lam_g, lam_x)`` in the layout of ``problem``.
    """

    x: np.ndarray
    u: np.ndarray
    forces: np.ndarray | None
    duration: float
    duals: tuple[np.ndarray, np.ndarray]
    problem: Problem


@dataclass(frozen=True, eq=False)
class _Guess:
    """An initial guess: nodes (12, n+1), controls (6, n), forces (12, n+1), duration."""

    x: np.ndarray
    u: np.ndarray
    forces: np.ndarray | None
    duration: float
    duals: tuple[np.ndarray, np.ndarray] | None = None


def _node_forces(robot: Robot, x: np.ndarray, u: np.ndarray, r0: np.ndarray) -> np.ndarray:
    """Motor forces (12, n+1) at the nodes under the incoming and the outgoing ``u``."""
    phi, dphi = x[3:6].T, x[9:12].T
    pose = Pose(x[0:3].T, so3.exp(phi) @ r0)
    forces = []
    for uu in (np.hstack([u[:, :1], u]), np.hstack([u, u[:, -1:]])):
        omega, alpha = so3.angular_rates(phi, dphi, uu[3:6].T)
        twist = np.concatenate([x[6:9].T, omega], axis=1)
        accel = np.concatenate([uu[0:3].T, alpha], axis=1)
        forces.append(robot.inverse_dynamics(pose, twist, accel).reshape(-1, 6).T)
    return np.concatenate(forces, axis=0)


def _initial_guess(robot: Robot, path: Motion, n: int, stretch: float | None = None) -> _Guess:
    """The path's time law (a motion at rest at both ends) at ``n + 1`` uniform times.

    Without ``stretch``, its own forces at the nodes. With it, the law slowed
    down by that factor and the forces under the interval accelerations.
    """
    t = np.linspace(0.0, path.duration, n + 1)
    smp = path.state(t)
    r0 = smp.pose.rotation[0]
    phi = so3.log(np.einsum("nij,kj->nik", smp.pose.rotation, r0))
    dphi = np.einsum("nij,nj->ni", np.linalg.inv(so3.left_jacobian(phi)), smp.twist[:, 3:])
    s = 1.0 if stretch is None else stretch
    duration = path.duration * s
    x = np.concatenate([smp.pose.position, phi, smp.twist[:, :3] / s, dphi / s], axis=1).T
    u = np.diff(x[6:12], axis=1) / (duration / n)
    if stretch is None:
        f = robot.inverse_dynamics(smp.pose, smp.twist, smp.accel).reshape(n + 1, 6).T
        return _Guess(x, u, np.concatenate([f, f], axis=0), duration)
    return _Guess(x, u, _node_forces(robot, x, u, r0), duration)


def _states_at(x: np.ndarray, u: np.ndarray, duration: float, times: np.ndarray) -> np.ndarray:
    """States (12, m) of the motion with constant ``u`` per interval at ``times``."""
    n = u.shape[1]
    nodes = np.arange(n + 1) * (duration / n)
    k = np.clip(np.searchsorted(nodes, times, side="right") - 1, 0, n - 1)
    tau = times - nodes[k]
    xs, us = x[:, k], u[:, k]
    return np.concatenate(
        [xs[0:6] + xs[6:12] * tau + 0.5 * us * tau**2, xs[6:12] + us * tau], axis=0
    )


def _resampled_rows(lam: np.ndarray, m: int, n: int) -> np.ndarray:
    """Multipliers (rows, m+1) at nodes or (rows, m) on intervals, resampled to ``n``.

    Node multipliers are scaled by ``m / n`` (each of ``n`` nodes stands for a
    shorter stretch of the motion than each of ``m``).
    """
    if lam.shape[1] == m + 1:
        tc, tf, scale = np.linspace(0, 1, m + 1), np.linspace(0, 1, n + 1), m / n
    else:
        tc, tf, scale = (np.arange(m) + 0.5) / m, (np.arange(n) + 0.5) / n, 1.0
    return np.array([np.interp(tf, tc, row) * scale for row in lam]).reshape(len(lam), -1)


def _resampled_duals(
    coarse: Problem, fine: Problem, lam_g: np.ndarray, lam_x: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """``(lam_g, lam_x)`` of ``coarse`` as a guess in the layout of ``fine``."""
    m, n = coarse.n, fine.n
    ends = np.cumsum([r * c for r, c in coarse.block_shapes])
    parts = np.split(lam_g, ends[:-1])
    g = [
        _resampled_rows(part.reshape(c, r).T, m, n).T.ravel()
        for part, (r, c) in zip(parts, coarse.block_shapes, strict=True)
    ]
    t, x, u, f = coarse.split(lam_x)
    lam_x_fine = fine.join(
        t,
        _resampled_rows(x, m, n),
        _resampled_rows(u, m, n),
        None if f is None else _resampled_rows(f, m, n),
    )
    return np.concatenate(g), lam_x_fine


def _resampled_guess(
    robot: Robot, limits: Limits, coarse: _Solution, r0: np.ndarray, n: int
) -> _Guess:
    """A solution on a coarser grid as the guess on ``n`` intervals (exact if they divide)."""
    x, u, duration = coarse.x, coarse.u, coarse.duration
    xf = _states_at(x, u, duration, np.linspace(0.0, duration, n + 1))
    xf[:, 0], xf[:, -1] = x[:, 0], x[:, -1]
    uf = np.diff(xf[6:12], axis=1) / (duration / n)
    fine = cached_problem(robot.params, robot.mode, limits, n)
    lam = _resampled_duals(coarse.problem, fine, *coarse.duals)
    forces = None if fine.condensed else _node_forces(robot, xf, uf, r0)
    return _Guess(xf, uf, forces, duration, lam)


def plan_time_optimal(
    robot: Robot,
    start: Pose,
    goal: Pose,
    limits: Limits | None = None,
    via: Sequence[Pose] = (),
    *,
    intervals: int = DEFAULT_INTERVALS,
    rate_hz: float = 1000.0,
    max_cpu_time: float | None = None,
    refine_intervals: int | None = None,
    start_twist: np.ndarray | None = None,
    end_twist: np.ndarray | None = None,
) -> Plan:
    """Minimum-time motion from ``start`` to ``goal``, not bound to a path.

    Parameters
    ----------
    robot : Robot
    start, goal : Pose
        Single poses.
    limits : Limits, optional
        ``Limits()`` by default.
    via : sequence of Pose
        Poses the motion must pass through, in order (at free times).
    intervals : int
        Number of control intervals ``N``.
    rate_hz : float
        Sample rate of the plan, Hz.
    max_cpu_time : float, optional
        IPOPT's time budget per solve, s; by default
        :data:`CPU_TIME_PER_INTERVAL` times ``intervals`` (at least 10 s), or
        with a jerk limit that of
        :func:`~planner.planning.optimal.jerk_planner.plan_jerk_limited`.
    refine_intervals : int, optional
        After the solve on ``intervals``, solve again on this many, started
        from that solution: the duration converges as the grid refines
        (piecewise-constant accelerations lose about ``0.25 / N`` of the
        duration), so ``intervals=40, refine_intervals=120`` comes within
        0.1 % of a 200-interval solve. The refined plan is kept only if it
        validates and is not slower (``stats["refined_from"]``); otherwise
        ``stats["refine_failure"]`` says why.
    start_twist, end_twist : ndarray, shape (6,), optional
        The platform's twist ``(v, omega)`` at ``start`` and at ``goal``: the
        velocity of K* (m/s) and the angular velocity of K (rad/s), both in N.
        At rest by default. The plan starts exactly in that state (its first
        sample's twist is ``start_twist``, by the exact integration of the
        law) and ends in the other. Each is checked first against the limits
        that hold at one state (motor velocities, platform speeds).

    Returns
    -------
    Plan
        ``method`` is ``"optimal"``, or ``"path (optimal failed)"`` with
        ``stats["optimal_failure"]`` saying why (only between states at
        rest). ``stats`` holds the solver status, iterations and times
        (``ipopt_s``, ``model_s``), how the model was evaluated (``model``:
        ``"compiled C"`` or ``"SX"``, :mod:`planner.planning.optimal.compiled`),
        and ``start_twist`` / ``end_twist`` when one is moving.

    Raises
    ------
    PathOutsideWorkVolumeError, InfeasiblePlanError
        From the initializing path plan: without a feasible path plan there
        is nothing to start from. Also a boundary twist that breaks a limit
        (``reason.boundary`` ``"start"`` or ``"end"``, ``reason.constraint``
        the limit, ``reason.required`` and ``reason.limit``).
    BoundaryStateUnmetError
        A boundary is moving and the solve gave no valid plan (``failure``).
    JerkLimitedPlanningError
        ``limits.jerk`` is set and no plan holds it
        (:func:`~planner.planning.optimal.jerk_planner.plan_jerk_limited`,
        which plans every call with a jerk limit: constant jerks per interval,
        and no fallback to the path plan, which cannot hold a jerk limit).
        A jerk limit with a moving boundary is refused with it too
        (``reason`` ``"moving boundary"``).
    """
    limits = Limits() if limits is None else limits
    if start.is_batch or goal.is_batch:
        raise PlanningError("start and goal must be single poses")
    if intervals < 4:
        raise PlanningError(f"intervals must be at least 4, got {intervals}")
    if refine_intervals is not None and refine_intervals <= intervals:
        raise PlanningError(
            f"refine_intervals must exceed intervals ({intervals}), got {refine_intervals}"
        )
    twist0 = twist_or_rest(start_twist, "start_twist")
    twist1 = twist_or_rest(end_twist, "end_twist")
    moving = bool(np.any(twist0) or np.any(twist1))
    distance = float(np.linalg.norm(goal.position - start.position))
    check_boundary_twist(robot, start, twist0, limits, "start", 0.0)
    check_boundary_twist(robot, goal, twist1, limits, "end", distance)
    if limits.jerk is not None:
        if moving:
            raise JerkLimitedPlanningError(
                "limits.jerk: plan_time_optimal holds a jerk limit only between states at "
                f"rest; start_twist has norm {np.linalg.norm(twist0):.4g} and end_twist "
                f"{np.linalg.norm(twist1):.4g} (plan without limits.jerk, or from rest)",
                reason="moving boundary",
                jerk=limits.jerk,
            )
        # The jerk-free optimum is the jerk-limited solve's first guess (without
        # via poses: the smooth step places those at its own node times).
        t_free = _time.perf_counter()
        free = (
            None
            if via
            else plan_time_optimal(
                robot,
                start,
                goal,
                dataclasses.replace(limits, jerk=None),
                intervals=intervals,
                rate_hz=rate_hz,
                max_cpu_time=max_cpu_time,
            )
        )
        free_s = _time.perf_counter() - t_free
        # A fallback (the path plan) carries a path law: no jerk-free optimum to start from.
        free_law = free.law if free is not None and isinstance(free.law, ControlMotion) else None
        jerk_plan = plan_jerk_limited(
            robot,
            start,
            goal,
            limits,
            via,
            intervals=intervals,
            rate_hz=rate_hz,
            max_cpu_time=max_cpu_time,
            refine_intervals=refine_intervals,
            jerk_free_law=free_law,
        )
        return jerk_plan.with_stats(jerk_free_optimal_s=free_s)
    if max_cpu_time is None:
        max_cpu_time = max(10.0, CPU_TIME_PER_INTERVAL * max(intervals, refine_intervals or 0))
    started = _time.perf_counter()
    # The path law starts the solve; the validated path plan is built only
    # when it is needed (the fallback, or a solution slower than the law).
    timing = time_waypoints(robot, [start, *via, goal], limits)
    path_law, path_duration = timing.motion, timing.motion.duration
    if path_duration > 2 * MAX_PLAN_DURATION_S:  # no solve: its optimum is at most a few % faster
        raise PlanTooLongError(path_duration, MAX_PLAN_DURATION_S, rate_hz)
    t_path = _time.perf_counter() - started

    @functools.cache
    def path_plan() -> Plan:
        """The validated path plan of ``timing`` (built once)."""
        return validated_path_plan(robot, limits, timing, rate_hz)

    r0 = start.rotation
    n = intervals
    # Each via pose's time along the path law: that of its nearest stored sample.
    via_times: list[float] = []
    if via:
        times, states = stored_states(path_law, rate_hz)
        for v in via:
            k = int(np.argmin(np.linalg.norm(states.pose.position - v.position, axis=1)))
            via_times.append(float(times[k]) / path_duration)

    start_state = boundary_state(start, twist0, r0)
    goal_state = boundary_state(goal, twist1, r0)
    # The path plan (at rest) times the cost and bounds T to [0.05, 2] t_ref;
    # a moving start may need to turn round first, or be much faster.
    t_ref = path_duration * (2.0 if moving else 1.0)
    end_speeds = (
        largest_motor_speed(robot, start, twist0),
        largest_motor_speed(robot, goal, twist1),
    )
    boundary_stats: dict[str, Any] = (
        {"start_twist": twist0.tolist(), "end_twist": twist1.tolist()} if moving else {}
    )
    via_poses = [np.concatenate([v.position, so3.log(v.rotation @ r0.T)]) for v in via]
    totals = {"ipopt_s": 0.0, "model_s": 0.0}  # over every solve
    evaluators: set[str] = set()  # "compiled C" or "SX" per problem solved

    def solve(
        m: int,
        guess: _Guess,
        warm: tuple[tuple[str, object], ...] = (),
        force_scale: np.ndarray | None = None,
        smooth_room: np.ndarray | None = None,
        velocity_scale: np.ndarray | None = None,
    ) -> tuple[_Solution | None, dict[str, Any], str | None]:
        """IPOPT on ``m`` intervals from ``guess``: the solution or None, stats, failure."""
        problem = cached_problem(robot.params, robot.mode, limits, m)
        evaluators.add("compiled C" if problem.compiled else "SX")
        via_nodes = [
            (int(np.clip(round(m * via_times[j]), 1, m - 1)), pose)
            for j, pose in enumerate(via_poses)
        ]
        bounds = problem.bounds(
            limits,
            start_state,
            goal_state,
            via_nodes,
            r0,
            t_ref,
            force_scale,
            smooth_room,
            velocity_scale,
        )
        if moving:
            bounds = problem.with_end_velocities(bounds, *end_speeds)
        x0 = guess.x.copy()
        x0[:, 0], x0[:, -1] = start_state, goal_state  # the guess at rest, the ends moving
        args: dict[str, Any] = {
            "x0": problem.join(guess.duration, x0, guess.u, guess.forces),
            "lbx": bounds.lbx,
            "ubx": bounds.ubx,
            "lbg": bounds.lbg,
            "ubg": bounds.ubg,
            "p": bounds.p,
        }
        if guess.duals is not None:
            args["lam_g0"], args["lam_x0"] = guess.duals
        solver = problem.solver((("max_cpu_time", float(max_cpu_time)), *warm))
        t1 = _time.perf_counter()
        result = solver(**args)
        stats = solver.stats()
        totals["ipopt_s"] += _time.perf_counter() - t1
        totals["model_s"] += sum(float(stats.get(key, 0.0)) for key in _MODEL_KEYS)
        if not stats.get("success", False):
            return None, stats, f"IPOPT: {stats.get('return_status', 'unknown')}"
        duration, x, u, f = problem.split(np.asarray(result["x"]).ravel())
        duals = (np.asarray(result["lam_g"]).ravel(), np.asarray(result["lam_x"]).ravel())
        return _Solution(x, u, f, duration, duals, problem), stats, None

    def solver_stats(stats: dict[str, Any], **extra: object) -> dict[str, Any]:
        return {
            "solver_status": str(stats.get("return_status", "unknown")),
            "iterations": int(stats.get("iter_count", -1)),
            **totals,
            "model": " + ".join(sorted(evaluators)),
            "intervals": n,
            "path_duration": path_duration,
            "path_planning_s": t_path,
            **boundary_stats,
            **extra,
        }

    def motion_of(solution: _Solution) -> ControlMotion:
        # The law integrated from the start under the solver's controls:
        # continuous at every node by construction.
        return ControlMotion.integrate(solution.x[:, 0], solution.u.T, solution.duration, r0)

    def accept(solution: _Solution, solver: dict[str, Any]) -> tuple[Plan | None, str | None]:
        """The validated plan of a solution, or why there is none."""
        try:
            motion = motion_of(solution)
            end = motion.nodes[-1] - solution.x[:, -1]
            solver = {**solver, "end_mismatch": float(np.abs(end).max())}
            gap = end_state_gap(motion.nodes[-1], solution.x[:, -1])
            if gap is not None:
                return None, gap
            plan = certified_plan(
                robot,
                limits,
                "optimal",
                motion,
                rate_hz,
                solver,
                check_rate_hz=max(rate_hz, 1e3),
                start=start,
                goal=goal,
                start_twist=twist0,
                end_twist=twist1,
            )
        except PlanRejectedError as exc:
            return None, f"solution rejected by validation: {exc}"
        except Exception as exc:  # any failure of the solution falls back, loudly
            return None, f"solution unusable: {type(exc).__name__}: {exc}"
        if not moving and plan.duration > path_duration * (1 + 1e-9):
            # Slower than the path law: against the validated path plan (the
            # law itself, or its refinement where the law went over a limit).
            reference = path_plan().duration
            if plan.duration > reference * (1 + 1e-9):
                return None, (
                    f"optimal duration {plan.duration:.6g} s is not below the path plan's "
                    f"{reference:.6g} s"
                )
        return plan, None

    def settle(
        solution: _Solution, stats: dict[str, Any]
    ) -> tuple[Plan | None, _Solution, dict[str, Any], str | None]:
        """Accept a solution; where it went over between nodes, re-solve with room there.

        Over a force or a motor-velocity bound, or out of the work volume,
        inside an interval: the bounds of those rows at the interval's ends
        (and a velocity's inside it) are tightened by the excess and IPOPT
        re-solves warm, at most :data:`ROOM_ROUNDS` times.
        """
        m = solution.u.shape[1]
        problem = solution.problem
        scale = np.ones((12, m + 1))
        room = np.zeros((2, problem.n_smooth, m + 1))
        velocity = np.ones((6, m))
        tightened: list[str] = []  # what each round tightened
        room_iterations = 0
        fine_iterations = int(stats.get("iter_count", 0))  # before any room re-solve
        while True:
            room_stats = {
                "fine_iterations": fine_iterations,
                "room_rounds": len(tightened),
                "room_tightened": list(tightened),
                "room_iterations": room_iterations,
            }
            solver = solver_stats(stats, **{**extra, **room_stats, "intervals": m})
            plan, failure = accept(solution, solver)
            if plan is not None:
                return plan, solution, stats, None
            extra.update(room_stats)
            if tightened:
                failure = (
                    f"{failure} (after {len(tightened)} re-solve(s) with tighter bounds where "
                    f"the motion went over between nodes: {', '.join(tightened)})"
                )
            if len(tightened) == ROOM_ROUNDS:
                return None, solution, stats, failure
            inside = interior(motion_of(solution))
            tighter_forces = force_room(robot, limits, inside, scale)
            tighter_room = work_volume_room(robot, limits, inside, room)
            tighter_velocity = velocity_room(robot, limits, inside, velocity)
            if tighter_forces is None and tighter_room is None and tighter_velocity is None:
                return None, solution, stats, failure
            kinds = []
            if tighter_forces is not None:
                scale = tighter_forces
                kinds.append("force")
            if tighter_velocity is not None:
                velocity = tighter_velocity
                kinds.append("velocity")
            if tighter_room is not None:
                room = tighter_room
                kinds.append("work volume")
            tightened.append(" + ".join(kinds))
            guess = _Guess(
                solution.x, solution.u, solution.forces, solution.duration, solution.duals
            )
            again, stats, failure = solve(m, guess, _WARM_START, scale, room, velocity)
            room_iterations += int(stats.get("iter_count", 0))
            if again is None:
                extra.update(
                    fine_iterations=fine_iterations,
                    room_rounds=len(tightened),
                    room_tightened=list(tightened),
                    room_iterations=room_iterations,
                )
                return None, solution, stats, f"{failure} (room re-solve {len(tightened)})"
            solution = again

    def refined(plan: Plan, solution: _Solution, k: int) -> Plan:
        """The plan re-solved on ``k`` intervals from ``solution``, if valid and faster."""
        fine, stats, failure = solve(
            k, _resampled_guess(robot, limits, solution, r0, k), _WARM_START
        )
        better = None
        if fine is not None:
            better, _, stats, failure = settle(fine, stats)
        if better is not None and better.duration > plan.duration * (1 + 1e-9):
            better, failure = None, "refined plan is not faster"
        if better is None:
            return plan.with_stats(refine_failure=failure, **totals)
        return better.with_stats(refined_from=n)

    plan = None
    extra: dict[str, Any] = {}
    m = max(4, n // COARSE_DIVISOR)
    if 2 * m <= n:
        # Coarse to fine. If that fails (IPOPT or validation), the fine problem
        # from the path plan as before.
        solution, stats, failure = solve(m, _initial_guess(robot, path_law, m, COARSE_STRETCH))
        extra["coarse_iterations"] = int(stats.get("iter_count", 0))
        if solution is not None:
            guess = _resampled_guess(robot, limits, solution, r0, n)
            solution, stats, failure = solve(n, guess, _WARM_START)
        if solution is not None:
            plan, solution, stats, failure = settle(solution, stats)
        if plan is None:
            extra["coarse_to_fine_failure"] = failure
    if plan is None:
        solution, stats, failure = solve(n, _initial_guess(robot, path_law, n))
        if solution is not None:
            plan, solution, stats, failure = settle(solution, stats)
    if plan is not None and solution is not None and refine_intervals:
        plan = refined(plan, solution, refine_intervals)
    total = _time.perf_counter() - started
    if plan is None and moving:
        raise BoundaryStateUnmetError(str(failure), tuple(twist0), tuple(twist1))
    if plan is None:
        logger.warning("optimal planning failed (%s); returning the path plan", failure)
        fallback = dataclasses.replace(path_plan(), method="path (optimal failed)")
        solver = solver_stats(stats, **extra)
        total = _time.perf_counter() - started  # the path plan's build included
        return fallback.with_stats(**solver, optimal_failure=failure, planning_s=total)
    return plan.with_stats(planning_s=total)
