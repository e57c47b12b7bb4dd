"""Which SYNC a TPDO answers: by its receive timestamp, not by when the host read it.

``CanopenBus.cycle_of`` against SYNC send times written here (an injected frame clock),
and ``IpQueue.ahead``, the records a drive will hold once it took the SYNCs already
sent, against a FIFO simulated here record by record. The execution through drives that
answer late is ``test_canopen_execution.test_drives_answering_late_are_tracked_as_if_on_time``.
"""

from __future__ import annotations

import collections
import math

import pytest

from hw_adapter.addresses import parse_controller_url
from hw_adapter.canopen.bus import SYNC_STAMPS, CanopenBus
from hw_adapter.canopen.config import CanopenAddress
from hw_adapter.canopen.ipqueue import IpQueue, Record
from tests.support.canopen import fresh_channel

PERIOD = 0.004
T0 = 1.8e9  # s since the epoch, as python-can stamps frames


class _Idle:
    """A cycle participant with nothing to send."""

    def before_sync(self, cycle: int) -> None:
        pass

    def after_sync(self, cycle: int, now: float) -> None:
        pass

    def resume(self, lost: float) -> None:
        pass


@pytest.fixture
def bus():
    address = parse_controller_url(f"canopen://virtual/{fresh_channel()}?nodes=1,2,3&rate_hz=250")
    assert isinstance(address, CanopenAddress)
    sends = iter(T0 + k * PERIOD for k in range(10_000))  # SYNC k + 1 goes out at T0 + k PERIOD
    b = CanopenBus(address, thread=False, frame_clock=lambda: next(sends))
    idle = _Idle()
    b.acquire(idle)
    yield b
    b.release(idle)


def test_a_frame_answers_the_last_sync_sent_before_it(bus):
    for _ in range(5):
        bus.cycle()
    assert bus.cycles == 5
    # SYNC k went out at T0 + (k - 1) PERIOD; an answer comes some time after its SYNC.
    for k in range(1, 6):
        for after in (1e-6, 0.5 * PERIOD, PERIOD - 1e-6):
            assert bus.cycle_of(T0 + (k - 1) * PERIOD + after) == k
    assert bus.cycle_of(T0 + 100.0) == 5  # after the last SYNC: the last


@pytest.mark.parametrize(
    "timestamp",
    [None, math.nan, 0.0, 12.5, T0 - 1.0],
    ids=["none", "nan", "zero", "since-boot", "before-every-sync"],
)
def test_a_timestamp_on_another_clock_counts_the_frame_by_arrival(bus, timestamp):
    for _ in range(3):
        bus.cycle()
    assert bus.cycle_of(timestamp) == 3


def test_only_the_last_sync_stamps_are_kept(bus):
    for _ in range(SYNC_STAMPS + 10):
        bus.cycle()
    newest = bus.cycles
    oldest_kept = newest - SYNC_STAMPS + 1
    at = T0 + (oldest_kept - 1) * PERIOD + 1e-6
    assert bus.cycle_of(at) == oldest_kept
    assert bus.cycle_of(at - PERIOD) == newest  # older than every stamp kept: by arrival


def _fifo_run(lag: int, depth: int = 12, cycles: int = 200) -> list[int]:
    """A drive whose reports come ``lag`` SYNCs late, fed by ``IpQueue.ahead``: its FIFO.

    The host hands records over before each SYNC up to ``depth`` by ``ahead``; the drive
    takes one per SYNC from the start (reporting its fill before taking, as 0x60C4:02
    in a TPDO does), and the host sees the report of SYNC ``k`` at SYNC ``k + lag``.
    Returns the drive's fill at each SYNC.
    """
    q = IpQueue()
    for j in range(cycles + depth + 10):
        q.push(Record(j, j, 0))
    q.start_cycle = 1
    fifo = 0
    reports: collections.deque[tuple[int, int]] = collections.deque()
    waiting, waiting_cycle = None, 0
    fills = []
    for k in range(1, cycles + 1):
        while reports and reports[0][0] <= k - 1 - lag:  # what the host has read by now
            waiting_cycle, waiting = reports.popleft()
        room = depth - q.ahead(waiting, waiting_cycle, k - 1)
        fifo += len(q.take(max(0, min(4, room))))
        q.note_cycle(k)
        reports.append((k, fifo))
        fills.append(fifo)
        fifo = max(0, fifo - 1)  # SYNC k takes one
    return fills


@pytest.mark.parametrize("lag", [0, 1, 6, 11])
def test_the_records_handed_over_keep_the_depth_whatever_the_reports_lag(lag):
    """By ``in_drive`` (no SYNC since the report counted) the fill would sink by the lag,
    and a lag of the depth or more runs the buffer dry."""
    fills = _fifo_run(lag)
    steady = fills[20:]
    assert min(steady) >= 11 and max(steady) <= 12, (lag, min(steady), max(steady))


def test_ahead_is_in_drive_before_the_start_and_never_below_zero():
    q = IpQueue()
    for j in range(5):
        q.push(Record(j, 0, 0))
    q.take(5)
    assert q.ahead(None, 0, 10) == q.in_drive(None, 0) == 5  # nothing is taken before RUN
    q.start_cycle = 3
    q.note_cycle(3)
    assert q.ahead(5, 3, 3) == 5
    assert q.ahead(5, 3, 5) == 3  # SYNCs 4 and 5 take one each
    assert q.ahead(5, 3, 50) == 0
