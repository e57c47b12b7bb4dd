"""Jerk-limited path-free minimum-time motion: ``plan_time_optimal`` with ``limits.jerk``.

:func:`plan_jerk_limited` solves :mod:`planner.planning.optimal.jerk_problem`
(constant platform jerks per interval, accelerations continuous at the nodes,
the motor jerk bounded at every check point). It is started first from the
jerk-free optimal plan's motion (its node states, its constant accelerations
joined into continuous piecewise-linear ones), slowed down until it meets the
velocity, force and jerk limits with room; then, if that solve fails or is
rejected (or there is no jerk-free optimum, or there are via poses), from the
jerk-free path plan's geometric path timed by a septic smooth step
``s(t) = L sigma(t / T)`` (``sigma``'s first three derivatives vanish at both
ends, so the guess starts and ends at rest with zero acceleration), slowed
down in the same way.
The solution is integrated into a :class:`~planner.plan.jerk_law.JerkMotion`,
built into a plan and validated independently (the validator bounds the motor
jerk in continuous time and refuses any acceleration step).

There is no jerk-honouring plan to fall back on (``plan_path`` cannot hold a
jerk limit), so a failed solve or a rejected solution raises
:class:`~planner.planning.jerk.JerkLimitedPlanningError` with the reason:
never a plan that ignores the jerk limit.
"""

from __future__ import annotations

import dataclasses
import time as _time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.polynomial import Polynomial

from planner.errors import PlanRejectedError
from planner.model import so3
from planner.model.limits import Limits
from planner.model.pose import Pose
from planner.plan.control_law import ControlMotion
from planner.plan.jerk_law import JerkMotion
from planner.plan.path_law import PathMotion
from planner.plan.plan import Plan
from planner.plan.validate import certified_plan
from planner.planning.jerk import JerkLimitedPlanningError
from planner.planning.optimal.boundary import end_state_gap
from planner.planning.optimal.jerk_problem import (
    DYNAMIC_INTERIOR,
    JerkProblem,
    cached_jerk_problem,
)
from planner.planning.optimal.room import interior, jerk_force_room
from planner.planning.toppra.planner import plan_path
from planner.robot import Robot

__all__ = [
    "CPU_TIME_PER_INTERVAL",
    "GUESS_ROOM",
    "ROOM_ROUNDS",
    "SLOWER_GUESSES",
    "plan_jerk_limited",
]

ROOM_ROUNDS = 3
"""Re-solves with tighter force bounds where a solution's forces went over between the
check points (:func:`~planner.planning.optimal.room.jerk_force_room`)."""
GUESS_ROOM = 0.9
"""The smooth-step guess is slowed until every limit's ratio is at most this."""
SLOWER_GUESSES = (1.0, 1.3)
"""Durations of the guesses tried in turn, as multiples of the first (slower if one fails)."""
CPU_TIME_PER_INTERVAL = 1.5
"""IPOPT's default time budget per solve and interval, s (about 250 limited-memory
iterations of 0.1 s at 40 intervals were measured)."""
_GUESS_SAMPLES = 400  # points at which the guess's limits are measured
_MODEL_KEYS = ("t_wall_nlp_f", "t_wall_nlp_g", "t_wall_nlp_grad_f", "t_wall_nlp_jac_g",
               "t_wall_nlp_hess_l")  # fmt: skip
_SMOOTH_STEP = Polynomial([0, 0, 0, 0, 35, -84, 70, -20])  # sigma(u), septic


@dataclass(frozen=True, eq=False)
class _Guess:
    """An initial point: node states (18, n+1), scaled jerks (6, n), forces (6, points), T."""

    y: np.ndarray
    u: np.ndarray
    forces: np.ndarray
    duration: float


def _platform_states(path_plan: Plan, times: np.ndarray, duration: float) -> np.ndarray:
    """States (18, N) of the smooth step along the path plan's path, at ``times``."""
    law = path_plan.law
    if not isinstance(law, PathMotion):
        raise JerkLimitedPlanningError(
            "the jerk-free path plan carries no path to start from", reason="no path"
        )
    path = law.path
    u = np.clip(times / duration, 0.0, 1.0)
    length = path.length
    s = length * _SMOOTH_STEP(u)
    sd = length * _SMOOTH_STEP.deriv(1)(u) / duration
    sdd = length * _SMOOTH_STEP.deriv(2)(u) / duration**2
    d = path.evaluate(s)
    twist = d.first * sd[:, None]
    accel = d.first * sdd[:, None] + d.second * (sd**2)[:, None]
    r0 = path_plan.rotations[0]
    phi = so3.log(np.einsum("nij,kj->nik", d.pose.rotation, r0))
    jl_inv = np.linalg.inv(so3.left_jacobian(phi))
    dphi = np.einsum("nij,nj->ni", jl_inv, twist[:, 3:])
    _, rate_term = so3.angular_rates(phi, dphi, np.zeros_like(phi))  # (d/dt J_l) phi_dot
    ddphi = np.einsum("nij,nj->ni", jl_inv, accel[:, 3:] - rate_term)
    return np.concatenate([d.pose.position, phi, twist[:, :3], dphi, accel[:, :3], ddphi], axis=1).T


def _ratios(robot: Robot, limits: Limits, motion: JerkMotion) -> float:
    """The guess's largest ratio to a limit (velocity, force, jerk), measured at samples."""
    assert limits.jerk is not None
    t = np.linspace(0.0, motion.duration, _GUESS_SAMPLES)
    st = motion.state(t)
    _, vel, acc = robot.motor_state(st.pose, st.twist, st.accel)
    force = robot.inverse_dynamics(st.pose, st.twist, st.accel)
    jerk = np.diff(acc.reshape(len(t), 6), axis=0) / np.diff(t)[:, None]
    return float(
        max(
            np.abs(vel).max() / limits.velocity,
            np.abs(force).max() / limits.force,
            np.abs(jerk).max() / limits.jerk,
            np.abs(acc).max() / (limits.acceleration or np.inf),
        )
    )


def _guess_motion(path_plan: Plan, n: int, duration: float) -> JerkMotion:
    """The smooth step's nodes, and the jerks that carry its accelerations between them."""
    y = _platform_states(path_plan, np.linspace(0.0, duration, n + 1), duration)
    jerks = np.diff(y[12:18], axis=1) / (duration / n)
    return JerkMotion(np.linspace(0.0, duration, n + 1), y.T, jerks.T, path_plan.rotations[0])


def _free_motion(law: ControlMotion, n: int, duration: float) -> JerkMotion:
    """The jerk-free solution's motion slowed to ``duration``, on ``n`` equal jerk intervals.

    Node ``k`` takes the state of ``law`` at ``t_k / s`` (``s = duration /
    law.duration``), its rates divided by ``s``; its acceleration is the law's
    constant accelerations joined linearly between the intervals' middles (zero
    at both ends), divided by ``s^2``; the jerks carry those accelerations
    between the nodes. A guess: its positions need not follow its jerks exactly.
    """
    stretch = duration / law.duration
    t = np.linspace(0.0, duration, n + 1)
    tau = t / stretch
    seg = law.segment_of(tau)
    x = law.advance(law.nodes[seg], law.controls[seg], tau - law.knots[seg])
    middles = np.concatenate([[0.0], 0.5 * (law.knots[1:] + law.knots[:-1]), [law.duration]])
    controls = np.vstack([np.zeros(6), law.controls, np.zeros(6)])
    accel = np.stack([np.interp(tau, middles, controls[:, j]) for j in range(6)], axis=1)
    y = np.concatenate([x[:, :6], x[:, 6:12] / stretch, accel / stretch**2], axis=1)
    jerks = np.diff(y[:, 12:18], axis=0) / (duration / n)
    return JerkMotion(t, y, jerks, law.r0)


def _slowed(
    robot: Robot, limits: Limits, motion_of: Callable[[float], JerkMotion], duration: float
) -> float:
    """``duration``, slowed until ``motion_of(duration)`` keeps :data:`GUESS_ROOM`."""
    for _ in range(60):
        ratio = _ratios(robot, limits, motion_of(duration))
        if ratio <= GUESS_ROOM:
            return duration
        # Velocities scale as 1/T, forces nearly as 1/T^2, jerks as 1/T^3: a cautious step.
        duration *= min(1.5, max(1.02, (ratio / GUESS_ROOM) ** (1 / 3)))
    return duration


def _guess_duration(robot: Robot, limits: Limits, path_plan: Plan, n: int) -> float:
    """The path plan's duration, slowed until the smooth step keeps :data:`GUESS_ROOM`."""
    return _slowed(robot, limits, lambda d: _guess_motion(path_plan, n, d), path_plan.duration)


def _check_times(n: int, duration: float) -> tuple[np.ndarray, np.ndarray]:
    """Times of the force variables' points in the problem's order, and their intervals."""
    h = duration / n
    nodes = np.arange(n + 1)
    inner = np.arange(n)
    t = [nodes * h] + [(inner + frac) * h for frac in DYNAMIC_INTERIOR]
    seg = [np.minimum(nodes, n - 1)] + [inner] * len(DYNAMIC_INTERIOR)
    return np.concatenate(t), np.concatenate(seg)


def _guess_from(robot: Robot, limits: Limits, motion: JerkMotion) -> _Guess:
    """A motion on equal intervals as an initial point, with its forces at the check points."""
    assert limits.jerk is not None
    t, seg = _check_times(motion.segments, motion.duration)
    st = motion.state(t, segment=seg)
    forces = robot.inverse_dynamics(st.pose, st.twist, st.accel).reshape(-1, 6).T
    return _Guess(motion.nodes.T, motion.controls.T / limits.jerk, forces, motion.duration)


def _resampled(motion: JerkMotion, k: int) -> JerkMotion:
    """A motion's states at ``k + 1`` equal steps, and the jerks that join them."""
    t = np.linspace(0.0, motion.duration, k + 1)
    seg = motion.segment_of(t)
    y = JerkMotion.advance(motion.nodes[seg], motion.controls[seg], t - motion.knots[seg])
    jerks = np.diff(y[:, 12:18], axis=0) / (motion.duration / k)
    return JerkMotion(t, y, jerks, motion.r0)


def plan_jerk_limited(
    robot: Robot,
    start: Pose,
    goal: Pose,
    limits: Limits,
    via: Sequence[Pose] = (),
    *,
    intervals: int,
    rate_hz: float = 1000.0,
    max_cpu_time: float | None = None,
    refine_intervals: int | None = None,
    jerk_free_law: ControlMotion | None = None,
) -> Plan:
    """Minimum-time motion from rest to rest under force, velocity *and* jerk limits.

    Called by :func:`~planner.planning.optimal.planner.plan_time_optimal` when
    ``limits.jerk`` is set (its arguments checked there).

    Parameters
    ----------
    robot : Robot
    start, goal : Pose
        Single poses (at rest, zero acceleration).
    limits : Limits
        ``limits.jerk`` set: the largest motor jerk per axis, m/s^3.
    via : sequence of Pose
        Poses to pass through, in order (at free times).
    intervals : int
        Number of control intervals ``N``.
    rate_hz : float
        Sample rate of the plan, Hz.
    max_cpu_time : float, optional
        IPOPT's time budget per solve, s; by default
        :data:`CPU_TIME_PER_INTERVAL` times the intervals (at least 30 s).
    refine_intervals : int, optional
        Solve again on this many intervals from the solution; kept if it
        validates and is not slower (``stats["refined_from"]``), otherwise
        ``stats["refine_failure"]`` says why.
    jerk_free_law : ControlMotion, optional
        The jerk-free optimal plan's motion on ``intervals`` intervals between
        the same poses: the first guess (:func:`_free_motion`); ignored with
        via poses. Without it the smooth step is the only guess.

    Returns
    -------
    Plan
        ``method = "optimal"``, its motion a :class:`JerkMotion`, validated
        (the certificate carries the jerk ratio). ``stats`` holds the solver
        status, iterations, times and ``jerk_free_path_duration``.

    Raises
    ------
    JerkLimitedPlanningError
        IPOPT found no solution from any guess, or the validator rejected it:
        no plan honours the jerk limit (the reason says which).
    PathOutsideWorkVolumeError, InfeasiblePlanError
        From the jerk-free path plan that the guess follows.
    """
    assert limits.jerk is not None
    if max_cpu_time is None:
        max_cpu_time = max(30.0, CPU_TIME_PER_INTERVAL * max(intervals, refine_intervals or 0))
    started = _time.perf_counter()
    free = dataclasses.replace(limits, jerk=None)
    path_plan = plan_path(robot, [start, *via, goal], free, rate_hz=rate_hz)
    t_path = _time.perf_counter() - started
    r0 = start.rotation
    first_duration = _guess_duration(robot, limits, path_plan, intervals)
    start_state = np.concatenate([start.position, np.zeros(15)])
    goal_state = np.concatenate([goal.position, so3.log(goal.rotation @ r0.T), np.zeros(12)])
    law = path_plan.law
    assert isinstance(law, PathMotion)
    # A via point's node: where the smooth step passes its path parameter.
    grid = np.linspace(0.0, 1.0, 2001)
    via_fractions = [
        float(np.interp(s / law.path.length, _SMOOTH_STEP(grid), grid))
        for s in law.path.waypoint_s[1:-1]
    ]
    via_poses = [np.concatenate([v.position, so3.log(v.rotation @ r0.T)]) for v in via]
    totals = {"ipopt_s": 0.0, "model_s": 0.0}

    def solve(
        m: int, guess: _Guess, force_scale: np.ndarray | None = None
    ) -> tuple[JerkMotion | None, dict[str, Any], str | None]:
        problem: JerkProblem = cached_jerk_problem(robot.params, robot.mode, limits, m)
        via_nodes = [
            (int(np.clip(round(m * f), 1, m - 1)), pose)
            for f, pose in zip(via_fractions, via_poses, strict=True)
        ]
        bounds = problem.bounds(
            limits,
            start_state,
            goal_state,
            via_nodes,
            r0,
            path_plan.duration,
            4.0 * max(first_duration, guess.duration),
            force_scale,
        )
        solver = problem.solver((("max_cpu_time", float(max_cpu_time)),))
        t1 = _time.perf_counter()
        result = solver(
            x0=problem.join(guess.duration, guess.y, guess.u, guess.forces),
            lbx=bounds.lbx,
            ubx=bounds.ubx,
            lbg=bounds.lbg,
            ubg=bounds.ubg,
            p=bounds.p,
        )
        stats = solver.stats()
        totals["ipopt_s"] += _time.perf_counter() - t1
        totals["model_s"] += sum(float(stats.get(key, 0.0)) for key in _MODEL_KEYS)
        if not stats.get("success", False):
            return None, stats, f"IPOPT: {stats.get('return_status', 'unknown')}"
        duration, y, u, _ = problem.split(np.asarray(result["x"]).ravel())
        assert limits.jerk is not None
        # The law integrated from the start under the solver's jerks: the
        # state (accelerations included) is continuous at every node.
        motion = JerkMotion.integrate(y[:, 0], limits.jerk * u.T, duration, r0)
        stats = {**stats, "end_mismatch": float(np.abs(motion.nodes[-1] - y[:, -1]).max())}
        gap = end_state_gap(motion.nodes[-1], y[:, -1])
        if gap is not None:
            return None, stats, gap
        return motion, stats, None

    def accept(motion: JerkMotion, stats: dict[str, Any], m: int) -> tuple[Plan | None, str | None]:
        solver = {
            "solver_status": str(stats.get("return_status", "unknown")),
            "iterations": int(stats.get("iter_count", -1)),
            "end_mismatch": stats.get("end_mismatch"),
            **totals,
            "intervals": m,
            "jerk_free_path_duration": path_plan.duration,
            "path_planning_s": t_path,
        }
        try:
            plan = certified_plan(
                robot,
                limits,
                "optimal",
                motion,
                rate_hz,
                solver,
                check_rate_hz=max(rate_hz, 1e3),
                start=start,  # the ends requested: the poses, at rest
                goal=goal,
            )
        except PlanRejectedError as exc:
            return None, f"solution rejected by validation: {exc}"
        return plan, None

    def settle(motion: JerkMotion, stats: dict[str, Any], m: int) -> tuple[Plan | None, str | None]:
        """The validated plan of a solution, after tighter force re-solves if needed.

        Where the forces went over between the check points, at most
        :data:`ROOM_ROUNDS` re-solves with tighter force bounds there.
        """
        plan, failure = accept(motion, stats, m)
        scale = np.ones((6, cached_jerk_problem(robot.params, robot.mode, limits, m).points))
        rounds = 0
        while plan is None and rounds < ROOM_ROUNDS:
            tighter = jerk_force_room(robot, limits, interior(motion), scale)
            if tighter is None:
                break  # rejected for something tighter forces cannot help
            scale, rounds = tighter, rounds + 1
            again, again_stats, again_failure = solve(m, _guess_from(robot, limits, motion), scale)
            if again is None:
                failure = f"{failure}; then {again_failure}"
                break
            motion = again
            plan, failure = accept(motion, again_stats, m)
        totals["room_rounds"] = totals.get("room_rounds", 0) + rounds
        if plan is None and rounds:
            failure = (
                f"{failure} (after {rounds} re-solve(s) with tighter force bounds where the "
                "motion went over between check points)"
            )
        return (plan.with_stats(room_rounds=rounds) if plan is not None else None), failure

    # The guesses in turn: the jerk-free optimum's motion (without via poses: its
    # via nodes are not the smooth step's), then the smooth step, slower if it fails.
    guesses: list[tuple[str, JerkMotion]] = []
    if jerk_free_law is not None and not via:
        law = jerk_free_law  # narrowed for the closure
        duration = _slowed(robot, limits, lambda d: _free_motion(law, intervals, d), law.duration)
        guesses.append(("jerk-free optimum", _free_motion(law, intervals, duration)))
    guesses += [
        ("smooth step", _guess_motion(path_plan, intervals, first_duration * factor))
        for factor in SLOWER_GUESSES
    ]
    failures = []
    plan = None
    for label, start_motion in guesses:
        guess = _guess_from(robot, limits, start_motion)
        motion, stats, failure = solve(intervals, guess)
        if motion is not None:
            plan, failure = settle(motion, stats, intervals)
        if plan is not None:
            plan = plan.with_stats(guess=label)
            break
        failures.append(f"from the {label} of {guess.duration:.4g} s: {failure}")
    if plan is None:
        raise JerkLimitedPlanningError(
            f"limits.jerk: no plan holds the jerk limit {limits.jerk:g} m/s^3 "
            f"({'; '.join(failures)}); there is no jerk-limited path plan to fall back on",
            reason="; ".join(failures),
            jerk=limits.jerk,
        )
    if refine_intervals:
        assert isinstance(plan.law, JerkMotion)
        k = refine_intervals
        motion, stats, failure = solve(k, _guess_from(robot, limits, _resampled(plan.law, k)))
        better = None
        if motion is not None:
            better, failure = accept(motion, stats, k)
        if better is not None and better.duration > plan.duration * (1 + 1e-9):
            better, failure = None, "refined plan is not faster"
        if better is None:
            plan = plan.with_stats(refine_failure=failure, **totals)
        else:
            plan = better.with_stats(refined_from=intervals)
    return plan.with_stats(planning_s=_time.perf_counter() - started)
