"""Where executions are recorded: the :class:`ExecutionRecorder` interface and two implementations.

The service's plan store implements :class:`ExecutionRecorder`;
:class:`InMemoryRecorder` serves tests and :class:`JsonlRecorder` (one
append-only file) survives a crash of the adapter. Calls come from the
execution's recording thread, never from the real-time loop.

:meth:`ExecutionRecorder.begin` must persist a marker that
:meth:`ExecutionRecorder.finish` clears: after a crash, :meth:`unfinished`
names the executions that were moving, so that the adapter marks them aborted
and requires homing instead of resuming them.
"""

from __future__ import annotations

import json
import os
import threading
from abc import ABC, abstractmethod
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from hw_adapter.states import EndReason, ExecutionState

__all__ = [
    "ExecutionEvent",
    "ExecutionRecorder",
    "FeedbackBatch",
    "InMemoryRecorder",
    "JsonlRecorder",
    "RecordedExecution",
    "SetpointBatch",
]


@dataclass(frozen=True)
class ExecutionEvent:
    """Something that happened during an execution.

    Attributes
    ----------
    t : float
        Seconds since the execution started (host clock).
    kind : str
        ``"state"``, ``"stop"``, ``"fault"``, ``"controller_event"``, ``"link"``, ``"timing"``,
        ``"refused"`` (a set-point a controller refused).
    detail : str
    data : dict
        Structured fields (JSON-ready).
    """

    t: float
    kind: str
    detail: str
    data: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True, eq=False)
class SetpointBatch:
    """Set-points executed, in order (live: as sent; buffered: once the controllers reached them).

    Attributes
    ----------
    t : ndarray, shape (N,)
        Time since the execution started at which each was due, s (the host's
        clock in live mode; trajectory time 0 is RUN's in buffered mode).
    plan_t : ndarray, shape (N,)
        Plan time of each set-point, s (NaN for approach and stop segments).
    positions : ndarray, shape (N, 3, 2)
        Motor centres sent, m.
    """

    t: np.ndarray
    plan_t: np.ndarray
    positions: np.ndarray


@dataclass(frozen=True, eq=False)
class FeedbackBatch:
    """Feedback received, in order.

    Attributes
    ----------
    t : ndarray, shape (N,)
        Host time since the execution started, s.
    positions : ndarray, shape (N, 3, 2)
        Measured motor centres, m.
    tracking_error : ndarray, shape (N,)
        Largest distance of a measured motor centre from its set-point, m.
    """

    t: np.ndarray
    positions: np.ndarray
    tracking_error: np.ndarray


class ExecutionRecorder(ABC):
    """What the adapter needs from a store of executions."""

    @abstractmethod
    def begin(self, execution_id: str, plan_id: str | None, info: dict[str, Any]) -> None:
        """A new execution; persist the "in progress" marker before any motion."""

    @abstractmethod
    def record_setpoints(self, execution_id: str, batch: SetpointBatch) -> None:
        """Append set-points executed (see :class:`SetpointBatch`)."""

    @abstractmethod
    def record_feedback(self, execution_id: str, batch: FeedbackBatch) -> None:
        """Append feedback received."""

    @abstractmethod
    def record_event(self, execution_id: str, event: ExecutionEvent) -> None:
        """Append one event."""

    @abstractmethod
    def finish(
        self,
        execution_id: str,
        state: ExecutionState,
        reason: EndReason,
        detail: str,
        summary: dict[str, Any],
    ) -> None:
        """The execution ended; clear its marker."""

    @abstractmethod
    def unfinished(self) -> list[str]:
        """Executions begun and never finished (the adapter died during them)."""


@dataclass
class RecordedExecution:
    """Everything an :class:`InMemoryRecorder` keeps of one execution."""

    execution_id: str
    plan_id: str | None
    info: dict[str, Any]
    setpoints: list[SetpointBatch] = field(default_factory=list)
    feedback: list[FeedbackBatch] = field(default_factory=list)
    events: list[ExecutionEvent] = field(default_factory=list)
    state: ExecutionState | None = None
    reason: EndReason | None = None
    detail: str = ""
    summary: dict[str, Any] = field(default_factory=dict)

    def setpoint_positions(self) -> np.ndarray:
        """All set-points recorded, shape (N, 3, 2), m."""
        if not self.setpoints:
            return np.zeros((0, 3, 2))
        return np.concatenate([b.positions for b in self.setpoints])

    def setpoint_times(self) -> tuple[np.ndarray, np.ndarray]:
        """Due times and plan times of all set-points, shapes (N,), s."""
        if not self.setpoints:
            return np.zeros(0), np.zeros(0)
        return (
            np.concatenate([b.t for b in self.setpoints]),
            np.concatenate([b.plan_t for b in self.setpoints]),
        )

    def tracking_error(self) -> tuple[np.ndarray, np.ndarray]:
        """Feedback times (s) and tracking errors (m), shapes (N,)."""
        if not self.feedback:
            return np.zeros(0), np.zeros(0)
        return (
            np.concatenate([b.t for b in self.feedback]),
            np.concatenate([b.tracking_error for b in self.feedback]),
        )


class InMemoryRecorder(ExecutionRecorder):
    """Keeps everything in memory (tests, the default service without a store)."""

    def __init__(self) -> None:
        self.executions: dict[str, RecordedExecution] = {}
        self._lock = threading.Lock()

    def begin(self, execution_id: str, plan_id: str | None, info: dict[str, Any]) -> None:
        """See :meth:`ExecutionRecorder.begin`."""
        with self._lock:
            self.executions[execution_id] = RecordedExecution(execution_id, plan_id, dict(info))

    def record_setpoints(self, execution_id: str, batch: SetpointBatch) -> None:
        """See :meth:`ExecutionRecorder.record_setpoints`."""
        with self._lock:
            self.executions[execution_id].setpoints.append(batch)

    def record_feedback(self, execution_id: str, batch: FeedbackBatch) -> None:
        """See :meth:`ExecutionRecorder.record_feedback`."""
        with self._lock:
            self.executions[execution_id].feedback.append(batch)

    def record_event(self, execution_id: str, event: ExecutionEvent) -> None:
        """See :meth:`ExecutionRecorder.record_event`."""
        with self._lock:
            self.executions[execution_id].events.append(event)

    def finish(
        self,
        execution_id: str,
        state: ExecutionState,
        reason: EndReason,
        detail: str,
        summary: dict[str, Any],
    ) -> None:
        """See :meth:`ExecutionRecorder.finish`."""
        with self._lock:
            rec = self.executions[execution_id]
            rec.state, rec.reason, rec.detail, rec.summary = state, reason, detail, dict(summary)

    def unfinished(self) -> list[str]:
        """See :meth:`ExecutionRecorder.unfinished`."""
        with self._lock:
            return [k for k, r in self.executions.items() if r.state is None]


class JsonlRecorder(ExecutionRecorder):
    """One append-only JSON-lines file; ``begin`` and ``finish`` are flushed and fsynced.

    Set-points and feedback are written as summaries (count, last values) to keep
    the file small; the events are written in full.

    Parameters
    ----------
    path : str or Path
    """

    def __init__(self, path: str | os.PathLike[str]) -> None:
        self.path = Path(path)
        self._lock = threading.Lock()

    def _write(self, record: dict[str, Any], sync: bool = False) -> None:
        line = json.dumps(record, default=float) + "\n"
        with self._lock, open(self.path, "a", encoding="utf-8") as f:
            f.write(line)
            if sync:
                f.flush()
                os.fsync(f.fileno())

    def read(self) -> list[dict[str, Any]]:
        """Every record in the file, in order."""
        if not self.path.exists():
            return []
        with open(self.path, encoding="utf-8") as f:
            return [json.loads(ln) for ln in f if ln.strip()]

    def begin(self, execution_id: str, plan_id: str | None, info: dict[str, Any]) -> None:
        """See :meth:`ExecutionRecorder.begin`."""
        self._write({"type": "begin", "id": execution_id, "plan_id": plan_id, "info": info}, True)

    def record_setpoints(self, execution_id: str, batch: SetpointBatch) -> None:
        """See :meth:`ExecutionRecorder.record_setpoints`."""
        self._write(
            {
                "type": "setpoints",
                "id": execution_id,
                "n": len(batch.t),
                "last": batch.positions[-1].tolist() if len(batch.t) else None,
            }
        )

    def record_feedback(self, execution_id: str, batch: FeedbackBatch) -> None:
        """See :meth:`ExecutionRecorder.record_feedback`."""
        err = batch.tracking_error
        self._write(
            {
                "type": "feedback",
                "id": execution_id,
                "n": len(batch.t),
                "max_error": float(err.max()) if len(err) else None,
            }
        )

    def record_event(self, execution_id: str, event: ExecutionEvent) -> None:
        """See :meth:`ExecutionRecorder.record_event`."""
        self._write(
            {
                "type": "event",
                "id": execution_id,
                "t": event.t,
                "kind": event.kind,
                "detail": event.detail,
                "data": event.data,
            }
        )

    def finish(
        self,
        execution_id: str,
        state: ExecutionState,
        reason: EndReason,
        detail: str,
        summary: dict[str, Any],
    ) -> None:
        """See :meth:`ExecutionRecorder.finish`."""
        self._write(
            {
                "type": "finish",
                "id": execution_id,
                "state": state.value,
                "reason": reason.value,
                "detail": detail,
                "summary": summary,
            },
            True,
        )

    def unfinished(self) -> list[str]:
        """See :meth:`ExecutionRecorder.unfinished`."""
        begun: dict[str, None] = {}
        for r in self.read():
            if r["type"] == "begin":
                begun[r["id"]] = None
            elif r["type"] == "finish":
                begun.pop(r["id"], None)
        return list(begun)

    def final_state(self, execution_id: str) -> tuple[str, str] | None:
        """``(state, reason)`` of a finished execution, or None."""
        out = None
        for r in self.read():
            if r["type"] == "finish" and r["id"] == execution_id:
                out = (r["state"], r["reason"])
        return out
