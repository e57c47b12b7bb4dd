"""Real-time scheduling (Linux ``SCHED_FIFO``) of the adapter's threads, where it may be had.

A thread under ``SCHED_FIFO`` is not preempted by ordinary processes (CPU
hogs, the web server, the planner's workers); it needs root or
``CAP_SYS_NICE``. Threads inherit the policy of the thread that starts them,
so :func:`started_at_priority` gives the I/O threads a driver starts (the
receive threads of a link, the in-process simulator's clock) the priority of
the loop they feed.
"""

from __future__ import annotations

import os
import threading
from collections.abc import Callable
from typing import TypeVar

__all__ = ["SWITCH_INTERVAL", "set_fifo", "started_at_priority"]

T = TypeVar("T")

SWITCH_INTERVAL = 5e-4
"""The interpreter switch interval of the adapter and of the simulator process, s
(Python's default is 5 ms).

A real-time thread waits at most about this long for the interpreter lock when
another thread of its process (telemetry, recording, a simulator's clock) holds it.
"""


def set_fifo(priority: int | None) -> str | None:
    """Put the calling thread under SCHED_FIFO at ``priority`` (1-99).

    Returns
    -------
    str or None
        None when done or not asked (``priority`` None); otherwise why not.
    """
    if priority is None:
        return None
    try:  # pid 0: the calling thread only (Linux)
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    except (OSError, AttributeError) as exc:
        return f"SCHED_FIFO {priority}: {exc}"
    return None


def started_at_priority(priority: int | None, start: Callable[[], T]) -> tuple[T, str | None]:
    """Call ``start()`` from a thread under SCHED_FIFO ``priority``: threads it starts inherit it.

    Returns
    -------
    result
        What ``start()`` returned (its exception is raised here).
    refused : str or None
        Why the priority could not be had (None when it was, or not asked).
    """
    if priority is None:
        return start(), None
    out: dict[str, object] = {}

    def body() -> None:
        out["refused"] = set_fifo(priority)
        try:
            out["result"] = start()
        except BaseException as exc:
            out["error"] = exc

    t = threading.Thread(target=body, name="start-at-priority")
    t.start()
    t.join()
    if "error" in out:
        raise out["error"]  # type: ignore[misc]
    return out["result"], out["refused"]  # type: ignore[return-value]
