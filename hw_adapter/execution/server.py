"""The adapter process's side of the channel: :class:`AdapterServer`.

It owns an :class:`~hw_adapter.execution.ExecutionManager` and serves the
connections of :mod:`~hw_adapter.execution.channel`: commands (at most
``max_pending`` at once, beyond that refused at once), e-stops (never
refused, never queued), and a telemetry stream to every service process.
The state (the execution, the e-stop latch, homing) lives here, so a web
worker that restarts finds it as it was, and a motion goes on while no
service process is connected at all.
"""

from __future__ import annotations

import contextlib
import logging
import os
import socket
import threading
import time
from collections.abc import Callable
from dataclasses import replace
from multiprocessing.connection import Connection, Listener
from typing import Any

from hw_adapter.errors import AdapterBusyError, HardwareError
from hw_adapter.execution.channel import (
    AdapterInfo,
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
    Shutdown,
    Simulate,
    Status,
    Stop,
    Telemetry,
)
from hw_adapter.execution.manager import ExecutionManager
from hw_adapter.execution.status import ControllerSummary

__all__ = ["AdapterServer", "IdleTimer"]

log = logging.getLogger(__name__)

RECENT = 8
"""Ended executions included in each telemetry snapshot."""

FIRST_CLIENT_S = 30.0
"""An adapter waits this long at least for its first service to connect, s."""


class _Snapshots:
    """The newest telemetry snapshot, handed to any number of readers (newest wins)."""

    def __init__(self) -> None:
        self._cond = threading.Condition()
        self._latest: Telemetry | None = None
        self.closed = False

    def publish(self, snapshot: Telemetry) -> None:
        with self._cond:
            self._latest = snapshot
            self._cond.notify_all()

    def close(self) -> None:
        with self._cond:
            self.closed = True
            self._cond.notify_all()

    def next_after(self, seq: int, timeout: float) -> Telemetry | None:
        """The newest snapshot newer than ``seq`` (waits up to ``timeout`` s), or None."""
        with self._cond:
            self._cond.wait_for(
                lambda: self.closed or (self._latest is not None and self._latest.seq > seq),
                timeout,
            )
            if self._latest is not None and self._latest.seq > seq:
                return self._latest
            return None


class AdapterServer:
    """Serves one :class:`ExecutionManager` to the service processes.

    Parameters
    ----------
    manager : ExecutionManager
        Opened already.
    address : str
        Unix socket path to listen on.
    authkey : bytes
        Key of the HMAC challenge every connection must answer.
    info : AdapterInfo
    max_pending : int
        Commands run at once; more are refused at once with ``AdapterBusyError``.
    max_clients : int
        Connections served at once; more are closed.
    telemetry_period : float
        Period of the telemetry snapshots, s.
    status_period : float
        How often the controllers are asked for their full status, s.
    linger : float or None
        Exit after this long (s) with no service connected and nothing moving;
        None: never.
    """

    def __init__(
        self,
        manager: ExecutionManager,
        address: str,
        authkey: bytes,
        info: AdapterInfo,
        *,
        max_pending: int = 4,
        max_clients: int = 64,
        telemetry_period: float = 0.05,
        status_period: float = 0.2,
        linger: float | None = None,
    ) -> None:
        self.manager = manager
        self.address = address
        self._authkey = authkey
        self.info = info
        self.max_pending = max_pending
        self.max_clients = max_clients
        self.telemetry_period = telemetry_period
        self.status_period = status_period
        self.linger = linger
        self._slots = threading.BoundedSemaphore(max_pending)
        self._pending = 0
        self._clients = 0
        self._count_lock = threading.Lock()
        self._stopping = threading.Event()
        self._snapshots = _Snapshots()
        self._listener: Listener | None = None
        self._publish_lock = threading.Lock()
        self._summary: ControllerSummary | None = None
        self._asked = -float("inf")
        self._seq = -1
        self._ended_seen: set[str] = set()
        self._running_seen: str | None = None

    # Lifecycle ----------------------------------------------------------------

    def serve_forever(self, ready: Callable[[], None] | None = None) -> None:
        """Listen and serve until :meth:`shutdown`; ``ready`` is called once listening."""
        self._listener = Listener(self.address, family="AF_UNIX", backlog=16, authkey=self._authkey)
        os.chmod(self.address, 0o600)
        threading.Thread(target=self._telemetry, name="telemetry", daemon=True).start()
        threading.Thread(target=self._watch_idle, name="linger", daemon=True).start()
        log.info("adapter listening on %s (pid %d)", self.address, os.getpid())
        if ready is not None:
            ready()
        try:
            while not self._stopping.is_set():
                try:
                    conn = self._listener.accept()
                except Exception as exc:  # closed, or a client failed the challenge
                    if self._stopping.is_set():
                        break
                    log.warning("adapter: connection refused: %s", exc)
                    continue
                if self._stopping.is_set():
                    conn.close()
                    break
                with self._count_lock:
                    full = self._clients >= self.max_clients
                    if not full:
                        self._clients += 1
                if full:
                    log.warning("adapter: %d connections already; one more closed", self._clients)
                    conn.close()
                    continue
                threading.Thread(target=self._serve, args=(conn,), daemon=True).start()
        finally:
            self._snapshots.close()
            self._listener.close()

    def shutdown(self) -> None:
        """Stop serving (from any thread; returns at once)."""
        if self._stopping.is_set():
            return
        self._stopping.set()
        # Wake the accept() of serve_forever. A bare socket, not a Client: this
        # may run in a signal handler on the very thread that would answer it.
        with contextlib.suppress(OSError), socket.socket(socket.AF_UNIX) as s:
            s.connect(self.address)

    # Connections ----------------------------------------------------------------

    def _serve(self, conn: Connection) -> None:
        try:
            hello = conn.recv()
            if not isinstance(hello, Hello):
                return
            if hello.role == "telemetry":
                self._stream(conn)
            else:
                self._answer(conn, estop_only=hello.role == "estop")
        except (EOFError, OSError):
            pass
        except Exception:  # pragma: no cover - a bug: keep serving the others
            log.exception("adapter: connection failed")
        finally:
            conn.close()
            self.manager.release_drain(id(conn))  # a drain lasts as long as its connection
            with self._count_lock:
                self._clients -= 1

    def _answer(self, conn: Connection, estop_only: bool) -> None:
        while not self._stopping.is_set():
            command = conn.recv()
            if isinstance(command, EStop | NameEStop | Drain):  # first, never refused or queued
                conn.send(self._run(command, id(conn)))
                continue
            if estop_only:
                conn.send(Failed(AdapterBusyError(0)))
                continue
            if not self._slots.acquire(blocking=False):
                conn.send(Failed(AdapterBusyError(self._pending)))
                continue
            with self._count_lock:
                self._pending += 1
            try:
                reply = self._run(command)
            finally:
                with self._count_lock:
                    self._pending -= 1
                self._slots.release()
            conn.send(reply)
            if isinstance(command, Shutdown):
                self.shutdown()
                return

    def _run(self, command: Command, holder: int = 0) -> Ok | Failed:
        reply = self._execute(command, holder)
        if isinstance(command, Admit | Status):
            return reply
        # What the command changed is in the telemetry before its reply is sent.
        seq = self._publish(refresh=True)
        return Ok(reply.value, seq) if isinstance(reply, Ok) else Failed(reply.error, seq)

    def _execute(self, command: Command, holder: int) -> Ok | Failed:
        m = self.manager
        try:
            value: Any
            match command:
                case EStop(reason, name_follows):
                    value = m.estop(reason, name_follows)
                case NameEStop(reason):
                    value = m.name_estop(reason)
                case Drain(reason):
                    value = m.drain(holder, reason)
                case Admit():
                    value = m.admit()
                case Launch(approved, plan_id, info):
                    value = m.launch(approved, plan_id, info)
                case Stop(execution_id):
                    m.stop(execution_id)
                    value = None
                case Reset():
                    m.reset()
                    value = None
                case Home():
                    m.home()
                    value = None
                case Simulate(motor, args):
                    value = m.simulate(motor, *args)
                case Status(execution_id):
                    value = m.status(execution_id)
                case Shutdown():
                    value = None
                case _:
                    raise TypeError(f"not a command: {command!r}")
        except HardwareError as exc:
            return Failed(exc)
        return Ok(value)

    # Telemetry ----------------------------------------------------------------

    def _stream(self, conn: Connection) -> None:
        seq = -1
        while not self._stopping.is_set():
            snap = self._snapshots.next_after(seq, timeout=1.0)
            if snap is None:
                continue
            conn.send(snap)
            seq = snap.seq

    def _publish(self, refresh: bool = False) -> int:
        """Make and publish a snapshot (asking the controllers when due or ``refresh``); its seq."""
        with self._publish_lock:
            m = self.manager
            statuses = m.recent(RECENT)
            ended = {s.execution_id for s in statuses if s.finished}
            # An execution that started or ended: the controllers' state as of now.
            changed = bool(ended - self._ended_seen) or m.running != self._running_seen
            self._ended_seen, self._running_seen = ended, m.running
            now = time.monotonic()
            asked = self._summary
            if asked is None or refresh or changed or now - self._asked >= self.status_period:
                asked = self._summary = m.controller_status()
                self._asked = time.monotonic()
            summary = replace(  # the latch, the execution, homing: as of now
                asked,
                running=m.running,
                estop_latched=m.estop_reason is not None,
                estop_reason=m.estop_reason or "",
                homing=m.homing,
            )
            seq = self._seq = self._seq + 1
            self._snapshots.publish(
                Telemetry(
                    seq,
                    summary,
                    time.monotonic() - self._asked,
                    tuple(statuses),
                    tuple(m.recovered),
                    self.info,
                )
            )
            return seq

    def _telemetry(self) -> None:
        next_at = time.monotonic()
        while not self._stopping.is_set():
            self._publish()
            next_at = max(next_at + self.telemetry_period, time.monotonic())
            self._stopping.wait(max(0.0, next_at - time.monotonic()))

    def _watch_idle(self) -> None:
        if self.linger is None:
            return
        idle = IdleTimer(self.linger, time.monotonic())
        while not self._stopping.wait(min(0.2, max(self.linger, 0.01))):
            with self._count_lock:
                busy = self._clients > 0 or self._pending > 0
            busy = busy or self.manager.running is not None
            if idle.expired(time.monotonic(), busy):
                log.info("adapter: no service connected for %.1f s and nothing moving", idle.limit)
                self.shutdown()
                return


class IdleTimer:
    """When an adapter with no service and nothing moving has lingered long enough.

    A pure state machine on the times it is given (no clock of its own). Until
    the first service has connected (the one that started the adapter), the
    linger is at least ``first_client``.

    Parameters
    ----------
    linger : float
        s.
    now : float
        When the adapter started listening, s (any monotonic clock).
    first_client : float
        s (:data:`FIRST_CLIENT_S`).
    """

    def __init__(self, linger: float, now: float, first_client: float = FIRST_CLIENT_S) -> None:
        self.linger = linger
        self.limit = max(linger, first_client)
        self._idle_since: float | None = now

    def expired(self, now: float, busy: bool) -> bool:
        """Whether to exit, seen at ``now`` (s): idle for :attr:`limit` s without a break.

        ``busy``: a service is connected, a command runs or a motion is under way.
        """
        if busy:
            self._idle_since = None
            self.limit = self.linger
            return False
        if self._idle_since is None:
            self._idle_since = now
        return now - self._idle_since >= self.limit
