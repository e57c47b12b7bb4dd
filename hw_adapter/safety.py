"""Checks before any motion, and the set-point tracks they approve.

:func:`preflight` refuses a plan (with every reason) unless it passes the
planner's validator, every set-point that would be streamed is finite, on the
table and within the motor limits, and the measured motor positions are within
the start tolerance of the first set-point, or (only when asked) an approach
to it can be planned as a plan is (:mod:`hw_adapter.approach`: the pose of the
measured motors, the path planner's certified move to the plan's start at rest
under the same limits, validated with its ends) and its set-points, sampled as
the plan's are (with their force feed-forward), pass the same checks.
Stopping profiles remain ruckig moves of the six motor axes (:func:`stop_track`).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from hw_adapter.approach import JOIN_TOLERANCE, approach_plan
from hw_adapter.errors import ExecutionRefusedError, Refusal
from planner.errors import PlanarRobotError, PlanRejectedError, Rejection
from planner.model.limits import Limits
from planner.plan.plan import Certificate, Plan, PlanSample
from planner.plan.sampling import uniform_times
from planner.plan.validate import validate
from planner.planning.motor_profiles import MotorProfile, stopping_profile
from planner.robot import Robot

__all__ = [
    "LIMIT_NAMES",
    "Preflight",
    "SafetyConfig",
    "SetpointTrack",
    "check_track",
    "feed_forward",
    "feed_forward_of",
    "plan_track",
    "preflight",
    "profile_track",
    "stop_track",
    "validation_refusal",
]


@dataclass(frozen=True)
class SafetyConfig:
    """Safety thresholds (all documented units; tests shrink the times).

    Attributes
    ----------
    start_tolerance : float
        Largest distance of a measured motor centre from the first set-point, m.
    end_tolerance : float
        Largest distance from the last set-point for a completed execution, m.
    settle_timeout : float
        Time allowed to settle within ``end_tolerance`` after the plan, s.
    following_error_limit : float
        Largest tracking error of a motor centre, m ...
    following_error_window : float
        ... tolerated for at most this long, s.
    feedback_timeout : float
        Host watchdog: longest time without feedback while moving, s.
    watchdog : float
        Controller watchdog in live mode, s.
    buffered_watchdog : float
        Controller watchdog in buffered mode, s: the longest host stall the
        motion rides through. Shorter than the look-ahead
        (:attr:`ExecutionConfig.lookahead`), so that the controllers notice a
        host that died while their queues still hold set-points, and stop
        under control from a moving reference rather than by running dry.
    stop_timeout : float
        Longest wait for the controllers' own controlled stops (watchdog,
        ``STOP``, ``ESTOP``) to end, s.
    rest_timeout : float
        After a host stop's last set-point, longest time the host holds it
        (still streamed live, queued as the last one buffered) waiting for
        every motor to come to rest (below
        :data:`~hw_adapter.execution.supervision.STILL`) before disabling the
        drives anyway, s. The same bound holds the last set-point of a plan
        that did not settle (``end_tolerance``), and the wait, beyond
        ``stop_timeout``, for controllers whose own stops are not done. A
        drive disabled while its motor moves is named in the execution's
        detail and an event (``not_at_rest``).
    limit_tolerance : float
        Relative tolerance on the velocity and acceleration of set-points.
    """

    start_tolerance: float = 0.002
    end_tolerance: float = 0.001
    settle_timeout: float = 0.5
    following_error_limit: float = 0.01
    following_error_window: float = 0.02
    feedback_timeout: float = 0.05
    watchdog: float = 0.02
    buffered_watchdog: float = 0.3
    stop_timeout: float = 2.0
    rest_timeout: float = 0.5
    limit_tolerance: float = 0.01


@dataclass(frozen=True, eq=False)
class SetpointTrack:
    """Motor set-points at the stream rate: entry ``k`` is due ``k * dt`` after the start.

    Attributes
    ----------
    dt : float
        Period, s.
    plan_t : ndarray, shape (N,)
        Plan time of each set-point, s (NaN when not from the plan).
    positions, velocities, accelerations : ndarray, shape (N, 3, 2)
        m, m/s, m/s^2.
    forces : ndarray, shape (N, 3, 2), or None
        Force feed-forward of each axis, N: the plan's motor forces less the
        static part that holds the robot at rest at the same pose (what a
        drive's integrator carries while it holds), so a track joins a hold,
        an approach or a stop without a step in the static part; its dynamic
        part steps wherever the plan's accelerations do (a time-optimal plan
        leaves rest at full acceleration, so its first set-point's
        feed-forward is not zero; a jerk-limited plan's is). An approach is a
        plan and carries its own. None: no feed-forward (stopping profiles),
        the position loop alone.
    """

    dt: float
    plan_t: np.ndarray
    positions: np.ndarray
    velocities: np.ndarray
    accelerations: np.ndarray
    forces: np.ndarray | None = None

    def __len__(self) -> int:
        return len(self.plan_t)

    @property
    def duration(self) -> float:
        """Time of the last set-point, s."""
        return (len(self) - 1) * self.dt


def plan_track(plan: Plan, rate_hz: float) -> SetpointTrack:
    """The plan's motor states on the uniform grid (:func:`~planner.plan.sampling.uniform_times`).

    Parameters
    ----------
    plan : Plan
    rate_hz : float
        Stream rate, Hz.
    """
    t = uniform_times(plan.duration, rate_hz)
    s = plan.sample(t)
    return SetpointTrack(
        1.0 / rate_hz, t, s.motors, s.motor_velocity, s.motor_acceleration, feed_forward(plan, s)
    )


def feed_forward(plan: Plan, samples: PlanSample) -> np.ndarray:
    """The force feed-forward of a plan's samples: motor forces less their static part.

    The static part is the force that holds the plan's robot at rest at each
    sample's pose (its inverse dynamics at zero twist and acceleration:
    gravity, and the Coulomb friction's sign term vanishes at rest); the rest,
    inertia and Coriolis terms, is what a drive's position loop cannot know
    and must otherwise build from following error (CiA 402: the torque offset
    0x60B2 of cyclic synchronous position mode).

    Parameters
    ----------
    plan : Plan
    samples : PlanSample
        ``plan.sample(t)`` for N times.

    Returns
    -------
    ndarray, shape (N, 3, 2)
        N.
    """
    n = len(np.atleast_1d(samples.t))
    rest = np.zeros((n, 6))
    static = plan.robot_model().inverse_dynamics(samples.pose, rest, rest)
    return np.asarray(samples.motor_force) - static


def feed_forward_of(track: SetpointTrack) -> np.ndarray:
    """A track's force feed-forward, (N, 3, 2) N: zeros when it has none."""
    if track.forces is None:
        return np.zeros_like(track.positions)
    return track.forces


def profile_track(profile: MotorProfile, dt: float) -> SetpointTrack:
    """A ruckig profile sampled every ``dt`` s, ending on its last state."""
    t = uniform_times(profile.duration, 1.0 / dt)
    p, v, a = profile.at_time(t)
    return SetpointTrack(dt, np.full(len(t), np.nan), p, v, a)


def stop_track(
    robot: Robot,
    limits: Limits,
    position: np.ndarray,
    velocity: np.ndarray,
    acceleration: np.ndarray,
    dt: float,
) -> SetpointTrack:
    """The controlled stop (ruckig, within the motor limits) from a commanded state.

    Parameters
    ----------
    position, velocity, acceleration : ndarray, shape (3, 2)
        The last commanded motor state, m, m/s, m/s^2 (so the stop is continuous).
    dt : float
        s.
    """
    return profile_track(
        stopping_profile(robot.params, limits, position, velocity, acceleration), dt
    )


def _axis(flat: int) -> str:
    return f"motor {flat // 2} {'xy'[flat % 2]}"


def check_track(
    track: SetpointTrack, robot: Robot, limits: Limits, tolerance: float, what: str = "plan"
) -> list[Refusal]:
    """Every set-point finite, on the table, within the velocity (and acceleration) limit.

    Also bounds the step between consecutive set-points by ``velocity * dt``.
    """
    out: list[Refusal] = []
    p, v, a = track.positions, track.velocities, track.accelerations
    arrays = [("position", p), ("velocity", v), ("acceleration", a)]
    if track.forces is not None:
        arrays.append(("force feed-forward", track.forces))
    for name, arr in arrays:
        bad = ~np.isfinite(arr.reshape(len(arr), -1)).all(axis=1)
        if bad.any():
            k = int(np.flatnonzero(bad)[0])
            out.append(Refusal("finite", f"{what} set-point {k}: {name} not finite", k * track.dt))
    if out:
        return out
    params = robot.params
    half = (
        np.array(params.table_size) / 2 - np.array(params.motor_footprint) / 2 - limits.table_margin
    )
    over = np.abs(p) - half  # (N, 3, 2)
    if (over > 1e-9).any():
        k, m, j = (int(x) for x in np.argwhere(over > 1e-9)[0])
        out.append(
            Refusal(
                "table",
                f"{what} set-point {k} puts the motor footprint off the table "
                f"({p[k, m, j]:.4f} m, bound +-{half[j]:.4f} m)",
                k * track.dt,
                f"motor {m} {'xy'[j]}",
                float(p[k, m, j]),
                float(half[j]),
            )
        )
    vmax = limits.velocity * (1 + tolerance)
    checks = [("velocity", np.abs(v).reshape(len(v), -1), vmax)]
    if len(p) > 1:
        step = np.abs(np.diff(p, axis=0)).reshape(len(p) - 1, -1) / track.dt
        checks.append(("step", step, vmax))
    if limits.acceleration is not None:
        checks.append(
            ("acceleration", np.abs(a).reshape(len(a), -1), limits.acceleration * (1 + tolerance))
        )
    for name, arr, bound in checks:
        if (arr > bound).any():
            k, j = (int(x) for x in np.argwhere(arr > bound)[0])
            out.append(
                Refusal(
                    "velocity" if name == "step" else name,
                    f"{what} set-point {k}: {name} {arr[k, j]:.4g} beyond {bound:.4g}",
                    k * track.dt,
                    _axis(j),
                    float(arr[k, j]),
                    float(bound),
                )
            )
    return out


@dataclass(frozen=True, eq=False)
class Preflight:
    """What :func:`preflight` approved.

    Attributes
    ----------
    track : SetpointTrack
        The plan's set-points.
    approach : SetpointTrack or None
        The approach move to the first set-point, when one is needed and allowed:
        a certified plan's set-points (with their force feed-forward; plan time
        NaN), its last set-point the plan's first.
    approach_certificate : Certificate or None
        The approach plan's certificate (its largest ratio of each limit in
        continuous time), with ``approach``.
    """

    track: SetpointTrack
    approach: SetpointTrack | None
    approach_certificate: Certificate | None = None


def validation_refusal(rejection: Rejection, limits: Limits) -> Refusal:
    """The refusal ``"validate"`` for one of the validator's rejections.

    For a limit the plan goes over (``check`` ``force``, ``velocity``,
    ``acceleration``, ``jerk``, ``platform_speed``, ``platform_angular_speed``)
    the structured fields are the validator's worst ratio of that limit:
    ``motor_axis`` (``"motor 2 x"``, ``"platform"``), ``value`` (the ratio
    times the limit: the peak in continuous time, in the limit's unit: N, m/s,
    m/s^2, m/s^3, or rad/s), ``limit`` (that of ``limits``) and ``time`` (when,
    s). Other rejections keep ``""`` and None there; ``detail`` always says it all.

    Parameters
    ----------
    rejection : planner.errors.Rejection
    limits : Limits
        The limits the plan was validated against.
    """
    refusal = Refusal("validate", rejection.describe(), rejection.time)
    bound = getattr(limits, rejection.check, None) if rejection.check in LIMIT_NAMES else None
    if bound is None or rejection.ratio is None or not rejection.axis:
        return refusal
    value = rejection.ratio * float(bound)
    return replace(
        refusal,
        motor_axis=rejection.axis,
        value=value if np.isfinite(value) else None,
        limit=float(bound),
    )


LIMIT_NAMES = (
    "force",
    "velocity",
    "acceleration",
    "jerk",
    "platform_speed",
    "platform_angular_speed",
)
"""The rejections of a limit, named as the member of :class:`Limits` they go over."""


def preflight(
    plan: Plan,
    robot: Robot,
    limits: Limits,
    measured: np.ndarray,
    rate_hz: float,
    config: SafetyConfig,
    allow_approach: bool = False,
) -> Preflight:
    """Approve a plan for streaming, or refuse with every reason.

    Parameters
    ----------
    plan : Plan
    robot : Robot
    limits : Limits
    measured : ndarray, shape (3, 2)
        Measured motor centres now, m.
    rate_hz : float
        Stream rate, Hz.
    config : SafetyConfig
    allow_approach : bool
        When the start is beyond the tolerance, plan an approach
        (:func:`hw_adapter.approach.approach_plan`: from the pose of the
        measured motors to the plan's first pose at rest, certified against
        ``limits`` within the plan's own ``plan.limits``: the tighter of each
        bound, a plan's jerk limit included, :meth:`Limits.within
        <planner.model.limits.Limits.within>`), sample it at ``rate_hz`` like
        the plan (force feed-forward included) and check its set-points like
        the plan's.

    Raises
    ------
    ExecutionRefusedError
        Every reason found; for an approach that cannot be made, one refusal
        ``"approach"`` naming what failed (no pose of the robot's mode for
        the measured motors, the planner's or the validator's message, an end
        off the plan's first set-point by more than
        :data:`~hw_adapter.approach.JOIN_TOLERANCE`).
    """
    try:
        validate(plan, robot, limits)
    except PlanRejectedError as exc:
        raise ExecutionRefusedError(
            tuple(validation_refusal(r, limits) for r in exc.rejections)
        ) from None
    except PlanarRobotError as exc:  # a plan the validator cannot even read
        raise ExecutionRefusedError((Refusal("validate", str(exc)),)) from None
    try:
        track = plan_track(plan, rate_hz)
    except (PlanarRobotError, ValueError) as exc:
        raise ExecutionRefusedError(
            (Refusal("finite", f"cannot sample the plan: {exc}"),)
        ) from None
    refusals = check_track(track, robot, limits, config.limit_tolerance)
    if refusals:
        raise ExecutionRefusedError(tuple(refusals))
    m = np.asarray(measured, dtype=float).reshape(3, 2)
    if not np.isfinite(m).all():
        raise ExecutionRefusedError((Refusal("start_tolerance", "measured positions unknown"),))
    dist = np.linalg.norm(m - track.positions[0], axis=1)
    approach = None
    certificate = None
    if dist.max() > config.start_tolerance:
        worst = int(np.argmax(dist))
        if not allow_approach:
            raise ExecutionRefusedError(
                (
                    Refusal(
                        "start_tolerance",
                        f"motor {worst} is {dist[worst] * 1e3:.2f} mm from the first set-point "
                        f"(tolerance {config.start_tolerance * 1e3:.2f} mm); ask for an approach",
                        0.0,
                        f"motor {worst}",
                        float(dist[worst]),
                        config.start_tolerance,
                    ),
                )
            )
        # Within the plan's own limits too: a plan made gentler (or jerk-limited)
        # than the cell's limits is not approached harder than it moves itself.
        approach_limits = limits.within(plan.limits)
        approach_motion = approach_plan(robot, approach_limits, m, plan.sample(0.0).pose, rate_hz)
        sampled = plan_track(approach_motion, rate_hz)
        approach = replace(sampled, plan_t=np.full(len(sampled), np.nan))  # not plan time
        join = float(np.abs(approach.positions[-1] - track.positions[0]).max())
        if not join <= JOIN_TOLERANCE:  # one pose, one IK: only a defect could part them
            raise ExecutionRefusedError(
                (
                    Refusal(
                        "approach",
                        f"the approach ends {join:.3g} m from the plan's first set-point "
                        f"(tolerance {JOIN_TOLERANCE:g} m)",
                        value=join,
                        limit=JOIN_TOLERANCE,
                    ),
                )
            )
        refusals = check_track(approach, robot, limits, config.limit_tolerance, "approach")
        if refusals:
            raise ExecutionRefusedError(tuple(refusals))
        certificate = approach_motion.certificate
    return Preflight(track, approach, certificate)
