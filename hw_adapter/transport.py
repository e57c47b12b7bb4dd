"""Byte transports to a controller: TCP, serial (pyserial), in-process loopback, recording.

A transport moves bytes and nothing else; the protocol lives in
:mod:`hw_adapter.protocol`. Received bytes enter the link through one call,
``receiver.notify(data)``, from the transport's own reader thread (or, for the
loopback, from the sender's thread); a broken link is reported through
``receiver.on_error(exc)``.
"""

from __future__ import annotations

import logging
import socket
import struct
import threading
from abc import ABC, abstractmethod
from typing import Protocol

from hw_adapter.errors import TransportError

__all__ = [
    "LoopbackTransport",
    "Receiver",
    "RecordingTransport",
    "SerialTransport",
    "TcpTransport",
    "Transport",
    "loopback_pair",
]

log = logging.getLogger(__name__)


class Receiver(Protocol):
    """What a transport delivers to."""

    def notify(self, data: bytes) -> None:
        """Bytes received, in order."""

    def on_error(self, exc: BaseException) -> None:
        """The link broke; no more bytes will arrive."""


class Transport(ABC):
    """A bidirectional byte stream to one controller.

    Attributes
    ----------
    independent : bool
        Opening it shares nothing with the transports of the robot's other
        controllers (its own socket or port, no common simulator), so that the
        three may be opened at the same time, on threads of their own
        (:meth:`hw_adapter.driver.RobotDriver.connect`). False unless a
        transport says so.
    """

    name: str = "transport"
    independent: bool = False

    @abstractmethod
    def open(self, receiver: Receiver) -> None:
        """Connect and start delivering received bytes to ``receiver``.

        Raises
        ------
        TransportError
            The connection cannot be made.
        """

    @abstractmethod
    def write(self, data: bytes) -> None:
        """Send ``data`` (one or more whole frames).

        Raises
        ------
        TransportError
            The link is closed or broken.
        """

    @abstractmethod
    def close(self) -> None:
        """Disconnect; idempotent. The reader stops without reporting an error."""

    def unread(self) -> int:
        """Bytes received from the controller that wait for this transport's reader, now.

        What the operating system holds for the reader: replies that came
        while the reader thread did not run. 0 where that cannot be told, or
        where nothing waits (a loopback delivers on the sender's thread).
        """
        return 0


class _ThreadedReader(Transport):
    """Common reader-thread plumbing of the stream transports."""

    read_size = 4096

    def __init__(self) -> None:
        self._receiver: Receiver | None = None
        self._thread: threading.Thread | None = None
        self._closing = threading.Event()

    def _start_reader(self, receiver: Receiver) -> None:
        self._receiver = receiver
        self._closing.clear()
        self._thread = threading.Thread(target=self._run, name=f"rx-{self.name}", daemon=True)
        self._thread.start()

    @abstractmethod
    def _read(self) -> bytes:
        """Block for some bytes; ``b""`` at end of stream (may time out with ``b""``)."""

    def _eof(self) -> bool:
        return True

    def _run(self) -> None:
        assert self._receiver is not None
        try:
            while not self._closing.is_set():
                data = self._read()
                if data:
                    self._receiver.notify(data)
                elif self._eof():
                    raise TransportError(self.name, "connection closed by the controller")
        except BaseException as exc:  # reported to the caller through check()
            if not self._closing.is_set():
                if not isinstance(exc, TransportError):
                    exc = TransportError(self.name, f"read failed: {exc}")
                self._receiver.on_error(exc)

    def _join(self) -> None:
        t = self._thread
        if t is not None and t is not threading.current_thread():
            t.join(timeout=1.0)


class TcpTransport(_ThreadedReader):
    """TCP client (``TCP_NODELAY``), e.g. to ``python -m hw_adapter.sim --tcp``.

    Attributes
    ----------
    connect_timeout : float
        Seconds to wait for the connection.
    """

    connect_timeout = 2.0
    independent = True  # its own socket

    def __init__(self, host: str, port: int) -> None:
        super().__init__()
        self.host, self.port = host, port
        self.name = f"tcp://{host}:{port}"
        self._sock: socket.socket | None = None
        self._wlock = threading.Lock()
        self._fd_lock = threading.Lock()  # unread's file number is not closed (and reused) under it

    def open(self, receiver: Receiver) -> None:
        """Connect; see :meth:`Transport.open`."""
        try:
            sock = socket.create_connection((self.host, self.port), timeout=self.connect_timeout)
        except OSError as exc:
            raise TransportError(self.name, f"cannot connect: {exc}") from None
        sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        sock.settimeout(None)
        self._sock = sock
        self._start_reader(receiver)

    def _read(self) -> bytes:
        assert self._sock is not None
        return self._sock.recv(self.read_size)

    def unread(self) -> int:
        """Bytes in the socket's receive queue (``FIONREAD``); see :meth:`Transport.unread`."""
        import fcntl  # POSIX; imported here, so the module imports wherever sockets do
        import termios

        with self._fd_lock:
            sock = self._sock
            if sock is None:
                return 0
            try:
                queued = fcntl.ioctl(sock.fileno(), termios.FIONREAD, b"\0\0\0\0")
            except (OSError, ValueError):  # closed: nothing waits
                return 0
        return int(struct.unpack("i", queued)[0])

    def write(self, data: bytes) -> None:
        """Send; see :meth:`Transport.write`."""
        sock = self._sock
        if sock is None:
            raise TransportError(self.name, "not connected")
        try:
            with self._wlock:
                sock.sendall(data)
        except OSError as exc:
            raise TransportError(self.name, f"write failed: {exc}") from None

    def close(self) -> None:
        """Disconnect; see :meth:`Transport.close`."""
        self._closing.set()
        with self._fd_lock:
            sock, self._sock = self._sock, None
            if sock is not None:
                try:
                    sock.shutdown(socket.SHUT_RDWR)
                except OSError:
                    pass
                sock.close()
        self._join()


class SerialTransport(_ThreadedReader):
    """Serial port through pyserial (also a pseudo-terminal, ``/dev/pts/N``).

    At 1 kHz the frames need about 60 kB/s each way: use at least 1 Mbaud on a
    real line.

    Attributes
    ----------
    read_timeout : float
        Seconds a read blocks before the reader checks for close.
    """

    read_timeout = 0.01
    independent = True  # its own port

    def __init__(self, port: str, baudrate: int = 2_000_000) -> None:
        super().__init__()
        self.port, self.baudrate = port, baudrate
        self.name = f"serial://{port}"
        self._serial = None
        self._wlock = threading.Lock()
        self._fd_lock = threading.Lock()  # as TcpTransport's

    def open(self, receiver: Receiver) -> None:
        """Open the port; see :meth:`Transport.open`."""
        import serial  # pyserial; imported here so TCP-only installs do not need it

        try:
            self._serial = serial.serial_for_url(
                self.port, baudrate=self.baudrate, timeout=self.read_timeout
            )
        except (serial.SerialException, OSError, ValueError) as exc:
            raise TransportError(self.name, f"cannot open: {exc}") from None
        self._start_reader(receiver)

    def _read(self) -> bytes:
        s = self._serial
        assert s is not None
        return s.read(max(1, s.in_waiting))

    def _eof(self) -> bool:
        return False  # a serial read times out with b""; hang-ups raise

    def unread(self) -> int:
        """Bytes in the port's input buffer; see :meth:`Transport.unread`."""
        with self._fd_lock:
            s = self._serial
            try:
                return 0 if s is None else int(s.in_waiting)
            except Exception:  # pyserial raises SerialException or OSError once closed
                return 0

    def write(self, data: bytes) -> None:
        """Send; see :meth:`Transport.write`."""
        s = self._serial
        if s is None:
            raise TransportError(self.name, "not open")
        try:
            with self._wlock:
                s.write(data)
        except Exception as exc:  # pyserial raises SerialException or OSError
            raise TransportError(self.name, f"write failed: {exc}") from None

    def close(self) -> None:
        """Close the port; see :meth:`Transport.close`."""
        self._closing.set()
        self._join()
        with self._fd_lock:
            s, self._serial = self._serial, None
            if s is not None:
                s.close()


class LoopbackTransport(Transport):
    """One end of an in-process byte pipe: ``write`` delivers to the peer's receiver.

    Delivery is synchronous, on the writer's thread; no thread of its own.
    """

    def __init__(self, name: str = "loopback") -> None:
        self.name = name
        self.peer: LoopbackTransport | None = None
        self._receiver: Receiver | None = None
        self._lock = threading.Lock()
        self.broken = False

    def open(self, receiver: Receiver) -> None:
        """Attach ``receiver``; see :meth:`Transport.open`."""
        self._receiver = receiver
        self.broken = False

    def write(self, data: bytes) -> None:
        """Deliver to the peer; see :meth:`Transport.write`."""
        peer = self.peer
        if self.broken or peer is None or peer._receiver is None:
            raise TransportError(self.name, "loopback not connected")
        with peer._lock:
            peer._receiver.notify(data)

    def close(self) -> None:
        """Detach; see :meth:`Transport.close`."""
        self._receiver = None

    def cut(self) -> None:
        """Break the link both ways, as a pulled cable does (for fault injection)."""
        for end in (self, self.peer):
            if end is not None:
                end.broken = True
                r = end._receiver
                if r is not None:
                    r.on_error(TransportError(end.name, "link cut"))


def loopback_pair(name: str = "loopback") -> tuple[LoopbackTransport, LoopbackTransport]:
    """Two connected ends: ``(host_end, controller_end)``."""
    a, b = LoopbackTransport(f"{name}/host"), LoopbackTransport(f"{name}/controller")
    a.peer, b.peer = b, a
    return a, b


class RecordingTransport(Transport):
    """Wraps a transport and keeps every byte written and received.

    Attributes
    ----------
    sent, received : bytearray
    """

    def __init__(self, inner: Transport) -> None:
        self.inner = inner
        self.name = inner.name
        self.independent = inner.independent
        self.sent = bytearray()
        self.received = bytearray()
        self._lock = threading.Lock()
        self._receiver: Receiver | None = None

    def open(self, receiver: Receiver) -> None:
        """Open the inner transport, recording what it delivers."""
        self._receiver = receiver
        self.inner.open(self)

    def notify(self, data: bytes) -> None:
        """Record and pass on received bytes."""
        with self._lock:
            self.received += data
        assert self._receiver is not None
        self._receiver.notify(data)

    def on_error(self, exc: BaseException) -> None:
        """Pass on a link error."""
        assert self._receiver is not None
        self._receiver.on_error(exc)

    def write(self, data: bytes) -> None:
        """Record and send."""
        with self._lock:
            self.sent += data
        self.inner.write(data)

    def close(self) -> None:
        """Close the inner transport."""
        self.inner.close()

    def unread(self) -> int:
        """The inner transport's; see :meth:`Transport.unread`."""
        return self.inner.unread()

    def sent_ops(self) -> list[str]:
        """The ``<OP>`` field of every frame written so far."""
        with self._lock:
            lines = bytes(self.sent).split(b"\n")
        return [ln.split(b" ")[1].decode() for ln in lines if ln.count(b" ") >= 1]
