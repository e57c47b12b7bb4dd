"""The simulated controllers of the default service: in a process of their own, or in-process.

The mock exercises the same protocol, link checks and safety code as real
hardware, and moves the robot's digital twin
(:class:`~hw_adapter.sim.twin.RobotTwin`): its coupled dynamics under each
axis's force limit.

* :func:`mock_process_driver` (the controller URL ``mock``): the three simulated
  controllers run in a child process (``python -m hw_adapter.sim``) on loopback
  TCP, as hardware runs beside its host. The simulation (the drives' 1 kHz
  cycles, the twin, handling every request) costs more CPU than the execution
  loop that streams to it; in the loop's interpreter the two needed about one
  core together on a two-core EPYC, and a buffered motion lost its look-ahead
  (``benchmarks/bench_stream_cost.py``, docs/hw_adapter.md "The mock in its own
  process"). The child ends with its parent (``--lifeline``: its standard input
  closes, even when the parent is killed).
* :func:`mock_driver`: a :class:`MockController` per motor, whose transport is an
  in-process pipe to a simulated controller (tests, virtual time, any robot).
"""

from __future__ import annotations

import atexit
import logging
import queue
import subprocess
import sys
import threading

import numpy as np

from hw_adapter.addresses import parse_line_endpoint
from hw_adapter.controller import ProtocolController
from hw_adapter.driver import RobotDriver
from hw_adapter.errors import SimProcessError
from hw_adapter.sim.drive import DriveParams
from hw_adapter.sim.engine import SimController
from hw_adapter.sim.rack import SimRack
from hw_adapter.transport import Receiver, TcpTransport
from planner.robot import Robot

__all__ = [
    "MockController",
    "SimProcess",
    "SimProcessController",
    "mock_driver",
    "mock_process_driver",
]

log = logging.getLogger(__name__)


class MockController(ProtocolController):
    """Controller ``index`` of a :class:`~hw_adapter.sim.SimRack`, in-process.

    Connecting starts the rack's clock; closing the last controller stops it.

    Attributes
    ----------
    sim : SimController
        The simulated controller (for fault injection and inspection).
    """

    def __init__(self, rack: SimRack, index: int) -> None:
        self.rack = rack
        self.sim: SimController = rack.controllers[index]
        self.transport = rack.loopback(index)
        super().__init__(self.transport, self.sim.name)

    def connect(self) -> None:
        """Start the simulation clock and connect."""
        self.rack.acquire()
        try:
            super().connect()
        except BaseException:
            self.rack.release()
            raise

    def close(self) -> None:
        """Disconnect; the rack's clock stops with the last controller."""
        super().close()
        self.rack.release()


def mock_driver(
    robot: Robot | None = None,
    params: DriveParams | None = None,
    motors: np.ndarray | None = None,
) -> RobotDriver:
    """Three mock controllers at (and homing to) the robot's home pose.

    Parameters
    ----------
    robot : Robot, optional
        ``Robot.paper()`` by default; the twin has its dynamics.
    params : DriveParams, optional
    motors : ndarray, shape (3, 2), optional
        Power-up motor centres, m (those of the home pose by default).
    """
    robot = robot or Robot.paper()
    m = motors if motors is not None else robot.inverse_kinematics(robot.home_pose())
    rack = SimRack.for_robot(np.asarray(m), params, robot=robot)
    return RobotDriver([MockController(rack, i) for i in range(3)])


START_TIMEOUT = 300.0
"""Longest wait for the simulator process to be ready, s: it imports the planner and
loads the twin's compiled kernel (~3 s on a two-core EPYC; its first start in a
checkout compiles the kernel, about a minute there)."""


class SimProcess:
    """The three simulated controllers in a child process, listening on loopback TCP.

    Started by the first :meth:`start` (the first controller connecting), and
    kept while this process lives: the simulated robot stays where it is
    between connections, as hardware does. One that ended (it crashed, or was
    killed) is started again, with a warning and its robot at the power-up
    pose, only by a :meth:`start` while no controller holds it: when the
    three connect afresh (the adapter's reset after a lost link), never under
    a connection that still holds the old one.

    Parameters
    ----------
    motors : ndarray, shape (3, 2)
        Power-up motor centres, m.
    variant : str
        Joint order of the paper's robot the twin is (``Robot.paper(variant)``).
    start_timeout : float
        Longest wait for the process to say it is ready, s.

    Attributes
    ----------
    process : subprocess.Popen or None
        None until started.

    Notes
    -----
    Its standard input is a pipe only this process writes to: it closes when
    this process ends, however (``kill -9`` too), and the simulator then ends
    (``--lifeline``). :meth:`close` (also run at exit) ends it at once.
    """

    def __init__(
        self, motors: np.ndarray, variant: str, start_timeout: float = START_TIMEOUT
    ) -> None:
        m = np.asarray(motors, dtype=float).reshape(3, 2)
        self.command = [
            sys.executable, "-m", "hw_adapter.sim", "--tcp", "127.0.0.1:0", "--lifeline",
            "--variant", variant, "--motors", ";".join(f"{x!r},{y!r}" for x, y in m.tolist()),
        ]  # fmt: skip
        self.start_timeout = start_timeout
        self.process: subprocess.Popen[str] | None = None
        self._addresses: list[tuple[str, int]] = []
        self._holders: set[int] = set()  # the motors whose connection holds this process
        self._lock = threading.Lock()
        atexit.register(self.close)

    def start(self, motor: int | None = None) -> list[tuple[str, int]]:
        """Start the process unless it runs; host and port of each controller, in motor order.

        Parameters
        ----------
        motor : int, optional
            The motor whose connection this is: it holds the process until
            :meth:`release`.

        Raises
        ------
        SimProcessError
            It ended (before it was ready, or since, under a connection that
            still holds it), or was not ready in time.
        """
        with self._lock:
            if self.process is not None and self.process.poll() is not None and not self._holders:
                log.warning(
                    "simulator process %d ended (exit code %s): starting a new one, its robot "
                    "at the power-up pose",
                    self.process.pid,
                    self.process.returncode,
                )
                self.close()
                self.process, self._addresses = None, []
            if self.process is None:
                self._spawn()
            assert self.process is not None
            code = self.process.poll()
            if code is not None:
                raise SimProcessError(f"ended (exit code {code})")
            if motor is not None:
                self._holders.add(motor)
            return list(self._addresses)

    def release(self, motor: int) -> None:
        """Motor ``motor``'s connection is closed (idempotent)."""
        with self._lock:
            self._holders.discard(motor)

    def _spawn(self) -> None:
        self.process = subprocess.Popen(
            self.command, stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True
        )
        lines: queue.Queue[str | None] = queue.Queue()
        threading.Thread(
            target=_read_lines, args=(self.process, lines), name="sim-process-out", daemon=True
        ).start()
        while True:
            try:
                line = lines.get(timeout=self.start_timeout)
            except queue.Empty:
                self.close()
                raise SimProcessError(f"not ready within {self.start_timeout:g} s") from None
            if line is None:
                code = self.process.wait()
                raise SimProcessError(f"ended (exit code {code}) before it was ready")
            if line == "ready":
                break
            _, address = line.split()  # "<name> tcp://host:port", as for PLANAR_CONTROLLER
            endpoint = parse_line_endpoint(address)
            self._addresses.append((endpoint.host, endpoint.port))
        log.info("simulator process %d: %s", self.process.pid, self._addresses)

    def close(self) -> None:
        """End the process (idempotent)."""
        p = self.process
        if p is None:
            return
        if p.poll() is None:
            p.terminate()
            try:
                p.wait(5.0)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()
        if p.stdin is not None:
            p.stdin.close()


def _read_lines(process: subprocess.Popen[str], lines: queue.Queue[str | None]) -> None:
    """Hand ``process``'s output to ``lines`` line by line; None at its end."""
    assert process.stdout is not None
    for line in process.stdout:
        lines.put(line.strip())
    lines.put(None)


class _SimProcessTransport(TcpTransport):
    """TCP to controller ``index`` of a :class:`SimProcess`, which opening starts."""

    independent = False  # the three share the simulator process the first one starts

    def __init__(self, sim: SimProcess, index: int) -> None:
        super().__init__("127.0.0.1", 0)
        self.sim, self.index = sim, index
        self.name = f"mock/motor{index}"

    def open(self, receiver: Receiver) -> None:
        """Start the simulator process (the first to open), then connect."""
        self.host, self.port = self.sim.start(self.index)[self.index]
        self.name = f"tcp://{self.host}:{self.port}"
        try:
            super().open(receiver)
        except BaseException:
            self.sim.release(self.index)
            raise

    def close(self) -> None:
        """Disconnect; the simulator process is no longer held by this motor."""
        try:
            super().close()
        finally:
            self.sim.release(self.index)


class SimProcessController(ProtocolController):
    """Controller ``index`` of a :class:`SimProcess` (started when the first connects).

    Attributes
    ----------
    sim_process : SimProcess
    """

    def __init__(self, sim: SimProcess, index: int) -> None:
        self.sim_process = sim
        super().__init__(_SimProcessTransport(sim, index), f"motor{index}")


def mock_process_driver(robot: Robot | None = None) -> RobotDriver:
    """Three simulated controllers in a child process, at (and homing to) the home pose.

    Nothing starts until the driver connects.

    Parameters
    ----------
    robot : Robot, optional
        ``Robot.paper()`` by default. The twin is the paper's robot in this
        robot's joint order (``Robot.paper(robot.params.joint_order)``); for
        another robot use :func:`mock_driver`.
    """
    robot = robot or Robot.paper()
    motors = np.asarray(robot.inverse_kinematics(robot.home_pose()))
    sim = SimProcess(motors, robot.params.joint_order.value)
    return RobotDriver([SimProcessController(sim, i) for i in range(3)])
