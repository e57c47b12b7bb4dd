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
    "CONNECT_CAUSE_CHARS",
    "AdapterBusyError",
    "AdapterUnavailableError",
    "CommandRejectedError",
    "ConnectFailures",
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
    connect_failures: ConnectFailures | None = None
    """On the error :meth:`RobotDriver.connect <hw_adapter.driver.RobotDriver.connect>`
    raises: every controller that failed, with its own error, and those that
    connected (None on any other error)."""

    def __reduce__(self) -> tuple[Any, ...]:
        # The subclasses' __init__ signatures differ from their args: rebuild
        # from the message and the structured fields instead.
        return (_rebuild, (type(self), str(self), dict(self.__dict__)))


CONNECT_CAUSE_CHARS = 400
"""Each motor's part of :meth:`ConnectFailures.describe` is cut to this many characters:
three of them fit in the 2000 bytes of an adapter's start-failure report
(:data:`hw_adapter.execution.start_failure.MAX_CAUSE_BYTES`)."""


@dataclass(frozen=True)
class ConnectFailures:
    """The controllers of a robot that failed to connect, each with its own error.

    Attributes
    ----------
    failed : tuple of (int, HardwareError)
        Motor index and error of each controller that failed, in motor order
        (at least one).
    connected : tuple of int
        Motors whose controller connected (and was closed again), in order.
    """

    failed: tuple[tuple[int, HardwareError], ...]
    connected: tuple[int, ...] = ()

    def describe(self) -> str:
        """One sentence naming every motor that failed with its cause, and those that connected.

        ``"2 of 3 controllers failed to connect: motor 0 (tcp://10.0.0.7:5000):
        cannot connect: [Errno 111] Connection refused; motor 2: ...; motor 1
        connected (closed again)"``. A cause that names a controller other than
        the motor (a TCP address, a CAN interface) shows it in brackets; each
        motor's part is cut to :data:`CONNECT_CAUSE_CHARS`.
        """
        total = len(self.failed) + len(self.connected)
        parts = [_motor_cause(motor, exc) for motor, exc in self.failed]
        text = f"{len(self.failed)} of {total} controllers failed to connect: " + "; ".join(parts)
        if self.connected:
            motors = ", ".join(str(m) for m in self.connected)
            text += (
                f"; motor{'s' if len(self.connected) > 1 else ''} {motors} connected (closed again)"
            )
        return text

    def error(self) -> HardwareError:
        """The one error to raise: of the first failure's class, its message :meth:`describe`.

        It keeps that failure's fields (``controller`` among them) and carries
        this object as ``connect_failures``, so that whatever caught the first
        failure's error catches it (``except TransportError``, and
        ``ConnectionError``/``OSError`` for a link that could not be made).
        """
        first = self.failed[0][1]
        fields = {**first.__dict__, "connect_failures": self}
        return _rebuild(type(first), self.describe(), fields)


def _motor_cause(motor: int, exc: HardwareError) -> str:
    """``motor 0 (tcp://...): cannot connect: ...``, naming a controller other than the motor."""
    text = " ".join(str(exc).split())
    where = exc.controller
    if where and text.startswith(f"{where}: "):
        text = text[len(where) + 2 :]
    named = f" ({where})" if where and where != f"motor{motor}" else ""
    part = f"motor {motor}{named}: {text}"
    if len(part) > CONNECT_CAUSE_CHARS:
        part = part[: CONNECT_CAUSE_CHARS - 3] + "..."
    return part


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
