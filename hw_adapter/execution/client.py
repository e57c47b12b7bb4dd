"""The service's side of the channel: :class:`AdapterClient`.

It offers what the service needs of the adapter process (start, stop,
e-stop, reset, home; the controllers' and the executions' state) without
ever making an HTTP request wait on the real-time process for a read: reads
answer from the newest telemetry snapshot, which a thread of this client
keeps current. Commands go one at a time over one connection; e-stops over
a connection of their own. A connection that breaks is opened again on the
next command; the telemetry reconnects by itself, so a restarted adapter is
found again.
"""

from __future__ import annotations

import logging
import os
import threading
import time
from collections.abc import Callable
from multiprocessing.connection import Client, Connection
from types import TracebackType
from typing import Any

from hw_adapter.errors import AdapterUnavailableError
from hw_adapter.execution.channel import (
    Admit,
    Command,
    Drain,
    EStop,
    Failed,
    Hello,
    Home,
    Launch,
    NameEStop,
    Ok,
    Reset,
    Role,
    Shutdown,
    Simulate,
    Status,
    Stop,
    Telemetry,
)
from hw_adapter.execution.manager import approve
from hw_adapter.execution.status import Admission, EStopOutcome, ExecutionStatus
from hw_adapter.safety import Preflight
from planner.model.limits import Limits
from planner.plan.plan import Plan
from planner.robot import Robot

__all__ = ["AdapterClient"]

log = logging.getLogger(__name__)

STALE_AFTER = 1.0
"""Telemetry older than this (s) means the adapter is not answering."""


def _open(address: str, authkey: bytes, role: Role) -> Connection:
    try:
        conn = Client(address, family="AF_UNIX", authkey=authkey)
    except (OSError, EOFError) as exc:
        raise AdapterUnavailableError(address, f"cannot connect: {exc}") from None
    except Exception as exc:  # multiprocessing.AuthenticationError
        raise AdapterUnavailableError(address, f"refused: {exc}") from None
    try:
        conn.send(Hello(role, os.getpid()))
    except (OSError, EOFError) as exc:  # it closed on us: exiting, or gone
        conn.close()
        raise AdapterUnavailableError(address, f"connection closed at hello: {exc}") from None
    return conn


class _Line:
    """One request/reply connection, opened on first use and again after it broke."""

    def __init__(self, address: str, key: Callable[[], bytes], role: Role) -> None:
        self.address, self.key, self.role = address, key, role
        self.lock = threading.Lock()
        self.conn: Connection | None = None

    def call(self, command: Command, timeout: float) -> Ok | Failed:
        """Send ``command`` and wait up to ``timeout`` s for its reply."""
        with self.lock:
            for attempt in (1, 2):
                if self.conn is None:
                    self.conn = _open(self.address, self.key(), self.role)
                try:
                    self.conn.send(command)
                    break
                except (OSError, EOFError) as exc:  # not delivered: once more on a new one
                    self._drop()
                    if attempt == 2:
                        raise AdapterUnavailableError(self.address, f"send failed: {exc}") from None
            assert self.conn is not None
            try:
                if not self.conn.poll(timeout):
                    self._drop()
                    raise AdapterUnavailableError(
                        self.address, f"no reply to {type(command).__name__} in {timeout:.0f} s"
                    )
                reply = self.conn.recv()
            except (OSError, EOFError) as exc:
                self._drop()
                raise AdapterUnavailableError(
                    self.address,
                    f"connection lost waiting for the reply to {type(command).__name__} "
                    f"(it may have been done): {exc}",
                ) from None
        assert isinstance(reply, Ok | Failed)
        return reply

    def _drop(self) -> None:
        if self.conn is not None:
            self.conn.close()
            self.conn = None

    def close(self) -> None:
        with self.lock:
            self._drop()


class AdapterClient:
    """Talks to the adapter process at ``address``.

    Parameters
    ----------
    address : str
        The adapter's Unix socket.
    key : callable
        Reads the channel's key (its key file), each time a connection is
        opened: an adapter started again at the address (a worker replaces
        one that died) has a new key, and a client holding the old one was
        refused for good (the drain at SIGTERM too).
    command_timeout : float
        Longest wait for the reply to a command, s (homing and resets:
        ``home_timeout``).
    home_timeout : float
        Longest wait for homing, or a reset (which may reconnect the
        controllers, and start the mock's simulator again), s.
    estop_timeout : float
        Longest wait for an e-stop's acknowledgement, s: beyond it the e-stop
        counts as not delivered (and the caller says so).
    """

    def __init__(
        self,
        address: str,
        key: Callable[[], bytes],
        command_timeout: float = 10.0,
        home_timeout: float = 60.0,
        estop_timeout: float = 3.0,
    ) -> None:
        self.address = address
        self.command_timeout = command_timeout
        self.home_timeout = home_timeout
        self.estop_timeout = estop_timeout
        self._key = key
        self._commands = _Line(address, self._key, "commands")
        self._estops = _Line(address, self._key, "estop")
        self._cond = threading.Condition()
        self._latest: Telemetry | None = None
        self._latest_at = -float("inf")
        self._launched: dict[str, ExecutionStatus] = {}  # until the telemetry shows them
        self._closed = threading.Event()
        self._thread: threading.Thread | None = None
        self._telemetry_conn: Connection | None = None

    # Lifecycle ----------------------------------------------------------------

    def connect(self, timeout: float = 5.0) -> None:
        """Connect and wait for the first telemetry snapshot.

        Raises
        ------
        AdapterUnavailableError
        """
        conn = _open(self.address, self._key(), "telemetry")
        if not conn.poll(timeout):
            conn.close()
            raise AdapterUnavailableError(self.address, f"no telemetry within {timeout:.0f} s")
        self._receive(conn.recv())
        self._telemetry_conn = conn
        self._thread = threading.Thread(target=self._follow, name="adapter-telemetry", daemon=True)
        self._thread.start()

    def close(self) -> None:
        """Disconnect (the adapter and any motion go on)."""
        self._closed.set()
        self._commands.close()
        self._estops.close()
        if self._thread is not None:
            self._thread.join(2.0)

    def __enter__(self) -> AdapterClient:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()

    def _receive(self, snap: Telemetry) -> None:
        with self._cond:
            self._latest, self._latest_at = snap, time.monotonic()
            for status in snap.executions:
                self._launched.pop(status.execution_id, None)
            self._cond.notify_all()

    def _follow(self) -> None:
        conn = self._telemetry_conn
        while not self._closed.is_set():
            try:
                if conn is None:
                    conn = self._telemetry_conn = _open(self.address, self._key(), "telemetry")
                if not conn.poll(0.2):
                    continue  # look at _closed now and then
                snap = conn.recv()
            except (AdapterUnavailableError, OSError, EOFError):
                if conn is not None:
                    conn.close()
                conn = self._telemetry_conn = None
                self._closed.wait(0.2)
                continue
            self._receive(snap)
        if conn is not None:
            conn.close()

    # Reads (from the newest telemetry, never from the adapter) ----------------

    def silence(self) -> float | None:
        """How long the adapter has not answered, s; None while it answers.

        Not answering: no telemetry for more than :data:`STALE_AFTER`.
        """
        with self._cond:
            at = self._latest_at
        age = time.monotonic() - at
        return age if age > STALE_AFTER else None

    def telemetry(self) -> Telemetry:
        """The newest snapshot.

        Raises
        ------
        AdapterUnavailableError
            None for more than :data:`STALE_AFTER` s.
        """
        with self._cond:
            snap, at = self._latest, self._latest_at
        age = time.monotonic() - at
        if snap is None or age > STALE_AFTER:
            raise AdapterUnavailableError(
                self.address, f"no telemetry for {age:.1f} s (the adapter is not answering)"
            )
        return snap

    def execution(self, execution_id: str) -> ExecutionStatus | None:
        """The status of an execution in the newest snapshot (or as launched here), or None.

        None as well when the newest snapshot is older than :data:`STALE_AFTER`
        (the adapter stopped or died): then the store has the last word, not
        what the adapter last showed.
        """
        if self.silence() is not None:
            return None
        with self._cond:
            snap = self._latest
            launched = self._launched.get(execution_id)
        for status in () if snap is None else snap.executions:
            if status.execution_id == execution_id:
                return status
        return launched

    def wait_execution(
        self, execution_id: str, done: Callable[[ExecutionStatus], bool], timeout: float
    ) -> ExecutionStatus | None:
        """Wait up to ``timeout`` s until a snapshot shows ``done(status)``; the status then.

        Returns at once when the adapter has no status of it (None), and with
        the last status seen when the time is up.
        """
        deadline = time.monotonic() + timeout
        with self._cond:
            while True:
                status = self.execution(execution_id)
                if status is None or done(status):
                    return status
                left = deadline - time.monotonic()
                if left <= 0:
                    return status
                self._cond.wait(left)

    def wait_recorded(self, execution_id: str, timeout: float) -> ExecutionStatus | None:
        """Wait up to ``timeout`` s until a snapshot shows the execution ended and recorded."""
        return self.wait_execution(execution_id, lambda s: s.finished and s.recorded, timeout)

    @property
    def running(self) -> str | None:
        """The execution running as of the newest snapshot."""
        with self._cond:
            snap = self._latest
        return None if snap is None else snap.controller.running

    # Commands -----------------------------------------------------------------

    def _call(self, line: _Line, command: Command, timeout: float | None = None) -> Any:
        """Run a command; when it returns, the telemetry shows its effect (read your writes)."""
        reply = line.call(command, self.command_timeout if timeout is None else timeout)
        if reply.seq >= 0:
            with self._cond:
                self._cond.wait_for(
                    lambda: self._latest is not None and self._latest.seq >= reply.seq,
                    STALE_AFTER,
                )
        if isinstance(reply, Failed):
            raise reply.error
        return reply.value

    def admit(self) -> Admission:
        """See :meth:`ExecutionManager.admit`."""
        return self._call(self._commands, Admit())

    def launch(
        self, approved: Preflight, plan_id: str | None = None, info: dict[str, Any] | None = None
    ) -> ExecutionStatus:
        """See :meth:`ExecutionManager.launch`."""
        status: ExecutionStatus = self._call(self._commands, Launch(approved, plan_id, info or {}))
        with self._cond:
            self._launched[status.execution_id] = status
        return status

    def start(
        self,
        plan: Plan,
        robot: Robot,
        limits: Limits,
        plan_id: str | None = None,
        approach: bool = False,
        info: dict[str, Any] | None = None,
    ) -> ExecutionStatus:
        """Admit (adapter), approve (here, in this process: the expensive step), launch (adapter).

        ``info`` is recorded with the execution, besides the plan's duration.

        Raises
        ------
        ExecutionRefusedError
        AdapterUnavailableError
        """
        approved = approve(plan, robot, limits, self.admit(), approach)
        return self.launch(approved, plan_id, {**(info or {}), "duration": plan.duration})

    def status(self, execution_id: str | None = None) -> ExecutionStatus:
        """Ask the adapter for an execution's status (also one no longer in the telemetry).

        Raises
        ------
        UnknownExecutionError
        """
        return self._call(self._commands, Status(execution_id))

    def stop(self, execution_id: str | None = None) -> None:
        """See :meth:`ExecutionManager.stop`."""
        self._call(self._commands, Stop(execution_id))

    def estop(self, reason: str = "operator", name_follows: bool = False) -> EStopOutcome:
        """See :meth:`ExecutionManager.estop` (over the e-stop connection, never queued)."""
        return self._call(self._estops, EStop(reason, name_follows), self.estop_timeout)

    def name_estop(self, reason: str | None) -> str:
        """See :meth:`ExecutionManager.name_estop` (over the e-stop connection)."""
        return self._call(self._estops, NameEStop(reason), self.estop_timeout)

    def drain(self, reason: str) -> str | None:
        """The service is shutting down: stop any motion under control, refuse new executions.

        Over the e-stop connection (never refused, never queued behind a
        command); the adapter holds the drain while that connection stays
        open, so until :meth:`close` (or this process's end). See
        :meth:`ExecutionManager.drain`; the execution it stopped, or None.
        """
        return self._call(self._estops, Drain(reason), self.estop_timeout)

    def reset(self) -> None:
        """See :meth:`ExecutionManager.reset` (it may reconnect: ``home_timeout``)."""
        self._call(self._commands, Reset(), self.home_timeout)

    def home(self) -> None:
        """See :meth:`ExecutionManager.home`."""
        self._call(self._commands, Home(), self.home_timeout)

    def simulate(self, motor: int, *args: str) -> tuple[str, ...]:
        """See :meth:`ExecutionManager.simulate`."""
        return self._call(self._commands, Simulate(motor, tuple(args)))

    def shutdown(self, timeout: float = 30.0) -> None:
        """Ask the adapter to stop any motion under control and exit."""
        self._call(self._commands, Shutdown(), timeout)
