"""Exception hierarchy of :mod:`hw_adapter`, rooted in :class:`HardwareError`.

:class:`HardwareError` is its own root, not a planning error: a controller that
stops answering is not a plan that cannot be made, and the service answers the
two differently (503 naming the controller, 422 explaining the plan).

Every failure carries structured fields (which controller, which command, which
fault) so that the service can answer without parsing messages. Every error
pickles with its fields, so that the adapter process can hand it to the
service unchanged.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

__all__ = [
    "AdapterBusyError",
    "AdapterUnavailableError",
    "CommandRejectedError",
    "ControllerFaultError",
    "EStopLatchedError",
    "ExecutionRefusedError",
    "HardwareError",
    "HomingRefusedError",
    "InvalidTransitionError",
    "ProtocolError",
    "Refusal",
    "ReplyTimeoutError",
    "ResetRefusedError",
    "SimProcessError",
    "TransportError",
    "UnknownExecutionError",
]


def _rebuild(cls: type[HardwareError], message: str, fields: dict[str, Any]) -> HardwareError:
    exc = cls.__new__(cls)
    Exception.__init__(exc, message)
    exc.__dict__.update(fields)
    return exc


class HardwareError(Exception):
    """Base class of every error raised by :mod:`hw_adapter`.

    Attributes
    ----------
    controller : str
        The controller concerned (``"motor1"``), ``"adapter"`` for the adapter
        process itself, or ``""`` when no single one is.
    """

    controller: str = ""

    def __reduce__(self) -> tuple[Any, ...]:
        # The subclasses' __init__ signatures differ from their args: rebuild
        # from the message and the structured fields instead.
        return (_rebuild, (type(self), str(self), dict(self.__dict__)))


class TransportError(HardwareError, ConnectionError):
    """The byte link to a controller failed or is closed.

    Attributes
    ----------
    controller : str
        Name of the controller (``""`` when not known).
    """

    def __init__(self, controller: str, message: str) -> None:
        super().__init__(f"{controller or 'link'}: {message}")
        self.controller = controller


class SimProcessError(HardwareError):
    """The simulated controllers' process did not start (it ended, or was not ready in time).

    Attributes
    ----------
    detail : str
    """

    controller = "simulator"

    def __init__(self, detail: str) -> None:
        super().__init__(f"simulator process: {detail}")
        self.detail = detail


class ProtocolError(HardwareError, ValueError):
    """A frame is malformed: bad checksum, unknown kind, wrong field count.

    Attributes
    ----------
    line : bytes
        The offending line, without its terminator.
    """

    def __init__(self, line: bytes, message: str) -> None:
        super().__init__(f"{message}: {line[:80]!r}")
        self.line = line


class ReplyTimeoutError(HardwareError, TimeoutError):
    """A controller did not answer a request in time.

    Attributes
    ----------
    controller : str
    op : str
        The command, e.g. ``"ENABLE"``.
    seq : int
        Its sequence number.
    timeout : float
        How long the host waited, s.
    """

    def __init__(self, controller: str, op: str, seq: int, timeout: float) -> None:
        super().__init__(
            f"{controller}: no reply to {op} (seq {seq}) within {timeout * 1e3:.0f} ms"
        )
        self.controller = controller
        self.op = op
        self.seq = seq
        self.timeout = timeout


class CommandRejectedError(HardwareError):
    """A controller answered a request with ``ERR``.

    Attributes
    ----------
    controller, op : str
    code : str
        The protocol's error code (``"STATE"``, ``"ACTIVE"``, ``"ARG"``, ...).
    detail : str
    """

    def __init__(self, controller: str, op: str, code: str, detail: str) -> None:
        super().__init__(f"{controller}: {op} rejected ({code}): {detail}")
        self.controller = controller
        self.op = op
        self.code = code
        self.detail = detail


class ControllerFaultError(HardwareError):
    """A controller reports faults.

    Attributes
    ----------
    controller : str
    faults : frozenset of str
        Fault names (:class:`hw_adapter.protocol.Fault` member names).
    """

    def __init__(self, controller: str, faults: frozenset[str]) -> None:
        super().__init__(f"{controller}: faults {', '.join(sorted(faults)) or 'none'}")
        self.controller = controller
        self.faults = faults


@dataclass(frozen=True)
class Refusal:
    """One reason an execution is refused before any motion.

    Attributes
    ----------
    check : str
        ``"validate"``, ``"finite"``, ``"table"``, ``"velocity"``, ``"acceleration"``,
        ``"start_tolerance"``, ``"approach"``, ``"homing"``, ``"estop"``, ``"busy"``,
        ``"controller"``, ``"shutdown"`` (the service is shutting down).
    detail : str
        What is wrong, with the values.
    time : float or None
        Plan time where it happens, s.
    motor_axis : str
        ``"motor 1 x"``, or ``""`` when not per axis.
    value, limit : float or None
        The offending value and its bound, in the check's unit (m, m/s, m/s^2).
    """

    check: str
    detail: str
    time: float | None = None
    motor_axis: str = ""
    value: float | None = None
    limit: float | None = None

    def describe(self) -> str:
        """Sentence naming the check, where and what."""
        where = f" ({self.motor_axis})" if self.motor_axis else ""
        when = f" at t = {self.time:.4g} s" if self.time is not None else ""
        return f"{self.check}{where}{when}: {self.detail}"


class ExecutionRefusedError(HardwareError, ValueError):
    """An execution was refused before a single set-point was sent.

    Attributes
    ----------
    refusals : tuple of Refusal
    """

    def __init__(self, refusals: tuple[Refusal, ...]) -> None:
        self.refusals = refusals
        super().__init__("execution refused: " + "; ".join(r.describe() for r in refusals[:4]))


class EStopLatchedError(HardwareError):
    """The e-stop is latched; motion is refused until :meth:`reset`.

    Attributes
    ----------
    reason : str
    """

    def __init__(self, reason: str) -> None:
        super().__init__(f"e-stop latched: {reason}")
        self.reason = reason


class ResetRefusedError(HardwareError):
    """A reset was refused because the cause of a stop persists.

    Attributes
    ----------
    persisting : tuple of str
        Each persisting cause, e.g. ``"motor 1: ESTOP_INPUT"``.
    """

    def __init__(self, persisting: tuple[str, ...]) -> None:
        super().__init__("reset refused, fault persists: " + "; ".join(persisting))
        self.persisting = persisting


class InvalidTransitionError(HardwareError, ValueError):
    """A state change the transition table does not allow.

    Attributes
    ----------
    old, new : str
        State values.
    """

    def __init__(self, old: str, new: str) -> None:
        super().__init__(f"an execution cannot go from {old} to {new}")
        self.old = old
        self.new = new


class HomingRefusedError(HardwareError):
    """Homing was refused before any motor moved: a controller cannot home now.

    Attributes
    ----------
    problems : tuple of str
        One per controller that cannot, e.g. ``"motor 1: faults ESTOP; reset first"``.
    """

    def __init__(self, problems: tuple[str, ...]) -> None:
        super().__init__("homing refused, nothing moved: " + "; ".join(problems))
        self.problems = problems


class UnknownExecutionError(HardwareError, LookupError):
    """No execution with this id is known to the adapter (or none has run yet).

    Attributes
    ----------
    execution_id : str or None
        The id asked for (None: the latest, and there is none).
    """

    def __init__(self, execution_id: str | None) -> None:
        what = f"no execution {execution_id!r}" if execution_id else "no execution yet"
        super().__init__(f"{what} in this adapter")
        self.execution_id = execution_id


class AdapterUnavailableError(HardwareError):
    """The adapter process (which owns the controllers) cannot be reached.

    Attributes
    ----------
    address : str
        Where it was expected (a Unix socket path).
    """

    controller = "adapter"

    def __init__(self, address: str, message: str) -> None:
        super().__init__(f"adapter at {address}: {message}")
        self.address = address


class AdapterBusyError(HardwareError):
    """The adapter's bounded command queue is full; retry shortly.

    Attributes
    ----------
    pending : int
        Commands in progress when this one was refused.
    """

    controller = "adapter"

    def __init__(self, pending: int) -> None:
        super().__init__(f"adapter busy: {pending} commands in progress; retry shortly")
        self.pending = pending
