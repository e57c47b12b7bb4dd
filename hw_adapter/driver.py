"""The robot's three controllers, driven together.

:class:`RobotDriver` owns three :class:`~hw_adapter.controller.Controller`
objects (motor 0, 1, 2 in the planner's order) and keeps them synchronized:
commands go to all three, set-points of one cycle go out back to back, and the
feedback is combined and checked for freshness and, in buffered mode, for
clock skew between the controllers.
"""

from __future__ import annotations

import contextlib
import dataclasses
import logging
import threading
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from types import TracebackType

import numpy as np

from hw_adapter.controller import Controller, StreamMode
from hw_adapter.errors import CommandRejectedError, ConnectFailures, HardwareError
from hw_adapter.link import LinkStats, SetpointRefusal
from hw_adapter.protocol import DriveState, Event, Fault, Feedback, StatusReport

__all__ = ["RobotDriver", "RobotFeedback", "RobotStatus", "StopWait"]

log = logging.getLogger(__name__)


@dataclass(frozen=True, eq=False)
class RobotFeedback:
    """The newest feedback of the three controllers.

    Attributes
    ----------
    positions, velocities : ndarray, shape (3, 2)
        Measured motor centres (m) and velocities (m/s).
    received : ndarray, shape (3,)
        Host time each arrived (``time.monotonic``), s.
    traj_t : ndarray, shape (3,)
        Buffered trajectory time each controller reported, s (NaN in live mode).
    measured : ndarray, shape (3,)
        Controller clock of each measurement, s: the time of the drive cycle
        that measured, on each controller's own clock (NaN where the
        controller has none, :attr:`Controller.feedback_clock`).
    states : tuple of DriveState
    faults : tuple of Fault
    underruns : int
        Sum over the controllers.
    """

    positions: np.ndarray
    velocities: np.ndarray
    received: np.ndarray
    traj_t: np.ndarray
    states: tuple[DriveState, ...]
    faults: tuple[Fault, ...]
    underruns: int
    measured: np.ndarray = dataclasses.field(default_factory=lambda: np.full(3, np.nan))

    def age(self, now: float, since: float = -np.inf) -> float:
        """Age of the oldest of the three, s, counted from ``since`` at the earliest."""
        return float(now - max(float(self.received.min()), since))

    @property
    def skew(self) -> float:
        """Spread of the controllers' trajectory clocks, s (0 in live mode)."""
        t = self.traj_t[np.isfinite(self.traj_t)]
        return float(t.max() - t.min()) if len(t) > 1 else 0.0


@dataclass(frozen=True)
class RobotStatus:
    """Full status of the three controllers.

    Attributes
    ----------
    reports : tuple of StatusReport
    """

    reports: tuple[StatusReport, ...]

    @property
    def homed(self) -> bool:
        """All three homed."""
        return all(r.homed for r in self.reports)

    @property
    def positions(self) -> np.ndarray:
        """Measured motor centres, shape (3, 2), m."""
        return np.array([r.feedback.position for r in self.reports])

    @property
    def states(self) -> tuple[DriveState, ...]:
        """Drive state of each controller."""
        return tuple(r.feedback.state for r in self.reports)

    @property
    def underruns(self) -> int:
        """Buffered-queue underruns the three have counted since they started."""
        return sum(r.feedback.underruns for r in self.reports)

    def faults(self) -> dict[int, frozenset[str]]:
        """Latched fault names of each motor that has any."""
        return {
            i: r.feedback.faults.names() for i, r in enumerate(self.reports) if r.feedback.faults
        }

    def active_faults(self) -> dict[int, frozenset[str]]:
        """Fault names whose cause persists, per motor."""
        return {i: r.active_faults.names() for i, r in enumerate(self.reports) if r.active_faults}


@dataclass(frozen=True)
class StopWait:
    """What :meth:`RobotDriver.wait_stopped` found when it returned.

    Attributes
    ----------
    unreachable : tuple of int
        Motors whose controller could not be asked (a broken link).
    late : tuple of int
        Motors whose controller answered but was still neither DISABLED nor
        in FAULT at the timeout (its own stop not done).
    """

    unreachable: tuple[int, ...] = ()
    late: tuple[int, ...] = ()


class RobotDriver:
    """Three controllers as one robot.

    Parameters
    ----------
    controllers : sequence of 3 Controller
        Motor 0, 1, 2.
    """

    def __init__(self, controllers: Sequence[Controller]) -> None:
        if len(controllers) != 3:
            raise ValueError(f"the robot has three motors, got {len(controllers)} controllers")
        self.controllers = tuple(controllers)
        self.connected = False
        self._last: tuple[tuple[tuple[Feedback, float], ...], RobotFeedback] | None = None

    # Lifecycle --------------------------------------------------------------

    def connect(self) -> None:
        """Connect all three; if any fails, close those that connected and raise one error.

        Every controller is tried, so that the error names each one that
        failed, with its own cause. Those whose
        :attr:`~hw_adapter.controller.Controller.concurrent_connect` holds
        (TCP, serial: a socket or port of their own) connect at the same time,
        each on a thread of its own, so that three unreachable ones cost one
        connect timeout (``TcpTransport.connect_timeout``, 2 s), not three; the
        others (the CiA 402 controllers sharing one CAN bus, the mock's sharing
        its simulator) connect one after another on this thread. Any other
        exception (a bug, ``KeyboardInterrupt``) closes those connected and is
        raised at once, without trying the rest; a controller still connecting
        on its thread then closes itself when it is done.

        Raises
        ------
        HardwareError
            Of the class of the first failing motor's error (a
            ``TransportError`` when its link could not be made, a
            ``CommandRejectedError`` when it refused, ...), with that error's
            fields and as its cause; its message names every motor that failed
            with its cause and those that connected
            (:meth:`~hw_adapter.errors.ConnectFailures.describe`), and its
            ``connect_failures`` holds each motor's own error.
        """
        with contextlib.ExitStack() as held:  # a shared bus stays open between them
            for c in self.controllers:
                held.enter_context(c.connecting())
            attempt = _Connecting(self.controllers)
            try:
                attempt.run()
            except BaseException:
                attempt.abandon()
                raise
            if attempt.failed:
                failures = ConnectFailures(tuple(sorted(attempt.failed.items())), attempt.motors())
                attempt.abandon()
                raise failures.error() from failures.failed[0][1]
        self.connected = True

    def close(self) -> None:
        """Disconnect all three."""
        self.connected = False
        for c in self.controllers:
            try:
                c.close()
            except HardwareError as exc:
                log.warning("%s: close failed: %s", c.name, exc)

    def __enter__(self) -> RobotDriver:
        self.connect()
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()

    def check(self) -> None:
        """Raise the first stored receive-side error of the three links."""
        for c in self.controllers:
            c.check()

    def unread(self) -> tuple[int, ...]:
        """Each controller's bytes that came and wait, unread, for the host's receive thread."""
        return tuple(c.unread() for c in self.controllers)

    # Commands to all three --------------------------------------------------

    def _all(self, what: Callable[[Controller], object], best_effort: bool = False) -> None:
        """Run ``what`` on each controller in turn.

        The first :class:`HardwareError` is raised at once; with ``best_effort``
        it is logged instead and the other controllers are still commanded.
        """
        for c in self.controllers:
            try:
                what(c)
            except HardwareError as exc:
                if not best_effort:
                    raise
                log.warning("%s: %s", c.name, exc)

    def enable(self) -> None:
        """Enable all three; if one refuses, disable the others and re-raise."""
        try:
            self._all(lambda c: c.enable())
        except HardwareError:
            self.disable(best_effort=True)
            raise

    def disable(self, best_effort: bool = False) -> None:
        """Disable all three (``best_effort``: try each, log failures, never raise)."""
        self._all(lambda c: c.disable(), best_effort)

    def home(self) -> None:
        """Home the three in turn (each waits for its homing to finish)."""
        self._all(lambda c: c.home())

    def reset(self) -> dict[int, str]:
        """Reset all three; the motors that refused, with the reason (empty when all reset)."""
        refused: dict[int, str] = {}
        for i, c in enumerate(self.controllers):
            try:
                c.reset()
            except CommandRejectedError as exc:
                refused[i] = f"{exc.code} {exc.detail}"
        return refused

    def stop(self) -> None:
        """The controllers' own controlled stops (best effort)."""
        self._all(lambda c: c.stop(), best_effort=True)

    def estop(self) -> None:
        """Software e-stop on all three (best effort)."""
        self._all(lambda c: c.estop(), best_effort=True)

    def configure(self, mode: StreamMode, watchdog: float) -> None:
        """Set the mode and the watchdog period (s) of all three."""
        self._all(lambda c: c.configure(mode, watchdog))

    def status(self) -> RobotStatus:
        """Ask all three for their status."""
        return RobotStatus(tuple(c.status() for c in self.controllers))

    # Set-points -------------------------------------------------------------

    def send_live(
        self, positions: np.ndarray, velocities: np.ndarray, forces: np.ndarray | None = None
    ) -> tuple[int, ...]:
        """One live set-point to each controller, back to back.

        Parameters
        ----------
        positions, velocities : ndarray, shape (3, 2)
            m, m/s.
        forces : ndarray, shape (3, 2), optional
            Force feed-forward, N.

        Returns
        -------
        tuple of 3 int
            Each controller's sequence number of its frame (what a refusal names).
        """
        return tuple(
            c.send_live(positions[i], velocities[i], None if forces is None else forces[i])
            for i, c in enumerate(self.controllers)
        )

    def send_buffered(
        self,
        t: float,
        positions: np.ndarray,
        velocities: np.ndarray,
        forces: np.ndarray | None = None,
    ) -> tuple[int, ...]:
        """Queue the set-point of trajectory time ``t`` (s) on each controller (see send_live)."""
        return tuple(
            c.send_buffered(t, positions[i], velocities[i], None if forces is None else forces[i])
            for i, c in enumerate(self.controllers)
        )

    def barrier(self) -> None:
        """Wait until each of the three has taken in everything sent to it.

        Every controller is asked a request it answers after what came before
        it (:meth:`Controller.send_barrier`): once the three have answered, the
        replies to the queue's fill have all arrived, refusals included
        (:meth:`take_refusals`), and the controllers have nothing left to take
        in. Call it before :meth:`run`. Every answer is waited for; the first
        error is raised then.
        """
        _answered([c.send_barrier() for c in self.controllers])

    def run(self, delay: float) -> None:
        """Start the three queues together, ``delay`` s from now (after :meth:`barrier`).

        A controller starts its queue ``delay`` after its RUN arrives, and
        handles its requests in order. After the barrier the three RUNs are
        sent back to back before any acknowledgement is waited for: they reach
        controllers with nothing left to take in, as far apart as they were
        sent (microseconds). Sent one by one, each after the previous
        acknowledgement, to simulated controllers over loopback TCP still
        taking in 350 ms of set-points, the three queues started 25-55 ms
        apart, and a plan at the force limits did not track. Every answer is
        waited for; the first error is raised then.
        """
        _answered([c.send_run(delay) for c in self.controllers])

    def cut(self, t: float) -> None:
        """Drop queued set-points from trajectory time ``t`` (s) on all three."""
        self._all(lambda c: c.cut(t))

    def end(self) -> None:
        """Mark the end of the queued trajectory on all three."""
        self._all(lambda c: c.end())

    # Feedback ---------------------------------------------------------------

    def poll(self, motors: Iterable[int] | None = None) -> None:
        """Ask the three (or the given ``motors``) for feedback without waiting."""
        for i in range(len(self.controllers)) if motors is None else motors:
            self.controllers[i].poll()

    def feedback(self) -> RobotFeedback | None:
        """The newest feedback of the three, or None until each has answered once.

        The same object again while no controller's feedback changed (the
        real-time loops ask more than once a cycle).
        """
        c0, c1, c2 = self.controllers
        p0, p1, p2 = c0.feedback(), c1.feedback(), c2.feedback()
        if p0 is None or p1 is None or p2 is None:
            return None
        (f0, a0), (f1, a1), (f2, a2) = p0, p1, p2
        last = self._last
        if last is not None:
            (g0, b0), (g1, b1), (g2, b2) = last[0]
            if f0 is g0 and f1 is g1 and f2 is g2 and a0 == b0 and a1 == b1 and a2 == b2:
                return last[1]
        nan = np.nan
        fb = RobotFeedback(
            positions=np.array((f0.position, f1.position, f2.position)),
            velocities=np.array((f0.velocity, f1.velocity, f2.velocity)),
            received=np.array((a0, a1, a2)),
            traj_t=np.array(
                (
                    nan if f0.traj_t is None else f0.traj_t,
                    nan if f1.traj_t is None else f1.traj_t,
                    nan if f2.traj_t is None else f2.traj_t,
                )
            ),
            states=(f0.state, f1.state, f2.state),
            faults=(f0.faults, f1.faults, f2.faults),
            underruns=f0.underruns + f1.underruns + f2.underruns,
            measured=np.array(
                (
                    f0.t if c0.feedback_clock else nan,
                    f1.t if c1.feedback_clock else nan,
                    f2.t if c2.feedback_clock else nan,
                )
            ),
        )
        self._last = ((p0, p1, p2), fb)
        return fb

    def take_refusals(self) -> tuple[SetpointRefusal | None, ...]:
        """Each controller's first refused set-point since the last call; never waits.

        See :meth:`Controller.take_refusal`.
        """
        return tuple(c.take_refusal() for c in self.controllers)

    def motor_of(self, controller: str) -> int | None:
        """The motor index of the controller named ``controller`` (None if none is)."""
        return next((i for i, c in enumerate(self.controllers) if c.name == controller), None)

    def events(self) -> list[tuple[int, float, Event]]:
        """Unsolicited events of the three: (motor, host time, event)."""
        return [(i, at, e) for i, c in enumerate(self.controllers) for at, e in c.events()]

    def stats(self) -> list[LinkStats]:
        """Link counters of the three."""
        return [c.stats for c in self.controllers]

    def wait_stopped(self, timeout: float, poll: float = 0.005) -> StopWait:
        """Wait (at most ``timeout`` s) until every reachable controller is DISABLED or in FAULT.

        That is, until each has ended its own stop. Returns the motors that could
        not be asked (broken link) and those that did not stop in time.
        """
        deadline = time.monotonic() + timeout
        pending = set(range(3))
        failed: set[int] = set()
        while pending:
            for i in sorted(pending):
                try:
                    state = self.controllers[i].status().feedback.state
                except HardwareError:
                    failed.add(i)
                    pending.discard(i)
                    continue
                if state in (DriveState.DISABLED, DriveState.FAULT):
                    pending.discard(i)
            if not pending or time.monotonic() >= deadline:
                break
            time.sleep(poll)
        return StopWait(tuple(sorted(failed)), tuple(sorted(pending)))


class _Connecting:
    """One :meth:`RobotDriver.connect`: which controllers connected, which failed, and why.

    Run on the caller's thread and on one thread per concurrent controller;
    every outcome is recorded under one lock.
    """

    def __init__(self, controllers: Sequence[Controller]) -> None:
        self.controllers = controllers
        self.failed: dict[int, HardwareError] = {}
        self._connected: dict[int, Controller] = {}
        self._fatal: BaseException | None = None
        self._running = 0
        self._abandoned = False
        self._changed = threading.Condition()

    def run(self) -> None:
        """Try every controller; return once each has connected or failed.

        Raises what is not a :class:`HardwareError` at once (from this thread
        or any controller's), leaving the others to :meth:`abandon`.
        """
        alone = [(i, c) for i, c in enumerate(self.controllers) if c.concurrent_connect]
        with self._changed:
            self._running = len(alone)
        for i, c in alone:
            threading.Thread(
                target=self._on_thread, args=(i, c), name=f"connect-{c.name}", daemon=True
            ).start()
        for i, c in enumerate(self.controllers):
            if not c.concurrent_connect:
                self._connect(i, c)
        with self._changed:
            while self._running and self._fatal is None:
                self._changed.wait()
            if self._fatal is not None:
                raise self._fatal

    def _connect(self, motor: int, c: Controller) -> None:
        try:
            c.connect()
        except HardwareError as exc:
            with self._changed:
                self.failed[motor] = exc
            return
        with self._changed:
            late = self._abandoned
            if not late:
                self._connected[motor] = c
        if late:  # connect already gave up on the others: nobody else will close it
            _close(c)

    def _on_thread(self, motor: int, c: Controller) -> None:
        try:
            self._connect(motor, c)
        except BaseException as exc:  # raised by run, on the caller's thread
            with self._changed:
                self._fatal = self._fatal or exc
        finally:
            with self._changed:
                self._running -= 1
                self._changed.notify_all()

    def motors(self) -> tuple[int, ...]:
        """The motors connected so far, in order."""
        with self._changed:
            return tuple(sorted(self._connected))

    def abandon(self) -> None:
        """Close every controller connected; one still connecting closes itself when done."""
        with self._changed:
            self._abandoned = True
            connected = [c for _, c in sorted(self._connected.items())]
            self._connected.clear()
        for c in connected:
            _close(c)


def _close(c: Controller) -> None:
    """Close ``c``; a :class:`HardwareError` is logged (as :meth:`RobotDriver.close` does)."""
    try:
        c.close()
    except HardwareError as exc:
        log.warning("%s: close failed: %s", c.name, exc)


def _answered(waits: list[Callable[[], object]]) -> None:
    """Call every wait; then raise the first :class:`HardwareError` one raised, if any."""
    first: HardwareError | None = None
    for wait in waits:
        try:
            wait()
        except HardwareError as exc:
            first = first or exc
    if first is not None:
        raise first
