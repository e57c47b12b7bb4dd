"""A set-point's reply that comes after its reply timeout still counts (no clock).

A controller taking in a long fill, or a slow serial line, answers set-points
long after they were posted. The link counts such a set-point ``unanswered``
when its timeout passes, but its reply, when it comes, is still associated
with it: an ``ERR`` is a refusal the real-time loop takes, never a discarded
"late" frame.
"""

from __future__ import annotations

import numpy as np

from hw_adapter.link import Link
from hw_adapter.protocol import DriveState, Fault, Feedback, Kind, LineCodec, Op, feedback_fields
from hw_adapter.transport import Receiver, Transport


class _Wire(Transport):
    """A transport whose replies the test writes: no thread, no clock."""

    name = "wire"

    def __init__(self) -> None:
        self.receiver: Receiver | None = None
        self.sent: list[bytes] = []

    def open(self, receiver: Receiver) -> None:
        self.receiver = receiver

    def write(self, data: bytes) -> None:
        self.sent.append(data)

    def close(self) -> None:
        self.receiver = None


def _overdue_link(count: int) -> tuple[Link, _Wire, list[int]]:
    """A link with ``count`` set-points posted, every one already past its timeout."""
    wire = _Wire()
    link = Link(wire, name="m0")
    link.setpoint_reply_timeout = 0.0  # each post expires every set-point before it
    link.open()
    seqs = [link.post(Op.LSP, 0.001 * k, 0.0, 0.0, 0.1 * k) for k in range(count)]
    link.post(Op.STATUS)  # one more post: the expiry runs again
    return link, wire, seqs


def _reply(link: Link, seq: int, kind: Kind, ack: int, *fields: str) -> None:
    link.notify(LineCodec().encode_reply(seq, kind, ack, fields))


def test_a_refusal_that_comes_after_the_timeout_is_still_taken() -> None:
    link, _, seqs = _overdue_link(3)
    assert link.stats.unanswered == 3
    _reply(link, 1, Kind.ERR, seqs[1], "RANGE", "x_beyond_travel")
    refusal = link.take_refusal()
    assert refusal is not None, "a late ERR answering a set-point was discarded"
    assert (refusal.seq, refusal.code, refusal.op) == (seqs[1], "RANGE", "LSP")
    assert link.stats.setpoint_errors == 1
    assert link.stats.late == 1  # it is still counted as late


def test_a_reply_to_no_request_at_all_is_still_late_and_refuses_nothing() -> None:
    link, _, seqs = _overdue_link(1)
    _reply(link, 1, Kind.ERR, (seqs[-1] + 1000) % 65536, "RANGE", "x")
    assert link.take_refusal() is None
    assert link.stats.late == 1 and link.stats.setpoint_errors == 0


def test_feedback_that_comes_after_the_timeout_is_still_the_newest_feedback() -> None:
    link, _, seqs = _overdue_link(2)
    assert link.latest() is None
    fb = Feedback(0.5, None, np.array([0.01, -0.02]), np.zeros(2), DriveState.MOVING,
                  Fault.NONE, 0, 0)  # fmt: skip
    _reply(link, 1, Kind.FB, seqs[0], *feedback_fields(fb))
    latest = link.latest()
    assert latest is not None
    np.testing.assert_allclose(latest[0].position, [0.01, -0.02])
    assert link.stats.late == 1 and link.stats.mismatched == 0
