"""The robot's three simulated controllers on one twin and one clock.

Served in-process (loopback transports), over TCP, or on pseudo-terminals.
"""

from __future__ import annotations

import dataclasses
import logging
import math
import os
import socket
import threading
import time
import tty
from collections import deque
from collections.abc import Callable, Sequence
from types import TracebackType

import numpy as np

from hw_adapter.sim.drive import DriveParams
from hw_adapter.sim.engine import SimController
from hw_adapter.sim.twin import RobotTwin
from hw_adapter.transport import LoopbackTransport, loopback_pair
from planner.robot import Robot

__all__ = ["SimRack"]

log = logging.getLogger(__name__)


class _Feeder:
    """Adapts a controller-side loopback end to :meth:`SimController.feed`."""

    def __init__(self, rack: SimRack, sim: SimController) -> None:
        self.rack = rack
        self.sim = sim

    def notify(self, data: bytes) -> None:
        _feed(self.rack, self.sim, data)

    def on_error(self, exc: BaseException) -> None:
        self.sim.detach()


def _feed(rack: SimRack, sim: SimController, data: bytes) -> None:
    """Hand received bytes to a controller at the cycle of their arrival (:meth:`SimRack.deliver`).

    Nothing it does may end the server.
    """
    try:
        rack.deliver(sim, data)
    except Exception:  # it does not raise; this is the last line of defence
        log.exception("%s: receive failed", sim.name)


def travel_of(robot: Robot) -> tuple[tuple[float, float], tuple[float, float]]:
    """Software position limits of a motor centre: its footprint on the table, m."""
    p = robot.params
    half = 0.5 * np.asarray(p.table_size) - 0.5 * np.asarray(p.motor_footprint)
    return ((-float(half[0]), float(half[0])), (-float(half[1]), float(half[1])))


class SimRack:
    """The robot's three simulated controllers, one twin, one clock thread.

    Parameters
    ----------
    motors : array_like, shape (3, 2)
        Power-up motor centres, m (the robot at rest there).
    params : DriveParams, optional
        Every drive's parameters; their ``travel`` is the table's (see
        :func:`travel_of`) unless given.
    names : sequence of str, optional
    robot : Robot, optional
        ``Robot.paper()`` by default.
    clock : callable, optional
        Time source of the twin and the controllers, s. Tests pass a fake clock
        and call :meth:`tick` instead of starting the thread.

    Attributes
    ----------
    twin : RobotTwin
    controllers : list of SimController
    tick_period : float
        Drive cycle, s.
    catch_up : int
        Most cycles one tick runs (a backlog is worked off over several:
        every missed cycle is run, 0.1-0.2 ms each; merging them would feed
        the twin a reference reconstructed by a straight line, centimetres
        off a curved, accelerating path after 50 ms).
    yield_time : float
        Pause of the clock thread between two ticks of a backlog, s: it holds
        the controllers' locks cycle by cycle, and a host thread waiting for
        one must get its turn.
    lag_warning : float
        A backlog longer than this (s) while the robot is not at rest is
        logged at WARNING, once until the rack has caught up.
    keep_up_wait : float
        Longest wait of a receiving thread for the clock thread's tick, s
        (see :meth:`deliver`; a tick of twenty cycles takes 2-4 ms). Past it
        the request is left to the thread inside the tick, which handles it
        at its arrival's cycle: the host's send returns, the reply comes late.
    idle_skip : int
        A backlog of more cycles than this is skipped, not replayed, while
        every drive is idle (:meth:`SimController.idle`) and every motor is
        slower than ``rest_speed`` (m/s): a robot at rest stays at rest.
    skipped : int
        Drive cycles skipped with the robot at rest (a rack that was not
        running, or a backlog while idle).
    kept_up : int
        Drive cycles a receiving thread brought the rack through (run, or
        skipped at rest) to handle a request (:meth:`deliver`), not the clock
        thread.

    Notes
    -----
    A real drive's clock never falls behind; this one's thread can (a vCPU the
    hypervisor takes away for ~100 ms while the host runs on the other one is
    common on shared machines, see docs/hw_adapter.md, "The simulator's
    clock"). So every request is stamped with the clock on arrival and
    handled after every cycle due by then and before any later one
    (:meth:`deliver`), by whichever thread runs the cycles, and every reply
    describes the robot at the last cycle due before it arrived: a host never
    sees the past, and a drive never sees a request before its time. And
    while the robot is not at rest every missed cycle is run, however long
    the backlog: time never passes for the drives without passing for the
    twin. (Covering a backlog by fewer cycles, or skipping it, held the
    motors where they were while the drives' references ran on; the drives
    then pulled them at their force limits from centimetres behind, which
    could throw the platform into another assembly of the same motor
    positions, where every later motion failed.)
    A drive whose host went silent meanwhile stops on its watchdog within the
    replay, and the rest of a long backlog is then skipped at rest.
    """

    tick_period = 0.001
    catch_up = 20
    yield_time = 1e-4
    keep_up_wait = 0.01
    lag_warning = 0.1
    idle_skip = 5
    rest_speed = 1e-4

    def __init__(
        self,
        motors: np.ndarray | Sequence[Sequence[float]],
        params: DriveParams | None = None,
        names: Sequence[str] | None = None,
        robot: Robot | None = None,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        robot = robot or Robot.paper()
        m = np.asarray(motors, dtype=float).reshape(3, 2)
        params = params or DriveParams()
        if params.travel is None:
            params = dataclasses.replace(params, travel=travel_of(robot))
        self.params = params
        self.twin = RobotTwin(robot, m, gains=params.loop(), clock=clock)
        names = list(names or [f"motor{i}" for i in range(3)])
        self.controllers = [SimController(self.twin.motor(i), names[i], params) for i in range(3)]
        self._cycle = 0
        self.skipped = 0
        self._lag_logged = False
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._servers: list[socket.socket] = []
        self._fds: list[int] = []
        self.max_tick_gap = 0.0
        self.kept_up = 0
        self._tick_lock = threading.Lock()  # one thread runs cycles at a time
        self._ticking: int | None = None  # the thread holding it
        # Requests received and not handled yet: (controller, bytes, arrival time), in
        # order of arrival (stamped and appended under one lock).
        self._inbox: deque[tuple[SimController, bytes, float]] = deque()
        self._inbox_lock = threading.Lock()
        self._users = 0
        self._users_lock = threading.Lock()

    def acquire(self) -> None:
        """One more user of the clock (started with the first)."""
        with self._users_lock:
            self._users += 1
            self.start()

    def release(self) -> None:
        """One user fewer; the clock stops with the last."""
        with self._users_lock:
            self._users = max(0, self._users - 1)
            if self._users == 0:
                self.close()

    @classmethod
    def for_robot(
        cls,
        motors: np.ndarray,
        params: DriveParams | None = None,
        robot: Robot | None = None,
        clock: Callable[[], float] = time.monotonic,
    ) -> SimRack:
        """A rack whose robot powers up with its motors at ``motors`` (3, 2), m."""
        return cls(motors, params, robot=robot, clock=clock)

    def tick(self) -> bool:
        """Run the next drive cycles due by now (at most ``catch_up``), one ``tick_period`` apart.

        A cycle: every controller sets its reference for the cycle's time, the
        twin moves up to it, every controller supervises; then the requests
        that arrived by the cycle's time are handled (see :meth:`deliver`).
        Cycles a stalled thread missed are run late, in order, each seeing
        only the requests received by its time, so a stall changes nothing in
        the motion, as a real drive's own clock would not stall, however long
        the backlog. A backlog longer than ``catch_up`` is left for the next
        ticks (the clock thread then runs them back to back, yielding in
        between so that a host waiting for a controller's lock is not
        starved). While the robot is at rest (see ``idle_skip``) a backlog is
        skipped instead, counted in ``skipped``. Returns whether cycles are
        still due.
        """
        with self._tick_lock:
            self._ticking = threading.get_ident()  # see _keep_up_locked
            try:
                behind = self._tick()
            finally:
                self._ticking = None
        if not behind:
            self._take_inbox(0.0, receiving=False)  # what arrived as the tick ended
        return behind

    def deliver(self, sim: SimController, data: bytes) -> bool:
        """Bytes ``sim`` received, handled at the cycle of their arrival; whether on this thread.

        Stamped with the rack's clock as they arrive and queued; the thread
        that runs the cycles handles them in order of arrival, each after every
        cycle due by its arrival and before any later one, at its arrival time.
        As on a drive, whose clock does not wait, a request comes after every
        cycle due before it (an ``LSP`` after a host stall does not feed the
        watchdog of the cycles that should have seen the stall; a ``CUT`` drops
        nothing those cycles execute), and its reply describes the robot at the
        last cycle due. The receiving thread runs the cycles due itself unless
        another thread is running them: it waits for that one at most
        ``keep_up_wait``, then leaves the request to it and returns (a thread
        held up inside a tick must not hold up the host's sends; the reply
        then comes when the tick goes on, as late as the drive's clock is).
        """
        with self._inbox_lock:
            self._inbox.append((sim, data, self.twin.now()))
        if self._ticking == threading.get_ident():
            return False  # sent from inside a cycle (a reply's receiver): handled after it
        return self._take_inbox(self.keep_up_wait)

    def _take_inbox(self, wait: float, receiving: bool = True) -> bool:
        """Run what the queued requests need unless another thread does; True if this one did.

        After letting go of the clock it looks again: a request left to this
        thread while it ran cycles (its sender found the clock busy) is not left
        behind when no other thread ticks (a rack on a fake clock).
        """
        done = False
        while self._inbox:
            if wait > 0:
                got = self._tick_lock.acquire(timeout=wait)
            else:
                got = self._tick_lock.acquire(blocking=False)
            if not got:
                return done  # the thread inside a tick handles them, in order
            try:
                ran = self._keep_up_locked()
                if receiving:
                    self.kept_up += ran
                done = True
            finally:
                self._tick_lock.release()
            wait = 0.0
        return done

    def _keep_up_locked(self) -> int:
        """Run the cycles due, marking the calling thread (holding the tick lock) as their runner.

        What :meth:`deliver` gets from that thread, sent from inside a cycle (a
        reply's receiver), is handled after the cycle, not inside it. (Inline,
        not a context manager: it runs for every request.)
        """
        self._ticking = threading.get_ident()
        try:
            before = self._cycle
            while self._tick():
                pass
            return self._cycle - before
        finally:
            self._ticking = None

    def _tick(self) -> bool:
        now = self.twin.now()
        due = math.floor(now / self.tick_period + 1e-9)
        if due - self._cycle > self.idle_skip and self._at_rest():
            # Nothing moves and nothing is due to: the missed cycles would only
            # hold the robot where it stands, so the clock skips them. Replayed
            # instead (at a few times real time), they would leave the drives
            # answering from the past when the next motion starts: feedback that
            # lags the set-points by the backlog, which the host takes for a
            # following error.
            self.skipped += due - self._cycle - 1
            self._cycle = due - 1
            self.twin.skip(self._cycle * self.tick_period)
        behind = (due - self._cycle) * self.tick_period
        if behind > self.lag_warning and not self._lag_logged:
            self._lag_logged = True  # the robot is not at rest: every cycle is run
            log.warning("simulator %.0f ms behind its clock while moving: replaying", 1e3 * behind)
        elif behind <= self.lag_warning:
            self._lag_logged = False
        last = min(due, self._cycle + self.catch_up)
        self._handle_arrived()
        while self._cycle < last:
            self._cycle += 1
            t = self._cycle * self.tick_period
            for c in self.controllers:
                c.command(t)
            self.twin.advance(t)
            for c in self.controllers:
                c.supervise(t)
            self._handle_arrived()
        return last < due

    def _handle_arrived(self) -> None:
        """Handle, in order, the requests that arrived by the time of the last cycle run."""
        period = self.tick_period
        while self._inbox:
            sim, data, at = self._inbox[0]
            if math.floor(at / period + 1e-9) > self._cycle:
                return  # arrived after this cycle's time: after the next one
            with self._inbox_lock:
                self._inbox.popleft()
            try:
                sim.feed(data, at)
            except Exception:  # it does not raise; the clock must go on
                log.exception("%s: receive failed", sim.name)

    def _at_rest(self) -> bool:
        """Every drive idle and every motor slower than :attr:`rest_speed`."""
        if not all(c.idle() for c in self.controllers):
            return False
        return float(np.abs(self.twin.motor_velocities).max()) < self.rest_speed

    # Clock ------------------------------------------------------------------

    def start(self) -> SimRack:
        """Start the clock thread (idempotent)."""
        if self._thread is None:
            self._stop.clear()
            self._thread = threading.Thread(target=self._run, name="sim-clock", daemon=True)
            self._thread.start()
        return self

    def _run(self) -> None:
        period = self.tick_period
        t0 = time.monotonic()
        k = 0
        last = t0
        while not self._stop.is_set():
            behind = False
            try:
                behind = self.tick()
            except Exception:  # a simulator bug must not freeze the motors' clock
                log.exception("simulator tick failed")
            if behind:  # the rest of the backlog next, after the others' turn
                time.sleep(self.yield_time)
                continue
            now = time.monotonic()
            self.max_tick_gap = max(self.max_tick_gap, now - last)
            last = now
            k = max(k + 1, int((now - t0) / period))
            delay = t0 + k * period - time.monotonic()
            if delay > 0:
                time.sleep(delay)

    def close(self) -> None:
        """Stop the clock and every server."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=1.0)
            self._thread = None
        for s in self._servers:
            s.close()
        for fd in self._fds:
            try:
                os.close(fd)
            except OSError:
                pass
        self._servers.clear()
        self._fds.clear()

    def __enter__(self) -> SimRack:
        return self.start()

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()

    # In-process -------------------------------------------------------------

    def loopback(self, index: int) -> LoopbackTransport:
        """A host-side transport connected in-process to controller ``index``."""
        host, ctrl = loopback_pair(self.controllers[index].name)
        sim = self.controllers[index]
        ctrl.open(_Feeder(self, sim))
        sim.attach(ctrl.write)
        return host

    # TCP --------------------------------------------------------------------

    def serve_tcp(self, host: str = "127.0.0.1", port: int = 0) -> list[int]:
        """Listen for each controller on its own port (``port`` for the first, then +1, ...).

        Port 0 picks free ports. Returns the ports, in controller order.
        """
        ports = []
        for i, sim in enumerate(self.controllers):
            srv = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
            srv.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            srv.bind((host, port + i if port else 0))
            srv.listen(1)
            self._servers.append(srv)
            ports.append(srv.getsockname()[1])
            threading.Thread(
                target=self._accept, args=(srv, sim), name=f"sim-tcp-{sim.name}", daemon=True
            ).start()
        return ports

    def _accept(self, srv: socket.socket, sim: SimController) -> None:
        while not self._stop.is_set():
            try:
                conn, _ = srv.accept()
            except OSError:
                return
            conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            sim.attach(conn.sendall)
            try:
                while True:
                    data = conn.recv(4096)
                    if not data:
                        break
                    _feed(self, sim, data)
            except OSError:
                pass
            finally:
                sim.detach()
                conn.close()
                log.info("%s: host disconnected", sim.name)

    # Pseudo-terminals -------------------------------------------------------

    def serve_pty(self) -> list[str]:
        """Open a pseudo-terminal for each controller; returns the device paths to open."""
        paths = []
        for sim in self.controllers:
            master, slave = os.openpty()
            tty.setraw(slave)
            self._fds += [master, slave]  # keeping the slave open: no hang-up on host close
            paths.append(os.ttyname(slave))

            def write(data: bytes, fd: int = master) -> None:
                os.write(fd, data)

            sim.attach(write)
            threading.Thread(
                target=self._pty_reader, args=(master, sim), name=f"sim-pty-{sim.name}", daemon=True
            ).start()
        return paths

    def _pty_reader(self, fd: int, sim: SimController) -> None:
        while not self._stop.is_set():
            try:
                data = os.read(fd, 4096)
            except OSError:
                return
            if data:
                _feed(self, sim, data)
