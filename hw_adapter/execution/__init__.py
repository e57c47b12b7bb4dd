"""Executions: approved plans streamed safely to the robot by an :class:`ExecutionManager`.

One module per job:

* :mod:`~hw_adapter.execution.manager`: :class:`ExecutionManager` (what the
  adapter process owns) and :func:`approve`;
* :mod:`~hw_adapter.execution.run`: one execution's thread and bookkeeping;
* :mod:`~hw_adapter.execution.live` and :mod:`~hw_adapter.execution.buffered`:
  the two real-time loops;
* :mod:`~hw_adapter.execution.supervision`: the safety decisions, as pure functions;
* :mod:`~hw_adapter.execution.refusals`: a refused set-point, named, as a stop;
* :mod:`~hw_adapter.execution.recording`: typed records, batching, the writer thread;
* :mod:`~hw_adapter.execution.config` and :mod:`~hw_adapter.execution.status`:
  the configuration and the snapshots the adapter shows;
* :mod:`~hw_adapter.execution.channel`, :mod:`~hw_adapter.execution.server`,
  :mod:`~hw_adapter.execution.client`, :mod:`~hw_adapter.execution.process`:
  the adapter as its own process, and the bounded channel the service talks
  to it through.
"""

from hw_adapter.execution.config import ExecutionConfig
from hw_adapter.execution.manager import ExecutionManager, approve
from hw_adapter.execution.status import (
    Admission,
    ControllerSummary,
    EStopOutcome,
    ExecutionStatus,
)

__all__ = [
    "Admission",
    "ControllerSummary",
    "EStopOutcome",
    "ExecutionConfig",
    "ExecutionManager",
    "ExecutionStatus",
    "approve",
]
