"""One simulated controller: the protocol, the drive state machine, watchdog, queue, faults.

Thread-safety: :meth:`SimController.feed` (bytes from the host) and
:meth:`SimController.tick` (the clock) may run on different threads; one lock
guards the state. Replies go out through the ``out`` callable given to
:meth:`SimController.attach`, under that lock.
"""

from __future__ import annotations

import bisect
import logging
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from ruckig import ControlInterface, InputParameter, Result, Ruckig, Trajectory

from hw_adapter.errors import ProtocolError, TransportError
from hw_adapter.protocol import (
    PROTOCOL_VERSION,
    Codec,
    DriveState,
    Fault,
    Feedback,
    Kind,
    LineCodec,
    Op,
    Request,
    feedback_fields,
)
from hw_adapter.sim.dynamics import AxisPair, DriveParams

__all__ = ["SimController", "SimSnapshot"]

log = logging.getLogger(__name__)

_REPLY_FAULTS = ("drop", "dup", "late", "reorder")


@dataclass(frozen=True, eq=False)
class SimSnapshot:
    """What a test may look at inside the simulator.

    Attributes
    ----------
    t : float
        Simulator clock, s.
    state : DriveState
    position, velocity : ndarray, shape (2,)
        m, m/s.
    reference : ndarray, shape (2,)
        Position the loop follows, m.
    faults, active_faults : Fault
    homed : bool
    underruns : int
    last_rx : float
        Simulator time of the last set-point from the host, s.
    """

    t: float
    state: DriveState
    position: np.ndarray
    velocity: np.ndarray
    reference: np.ndarray
    faults: Fault
    active_faults: Fault
    homed: bool
    underruns: int
    last_rx: float


class _StopTrajectory:
    """The controller's own jerk-limited stop of its two axes (velocity interface)."""

    def __init__(self, params: DriveParams, p: np.ndarray, v: np.ndarray, a: np.ndarray) -> None:
        inp = InputParameter(2)
        inp.control_interface = ControlInterface.Velocity
        inp.current_position = [float(x) for x in p]
        inp.current_velocity = [float(x) for x in np.clip(v, -10, 10)]
        inp.current_acceleration = [float(x) for x in np.clip(a, -100, 100)]
        inp.target_velocity = [0.0, 0.0]
        inp.target_acceleration = [0.0, 0.0]
        inp.max_velocity = [params.velocity_limit] * 2
        inp.max_acceleration = [params.stop_acceleration] * 2
        inp.max_jerk = [params.stop_jerk] * 2
        self.traj = Trajectory(2)
        try:
            res = Ruckig(2).calculate(inp, self.traj)
        except RuntimeError:
            res = Result.Error
        self.ok = res in (Result.Working, Result.Finished)
        self.hold = np.array(p, dtype=float)
        self.duration = self.traj.duration if self.ok else 0.0

    def at(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        if not self.ok:
            return self.hold, np.zeros(2), np.zeros(2)
        p, v, a = self.traj.at_time(min(max(t, 0.0), self.duration))
        return np.array(p), np.array(v), np.array(a)


class SimController:
    """A simulated two-axis controller.

    Parameters
    ----------
    name : str
    params : DriveParams, optional
    position : array_like, shape (2,)
        Where the motor is at power-up, m (unknown to the host until homed).
    home_position : array_like, shape (2,)
        Where homing leaves it, m.
    clock : callable, optional
        Time source, s (``time.monotonic``).
    codec : Codec, optional

    Attributes
    ----------
    default_watchdog : float
        Watchdog period until the host sets one, s.
    late_delay : float
        Delay of a reply when ``SIM REPLY late`` is injected, s.
    """

    default_watchdog = 0.02
    late_delay = 0.2

    def __init__(
        self,
        name: str = "sim",
        params: DriveParams | None = None,
        position: np.ndarray | tuple[float, float] = (0.0, 0.0),
        home_position: np.ndarray | tuple[float, float] = (0.0, 0.0),
        clock: Callable[[], float] = time.monotonic,
        codec: Codec | None = None,
    ) -> None:
        self.name = name
        self.params = params or DriveParams()
        self.axes = AxisPair(self.params, np.asarray(position, dtype=float))
        self.home_position = np.asarray(home_position, dtype=float)
        self._clock = clock
        self._t0 = clock()
        self._codec_factory = (lambda: codec) if codec is not None else LineCodec
        self._codec: Codec = self._codec_factory()
        self.lock = threading.RLock()
        self._out: Callable[[bytes], None] | None = None
        self._seq = 0
        self.state = DriveState.DISABLED
        self.faults = Fault.NONE
        self.estop_input = False
        self.homed = False
        self.mode = "LIVE"
        self.watchdog = self.default_watchdog
        self._last_t = self.now()
        self.last_rx = self._last_t
        self._ref_p = self.axes.position.copy()
        self._ref_v = np.zeros(2)
        self._ref_a = np.zeros(2)
        self._hold = self.axes.position.copy()
        self._live: tuple[float, np.ndarray, np.ndarray] | None = None
        self._queue_t: list[float] = []
        self._queue_pv: list[tuple[np.ndarray, np.ndarray]] = []
        self._ended = False
        self._run_at: float | None = None
        self._dry_since: float | None = None
        self.underruns = 0
        self._stop: _StopTrajectory | None = None
        self._stop_at = 0.0
        self._stop_fault = Fault.NONE
        self._homing_until: float | None = None
        self._reply_fault: tuple[str, int] = ("", 0)
        self._held: bytes | None = None
        self._mute_until = 0.0
        self.history: list[tuple[float, str]] = []
        """(time, what) of every state change and fault, for tests."""

    # Clock and wiring -------------------------------------------------------

    def now(self) -> float:
        """Simulator time since start, s."""
        return self._clock() - self._t0

    def attach(self, out: Callable[[bytes], None]) -> None:
        """A host connected: replies go to ``out``; receive state restarts."""
        with self.lock:
            self._out = out
            self._codec = self._codec_factory()
            self.last_rx = self.now()

    def detach(self) -> None:
        """The host went away (the watchdog will stop a motion)."""
        with self.lock:
            self._out = None

    # Receive ----------------------------------------------------------------

    def feed(self, data: bytes) -> None:
        """Bytes from the host (the controller's single receive entry point)."""
        with self.lock:
            now = self.now()
            for item in self._codec.decode_requests(data):
                if isinstance(item, ProtocolError):
                    log.debug("%s: %s", self.name, item)
                    continue  # a corrupted request gets no reply: the host times out
                seq, req = item
                if req.op in (Op.LSP, Op.SP, Op.RUN):
                    self.last_rx = now  # only set-points feed the watchdog
                try:
                    self._handle(seq, req, now)
                except (ValueError, IndexError) as exc:
                    self._reply(Kind.ERR, seq, ("ARG", str(exc).replace(" ", "_")[:60]))

    # The state machine ------------------------------------------------------

    def _set_state(self, state: DriveState, why: str = "") -> None:
        if state is not self.state:
            self.history.append((self.now(), f"{state.value} {why}".strip()))
            self.state = state

    def _fault(self, fault: Fault, why: str) -> None:
        """Latch ``fault`` and stop under control (IEC 60204-1 category 1)."""
        new = fault & ~self.faults
        self.faults |= fault
        if new:
            self.history.append((self.now(), f"FAULT {new.name}"))
            self._event("FAULT", f"{int(self.faults):X}", why)
        if self.state in (DriveState.ENABLED, DriveState.MOVING, DriveState.HOMING):
            self._begin_stop(fault)
        elif self.state is DriveState.DISABLED:
            self._set_state(DriveState.FAULT, why)

    def _begin_stop(self, fault: Fault) -> None:
        self._stop = _StopTrajectory(self.params, self._ref_p, self._ref_v, self._ref_a)
        self._stop_at = self.now()
        self._stop_fault = fault
        self._live = None
        self._run_at = None
        self._homing_until = None
        self._set_state(DriveState.STOPPING, fault.name or "STOP")

    def _active(self) -> Fault:
        return Fault.ESTOP_INPUT if self.estop_input else Fault.NONE

    def _handle(self, seq: int, req: Request, now: float) -> None:
        a = req.args
        op = req.op
        st = self.state
        if op is Op.HELLO:
            self._ok(seq, "HELLO", str(PROTOCOL_VERSION), "2", self.name)
        elif op is Op.PING:
            self._ok(seq, "PONG", *a)
        elif op is Op.STATUS:
            self._ok(
                seq,
                "STATUS",
                *feedback_fields(self._feedback(now)),
                "1" if self.homed else "0",
                f"{int(self._active()):X}",
                str(round(self.watchdog * 1e6)),
                self.mode,
            )
        elif op is Op.ENABLE:
            if self.faults or self._active():
                self._err(seq, "FAULT", f"{int(self.faults | self._active()):X}")
            elif st in (DriveState.DISABLED, DriveState.ENABLED):
                self._hold_here()
                self._set_state(DriveState.ENABLED)
                self._ok(seq)
            else:
                self._err(seq, "STATE", st.value)
        elif op is Op.DISABLE:
            if st is not DriveState.FAULT:
                self._set_state(DriveState.DISABLED)
            self._live = None
            self._run_at = None
            self._stop = None
            self._ok(seq)
        elif op is Op.HOME:
            if self.faults or self._active():
                self._err(seq, "FAULT", f"{int(self.faults | self._active()):X}")
            elif st in (DriveState.DISABLED, DriveState.ENABLED):
                self._homing_until = now + self.params.homing_time
                self.homed = False
                self._set_state(DriveState.HOMING)
                self._ok(seq)
            else:
                self._err(seq, "STATE", st.value)
        elif op is Op.WDOG:
            us = int(a[0])
            if not 1000 <= us <= 10_000_000:
                raise ValueError(f"watchdog {us} us out of range")
            self.watchdog = us * 1e-6
            self._ok(seq)
        elif op is Op.MODE:
            mode = str(a[0])
            if mode not in ("LIVE", "BUFFERED"):
                raise ValueError(f"unknown mode {mode}")
            if st in (DriveState.MOVING, DriveState.STOPPING, DriveState.HOMING):
                self._err(seq, "STATE", st.value)
                return
            self.mode = mode
            self._clear_queue()
            self._ok(seq)
        elif op is Op.LSP:
            p = np.array([float(a[0]), float(a[1])])
            v = np.array([float(a[2]), float(a[3])])
            if self.mode != "LIVE":
                self._err(seq, "MODE", self.mode)
            elif not self.homed:
                self._err(seq, "HOMING", "not homed")
            elif st not in (DriveState.ENABLED, DriveState.MOVING):
                self._err(seq, "STATE", st.value)
            else:
                self._live = (now, p, v)
                self._set_state(DriveState.MOVING)
                self._reply(Kind.FB, seq, feedback_fields(self._feedback(now)))
        elif op is Op.SP:
            t = int(a[0]) * 1e-6
            p = np.array([float(a[1]), float(a[2])])
            v = np.array([float(a[3]), float(a[4])])
            if self.mode != "BUFFERED":
                self._err(seq, "MODE", self.mode)
            elif not self.homed:
                self._err(seq, "HOMING", "not homed")
            elif st not in (DriveState.ENABLED, DriveState.MOVING):
                self._err(seq, "STATE", st.value)
            elif self._queue_t and t <= self._queue_t[-1]:
                self._err(seq, "ORDER", f"{a[0]}")
            else:
                self._queue_t.append(t)
                self._queue_pv.append((p, v))
                self._reply(Kind.FB, seq, feedback_fields(self._feedback(now)))
        elif op is Op.RUN:
            if self.mode != "BUFFERED" or st is not DriveState.ENABLED or not self._queue_t:
                self._err(seq, "STATE", f"{st.value}_{self.mode}_{len(self._queue_t)}")
                return
            self._run_at = now + int(a[0]) * 1e-6
            self._dry_since = None
            self._ended = False
            self._set_state(DriveState.MOVING)
            self._ok(seq)
        elif op is Op.CUT:
            t = int(a[0]) * 1e-6
            tau = self._tau(now)
            if tau is not None and t < tau + 0.002:
                self._err(seq, "LATE", f"{round(tau * 1e6)}")
                return
            k = bisect.bisect_left(self._queue_t, t)
            del self._queue_t[k:]
            del self._queue_pv[k:]
            self._ended = False
            self._ok(seq, "CUT", str(a[0]))
        elif op is Op.END:
            self._ended = True
            self._ok(seq)
        elif op is Op.STOP:
            if st in (DriveState.MOVING, DriveState.ENABLED, DriveState.HOMING):
                self._begin_stop(Fault.NONE)
            self._ok(seq)
        elif op is Op.ESTOP:
            self._fault(Fault.ESTOP, "estop_command")
            self._ok(seq)
        elif op is Op.RESET:
            if self._active():
                self._err(seq, "ACTIVE", f"{int(self._active()):X}")
            elif st is DriveState.STOPPING:
                self._err(seq, "STATE", st.value)
            else:
                self.faults = Fault.NONE
                self._set_state(DriveState.DISABLED, "reset")
                self._ok(seq)
        elif op is Op.SIM:
            self._sim(seq, [str(x) for x in a], now)
        else:  # pragma: no cover - Op is exhaustive
            self._err(seq, "OP", op.value)

    def _sim(self, seq: int, a: list[str], now: float) -> None:
        what = a[0] if a else ""
        if what == "BLOCK":
            self.axes.blocked[int(a[1])] = a[2] == "1"
        elif what == "ESTOPIN":
            self.estop_input = a[1] == "1"
            if self.estop_input:
                self._fault(Fault.ESTOP_INPUT, "estop_input")
        elif what == "FAULT":
            self._fault(Fault[a[1]], "injected")
        elif what == "REPLY":
            if a[1] not in _REPLY_FAULTS:
                raise ValueError(f"reply fault {a[1]}")
            self._ok(seq, "SIM", *a)  # the acknowledgement itself is not disturbed
            self._reply_fault = (a[1], int(a[2]))
            return
        elif what == "MUTE":
            self._ok(seq, "SIM", *a)
            self._mute_until = now + int(a[1]) * 1e-3
            return
        else:
            raise ValueError(f"unknown SIM command {what}")
        self._ok(seq, "SIM", *a)

    # Output -----------------------------------------------------------------

    def _feedback(self, now: float) -> Feedback:
        return Feedback(
            t=now,
            traj_t=self._tau(now),
            position=self.axes.position,
            velocity=self.axes.velocity,
            state=self.state,
            faults=self.faults,
            queue=len(self._queue_t),
            underruns=self.underruns,
        )

    def _ok(self, seq: int, *fields: str) -> None:
        self._reply(Kind.OK, seq, tuple(fields))

    def _err(self, seq: int, code: str, detail: str) -> None:
        self._reply(Kind.ERR, seq, (code, detail))

    def _event(self, name: str, *fields: str) -> None:
        self._reply(Kind.EVT, None, (name, *fields))

    def _reply(self, kind: Kind, ack: int | None, fields: tuple[str, ...]) -> None:
        data = self._codec.encode_reply(self._seq, kind, ack, fields)
        self._seq += 1
        if self.now() < self._mute_until:
            return
        what, n = self._reply_fault
        if n > 0 and kind is not Kind.EVT:
            self._reply_fault = (what, n - 1)
            if what == "drop":
                return
            if what == "dup":
                self._write(data)
            elif what == "late":
                timer = threading.Timer(self.late_delay, self._write_locked, (data,))
                timer.daemon = True
                timer.start()
                return
            elif what == "reorder" and self._held is None:
                self._held = data  # sent after the next frame
                return
            else:
                self._reply_fault = (what, n)  # reorder with a frame held: this one goes first
        self._write(data)
        if self._held is not None:
            held, self._held = self._held, None
            self._write(held)

    def _write_locked(self, data: bytes) -> None:
        with self.lock:
            self._write(data)

    def _write(self, data: bytes) -> None:
        out = self._out
        if out is None:
            return
        try:
            out(data)
        except (TransportError, OSError):
            self._out = None  # the host is gone; the watchdog takes over

    # Clock ------------------------------------------------------------------

    def _tau(self, now: float) -> float | None:
        return None if self._run_at is None else now - self._run_at

    def _hold_here(self) -> None:
        self._hold = self.axes.position.copy()
        self._ref_p = self._hold.copy()
        self._ref_v = np.zeros(2)
        self._ref_a = np.zeros(2)

    def _clear_queue(self) -> None:
        self._queue_t.clear()
        self._queue_pv.clear()
        self._ended = False
        self._run_at = None

    def tick(self) -> None:
        """Advance the simulation to the current time (called by the clock thread)."""
        with self.lock:
            now = self.now()
            dt = now - self._last_t
            if dt <= 0:
                return
            self._last_t = now
            self._advance(now, dt)

    def _advance(self, now: float, dt: float) -> None:
        st = self.state
        watched = self.mode == "LIVE" or not self._ended  # a fully queued trajectory may finish
        if st is DriveState.MOVING and watched and now - self.last_rx > self.watchdog:
            self._fault(Fault.WATCHDOG, "no_setpoints")
            st = self.state
        if st is DriveState.HOMING:
            if self._homing_until is not None and now >= self._homing_until:
                self.axes.position = self.home_position.copy()
                self.axes.velocity = np.zeros(2)
                self.homed = True
                self._hold_here()
                self._set_state(DriveState.ENABLED, "homed")
                self._event("HOMED")
            self.axes.step(dt, None)
            return
        if st is DriveState.MOVING:
            if self.mode == "LIVE":
                self._live_reference(now)
            else:
                self._buffered_reference(now)
        elif st is DriveState.STOPPING and self._stop is not None:
            s = now - self._stop_at
            self._ref_p, self._ref_v, self._ref_a = self._stop.at(s)
            if s >= self._stop.duration and np.abs(self.axes.velocity).max() < 1e-3:
                self._stop = None
                self._set_state(DriveState.FAULT if self.faults else DriveState.DISABLED)
                self._event("STOPPED", f"{int(self.faults):X}")
        elif st is DriveState.ENABLED:
            self._ref_p, self._ref_v, self._ref_a = self._hold, np.zeros(2), np.zeros(2)
        if self.state in (DriveState.DISABLED, DriveState.FAULT):
            self.axes.step(dt, None)
            return
        self.axes.step(dt, self._ref_p, self._ref_v, self._ref_a)
        err = np.abs(self._ref_p - self.axes.position).max()
        if err > self.params.following_limit and self.state is not DriveState.STOPPING:
            self._fault(Fault.FOLLOWING, f"following_error_{err:.4f}")

    def _live_reference(self, now: float) -> None:
        if self._live is None:
            return
        t_rx, p, v = self._live
        ahead = min(now - t_rx, 0.002)
        self._ref_a = np.zeros(2)  # no acceleration feed-forward in live mode
        self._ref_p = p + v * ahead
        self._ref_v = v
        self._hold = p

    def _buffered_reference(self, now: float) -> None:
        tau = self._tau(now)
        if tau is None or tau < 0:
            return
        q = self._queue_t
        k = bisect.bisect_right(q, tau)
        # Forget set-points entirely in the past (keep the one before tau).
        if k > 1:
            del q[: k - 1]
            del self._queue_pv[: k - 1]
            k = 1
        if k == 0:
            return  # tau before the first set-point: hold
        if k < len(q):
            t0, t1 = q[0], q[1]
            (p0, v0), (p1, v1) = self._queue_pv[0], self._queue_pv[1]
            h = t1 - t0
            s = (tau - t0) / h
            # Cubic Hermite on positions and velocities.
            h00, h10, h01, h11 = (
                2 * s**3 - 3 * s**2 + 1,
                s**3 - 2 * s**2 + s,
                -2 * s**3 + 3 * s**2,
                s**3 - s**2,
            )
            self._ref_p = h00 * p0 + h10 * h * v0 + h01 * p1 + h11 * h * v1
            d00, d10, d01, d11 = (
                6 * s**2 - 6 * s,
                3 * s**2 - 4 * s + 1,
                -6 * s**2 + 6 * s,
                3 * s**2 - 2 * s,
            )
            self._ref_v = (d00 * p0 + d01 * p1) / h + d10 * v0 + d11 * v1
            self._ref_a = np.zeros(2)
            self._dry_since = None
            return
        p_last, _ = self._queue_pv[-1]
        self._ref_p, self._ref_v, self._ref_a = p_last, np.zeros(2), np.zeros(2)
        if self._ended:
            self._hold = p_last.copy()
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

    def snapshot(self) -> SimSnapshot:
        """The current state (a copy)."""
        with self.lock:
            return SimSnapshot(
                t=self.now(),
                state=self.state,
                position=self.axes.position.copy(),
                velocity=self.axes.velocity.copy(),
                reference=np.array(self._ref_p, dtype=float),
                faults=self.faults,
                active_faults=self._active(),
                homed=self.homed,
                underruns=self.underruns,
                last_rx=self.last_rx,
            )
