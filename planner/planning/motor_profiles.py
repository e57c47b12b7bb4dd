"""Jerk-limited motor-space profiles with ruckig.

Three jobs, all on the six motor axes ``(b0x, b0y, b1x, b1y, b2x, b2y)``:

* :func:`move_motors`: a synchronized move from any motor state to a target
  (motor space only: no gravity, no coupling through the links; the approach
  to a plan's start is a certified plan instead, :mod:`hw_adapter.approach`);
* :func:`stopping_profile`: the controlled stop from any state within the
  limits (IEC 60204-1 stop category 1 brings the motion to rest under control,
  then removes power);
* :func:`jerk_limited_tracking`: a plan's motor path rebuilt by ruckig with a
  jerk limit through waypoints of the plan, with the deviation from the
  planned motor path and the delay measured and reported.

When ``Limits.acceleration`` is not set, the acceleration bound used here is
what the force limit gives a motor carrying the whole moving mass
(``force / (mass_motor + total_moving_mass)``): conservative, since a motor
never carries all of the platform and links. When ``Limits.jerk`` is not set,
profiles use ``acceleration / DEFAULT_JERK_TIME``.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np
from ruckig import ControlInterface, InputParameter, Result, Ruckig, Trajectory

from planner.errors import PlanarRobotError
from planner.model.limits import Limits
from planner.model.params import RobotParams
from planner.plan.sampling import uniform_times

__all__ = [
    "MotorProfile",
    "MotorProfileError",
    "TrackingResult",
    "jerk_limited_tracking",
    "motor_acceleration_limit",
    "move_motors",
    "stopping_profile",
]

DEFAULT_JERK_TIME = 0.02
"""Time to build up the full acceleration when no jerk limit is given, s."""

_AXES = 6


class MotorProfileError(PlanarRobotError, ValueError):
    """Ruckig refused the input or could not compute a profile (reason in the message)."""


@dataclass(frozen=True)
class MotorProfile:
    """A time-optimal jerk-limited profile of the six motor axes.

    Attributes
    ----------
    duration : float
        s.
    start, target : ndarray, shape (3, 2)
        Motor centres at the start and the end, m.
    """

    duration: float
    start: np.ndarray
    target: np.ndarray
    _trajectory: Trajectory

    def at_time(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Motor positions, velocities and accelerations at times ``t``.

        Parameters
        ----------
        t : array_like, shape () or (N,)
            Times from the start, s; clipped to ``[0, duration]``.

        Returns
        -------
        position, velocity, acceleration : ndarray, shape (3, 2) or (N, 3, 2)
            m, m/s, m/s^2.
        """
        ts = np.clip(np.atleast_1d(np.asarray(t, dtype=float)), 0.0, self.duration)
        out = np.array([self._trajectory.at_time(float(x)) for x in ts])  # (N, 3, 6)
        pos, vel, acc = (out[:, i].reshape(-1, 3, 2) for i in range(3))
        if np.ndim(t) == 0:
            return pos[0], vel[0], acc[0]
        return pos, vel, acc


def motor_acceleration_limit(params: RobotParams, limits: Limits) -> float:
    """Acceleration bound per motor axis used by the profiles, m/s^2 (see module doc)."""
    if limits.acceleration is not None:
        return limits.acceleration
    return limits.force / (params.mass_motor + params.total_moving_mass)


def _jerk(params: RobotParams, limits: Limits) -> float:
    if limits.jerk is not None:
        return limits.jerk
    return motor_acceleration_limit(params, limits) / DEFAULT_JERK_TIME


def _flat(name: str, value: object) -> list[float]:
    a = np.asarray(value, dtype=float)
    if a.size != _AXES:
        raise MotorProfileError(f"{name} must have 6 entries (3 motors x 2 axes), got {a.size}")
    if not np.isfinite(a).all():
        raise MotorProfileError(
            f"{name} is not finite at axis {int(np.argmin(np.isfinite(a.ravel())))}"
        )
    return [float(v) for v in a.ravel()]


def _input(params: RobotParams, limits: Limits) -> InputParameter:
    inp = InputParameter(_AXES)
    inp.max_velocity = [limits.velocity] * _AXES
    inp.max_acceleration = [motor_acceleration_limit(params, limits)] * _AXES
    inp.max_jerk = [_jerk(params, limits)] * _AXES
    return inp


def _calculate(inp: InputParameter) -> Trajectory:
    traj = Trajectory(_AXES)
    try:
        result = Ruckig(_AXES).calculate(inp, traj)
    except RuntimeError as exc:  # ruckig raises RuckigError, a RuntimeError
        raise MotorProfileError(f"ruckig refused the input: {exc}") from None
    if result not in (Result.Working, Result.Finished):
        raise MotorProfileError(f"ruckig could not compute the profile: {result}")
    return traj


def move_motors(
    params: RobotParams,
    limits: Limits,
    current: np.ndarray,
    target: np.ndarray,
    current_velocity: np.ndarray | None = None,
    current_acceleration: np.ndarray | None = None,
) -> MotorProfile:
    """Synchronized time-optimal move of the six motor axes to rest at ``target``.

    Parameters
    ----------
    params : RobotParams
    limits : Limits
    current, target : array_like, shape (3, 2)
        Motor centres, m.
    current_velocity, current_acceleration : array_like, shape (3, 2), optional
        m/s and m/s^2; zero by default.

    Raises
    ------
    MotorProfileError
        Non-finite input, a state beyond the limits ruckig cannot recover from.
    """
    inp = _input(params, limits)
    inp.current_position = _flat("current", current)
    inp.current_velocity = _flat(
        "current_velocity", np.zeros(6) if current_velocity is None else current_velocity
    )
    inp.current_acceleration = _flat(
        "current_acceleration",
        np.zeros(6) if current_acceleration is None else current_acceleration,
    )
    inp.target_position = _flat("target", target)
    traj = _calculate(inp)
    return MotorProfile(
        traj.duration,
        np.asarray(current, dtype=float).reshape(3, 2),
        np.asarray(target, dtype=float).reshape(3, 2),
        traj,
    )


def stopping_profile(
    params: RobotParams,
    limits: Limits,
    position: np.ndarray,
    velocity: np.ndarray,
    acceleration: np.ndarray | None = None,
) -> MotorProfile:
    """Fastest jerk-limited stop of every axis from a state (velocity interface).

    Parameters
    ----------
    params : RobotParams
    limits : Limits
    position, velocity : array_like, shape (3, 2)
        Motor centres (m) and velocities (m/s) when the stop begins.
    acceleration : array_like, shape (3, 2), optional
        m/s^2, zero by default.

    Returns
    -------
    MotorProfile
        Ends at rest; ``target`` is where the motors stop.
    """
    inp = _input(params, limits)
    inp.control_interface = ControlInterface.Velocity
    inp.current_position = _flat("position", position)
    inp.current_velocity = _flat("velocity", velocity)
    inp.current_acceleration = _flat(
        "acceleration", np.zeros(6) if acceleration is None else acceleration
    )
    inp.target_velocity = [0.0] * _AXES
    inp.target_acceleration = [0.0] * _AXES
    traj = _calculate(inp)
    end = np.asarray(traj.at_time(traj.duration)[0]).reshape(3, 2)
    return MotorProfile(traj.duration, np.asarray(position, dtype=float).reshape(3, 2), end, traj)


@dataclass(frozen=True, eq=False)
class TrackingResult:
    """A plan's motor path rebuilt with a jerk limit.

    Attributes
    ----------
    times : ndarray, shape (T,)
        s, at the output cycle; runs past the plan's duration by ``delay``.
    position, velocity, acceleration : ndarray, shape (T, 3, 2)
        The jerk-limited motor states.
    max_deviation : float
        Largest distance from a motor centre of the profile to the plan's path
        of that motor (the nearest planned sample), m.
    delay : float
        How much later than the plan the profile ends, s.
    final_error : float
        Largest distance from the plan's last set-point at the end, m.
    """

    times: np.ndarray
    position: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray
    max_deviation: float
    delay: float
    final_error: float


def jerk_limited_tracking(
    params: RobotParams,
    limits: Limits,
    times: np.ndarray,
    motors: np.ndarray,
    motor_velocity: np.ndarray,
    motor_acceleration: np.ndarray,
    cycle: float = 1e-3,
    segment: float = 0.02,
) -> TrackingResult:
    """The plan's motor path through ruckig, jerk-limited, with the deviation measured.

    The plan's motor states every ``segment`` seconds are waypoints. Between two
    of them ruckig computes the jerk-limited profile from the current state to
    the next waypoint's position, velocity and acceleration, taking at least the
    plan's time for it (``minimum_duration``). Where the jerk limit allows the
    plan's motion the profile meets every waypoint on time; where it does not, a
    segment takes longer and the delay is reported.

    Parameters
    ----------
    params : RobotParams
    limits : Limits
        ``limits.jerk`` must be set.
    times : ndarray, shape (T,)
        Plan sample times, s.
    motors, motor_velocity, motor_acceleration : ndarray, shape (T, 3, 2)
        The plan's motor states.
    cycle : float
        Output period, s.
    segment : float
        Spacing of the waypoints, s.
    """
    if limits.jerk is None:
        raise MotorProfileError("jerk_limited_tracking needs limits.jerk")
    times = np.asarray(times, dtype=float)
    n = len(times)
    flat_p = np.asarray(motors, dtype=float).reshape(n, _AXES)
    flat_v = np.asarray(motor_velocity, dtype=float).reshape(n, _AXES)
    flat_a = np.asarray(motor_acceleration, dtype=float).reshape(n, _AXES)
    marks = uniform_times(float(times[-1]), 1.0 / segment)

    def state(t: float) -> tuple[list[float], list[float], list[float]]:
        return tuple(
            [float(np.interp(t, times, a[:, j])) for j in range(_AXES)]
            for a in (flat_p, flat_v, flat_a)
        )  # type: ignore[return-value]

    inp = _input(params, limits)
    # The plan was validated for velocity and acceleration; give ruckig headroom
    # so that a waypoint at the velocity limit while accelerating stays reachable.
    inp.max_velocity = [max(limits.velocity, float(np.abs(flat_v).max())) * 1.1] * _AXES
    inp.max_acceleration = [
        max(motor_acceleration_limit(params, limits), float(np.abs(flat_a).max())) * 1.1
    ] * _AXES
    inp.current_position, inp.current_velocity, inp.current_acceleration = state(0.0)
    out_t = [0.0]
    out = [np.array(inp.current_position + inp.current_velocity + inp.current_acceleration)]
    clock = 0.0  # time of the profile at the current waypoint
    for t_prev, t_next in itertools.pairwise(marks):
        inp.target_position, inp.target_velocity, inp.target_acceleration = state(t_next)
        inp.minimum_duration = float(t_next - t_prev)
        traj = _calculate(inp)
        for tau in uniform_times(traj.duration, 1.0 / cycle)[1:]:
            p, v, a = traj.at_time(float(tau))
            out_t.append(clock + float(tau))
            out.append(np.array([*p, *v, *a]))
        clock += traj.duration
        inp.current_position = list(inp.target_position)
        inp.current_velocity = list(inp.target_velocity)
        inp.current_acceleration = list(inp.target_acceleration)
    arr = np.array(out)
    pos = arr[:, :6].reshape(-1, 3, 2)
    plan_p = flat_p.reshape(n, 3, 2)
    deviation = 0.0
    for m in range(3):
        d = np.linalg.norm(pos[:, None, m] - plan_p[None, :, m], axis=2).min(axis=1)
        deviation = max(deviation, float(d.max()))
    final = float(np.linalg.norm(pos[-1] - plan_p[-1], axis=1).max())
    return TrackingResult(
        np.array(out_t),
        pos,
        arr[:, 6:12].reshape(-1, 3, 2),
        arr[:, 12:18].reshape(-1, 3, 2),
        deviation,
        float(clock - times[-1]),
        final,
    )
