"""How executions run: :class:`ExecutionConfig` (rates, mode, look-ahead, scheduling)."""

from __future__ import annotations

from dataclasses import dataclass, field

from hw_adapter.controller import StreamMode
from hw_adapter.safety import SafetyConfig

__all__ = ["ExecutionConfig"]


@dataclass(frozen=True)
class ExecutionConfig:
    """How executions run.

    Attributes
    ----------
    rate_hz : float
        Set-point rate, Hz.
    mode : StreamMode
        Buffered by default: the controllers execute time-stamped set-points
        queued ``lookahead`` ahead on their own clocks, so a host that stalls
        for less than the look-ahead changes nothing in the motion. Live mode
        (one set-point per host cycle, applied on arrival) is for controllers
        without a queue.
    safety : SafetyConfig
        Thresholds; ``safety.buffered_watchdog`` (0.3 s) is the longest host
        stall a buffered motion rides through (docs/hw_adapter.md, "Watchdogs").
    lookahead : float
        Buffered mode: how far ahead of the controllers' clock set-points are
        queued, s: longer than the buffered watchdog, so that the queues never
        run dry before the watchdog has stopped a motion whose host died.
    start_delay : float
        Buffered mode: delay between RUN and trajectory time 0, s.
    record_interval : float
        How often recorded data is handed to the recorder thread, s.
    stop_join_timeout : float
        Longest wait for an execution thread to finish a stop, s.
    realtime_priority : int or None
        SCHED_FIFO priority (1-99) of the real-time thread when the process may
        set it (root or CAP_SYS_NICE); None leaves the default scheduling. When
        it cannot be had, the manager logs so once.
    pause_gc : bool
        Keep Python's cyclic garbage collector out of motions (process-wide): the
        heap (numba, the planner) is collected and frozen once, when the
        manager opens and before it connects the controllers (a full collection
        takes 100-300 ms); before each motion what was allocated since is
        collected, and the collector is paused until the execution has ended
        (:mod:`hw_adapter.execution.heap`). Nothing allocated after the
        manager opened is ever frozen, so none of it leaks.
    """

    rate_hz: float = 1000.0
    mode: StreamMode = StreamMode.BUFFERED
    safety: SafetyConfig = field(default_factory=SafetyConfig)
    lookahead: float = 0.35
    start_delay: float = 0.02
    record_interval: float = 0.05
    stop_join_timeout: float = 5.0
    pause_gc: bool = True
    realtime_priority: int | None = None

    def __post_init__(self) -> None:
        if not self.rate_hz > 0:
            raise ValueError(f"rate_hz must be positive, got {self.rate_hz}")
        if not self.lookahead > self.start_delay >= 0:
            raise ValueError(
                f"lookahead ({self.lookahead} s) must exceed start_delay ({self.start_delay} s)"
            )
        if self.realtime_priority is not None and not 1 <= self.realtime_priority <= 99:
            raise ValueError(
                f"realtime_priority must be 1-99 (SCHED_FIFO) or None, got {self.realtime_priority}"
            )
