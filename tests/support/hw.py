"""Test helpers: ready-made execution managers on the in-process simulator.

On the wall clock (:func:`sim_manager` alone) the rack's clock thread runs the
drive cycles. On virtual time (``sim_manager(time=RackTime())`` and
:func:`virtual_execution`) no thread does: :meth:`RackTime.sleep` moves the
clock and runs every drive cycle due on the way, the loopback transports deliver
on the sender's thread, and the execution loops, the driver's and controllers'
waits and the links' reply waits sleep on it, so an execution is the same
sequence of cycles whatever the load of the machine.
"""

from __future__ import annotations

import math
import threading
import time as _time
from collections.abc import Callable, Iterator
from contextlib import contextmanager

import numpy as np
import pytest

import hw_adapter.controller
import hw_adapter.link
from hw_adapter.controller import Controller, ProtocolController
from hw_adapter.demo import DEMO_LIMITS, demo_plan
from hw_adapter.driver import RobotDriver
from hw_adapter.execution import ExecutionConfig, ExecutionManager
from hw_adapter.execution.status import ExecutionStatus
from hw_adapter.protocol import Op
from hw_adapter.realtime import started_at_priority
from hw_adapter.recorder import ExecutionRecorder, InMemoryRecorder
from hw_adapter.sim.rack import SimRack
from hw_adapter.transport import RecordingTransport, Transport
from planner.model.limits import Limits
from planner.plan.plan import Plan
from planner.robot import Robot
from tests.support.realtime import TIMEOUT
from tests.support.virtual import EXECUTION_MODULES, VirtualClock, on_virtual_time

__all__ = ["RackTime", "execute", "once_at", "sim_manager", "virtual_execution"]

LINE_MODULES = (*EXECUTION_MODULES, hw_adapter.link, hw_adapter.controller)
"""What keeps time in a line-protocol execution: the loops, the driver's wait for
stopped motors, the links' feedback arrival times and reply deadlines, the
controllers' homing poll."""


class RackTime:
    """Virtual time of an in-process :class:`SimRack`: a clock only :meth:`sleep` moves.

    Attributes
    ----------
    clock : VirtualClock
        The rack's clock (give it to the rack: ``sim_manager(time=...)``), s.
    rack : SimRack or None
        The rack it drives, once built on :attr:`clock`.
    """

    def __init__(self) -> None:
        self.clock = VirtualClock()
        self.rack: SimRack | None = None
        self._lock = threading.RLock()

    def __call__(self) -> float:
        return self.clock()

    def sleep(self, seconds: float) -> None:
        """Move the clock ``seconds`` on, running every drive cycle due on the way, in order.

        Each cycle runs at its own time (the clock stands there while it runs), as
        the rack's clock thread would run it on a machine that is never late.
        The end is counted from the call: threads sleeping at once wake at their
        own ends, not one after the other.
        """
        rack = self.rack
        assert rack is not None, "RackTime.sleep before its rack was built"
        end = self.clock.t + max(0.0, seconds)
        period = rack.tick_period
        with self._lock:
            while True:
                offset = self.clock.t - rack.twin.now()  # clock time of the twin's 0
                at = (math.floor(rack.twin.now() / period + 1e-9) + 1) * period + offset
                if at > end + 1e-12:
                    break
                self.clock.t = max(self.clock.t, at)
                while rack.tick():
                    pass
            self.clock.t = max(self.clock.t, end)


class _VirtualEvent(threading.Event):
    """An event whose timed wait sleeps on virtual time (the world moves meanwhile)."""

    def __init__(self, time: RackTime) -> None:
        super().__init__()
        self._time = time

    def wait(self, timeout: float | None = None) -> bool:
        if timeout is None:
            return super().wait()
        end = self._time() + timeout
        step = self._time.rack.tick_period if self._time.rack is not None else 1e-3
        while not self.is_set() and self._time() < end - 1e-12:
            self._time.sleep(min(step, end - self._time()))
        return self.is_set()


@contextmanager
def virtual_execution(time: RackTime) -> Iterator[None]:
    """The line-protocol execution on the rack's virtual time (see the module docstring).

    A reply that does not come is waited for in virtual time too (the links'
    pending requests wait on a :class:`_VirtualEvent`): a reply timeout lasts
    exactly its length of simulated world.
    """
    assert time.rack is not None, "virtual_execution needs sim_manager(time=...)"

    class VirtualPending(hw_adapter.link._Pending):
        __slots__ = ()

        def __init__(self, seq: int, op: Op, deadline: float) -> None:
            super().__init__(seq, op, deadline)
            self.event = _VirtualEvent(time)

    with on_virtual_time(time, time.sleep, LINE_MODULES), pytest.MonkeyPatch.context() as mp:
        mp.setattr(hw_adapter.link, "_Pending", VirtualPending)
        yield


def sim_manager(
    config: ExecutionConfig | None = None,
    recorder: ExecutionRecorder | None = None,
    start: np.ndarray | None = None,
    record_bytes: bool = False,
    limits: Limits = DEMO_LIMITS,
    time: RackTime | None = None,
    wrap: Callable[[int, Transport], Transport] | None = None,
) -> tuple[ExecutionManager, SimRack, list[Transport]]:
    """A manager on an in-process simulator rack whose motors start at ``start`` (3, 2), m.

    By default they start at the demo plan's first set-point. With
    ``record_bytes`` each transport is a :class:`RecordingTransport`. When the
    configuration asks for real-time priority, the simulator's clock thread
    runs one step below it (where the process may have it): the simulated
    controllers stand for hardware with clocks of its own. With ``time`` the
    rack runs on that virtual time instead and its clock thread is never
    started (use the manager inside :func:`virtual_execution`). ``wrap(i,
    transport)`` returns the transport controller ``i``'s link uses (a test's
    fault injection).
    """
    robot = Robot.paper()
    first = demo_plan().motors[0] if start is None else np.asarray(start)
    rack = SimRack.for_robot(first, clock=_time.monotonic if time is None else time.clock)
    if time is not None:
        time.rack = rack
    transports: list[Transport] = []
    controllers: list[Controller] = []
    for i in range(3):
        tr: Transport = rack.loopback(i)
        if record_bytes:
            tr = RecordingTransport(tr)
        if wrap is not None:
            tr = wrap(i, tr)
        transports.append(tr)
        controllers.append(ProtocolController(tr, rack.controllers[i].name))
    if time is None:
        prio = None if config is None else config.realtime_priority
        started_at_priority(None if prio is None else max(1, prio - 1), rack.start)
    manager = ExecutionManager(
        RobotDriver(controllers), robot, limits, recorder or InMemoryRecorder(), config
    )
    return manager, rack, transports


def execute(
    m: ExecutionManager,
    plan: Plan,
    hook: Callable[[int], None] | None = None,
    approach: bool = False,
) -> tuple[str, ExecutionStatus]:
    """Run ``plan`` on ``m`` to its end (``hook`` called each cycle); its id and final status."""
    m.cycle_hook = hook
    eid = m.start(plan, approach=approach)
    st = m.wait(eid, TIMEOUT)
    assert st.finished, st
    return eid, st


def once_at(n: int, action: Callable[[], object]) -> Callable[[int], None]:
    """A cycle hook running ``action()`` once, in the first cycle ``k >= n``.

    On virtual time that is cycle ``n`` unless a stall before it skipped cycles
    (the ticker never sends them late). ``hook.fired`` holds the cycle it ran in.
    """
    fired: list[int] = []

    def hook(k: int) -> None:
        if k >= n and not fired:
            fired.append(k)
            action()

    hook.fired = fired  # type: ignore[attr-defined]
    return hook
