"""One simulated controller: the protocol, the drive state machine, watchdog, queue, faults.

A :class:`SimController` drives one motor of a :class:`~hw_adapter.sim.twin.RobotTwin`
through its :class:`~hw_adapter.sim.twin.MotorPort`: it commands the position
loop's target (or the brake) and measures the motor, so what the host sees is
the robot's own coupled dynamics under the drive's force limit.

The requests it understands are the table ``COMMANDS`` at the end of this
module, one row per row of docs/protocol.md: the operation, its arguments
(parsed strictly by :mod:`hw_adapter.sim.commands`) and its handler. A request
that fits no row, or whose arguments do not parse, gets ``ERR OP`` or
``ERR ARG``; nothing a host sends can raise out of :meth:`SimController.feed`.

Thread-safety: :meth:`SimController.feed` (bytes from the host) and
:meth:`SimController.tick` (the clock) may run on different threads; one lock
guards the state, and is taken before the twin's own lock.

Cost: a controller handles about 3000 requests and 1000 cycles per second of a
buffered motion, so its state is plain floats and tuples, not 2-vectors of
NumPy (whose every operation costs a microsecond: the arithmetic is the same,
operation for operation, and gives the same bits), and it reads its motor as a
:class:`~hw_adapter.sim.twin.MotorSample`.
"""

from __future__ import annotations

import bisect
import enum
import logging
import threading
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from hw_adapter.controller import StreamMode
from hw_adapter.errors import ProtocolError
from hw_adapter.protocol import (
    PROTOCOL_VERSION,
    BadRequest,
    Codec,
    DriveState,
    Fault,
    Kind,
    LineCodec,
    Op,
    Request,
    TrackingReport,
    feedback_values,
    tracking_fields,
)
from hw_adapter.sim.commands import (
    Arg,
    ArgumentError,
    Signature,
    choice,
    flag,
    integer,
    number,
    token,
)
from hw_adapter.sim.drive import (
    DriveParams,
    Refusal,
    StopProfile,
    check_step,
    check_target,
)
from hw_adapter.sim.replies import ReplyChannel, ReplyFault
from hw_adapter.sim.twin import MotorPort, MotorSample

__all__ = ["COMMANDS", "SIM_COMMANDS", "Command", "SimController", "SimSnapshot"]

log = logging.getLogger(__name__)

_TOUCHING = (DriveState.ENABLED, DriveState.MOVING, DriveState.HOMING)
Vec = tuple[float, float]
"""A 2-vector (x, y) as plain floats."""
_ZERO: Vec = (0.0, 0.0)
HISTORY_LENGTH = 1000
"""State changes and faults a simulated controller remembers, at least (the oldest are
dropped in blocks: a long-lived mock adapter would otherwise grow by about 12 per
execution)."""
"""States in which the drive is powered and following its own reference."""


class InjectableFault(enum.StrEnum):
    """Faults ``SIM FAULT <name>`` may latch (the e-stop input has ``SIM ESTOPIN``)."""

    WATCHDOG = "WATCHDOG"
    FOLLOWING = "FOLLOWING"
    ESTOP = "ESTOP"
    UNDERRUN = "UNDERRUN"
    DRIVE = "DRIVE"
    LIMIT = "LIMIT"


@dataclass(frozen=True, eq=False)
class SimSnapshot:
    """What a test may look at inside the simulator.

    Attributes
    ----------
    t : float
        Simulator clock, s.
    state : DriveState
    position, velocity : ndarray, shape (2,)
        Measured, m and m/s.
    force : ndarray, shape (2,)
        Applied by the drive, N.
    saturated : ndarray of bool, shape (2,)
    reference : ndarray, shape (2,)
        Position the loop follows, m.
    faults, active_faults : Fault
    homed : bool
    underruns : int
    last_rx : float
        Simulator time of the last accepted set-point from the host, s.
    """

    t: float
    state: DriveState
    position: np.ndarray
    velocity: np.ndarray
    force: np.ndarray
    saturated: np.ndarray
    reference: np.ndarray
    faults: Fault
    active_faults: Fault
    homed: bool
    underruns: int
    last_rx: float


class SimController:
    """A simulated two-axis controller of one motor of a twin.

    Parameters
    ----------
    port : MotorPort
        The motor it drives; its twin's clock is the controller's clock.
    name : str
    params : DriveParams, optional
    codec : Codec, optional

    Attributes
    ----------
    default_watchdog : float
        Watchdog period until the host sets one, s.
    """

    default_watchdog = 0.02

    def __init__(
        self,
        port: MotorPort,
        name: str = "sim",
        params: DriveParams | None = None,
        codec: Codec | None = None,
    ) -> None:
        self.port = port
        self.name = name
        self.params = params or DriveParams()
        self._codec_factory: Callable[[], Codec] = (
            (lambda: codec) if codec is not None else LineCodec
        )
        self._codec: Codec = self._codec_factory()
        self.lock = threading.RLock()
        self._replies = ReplyChannel(self.lock, self.now)
        self._sample: MotorSample = port.sample()  # the last measurement taken
        start = (self._sample.x, self._sample.y)
        self.state = DriveState.DISABLED
        self.faults = Fault.NONE
        self.estop_input = False
        self.homed = False
        self.mode = StreamMode.LIVE
        self.watchdog = self.default_watchdog
        self._now = self.now()
        self.last_rx = self._now
        self._ref_p: Vec = start
        self._ref_v: Vec = _ZERO
        self._ref_f: Vec = _ZERO  # force feed-forward while MOVING, N
        self._ref_df: Vec = _ZERO  # its slope, N/s
        self._hold: Vec = start
        self._live: tuple[float, Vec, Vec, Vec] | None = None
        self._queue_t: list[float] = []
        self._queue_pv: list[tuple[Vec, Vec]] = []
        self._queue_f: list[Vec] = []  # the force feed-forward of each
        self._queue_rx: list[float] = []  # when each arrived: a cycle sees only those before it
        self._ended_at: float | None = None  # when END arrived
        self._run_at: float | None = None
        self._dry_since: float | None = None
        self.underruns = 0
        self._stop: StopProfile | None = None
        self._stop_at = 0.0
        self._homing_until: float | None = None
        self._refuse_next: tuple[int, str] = (0, "")  # SIM REFUSE: how many more, with what code
        self.history: list[tuple[float, str]] = []
        """(time, what) of the latest state changes and faults (at least
        :data:`HISTORY_LENGTH`), for tests."""
        port.hold()

    def _remember(self, what: str) -> None:
        """Add ``what`` at the drive's time to :attr:`history`, dropping the oldest block."""
        self.history.append((self._now, what))
        if len(self.history) > 2 * HISTORY_LENGTH:
            del self.history[:HISTORY_LENGTH]

    # Clock and wiring -------------------------------------------------------

    def now(self) -> float:
        """Simulator time (the twin's clock), s."""
        return self.port.twin.now()

    def attach(self, out: Callable[[bytes], None]) -> None:
        """A host connected: replies go to ``out``; receive state restarts.

        A connection is not a set-point: it does not feed the watchdog (a
        status probe after the host died must not keep a motion going).
        """
        with self.lock:
            self._replies.attach(out)
            self._codec = self._codec_factory()
            self._now = self.now()

    def detach(self) -> None:
        """The host went away (the watchdog will stop a motion)."""
        with self.lock:
            self._replies.detach()

    def block(self, axis: int, blocked: bool = True) -> None:
        """Jam axis ``axis`` (0: x, 1: y) of the motor, or free it (fault injection)."""
        self.port.block(axis, blocked)

    def mute(self, duration: float) -> None:
        """Send nothing for ``duration`` s (fault injection, as ``SIM MUTE``)."""
        with self.lock:
            self._replies.mute(duration)

    # Receive ----------------------------------------------------------------

    def feed(self, data: bytes, at: float | None = None) -> None:
        """Bytes from the host (the controller's single receive entry point).

        ``at`` is their arrival time, s (the clock's now by default): a rack
        hands them over once the drive cycles due by then have run
        (:meth:`SimRack.deliver`), maybe later than they came.

        Never raises: a corrupted frame gets no reply (the host times out), a
        well-framed bad request gets ``ERR``, and an error of the simulator
        itself gets ``ERR INTERNAL`` and a log record.
        """
        with self.lock:
            self._now = self.now() if at is None else at
            for item in self._codec.decode_requests(data):
                if isinstance(item, ProtocolError):
                    log.debug("%s: %s", self.name, item)
                    continue
                if isinstance(item, BadRequest):
                    self._err(item.seq, item.code, item.detail)
                    continue
                seq, req = item
                try:
                    self._handle(seq, req, self._now)
                except ArgumentError as exc:
                    self._err(seq, "ARG", str(exc))
                except Exception as exc:  # the server must outlive a simulator bug
                    log.exception("%s: %s failed", self.name, req.op.value)
                    self._err(seq, "INTERNAL", type(exc).__name__)

    def _handle(self, seq: int, req: Request, now: float) -> None:
        command = COMMANDS.get(req.op)
        if command is None:
            self._err(seq, "OP", f"{req.op.value} is not served by this controller")
            return
        args = command.signature.parse(req.args)
        command.handler(self, seq, now, *args)

    # Handlers (one per row of COMMANDS) ---------------------------------------

    def _hello(self, seq: int, now: float) -> None:
        self._ok(seq, "HELLO", str(PROTOCOL_VERSION), "2", self.name)

    def _ping(self, seq: int, now: float, nonce: str) -> None:
        self._ok(seq, "PONG", nonce)

    def _status(self, seq: int, now: float) -> None:
        self._ok(
            seq,
            "STATUS",
            *self._feedback_fields(),
            "1" if self.homed else "0",
            f"{int(self._active()):X}",
            str(round(self.watchdog * 1e6)),
            self.mode.value,
        )

    def _enable(self, seq: int, now: float) -> None:
        if self._refused_unless_idle(seq):
            return
        self._hold_here()
        self._set_state(DriveState.ENABLED)
        self.port.command_position(self._hold)
        self._ok(seq)

    def _disable(self, seq: int, now: float) -> None:
        if self.state is not DriveState.FAULT:
            self._set_state(DriveState.DISABLED)
        self._power_off()
        self._ok(seq)

    def _home(self, seq: int, now: float) -> None:
        if self._refused_unless_idle(seq):
            return
        self._hold_here()  # homing references the position where the motor is
        self._homing_until = now + self.params.homing_time
        self.homed = False
        self._set_state(DriveState.HOMING)
        self._ok(seq)

    def _wdog(self, seq: int, now: float, us: int) -> None:
        self.watchdog = us * 1e-6
        self._ok(seq)

    def _mode(self, seq: int, now: float, mode: StreamMode) -> None:
        if self.state in (DriveState.MOVING, DriveState.STOPPING, DriveState.HOMING):
            self._err(seq, "STATE", self.state.value)
            return
        self.mode = mode
        self._clear_queue()
        self._ok(seq)

    def _lsp(
        self,
        seq: int,
        now: float,
        x: float,
        y: float,
        vx: float,
        vy: float,
        fx: float = 0.0,
        fy: float = 0.0,
    ) -> None:
        if self._refused_for_setpoints(seq, StreamMode.LIVE) or self._refused_as_injected(seq):
            return
        p, v = (x, y), (vx, vy)
        start: Vec
        if self._live is not None and self.state is DriveState.MOVING:
            t_rx, p_last, v_last, _ = self._live  # the stream must continue where it was going
            dt = now - t_rx
            start = (p_last[0] + v_last[0] * dt, p_last[1] + v_last[1] * dt)
        else:  # the first set-point of a motion must start where the motor is
            m = self._measured()
            start = (m.x, m.y)
        refusal = check_target(self.params, p, v, start)
        if refusal is not None:
            self._refuse(seq, refusal)
            return
        self.last_rx = now  # only accepted set-points feed the watchdog
        self._live = (now, p, v, (fx, fy))
        self._start_moving()
        self._reply(Kind.FB, seq, self._feedback_fields())

    def _sp(
        self,
        seq: int,
        now: float,
        t_us: int,
        x: float,
        y: float,
        vx: float,
        vy: float,
        fx: float = 0.0,
        fy: float = 0.0,
    ) -> None:
        if self._refused_for_setpoints(seq, StreamMode.BUFFERED) or self._refused_as_injected(seq):
            return
        t = t_us * 1e-6
        p, v = (x, y), (vx, vy)
        tau = None if self._run_at is None else now - self._run_at
        queue_t = self._queue_t
        if queue_t and t <= queue_t[-1]:
            self._err(seq, "ORDER", f"{t_us} not after {round(queue_t[-1] * 1e6)}")
            return
        if tau is not None and t < tau:
            self._err(seq, "LATE", f"{t_us} before {round(tau * 1e6)}")
            return
        if queue_t:  # the step from the previous set-point must be one a motor can make
            refusal = check_target(self.params, p, v) or check_step(
                self.params, queue_t[-1], self._queue_pv[-1][0], t, p
            )
        else:  # the first set-point of a trajectory must start where the motor is
            m = self._measured()
            refusal = check_target(self.params, p, v, (m.x, m.y))
        if refusal is not None:
            self._refuse(seq, refusal)
            return
        self.last_rx = now
        queue_t.append(t)
        self._queue_pv.append((p, v))
        self._queue_f.append((fx, fy))
        self._queue_rx.append(now)
        self._reply(Kind.FB, seq, self._feedback_fields())

    def _run(self, seq: int, now: float, delay_us: int) -> None:
        if (
            self.mode is not StreamMode.BUFFERED
            or self.state is not DriveState.ENABLED
            or not self._queue_t
        ):
            self._err(seq, "STATE", f"{self.state.value}_{self.mode.value}_{len(self._queue_t)}")
            return
        self.last_rx = now
        self._run_at = now + delay_us * 1e-6
        self._dry_since = None
        self._ended_at = None
        self._start_moving()
        self._ok(seq)

    def _cut(self, seq: int, now: float, t_us: int) -> None:
        t = t_us * 1e-6
        tau = self._tau(now)
        if tau is not None and t < tau + 0.002:
            self._err(seq, "LATE", f"{round(tau * 1e6)}")
            return
        k = bisect.bisect_left(self._queue_t, t)
        del self._queue_t[k:]
        del self._queue_pv[k:]
        del self._queue_f[k:]
        del self._queue_rx[k:]
        self._ended_at = None
        self._ok(seq, "CUT", str(t_us))

    def _end(self, seq: int, now: float) -> None:
        self._ended_at = now
        self._ok(seq)

    def _stop_command(self, seq: int, now: float) -> None:
        if self.state in _TOUCHING:
            self._begin_stop(Fault.NONE)
        self._ok(seq)

    def _estop(self, seq: int, now: float) -> None:
        self._fault(Fault.ESTOP, "estop_command")
        self._ok(seq)

    def _reset(self, seq: int, now: float) -> None:
        if self._active():
            self._err(seq, "ACTIVE", f"{int(self._active()):X}")
        elif self.state is DriveState.STOPPING:
            self._err(seq, "STATE", self.state.value)
        else:
            self.faults = Fault.NONE
            self._set_state(DriveState.DISABLED, "reset")
            self._ok(seq)

    def _track(self, seq: int, now: float) -> None:
        self._ok(seq, *tracking_fields(self.tracking()))

    def _sim(self, seq: int, now: float, what: str, *rest: str) -> None:
        sub = SIM_COMMANDS.get(what)
        if sub is None:
            raise ArgumentError("what", f"{what[:32]!r} is not one of {', '.join(SIM_COMMANDS)}")
        args = sub.signature.parse(tuple(rest))
        sub.handler(self, seq, now, *args)

    def _sim_block(self, seq: int, now: float, axis: int, blocked: bool) -> None:
        self.block(axis, blocked)
        self._ok(seq, "SIM", "BLOCK", str(axis), "1" if blocked else "0")

    def _sim_estop_input(self, seq: int, now: float, asserted: bool) -> None:
        self.estop_input = asserted
        if asserted:
            self._fault(Fault.ESTOP_INPUT, "estop_input")
        self._ok(seq, "SIM", "ESTOPIN", "1" if asserted else "0")

    def _sim_fault(self, seq: int, now: float, fault: InjectableFault) -> None:
        self._fault(Fault[fault.value], "injected")
        self._ok(seq, "SIM", "FAULT", fault.value)

    def _sim_reply(self, seq: int, now: float, fault: ReplyFault, count: int) -> None:
        self._ok(seq, "SIM", "REPLY", fault.value, str(count))  # not itself disturbed
        self._replies.inject(fault, count)

    def _sim_refuse(self, seq: int, now: float, count: int, code: str) -> None:
        self._refuse_next = (count, code)
        self._ok(seq, "SIM", "REFUSE", str(count), code)

    def _sim_mute(self, seq: int, now: float, ms: int) -> None:
        self._ok(seq, "SIM", "MUTE", str(ms))
        self.mute(ms * 1e-3)

    # Refusals ---------------------------------------------------------------

    def _active(self) -> Fault:
        return Fault.ESTOP_INPUT if self.estop_input else Fault.NONE

    def _refused_unless_idle(self, seq: int) -> bool:
        """Refuse (True) unless fault-free and ``DISABLED`` or ``ENABLED``."""
        if self.faults or self._active():
            self._err(seq, "FAULT", f"{int(self.faults | self._active()):X}")
        elif self.state not in (DriveState.DISABLED, DriveState.ENABLED):
            self._err(seq, "STATE", self.state.value)
        else:
            return False
        return True

    def _refused_for_setpoints(self, seq: int, mode: StreamMode) -> bool:
        if self.mode is not mode:
            self._err(seq, "MODE", self.mode.value)
        elif not self.homed:
            self._err(seq, "HOMING", "not homed")
        elif self.state not in (DriveState.ENABLED, DriveState.MOVING):
            self._err(seq, "STATE", self.state.value)
        else:
            return False
        return True

    def _refused_as_injected(self, seq: int) -> bool:
        """``SIM REFUSE``: refuse (True) this set-point, as a drive refusing it would."""
        count, code = self._refuse_next
        if count <= 0:
            return False
        self._refuse_next = (count - 1, code)
        self._refuse(seq, Refusal(code, f"injected ({count - 1} more to refuse)"))
        return True

    def _refuse(self, seq: int, refusal: Refusal) -> None:
        self._remember(f"REFUSED {refusal.code} {refusal.detail}")
        self._err(seq, refusal.code, refusal.detail)

    # The state machine ------------------------------------------------------

    def _set_state(self, state: DriveState, why: str = "") -> None:
        if state is not self.state:
            self._remember(f"{state.value} {why}".strip())
            self.state = state

    def _start_moving(self) -> None:
        if self.state is not DriveState.MOVING:
            self._ref_f, self._ref_df = _ZERO, _ZERO
        if self.state is DriveState.ENABLED:
            self.port.reset_tracking()  # a motion starts: a new tracking window
        self._set_state(DriveState.MOVING)

    def _fault(self, fault: Fault, why: str) -> None:
        """Latch ``fault`` and stop under control (IEC 60204-1 category 1)."""
        new = fault & ~self.faults
        self.faults |= fault
        if new:
            self._remember(f"FAULT {new.name}")
            self._event("FAULT", f"{int(self.faults):X}", why)
        if self.state in _TOUCHING:
            self._begin_stop(fault)
        elif self.state is DriveState.DISABLED:
            self._set_state(DriveState.FAULT, why)

    def _begin_stop(self, fault: Fault) -> None:
        """The drive's own controlled stop, from the measured state."""
        m = self._measured()
        position, velocity = (m.x, m.y), (m.vx, m.vy)
        self._stop = StopProfile(self.params, position, velocity)
        self._stop_at = self._now
        self._ref_p, self._ref_v = position, velocity
        self.port.command_position(position, velocity, at=m.t)  # at once, not next cycle
        self._live = None
        self._run_at = None
        self._homing_until = None
        self._set_state(DriveState.STOPPING, fault.name or "STOP")

    def _trip(self, fault: Fault, why: str) -> None:
        """Category 0: power off at once (the brake stops the motor), fault latched."""
        self.faults |= fault
        self._remember(f"FAULT {fault.name} {why}")
        self._event("FAULT", f"{int(self.faults):X}", why)
        self._power_off()
        self._set_state(DriveState.FAULT, why)
        self._event("STOPPED", f"{int(self.faults):X}")

    def _power_off(self) -> None:
        self._live = None
        self._run_at = None
        self._stop = None
        self._homing_until = None
        self.port.hold()

    # Output -----------------------------------------------------------------

    def _measured(self) -> MotorSample:
        self._sample = self.port.sample()
        return self._sample

    def _feedback_fields(self) -> tuple[str, ...]:
        """The ``FB`` payload: the last drive cycle's measurement, and its time."""
        m = self._measured()
        return feedback_values(
            m.t,
            None if self._run_at is None else m.t - self._run_at,
            m.x,
            m.y,
            m.vx,
            m.vy,
            self.state,
            self.faults,
            len(self._queue_t),
            self.underruns,
        )

    def tracking(self) -> TrackingReport:
        """Tracking figures of the current window (see :class:`TrackingReport`)."""
        return self.port.tracking()

    def _ok(self, seq: int, *fields: str) -> None:
        self._reply(Kind.OK, seq, tuple(fields))

    def _err(self, seq: int, code: str, detail: str) -> None:
        self._reply(Kind.ERR, seq, (code, detail))

    def _event(self, name: str, *fields: str) -> None:
        self._reply(Kind.EVT, None, (name, *fields))

    def _reply(self, kind: Kind, ack: int | None, fields: tuple[str, ...]) -> None:
        self._replies.send(self._codec, kind, ack, fields)

    # Clock ------------------------------------------------------------------

    def _tau(self, now: float) -> float | None:
        return None if self._run_at is None else now - self._run_at

    def _hold_here(self) -> None:
        m = self._measured()
        self._hold = (m.x, m.y)
        self._ref_p = self._hold
        self._ref_v = _ZERO

    def _clear_queue(self) -> None:
        self._queue_t.clear()
        self._queue_pv.clear()
        self._queue_f.clear()
        self._queue_rx.clear()
        self._ended_at = None
        self._run_at = None

    def tick(self, t: float | None = None) -> None:
        """One drive cycle at time ``t`` (the clock's now by default), s.

        :meth:`command`, then the twin up to ``t``, then :meth:`supervise`. A
        rack with several controllers on one twin runs the three steps for all
        of them in turn instead.
        """
        now = self.now() if t is None else t
        self.command(now)
        self.port.twin.advance(now)
        self.supervise(now)

    def command(self, t: float) -> None:
        """First half of the cycle at ``t``, s: the watchdog, then the reference for ``t``."""
        with self.lock:
            self._now = t
            self._watch(t)
            self._follow(t)

    def supervise(self, t: float) -> None:
        """Second half of the cycle at ``t``, s (the twin moved up to ``t``): the protections."""
        with self.lock:
            self._now = t
            self._supervise(self._measured())

    def _watch(self, now: float) -> None:
        ended = self._ended_at is not None and self._ended_at <= now
        watched = self.mode is StreamMode.LIVE or not ended  # a queued trajectory may end
        if self.state is DriveState.MOVING and watched and now - self.last_rx > self.watchdog:
            self._fault(Fault.WATCHDOG, "no_setpoints")

    def _follow(self, now: float) -> None:
        """Set the reference of the state the drive is in, and command it."""
        st = self.state
        if st is DriveState.HOMING and self._homing_until is not None:
            self._ref_p, self._ref_v = self._hold, _ZERO
            if now >= self._homing_until:
                self._homing_until = None
                self.homed = True
                self._set_state(DriveState.ENABLED, "homed")
                self._event("HOMED")
        elif st is DriveState.MOVING:
            if self.mode is StreamMode.LIVE:
                self._live_reference(now)
            else:
                self._buffered_reference(now)
        elif st is DriveState.STOPPING and self._stop is not None:
            s = now - self._stop_at
            self._ref_p, self._ref_v = self._stop.at(s)
            m = self._sample
            if s >= self._stop.duration and max(abs(m.vx), abs(m.vy)) < 1e-3:
                self._stop = None
                self._set_state(DriveState.FAULT if self.faults else DriveState.DISABLED)
                self._event("STOPPED", f"{int(self.faults):X}")
                self.port.hold()
                return
        elif st is DriveState.ENABLED:
            self._ref_p, self._ref_v = self._hold, _ZERO
        st = self.state
        if st is DriveState.DISABLED or st is DriveState.FAULT:
            return
        if st is DriveState.MOVING:
            self.port.command_position(
                self._ref_p, self._ref_v, at=now, force=self._ref_f, force_rate=self._ref_df
            )
        else:
            self.port.command_position(self._ref_p, self._ref_v, at=now)

    def _supervise(self, m: MotorSample) -> None:
        """The drive's own protections, on the measured state."""
        st = self.state
        if st is DriveState.DISABLED or st is DriveState.FAULT:
            if m.failed and not self.faults & Fault.LIMIT:
                self._fault(Fault.LIMIT, "mechanical_limit")
            return
        p = self.params
        speed = max(abs(m.vx), abs(m.vy))
        if m.failed:
            self._trip(Fault.LIMIT, "mechanical_limit")
        elif speed > p.trip_velocity:
            self._trip(Fault.DRIVE, f"overspeed_{speed:.3f}")
        elif p.travel is not None and _outside(p.travel, p.following_limit, m.x, m.y):
            self._trip(Fault.LIMIT, "travel_limit_switch")
        else:
            ref = self._ref_p  # both at this cycle's time
            err = max(abs(ref[0] - m.x), abs(ref[1] - m.y))
            if err <= p.following_limit:
                return
            if self.state is DriveState.STOPPING:
                self._trip(Fault.FOLLOWING, f"following_error_{err:.4f}_while_stopping")
            else:
                self._fault(Fault.FOLLOWING, f"following_error_{err:.4f}")

    def _live_reference(self, now: float) -> None:
        if self._live is None:
            return
        t_rx, p, v, f = self._live
        ahead = min(now - t_rx, 0.002)
        self._ref_p = (p[0] + v[0] * ahead, p[1] + v[1] * ahead)
        self._ref_v = v
        self._ref_f, self._ref_df = f, _ZERO
        self._hold = p

    def _buffered_reference(self, now: float) -> None:
        if self._run_at is None:
            return
        tau = now - self._run_at
        if tau < 0:
            return
        q = self._queue_t
        # Only set-points received by this cycle's time count (a cycle run late
        # must not see the future), then the one at or before tau and the next.
        n = bisect.bisect_right(self._queue_rx, now)
        k = bisect.bisect_right(q, tau, 0, n)
        if k > 1:  # forget set-points entirely in the past (keep the one before tau)
            del q[: k - 1]
            del self._queue_pv[: k - 1]
            del self._queue_f[: k - 1]
            del self._queue_rx[: k - 1]
            n -= k - 1
            k = 1
        if k == 0:
            return  # tau before the first set-point: hold
        if k < n:
            t0, t1 = q[0], q[1]
            self._ref_p, self._ref_v = _hermite(t0, t1, *self._queue_pv[0], *self._queue_pv[1], tau)
            # The force feed-forward: linear between the two set-points.
            f0, f1 = self._queue_f[0], self._queue_f[1]
            h, dt = t1 - t0, tau - t0
            dfx, dfy = (f1[0] - f0[0]) / h, (f1[1] - f0[1]) / h
            self._ref_df = (dfx, dfy)
            self._ref_f = (f0[0] + dfx * dt, f0[1] + dfy * dt)
            self._dry_since = None
            return
        p_last, _ = self._queue_pv[n - 1]
        self._ref_p, self._ref_v = p_last, _ZERO
        self._ref_f, self._ref_df = _ZERO, _ZERO
        ended = self._ended_at is not None and self._ended_at <= now and n == len(q)
        if ended:
            self._hold = p_last
            self._clear_queue()
            self._set_state(DriveState.ENABLED, "done")
            self._event("DONE")
            return
        if self._dry_since is None:
            self._dry_since = now
            self.underruns += 1
            self._event("UNDERRUN", str(self.underruns))
        elif now - self._dry_since > self.watchdog:
            self._fault(Fault.UNDERRUN, "queue_empty")

    def idle(self) -> bool:
        """Whether the passing of time changes nothing this drive does (see :meth:`SimRack.tick`).

        True when it is disabled or faulted with no stop under way, or enabled
        and holding with no set-point queued or streaming, no start pending and
        no homing under way.
        """
        with self.lock:
            if self._stop is not None or self._homing_until is not None:
                return False
            if self.state in (DriveState.DISABLED, DriveState.FAULT):
                return True
            return (
                self.state is DriveState.ENABLED
                and not self._queue_t
                and self._run_at is None
                and self._live is None
            )

    def snapshot(self) -> SimSnapshot:
        """The current state (a copy)."""
        with self.lock:
            self._measured()
            m = self.port.read()
            return SimSnapshot(
                t=m.t,
                state=self.state,
                position=m.position,
                velocity=m.velocity,
                force=m.force,
                saturated=m.saturated,
                reference=np.array(self._ref_p, dtype=float),
                faults=self.faults,
                active_faults=self._active(),
                homed=self.homed,
                underruns=self.underruns,
                last_rx=self.last_rx,
            )


def _outside(
    travel: tuple[tuple[float, float], tuple[float, float]], margin: float, x: float, y: float
) -> bool:
    """Whether ``(x, y)`` m is farther than ``margin`` m outside the ``travel`` limits."""
    (x_lo, x_hi), (y_lo, y_hi) = travel
    return not x_lo - margin <= x <= x_hi + margin or not y_lo - margin <= y <= y_hi + margin


def _hermite(t0: float, t1: float, p0: Vec, v0: Vec, p1: Vec, v1: Vec, t: float) -> tuple[Vec, Vec]:
    """Cubic Hermite interpolation of positions and velocities at ``t`` in ``[t0, t1]``.

    Per axis, operation for operation what the same formula on 2-vectors of
    NumPy computes (the same bits).
    """
    h = t1 - t0
    s = (t - t0) / h
    s2, s3 = s**2, s**3
    h00, h10, h01, h11 = 2 * s3 - 3 * s2 + 1, s3 - 2 * s2 + s, -2 * s3 + 3 * s2, s3 - s2
    d00, d10, d01, d11 = 6 * s2 - 6 * s, 3 * s2 - 4 * s + 1, -6 * s2 + 6 * s, 3 * s2 - 2 * s
    a, b = h10 * h, h11 * h
    (p0x, p0y), (v0x, v0y), (p1x, p1y), (v1x, v1y) = p0, v0, p1, v1
    p = (
        h00 * p0x + a * v0x + h01 * p1x + b * v1x,
        h00 * p0y + a * v0y + h01 * p1y + b * v1y,
    )
    v = (
        (d00 * p0x + d01 * p1x) / h + d10 * v0x + d11 * v1x,
        (d00 * p0y + d01 * p1y) / h + d10 * v0y + d11 * v1y,
    )
    return p, v


# The protocol, one row per request (docs/protocol.md) -----------------------

Handler = Callable[..., None]


@dataclass(frozen=True)
class Command:
    """A request the controller understands: its arguments and what it does."""

    signature: Signature
    handler: Handler


_X, _Y = Arg("x", number), Arg("y", number)
_VX, _VY = Arg("vx", number), Arg("vy", number)
_F = (Arg("fx", number), Arg("fy", number))
_TIME_US = integer(0, 2**31 - 1)

COMMANDS: dict[Op, Command] = {
    Op.HELLO: Command(Signature(), SimController._hello),
    Op.PING: Command(Signature((Arg("nonce", token),)), SimController._ping),
    Op.STATUS: Command(Signature(), SimController._status),
    Op.ENABLE: Command(Signature(), SimController._enable),
    Op.DISABLE: Command(Signature(), SimController._disable),
    Op.HOME: Command(Signature(), SimController._home),
    Op.WDOG: Command(Signature((Arg("us", integer(1000, 10_000_000)),)), SimController._wdog),
    Op.MODE: Command(Signature((Arg("mode", choice(StreamMode)),)), SimController._mode),
    Op.LSP: Command(Signature((_X, _Y, _VX, _VY), optional=_F), SimController._lsp),
    Op.SP: Command(
        Signature((Arg("t_us", _TIME_US), _X, _Y, _VX, _VY), optional=_F), SimController._sp
    ),
    Op.RUN: Command(Signature((Arg("delay_us", integer(0, 10_000_000)),)), SimController._run),
    Op.CUT: Command(Signature((Arg("t_us", _TIME_US),)), SimController._cut),
    Op.END: Command(Signature(), SimController._end),
    Op.STOP: Command(Signature(), SimController._stop_command),
    Op.ESTOP: Command(Signature(), SimController._estop),
    Op.RESET: Command(Signature(), SimController._reset),
    Op.TRACK: Command(Signature(), SimController._track),
    Op.SIM: Command(Signature((Arg("what", token),), rest=True), SimController._sim),
}
"""Every request: its arguments and handler. ``SIM`` takes a sub-command from ``SIM_COMMANDS``."""

SIM_COMMANDS: dict[str, Command] = {
    "BLOCK": Command(
        Signature((Arg("axis", integer(0, 1)), Arg("blocked", flag))), SimController._sim_block
    ),
    "ESTOPIN": Command(Signature((Arg("asserted", flag),)), SimController._sim_estop_input),
    "FAULT": Command(Signature((Arg("name", choice(InjectableFault)),)), SimController._sim_fault),
    "REPLY": Command(
        Signature((Arg("fault", choice(ReplyFault)), Arg("n", integer(1, 1000)))),
        SimController._sim_reply,
    ),
    "MUTE": Command(Signature((Arg("ms", integer(1, 60_000)),)), SimController._sim_mute),
    "REFUSE": Command(
        Signature((Arg("n", integer(0, 1000)), Arg("code", token))), SimController._sim_refuse
    ),
}
"""Fault injection (simulator only)."""
