"""The plan: a platform motion with its samples, motor quantities and provenance.

A :class:`Plan` holds the motion the planner computed (:mod:`planner.plan.motion`:
toppra's law along its path, or the optimal-control law), samples of it at
non-decreasing times (a uniform grid and both sides of every knot), everything
a controller or a person needs at each sample, what made it, and the
validation certificate. :meth:`Plan.sample` evaluates the motion at any time
(never interpolating across a knot) and computes the motor quantities from the
robot model; :meth:`Plan.resample` gives samples of the same motion at any
rate. A plan that carries no law (imported, or format version 1) moves by
quintic Hermite interpolation between its samples, and its certificate says so.

Its JSON and binary forms (``to_json``/``from_json``, ``to_bytes``/``from_bytes``)
are in :mod:`planner.plan.io`; the format is versioned (``planar-robot/plan``, 2;
version 1 is read).
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field, replace
from functools import cached_property
from typing import Any

import numpy as np

from planner.kinematics.inverse import Mode
from planner.model.limits import Limits
from planner.model.params import RobotParams
from planner.model.pose import Pose
from planner.plan import io as plan_io
from planner.plan.hermite import HermiteMotion
from planner.plan.io import PLAN_ARRAYS, PlanFormatError
from planner.plan.laws import motion_from_record
from planner.plan.motion import Motion, Side
from planner.plan.sampling import knot_sides, uniform_times
from planner.robot import Robot

__all__ = [
    "PLAN_ARRAYS",
    "Certificate",
    "EndGap",
    "LimitRatio",
    "Plan",
    "PlanFormatError",
    "PlanSample",
]


@dataclass(frozen=True)
class LimitRatio:
    """The largest use of one limit over a plan, in continuous time.

    Attributes
    ----------
    name : str
        ``"force"``, ``"velocity"``, ``"acceleration"``, ``"jerk"``,
        ``"platform_speed"``, ``"platform_angular_speed"``.
    ratio : float
        Largest ``|value| / limit`` the motion reaches (1.0 is exactly at the
        limit), at ``time``.
    time : float
        When it occurs, s.
    axis : str
        Where: ``"motor 1 y"`` for a motor axis, ``"platform"`` otherwise.
    tolerance : float or None
        How far above 1 the ratio may go before the plan is rejected
        (0.001 is 0.1 %); None in certificates written before it was kept.
    bound : float or None
        Upper bound of the ratio between the points checked (see
        :mod:`planner.plan.peaks`); the plan is rejected when it exceeds
        ``1 + tolerance``. None in older certificates.
    """

    name: str
    ratio: float
    time: float
    axis: str
    tolerance: float | None = None
    bound: float | None = None

    @property
    def over(self) -> bool:
        """Whether the limit is exceeded beyond its tolerance (by the bound where known)."""
        value = self.ratio if self.bound is None else self.bound
        return self.tolerance is not None and value > 1.0 + self.tolerance


@dataclass(frozen=True)
class EndGap:
    """How far one end of a plan's motion is from the requested state there.

    Attributes
    ----------
    end : str
        ``"start"`` (t = 0) or ``"goal"`` (t = duration).
    position : float or None
        Distance of the motion's K* from the requested position, m (None:
        no pose was requested at this end).
    rotation : float or None
        Angle of the rotation between the motion's and the requested
        orientation, rad (None: no pose requested).
    velocity : float
        Norm of the difference of the linear velocities (motion minus
        requested, rest when none was given), m/s.
    angular_velocity : float
        Norm of the difference of the angular velocities, rad/s.
    """

    end: str
    position: float | None
    rotation: float | None
    velocity: float
    angular_velocity: float


@dataclass(frozen=True)
class Certificate:
    """What an independent check of a plan found.

    Attributes
    ----------
    rate_hz : float
        Rate of the uniform first pass of the check, Hz (the check adds both
        sides of every knot and refines each segment from its own derivatives).
    ratios : tuple of LimitRatio
        Largest ratio of each limit, in continuous time.
    min_work_volume_margin : float
        Smallest signed margin of the length constraints (table, overlap,
        interference, height) at the points checked, m.
    min_joint_margin : float
        Smallest signed margin of the angular constraints (joint limits), rad.
    min_direct_singularity : float
        Smallest direct-singularity measure (dimensionless).
    min_inverse_singularity : float
        Smallest angle of a link to an inverse singularity, rad.
    binding : str
        Sentence naming the constraint closest to its limit, and where.
    motion : str
        What the motion checked is: the planner's law, or Hermite
        interpolation of samples ("" in older certificates).
    exact : bool or None
        Whether that motion is the planner's own law (None in older certificates).
    points : int
        How many instants were evaluated (0 in older certificates).
    ends : tuple of EndGap
        The motion's ends against the requested ones, where the validation
        was given them (empty otherwise, and in older certificates).
    """

    rate_hz: float
    ratios: tuple[LimitRatio, ...]
    min_work_volume_margin: float
    min_joint_margin: float
    min_direct_singularity: float
    min_inverse_singularity: float
    binding: str
    motion: str = ""
    exact: bool | None = None
    points: int = 0
    ends: tuple[EndGap, ...] = ()

    def ratio(self, name: str) -> LimitRatio:
        """The :class:`LimitRatio` of one limit."""
        for r in self.ratios:
            if r.name == name:
                return r
        raise KeyError(name)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form."""
        return {
            "rate_hz": self.rate_hz,
            "ratios": [vars(r) | {} for r in self.ratios],
            "min_work_volume_margin": self.min_work_volume_margin,
            "min_joint_margin": self.min_joint_margin,
            "min_direct_singularity": self.min_direct_singularity,
            "min_inverse_singularity": self.min_inverse_singularity,
            "binding": self.binding,
            "motion": self.motion,
            "exact": self.exact,
            "points": self.points,
            "ends": [vars(e) | {} for e in self.ends],
        }

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> Certificate:
        """Inverse of :meth:`to_dict` (older certificates without the newer fields too)."""
        exact = d.get("exact")
        return cls(
            rate_hz=float(d["rate_hz"]),
            ratios=tuple(LimitRatio(**r) for r in d["ratios"]),
            min_work_volume_margin=float(d["min_work_volume_margin"]),
            min_joint_margin=float(d["min_joint_margin"]),
            min_direct_singularity=float(d["min_direct_singularity"]),
            min_inverse_singularity=float(d["min_inverse_singularity"]),
            binding=str(d["binding"]),
            motion=str(d.get("motion", "")),
            exact=None if exact is None else bool(exact),
            points=int(d.get("points", 0)),
            ends=tuple(EndGap(**e) for e in d.get("ends", ())),
        )


@dataclass(frozen=True, eq=False)
class PlanSample:
    """The state of a plan at one time or a batch of times (leading ``N``).

    Attributes
    ----------
    t : ndarray, shape () or (N,)
        Time, s.
    pose : Pose
        Platform pose.
    twist : ndarray, shape (6,) or (N, 6)
        ``(v, omega)`` in N, m/s and rad/s.
    accel : ndarray, shape (6,) or (N, 6)
        ``(a, alpha)`` in N, m/s^2 and rad/s^2.
    motors : ndarray, shape (3, 2) or (N, 3, 2)
        Motor centres, m.
    motor_velocity : ndarray, shape (3, 2) or (N, 3, 2)
        m/s.
    motor_acceleration : ndarray, shape (3, 2) or (N, 3, 2)
        m/s^2.
    motor_force : ndarray, shape (3, 2) or (N, 3, 2)
        Force on each motor along x and y of N, N.
    """

    t: np.ndarray
    pose: Pose
    twist: np.ndarray
    accel: np.ndarray
    motors: np.ndarray
    motor_velocity: np.ndarray
    motor_acceleration: np.ndarray
    motor_force: np.ndarray


@dataclass(frozen=True, eq=False)
class Plan:
    """A timed motion of the platform, sampled with the motors' quantities.

    Attributes
    ----------
    times : ndarray, shape (T,)
        Sample times from 0 to the duration, non-decreasing, s. Two samples at
        one time are the two sides of a knot of the motion (the left side
        first): they share the pose and the twist, not the acceleration.
    positions : ndarray, shape (T, 3)
        K* in N, m.
    rotations : ndarray, shape (T, 3, 3)
        K in N.
    twists, accels : ndarray, shape (T, 6)
        ``(v, omega)`` and ``(a, alpha)`` in N.
    motors, motor_velocity, motor_acceleration, motor_force : ndarray, shape (T, 3, 2)
        Motor centres (m), velocities (m/s), accelerations (m/s^2), forces (N).
    method : str
        ``"path"`` (toppra along a geometric path), ``"optimal"`` (CasADi/IPOPT),
        ``"path (optimal failed)"``, ...
    params : RobotParams
        The parameters of the robot it was made for.
    mode : tuple of 3 int
        That robot's IK branch per link.
    limits : Limits
        The limits it was made within.
    stats : dict
        Solver statistics (status, iterations, wall times, grid size, ...).
    versions : dict
        Versions of the packages that made it.
    certificate : Certificate or None
        Set by :func:`planner.plan.validate.validate`.
    law : Motion or None
        The planner's own law; None for a plan that carries none (then
        :attr:`motion` is quintic Hermite between the samples).
    """

    times: np.ndarray
    positions: np.ndarray
    rotations: np.ndarray
    twists: np.ndarray
    accels: np.ndarray
    motors: np.ndarray
    motor_velocity: np.ndarray
    motor_acceleration: np.ndarray
    motor_force: np.ndarray
    method: str
    params: RobotParams
    mode: Mode
    limits: Limits
    stats: dict[str, Any] = field(default_factory=dict)
    versions: dict[str, str] = field(default_factory=dict)
    certificate: Certificate | None = None
    law: Motion | None = None

    def __post_init__(self) -> None:
        shapes = {
            "times": (-1,),
            "positions": (-1, 3),
            "rotations": (-1, 3, 3),
            "twists": (-1, 6),
            "accels": (-1, 6),
            "motors": (-1, 3, 2),
            "motor_velocity": (-1, 3, 2),
            "motor_acceleration": (-1, 3, 2),
            "motor_force": (-1, 3, 2),
        }
        n = None
        for name, shape in shapes.items():
            a = np.array(getattr(self, name), dtype=float)
            if a.ndim != len(shape) or a.shape[1:] != shape[1:]:
                raise PlanFormatError(f"{name} must have shape (T, {shape[1:]}), got {a.shape}")
            if n is None:
                n = a.shape[0]
            elif a.shape[0] != n:
                raise PlanFormatError(f"{name} has {a.shape[0]} samples, times has {n}")
            a.setflags(write=False)
            object.__setattr__(self, name, a)
        if n is None or n < 2:
            raise PlanFormatError("a plan needs at least two samples")
        if not isinstance(self.params, RobotParams):
            raise PlanFormatError(f"params must be a RobotParams, got {type(self.params).__name__}")
        if not isinstance(self.limits, Limits):
            raise PlanFormatError(f"limits must be a Limits, got {type(self.limits).__name__}")
        if self.law is not None and not isinstance(self.law, Motion):
            raise PlanFormatError(f"law must be a Motion, got {type(self.law).__name__}")
        object.__setattr__(self, "mode", tuple(int(m) for m in self.mode))

    # Views ------------------------------------------------------------------

    @property
    def duration(self) -> float:
        """Time of the last sample, s."""
        return float(self.times[-1])

    @property
    def poses(self) -> Pose:
        """All sample poses as one batch."""
        return Pose(self.positions, self.rotations)

    @cached_property
    def motion(self) -> Motion:
        """The motion: the planner's law, or quintic Hermite between the samples.

        Raises
        ------
        PlanFormatError
            A plan without a law whose samples cannot be interpolated (times
            that decrease, or do not span an interval).
        """
        if self.law is not None:
            return self.law
        try:
            return HermiteMotion(
                self.times, self.positions, self.rotations, self.twists, self.accels
            )
        except ValueError as exc:
            raise PlanFormatError(f"the samples cannot be interpolated: {exc}") from None

    def sample_segments(self) -> np.ndarray:
        """The motion's segment of each stored sample (by :func:`knot_sides`), shape (T,)."""
        sides = knot_sides(self.times)
        motion = self.motion
        right = motion.segment_of(self.times, "right")
        left = motion.segment_of(self.times, "left")
        return np.where(sides > 0, right, left)

    def with_certificate(self, certificate: Certificate) -> Plan:
        """Copy with the certificate set."""
        return replace(self, certificate=certificate)

    def with_stats(self, **stats: Any) -> Plan:
        """Copy with entries added to ``stats``."""
        return replace(self, stats={**self.stats, **stats})

    def robot_model(self) -> Robot:
        """The :class:`~planner.robot.Robot` this plan was made for."""
        return Robot(self.params, self.mode)

    def made_for(self, robot: Robot) -> bool:
        """Whether this plan was made for ``robot``: the same parameters and IK mode."""
        return self.mode == robot.mode and self.params.to_dict() == robot.params.to_dict()

    # The motion at any time ------------------------------------------------

    def sample(self, t: float | np.ndarray, side: Side = "right") -> PlanSample:
        """The plan's state at time(s) ``t``, s (clipped to ``[0, duration]``).

        The motion is evaluated at ``t`` (:attr:`motion`); the motor positions,
        velocities, accelerations and forces are computed from it with the
        robot model, so the sample is self-consistent.

        Parameters
        ----------
        t : float or ndarray, shape (N,)
        side : {"right", "left"}
            At a time exactly on a knot, the acceleration of the segment
            starting there (right, the default) or ending there (left); any
            other value is a ``ValueError`` (never silently one of them).

        Returns
        -------
        PlanSample
            Without a leading dimension for a scalar ``t``.

        Raises
        ------
        ValueError
            ``t`` not finite, or ``side`` neither ``"left"`` nor ``"right"``.
        """
        ts = np.atleast_1d(np.asarray(t, dtype=float))
        if not np.isfinite(ts).all():
            raise ValueError("sample times must be finite")
        ts = np.clip(ts, 0.0, self.duration)
        smp = self._samples(ts, self.motion.segment_of(ts, side))
        if np.ndim(t) == 0:
            return PlanSample(
                smp.t[0],
                smp.pose[0],
                smp.twist[0],
                smp.accel[0],
                smp.motors[0],
                smp.motor_velocity[0],
                smp.motor_acceleration[0],
                smp.motor_force[0],
            )
        return smp

    def _samples(self, t: np.ndarray, segment: np.ndarray) -> PlanSample:
        state = self.motion.state(t, segment=segment)
        robot = self.robot_model()
        motors, vel, acc = robot.motor_state(state.pose, state.twist, state.accel)
        force = robot.inverse_dynamics(state.pose, state.twist, state.accel)
        return PlanSample(t, state.pose, state.twist, state.accel, motors, vel, acc, force)

    def resample(self, rate_hz: float) -> Plan:
        """Samples of the same motion on the uniform grid at ``rate_hz`` (Hz).

        The grid is :func:`planner.plan.sampling.uniform_times` (ending exactly
        at the duration); a grid time on a knot takes the knot's right side.
        The result carries this plan's motion, so its own :meth:`sample` is
        this plan's motion too. The certificate is dropped: validate again.
        """
        times = uniform_times(self.duration, rate_hz)
        motion = self.motion
        segment = motion.segment_of(times, "right")
        segment[-1] = motion.segments - 1
        smp = self._samples(times, segment)
        return Plan(
            times=times,
            positions=smp.pose.position,
            rotations=smp.pose.rotation,
            twists=smp.twist,
            accels=smp.accel,
            motors=smp.motors,
            motor_velocity=smp.motor_velocity,
            motor_acceleration=smp.motor_acceleration,
            motor_force=smp.motor_force,
            method=self.method,
            params=self.params,
            mode=self.mode,
            limits=self.limits,
            stats={**self.stats, "resampled_hz": rate_hz},
            versions=self.versions,
            law=motion,
        )

    # Serialization ------------------------------------------------------------

    def to_dict(self) -> dict[str, Any]:
        """Versioned JSON-ready form (see :mod:`planner.plan.io`)."""
        return plan_io.to_dict(self._record())

    def to_json(self) -> str:
        """JSON text of :meth:`to_dict`; NaN and infinity are refused."""
        return json.dumps(self.to_dict(), allow_nan=False)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> Plan:
        """Plan from :meth:`to_dict` output; raises :class:`PlanFormatError`."""
        return cls._of(plan_io.from_dict(d))

    @classmethod
    def from_json(cls, text: str | bytes) -> Plan:
        """Plan from JSON text; raises :class:`PlanFormatError`."""
        return cls._of(plan_io.from_json(text))

    def to_bytes(self) -> bytes:
        """Compact binary form (``.npz``: arrays bit for bit, metadata as JSON)."""
        return plan_io.to_bytes(self._record())

    @classmethod
    def from_bytes(cls, data: bytes) -> Plan:
        """Inverse of :meth:`to_bytes`; raises :class:`PlanFormatError`."""
        return cls._of(plan_io.from_bytes(data))

    def to_record(self) -> plan_io.PlanRecord:
        """The plan's content as plain fields (arrays, metadata), for a process boundary.

        A :class:`~planner.plan.io.PlanRecord` pickles with its arrays raw, which
        is much cheaper than :meth:`to_bytes` (compressed) between processes of
        one machine; :meth:`from_record` rebuilds and re-checks the plan.
        """
        return self._record()

    @classmethod
    def from_record(cls, record: plan_io.PlanRecord) -> Plan:
        """Inverse of :meth:`to_record`; raises :class:`PlanFormatError`."""
        return cls._of(record)

    def _record(self) -> plan_io.PlanRecord:
        return plan_io.PlanRecord(
            arrays={name: getattr(self, name) for name in PLAN_ARRAYS},
            method=self.method,
            params=self.params,
            mode=self.mode,
            limits=self.limits,
            stats=self.stats,
            versions=self.versions,
            certificate=None if self.certificate is None else self.certificate.to_dict(),
            motion=None if self.law is None else self.law.to_record(),
        )

    @classmethod
    def _of(cls, record: plan_io.PlanRecord) -> Plan:
        try:
            certificate = (
                None if record.certificate is None else Certificate.from_dict(record.certificate)
            )
        except (KeyError, TypeError, ValueError) as exc:
            raise PlanFormatError(f"malformed certificate: {exc}") from None
        try:
            law = None if record.motion is None else motion_from_record(record.motion)
        except (TypeError, ValueError, IndexError) as exc:
            raise PlanFormatError(f"malformed motion: {exc}") from None
        return cls(
            **record.arrays,
            method=record.method,
            params=record.params,
            mode=record.mode,
            limits=record.limits,
            stats=record.stats,
            versions=record.versions,
            certificate=certificate,
            law=law,
        )
