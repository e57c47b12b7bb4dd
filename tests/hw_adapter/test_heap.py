"""The collector around executions (``pause_gc``): frozen once, never during a motion.

The mechanism, not its timing: what is frozen when, what a later start collects,
whether the collector runs while an execution is live. Executions on virtual time
(tests/support/hw.py), the collector's own state read with ``gc``.
"""

from __future__ import annotations

import gc
import weakref
from contextlib import ExitStack

import pytest

import hw_adapter.execution.manager
from hw_adapter.controller import StreamMode
from hw_adapter.demo import demo_plan
from hw_adapter.execution import ExecutionConfig
from hw_adapter.execution.heap import CollectorPause, freeze_baseline
from hw_adapter.recorder import InMemoryRecorder
from hw_adapter.safety import SafetyConfig
from hw_adapter.states import ExecutionState
from tests.support.hw import RackTime, execute, sim_manager, virtual_execution

CONFIG = ExecutionConfig(
    mode=StreamMode.LIVE, safety=SafetyConfig(watchdog=0.035, feedback_timeout=0.1)
)
MOVING = (ExecutionState.APPROACHING, ExecutionState.RUNNING, ExecutionState.STOPPING)


class Cyclic:
    """An object that only the collector can free (it refers to itself)."""

    def __init__(self) -> None:
        self.me = self


@pytest.fixture
def manager():
    """A homed manager on an in-process simulator on virtual time."""
    clock = RackTime()
    with ExitStack() as stack:
        m, rack, _ = sim_manager(CONFIG, InMemoryRecorder(), time=clock)
        stack.callback(rack.close)
        stack.enter_context(virtual_execution(clock))
        stack.callback(m.close)
        m.open()
        m.home()
        yield m


def test_garbage_alive_at_a_start_is_collected_before_the_next_one(manager) -> None:
    """A reference cycle alive when an execution starts and dropped after it is freed
    by the next start's collection. Before, each start froze the heap: the cycle went
    into the permanent generation alive, and once dropped it was never collected."""
    plan = demo_plan()
    kept = Cyclic()
    ref = weakref.ref(kept)
    _, st = execute(manager, plan)
    assert st.state is ExecutionState.COMPLETED, st.detail
    assert ref() is not None  # still referred to: alive
    del kept
    manager.driver.home()  # the motors back at home: the plan again, with an approach
    _, st = execute(manager, plan, approach=True)
    assert st.state is ExecutionState.COMPLETED, st.detail
    assert ref() is None, "a cycle dropped after a start was frozen for good"


def test_the_collector_never_runs_while_an_execution_is_live(manager) -> None:
    """From the motion's first cycle to its end no collection runs, however much
    cyclic garbage is made; the collector runs again once the execution has ended."""
    seen: list[tuple[str, ExecutionState | None]] = []
    states: list[bool] = []

    def during(phase: str, info: dict[str, int]) -> None:
        run = manager._current
        if phase == "start":
            seen.append(("collection", None if run is None else run.state))

    def cycle(k: int) -> None:
        states.append(gc.isenabled())
        for _ in range(2000):  # far beyond generation 0's threshold (700)
            Cyclic()

    enabled = gc.isenabled()
    gc.callbacks.append(during)
    try:
        _, st = execute(manager, demo_plan(), cycle)
    finally:
        gc.callbacks.remove(during)
    assert st.state is ExecutionState.COMPLETED, st.detail
    assert len(states) > 500 and not any(states)  # paused in every cycle
    assert not [s for _, s in seen if s in MOVING], seen
    assert gc.isenabled() is enabled  # as it was before the start


def test_the_baseline_is_frozen_once_per_process() -> None:
    freeze_baseline()
    frozen = gc.get_freeze_count()
    assert frozen > 0
    assert freeze_baseline() is False
    assert gc.get_freeze_count() == frozen


@pytest.mark.parametrize("pause", [True, False])
def test_a_manager_freezes_the_baseline_before_it_connects(monkeypatch, pause) -> None:
    """The baseline's full collection runs before the controllers are connected (no bus
    cycle, no heartbeat is running yet), and only with ``pause_gc``."""
    calls: list[str] = []
    monkeypatch.setattr(
        hw_adapter.execution.manager, "freeze_baseline", lambda: calls.append("freeze")
    )
    config = ExecutionConfig(mode=StreamMode.LIVE, pause_gc=pause)
    m, rack, _ = sim_manager(config, InMemoryRecorder(), time=RackTime())
    connect = m.driver.connect
    monkeypatch.setattr(m.driver, "connect", lambda: (calls.append("connect"), connect()))
    try:
        m.open()
    finally:
        m.close()
        rack.close()
    assert calls == (["freeze", "connect"] if pause else ["connect"])


def test_a_pause_resumes_only_a_collector_that_ran() -> None:
    enabled = gc.isenabled()
    try:
        gc.disable()
        pause = CollectorPause(True)
        pause.begin()
        pause.end()
        assert not gc.isenabled()  # it was off before: left off
        gc.enable()
        pause.begin()
        assert not gc.isenabled()
        pause.end()
        assert gc.isenabled()
        off = CollectorPause(False)
        off.begin()
        assert gc.isenabled()  # pause_gc=False leaves it alone
        off.end()
        assert gc.isenabled()
    finally:
        if enabled:
            gc.enable()
        else:
            gc.disable()
