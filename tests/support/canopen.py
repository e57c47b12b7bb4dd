"""Helpers of the CANopen tests: a robot of simulated CiA 402 drives on a fresh virtual channel.

:class:`Rig` is the driver of ``canopen://virtual/<fresh channel>?<query>&simulate=1``
with the simulated drives at hand (fault injection, inspection) and a
:class:`FrameLog`: the test's own bus on the same channel, recording every
frame, as a bus analyser would. With ``manual=True`` nothing runs on a clock:
the test steps the cycle (SYNC) and the drives' monitoring itself.

With ``virtual=True`` the rig runs on virtual time: one :class:`VirtualClock` for
the host's bus and controllers, the drives (their heartbeats too) and the plant,
moved only by :meth:`Rig.sleep` (and :meth:`Rig.step`), which runs every cycle
and every look of the drives at their watchdogs due on the way, each to its end
(every frame it causes handled on both sides before the clock moves on).
:func:`virtual_execution` puts the execution loops of an
:class:`~hw_adapter.ExecutionManager` on the same time: their sleeps are the
rig's, so an execution is the same sequence of cycles whatever the load of the
machine.
"""

from __future__ import annotations

import threading
import time
import uuid
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from types import TracebackType

import can
import numpy as np

import hw_adapter.canopen.controller
from hw_adapter.addresses import CanopenAddress, parse_controller_url
from hw_adapter.canopen.bus import CanopenBus
from hw_adapter.canopen.connect import canopen_driver
from hw_adapter.canopen.controller import Cia402Controller
from hw_adapter.canopen.sim.drives import SimulatedDrives, hold_horizon, twin_gains
from hw_adapter.canopen.sim.plant import LoopbackPlant, Plant
from hw_adapter.demo import DEMO_LIMITS
from hw_adapter.driver import RobotDriver
from hw_adapter.sim.twin import RobotTwin
from planner.model.limits import Limits
from planner.robot import Robot
from tests.support.virtual import VirtualClock, on_virtual_time

__all__ = [
    "FrameLog",
    "Rig",
    "controllers_on_virtual_time",
    "fresh_channel",
    "virtual_execution",
    "wait_for",
]

BARRIER_TO_DRIVES = 0x6E0
"""COB-ID of the rig's barrier frame, host bus to drives (unused by CANopen: 0x680-0x6FF)."""
BARRIER_TO_HOST = 0x6E1
"""COB-ID of the drives' answer to it."""
BARRIER_TIMEOUT = 10.0
"""Longest wait for the frames of one virtual cycle to be handled, s (a bound on the
test, never an assertion on timing)."""
REPLY_TIMEOUT = 10.0
"""On virtual time, the controllers' wait for an SDO answer or a boot-up message, s:
the simulated drives answer on their bus's thread, a hand-off between threads on a
loaded machine, not a time of the simulated world."""
STATE_TIMEOUT = 2.0
"""On virtual time, the controllers' wait for a statusword, s. It comes from the
drives' thread as well; a step that needs virtual time to pass (a disable while the
drive drops the PDOs, the clock standing still during the wait) ends at this bound,
and the controllers ignore the wait's result there."""


@contextmanager
def virtual_execution(rig: Rig) -> Iterator[None]:
    """The execution loops (and the driver's waits) on the rig's virtual time.

    Inside, ``time.monotonic`` of the live and buffered loops, of
    :class:`~hw_adapter.execution.run.ExecutionRun` and of
    :meth:`~hw_adapter.driver.RobotDriver.wait_stopped` is the rig's clock, their
    ``time.sleep`` is :meth:`Rig.sleep`, and every run's cycle
    :class:`~hw_adapter.streamer.Ticker` ticks on them: the execution thread
    moves the world, cycle by cycle, and nothing else does
    (:func:`tests.support.virtual.on_virtual_time`).
    """
    assert rig.clock is not None, "virtual_execution needs Rig(virtual=True)"
    with on_virtual_time(rig.clock, rig.sleep):
        yield


class _VirtualWait(threading.Condition):
    """A controller's "something changed" condition whose waits move virtual time.

    ``wait(timeout)`` lets go of the controller's lock (all its levels, as a
    condition does), moves the rig's clock on by ``timeout`` (every cycle due on
    the way run to its end: every frame answered and handled) and takes the lock
    back; the caller then looks again at what it waits for. Notifications have
    no one to wake.
    """

    def __init__(self, lock: threading.RLock, sleep: Callable[[float], None]) -> None:
        super().__init__(lock)
        self._move = sleep

    def wait(self, timeout: float | None = None) -> bool:
        assert timeout is not None, "a controller's wait on virtual time needs a timeout"
        saved = self._release_save()  # type: ignore[attr-defined]
        try:
            self._move(timeout)
        finally:
            self._acquire_restore(saved)  # type: ignore[attr-defined]
        return True


@contextmanager
def controllers_on_virtual_time(rig: Rig) -> Iterator[None]:
    """The controllers' own waits (homing, mode changes, enabling) on the rig's virtual time.

    On the wall clock a controller waits for the drives while the test steps the
    cycles beside it (:meth:`Rig.stepping`), so how many cycles a homing takes,
    and the twin's state when its brakes close after it, depend on the machine's
    load. Inside, the waiting thread moves the clock itself: its polls sleep
    :meth:`Rig.sleep` and its waits for a statusword move the clock by their
    timeout, so a homing is the same sequence of cycles on every run. Call the
    controllers from the test's thread; nothing else may step the rig meanwhile.
    """
    assert rig.clock is not None, "controllers_on_virtual_time needs Rig(virtual=True)"
    kept = [c._changed for c in rig.controllers]
    with on_virtual_time(rig.clock, rig.sleep, (hw_adapter.canopen.controller,)):
        for c in rig.controllers:
            c._changed = _VirtualWait(c._lock, rig.sleep)
        try:
            yield
        finally:
            for c, changed in zip(rig.controllers, kept, strict=True):
                c._changed = changed


def fresh_channel() -> str:
    """A virtual channel no other test uses."""
    return f"test-{uuid.uuid4().hex[:12]}"


def wait_for(predicate: Callable[[], object], timeout: float = 3.0, what: str = "") -> object:
    """Poll ``predicate`` until it is true; its value (fails the test after ``timeout`` s)."""
    deadline = time.monotonic() + timeout
    while True:
        value = predicate()
        if value:
            return value
        if time.monotonic() > deadline:
            raise AssertionError(f"not within {timeout} s: {what or predicate}")
        time.sleep(0.002)


class FrameLog:
    """Every frame on a channel, as (host time, COB-ID, data), in bus order."""

    def __init__(self, channel: str) -> None:
        self.bus = can.Bus(interface="virtual", channel=channel)
        self.frames: list[tuple[float, int, bytes]] = []
        self._lock = threading.Lock()
        self.barriers = threading.Condition()
        self.barrier_seen = 0
        self._notifier = can.Notifier(self.bus, [self._on], timeout=0.05)

    def _on(self, msg: can.Message) -> None:
        if msg.arbitration_id in (BARRIER_TO_DRIVES, BARRIER_TO_HOST):  # the rig's, not the bus's
            if msg.arbitration_id == BARRIER_TO_HOST:
                with self.barriers:
                    self.barrier_seen = max(self.barrier_seen, int.from_bytes(msg.data, "little"))
                    self.barriers.notify_all()
            return
        with self._lock:
            self.frames.append((time.monotonic(), msg.arbitration_id, bytes(msg.data)))

    def of(self, cob_id: int) -> list[bytes]:
        """Data of the frames with ``cob_id``."""
        with self._lock:
            return [d for _, c, d in self.frames if c == cob_id]

    def clear(self) -> None:
        """Forget what was recorded."""
        with self._lock:
            self.frames.clear()

    def close(self) -> None:
        """Leave the channel."""
        self._notifier.stop()
        self.bus.shutdown()


class Rig:
    """Three simulated CiA 402 drives and the robot's driver on a fresh virtual channel.

    Parameters
    ----------
    query : str
        The URL's query without ``simulate`` (e.g. ``"nodes=1,2,3&rate_hz=250"``).
    motors : ndarray, shape (3, 2), optional
        Power-on positions (the home pose's motors by default); the home switches
        are there too unless ``home`` is given.
    manual : bool
        No cycle thread and no drive clock: :meth:`step` runs them.
    limits : Limits
    connect : bool
        Connect the driver on entering (not when an ExecutionManager opens it).
    twin : bool
        The drives move the digital twin of the robot (its dynamics, force-limited
        position loops) instead of the loopback plant.
    virtual : bool
        Everything on one :class:`VirtualClock` (:attr:`clock`), moved by
        :meth:`sleep` and :meth:`step` only (implies ``manual``).
    """

    def __init__(
        self,
        query: str = "nodes=1,2,3",
        motors: np.ndarray | None = None,
        home: np.ndarray | None = None,
        manual: bool = False,
        limits: Limits = DEMO_LIMITS,
        connect: bool = True,
        twin: bool = False,
        virtual: bool = False,
    ) -> None:
        self.robot = Robot.paper()
        self.channel = fresh_channel()
        address = parse_controller_url(f"canopen://virtual/{self.channel}?{query}&simulate=1")
        assert isinstance(address, CanopenAddress)
        self.address = address
        start = self.robot.inverse_kinematics(self.robot.home_pose()) if motors is None else motors
        self.clock = VirtualClock() if virtual else None
        clock = time.monotonic if self.clock is None else self.clock
        plant: Plant = (
            RobotTwin(self.robot, start, clock=clock, gains=twin_gains(address, limits.force))
            if twin
            else LoopbackPlant(start, clock, horizon=hold_horizon(address))
        )
        self.drives = SimulatedDrives(
            address,
            start,
            home=home,
            plant=plant,
            clock=clock,
            thread=not (manual or virtual),
            clocked_heartbeat=virtual,
            frame_clock=None if virtual else time.time,
        )
        if virtual:
            bus = CanopenBus(address, clock=clock, thread=False, simulator=self.drives.start)
            self.driver: RobotDriver = RobotDriver(
                [
                    Cia402Controller(bus, layout, f"motor{i}", self.robot.params, limits)
                    for i, layout in enumerate(address.controllers)
                ]
            )
        else:
            self.driver = canopen_driver(address, self.robot, limits, simulator=self.drives.start)
        self.controllers: list[Cia402Controller] = list(self.driver.controllers)  # type: ignore[arg-type]
        if virtual:
            for c in self.controllers:
                c.sdo_timeout = c.boot_timeout = REPLY_TIMEOUT
                c.state_timeout = STATE_TIMEOUT
        self.bus = self.controllers[0].bus
        if manual:
            self.bus._thread_wanted = False
        self.frames = FrameLog(self.channel)
        self._connect = connect
        self._time_lock = threading.RLock()
        self._cycles = 0  # virtual: cycle k is due at k * period
        self._watches = 0  # and the drives' k-th look at k * watch_period
        self._barrier = threading.Condition()
        self._barrier_sent = 0
        self._barrier_seen = 0
        self._barrier_on: object = None  # the host network the barrier is subscribed on

    def __enter__(self) -> Rig:
        if self._connect:
            self.driver.connect()
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.driver.close()
        self.frames.close()

    # Virtual time ------------------------------------------------------------------

    def sleep(self, seconds: float) -> None:
        """Move the virtual clock ``seconds`` on, running what falls due on the way.

        In time order: the drives' own monitoring every ``watch_period`` (as their
        clock thread does: heartbeats, deadlines, the plant brought up to the
        clock), the host's cycle every bus period (RPDOs, SYNC, heartbeat, checks;
        after the monitoring due at the same instant). Each is run to its end: it
        returns once the drives have handled every frame of it and the host every
        frame they sent back, and the test's :class:`FrameLog` every frame of it (a
        barrier frame the drives answer, behind those frames in every bus's queue).
        """
        assert self.clock is not None, "sleep needs Rig(virtual=True)"
        period, watch_period = self.bus.period, self.drives.watch_period
        with self._time_lock:
            end = self.clock.t + max(0.0, seconds)
            while True:
                cycle_at = (self._cycles + 1) * period
                watch_at = (self._watches + 1) * watch_period
                at = min(cycle_at, watch_at)
                if at > end + 1e-9:
                    break
                self.clock.t = max(self.clock.t, at)
                if watch_at <= at + 1e-9:
                    self._watches += 1
                    self.drives.watch()
                if cycle_at <= at + 1e-9:
                    self._cycles += 1
                    self.bus.cycle()
                self._sync_frames()
            self.clock.t = max(self.clock.t, end)

    def _sync_frames(self) -> None:
        network, drives = self.bus.network, self.drives.network
        assert network is not None and drives is not None, "the bus is not open"
        if self._barrier_on is not network:
            drives.subscribe(
                BARRIER_TO_DRIVES, lambda cob, data, ts: drives.send_message(BARRIER_TO_HOST, data)
            )
            network.subscribe(BARRIER_TO_HOST, self._on_barrier)
            self._barrier_on = network
        with self._barrier:
            self._barrier_sent += 1
            n = self._barrier_sent
        network.send_message(BARRIER_TO_DRIVES, n.to_bytes(4, "little"))
        with self._barrier:
            if not self._barrier.wait_for(lambda: self._barrier_seen >= n, BARRIER_TIMEOUT):
                raise AssertionError(f"a virtual cycle's frames not handled in {BARRIER_TIMEOUT} s")
        log = self.frames  # and recorded: the answer comes behind every frame of the cycle
        with log.barriers:
            if not log.barriers.wait_for(lambda: log.barrier_seen >= n, BARRIER_TIMEOUT):
                raise AssertionError(f"a virtual cycle's frames not logged in {BARRIER_TIMEOUT} s")

    def _on_barrier(self, cob: int, data: bytearray, ts: float) -> None:
        with self._barrier:
            self._barrier_seen = max(self._barrier_seen, int.from_bytes(data, "little"))
            self._barrier.notify_all()

    def step(self, n: int = 1) -> None:
        """``n`` cycles by hand: RPDOs and SYNC, the drives' monitoring, their TPDOs arrived."""
        if self.clock is not None:
            for _ in range(n):
                self.sleep((self._cycles + 1) * self.bus.period - self.clock.t)
            return
        for _ in range(n):
            self.bus.cycle()
            at = self.bus.last_sync_at
            wait_for(
                lambda at=at: all(
                    (fb := c.feedback()) is not None and fb[1] >= at for c in self.controllers
                ),
                what="the position TPDOs of the cycle",
            )
            self.drives.watch()  # after the drives took the SYNC: its age is not a loss

    def stepping(self, what: Callable[[], object], timeout: float = 10.0) -> object:
        """Call ``what`` on a thread while stepping the cycles by hand; its result."""
        out: list[object] = []
        errors: list[BaseException] = []

        def run() -> None:
            try:
                out.append(what())
            except BaseException as exc:
                errors.append(exc)

        t = threading.Thread(target=run, daemon=True)
        t.start()
        deadline = time.monotonic() + timeout
        while t.is_alive():
            assert time.monotonic() < deadline, f"{what} did not return while stepping"
            self.step()
        if errors:
            raise errors[0]
        return out[0]

    def home(self) -> None:
        """Home and disable the drives.

        On virtual time the controllers' waits move the clock
        (:func:`controllers_on_virtual_time`); manual, the cycles are stepped beside
        them (:meth:`stepping`).
        """
        if self.bus._thread_wanted:
            self.driver.home()
        elif self.clock is not None:
            with controllers_on_virtual_time(self):
                self.driver.home()
        else:
            self.stepping(self.driver.home)
        self.driver.disable()

    def drive(self, motor: int, axis: int = 0):
        """The simulated drive of a motor's axis."""
        return self.drives.drive(motor, axis)
