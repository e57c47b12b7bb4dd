"""The line codec, the link's sequence checks, and reply faults injected by the simulator."""

from __future__ import annotations

import itertools
import time

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hw_adapter.controller import ProtocolController, StreamMode
from hw_adapter.errors import CommandRejectedError, ReplyTimeoutError
from hw_adapter.link import Link
from hw_adapter.protocol import (
    DriveState,
    Fault,
    Feedback,
    Kind,
    LineCodec,
    Op,
    Request,
    crc16,
    feedback_fields,
    seq_diff,
)
from hw_adapter.sim import SimRack
from hw_adapter.transport import RecordingTransport, Transport
from planner.robot import Robot


def test_crc_matches_the_ccitt_false_check_value() -> None:
    assert crc16(b"123456789") == 0x29B1


def test_request_round_trip_and_corruption_is_detected() -> None:
    codec = LineCodec()
    data = codec.encode(41, Request(Op.LSP, (0.1, -0.2, 0.0, 1.5)))
    assert data.endswith(b"\n")
    [(seq, req)] = LineCodec().decode_requests(data)
    assert seq == 41 and req.op is Op.LSP and float(req.args[1]) == -0.2
    bad = bytearray(data)
    bad[5] ^= 0x01
    [err] = LineCodec().decode_requests(bytes(bad))
    assert "checksum" in str(err)


def test_feedback_round_trip_split_anywhere() -> None:
    fb = Feedback(1.25, None, np.array([0.1, -0.05]), np.array([0.2, 0.0]),
                  DriveState.MOVING, Fault.WATCHDOG | Fault.LIMIT, 3, 1)  # fmt: skip
    data = LineCodec().encode_reply(7, Kind.FB, 12, feedback_fields(fb))
    codec = LineCodec()
    frames = [f for i in range(len(data)) for f in codec.decode(data[i : i + 1])]
    [frame] = frames
    assert frame.seq == 7 and frame.ack == 12 and frame.kind is Kind.FB
    got = frame.payload
    assert isinstance(got, Feedback)
    np.testing.assert_allclose(got.position, fb.position)
    assert got.faults == fb.faults and got.state is DriveState.MOVING


@given(st.lists(st.sampled_from([b"7 PING a*", b"\n", b"\r", b"x y", b"8 HELLO"]), max_size=12),
       st.lists(st.integers(0, 400), max_size=6))  # fmt: skip
@settings(max_examples=300, deadline=None, derandomize=True)
def test_requests_split_anywhere_are_the_requests_of_the_whole(
    words: list[bytes], cuts: list[int]
) -> None:
    """The controller's receive side: any chunking gives what the whole stream gives.

    Independent of the codec's own line splitting: the expected requests come
    from ``bytes.split`` of the whole stream, line by line.
    """
    body = b"".join(words)
    stream = b"\n".join(
        (c.rstrip(b"\r") + b"*%04X" % crc16(c.rstrip(b"\r")) if c.rstrip(b"\r") else c)
        for c in body.split(b"\n")
    )
    expected = [LineCodec().decode_requests(line + b"\n") for line in stream.split(b"\n")]
    want = [repr(x) for got in expected[:-1] for x in got]  # the last line is not ended
    codec = LineCodec()
    points = sorted({min(c, len(stream)) for c in cuts} | {0, len(stream)})
    got = [repr(x) for a, b in itertools.pairwise(points)
           for x in codec.decode_requests(stream[a:b])]  # fmt: skip
    assert got == want


@given(st.binary(max_size=300))
@settings(max_examples=200, deadline=None, derandomize=True)
def test_garbage_never_decodes_to_a_frame(data: bytes) -> None:
    out = LineCodec().decode(data)
    assert all(isinstance(x, Exception) for x in out)


def test_sequence_numbers_wrap() -> None:
    assert seq_diff(0, 2**32 - 1) == 1
    assert seq_diff(2**32 - 1, 0) == -1
    assert seq_diff(5, 5) == 0


def robot_rack() -> SimRack:
    """The simulator at the robot's home pose (tests talk to motor 0 only)."""
    robot = Robot.paper()
    return SimRack.for_robot(robot.inverse_kinematics(robot.home_pose()))


@pytest.fixture
def controller():
    rack = robot_rack().start()
    c = ProtocolController(rack.loopback(0), "m0")
    c.link.reply_timeout = 0.05
    with c:
        yield c
    rack.close()


def _ping_all(c: ProtocolController, n: int) -> tuple[int, int]:
    """Ping with nonces; every reply that is accepted must carry its own nonce."""
    ok = timeouts = 0
    for i in range(n):
        nonce = f"n{i}"
        try:
            reply = c.link.request(Op.PING, nonce)
        except ReplyTimeoutError:
            timeouts += 1
            continue
        assert reply.payload == ("PONG", nonce), "a reply was associated with another request"
        ok += 1
    return ok, timeouts


@pytest.mark.parametrize("fault", ["drop", "dup", "late", "reorder"])
def test_reply_faults_are_detected_and_never_misassociated(controller, fault: str) -> None:
    c = controller
    c.sim("REPLY", fault, 3)
    _ok, timeouts = _ping_all(c, 12)
    time.sleep(0.3)  # let late replies arrive
    _ping_all(c, 2)
    s = c.stats
    if fault == "drop":
        assert timeouts == 3 and s.gaps == 3
    elif fault == "dup":
        assert timeouts == 0 and s.duplicates == 3
    elif fault == "late":
        assert timeouts == 3 and s.late == 3
    else:  # reorder: each held reply arrives after the next one
        assert s.out_of_order == 3
    assert s.mismatched == 0


def test_out_of_order_feedback_never_replaces_newer_feedback() -> None:
    rack = robot_rack().start()
    tr = RecordingTransport(rack.loopback(0))
    with ProtocolController(tr, "m0") as c:
        c.home()
        c.enable()
        c.configure(StreamMode.LIVE, 0.5)
        x0, y0 = c.status().feedback.position
        c.sim("REPLY", "reorder", 1)
        for dx in (0.0, 0.0001):
            c.send_live(np.array([x0 + dx, y0]), np.zeros(2))
            time.sleep(0.002)
        time.sleep(0.02)
        assert c.stats.out_of_order == 1
        fb, _ = c.feedback()
        times = [f.payload.t for f in LineCodec().decode(bytes(tr.received)) if f.kind is Kind.FB]
        assert len(times) == 2 and times[0] > times[1]  # the newer one arrived first
        assert fb.t == max(times)
        c.disable()
    rack.close()


def test_rejected_command_raises_with_code(controller) -> None:
    with pytest.raises(CommandRejectedError) as info:
        controller.link.request(Op.LSP, 0.1, 0.0, 0.0, 0.0)  # not homed
    assert info.value.code in ("HOMING", "STATE")


def test_watchdog_stops_a_live_motion(controller) -> None:
    c = controller
    c.home()
    c.enable()
    c.configure(StreamMode.LIVE, 0.02)
    x0, y0 = c.status().feedback.position
    for k in range(50):
        c.send_live(np.array([x0 + 0.0002 * k, y0]), np.array([0.2, 0.0]))
        time.sleep(0.001)
    deadline = time.monotonic() + 1.0
    while c.status().feedback.state is not DriveState.FAULT and time.monotonic() < deadline:
        time.sleep(0.01)
    st = c.status()
    assert st.feedback.faults & Fault.WATCHDOG
    assert np.abs(st.feedback.velocity).max() < 1e-3


class _Wire(Transport):
    """A transport that keeps what is written; the test plays the controller."""

    name = "wire"

    def __init__(self) -> None:
        self.written: list[bytes] = []

    def open(self, receiver) -> None:
        pass

    def write(self, data: bytes) -> None:
        self.written.append(data)

    def close(self) -> None:
        pass


def test_the_link_keeps_the_first_refused_setpoint_until_taken() -> None:
    """An ERR answering a posted set-point: counted, and the first kept (op, code, text,
    its frame) until taken; later ones are only counted; other requests' ERRs are not
    set-point refusals. No clock: the replies are fed to the link by hand."""
    link = Link(_Wire(), name="m0")
    link.open()
    codec = LineCodec()
    rx = iter(range(100))

    def answer(ack: int, kind: Kind, *fields: str) -> None:
        link.notify(codec.encode_reply(next(rx), kind, ack, fields))

    lsp = [link.post(Op.LSP, 0.1, 0.0, 0.0, 0.0) for _ in range(3)]
    status = link.post(Op.STATUS)
    assert link.take_refusal() is None
    fb = Feedback(1.0, None, np.array([0.1, 0.0]), np.zeros(2), DriveState.MOVING, Fault.NONE, 0, 0)
    answer(lsp[0], Kind.FB, *feedback_fields(fb))
    answer(lsp[1], Kind.ERR, "JUMP", "x 0.05 m from 0.1 > 0.02")
    answer(lsp[2], Kind.ERR, "LIMIT", "y 5 m")
    answer(status, Kind.ERR, "STATE", "FAULT")
    assert link.stats.setpoint_errors == 2
    first = link.take_refusal()
    assert first is not None
    assert (first.controller, first.op, first.code, first.seq) == ("m0", "LSP", "JUMP", lsp[1])
    assert first.detail == "x 0.05 m from 0.1 > 0.02"
    assert link.take_refusal() is None  # taken; the second was only counted
    sp = link.post(Op.SP, 1000, 0.1, 0.0, 0.0, 0.0)
    answer(sp, Kind.ERR, "ORDER", "1000 not after 2000")
    again = link.take_refusal()
    assert again is not None and (again.op, again.code, again.seq) == ("SP", "ORDER", sp)
