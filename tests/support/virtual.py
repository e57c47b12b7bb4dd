"""Virtual time for the execution loops: a clock only the test moves, and the patching.

Both simulator harnesses use it: the CANopen rig (tests/support/canopen.py,
``Rig(virtual=True)``) and the line-protocol rack (tests/support/hw.py,
:class:`~tests.support.hw.RackTime`). Each brings its own ``sleep``, which moves
the clock on and runs the simulated world's cycles due on the way;
:func:`on_virtual_time` makes that clock and that sleep the ``time`` of the
execution loops, so the execution thread moves the world, cycle by cycle, and
nothing else does.
"""

from __future__ import annotations

import functools
import time
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from types import ModuleType, SimpleNamespace

import pytest

import hw_adapter.driver
import hw_adapter.execution.buffered
import hw_adapter.execution.live
import hw_adapter.execution.run
from hw_adapter.streamer import Ticker

__all__ = ["EXECUTION_MODULES", "VirtualClock", "on_virtual_time"]

EXECUTION_MODULES: tuple[ModuleType, ...] = (
    hw_adapter.execution.run,
    hw_adapter.execution.live,
    hw_adapter.execution.buffered,
    hw_adapter.driver,
)
"""The modules whose ``time`` an execution's timing comes from: the live and buffered
loops, :class:`~hw_adapter.execution.run.ExecutionRun` and
:meth:`~hw_adapter.driver.RobotDriver.wait_stopped`."""


class VirtualClock:
    """A clock only the test moves, s."""

    def __init__(self) -> None:
        self.t = 0.0

    def __call__(self) -> float:
        return self.t


@contextmanager
def on_virtual_time(
    clock: Callable[[], float],
    sleep: Callable[[float], None],
    modules: Sequence[ModuleType] = EXECUTION_MODULES,
) -> Iterator[None]:
    """``time.monotonic`` of ``modules`` is ``clock``, their ``time.sleep`` is ``sleep``.

    And every run's cycle :class:`~hw_adapter.streamer.Ticker` ticks on them. Wall
    time (``time.time``, ``time.perf_counter``) is left alone.
    """
    shim = SimpleNamespace(
        monotonic=clock, sleep=sleep, time=time.time, perf_counter=time.perf_counter
    )
    with pytest.MonkeyPatch.context() as mp:
        for module in modules:
            mp.setattr(module, "time", shim)
        mp.setattr(
            hw_adapter.execution.run, "Ticker", functools.partial(Ticker, clock=clock, sleep=sleep)
        )
        yield
