"""One two-axis controller: the :class:`Controller` interface and its protocol implementation.

:class:`Controller` is what the rest of the adapter uses; :class:`ProtocolController`
implements it over an injected :class:`~hw_adapter.transport.Transport` and
:class:`~hw_adapter.protocol.Codec`, so that serial, TCP, the simulator and the
in-process mock all run the same code.
"""

from __future__ import annotations

import contextlib
import enum
import logging
import time
from abc import ABC, abstractmethod
from collections.abc import Callable
from types import TracebackType

import numpy as np

from hw_adapter.errors import CommandRejectedError, ControllerFaultError, ReplyTimeoutError
from hw_adapter.link import Link, LinkStats, SetpointRefusal
from hw_adapter.protocol import (
    PROTOCOL_VERSION,
    Codec,
    DriveState,
    Event,
    Fault,
    Feedback,
    Op,
    StatusReport,
    TrackingReport,
)
from hw_adapter.transport import Transport

__all__ = ["Controller", "ProtocolController", "StreamMode"]

log = logging.getLogger(__name__)


class StreamMode(enum.StrEnum):
    """How set-points reach a controller."""

    LIVE = "LIVE"
    """One set-point per host cycle, applied on arrival."""
    BUFFERED = "BUFFERED"
    """Time-stamped set-points queued ahead, executed on the controller's clock."""


def _acknowledged() -> None:
    """The wait of a request already answered, or of none: returns at once."""


def _us(seconds: float) -> int:
    return round(seconds * 1e6)


class Controller(ABC):
    """One two-axis controller driving one planar motor.

    Connect with ``with controller:`` (or :meth:`connect` / :meth:`close`);
    leaving the block disconnects. Positions are the motor centre in N, m.

    Attributes
    ----------
    feedback_clock : bool
        Whether :attr:`Feedback.t <hw_adapter.protocol.Feedback>` is the
        controller's own free-running clock (the time of the drive cycle that
        measured), so the host can tell how old a measurement was when it
        arrived (:func:`hw_adapter.execution.supervision.staleness`). False:
        a count the host keeps (a CANopen SYNC counter), not evidence.
    """

    name: str
    feedback_clock: bool = False

    @abstractmethod
    def connect(self) -> None:
        """Open the link and check the protocol version."""

    @property
    def concurrent_connect(self) -> bool:
        """Whether :meth:`connect` may run on a thread of its own while the others connect.

        True only for a controller whose connection shares nothing with the
        robot's other controllers (not a bus, not a simulator):
        :meth:`RobotDriver.connect <hw_adapter.driver.RobotDriver.connect>`
        then connects it at the same time as them, so that unreachable
        controllers cost one connect timeout, not one each. False here.
        """
        return False

    def connecting(self) -> contextlib.AbstractContextManager[object]:
        """A context held while the robot's controllers are tried, one after another.

        :meth:`RobotDriver.connect <hw_adapter.driver.RobotDriver.connect>`
        holds it so that what they share (a CAN bus) stays open between them,
        whichever fails. Nothing here.
        """
        return contextlib.nullcontext()

    @abstractmethod
    def close(self) -> None:
        """Disconnect (the controller's watchdog stops it if it was moving)."""

    def __enter__(self) -> Controller:
        self.connect()
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()

    @abstractmethod
    def check(self) -> None:
        """Raise an error stored by the receive side (a broken link)."""

    @abstractmethod
    def enable(self) -> None:
        """Power the drive; it holds its position."""

    @abstractmethod
    def disable(self) -> None:
        """Remove power."""

    @abstractmethod
    def home(self, timeout: float | None = None) -> None:
        """Run the homing sequence and wait until it is done, s."""

    @abstractmethod
    def status(self) -> StatusReport:
        """Full status (asks the controller)."""

    def faults(self) -> Fault:
        """Latched faults (asks the controller)."""
        return self.status().feedback.faults

    @abstractmethod
    def reset(self) -> None:
        """Clear latched faults; refused (CommandRejectedError, code ACTIVE) while one persists."""

    @abstractmethod
    def stop(self) -> None:
        """The controller's own controlled stop, then disable."""

    @abstractmethod
    def estop(self) -> None:
        """Software e-stop: controlled stop, disable, latch the ESTOP fault."""

    @abstractmethod
    def configure(self, mode: StreamMode, watchdog: float) -> None:
        """Choose the set-point mode and the watchdog period, s."""

    @abstractmethod
    def send_live(
        self, position: np.ndarray, velocity: np.ndarray, force: np.ndarray | None = None
    ) -> int:
        """One live set-point; does not wait.

        Parameters
        ----------
        position, velocity : ndarray, shape (2,)
            m and m/s (velocity feed-forward).
        force : ndarray, shape (2,), optional
            Force feed-forward, N (:attr:`hw_adapter.safety.SetpointTrack.forces`);
            a controller without a force offset ignores it.

        Returns
        -------
        int
            Sequence number of the frame.
        """

    @abstractmethod
    def send_buffered(
        self, t: float, position: np.ndarray, velocity: np.ndarray, force: np.ndarray | None = None
    ) -> int:
        """Queue one set-point at trajectory time ``t``, s; does not wait (as :meth:`send_live`)."""

    @abstractmethod
    def run(self, delay: float) -> None:
        """Start executing the queue ``delay`` s from now (trajectory time 0 then)."""

    def send_barrier(self) -> Callable[[], object]:
        """Send a request answered only after everything sent before it; wait later.

        :class:`~hw_adapter.driver.RobotDriver` waits on the three before a
        RUN, so that each RUN reaches a controller that has taken in its
        queue's fill (a busy controller would see its RUN late, and start late).
        This default has nothing to wait for.

        Returns
        -------
        callable
            Waits for the answer (its return value is the reply, if any).
        """
        return _acknowledged

    def send_run(self, delay: float) -> Callable[[], object]:
        """:meth:`run` in two halves: send now, wait for the acknowledgement later.

        :class:`~hw_adapter.driver.RobotDriver` sends all three before waiting
        for any, so that controllers which start ``delay`` after a RUN arrives
        start together. This default waits at once (a controller whose start is
        scheduled on a shared clock, such as a CANopen bus's SYNC, needs no more).

        Returns
        -------
        callable
            Waits for the acknowledgement; raises what :meth:`run` raises.
        """
        self.run(delay)
        return _acknowledged

    @abstractmethod
    def cut(self, t: float) -> None:
        """Drop queued set-points at trajectory times >= ``t``, s."""

    @abstractmethod
    def end(self) -> None:
        """Mark the end of the queued trajectory (draining after it is no underrun)."""

    @abstractmethod
    def poll(self) -> None:
        """Ask for feedback without waiting (when no set-point is due); see :meth:`feedback`."""

    @abstractmethod
    def feedback(self) -> tuple[Feedback, float] | None:
        """Newest measured state and the host time it arrived (``time.monotonic``), or None."""

    @abstractmethod
    def events(self) -> list[tuple[float, Event]]:
        """Unsolicited events since the last call."""

    @abstractmethod
    def take_refusal(self) -> SetpointRefusal | None:
        """The first set-point refused after it was sent, since the last call; clears it.

        Never waits (the real-time loops call it every cycle). A controller that
        checks set-points before they leave the host raises
        :class:`~hw_adapter.errors.CommandRejectedError` from :meth:`send_live` /
        :meth:`send_buffered` instead, and has nothing to keep here.
        """

    @property
    @abstractmethod
    def stats(self) -> LinkStats:
        """Counters of the link."""

    def tracking(self) -> TrackingReport | None:
        """The drive's own tracking figures of its last motion; None if it reports none."""
        return None

    def unread(self) -> int:
        """Bytes of its replies that came and wait, unread, for the host's receive thread.

        0 where that cannot be told. A reply that waits is the host's delay,
        not the controller's silence (see :func:`hw_adapter.execution.supervision.judge`).
        """
        return 0


class ProtocolController(Controller):
    """A :class:`Controller` speaking a codec over a transport (both injected).

    Parameters
    ----------
    transport : Transport
    name : str
    codec : Codec, optional
        The line protocol of docs/protocol.md by default.

    Attributes
    ----------
    home_timeout : float
        Longest homing, s.
    poll_interval : float
        Status polling period while waiting for homing or a stop, s.
    barrier_timeout : float
        Longest wait for the answer to :meth:`send_barrier`, s: the time a
        controller may take to take in a queue's fill.
    """

    home_timeout = 10.0
    poll_interval = 0.01
    barrier_timeout = 2.0
    feedback_clock = True  # FB <t_us> is the controller's clock (docs/protocol.md)

    def __init__(self, transport: Transport, name: str = "controller", codec: Codec | None = None):
        self.name = name
        self.link = Link(transport, codec, name)
        self.info: tuple[str, ...] = ()

    @property
    def aliases(self) -> tuple[str, ...]:
        """The names its errors may carry: its own, and its transport's (``tcp://host:port``)."""
        return (self.name, self.link.transport.name)

    def connect(self) -> None:
        """Open the link and say HELLO; see :meth:`Controller.connect`."""
        self.link.open()
        try:
            reply = self.link.request(Op.HELLO)
            fields = reply.payload
            assert isinstance(fields, tuple)
            if len(fields) < 2 or fields[0] != "HELLO" or int(fields[1]) != PROTOCOL_VERSION:
                raise CommandRejectedError(
                    self.name, "HELLO", "VERSION", f"controller answered {fields!r}"
                )
            self.info = fields
        except BaseException:
            self.link.close()
            raise
        log.info("%s: connected (%s)", self.name, " ".join(self.info))

    @property
    def concurrent_connect(self) -> bool:
        """Its transport is :attr:`~hw_adapter.transport.Transport.independent` (TCP, serial)."""
        return self.link.transport.independent

    def close(self) -> None:
        """See :meth:`Controller.close`."""
        self.link.close()

    def check(self) -> None:
        """See :meth:`Controller.check`."""
        self.link.check()

    def enable(self) -> None:
        """See :meth:`Controller.enable`."""
        self.link.request(Op.ENABLE)

    def disable(self) -> None:
        """See :meth:`Controller.disable`."""
        self.link.request(Op.DISABLE)

    def home(self, timeout: float | None = None) -> None:
        """See :meth:`Controller.home`.

        Raises
        ------
        ReplyTimeoutError
            Homing did not finish in time.
        ControllerFaultError
            The controller faulted while homing.
        """
        limit = self.home_timeout if timeout is None else timeout
        self.link.request(Op.HOME)
        deadline = time.monotonic() + limit
        while time.monotonic() < deadline:
            st = self.status()
            if st.feedback.faults:
                raise ControllerFaultError(self.name, st.feedback.faults.names())
            if st.homed and st.feedback.state is not DriveState.HOMING:
                return
            time.sleep(self.poll_interval)
        raise ReplyTimeoutError(self.name, "HOME", -1, limit)

    def status(self) -> StatusReport:
        """See :meth:`Controller.status`."""
        reply = self.link.request(Op.STATUS)
        assert isinstance(reply.payload, StatusReport)
        return reply.payload

    def reset(self) -> None:
        """See :meth:`Controller.reset`."""
        self.link.request(Op.RESET)

    def stop(self) -> None:
        """See :meth:`Controller.stop`."""
        self.link.request(Op.STOP)

    def estop(self) -> None:
        """See :meth:`Controller.estop`."""
        self.link.request(Op.ESTOP)

    def configure(self, mode: StreamMode, watchdog: float) -> None:
        """See :meth:`Controller.configure`."""
        self.link.request(Op.MODE, mode.value)
        self.link.request(Op.WDOG, _us(watchdog))

    def send_live(
        self, position: np.ndarray, velocity: np.ndarray, force: np.ndarray | None = None
    ) -> int:
        """See :meth:`Controller.send_live` (``LSP``; ``<fx> <fy>`` when ``force`` is given)."""
        return self.link.post(Op.LSP, *_setpoint_args(position, velocity, force))

    def send_buffered(
        self, t: float, position: np.ndarray, velocity: np.ndarray, force: np.ndarray | None = None
    ) -> int:
        """See :meth:`Controller.send_buffered` (``SP``, ``<fx> <fy>`` as for ``LSP``)."""
        return self.link.post(Op.SP, _us(t), *_setpoint_args(position, velocity, force))

    def run(self, delay: float) -> None:
        """See :meth:`Controller.run`."""
        self.link.request(Op.RUN, _us(delay))

    def send_barrier(self) -> Callable[[], object]:
        """See :meth:`Controller.send_barrier`: a ``PING``, answered in order."""
        return self.link.ask(Op.PING, "barrier", timeout=self.barrier_timeout)

    def send_run(self, delay: float) -> Callable[[], object]:
        """See :meth:`Controller.send_run`: the controller starts ``delay`` after RUN arrives."""
        return self.link.ask(Op.RUN, _us(delay))

    def cut(self, t: float) -> None:
        """See :meth:`Controller.cut`."""
        self.link.request(Op.CUT, _us(t))

    def end(self) -> None:
        """See :meth:`Controller.end`."""
        self.link.request(Op.END)

    def poll(self) -> None:
        """See :meth:`Controller.poll`."""
        self.link.post(Op.STATUS)

    def feedback(self) -> tuple[Feedback, float] | None:
        """See :meth:`Controller.feedback`."""
        return self.link.latest()

    def events(self) -> list[tuple[float, Event]]:
        """See :meth:`Controller.events`."""
        return self.link.events()

    def take_refusal(self) -> SetpointRefusal | None:
        """See :meth:`Controller.take_refusal` (an ``ERR`` answering ``LSP`` or ``SP``)."""
        return self.link.take_refusal()

    @property
    def stats(self) -> LinkStats:
        """See :meth:`Controller.stats`."""
        return self.link.stats

    def unread(self) -> int:
        """See :meth:`Controller.unread` (what waits in its transport)."""
        return self.link.transport.unread()

    def tracking(self) -> TrackingReport | None:
        """See :meth:`Controller.tracking` (``TRACK``; None if the controller refuses it)."""
        try:
            reply = self.link.request(Op.TRACK)
        except CommandRejectedError:
            return None
        return reply.payload if isinstance(reply.payload, TrackingReport) else None

    def sim(self, *args: object) -> tuple[str, ...]:
        """Send a simulator-only ``SIM`` command (fault injection); the reply fields."""
        reply = self.link.request(Op.SIM, *args)
        assert isinstance(reply.payload, tuple)
        return reply.payload


def _setpoint_args(
    position: np.ndarray, velocity: np.ndarray, force: np.ndarray | None
) -> tuple[float, ...]:
    """``x y vx vy`` and, with a force feed-forward, ``fx fy`` (plain floats)."""
    args = (float(position[0]), float(position[1]), float(velocity[0]), float(velocity[1]))
    return args if force is None else (*args, float(force[0]), float(force[1]))
