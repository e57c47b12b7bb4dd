"""What a simulated drive checks and plans on its own: set-point limits and stops.

Pure functions and small trajectory objects; the state machine that uses them
is :class:`hw_adapter.sim.engine.SimController`. A real drive refuses a target
it cannot follow (CiA 402: the following-error window 0x6065, the software
position limits 0x607D, the maximum profile velocity 0x607F); the simulator
refuses the same, so a host bug shows here before it shows on a robot.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from ruckig import ControlInterface, InputParameter, Result, Ruckig, Trajectory

from hw_adapter.sim.errors import TwinConfigurationError
from hw_adapter.sim.twin import LoopGains

__all__ = [
    "DriveParams",
    "Refusal",
    "StopProfile",
    "check_step",
    "check_target",
]

_POSITION_RESOLUTION = 2e-7
"""Rounding of positions on the wire (7 decimals), m: allowed on top of a step's speed."""


@dataclass(frozen=True)
class DriveParams:
    """Parameters of a simulated two-axis drive (both axes alike).

    Attributes
    ----------
    force_limit : float
        Largest force per axis, N (the paper's motors: about 13 N).
    bandwidth : float
        Position-loop bandwidth, Hz (see :class:`~hw_adapter.sim.twin.LoopGains`).
    velocity_limit : float
        Largest set-point speed per axis, m/s.
    velocity_tolerance : float
        Relative margin on ``velocity_limit`` before a set-point is refused.
    trip_velocity : float
        Measured speed per axis beyond which the drive trips (``DRIVE`` fault), m/s.
    following_limit : float
        The drive's own following-error limit, m: a fault beyond it; a
        motion's first set-point farther than this from the measured position,
        or a live set-point this far from where the stream was heading, is
        refused.
    travel : ((float, float), (float, float)) or None
        Software position limits ``((x_min, x_max), (y_min, y_max))``, m: a
        set-point outside is refused, a motor outside trips a ``LIMIT`` fault.
        None: unlimited.
    stop_acceleration, stop_jerk : float
        Limits of the drive's own controlled stops, m/s^2 and m/s^3.
    homing_time : float
        Duration of the homing sequence, s. Homing references the position
        where the motor is (CiA 402 homing method 37) and does not move it:
        homing the three motors of this parallel robot one after the other by
        moving each to a mark would tilt the platform out of its work volume
        (a 5 cm move of one motor tilts it by up to 90 degrees); the host's
        approach move brings the robot to a plan's start.
    """

    force_limit: float = 13.0
    bandwidth: float = 20.0
    velocity_limit: float = 1.0
    velocity_tolerance: float = 0.05
    trip_velocity: float = 1.5
    following_limit: float = 0.02
    travel: tuple[tuple[float, float], tuple[float, float]] | None = None
    stop_acceleration: float = 15.0
    stop_jerk: float = 750.0
    homing_time: float = 0.05

    def __post_init__(self) -> None:
        for name in (
            "velocity_limit",
            "trip_velocity",
            "following_limit",
            "stop_acceleration",
            "stop_jerk",
            "homing_time",
        ):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise TwinConfigurationError(name, f"must be positive and finite, got {v}")
        if not (math.isfinite(self.velocity_tolerance) and self.velocity_tolerance >= 0):
            raise TwinConfigurationError("velocity_tolerance", "must be non-negative")
        if self.travel is not None:
            for axis, (lo, hi) in enumerate(self.travel):
                if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
                    raise TwinConfigurationError("travel", f"axis {axis}: [{lo}, {hi}] is empty")
        self.loop()  # validates the loop's fields

    def loop(self) -> LoopGains:
        """The position loop the twin runs for this drive."""
        return LoopGains(force_limit=self.force_limit, bandwidth=self.bandwidth)

    @property
    def speed_limit(self) -> float:
        """Largest accepted set-point speed per axis, m/s (limit plus tolerance)."""
        return self.velocity_limit * (1.0 + self.velocity_tolerance)


@dataclass(frozen=True)
class Refusal:
    """Why a set-point is refused: the ``ERR <code> <detail>`` reply.

    Attributes
    ----------
    code : str
        ``LIMIT`` (outside the travel), ``SPEED`` (faster than the limit) or
        ``JUMP`` (beyond the following-error limit from the measured position).
    detail : str
        Axis, value and limit, e.g. ``"x 0.5000000 m from 0.2014214 > 0.0200000"``.
    """

    code: str
    detail: str


_AXES = ("x", "y")


def check_target(
    params: DriveParams,
    position: Sequence[float],
    velocity: Sequence[float],
    origin: Sequence[float] | None = None,
) -> Refusal | None:
    """A target the drive can follow: in travel, not too fast, and no jump.

    Parameters
    ----------
    params : DriveParams
    position, velocity : sequence of float, shape (2,)
        The set-point, m and m/s (finite: the parser refuses the rest).
    origin : sequence of float, shape (2,), optional
        Where the target must be within the following-error limit of, m: the
        measured position for the first set-point of a motion, the stream's
        own extrapolation after it (live mode). None skips the check (a
        buffered set-point after another, see :func:`check_step`).
    """
    travel = params.travel
    if travel is not None:
        for j in (0, 1):
            lo, hi = travel[j]
            if not lo <= position[j] <= hi:
                return Refusal(
                    "LIMIT", f"{_AXES[j]} {position[j]:.7f} outside [{lo:.4f}, {hi:.4f}]"
                )
    limit = params.speed_limit
    for j in (0, 1):
        if abs(velocity[j]) > limit:
            return Refusal("SPEED", f"v{_AXES[j]} {velocity[j]:.6f} > {limit:.6f}")
    if origin is None:
        return None
    for j in (0, 1):
        jump = abs(position[j] - origin[j])
        if jump > params.following_limit:
            return Refusal(
                "JUMP",
                f"{_AXES[j]} {position[j]:.7f} is {jump:.7f} from {origin[j]:.7f} "
                f"> {params.following_limit:.7f}",
            )
    return None


def check_step(
    params: DriveParams, t0: float, p0: Sequence[float], t1: float, p1: Sequence[float]
) -> Refusal | None:
    """Buffered set-points ``(t0, p0)`` then ``(t1, p1)``: a speed the motor may have.

    The mean speed over the step may exceed the limit only by the wire's
    position rounding; ``t1 > t0`` is checked by the caller.
    """
    h = t1 - t0
    allowed = params.speed_limit * h + _POSITION_RESOLUTION
    for j in (0, 1):
        step = abs(p1[j] - p0[j])
        if step > allowed:
            return Refusal(
                "SPEED",
                f"{_AXES[j]} step {step:.7f} in {h * 1e3:.3f} ms > {allowed:.7f}",
            )
    return None


class StopProfile:
    """The drive's own jerk-limited stop of its two axes (velocity interface).

    Parameters
    ----------
    params : DriveParams
    position, velocity : sequence of float, shape (2,)
        The measured state the stop starts from, m and m/s (a drive knows its
        encoder, not the host's target; it starts from zero acceleration).
    """

    def __init__(
        self, params: DriveParams, position: Sequence[float], velocity: Sequence[float]
    ) -> None:
        inp = InputParameter(2)
        inp.control_interface = ControlInterface.Velocity
        inp.current_position = [float(x) for x in position]
        inp.current_velocity = [float(x) for x in np.clip(velocity, -10, 10)]
        inp.current_acceleration = [0.0, 0.0]
        inp.target_velocity = [0.0, 0.0]
        inp.target_acceleration = [0.0, 0.0]
        inp.max_velocity = [max(params.velocity_limit, float(np.abs(velocity).max()))] * 2
        inp.max_acceleration = [params.stop_acceleration] * 2
        inp.max_jerk = [params.stop_jerk] * 2
        self._traj = Trajectory(2)
        try:
            res = Ruckig(2).calculate(inp, self._traj)
        except RuntimeError:
            res = Result.Error
        self.ok = res in (Result.Working, Result.Finished)
        self._hold = (float(position[0]), float(position[1]))
        self.duration = self._traj.duration if self.ok else 0.0

    def at(self, t: float) -> tuple[tuple[float, float], tuple[float, float]]:
        """Position and velocity ``t`` s into the stop, (2,) m and m/s (at rest after it)."""
        if not self.ok:
            return self._hold, (0.0, 0.0)
        p, v, _ = self._traj.at_time(min(max(t, 0.0), self.duration))
        return (float(p[0]), float(p[1])), (float(v[0]), float(v[1]))
