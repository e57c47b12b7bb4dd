"""A SYNC the simulated drive handles late is run at its own time, as a real drive runs it.

A real drive starts its cycle when the SYNC arrives. The simulated drive is a
thread of a process that may be loaded: SYNCs wait in the bus's queue and are
then taken one after the other. Here a host of the test's own sends SYNCs
stamped with their due times (the bus keeps a frame's timestamp) and lets the
drive handle some of them late, two of them together; the drive's frame clock
and its clock are the test's :class:`VirtualClock`.

The drive interpolates (mode 7) records that lie on one straight line at
0.5 m/s, so the reference a drive on time gives is that line at every instant:
the position of the motor in the loopback plant (the reference itself) is
checked against it whenever no SYNC is waiting, and the position each SYNC's
TPDO carries against the line at that SYNC's time (a real drive samples its
position at the SYNC), for the SYNCs that came within the plant's reach (see
the test). Run at their handling instead (the drives without a
frame clock), each late cycle started from the previous record at the handling
time, so the reference fell behind by the lateness times the speed (0.75 mm for
1.5 ms), and the late TPDOs carried the position of their handling.
"""

from __future__ import annotations

from collections.abc import Iterator

import can
import canopen
import numpy as np
import pytest

from hw_adapter.addresses import CanopenAddress, parse_controller_url
from hw_adapter.canopen.cia402 import State402
from hw_adapter.canopen.objects import EDS_PATH
from hw_adapter.canopen.sim.drives import SimulatedDrives, hold_horizon
from tests.support.canopen import FrameLog, fresh_channel, wait_for
from tests.support.virtual import VirtualClock

NODE = 1
PERIOD = 0.004
"""SYNC period, s (250 Hz, the default rate of interpolated position)."""
SPEED = 0.5
"""m/s along x: 2 mm per record."""
COUNTS_PER_M = 10_000_000
"""The shipped EDS's feed constant 0x6092 (one revolution, 1e7 units, is one metre)."""
RECORDS = 20
STEP = 0.0005
"""The clock moves in steps of 0.5 ms; the drives' monitoring runs at each."""
LATE = {5: 6 * PERIOD + 0.0005, 6: 6 * PERIOD + 0.0005, 12: 12 * PERIOD + 0.0015}
"""Handling time of the late SYNCs, by number, from the first SYNC's time: SYNCs 5 and 6
together, 4.5 ms and 0.5 ms after their times; SYNC 12 1.5 ms late."""


@pytest.fixture
def bench() -> Iterator[
    tuple[SimulatedDrives, canopen.RemoteNode, can.BusABC, VirtualClock, FrameLog]
]:
    channel = fresh_channel()
    address = parse_controller_url(f"canopen://virtual/{channel}?nodes=1,2,3&simulate=1")
    assert isinstance(address, CanopenAddress)
    clock = VirtualClock()
    start = np.array([[0.1, 0.1], [0.2, 0.2], [0.3, 0.3]])
    drives = SimulatedDrives(
        address, start, clock=clock, thread=False, clocked_heartbeat=True, frame_clock=clock
    )
    drives.start()
    bus = can.Bus(interface="virtual", channel=channel, preserve_timestamps=True)
    host = canopen.Network(bus)
    remote = canopen.RemoteNode(NODE, EDS_PATH)
    remote.sdo.RESPONSE_TIMEOUT = 10.0
    host.add_node(remote)
    host.connect()
    frames = FrameLog(channel)
    try:
        yield drives, remote, bus, clock, frames
    finally:
        frames.close()
        host.disconnect()
        drives.close()


def test_a_late_sync_runs_at_its_own_time(bench):
    drives, remote, bus, clock, frames = bench
    drive = drives.drives[NODE]
    remote.sdo[0x1006].raw = round(PERIOD * 1e6)
    # TPDO1: the position actual 0x6064, on every SYNC (CiA 301's mapping procedure).
    tpdo1 = 0x180 + NODE
    remote.sdo[0x1800][1].raw = 0x80000000 | tpdo1
    remote.sdo[0x1A00][0].raw = 0
    remote.sdo[0x1A00][1].raw = 0x60640020
    remote.sdo[0x1A00][0].raw = 1
    remote.sdo[0x1800][2].raw = 1
    remote.sdo[0x1800][1].raw = tpdo1
    remote.nmt.state = "OPERATIONAL"
    wait_for(lambda: drive.operational, 10.0, "the drive operational")
    remote.sdo[0x6060].raw = 7  # interpolated position
    for word in (0x06, 0x07, 0x0F):
        remote.sdo[0x6040].raw = word
    assert drive.state() is State402.OPERATION_ENABLED
    remote.sdo[0x60C4][6].raw = 1  # the buffer takes records
    x0 = remote.sdo[0x6064].raw
    step = round(SPEED * PERIOD * COUNTS_PER_M)
    for j in range(RECORDS):
        remote.sdo[0x60C1][1].raw = x0 + step * (j + 1)
    remote.sdo[0x6040].raw = 0x1F  # enable + bit 4: interpolation active
    assert drive.fifo_length() == RECORDS

    metres0 = drive.motors[0].reference(0)[0]
    t0 = clock.t + PERIOD  # the first SYNC's time
    due = {k: t0 + k * PERIOD for k in range(RECORDS)}
    handled = {k: t0 + LATE.get(k, k * PERIOD) for k in range(RECORDS)}
    sent = 0
    checked = 0
    deviation = []
    for i in range(round(RECORDS * PERIOD / STEP) + 1):
        clock.t = t0 + i * STEP
        drives.watch()
        while sent < RECORDS and handled[sent] <= clock.t + 1e-12:
            sync = can.Message(arbitration_id=0x80, is_extended_id=False, timestamp=due[sent])
            bus.send(sync)
            sent += 1
            wait_for(lambda n=sent: drive.sync_received >= n, 10.0, f"SYNC {sent} handled")
        if any(due[k] <= clock.t + 1e-12 for k in range(sent, RECORDS)):
            continue  # a SYNC is waiting: the drive has not heard of its cycle yet
        # A drive on time: record j reached at SYNC j's time plus one period.
        along = clock.t - t0
        deviation.append(drive.motors[0].reference(0)[0] - (metres0 + SPEED * along))
        checked += 1
    assert sent == RECORDS and drive.fifo_length() == 0
    assert checked > 140
    # Within the rounding of the records to position units (0.1 um).
    assert np.abs(deviation).max() < 2e-7, np.abs(deviation).max()
    wait_for(lambda: len(frames.of(tpdo1)) >= RECORDS, 10.0, "a TPDO per SYNC")
    sampled = np.array([int.from_bytes(d[:4], "little", signed=True) for d in frames.of(tpdo1)])
    on_time = x0 + step * np.arange(RECORDS)  # SYNC k: record k - 1 reached, k about to start
    # SYNC 5 came 4.5 ms late, beyond the 2 ms the plant's reference runs on past its
    # segment (hold_horizon, 1.5 periods): the plant had stopped at the end of that,
    # and what it would have been at the SYNC is not known to the drive.
    reach = hold_horizon(drives.address) - PERIOD
    kept = [k for k in range(RECORDS) if handled[k] - due[k] <= reach + 1e-12]
    assert len(kept) == RECORDS - 1 and 6 in kept and 12 in kept
    assert np.abs(sampled[kept] - on_time[kept]).max() <= 1, sampled[kept] - on_time[kept]
