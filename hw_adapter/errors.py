"""Exception hierarchy of :mod:`hw_adapter`, rooted in :class:`planner.errors.PlanarRobotError`.

Every failure carries structured fields (which controller, which command, which
fault) so that the service can answer without parsing messages.
"""

from __future__ import annotations

from dataclasses import dataclass

from planner.errors import PlanarRobotError

__all__ = [
    "CommandRejectedError",
    "ControllerFaultError",
    "EStopLatchedError",
    "ExecutionRefusedError",
    "HardwareError",
    "InvalidTransitionError",
    "ProtocolError",
    "Refusal",
    "ReplyTimeoutError",
    "ResetRefusedError",
    "TransportError",
]


class HardwareError(PlanarRobotError):
    """Base class of every error raised by :mod:`hw_adapter`."""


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
        ``"start_tolerance"``, ``"homing"``, ``"estop"``, ``"busy"``, ``"controller"``.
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
