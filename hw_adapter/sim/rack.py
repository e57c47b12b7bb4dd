"""Several simulated controllers on one real-time clock, served in-process, over TCP or ptys."""

from __future__ import annotations

import logging
import os
import socket
import threading
import time
import tty
from collections.abc import Sequence
from types import TracebackType

import numpy as np

from hw_adapter.sim.dynamics import DriveParams
from hw_adapter.sim.engine import SimController
from hw_adapter.transport import LoopbackTransport, loopback_pair

__all__ = ["SimRack"]

log = logging.getLogger(__name__)


class _Feeder:
    """Adapts a controller-side loopback end to :meth:`SimController.feed`."""

    def __init__(self, sim: SimController) -> None:
        self.sim = sim

    def notify(self, data: bytes) -> None:
        self.sim.feed(data)

    def on_error(self, exc: BaseException) -> None:
        self.sim.detach()


class SimRack:
    """Simulated controllers sharing one clock thread.

    Parameters
    ----------
    positions : sequence of array_like, shape (2,)
        Power-up position of each controller's motor, m.
    home_positions : sequence of array_like, shape (2,), optional
        Where homing leaves each motor, m (the power-up positions by default).
    params : DriveParams, optional
    names : sequence of str, optional

    Attributes
    ----------
    tick_period : float
        Period of the clock thread, s.
    """

    tick_period = 0.001

    def __init__(
        self,
        positions: Sequence[np.ndarray | tuple[float, float]],
        home_positions: Sequence[np.ndarray | tuple[float, float]] | None = None,
        params: DriveParams | None = None,
        names: Sequence[str] | None = None,
    ) -> None:
        homes = home_positions if home_positions is not None else positions
        names = names or [f"motor{i}" for i in range(len(positions))]
        self.controllers = [
            SimController(n, params, p, h) for n, p, h in zip(names, positions, homes, strict=True)
        ]
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._servers: list[socket.socket] = []
        self._fds: list[int] = []
        self.max_tick_gap = 0.0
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
    def for_robot(cls, motors: np.ndarray, params: DriveParams | None = None) -> SimRack:
        """A rack of three controllers at and homing to motor centres ``motors`` (3, 2), m."""
        m = np.asarray(motors, dtype=float).reshape(3, 2)
        return cls(list(m), list(m), params)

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
            for c in self.controllers:
                c.tick()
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
        ctrl.open(_Feeder(sim))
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
                    sim.feed(data)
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
                sim.feed(data)
