"""What the tests that run on the wall clock share (``@pytest.mark.realtime``).

These tests run against real time: the in-process simulator's clock thread
(one buffered execution in tests/hw_adapter/test_execution.py) or real
processes (tests/system). None of them asserts anything timed: every
wall-clock wait is a liveness bound (:data:`TIMEOUT` here;
:data:`~tests.support.processes.START_S` and
:data:`~tests.support.processes.RUN_S` for child processes) that only catches a
hang, and what is asserted is what was sent, recorded and ended in. The timing
bounds themselves (watchdogs, stalls, stops) are tested on virtual time
(tests/support/hw.py, tests/support/virtual.py, tests/support/canopen.py) and
as pure functions (tests/hw_adapter/test_supervision.py).
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from contextlib import contextmanager

from hw_adapter.realtime import set_fifo

TIMEOUT = 20.0
"""Longest wait for an execution to end, or for a thread to reach a point, s (a liveness
bound on the test, never an assertion)."""

PRIORITY = 10
"""SCHED_FIFO priority of a real-time test's threads, where the process may have it
(as the adapter process gives its own: docs/hw_adapter.md, "Scheduling")."""


@contextmanager
def realtime_threads(priority: int = PRIORITY) -> Iterator[str | None]:
    """The calling thread, and every thread it starts, under SCHED_FIFO where permitted.

    Yields why not (None when it was had); the thread's scheduling is restored after.
    """
    policy, param = os.sched_getscheduler(0), os.sched_getparam(0)
    refused = set_fifo(priority)
    try:
        yield refused
    finally:
        if refused is None:
            os.sched_setscheduler(0, policy, param)
