"""Host side of one controller link: numbering, association of replies, checks.

Every request gets the next sequence number; a reply is associated with a
request only through its ``ack`` field, never by arrival order. The
controller's own numbers reveal what the link did to its frames:

* a gap (``seq`` jumps by more than one): frames dropped (``gaps``);
* a number already seen: a duplicate, discarded (``duplicates``);
* a number older than the newest: out of order (``out_of_order``); it still
  answers its own request if that is waiting, but never replaces newer
  feedback;
* an ``ack`` naming no waiting request (it timed out, or was never sent): a late
  reply (``late``), discarded, except the reply to a set-point that outlived
  its :attr:`Link.setpoint_reply_timeout`: that one still answers its
  set-point (an ``ERR`` is still a refusal, an ``FB`` still feedback);
* a reply whose kind does not fit its request: ``mismatched``, discarded.

Errors raised on the receive thread (a broken link) are kept and resurface in
the caller through :meth:`Link.check` (and every later request).

Set-points are posted without waiting; an ``ERR`` answering one is a refusal
(``setpoint_errors``), and the first since it was last taken is kept for the
real-time loop to take without waiting (:meth:`Link.take_refusal`).
"""

from __future__ import annotations

import collections
import logging
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, fields
from typing import TypeVar, cast

from hw_adapter.errors import CommandRejectedError, ProtocolError, ReplyTimeoutError, TransportError
from hw_adapter.protocol import (
    SEQ_MODULUS,
    Codec,
    Event,
    Feedback,
    Frame,
    Kind,
    LineCodec,
    Op,
    Request,
    StatusReport,
    seq_diff,
)
from hw_adapter.transport import Transport

__all__ = ["SETPOINT_OPS", "Link", "LinkStats", "SetpointRefusal"]

log = logging.getLogger(__name__)

_P = TypeVar("_P", bound="_Posted")

SETPOINT_OPS: frozenset[Op] = frozenset({Op.LSP, Op.SP})
"""The set-point commands, answered by ``FB``. :class:`~hw_adapter.protocol.Op` is a
string enum, so the names :attr:`CommandRejectedError.op` holds (``"LSP"``, ``"SP"``)
are members too."""


@dataclass(frozen=True)
class SetpointRefusal:
    """A set-point a controller refused.

    Attributes
    ----------
    controller : str
    op : str
        ``"LSP"`` or ``"SP"``.
    code, detail : str
        The controller's error code (``"JUMP"``, ``"LIMIT"``, ``"ORDER"``, ...) and text.
    seq : int or None
        Sequence number of the refused frame; None when the set-point was refused
        before it left the host (a controller checking it synchronously).
    at : float
        Host time the refusal arrived (``time.monotonic``), s.
    """

    controller: str
    op: str
    code: str
    detail: str
    seq: int | None
    at: float

    @classmethod
    def of(cls, exc: CommandRejectedError, at: float) -> SetpointRefusal:
        """The refusal a synchronously raised ``exc`` (a set-point command's) stands for."""
        return cls(exc.controller, exc.op, exc.code, exc.detail, None, at)


@dataclass
class LinkStats:
    """Counters of one link (all since :meth:`Link.open`).

    Attributes
    ----------
    sent, received : int
        Frames written and well-formed frames received.
    bad_frames : int
        Received lines with a bad checksum or layout.
    gaps : int
        Controller sequence numbers skipped when they were first noticed missing.
    duplicates, out_of_order, late, mismatched : int
        See the module docstring.
    unanswered : int
        Set-point frames whose reply did not come within
        :attr:`Link.setpoint_reply_timeout` (a reply that comes later counts
        ``late`` too, and still answers its set-point).
    setpoint_errors : int
        Set-points the controller answered with ``ERR``.
    """

    sent: int = 0
    received: int = 0
    bad_frames: int = 0
    gaps: int = 0
    duplicates: int = 0
    out_of_order: int = 0
    late: int = 0
    mismatched: int = 0
    unanswered: int = 0
    setpoint_errors: int = 0

    def to_dict(self) -> dict[str, int]:
        """JSON-ready form."""
        return {f.name: getattr(self, f.name) for f in fields(self)}


class _Posted:
    """A frame sent without waiting (:meth:`Link.post`): nothing to wake when it is answered."""

    __slots__ = ("deadline", "op", "seq")

    def __init__(self, seq: int, op: Op, deadline: float) -> None:
        self.seq, self.op, self.deadline = seq, op, deadline


class _Pending(_Posted):
    """A request its sender waits for (:meth:`Link.request`): the reply wakes it."""

    __slots__ = ("event", "reply")

    def __init__(self, seq: int, op: Op, deadline: float) -> None:
        super().__init__(seq, op, deadline)
        self.event = threading.Event()
        self.reply: Frame | None = None


class Link:
    """Numbered request/reply traffic with one controller over a transport.

    Parameters
    ----------
    transport : Transport
        Injected; opened by :meth:`open`.
    codec : Codec, optional
        :class:`~hw_adapter.protocol.LineCodec` by default.
    name : str
        Controller name for messages.

    Attributes
    ----------
    reply_timeout : float
        Default wait for the reply to a request, s.
    setpoint_reply_timeout : float
        After this long without its ``FB``, a set-point counts as unanswered, s.
        It is kept as overdue (the last :attr:`recent_window` of them), so
        that its reply, if it comes later, still answers it: a controller
        taking in a long fill, or a slow line, answers late, and a refusal
        must never be lost.
    recent_window : int
        How many controller sequence numbers are remembered to detect
        duplicates, and how many overdue set-points are kept.
    """

    reply_timeout = 0.25
    setpoint_reply_timeout = 0.05
    recent_window = 4096

    def __init__(self, transport: Transport, codec: Codec | None = None, name: str = "") -> None:
        self.transport = transport
        self.codec = codec or LineCodec()
        self.name = name or transport.name
        self.stats = LinkStats()
        self._tx_lock = threading.Lock()
        self._rx_lock = threading.Lock()
        self._seq = 0
        self._waiting: dict[int, _Pending] = {}
        self._posted: collections.OrderedDict[int, _Posted] = collections.OrderedDict()
        self._overdue: collections.OrderedDict[int, _Posted] = collections.OrderedDict()
        self._last_rx_seq: int | None = None
        self._recent: collections.deque[int] = collections.deque()
        self._recent_set: set[int] = set()
        self._error: BaseException | None = None
        self._latest: Feedback | None = None
        self._latest_at = 0.0
        self._events: collections.deque[tuple[float, Event]] = collections.deque(maxlen=256)
        self._refusal: SetpointRefusal | None = None
        self._open = False

    # Lifecycle --------------------------------------------------------------

    def open(self) -> None:
        """Open the transport and reset the counters."""
        self.stats = LinkStats()
        self._error = None
        self._last_rx_seq = None
        self._recent.clear()
        self._overdue.clear()
        self._recent_set.clear()
        self._latest = None
        self._refusal = None
        self.transport.open(self)
        self._open = True

    def close(self) -> None:
        """Close the transport; waiting requests fail with :class:`TransportError`."""
        self._open = False
        self.transport.close()
        with self._rx_lock:
            for p in self._waiting.values():
                p.event.set()

    # Receive side (transport thread) ----------------------------------------

    def on_error(self, exc: BaseException) -> None:
        """The transport broke: keep the error for :meth:`check`, wake the waiters."""
        log.warning("%s: link error: %s", self.name, exc)
        with self._rx_lock:
            if self._error is None:
                self._error = exc
            for p in self._waiting.values():
                p.event.set()

    def notify(self, data: bytes) -> None:
        """Received bytes enter here (one call per chunk, any split)."""
        now = time.monotonic()
        items = self.codec.decode(data)
        with self._rx_lock:
            for item in items:
                if isinstance(item, ProtocolError):
                    self.stats.bad_frames += 1
                    log.debug("%s: %s", self.name, item)
                    continue
                self._accept(item, now)

    def _accept(self, frame: Frame, now: float) -> None:
        stale = False
        stats = self.stats
        s = frame.seq
        if s in self._recent_set:
            stats.duplicates += 1
            return
        if self._last_rx_seq is not None:
            d = seq_diff(s, self._last_rx_seq)
            if d < 0:
                stats.out_of_order += 1
                stale = True
            else:
                stats.gaps += d - 1
                self._last_rx_seq = s
        else:
            self._last_rx_seq = s
        self._remember(s)
        stats.received += 1
        if frame.kind is Kind.EVT:
            assert isinstance(frame.payload, Event)
            self._events.append((now, frame.payload))
            log.info("%s: event %s %s", self.name, frame.payload.name, frame.payload.fields)
            return
        ack = frame.ack
        assert ack is not None
        pending: _Posted | None = self._waiting.get(ack) or self._posted.get(ack)
        if pending is None:
            self.stats.late += 1
            # A set-point past its timeout is still answered by its reply.
            pending = self._overdue.pop(ack, None)
            if pending is None:
                return
        kind = frame.kind
        setpoint = pending.op in SETPOINT_OPS
        if (kind is Kind.FB) != setpoint and kind is not Kind.ERR:
            self.stats.mismatched += 1
            return
        self._waiting.pop(ack, None)
        self._posted.pop(ack, None)
        if isinstance(pending, _Pending):
            pending.reply = frame
            pending.event.set()
        if kind is Kind.ERR and setpoint:
            self.stats.setpoint_errors += 1
            if self._refusal is None:
                code, detail = cast(tuple[str, str], frame.payload)
                self._refusal = SetpointRefusal(
                    self.name, pending.op.value, code, detail, pending.seq, now
                )
                log.warning(
                    "%s: %s seq %d refused: %s %s",
                    self.name,
                    pending.op.value,
                    pending.seq,
                    code,
                    detail,
                )
        if stale:
            return
        if isinstance(frame.payload, Feedback):
            self._latest, self._latest_at = frame.payload, now
        elif isinstance(frame.payload, StatusReport):
            self._latest, self._latest_at = frame.payload.feedback, now

    def _remember(self, s: int) -> None:
        self._recent.append(s)
        self._recent_set.add(s)
        if len(self._recent) > self.recent_window:
            self._recent_set.discard(self._recent.popleft())

    # Send side --------------------------------------------------------------

    def check(self) -> None:
        """Raise the error the receive side stored, if any.

        Raises
        ------
        TransportError
        """
        if self._error is not None:
            raise self._error
        if not self._open:
            raise TransportError(self.name, "link not open")

    def _send(
        self,
        request: Request,
        pending_map: dict[int, _P],
        make: Callable[[int, Op, float], _P],
        timeout: float,
    ) -> _P:
        if self._error is not None or not self._open:
            self.check()  # raises
        with self._tx_lock:
            seq = self._seq
            self._seq = (seq + 1) % SEQ_MODULUS
            p = make(seq, request.op, time.monotonic() + timeout)
            with self._rx_lock:
                pending_map[seq] = p
            self.send_bytes(self.codec.encode(seq, request))
            self.stats.sent += 1
        return p

    def send_bytes(self, data: bytes) -> None:
        """Write one encoded frame: the single overridable sending method."""
        self.transport.write(data)

    def request(self, op: Op, *args: object, timeout: float | None = None) -> Frame:
        """Send a request and wait for the reply that acknowledges it.

        Parameters
        ----------
        op : Op
        *args
            Arguments in protocol units.
        timeout : float, optional
            s; :attr:`reply_timeout` by default.

        Returns
        -------
        Frame
            ``OK`` or ``FB``.

        Raises
        ------
        ReplyTimeoutError, CommandRejectedError, TransportError
        """
        return self.ask(op, *args, timeout=timeout)()

    def ask(self, op: Op, *args: object, timeout: float | None = None) -> Callable[[], Frame]:
        """Send a request now; wait for its reply later: :meth:`request` in two halves.

        Several controllers can be sent a request back to back this way, and
        their replies waited for afterwards.

        Parameters
        ----------
        op : Op
        *args
            Arguments in protocol units.
        timeout : float, optional
            s from now; :attr:`reply_timeout` by default.

        Returns
        -------
        callable
            Waits for the reply (until ``timeout`` s after the send) and returns
            it, as :meth:`request` does (and raises what it raises). Call it once.

        Raises
        ------
        TransportError
            The request could not be sent.
        """
        wait = self.reply_timeout if timeout is None else timeout
        p = self._send(Request(op, args), self._waiting, _Pending, wait)

        def reply() -> Frame:
            p.event.wait(max(0.0, p.deadline - time.monotonic()))
            with self._rx_lock:
                self._waiting.pop(p.seq, None)
            if p.reply is None:
                self.check()
                raise ReplyTimeoutError(self.name, op.value, p.seq, wait)
            if p.reply.kind is Kind.ERR:
                code, detail = cast(tuple[str, str], p.reply.payload)
                raise CommandRejectedError(self.name, op.value, code, detail)
            return p.reply

        return reply

    def post(self, op: Op, *args: object) -> int:
        """Send without waiting (``LSP``, ``SP``, ``STATUS``); the reply updates :meth:`latest`.

        Returns
        -------
        int
            The frame's sequence number.
        """
        self._expire(time.monotonic())
        posted = self._posted
        return self._send(Request(op, args), posted, _Posted, self.setpoint_reply_timeout).seq

    def _expire(self, now: float) -> None:
        posted = self._posted
        with self._rx_lock:
            while posted:
                seq = next(iter(posted))
                if posted[seq].deadline > now:
                    break
                overdue = self._overdue
                overdue[seq] = posted.pop(seq)
                if len(overdue) > self.recent_window:
                    overdue.popitem(last=False)
                self.stats.unanswered += 1

    # Views ------------------------------------------------------------------

    def latest(self) -> tuple[Feedback, float] | None:
        """Newest feedback and the host time it arrived (``time.monotonic``, s)."""
        with self._rx_lock:
            if self._latest is None:
                return None
            return self._latest, self._latest_at

    def take_refusal(self) -> SetpointRefusal | None:
        """The first set-point refused since the last call (None if none); clears it.

        Later refusals until then are only counted (``setpoint_errors``). Holds
        the receive lock for an assignment only: a real-time loop may call it
        every cycle.
        """
        with self._rx_lock:
            refusal, self._refusal = self._refusal, None
        return refusal

    def events(self) -> list[tuple[float, Event]]:
        """Events received and not yet taken (host time, event); clears them."""
        with self._rx_lock:
            out = list(self._events)
            self._events.clear()
        return out
