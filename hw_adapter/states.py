"""The life of an execution: states, end reasons, and the transitions allowed.

::

    pending --> approaching --> running --> completed
       |             |             |
       |             +-------------+--> stopping --> stopped   (stop asked, shutdown)
       |             |             |        |
       +-------------+-------------+--------+------> aborted   (fault, e-stop, link lost,
                                                                 crash found on restart)
"""

from __future__ import annotations

import enum

from hw_adapter.errors import InvalidTransitionError

__all__ = ["TERMINAL", "TRANSITIONS", "EndReason", "ExecutionState", "check_transition"]


class ExecutionState(enum.StrEnum):
    """State of one execution (the value is what the API shows)."""

    PENDING = "pending"
    APPROACHING = "approaching"
    """Ruckig move from the measured position to the plan's first set-point."""
    RUNNING = "running"
    STOPPING = "stopping"
    """A controlled stop is under way (IEC 60204-1 category 1)."""
    COMPLETED = "completed"
    STOPPED = "stopped"
    ABORTED = "aborted"


TRANSITIONS: dict[ExecutionState, frozenset[ExecutionState]] = {
    ExecutionState.PENDING: frozenset(
        {ExecutionState.APPROACHING, ExecutionState.RUNNING, ExecutionState.ABORTED}
    ),
    ExecutionState.APPROACHING: frozenset(
        {ExecutionState.RUNNING, ExecutionState.STOPPING, ExecutionState.ABORTED}
    ),
    ExecutionState.RUNNING: frozenset(
        {ExecutionState.COMPLETED, ExecutionState.STOPPING, ExecutionState.ABORTED}
    ),
    ExecutionState.STOPPING: frozenset({ExecutionState.STOPPED, ExecutionState.ABORTED}),
    ExecutionState.COMPLETED: frozenset(),
    ExecutionState.STOPPED: frozenset(),
    ExecutionState.ABORTED: frozenset(),
}
"""For each state, the states an execution may move to."""

TERMINAL = frozenset(s for s, nxt in TRANSITIONS.items() if not nxt)


class EndReason(enum.StrEnum):
    """Why an execution ended (or is stopping)."""

    COMPLETED = "completed"
    STOP_REQUESTED = "stop_requested"
    SHUTDOWN = "shutdown"
    """The adapter process was asked to exit (SIGTERM)."""
    ESTOP = "estop"
    FOLLOWING_ERROR = "following_error"
    FEEDBACK_LOST = "feedback_lost"
    """The host watchdog: no feedback within its timeout."""
    FEEDBACK_STALE = "feedback_stale"
    """Feedback arrived, but measured longer ago than the feedback timeout (by the
    controller's own clock): the host cannot tell a following error from it."""
    HOST_STALL = "host_stall"
    """The host missed set-points for longer than the controller's watchdog."""
    LINK_LOST = "link_lost"
    CONTROLLER_FAULT = "controller_fault"
    SETPOINT_REFUSED = "setpoint_refused"
    """A controller refused a set-point (``ERR`` to ``LSP``/``SP``, or a CANopen
    controller's synchronous rejection): the host stopped every controller under
    control; the detail names the controller, the command, the drive's code and
    text, and the set-point's plan and trajectory times."""
    END_TOLERANCE = "end_tolerance"
    """The plan finished but the motors did not settle at its last set-point."""
    ADAPTER_CRASH = "adapter_crash"
    """Found unfinished when the adapter restarted: position unknown, homing required."""
    INTERNAL_ERROR = "internal_error"

    @property
    def terminal_state(self) -> ExecutionState:
        """The state an execution ending for this reason ends in."""
        if self is EndReason.COMPLETED:
            return ExecutionState.COMPLETED
        if self in (EndReason.STOP_REQUESTED, EndReason.SHUTDOWN):
            return ExecutionState.STOPPED
        return ExecutionState.ABORTED


def check_transition(old: ExecutionState, new: ExecutionState) -> None:
    """Raise :class:`InvalidTransitionError` unless ``old -> new`` is allowed."""
    if new not in TRANSITIONS[old]:
        raise InvalidTransitionError(old.value, new.value)
