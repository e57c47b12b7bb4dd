r"""The controller line protocol: frames, checksums, sequence numbers (see docs/protocol.md).

A frame is one ASCII line ``<body>*<crc>\\n``; ``<crc>`` is the CRC-16/CCITT-FALSE
(polynomial 0x1021, initial value 0xFFFF) of the body bytes as four upper-case
hex digits. Fields are separated by single spaces.

* Host to controller: ``<seq> <OP> [arg ...]``.
* Controller to host: ``<seq> <KIND> <ack> [field ...]`` with ``KIND`` one of
  ``OK``, ``ERR``, ``FB``, ``EVT``; ``<ack>`` is the ``<seq>`` of the request
  answered, ``-`` for an unsolicited event.

Each side numbers its own frames from 0, incrementing by one modulo ``2**32``.

:class:`LineCodec` is the only place that knows the byte layout: a controller
speaking another protocol is supported by another :class:`Codec`.
"""

from __future__ import annotations

import binascii
import enum
from abc import ABC, abstractmethod
from dataclasses import dataclass, field

import numpy as np

from hw_adapter.errors import ProtocolError

__all__ = [
    "MAX_LINE",
    "PROTOCOL_VERSION",
    "SEQ_MODULUS",
    "BadRequest",
    "Codec",
    "DriveState",
    "Event",
    "Fault",
    "Feedback",
    "Frame",
    "Kind",
    "LineCodec",
    "Op",
    "Request",
    "StatusReport",
    "TrackingReport",
    "crc16",
    "feedback_fields",
    "feedback_values",
    "seq_diff",
    "tracking_fields",
]

PROTOCOL_VERSION = 1
SEQ_MODULUS = 2**32
MAX_LINE = 160
"""Longest accepted frame, bytes (a longer line is a protocol error)."""


def crc16(data: bytes) -> int:
    """CRC-16/CCITT-FALSE of ``data`` (``binascii.crc_hqx`` with initial value 0xFFFF)."""
    return binascii.crc_hqx(data, 0xFFFF)


def seq_diff(a: int, b: int) -> int:
    """Signed distance ``a - b`` between two sequence numbers, modulo ``2**32``.

    In ``[-2**31, 2**31)``: positive when ``a`` is newer than ``b``.
    """
    d = (a - b) % SEQ_MODULUS
    return d - SEQ_MODULUS if d >= SEQ_MODULUS // 2 else d


class Op(enum.StrEnum):
    """Host-to-controller operations (the ``<OP>`` field)."""

    HELLO = "HELLO"
    PING = "PING"
    STATUS = "STATUS"
    ENABLE = "ENABLE"
    DISABLE = "DISABLE"
    HOME = "HOME"
    WDOG = "WDOG"
    MODE = "MODE"
    LSP = "LSP"
    SP = "SP"
    RUN = "RUN"
    CUT = "CUT"
    END = "END"
    STOP = "STOP"
    ESTOP = "ESTOP"
    RESET = "RESET"
    TRACK = "TRACK"
    SIM = "SIM"


class Kind(enum.StrEnum):
    """Controller-to-host frame kinds."""

    OK = "OK"
    ERR = "ERR"
    FB = "FB"
    EVT = "EVT"


class DriveState(enum.StrEnum):
    """State of a two-axis drive as the controller reports it."""

    DISABLED = "DISABLED"
    HOMING = "HOMING"
    ENABLED = "ENABLED"
    """Powered, holding position."""
    MOVING = "MOVING"
    """Following set-points (live) or its buffered queue."""
    STOPPING = "STOPPING"
    """Executing its own controlled stop (watchdog, STOP, ESTOP, fault)."""
    FAULT = "FAULT"
    """Stopped and disabled with a latched fault; RESET clears it."""


class Fault(enum.IntFlag):
    """Fault bits (the hex ``<faults>`` field)."""

    NONE = 0
    WATCHDOG = 0x01
    """No frame from the host within the watchdog period while moving."""
    FOLLOWING = 0x02
    """The controller's own following-error limit."""
    ESTOP = 0x04
    """Software e-stop (``ESTOP``) received."""
    ESTOP_INPUT = 0x08
    """Hardware e-stop input asserted (active while asserted)."""
    UNDERRUN = 0x10
    """Buffered queue empty longer than the watchdog period before ``END``."""
    DRIVE = 0x20
    """Amplifier fault (overcurrent, overtemperature)."""
    LIMIT = 0x40
    """Travel limit switch, or a set-point beyond the drive's software position limits."""
    SYNC = 0x80
    """Fieldbus drives (CANopen): the cycle's SYNC stopped arriving."""
    HEARTBEAT = 0x100
    """Fieldbus drives (CANopen): the host's heartbeat stopped arriving."""

    def names(self) -> frozenset[str]:
        """Names of the bits set."""
        return frozenset(f.name for f in Fault if f and f in self and f.name)


@dataclass(frozen=True)
class Request:
    """One host-to-controller frame before encoding.

    Attributes
    ----------
    op : Op
    args : tuple
        Arguments, already in protocol units (floats in m and m/s, ints in us).
    """

    op: Op
    args: tuple[object, ...] = ()


@dataclass(frozen=True, eq=False)
class Feedback:
    """Measured state of one controller's two axes (the ``FB`` payload).

    Attributes
    ----------
    t : float
        Controller clock, s.
    traj_t : float or None
        Buffered trajectory time being executed, s; None in live mode.
    position, velocity : ndarray, shape (2,)
        Measured x and y of the motor, m and m/s.
    state : DriveState
    faults : Fault
    queue : int
        Buffered set-points still queued.
    underruns : int
        Times the buffered queue ran empty before ``END``.
    """

    t: float
    traj_t: float | None
    position: np.ndarray
    velocity: np.ndarray
    state: DriveState
    faults: Fault
    queue: int
    underruns: int


@dataclass(frozen=True, eq=False)
class StatusReport:
    """The ``STATUS`` payload: feedback plus what does not change every cycle.

    Attributes
    ----------
    feedback : Feedback
    homed : bool
    active_faults : Fault
        Faults whose cause persists (RESET is refused while any is set).
    watchdog : float
        Watchdog period, s.
    mode : str
        ``"LIVE"`` or ``"BUFFERED"``.
    """

    feedback: Feedback
    homed: bool
    active_faults: Fault
    watchdog: float
    mode: str


@dataclass(frozen=True, eq=False)
class TrackingReport:
    """The ``TRACK`` payload: how well the drive followed its last motion.

    The window starts when the drive last entered ``MOVING`` from ``ENABLED``
    (a motion's first set-point or ``RUN``; at power-up before any motion)
    and runs until now, so it covers a motion and the stop that ended it.

    Attributes
    ----------
    window : float
        Length of the window, s.
    peak_following_error : ndarray, shape (2,)
        Largest ``|reference - measured|`` per axis, m.
    saturated_time : ndarray, shape (2,)
        Time each axis's force was clamped at its limit, s.
    peak_force : ndarray, shape (2,)
        Largest ``|force|`` per axis, N.
    """

    window: float
    peak_following_error: np.ndarray
    saturated_time: np.ndarray
    peak_force: np.ndarray


@dataclass(frozen=True)
class BadRequest:
    """A well-framed request the controller must refuse (``ERR <code> <detail>``).

    Attributes
    ----------
    seq : int
        Its sequence number (the reply's ``<ack>``).
    code : str
        ``OP``: the operation is not one of :class:`Op`.
    detail : str
    """

    seq: int
    code: str
    detail: str


@dataclass(frozen=True)
class Event:
    """An unsolicited ``EVT`` frame.

    Attributes
    ----------
    name : str
        ``"FAULT"``, ``"STOPPED"``, ``"DONE"``, ``"HOMED"``, ``"UNDERRUN"``.
    fields : tuple of str
    """

    name: str
    fields: tuple[str, ...] = ()


@dataclass(frozen=True)
class Frame:
    """One decoded controller-to-host frame.

    Attributes
    ----------
    seq : int
        The controller's own sequence number.
    kind : Kind
    ack : int or None
        Sequence number of the request answered; None for an event.
    payload : Feedback, StatusReport, Event or tuple of str
        ``FB``: Feedback; ``OK`` to STATUS: StatusReport; ``EVT``: Event; ``ERR``:
        ``(code, detail)``; other ``OK``: the remaining fields.
    raw : bytes
        The line as received, for recording.
    """

    seq: int
    kind: Kind
    ack: int | None
    payload: object = field(default=())
    raw: bytes = b""


class Codec(ABC):
    """Turns requests into bytes and bytes into frames: the seam for other protocols.

    A codec is stateful on the receive side (partial lines); one instance per link.
    """

    @abstractmethod
    def encode(self, seq: int, request: Request) -> bytes:
        """The bytes of one request numbered ``seq``."""

    @abstractmethod
    def decode(self, data: bytes) -> list[Frame | ProtocolError]:
        """Feed received bytes; the frames they complete, and errors for bad ones.

        Errors are returned, not raised, so that one corrupted frame does not
        lose the frames after it.
        """

    # Controller side (used by the simulator) --------------------------------

    @abstractmethod
    def encode_reply(self, seq: int, kind: Kind, ack: int | None, fields: tuple[str, ...]) -> bytes:
        """The bytes of one controller-to-host frame."""

    @abstractmethod
    def decode_requests(
        self, data: bytes
    ) -> list[tuple[int, Request] | BadRequest | ProtocolError]:
        """Feed bytes received by a controller; the requests they complete."""


def _fmt(value: object) -> str:
    t = type(value)
    if t is float:  # the common case first (set-point arguments)
        return f"{value:.7f}"
    if t is int or t is str:
        return str(value)
    if isinstance(value, bool):
        return "1" if value else "0"
    if isinstance(value, float | np.floating):
        return f"{float(value):.7f}"
    return str(value)


_SPECS: dict[type, str] = {float: "%.7f", int: "%d", str: "%s"}
"""``%`` conversions giving what :func:`_fmt` gives for arguments of exactly these types."""

_LAYOUTS: dict[tuple[object, ...], str] = {}
"""Request layouts by operation and argument types (a few; bounded)."""


def _layout(op: Op, args: tuple[object, ...]) -> str | None:
    """The ``%`` format of ``<seq> <OP> [arg ...]`` for such ``args``; None if one has no spec."""
    specs = [_SPECS.get(type(a)) for a in args]
    if any(spec is None for spec in specs):
        return None
    return " ".join(["%d", op.value.replace("%", "%%"), *(spec or "" for spec in specs)])


def _frame(body: str) -> bytes:
    raw = body.encode("ascii")
    return raw + b"*%04X\n" % binascii.crc_hqx(raw, 0xFFFF)


class _Lines:
    """Splits a byte stream into lines, bounding their length."""

    def __init__(self) -> None:
        self._buf = b""

    def feed(self, data: bytes) -> list[bytes | ProtocolError]:
        if not self._buf and data.find(b"\n") == len(data) - 1:  # one whole line (the usual)
            line = bytes(data[:-1]).rstrip(b"\r")
            if len(line) > MAX_LINE:
                return [ProtocolError(line, "line too long")]
            return [line] if line else []
        buf = self._buf + data if self._buf else bytes(data)
        if b"\n" not in buf:
            if len(buf) > MAX_LINE:
                self._buf = b""
                return [ProtocolError(buf, "line too long")]
            self._buf = buf
            return []
        *lines, rest = buf.split(b"\n")
        out: list[bytes | ProtocolError] = []
        for raw in lines:
            line = raw.rstrip(b"\r")
            if len(line) > MAX_LINE:
                out.append(ProtocolError(line, "line too long"))
            elif line:
                out.append(line)
        if len(rest) > MAX_LINE:
            out.append(ProtocolError(rest, "line too long"))
            rest = b""
        self._buf = rest
        return out


def _checked(line: bytes) -> list[str]:
    star = line.rfind(b"*")
    if star < 0 or len(line) - star != 5:
        raise ProtocolError(line, "no checksum")
    body = line[:star]
    try:
        crc = int(line[star + 1 :], 16)
    except ValueError:
        raise ProtocolError(line, "bad checksum field") from None
    if crc16(body) != crc:
        raise ProtocolError(line, "checksum mismatch")
    try:
        return body.decode("ascii").split(" ")
    except UnicodeDecodeError:
        raise ProtocolError(line, "not ASCII") from None


_KINDS: dict[str, Kind] = {k.value: k for k in Kind}
_STATES: dict[str, DriveState] = {s.value: s for s in DriveState}
_FAULTS: dict[str, Fault] = {}
"""``<faults>`` fields seen, parsed (a few distinct values; bounded)."""


def _faults(field: str) -> Fault:
    faults = _FAULTS.get(field)
    if faults is None:
        faults = Fault(int(field, 16))
        if len(_FAULTS) < 256:
            _FAULTS[field] = faults
    return faults


def _feedback(f: list[str]) -> Feedback:
    # <t_us> <traj_us|-> <x> <y> <vx> <vy> <state> <faults> <queue> <underruns>
    return Feedback(
        t=int(f[0]) * 1e-6,
        traj_t=None if f[1] == "-" else int(f[1]) * 1e-6,
        position=np.array([float(f[2]), float(f[3])]),
        velocity=np.array([float(f[4]), float(f[5])]),
        state=_STATES.get(f[6]) or DriveState(f[6]),
        faults=_faults(f[7]),
        queue=int(f[8]),
        underruns=int(f[9]),
    )


def _tracking(line: bytes, f: list[str]) -> TrackingReport:
    # <window_us> <err_x> <err_y> <sat_x_us> <sat_y_us> <force_x> <force_y>
    if len(f) != TRACKING_FIELDS:
        raise ProtocolError(line, f"TRACK needs {TRACKING_FIELDS} fields, got {len(f)}")
    return TrackingReport(
        window=int(f[0]) * 1e-6,
        peak_following_error=np.array([float(f[1]), float(f[2])]),
        saturated_time=np.array([int(f[3]) * 1e-6, int(f[4]) * 1e-6]),
        peak_force=np.array([float(f[5]), float(f[6])]),
    )


TRACKING_FIELDS = 7
"""Fields of an ``OK TRACK`` payload after ``TRACK``."""

FEEDBACK_FIELDS = 10
"""Fields of an ``FB`` payload (and the head of a ``STATUS`` payload)."""


class LineCodec(Codec):
    """The ASCII line protocol of docs/protocol.md."""

    def __init__(self) -> None:
        self._lines = _Lines()
        self._requests = _Lines()  # the controller side's (decode_requests)

    def encode(self, seq: int, request: Request) -> bytes:
        r"""``<seq> <OP> [arg ...]*<crc>\\n``."""
        op, args = request.op, request.args
        key = (op, *[type(a) for a in args])
        layout = _LAYOUTS.get(key)
        if layout is None:
            layout = _layout(op, args)
            if layout is None:  # an argument _fmt formats otherwise (bool, numpy scalar, ...)
                body = " ".join([str(seq % SEQ_MODULUS), op.value, *(_fmt(a) for a in args)])
                return _frame(body)
            if len(_LAYOUTS) < 256:
                _LAYOUTS[key] = layout
        return _frame(layout % (seq % SEQ_MODULUS, *args))

    def decode(self, data: bytes) -> list[Frame | ProtocolError]:
        """Frames completed by ``data`` (see :meth:`Codec.decode`)."""
        out: list[Frame | ProtocolError] = []
        for line in self._lines.feed(data):
            if isinstance(line, ProtocolError):
                out.append(line)
                continue
            try:
                out.append(self._parse(line))
            except ProtocolError as exc:
                out.append(exc)
            except (ValueError, IndexError) as exc:
                out.append(ProtocolError(line, f"bad fields ({exc})"))
        return out

    @staticmethod
    def _parse(line: bytes) -> Frame:
        f = _checked(line)
        if len(f) < 3:
            raise ProtocolError(line, "too few fields")
        seq = int(f[0])
        kind = _KINDS.get(f[1])
        if kind is None:
            raise ProtocolError(line, f"unknown kind {f[1]!r}")
        ack = None if f[2] == "-" else int(f[2])
        rest = f[3:]
        payload: object
        if kind is Kind.FB:
            if len(rest) != FEEDBACK_FIELDS:
                raise ProtocolError(line, f"FB needs {FEEDBACK_FIELDS} fields, got {len(rest)}")
            payload = _feedback(rest)
        elif kind is Kind.OK and rest[:1] == ["STATUS"]:
            g = rest[1:]
            if len(g) != FEEDBACK_FIELDS + 4:
                raise ProtocolError(line, "STATUS needs 14 fields")
            payload = StatusReport(
                feedback=_feedback(g[:FEEDBACK_FIELDS]),
                homed=g[10] == "1",
                active_faults=Fault(int(g[11], 16)),
                watchdog=int(g[12]) * 1e-6,
                mode=g[13],
            )
        elif kind is Kind.OK and rest[:1] == ["TRACK"]:
            payload = _tracking(line, rest[1:])
        elif kind is Kind.EVT:
            if not rest:
                raise ProtocolError(line, "EVT without a name")
            payload = Event(rest[0], tuple(rest[1:]))
        elif kind is Kind.ERR:
            if not rest:
                raise ProtocolError(line, "ERR without a code")
            payload = (rest[0], " ".join(rest[1:]))
        else:
            payload = tuple(rest)
        return Frame(seq % SEQ_MODULUS, kind, ack, payload, line)

    def encode_reply(self, seq: int, kind: Kind, ack: int | None, fields: tuple[str, ...]) -> bytes:
        r"""``<seq> <KIND> <ack> [field ...]*<crc>\\n``."""
        head = f"{seq % SEQ_MODULUS} {kind.value} {'-' if ack is None else str(ack)}"
        if not fields:
            return _frame(head)
        try:
            return _frame(f"{head} {' '.join(fields)}")
        except TypeError:  # a field that is not text yet
            return _frame(f"{head} {' '.join(str(x) for x in fields)}")

    def decode_requests(
        self, data: bytes
    ) -> list[tuple[int, Request] | BadRequest | ProtocolError]:
        """Requests completed by ``data``.

        A well-framed request with an unknown operation comes out as a
        :class:`BadRequest` (to be answered); a malformed frame, which has no
        sequence number to answer, as a :class:`ProtocolError`.
        """
        out: list[tuple[int, Request] | BadRequest | ProtocolError] = []
        for line in self._requests.feed(data):
            if isinstance(line, ProtocolError):
                out.append(line)
                continue
            try:
                f = _checked(line)
                if len(f) < 2:
                    raise ProtocolError(line, "too few fields")
                if not f[0].isdigit() or len(f[0]) > 10:
                    raise ProtocolError(line, f"bad sequence number {f[0][:12]!r}")
                seq = int(f[0]) % SEQ_MODULUS
            except ProtocolError as exc:
                out.append(exc)
                continue
            op = _OPS.get(f[1])
            if op is None:
                out.append(BadRequest(seq, "OP", f"unknown operation {f[1][:32]!r}"))
                continue
            out.append((seq, Request(op, tuple(f[2:]))))
        return out


_OPS = {op.value: op for op in Op}
"""Each operation by its text (what ``Op(text)`` finds, without the enum's call)."""


def feedback_fields(fb: Feedback) -> tuple[str, ...]:
    """The ``FB`` payload fields of ``fb`` (controller side)."""
    return feedback_values(
        fb.t,
        fb.traj_t,
        fb.position[0],
        fb.position[1],
        fb.velocity[0],
        fb.velocity[1],
        fb.state,
        fb.faults,
        fb.queue,
        fb.underruns,
    )


def feedback_values(
    t: float,
    traj_t: float | None,
    x: float,
    y: float,
    vx: float,
    vy: float,
    state: DriveState,
    faults: Fault,
    queue: int,
    underruns: int,
) -> tuple[str, ...]:
    """The ``FB`` payload fields of the values of a :class:`Feedback` (controller side).

    What :func:`feedback_fields` writes, without building a :class:`Feedback`
    first (a simulated controller answers 1000 set-points a second).
    """
    return (
        str(round(t * 1e6)),
        "-" if traj_t is None else str(round(traj_t * 1e6)),
        f"{x:.7f}",
        f"{y:.7f}",
        f"{vx:.6f}",
        f"{vy:.6f}",
        state.value,
        f"{int(faults):X}",
        str(queue),
        str(underruns),
    )


def tracking_fields(report: TrackingReport) -> tuple[str, ...]:
    """The ``OK TRACK`` payload fields of ``report`` (controller side)."""
    e, s, f = report.peak_following_error, report.saturated_time, report.peak_force
    return (
        "TRACK",
        str(round(report.window * 1e6)),
        f"{e[0]:.7f}",
        f"{e[1]:.7f}",
        str(round(s[0] * 1e6)),
        str(round(s[1] * 1e6)),
        f"{f[0]:.4f}",
        f"{f[1]:.4f}",
    )
