"""The channel between the service and the adapter process: typed messages on three connections.

The adapter process listens on a Unix socket
(:mod:`multiprocessing.connection`: length-prefixed pickles, after an HMAC
challenge with a key only the socket's owner can read). Each service process
opens three connections, each saying first what it is for (:class:`Hello`):

``commands``
    Request and reply, one at a time: :class:`Admit`, :class:`Launch`,
    :class:`Stop`, :class:`Reset`, :class:`Home`, ... The adapter runs at most
    a few commands at once and refuses more at once (``AdapterBusyError``):
    the queue in front of the controllers is bounded.
``estop``
    :class:`EStop` and :class:`NameEStop` only, so that an e-stop never waits
    behind another command (homing takes seconds). It is never refused for load.
``telemetry``
    The adapter pushes a :class:`Telemetry` snapshot every period; a slow
    reader only ever misses snapshots (the newest wins), it never holds the
    adapter up. Reads of the service (``GET /v1/executions/...``) answer from
    the newest snapshot: HTTP traffic never reaches the adapter process.

Every reply is :class:`Ok` or :class:`Failed` (a
:class:`~hw_adapter.errors.HardwareError`, rebuilt with its fields).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Literal

from hw_adapter.errors import HardwareError
from hw_adapter.execution.status import ControllerSummary, ExecutionStatus
from hw_adapter.safety import Preflight

__all__ = [
    "AdapterInfo",
    "Admit",
    "Command",
    "Drain",
    "EStop",
    "Failed",
    "Hello",
    "Home",
    "Launch",
    "NameEStop",
    "Ok",
    "Reset",
    "Shutdown",
    "Simulate",
    "Status",
    "Stop",
    "Telemetry",
]

Role = Literal["commands", "estop", "telemetry"]


@dataclass(frozen=True)
class Hello:
    """The first message on a connection: what it is for, and who opened it."""

    role: Role
    pid: int


@dataclass(frozen=True)
class Admit:
    """Step 1 of a start (:meth:`ExecutionManager.admit`); replies an ``Admission``."""


@dataclass(frozen=True)
class Launch:
    """Step 3 of a start (:meth:`ExecutionManager.launch`); replies an ``ExecutionStatus``."""

    approved: Preflight
    plan_id: str | None
    info: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class Stop:
    """Controlled stop of an execution (None: the running one); replies None."""

    execution_id: str | None


@dataclass(frozen=True)
class EStop:
    """E-stop; replies an ``EStopOutcome``. ``name_follows``: a ``NameEStop`` comes next."""

    reason: str
    name_follows: bool = False


@dataclass(frozen=True)
class NameEStop:
    """The latched e-stop's reason (read after the latch; None: none came); replies the latch's."""

    reason: str | None


@dataclass(frozen=True)
class Reset:
    """Release the e-stop latch and clear faults; replies None."""


@dataclass(frozen=True)
class Home:
    """Home the three controllers; replies None."""


@dataclass(frozen=True)
class Simulate:
    """A simulator-only ``SIM`` command to one controller (fault injection); replies its fields."""

    motor: int
    args: tuple[str, ...]


@dataclass(frozen=True)
class Status:
    """One execution's status, even one gone from the telemetry; replies an ``ExecutionStatus``."""

    execution_id: str | None


@dataclass(frozen=True)
class Drain:
    """The service is shutting down: stop any motion now, refuse new ones while connected.

    A controlled stop of the running execution; new executions (and homing)
    are refused for as long as the connection that sent it stays open.
    Replies the id of the execution it stopped (None: none was running).

    Sent on the e-stop connection (never refused, never queued). Held by a
    connection, not latched: a service killed before it stopped the adapter
    leaves an adapter that accepts executions again.
    """

    reason: str


@dataclass(frozen=True)
class Shutdown:
    """Stop any motion under control, disconnect and exit; replies None first."""


Command = (
    Admit | Launch | Stop | EStop | NameEStop | Drain | Reset | Home | Simulate | Status | Shutdown
)


@dataclass(frozen=True)
class Ok:
    """A command succeeded.

    Attributes
    ----------
    value : object
        What it returned.
    seq : int
        The first telemetry snapshot that shows its effect (-1: no change to show).
    """

    value: Any = None
    seq: int = -1


@dataclass(frozen=True)
class Failed:
    """A command failed; ``error`` says how (``seq`` as for :class:`Ok`)."""

    error: HardwareError
    seq: int = -1


@dataclass(frozen=True)
class AdapterInfo:
    """How the adapter process runs (shown by the service).

    Attributes
    ----------
    pid : int
    controller : str
        The controller URL it was built from.
    mode : str
        ``BUFFERED`` or ``LIVE``.
    rate_hz, lookahead : float
        Hz, s.
    realtime_priority : int or None
        SCHED_FIFO priority asked for the loop.
    started_at : float
        Wall-clock time the process started (``time.time``), s.
    """

    pid: int
    controller: str
    mode: str
    rate_hz: float
    lookahead: float
    realtime_priority: int | None
    started_at: float


@dataclass(frozen=True)
class Telemetry:
    """What the adapter pushes to every service process, every period.

    Attributes
    ----------
    seq : int
        Increases by one per snapshot.
    controller : ControllerSummary
        As of ``controller_age`` s before the snapshot.
    controller_age : float
        s.
    executions : tuple of ExecutionStatus
        The running execution and the latest ones that ended, oldest first.
    recovered : tuple of str
        Executions found unfinished when the adapter started (aborted).
    info : AdapterInfo
    """

    seq: int
    controller: ControllerSummary
    controller_age: float
    executions: tuple[ExecutionStatus, ...]
    recovered: tuple[str, ...]
    info: AdapterInfo
