"""The robot's digital twin: one coupled multibody model that every simulated drive moves.

The three planar motors are coupled through the links and the platform, so the
twin is one object for the whole robot. It integrates the project's forward
dynamics (:mod:`planner.dynamics`: motors, links, platform, gravity and the
motors' friction, ``M u_dot = J^T f - c - g``, eq. 54 of the paper) under the
forces of six simulated drives, one per motor axis.

Interface for simulated controllers
-----------------------------------
A controller (the line-protocol simulator of :mod:`hw_adapter.sim.engine`, or a
simulated CiA 402 drive) gets the port of its motor and uses nothing else::

    twin = RobotTwin(robot, motors, clock=clock)     # motors: (3, 2) m, at rest
    port = twin.motor(i)                             # MotorPort of motor i (axes x, y)
    port.command_position(p, v)   # position loop: target (2,) m, feed-forward (2,) m/s
    port.command_position(p, v, force=f, force_rate=df)  # and a force feed-forward (2,) N, N/s
    port.command_force(f)         # force mode (cyclic torque): (2,) N, clamped at the limit
    port.hold()                   # power off: the brake holds the motor where it is
    port.free()                   # power off, no brake (only friction acts)
    twin.advance(t)               # integrate up to time t (the clock's now by default)
    r = port.read()               # MotorReading at twin.time
    s = port.sample()             # MotorSample: the same t, position, velocity, failed as floats
    r.position, r.velocity        # (2,) m, m/s: the measured motor centre
    r.force, r.saturated          # (2,) N applied, (2,) bool: clamped at the force limit
    r.following_error             # (2,) m, reference - measured (position mode)
    port.tracking()               # TrackingReport since the last port.reset_tracking()
    port.block(axis, True)        # fault injection: jam one axis

``command_position(p, v)`` makes the loop's reference ``p + v (t - t_cmd)``, a
first-order hold of the target, up to ``LoopGains.horizon`` s after the command
time ``t_cmd`` (then ``p + v horizon``, at rest), and without limit before it:
a cyclic synchronous position drive fed once per cycle gets a smooth
reference, a motor whose controller stops commanding stops, and a command
given for a time the twin has not reached yet (a cycle run late) makes the
periods up to it follow its straight-line reconstruction. A new command
replaces the old at once. Commands must be finite (:class:`TwinInputError`); whether a target is
sensible (a jump, a speed) is the controller's business, as on a real drive.

Tracking figures (a :class:`hw_adapter.protocol.TrackingReport`, which the
line protocol's ``TRACK`` reply carries), per axis, since the last
``reset_tracking()``:

* ``peak_following_error`` (2,) m: largest ``|reference - measured|`` at the
  start of a control period, in position mode;
* ``saturated_time`` (2,) s: time the drive's force was clamped at its limit;
* ``peak_force`` (2,) N: largest ``|force|`` applied;
* ``window`` s: time since the reset.

Time
----
The clock is injected (``clock``, s; ``time.monotonic`` by default); the twin's
time is ``clock() - clock()_at_construction`` and :meth:`RobotTwin.now` reads it.
The twin moves only in :meth:`RobotTwin.advance`, in whole periods of ``step``
s up to the time asked (never past the clock), with the targets in force then;
reads never move it. Whoever keeps the drives' cycle calls ``advance`` once per
cycle, in order (the rack's clock thread does, for every cycle, even those it
runs late), so tests drive the twin with a fake clock and no thread. One lock
guards the twin: ports may be used from any thread.

Model
-----
Each axis's drive is a digital PID position loop with velocity feed-forward,
sampled once per ``step`` (its output held over the period, as a drive's
current command is)::

    F = f_ff + kp e + kd (v_ref - v) + ki integral(e),   e = p_ref - p,   |F| <= force_limit

with its poles at ``-w`` (triple) for the axis's tuning inertia ``m``:
``kp = 3 m w^2``, ``kd = 3 m w``, ``ki = m w^3``, ``w = 2 pi bandwidth``. The
integral stops while the force is clamped (no wind-up). ``f_ff`` is the force
feed-forward the controller gives with its target (the host's model of the
motion's inertial forces, a CiA 402 torque offset; zero by default), held like
the target and evaluated at each integration step's middle. The tuning inertia is
by default the diagonal of the motor-space mass matrix ``J^-T M J^-1`` at the
starting pose (what a drive's auto-tuning identifies: 0.6-0.84 kg at the home
pose). An unpowered axis is held by its brake (the motor resting on the
platen) and a jammed axis by the jam: a stiff spring-damper at its anchor. A
brake grips where the motor is, loaded with the motor's share of the robot's
weight (so a robot at rest does not sag when its drives switch off); a jam is
an obstacle where the axis is when it appears.

Integrator: the classical 4th-order Runge-Kutta method, one step per control
period (``step`` = 0.5 ms, 2 kHz, by default). The drive forces are constant
over a period, so the right-hand side is smooth within a step and RK4 keeps
its order; the brake and jam springs (1e5 N/m, 400 N s/m on 0.55-1 kg of
motor-space inertia) and the loop poles (``3 w`` with a 2x inertia mismatch)
keep ``|lambda h|`` below 0.6, well inside RK4's stability interval (2.8).
Semi-implicit Euler would be cheaper per step but first order: at these steps
its phase error would show in the following error, the figure the twin exists
to report. Measured (tests/hw_adapter/test_twin.py): 80 ms of free fall match SciPy's
DOP853 at rtol 1e-10 to 1e-12 m and keep the bodies' energy to 2e-11 of the
kinetic energy; the work of applied forces matches the energy change to 3e-11.
The state is the platform pose and twist; the motor centres are its inverse
kinematics, so the mechanism never drifts open, and the quaternion is
renormalised each step. One step costs about 8 us (a compiled kernel,
:mod:`hw_adapter.sim._twin_kernel`, around the dynamics' own generated code),
and a call into it about 4 us more (the compiled entry point of its one
signature, found at construction: Numba's dispatcher, which types the dozen
arrays of its arguments on every call, took 10 us more); ``benchmarks/bench_twin.py``
measures it.

A pose where a link cannot close, or a singular mass matrix, means the robot hit
a mechanical limit: the twin then stops integrating, holds its last good state
at rest, and reports :attr:`RobotTwin.failure` (and ``MotorReading.failed``).
"""

from __future__ import annotations

import enum
import math
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from hw_adapter.assembly import assembly_of
from hw_adapter.protocol import TrackingReport
from hw_adapter.sim import _twin_kernel as kernel
from hw_adapter.sim.errors import TwinConfigurationError, TwinInputError
from planner.dynamics.model import model_of
from planner.kinematics.geometry import geometry_of
from planner.model.pose import Pose
from planner.robot import Robot

__all__ = [
    "AxisMode",
    "LoopGains",
    "MotorPort",
    "MotorReading",
    "MotorSample",
    "RobotTwin",
    "TwinFailure",
]


class AxisMode(enum.IntEnum):
    """What drives one motor axis."""

    HELD = kernel.MODE_HELD
    """Unpowered; the brake holds it."""
    POSITION = kernel.MODE_POSITION
    """The position loop follows a target."""
    FORCE = kernel.MODE_FORCE
    """The drive applies a commanded force."""
    FREE = kernel.MODE_FREE
    """Unpowered and unbraked."""


@dataclass(frozen=True)
class LoopGains:
    """The position loop of one drive (both axes of a motor alike).

    Attributes
    ----------
    force_limit : float
        Largest force per axis, N (``planner.limits.Limits.force``: 13 N).
    bandwidth : float
        Closed-loop bandwidth for the tuning inertia, Hz.
    inertia : float or None
        Tuning inertia, kg; None: identified per axis from the robot at the
        starting pose.
    horizon : float
        Longest extrapolation of a target by its velocity, s.
    """

    force_limit: float = 13.0
    bandwidth: float = 20.0
    inertia: float | None = None
    horizon: float = 0.002

    def __post_init__(self) -> None:
        for name in ("bandwidth", "horizon"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise TwinConfigurationError(name, f"must be positive and finite, got {v}")
        if not (math.isfinite(self.force_limit) and self.force_limit >= 0):
            raise TwinConfigurationError(
                "force_limit", f"must be non-negative and finite, got {self.force_limit}"
            )
        if self.inertia is not None and not (math.isfinite(self.inertia) and self.inertia > 0):
            raise TwinConfigurationError("inertia", f"must be positive, got {self.inertia}")

    def gains(self, inertia: float) -> tuple[float, float, float]:
        """``(kp, ki, kd)`` in N/m, N/(m s), N s/m for a tuning inertia, kg."""
        w = 2 * math.pi * self.bandwidth
        return 3 * inertia * w * w, inertia * w**3, 3 * inertia * w


@dataclass(frozen=True, eq=False)
class MotorReading:
    """What a drive measures of its motor.

    Attributes
    ----------
    t : float
        Twin time of the measurement, s.
    position, velocity : ndarray, shape (2,)
        Motor centre in N and its velocity, m and m/s.
    force : ndarray, shape (2,)
        Force the drive applied over the last period, N.
    saturated : ndarray of bool, shape (2,)
        The force was clamped at the limit.
    following_error : ndarray, shape (2,)
        Reference minus measured position at the last period's start, m (0 when
        not in position mode).
    reference : ndarray, shape (2,)
        The loop's reference then, m.
    modes : tuple of AxisMode
    failed : bool
        The twin stopped at a mechanical limit (see :attr:`RobotTwin.failure`).
    """

    t: float
    position: np.ndarray
    velocity: np.ndarray
    force: np.ndarray
    saturated: np.ndarray
    following_error: np.ndarray
    reference: np.ndarray
    modes: tuple[AxisMode, AxisMode]
    failed: bool


class MotorSample(NamedTuple):
    """What a drive measures of its motor every cycle, as plain floats (:meth:`MotorPort.sample`).

    The fields of :class:`MotorReading` a drive's cycle needs, without its
    arrays: a controller reads its motor several times per cycle, and 2-vectors
    of NumPy cost more than the arithmetic on them.

    Attributes
    ----------
    t : float
        Twin time of the measurement, s.
    x, y : float
        Motor centre in N, m.
    vx, vy : float
        Its velocity, m/s.
    failed : bool
        The twin stopped at a mechanical limit.
    """

    t: float
    x: float
    y: float
    vx: float
    vy: float
    failed: bool


@dataclass(frozen=True)
class TwinFailure:
    """Why the twin stopped integrating.

    Attributes
    ----------
    t : float
        Twin time, s.
    reason : str
        ``"unreachable"`` (a link cannot close: a mechanical limit) or
        ``"singular"`` (the mass matrix could not be solved).
    motors : tuple of float
        Last good motor centres, m (6 values, x and y per motor).
    """

    t: float
    reason: str
    motors: tuple[float, ...]


Pair = np.ndarray | Sequence[float]
"""Two values (x, y): an array of shape (2,) or a sequence, as a port takes them."""

_FAILURES = {kernel.UNREACHABLE: "unreachable", kernel.SINGULAR: "singular"}


TWIN_FK_TOLERANCE = 1e-7
"""Largest distance of a motor centre from the inverse kinematics of the assembly, m."""


def _initial_pose(robot: Robot, motors: np.ndarray) -> Pose:
    """The assembly of ``motors`` in the robot's IK branch: in the work volume, nearest home."""
    found = assembly_of(robot, motors, robot.home_pose(), TWIN_FK_TOLERANCE)
    if found.pose is None:
        raise TwinConfigurationError(
            "motors", f"no assembly of the robot has its motors at {motors.tolist()}"
        )
    return found.pose


class RobotTwin:
    """The whole robot under six drives; see the module docstring.

    Parameters
    ----------
    robot : Robot
        Parameters and IK branch (the dynamics and friction are the robot's).
    motors : array_like, shape (3, 2), optional
        Motor centres at rest at time 0, m (those of ``pose`` or the home pose
        by default).
    pose : Pose, optional
        Starting pose instead of ``motors``.
    gains : LoopGains or sequence of 3 LoopGains, optional
        Position loop of each motor's drive.
    clock : callable, optional
        Time source, s.
    step : float
        Control period and integration step, s.
    hold_stiffness, hold_damping : float
        Brake and jam spring, N/m and N s/m.
    """

    def __init__(
        self,
        robot: Robot,
        motors: np.ndarray | None = None,
        *,
        pose: Pose | None = None,
        gains: LoopGains | Sequence[LoopGains] = LoopGains(),
        clock: Callable[[], float] = time.monotonic,
        step: float = 5e-4,
        hold_stiffness: float = 1e5,
        hold_damping: float = 400.0,
    ) -> None:
        if not (math.isfinite(step) and 1e-5 <= step <= 5e-3):
            raise TwinConfigurationError("step", f"must be in [10 us, 5 ms], got {step}")
        self.robot = robot
        if motors is not None:
            m = np.asarray(motors, dtype=float).reshape(3, 2)
            start = _initial_pose(robot, m)
        else:
            start = pose if pose is not None else robot.home_pose()
            m = robot.inverse_kinematics(start)
        per_motor = [gains] * 3 if isinstance(gains, LoopGains) else list(gains)
        if len(per_motor) != 3:
            raise TwinConfigurationError("gains", f"one per motor, got {len(per_motor)}")
        self.gains = tuple(per_motor)
        self.step = float(step)
        self._clock = clock
        self._t0 = clock()
        self._k = 0  # periods integrated
        self.lock = threading.RLock()
        self._y = np.concatenate([start.position, start.quaternion, np.zeros(6)])
        self._b = m.reshape(6).copy()
        self._bdot = np.zeros(6)
        self._axes = np.zeros((6, kernel.N_AXIS_COLUMNS))
        self._axes_flat = self._axes.reshape(-1)  # a view: one-index writes are the cheapest
        self._axes[:, kernel.A_MODE] = kernel.MODE_HELD
        self._hold = np.array([hold_stiffness, hold_damping], dtype=float)
        terms = robot.dynamic_terms(start)
        jac = np.asarray(terms.jacobian)
        # At rest the brakes carry gravity: anchors where the springs hold it exactly.
        static = np.linalg.solve(jac.T, np.asarray(terms.gravity))
        self._axes[:, kernel.A_ANCHOR] = self._b + static / hold_stiffness
        self._axes[:, kernel.A_FORCE] = static
        inv = np.linalg.inv(jac)
        tuning = np.diag(inv.T @ np.asarray(terms.mass_matrix) @ inv)
        self._gains = np.zeros((6, kernel.N_GAIN_COLUMNS))
        for a in range(6):
            g = self.gains[a // 2]
            kp, ki, kd = g.gains(g.inertia if g.inertia is not None else float(tuning[a]))
            self._gains[a] = (kp, ki, kd, g.force_limit, g.horizon)
        dyn = model_of(robot.params, robot.mode)
        self._dyn = kernel.DynamicModel(dyn.legs, dyn.inertial, int(dyn.variant), dyn.friction)
        geom = geometry_of(robot.params)
        self._kin = kernel.KinematicModel(
            geom.joints_k,
            geom.yaw,
            int(geom.variant),
            np.asarray(robot.mode, dtype=np.int64),
            float(geom.link_length),
        )
        self._modes = [AxisMode.HELD] * 6
        self._version = 0  # changes whenever a reading could
        self._readings: dict[int, tuple[int, MotorReading]] = {}
        self._samples: tuple[int, tuple[MotorSample, ...]] = (-1, ())
        self._ws = kernel.make_workspace()
        self._ws.jac[:] = jac
        self._ws.g[:] = np.asarray(terms.gravity)
        self.failure: TwinFailure | None = None
        self._advance: Callable[..., tuple[int, int]] = kernel.advance
        self._integrate(0)  # compiles or loads the kernel now, not in the first drive cycle
        self._advance = kernel.entry_point(kernel.advance, self._kernel_args(0))
        self._ports = tuple(MotorPort(self, i) for i in range(3))

    # Time -------------------------------------------------------------------

    def now(self) -> float:
        """The twin's clock, s."""
        return self._clock() - self._t0

    @property
    def time(self) -> float:
        """Time integrated up to, s (at most one ``step`` behind :meth:`now` after a read)."""
        return self._k * self.step

    def advance(self, until: float | None = None) -> None:
        """Integrate every whole period up to ``until`` (:meth:`now` by default), s."""
        with self.lock:
            end = self.now() if until is None else min(until, self.now())
            n = math.floor(end / self.step + 1e-9) - self._k
            if n <= 0:
                return
            if self.failure is None:
                self._integrate(n)
            self._k += n
            self._version += 1

    def _kernel_args(self, n: int) -> tuple[object, ...]:
        return (
            n,
            self.step,
            self.time,
            self._y,
            self._axes,
            self._gains,
            self._hold,
            self._dyn,
            self._kin,
            self._ws,
            self._b,
            self._bdot,
        )

    def _integrate(self, n: int) -> None:
        done, status = self._advance(*self._kernel_args(n))
        if status != kernel.OK:
            self._fail(self.time + done * self.step, _FAILURES[int(status)])

    def skip(self, until: float) -> None:
        """Move the twin's time to ``until`` s without integrating: the robot stood still.

        For a simulation that was paused (not yet started, or stalled past
        catching up); never needed by a controller that keeps up.
        """
        with self.lock:
            self._k = max(self._k, math.floor(until / self.step + 1e-9))
            self._version += 1

    def _fail(self, t: float, reason: str) -> None:
        self._y[7:13] = 0.0
        self._bdot[:] = 0.0
        self.failure = TwinFailure(t, reason, tuple(float(v) for v in self._b))

    # State ------------------------------------------------------------------

    def motor(self, index: int) -> MotorPort:
        """The port of motor ``index`` (0, 1, 2)."""
        if index not in (0, 1, 2):
            raise TwinInputError("motor", f"must be 0, 1 or 2, got {index!r}")
        return self._ports[index]

    @property
    def pose(self) -> Pose:
        """Platform pose at :attr:`time`."""
        with self.lock:
            return Pose.from_quaternion(self._y[0:3].copy(), self._y[3:7].copy())

    @property
    def twist(self) -> np.ndarray:
        """``(v, omega)`` of the platform in N at :attr:`time`, shape (6,), m/s and rad/s."""
        with self.lock:
            return self._y[7:13].copy()

    @property
    def motors(self) -> np.ndarray:
        """Motor centres at :attr:`time`, shape (3, 2), m."""
        with self.lock:
            return self._b.reshape(3, 2).copy()

    @property
    def motor_velocities(self) -> np.ndarray:
        """Motor velocities at :attr:`time`, shape (3, 2), m/s."""
        with self.lock:
            return self._bdot.reshape(3, 2).copy()

    @property
    def forces(self) -> np.ndarray:
        """Forces the drives applied over the last period, shape (3, 2), N."""
        with self.lock:
            return self._axes[:, kernel.A_FORCE].reshape(3, 2).copy()

    # Used by the ports --------------------------------------------------------

    def _set_mode(self, axis: int, mode: AxisMode) -> None:
        self._version += 1
        self._modes[axis] = mode
        row = self._axes[axis]
        old = int(row[kernel.A_MODE])
        if mode is AxisMode.HELD and old != kernel.MODE_HELD:
            # The brake grips where the motor is, carrying its share of the weight.
            row[kernel.A_ANCHOR] = self._b[axis] + self._static_load()[axis] / self._hold[0]
        if mode is AxisMode.POSITION and old != kernel.MODE_POSITION:
            # Bumpless: the loop's integral starts from the force that held the axis.
            ki = self._gains[axis, kernel.G_KI]
            held = self._held_force(axis) if old == kernel.MODE_HELD else row[kernel.A_FORCE]
            row[kernel.A_INTEGRAL] = held / ki if ki > 0 else 0.0
        row[kernel.A_MODE] = int(mode)

    def _held_force(self, axis: int) -> float:
        row = self._axes[axis]
        k, c = self._hold
        return float(-k * (self._b[axis] - row[kernel.A_ANCHOR]) - c * self._bdot[axis])

    def _command_position(
        self,
        motor: int,
        position: tuple[float, float],
        velocity: tuple[float, float],
        at: float,
        force: tuple[float, float] = (0.0, 0.0),
        force_rate: tuple[float, float] = (0.0, 0.0),
    ) -> None:
        with self.lock:
            flat, modes, n = self._axes_flat, self._modes, kernel.N_AXIS_COLUMNS
            for j in range(2):
                a = 2 * motor + j
                if modes[a] is not AxisMode.POSITION:
                    self._set_mode(a, AxisMode.POSITION)
                row = a * n
                flat[row + kernel.A_TARGET_P] = position[j]
                flat[row + kernel.A_TARGET_V] = velocity[j]
                flat[row + kernel.A_TARGET_T] = at
                flat[row + kernel.A_TARGET_F] = force[j]
                flat[row + kernel.A_TARGET_FDOT] = force_rate[j]

    def _command_force(self, motor: int, force: tuple[float, float]) -> None:
        with self.lock:
            for j in range(2):
                a = 2 * motor + j
                self._set_mode(a, AxisMode.FORCE)
                self._axes[a, kernel.A_FORCE_CMD] = force[j]

    def _power_off(self, motor: int, mode: AxisMode) -> None:
        with self.lock:
            for j in range(2):
                self._set_mode(2 * motor + j, mode)

    def _static_load(self) -> np.ndarray:
        """Axis forces that hold the robot against gravity at the last state, (6,) N."""
        jac, g = self._ws.jac, self._ws.g  # the kernel's terms at the state it ended on
        try:
            return np.linalg.solve(jac.T, g)
        except np.linalg.LinAlgError:
            return np.zeros(6)

    def _block(self, axis: int, blocked: bool) -> None:
        with self.lock:
            row = self._axes[axis]
            if blocked and row[kernel.A_BLOCKED] < 0.5:
                row[kernel.A_ANCHOR] = self._b[axis]  # an obstacle right where it is
            row[kernel.A_BLOCKED] = 1.0 if blocked else 0.0

    def _read(self, motor: int) -> MotorReading:
        with self.lock:
            cached = self._readings.get(motor)
            if cached is not None and cached[0] == self._version:
                return cached[1]
            s = slice(2 * motor, 2 * motor + 2)
            rows = self._axes[s]
            reading = MotorReading(
                t=self.time,
                position=self._b[s].copy(),
                velocity=self._bdot[s].copy(),
                force=rows[:, kernel.A_FORCE].copy(),
                saturated=rows[:, kernel.A_SATURATED] > 0.5,
                following_error=rows[:, kernel.A_ERROR].copy(),
                reference=rows[:, kernel.A_REFERENCE].copy(),
                modes=(self._modes[2 * motor], self._modes[2 * motor + 1]),
                failed=self.failure is not None,
            )
            for a in (reading.position, reading.velocity, reading.force, reading.saturated):
                a.setflags(write=False)  # shared by every reader until the twin moves
            self._readings[motor] = (self._version, reading)
            return reading

    def _sample(self, motor: int) -> MotorSample:
        with self.lock:
            version, samples = self._samples
            if version != self._version:  # the three at once: every drive reads its motor
                t, failed = self.time, self.failure is not None
                b, bd = self._b.tolist(), self._bdot.tolist()
                samples = tuple(
                    MotorSample(t, b[a], b[a + 1], bd[a], bd[a + 1], failed) for a in (0, 2, 4)
                )
                self._samples = (self._version, samples)
            return samples[motor]

    def _tracking(self, motor: int, reset: bool) -> TrackingReport:
        with self.lock:
            rows = self._axes[2 * motor : 2 * motor + 2]
            out = TrackingReport(
                window=float(rows[0, kernel.A_WINDOW]),
                peak_following_error=rows[:, kernel.A_PEAK_ERROR].copy(),
                saturated_time=rows[:, kernel.A_SATURATED_TIME].copy(),
                peak_force=rows[:, kernel.A_PEAK_FORCE].copy(),
            )
            if reset:
                for col in (
                    kernel.A_PEAK_ERROR,
                    kernel.A_SATURATED_TIME,
                    kernel.A_PEAK_FORCE,
                    kernel.A_WINDOW,
                ):
                    rows[:, col] = 0.0
            return out


def _pair(name: str, value: object) -> tuple[float, float]:
    """Two finite floats from an array or sequence of two (plain floats: every cycle counts)."""
    if type(value) is tuple and len(value) == 2:  # the controllers' own: checked only
        fx, fy = value
        # x - x is 0.0 for a finite float only (nan for inf and nan).
        if type(fx) is float and type(fy) is float and fx - fx == 0.0 and fy - fy == 0.0:
            return value
    try:
        x, y = value  # type: ignore[misc]
        fx, fy = float(x), float(y)  # type: ignore[has-type]
    except (TypeError, ValueError):
        n = np.asarray(value).size
        raise TwinInputError(name, f"must be 2 numbers, got {n} values") from None
    if not (math.isfinite(fx) and math.isfinite(fy)):
        raise TwinInputError(name, f"must be finite, got [{fx}, {fy}]")
    return fx, fy


class MotorPort:
    """One motor's two axes as its drive sees them (obtained from :meth:`RobotTwin.motor`)."""

    def __init__(self, twin: RobotTwin, index: int) -> None:
        self.twin = twin
        self.index = index

    def command_position(
        self,
        position: Pair,
        velocity: Pair | None = None,
        at: float | None = None,
        force: Pair | None = None,
        force_rate: Pair | None = None,
    ) -> None:
        """Position mode: follow ``position + velocity (t - at)``.

        Parameters
        ----------
        position : array_like, shape (2,)
            Target at time ``at``, m.
        velocity : array_like, shape (2,), optional
            Velocity feed-forward (the target's slope), m/s; zero by default.
        at : float, optional
            Twin time of the target, s (now by default).
        force, force_rate : array_like, shape (2,), optional
            Force feed-forward at ``at`` and its slope, N and N/s (zero by
            default): added to the loop's output, held like the target
            (``force + force_rate (t - at)``, up to the horizon; none after it).

        Raises
        ------
        TwinInputError
            A value is not finite or has the wrong shape.
        """
        p = _pair("position", position)
        v = (0.0, 0.0) if velocity is None else _pair("velocity", velocity)
        t = self.twin.now() if at is None else float(at)
        if not math.isfinite(t):
            raise TwinInputError("at", f"must be finite, got {at}")
        f = (0.0, 0.0) if force is None else _pair("force", force)
        df = (0.0, 0.0) if force_rate is None else _pair("force_rate", force_rate)
        self.twin._command_position(self.index, p, v, t, f, df)

    def command_force(self, force: Pair) -> None:
        """Force mode: apply ``force`` (2,) N (clamped at the force limit)."""
        self.twin._command_force(self.index, _pair("force", force))

    def hold(self) -> None:
        """Power off; the brake holds the motor (carrying the load the drive carried)."""
        self.twin._power_off(self.index, AxisMode.HELD)

    def free(self) -> None:
        """Power off without a brake: only friction acts on the motor."""
        self.twin._power_off(self.index, AxisMode.FREE)

    def block(self, axis: int, blocked: bool = True) -> None:
        """Jam axis ``axis`` (0: x, 1: y) where it is, or release it."""
        if axis not in (0, 1):
            raise TwinInputError("axis", f"must be 0 or 1, got {axis!r}")
        self.twin._block(2 * self.index + axis, blocked)

    def read(self) -> MotorReading:
        """The measured state at :attr:`RobotTwin.time` (call ``advance`` to move time)."""
        return self.twin._read(self.index)

    def sample(self) -> MotorSample:
        """Position, velocity and failure of :meth:`read`, as plain floats (a drive's cycle)."""
        return self.twin._sample(self.index)

    def tracking(self) -> TrackingReport:
        """Tracking figures since the last :meth:`reset_tracking`."""
        return self.twin._tracking(self.index, reset=False)

    def reset_tracking(self) -> TrackingReport:
        """Start a new tracking window; the figures of the one that ends."""
        return self.twin._tracking(self.index, reset=True)
