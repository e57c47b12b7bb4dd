"""What the adapter tells about itself: typed, picklable snapshots.

These cross the channel between the adapter process and the service as they
are (see :mod:`hw_adapter.execution.channel`).
"""

from __future__ import annotations

from dataclasses import dataclass

from hw_adapter.safety import SafetyConfig
from hw_adapter.states import TERMINAL, EndReason, ExecutionState
from hw_adapter.streamer import PeriodStats

__all__ = ["Admission", "ControllerSummary", "EStopOutcome", "ExecutionStatus"]


@dataclass(frozen=True)
class ExecutionStatus:
    """What the API shows of one execution.

    Attributes
    ----------
    execution_id : str
    plan_id : str or None
    state : ExecutionState
    reason : EndReason or None
        Why it ended or is stopping.
    detail : str
    progress : float
        Fraction of the plan streamed, in [0, 1].
    plan_time, duration : float
        s.
    tracking_error, max_tracking_error : float
        Latest and largest distance of a measured motor centre from its set-point, m.
    timing : PeriodStats
    underruns : int
        Buffered-queue underruns during this execution (summed over the controllers).
    min_lookahead : float or None
        Buffered mode: the least time of queued set-points left ahead of trajectory
        time, by the host's clock, at the start of any cycle, s (``lookahead`` at
        best; near 0 the queues nearly ran dry: the host fell behind), measured
        until the motion's end is queued. None in live mode, before the queues
        started, and when the whole motion was queued before it started (shorter
        than the look-ahead: no queue could run dry).
    link : list of dict
        Link counters of the three controllers.
    recorded : bool
        The execution has ended, its end is written to the recorder, and the
        manager runs it no more.
    """

    execution_id: str
    plan_id: str | None
    state: ExecutionState
    reason: EndReason | None
    detail: str
    progress: float
    plan_time: float
    duration: float
    tracking_error: float
    max_tracking_error: float
    timing: PeriodStats
    underruns: int
    link: list[dict[str, int]]
    recorded: bool = False
    min_lookahead: float | None = None

    @property
    def finished(self) -> bool:
        """In a terminal state."""
        return self.state in TERMINAL


@dataclass(frozen=True)
class ControllerSummary:
    """What ``GET /v1/controller`` shows.

    Attributes
    ----------
    connected, homed, homing_required, estop_latched : bool
    estop_reason : str
    states : tuple of str
        Drive state per motor.
    faults : dict
        Motor index to latched fault names.
    active_faults : dict
        Motor index to fault names whose cause persists.
    positions : list
        Measured motor centres, (3, 2) nested lists, m.
    running : str or None
        Id of the execution in progress.
    homing : bool
        Homing is under way.
    error : str
        Why the controllers could not be asked (``""`` when they answered).
    """

    connected: bool
    homed: bool
    homing_required: bool
    estop_latched: bool
    estop_reason: str
    states: tuple[str, ...]
    faults: dict[int, list[str]]
    active_faults: dict[int, list[str]]
    positions: list[list[float]]
    running: str | None
    homing: bool = False
    error: str = ""


@dataclass(frozen=True)
class Admission:
    """What a plan is checked against before it may start (:meth:`ExecutionManager.admit`).

    Attributes
    ----------
    positions : list
        Measured motor centres now, (3, 2) nested lists, m.
    rate_hz : float
        The stream rate set-points are made at, Hz.
    safety : SafetyConfig
        The thresholds the checks use.
    """

    positions: list[list[float]]
    rate_hz: float
    safety: SafetyConfig


@dataclass(frozen=True)
class EStopOutcome:
    """What an e-stop did.

    Attributes
    ----------
    reason : str
        The latch's reason (the first e-stop's, when it was latched already).
    already_latched : bool
        The e-stop was latched before this one.
    execution_id : str or None
        The execution it stopped (None when nothing was running).
    escalated : str or None
        The reason of the stop it turned into an e-stop (a controlled stop, or
        a fault stop, was already under way), or None.
    controllers : tuple of str
        Per motor: ``"latched"`` when the controller acknowledged its e-stop,
        otherwise the error.
    """

    reason: str
    already_latched: bool
    execution_id: str | None
    escalated: str | None
    controllers: tuple[str, ...]

    @property
    def controllers_latched(self) -> bool:
        """Every controller acknowledged the e-stop."""
        return all(c == "latched" for c in self.controllers)
