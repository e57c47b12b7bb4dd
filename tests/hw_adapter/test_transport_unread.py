"""What waits unread for a transport's reader (``Transport.unread``): the kernel's count.

The host's supervision asks it when a motor has been silent past the feedback
timeout: bytes waiting mean the replies came and the host's own receive thread
did not run (``hw_adapter.execution.supervision.silence_stop``).
"""

from __future__ import annotations

import os
import socket
import threading
import time
import tty

from hw_adapter.transport import RecordingTransport, SerialTransport, TcpTransport, loopback_pair
from tests.support.realtime import TIMEOUT


def _until(condition) -> bool:
    """Poll ``condition`` until it holds (a liveness bound, nothing timed)."""
    end = time.monotonic() + TIMEOUT
    while not condition():
        if time.monotonic() > end:
            return False
        time.sleep(0.001)
    return True


class _HeldReceiver:
    """Holds the transport's reader thread inside its first delivery until released."""

    def __init__(self) -> None:
        self.got = bytearray()
        self.first = threading.Event()
        self.gate = threading.Event()

    def notify(self, data: bytes) -> None:
        self.got += data
        self.first.set()
        self.gate.wait(TIMEOUT)

    def on_error(self, exc: BaseException) -> None:
        pass


def test_a_held_readers_bytes_are_counted_until_it_reads_them() -> None:
    srv = socket.create_server(("127.0.0.1", 0))
    tr = TcpTransport("127.0.0.1", srv.getsockname()[1])
    recording = RecordingTransport(tr)
    receiver = _HeldReceiver()
    recording.open(receiver)
    conn, _ = srv.accept()
    try:
        conn.sendall(b"FB first\n")
        assert receiver.first.wait(TIMEOUT)  # the reader now sits in its first delivery
        conn.sendall(b"x" * 5000)
        assert _until(lambda: tr.unread() == 5000), tr.unread()
        assert recording.unread() == 5000  # a wrapper reports its transport's
        receiver.gate.set()
        assert _until(lambda: len(receiver.got) == 5009), len(receiver.got)
        assert tr.unread() == 0
    finally:
        recording.close()
        conn.close()
        srv.close()
    assert tr.unread() == 0  # closed: nothing waits


def test_a_held_serial_readers_bytes_are_counted_until_it_reads_them() -> None:
    """The same on a serial port (a pseudo-terminal: pyserial's ``in_waiting``)."""
    controller_end, host_end = os.openpty()
    tty.setraw(host_end)  # bytes as sent: no line discipline between them and the count
    tr = SerialTransport(os.ttyname(host_end))
    receiver = _HeldReceiver()
    tr.open(receiver)
    try:
        os.write(controller_end, b"FB first\n")
        assert receiver.first.wait(TIMEOUT)  # the reader now sits in its first delivery
        os.write(controller_end, b"x" * 3000)
        # the reader took what was waiting when it read (one byte or more) and sits on it
        assert _until(lambda: tr.unread() == 3009 - len(receiver.got)), tr.unread()
        assert tr.unread() >= 3000
        receiver.gate.set()
        assert _until(lambda: len(receiver.got) == 3009), len(receiver.got)
        assert tr.unread() == 0
    finally:
        tr.close()
        os.close(controller_end)
        os.close(host_end)
    assert tr.unread() == 0  # closed: nothing waits


def test_a_loopback_delivers_on_the_senders_thread_and_nothing_waits() -> None:
    host, ctrl = loopback_pair()
    receiver = _HeldReceiver()
    receiver.gate.set()
    host.open(receiver)
    ctrl.open(_HeldReceiver())
    ctrl.write(b"FB 1\n")
    assert bytes(receiver.got) == b"FB 1\n" and host.unread() == 0
