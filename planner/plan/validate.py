"""Independent re-check of a plan in continuous time: ``validate(plan, robot, limits)``.

The validator trusts nothing the planner computed beyond the motion itself
(the planner's law, or Hermite interpolation of the samples of a plan that
carries none). It

1. refuses non-finite values, time that does not start at 0 or decreases, two
   samples at one time that is not a knot, samples that do not end with the
   motion, and a plan made for other robot parameters (naming each parameter
   and both values);
2. checks that the motion is continuous at every knot (pose and twist from
   both sides agree), that every stored column equals the motion (times,
   poses, twists, accelerations) and the robot model of it (motor positions,
   velocities, accelerations and forces), at the stored side of each knot;
3. bounds, in continuous time, the largest ratio of every limit: the motor
   forces, velocities, and, when limited, accelerations and jerks, and the
   platform speeds, at both sides of every knot and inside every segment by
   :func:`planner.plan.peaks.search_peaks` (sub-sampling sized from each
   segment's own second differences, so that no peak between the checked
   points can exceed the reported bound by more than 1e-5 of the limit);
4. checks the work volume and the singularity margin at every checked point
   (at least ``rate_hz``, both sides of every knot, three per segment, more
   around the peaks);
5. given the request's ends (``start``, ``goal``, ``start_twist``,
   ``end_twist``), checks that the motion starts and ends there: position,
   orientation and twist within :data:`END_TOLERANCES` (rest where no twist
   is given for a requested pose).

Tolerances (:data:`TOLERANCES`): every limit may be exceeded by 0.1 % (the
planners' discretization); everything else is exact up to rounding.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from typing import Any

import numpy as np

from planner.errors import PlanRejectedError, Rejection
from planner.kinematics.inverse import violations_of
from planner.kinematics.margins import (
    ANGLE_ROWS,
    LENGTH_ROWS,
    apply_limit_margins,
    first_outside,
)
from planner.model.jsonable import jsonable
from planner.model.labels import motor_axis
from planner.model.limits import Limits
from planner.model.pose import Pose
from planner.plan.build import package_versions, stored_grid
from planner.plan.instants import Instants, instants, motor_state_once, rows
from planner.plan.motion import Motion, MotionState
from planner.plan.peaks import Evaluate, PeakSearch, search_peaks
from planner.plan.plan import PLAN_ARRAYS, Certificate, EndGap, LimitRatio, Plan
from planner.plan.sampling import knot_sides, uniform_times
from planner.robot import Robot

__all__ = ["END_TOLERANCES", "PEAK_RESOLUTION", "TOLERANCES", "certified_plan", "validate"]

TOLERANCES: dict[str, float] = {
    "force": 0.001,
    "velocity": 0.001,
    "acceleration": 0.001,
    "jerk": 0.001,
    "platform_speed": 0.001,
    "platform_angular_speed": 0.001,
}
"""How far above its limit each ratio may go before a plan is rejected (0.001 = 0.1 %)."""
END_TOLERANCES: dict[str, float] = {
    "position": 1e-5,
    "rotation": 1e-5,
    "velocity": 1e-5,
    "angular_velocity": 1e-5,
}
"""How far a plan's ends may be from the requested ones: position (m), rotation (rad),
velocity (m/s), angular velocity (rad/s), each as the norm of the difference. Ten times
the optimal planners' per-component end tolerance
(:data:`planner.planning.optimal.boundary.END_TOLERANCE`, 1e-6), and ten times below
0.1 mm and 1 mrad."""
PEAK_RESOLUTION = 1e-5
"""The bound of a limit's ratio is at most this far above the largest value checked."""
_CONSISTENCY = 1e-6  # relative tolerance of stored motor values against the model
_MOTION_MATCH = 1e-9  # relative tolerance of stored platform states against the motion
_CONTINUITY = 1e-9  # pose and twist jumps allowed at a knot (m, rad, m/s, rad/s; relative)
_STEP = 1e-9  # motor acceleration step at a knot that counts as a step (m/s^2, relative)

# Columns of the search's extra outputs.
_POS, _ROT, _TWIST, _ACCEL = slice(0, 3), slice(3, 12), slice(12, 18), slice(18, 24)
_MOTORS, _MVEL, _MACC, _FORCE = slice(24, 30), slice(30, 36), slice(36, 42), slice(42, 48)
_LENGTH, _ANGLE, _DIRECT, _INVERSE = 48, 49, 50, 51


class _OutsideWorkVolumeError(Exception):
    """A checked instant outside the work volume (ends the search)."""

    def __init__(self, rejection: Rejection) -> None:
        super().__init__(rejection.detail)
        self.rejection = rejection


def _finite(plan: Plan) -> list[Rejection]:
    out = []
    for name in PLAN_ARRAYS:
        a = getattr(plan, name)
        bad = ~np.isfinite(a.reshape(len(a), -1)).all(axis=1)
        if np.any(bad):
            k = int(np.flatnonzero(bad)[0])
            out.append(Rejection("finite", None, k, f"{name} is not finite"))
    return out


def _times(plan: Plan) -> list[Rejection]:
    t = plan.times
    out = []
    if abs(t[0]) > 1e-12:
        out.append(Rejection("time", float(t[0]), 0, f"the plan must start at t = 0, not {t[0]}"))
    dt = np.diff(t)
    if np.any(dt < 0):
        k = int(np.flatnonzero(dt < 0)[0])
        out.append(
            Rejection(
                "time",
                float(t[k + 1]),
                k + 1,
                f"time does not increase: {t[k + 1]!r} after {t[k]!r} (step {dt[k]:.3g} s)",
            )
        )
    triple = np.flatnonzero((dt[1:] == 0) & (dt[:-1] == 0))
    if triple.size:
        k = int(triple[0]) + 2
        out.append(Rejection("time", float(t[k]), k, "three samples at one time"))
    if t[-1] <= t[0]:
        out.append(Rejection("time", float(t[-1]), len(t) - 1, "the plan has no duration"))
    return out


def _json(value: Any) -> str:
    """A parameter's value as JSON (``null``, double quotes), as the plan file writes it."""
    return json.dumps(jsonable(value), allow_nan=True)


def _robot(plan: Plan, robot: Robot) -> list[Rejection]:
    """The plan's robot against this one: every differing parameter, with both values."""
    mine, theirs = plan.params.to_dict(), robot.params.to_dict()
    parts = [
        f"{name} = {_json(mine.get(name))} (this robot: {_json(theirs.get(name))})"
        for name in sorted(set(mine) | set(theirs))
        if mine.get(name) != theirs.get(name)
    ]
    if plan.mode != robot.mode:
        parts.append(f"IK mode {plan.mode} (this robot: {robot.mode})")
    if not parts:
        return []
    detail = "the plan was made for other robot parameters: " + "; ".join(parts)
    return [Rejection("robot", None, None, detail)]


def _span(plan: Plan, motion: Motion) -> list[Rejection]:
    """Samples end with the motion; two samples at one time only on a knot of a law."""
    out = []
    if abs(plan.duration - motion.duration) > 1e-12 * max(1.0, motion.duration):
        out.append(
            Rejection(
                "time",
                plan.duration,
                len(plan.times) - 1,
                f"the samples end at {plan.duration!r} s, the motion at {motion.duration!r} s",
            )
        )
    if motion.exact:
        pair = np.flatnonzero(np.diff(plan.times) == 0)
        k = np.searchsorted(motion.knots, plan.times[pair])
        on_knot = (k < len(motion.knots)) & (
            motion.knots[np.minimum(k, len(motion.knots) - 1)] == plan.times[pair]
        )
        if not np.all(on_knot):
            i = int(pair[np.flatnonzero(~on_knot)[0]]) + 1
            out.append(
                Rejection("time", float(plan.times[i]), i, "two samples at a time that is no knot")
            )
    return out


@dataclass(frozen=True, eq=False)
class _InstantKinematics:
    """What the checks need from the kinematics of a batch of N rows at U instants.

    Attributes
    ----------
    motors, velocity, acceleration : ndarray, shape (N, 3, 2)
        Per row: m, m/s, m/s^2.
    margins : ndarray, shape (U, 7, 3)
        Per instant: the constraint margins with the limits' own
        (:func:`planner.kinematics.margins.apply_limit_margins`), m or rad.
    direct : ndarray, shape (U,)
        Per instant: the direct singularity measure.
    to_vertical : ndarray, shape (U, 3)
        Per instant: each link's angle to its inverse singularity, rad.
    """

    motors: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray
    margins: np.ndarray
    direct: np.ndarray
    to_vertical: np.ndarray


def _inside_work_volume(margins: np.ndarray, limits: Limits, t: np.ndarray, at: Instants
                        ) -> np.ndarray:  # fmt: skip
    """The margins (U, 7, 3) with the limits' own; ends the search at the first one outside."""
    margins = apply_limit_margins(margins, limits)
    k = first_outside(margins)
    if k is not None:
        v = violations_of(margins[k])
        detail = v[0].describe() if v else "unreachable"
        when = float(t[at.first[k]])
        raise _OutsideWorkVolumeError(Rejection("work_volume", when, None, detail))
    return margins


def _kinematics(
    robot: Robot,
    limits: Limits,
    t: np.ndarray,
    state: MotionState,
    at: Instants,
) -> _InstantKinematics:
    """The kinematics of each instant, solved once: IK and Jacobian, then all that needs them.

    Both sides of a knot share the instant: what depends on the pose and the
    twist alone is computed once per instant (from its first side; a motion
    whose pose or twist jumps there is rejected by :func:`_continuity`,
    which compares the states themselves).
    """
    kin = robot.pose_kinematics(rows(state.pose, at.first))
    margins = _inside_work_volume(kin.ik.margins, limits, t, at)
    motors, vel, acc = motor_state_once(robot, state.pose, state.twist, state.accel, at, kin)
    sing = robot.singularity_of(kin)
    return _InstantKinematics(motors, vel, acc, margins, sing.direct_measure, sing.to_vertical)


def _evaluator(robot: Robot, limits: Limits, motion: Motion) -> Evaluate:
    """The search's evaluation: limit quantities and everything else the checks need."""
    acc_limited = limits.acceleration is not None or limits.jerk is not None

    def evaluate(t: np.ndarray, segment: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        state = motion.state(t, segment=segment)
        pose, twist, accel = state.pose, state.twist, state.accel
        at = instants(t)
        kin = _kinematics(robot, limits, t, state, at)
        motors, vel, acc = kin.motors, kin.velocity, kin.acceleration
        margins = kin.margins[at.inverse]
        direct, to_vertical = kin.direct[at.inverse], kin.to_vertical[at.inverse]
        n = len(t)
        force = robot.inverse_dynamics(pose, twist, accel)
        f, v6, a6 = force.reshape(n, 6), vel.reshape(n, 6), acc.reshape(n, 6)
        values = [f / limits.force, -f / limits.force, v6 / limits.velocity, -v6 / limits.velocity]
        if acc_limited:
            scale = limits.acceleration or 1.0
            values += [a6 / scale, -a6 / scale]
        if limits.platform_speed is not None:
            values.append(
                np.linalg.norm(twist[:, :3], axis=1, keepdims=True) / limits.platform_speed
            )
        if limits.platform_angular_speed is not None:
            values.append(
                np.linalg.norm(twist[:, 3:], axis=1, keepdims=True) / limits.platform_angular_speed
            )
        extra = np.column_stack(
            [
                pose.position,
                pose.rotation.reshape(n, 9),
                twist,
                accel,
                motors.reshape(n, 6),
                v6,
                a6,
                f,
                margins[:, list(LENGTH_ROWS)].reshape(n, -1).min(axis=1),
                margins[:, list(ANGLE_ROWS)].reshape(n, -1).min(axis=1),
                direct,
                to_vertical.min(axis=1),
            ]
        )
        return np.concatenate(values, axis=1), extra

    return evaluate


def _lookup(search: PeakSearch, t: np.ndarray, segment: np.ndarray) -> np.ndarray:
    """Index of each (time, segment) among the checked points; -1 where it is not one.

    Exact: times are matched by their rank among all the times involved, and
    (segment, rank) pairs as integers, in the search's (segment, time) order.
    """
    times = np.unique(np.concatenate([search.t, t]))
    size = len(times)
    checked = search.segment.astype(np.int64) * size + np.searchsorted(times, search.t)
    wanted = np.asarray(segment, dtype=np.int64) * size + np.searchsorted(times, t)
    at = np.minimum(np.searchsorted(checked, wanted), len(checked) - 1)
    return np.where(checked[at] == wanted, at, -1)


def _stored(plan: Plan, motion: Motion, search: PeakSearch, robot: Robot) -> list[Rejection]:
    """Every stored column against the motion and the robot model, at its side of a knot."""
    segment = np.where(
        knot_sides(plan.times) > 0,
        motion.segment_of(plan.times, "right"),
        motion.segment_of(plan.times, "left"),
    )
    idx = _lookup(search, plan.times, segment)
    extra = np.empty((len(idx), search.extra.shape[1]))
    found = idx >= 0
    extra[found] = search.extra[idx[found]]
    if not np.all(found):
        _, more = _evaluator(robot, plan.limits, motion)(plan.times[~found], segment[~found])
        extra[~found] = more
    n = len(plan.times)
    out = []
    columns = (
        ("positions", plan.positions, _POS, _MOTION_MATCH, "the motion"),
        ("rotations", plan.rotations.reshape(n, 9), _ROT, _MOTION_MATCH, "the motion"),
        ("twists", plan.twists, _TWIST, _MOTION_MATCH, "the motion"),
        ("accels", plan.accels, _ACCEL, _MOTION_MATCH, "the motion"),
        ("motors", plan.motors.reshape(n, 6), _MOTORS, _CONSISTENCY, "the robot model"),
        ("motor_velocity", plan.motor_velocity.reshape(n, 6), _MVEL, _CONSISTENCY,
         "the robot model"),
        ("motor_acceleration", plan.motor_acceleration.reshape(n, 6), _MACC, _CONSISTENCY,
         "the robot model"),
        ("motor_force", plan.motor_force.reshape(n, 6), _FORCE, _CONSISTENCY, "the robot model"),
    )  # fmt: skip
    for name, stored, cols, rel, what in columns:
        model = extra[:, cols]
        err = np.abs(stored - model).max(axis=1)
        tol = rel * np.maximum(1.0, np.abs(model).max(axis=1))
        bad = err > tol
        if np.any(bad):
            k = int(np.flatnonzero(bad)[0])
            j = int(np.argmax(np.abs(stored[k] - model[k])))
            axis = f" ({motor_axis(j)})" if cols.stop - cols.start == 6 and cols.start >= 24 else ""
            out.append(
                Rejection(
                    "consistency",
                    float(plan.times[k]),
                    k,
                    f"stored {name}{axis} differ from {what} by {err[k]:.3g} "
                    f"(stored {stored[k, j]:.6g}, {what} {model[k, j]:.6g})",
                )
            )
    return out


def _knot_sides(search: PeakSearch, motion: Motion) -> tuple[np.ndarray, np.ndarray]:
    """Checked-point indices of the left and right side of every interior knot."""
    inner = np.arange(1, motion.segments)
    t = motion.knots[inner]
    return _lookup(search, t, inner - 1), _lookup(search, t, inner)


def _continuity(search: PeakSearch, motion: Motion, left: np.ndarray, right: np.ndarray
                ) -> list[Rejection]:  # fmt: skip
    """Pose and twist agree on both sides of every knot."""
    if not len(left):
        return []
    a, b = search.extra[left], search.extra[right]
    out = []
    for name, cols in (("position", _POS), ("orientation", _ROT), ("twist", _TWIST)):
        jump = np.abs(a[:, cols] - b[:, cols]).max(axis=1)
        tol = _CONTINUITY * np.maximum(1.0, np.abs(a[:, cols]).max(axis=1))
        bad = jump > tol
        if np.any(bad):
            k = int(np.flatnonzero(bad)[0])
            out.append(
                Rejection(
                    "continuity",
                    float(motion.knots[k + 1]),
                    None,
                    f"the motion's {name} jumps by {jump[k]:.3g} at a knot",
                )
            )
    return out


def _ratio(name: str, search: PeakSearch, columns: np.ndarray, axes: list[str]) -> LimitRatio:
    """The largest ratio of one limit over its columns (a column per axis and sign)."""
    peaks = search.values[search.peak[columns], columns]
    j = int(np.argmax(peaks))
    return LimitRatio(
        name,
        float(peaks[j]),
        float(search.t[search.peak[columns[j]]]),
        axes[j],
        TOLERANCES[name],
        float(search.upper[columns].max()),
    )


def _jerk(
    search: PeakSearch, motion: Motion, limits: Limits, left: np.ndarray, right: np.ndarray
) -> tuple[LimitRatio, list[Rejection]]:
    """Motor jerk inside segments (bounded slopes) and acceleration steps at knots."""
    assert limits.jerk is not None
    scale = limits.acceleration or 1.0
    j = int(np.argmax(search.slope))
    ratio = LimitRatio(
        "jerk",
        float(search.slope[j] * scale / limits.jerk),
        float(search.slope_at[j]),
        motor_axis(j),
        TOLERANCES["jerk"],
        float(search.slope_upper.max() * scale / limits.jerk),
    )
    out = []
    if len(left):
        step = np.abs(search.extra[left][:, _MACC] - search.extra[right][:, _MACC])
        tol = _STEP * np.maximum(1.0, np.abs(search.extra[left][:, _MACC]).max())
        bad = step.max(axis=1) > tol
        if np.any(bad):
            k = int(np.flatnonzero(bad)[0])
            axis = int(np.argmax(step[k]))
            out.append(
                Rejection(
                    "jerk",
                    float(motion.knots[k + 1]),
                    None,
                    f"{motor_axis(axis)} acceleration steps by {step[k, axis]:.4g} m/s^2 at a "
                    f"knot of the {motion.kind} law: its jerk is unbounded, the limit is "
                    f"{limits.jerk:g} m/s^3",
                    float("inf"),
                )
            )
    return ratio, out


def _requested_twist(twist: np.ndarray | None, name: str) -> np.ndarray:
    if twist is None:
        return np.zeros(6)
    out = np.asarray(twist, dtype=float)
    if out.shape != (6,) or not np.isfinite(out).all():
        raise ValueError(f"{name} must be 6 finite numbers (v in m/s, omega in rad/s)")
    return out


@dataclass(frozen=True)
class _Requested:
    """The ends a validation was given: poses (or None) and twists (6,) (or None)."""

    start: Pose | None = None
    goal: Pose | None = None
    start_twist: np.ndarray | None = None
    end_twist: np.ndarray | None = None

    def checked(self) -> _Requested:
        """Itself, after refusing a pose that is not single or a twist that is not 6 numbers."""
        for name in ("start", "goal"):
            pose = getattr(self, name)
            if pose is not None and (not isinstance(pose, Pose) or pose.is_batch):
                raise ValueError(f"{name} must be a single Pose")
        for name in ("start_twist", "end_twist"):
            _requested_twist(getattr(self, name), name)
        return self


def _ends(
    search: PeakSearch, motion: Motion, requested: _Requested, last: int
) -> tuple[tuple[EndGap, ...], list[Rejection]]:
    """The motion's first and last state (the search's own) against the requested ones."""
    gaps, out = [], []
    first, final = _lookup(search, motion.knots[[0, -1]], np.array([0, motion.segments - 1]))
    if first < 0 or final < 0:  # every segment's two ends are checked points
        raise RuntimeError("the peak search did not check the motion's first and last instant")
    ends = (
        ("start", 0.0, 0, first, requested.start, requested.start_twist),
        ("goal", motion.duration, last, final, requested.goal, requested.end_twist),
    )
    for name, t, sample, row, pose, twist in ends:
        if pose is None and twist is None:
            continue
        wanted = _requested_twist(twist, "start_twist" if name == "start" else "end_twist")
        state = search.extra[row]  # the ends are always checked points (each segment's ends)
        position = rotation = None
        found: list[tuple[str, float, str]] = []
        if pose is not None:
            position = float(np.linalg.norm(state[_POS] - pose.position))
            # The angle of R_a^T R_b from |R_a - R_b|_F = 2 sqrt(2) sin(angle / 2):
            # accurate at small angles (unlike the trace's arccos).
            chord = np.linalg.norm(state[_ROT] - pose.rotation.ravel()) / (2.0 * np.sqrt(2.0))
            rotation = float(2.0 * np.arcsin(min(1.0, chord)))
            found += [("position", position, "m"), ("rotation", rotation, "rad")]
        velocity = float(np.linalg.norm(state[_TWIST][:3] - wanted[:3]))
        angular = float(np.linalg.norm(state[_TWIST][3:] - wanted[3:]))
        found += [("velocity", velocity, "m/s"), ("angular_velocity", angular, "rad/s")]
        gaps.append(EndGap(name, position, rotation, velocity, angular))
        over = [(k, v, unit) for k, v, unit in found if not v <= END_TOLERANCES[k]]
        if over:
            parts = [
                f"{k.replace('_', ' ')} by {v:.3g} {unit} (tolerance {END_TOLERANCES[k]:g} {unit})"
                for k, v, unit in over
            ]
            detail = f"the motion's {name} differs from the requested {name} in {', '.join(parts)}"
            if any(k in ("velocity", "angular_velocity") for k, _, _ in over):
                asked = "rest" if not np.any(wanted) else f"twist {np.round(wanted, 6).tolist()}"
                moving = np.round(state[_TWIST], 6).tolist()
                detail += f" ({asked} requested, twist {moving})"
            ratio = max(v / END_TOLERANCES[k] for k, v, _ in over)
            out.append(Rejection(name, float(t), sample, detail, ratio))
    return tuple(gaps), out


def validate(
    plan: Plan,
    robot: Robot,
    limits: Limits,
    rate_hz: float = 1000.0,
    *,
    start: Pose | None = None,
    goal: Pose | None = None,
    start_twist: np.ndarray | None = None,
    end_twist: np.ndarray | None = None,
) -> Certificate:
    """Re-check a plan against the robot and the limits, in continuous time.

    Parameters
    ----------
    plan : Plan
        Any plan: just made, resampled, loaded from a file, or received over the API.
    robot : Robot
        The robot it must run on (its parameters must equal the plan's).
    limits : Limits
        The limits to check against (not necessarily those it was made with).
    rate_hz : float
        Rate of the uniform first pass of the search, Hz (both sides of every
        knot, and at least three points per segment, are checked whatever it is).
    start, goal : Pose, optional
        The requested first and last pose: the motion must start (t = 0) and
        end (t = duration) there, within :data:`END_TOLERANCES`.
    start_twist, end_twist : ndarray, shape (6,), optional
        The requested twist ``(v, omega)`` in N (m/s, rad/s) at that end. Where
        a pose is given without its twist, the end must be at rest; a twist
        alone is checked without the pose.

    Returns
    -------
    Certificate
        The largest ratio of each limit in continuous time, when and where,
        with its bound and tolerance; the smallest margins; what the motion
        is; the gaps at the ends, where they were requested (``ends``).

    Raises
    ------
    PlanRejectedError
        With every reason found, each naming the check, the time or sample,
        and the values: an end away from the request is check ``"start"``
        or ``"goal"``, with each gap over its tolerance and its unit.
    ValueError
        ``rate_hz`` not positive, or a requested end that is not a single
        pose or six finite numbers.
    """
    _check_rate(rate_hz)
    rejections = _finite(plan) + _times(plan) + _robot(plan, robot)
    if rejections:
        raise PlanRejectedError(tuple(rejections))
    motion = plan.motion
    rejections += _span(plan, motion)
    if rejections:
        raise PlanRejectedError(tuple(rejections))
    requested = _Requested(start, goal, start_twist, end_twist).checked()
    search = _search(
        robot, limits, motion, np.union1d(uniform_times(motion.duration, rate_hz), plan.times)
    )
    return _judged(plan, robot, limits, motion, search, rate_hz, requested)


def certified_plan(
    robot: Robot,
    limits: Limits,
    method: str,
    motion: Motion,
    rate_hz: float = 1000.0,
    stats: dict[str, Any] | None = None,
    *,
    check_rate_hz: float = 1000.0,
    start: Pose | None = None,
    goal: Pose | None = None,
    start_twist: np.ndarray | None = None,
    end_twist: np.ndarray | None = None,
) -> Plan:
    """A planner's motion as a validated plan: ``plan_from_motion``, then :func:`validate`.

    The same plan and certificate as
    :func:`planner.plan.build.plan_from_motion` ``(robot, limits, method,
    motion, rate_hz, stats)`` validated with ``rate_hz=check_rate_hz`` and the
    ends, with each instant evaluated once: the stored samples (the uniform
    grid at ``rate_hz`` and both sides of every interior knot, every motor
    quantity from the robot model) are taken from the validator's own
    evaluation of the motion, which checks every one of those times (its
    first pass includes them), and the validation then runs on that plan
    unchanged (its comparison of every stored column with the motion and the
    model included).

    Raises
    ------
    PlanRejectedError
        As :func:`validate`.
    """
    _check_rate(check_rate_hz)
    requested = _Requested(start, goal, start_twist, end_twist).checked()
    times, segment = stored_grid(motion, rate_hz)
    search = _search(
        robot, limits, motion, np.union1d(uniform_times(motion.duration, check_rate_hz), times)
    )
    idx = _lookup(search, times, segment)
    extra = np.empty((len(idx), search.extra.shape[1]))
    found = idx >= 0
    extra[found] = search.extra[idx[found]]
    if not np.all(found):  # a grid time within rounding of a knot: the search kept the knot
        _, more = _evaluator(robot, limits, motion)(times[~found], segment[~found])
        extra[~found] = more
    n = len(times)
    plan = Plan(
        times=times,
        positions=extra[:, _POS],
        rotations=extra[:, _ROT].reshape(n, 3, 3),
        twists=extra[:, _TWIST],
        accels=extra[:, _ACCEL],
        motors=extra[:, _MOTORS].reshape(n, 3, 2),
        motor_velocity=extra[:, _MVEL].reshape(n, 3, 2),
        motor_acceleration=extra[:, _MACC].reshape(n, 3, 2),
        motor_force=extra[:, _FORCE].reshape(n, 3, 2),
        method=method,
        params=robot.params,
        mode=robot.mode,
        limits=limits,
        stats=dict(stats or {}),
        versions=package_versions(),
        law=motion,
    )
    rejections = _finite(plan) + _times(plan) + _span(plan, motion)
    if rejections:
        raise PlanRejectedError(tuple(rejections))
    certificate = _judged(plan, robot, limits, motion, search, check_rate_hz, requested)
    return plan.with_certificate(certificate)


def _check_rate(rate_hz: float) -> None:
    if not (np.isfinite(rate_hz) and rate_hz > 0):
        raise ValueError(f"rate_hz must be positive, got {rate_hz}")


def _names(limits: Limits) -> tuple[list[tuple[str, list[str]]], list[str]]:
    """The limits checked: per-axis ones (12 columns each: 6 axes, both signs), then scalars."""
    axes = [motor_axis(j) for j in range(6)]
    names = [("force", axes), ("velocity", axes)]
    if limits.acceleration is not None or limits.jerk is not None:
        names.append(("acceleration", axes))
    scalars = [n for n in ("platform_speed", "platform_angular_speed") if getattr(limits, n)]
    return names, scalars


def _search(robot: Robot, limits: Limits, motion: Motion, grid: np.ndarray) -> PeakSearch:
    """Every limit's peak search over the motion from the first-pass ``grid`` (s)."""
    names, scalars = _names(limits)
    width = 12 * len(names) + len(scalars)
    eta = np.full(width, PEAK_RESOLUTION)
    slope_columns = slope_eta = None
    if limits.jerk is not None:
        first = 24  # the acceleration columns
        scale = limits.acceleration or 1.0
        slope_columns = np.arange(first, first + 6)
        slope_eta = np.full(6, PEAK_RESOLUTION * limits.jerk / scale)
    evaluate = _evaluator(robot, limits, motion)
    try:
        return search_peaks(motion.knots, evaluate, grid, eta, slope_columns, slope_eta)
    except _OutsideWorkVolumeError as exc:
        raise PlanRejectedError((exc.rejection,)) from None


def _judged(
    plan: Plan,
    robot: Robot,
    limits: Limits,
    motion: Motion,
    search: PeakSearch,
    rate_hz: float,
    requested: _Requested,
) -> Certificate:
    """The certificate of a plan from its motion's search, or every reason it fails."""
    names, scalars = _names(limits)
    ends, rejections = _ends(search, motion, requested, len(plan.times) - 1)
    rejections += _stored(plan, motion, search, robot)
    left, right = _knot_sides(search, motion)
    rejections += _continuity(search, motion, left, right)
    ratios = []
    for i, (name, labels) in enumerate(names):
        columns = np.arange(12 * i, 12 * i + 12)
        if name == "acceleration" and limits.acceleration is None:
            continue
        ratios.append(_ratio(name, search, columns, labels + labels))
    for k, name in enumerate(scalars):
        ratios.append(_ratio(name, search, np.array([12 * len(names) + k]), ["platform"]))
    if limits.jerk is not None:
        jerk, steps = _jerk(search, motion, limits, left, right)
        ratios.append(jerk)
        rejections += steps
    for r in ratios:
        if r.over:
            rejections.append(
                Rejection(
                    r.name,
                    r.time,
                    None,
                    f"{r.axis} at {r.ratio * 100:.3f} % of its {r.name} limit (bound "
                    f"{(r.bound or r.ratio) * 100:.3f} %, "
                    f"tolerance {TOLERANCES[r.name] * 100:g} %)",
                    r.ratio,
                    r.axis,
                )
            )
    extra = search.extra
    min_direct = float(np.min(extra[:, _DIRECT]))
    min_inverse = float(np.min(extra[:, _INVERSE]))
    if min_direct < limits.singularity_margin or min_inverse < limits.singularity_margin:
        k = int(np.argmin(np.minimum(extra[:, _DIRECT], extra[:, _INVERSE])))
        rejections.append(
            Rejection(
                "singularity",
                float(search.t[k]),
                None,
                f"direct measure {extra[k, _DIRECT]:.3g}, nearest inverse "
                f"{extra[k, _INVERSE]:.3g} rad; margin {limits.singularity_margin:g}",
            )
        )
    if rejections:
        raise PlanRejectedError(tuple(rejections))
    top = max(ratios, key=lambda r: r.ratio)
    return Certificate(
        rate_hz=float(rate_hz),
        ratios=tuple(ratios),
        min_work_volume_margin=float(np.min(extra[:, _LENGTH])),
        min_joint_margin=float(np.min(extra[:, _ANGLE])),
        min_direct_singularity=min_direct,
        min_inverse_singularity=min_inverse,
        binding=f"{top.name} at {top.ratio * 100:.2f} % ({top.axis}, t = {top.time:.4g} s)",
        motion=motion.description,
        exact=motion.exact,
        points=len(search.t),
        ends=ends,
    )
