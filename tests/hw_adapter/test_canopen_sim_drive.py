"""The simulated CiA 402 drive refuses what a real drive refuses (CiA 301, CiA 402).

A host of the test's own (python-canopen's ``RemoteNode`` with the shipped EDS,
and the adapter's ``DriveNode`` where its naming of an abort matters) talks SDO
and NMT to one simulated drive on a fresh virtual channel and sends what a
host might wrongly send. The expected answers are the standards' (abort codes
of CiA 301 7.2.4.3.17, the PDO procedure of CiA 301 7.5.2.35-38, the state
machine of CiA 402 / IEC 61800-7-201), not the simulator's output. The drive's
clock is a :class:`VirtualClock` the test moves; nothing is asserted on
wall-clock time (an SDO answer is waited for, up to a generous bound).
"""

from __future__ import annotations

import struct
from collections.abc import Iterator
from dataclasses import dataclass

import can
import canopen
import numpy as np
import pytest
from canopen.sdo import SdoAbortedError, SdoCommunicationError

from hw_adapter.addresses import CanopenAddress, parse_controller_url
from hw_adapter.canopen.cia402 import State402, Statusword
from hw_adapter.canopen.node import CanStats, DriveNode
from hw_adapter.canopen.objects import EDS_PATH, OpMode
from hw_adapter.canopen.sim.drive import SimulatedDrive
from hw_adapter.canopen.sim.drives import SimulatedDrives
from hw_adapter.errors import CommandRejectedError
from tests.support.canopen import FrameLog, fresh_channel, wait_for
from tests.support.virtual import VirtualClock

NODE = 1
ANSWER_TIMEOUT = 10.0
"""Longest wait for an SDO answer, s (the drive answers on its bus's thread: a bound
on the test on a loaded machine, not a time of the simulated world)."""
# CiA 301 SDO abort codes.
READ_ONLY = 0x06010002
UNSUPPORTED_ACCESS = 0x06010000
NO_OBJECT = 0x06020000
NO_SUBINDEX = 0x06090011
NOT_MAPPABLE = 0x06040041
PDO_LENGTH = 0x06040042
LENGTH_MISMATCH = 0x06070010
INVALID_VALUE = 0x06090030
# Controlwords (CiA 402).
SHUTDOWN, SWITCH_ON, ENABLE_OPERATION, QUICK_STOP = 0x06, 0x07, 0x0F, 0x0B


@dataclass
class Bench:
    """One simulated drive, a host node on the same channel, the drive's clock."""

    drive: SimulatedDrive
    drives: SimulatedDrives
    remote: canopen.RemoteNode
    host: canopen.Network
    clock: VirtualClock
    channel: str

    def _var(self, index: int, subindex: int):
        obj = self.remote.sdo[index]
        return obj if not hasattr(obj, "__getitem__") else obj[subindex]

    def write(self, index: int, subindex: int, value: int) -> None:
        self._var(index, subindex).raw = value

    def read(self, index: int, subindex: int = 0) -> int:
        return self._var(index, subindex).raw

    def abort_of(self, index: int, subindex: int, value: int | bytes) -> int:
        """The abort code the drive answers writing ``value`` with (0: accepted).

        Bytes are downloaded as they are (objects the host's EDS does not have).
        """
        try:
            if isinstance(value, bytes):
                self.remote.sdo.download(index, subindex, value)
            else:
                self.write(index, subindex, value)
        except SdoAbortedError as exc:
            return exc.code
        return 0

    def state(self) -> State402:
        return State402.decode(self.read(0x6041))

    def later(self, seconds: float = 0.01) -> None:
        """Move the drive's clock on and let it run its monitoring (ramps, watchdogs)."""
        self.clock.t += seconds
        self.drives.watch()


@pytest.fixture
def bench() -> Iterator[Bench]:
    channel = fresh_channel()
    address = parse_controller_url(f"canopen://virtual/{channel}?nodes=1,2,3&simulate=1")
    assert isinstance(address, CanopenAddress)
    clock = VirtualClock()
    start = np.array([[0.1, 0.1], [0.2, 0.2], [0.3, 0.3]])
    drives = SimulatedDrives(address, start, clock=clock, thread=False, clocked_heartbeat=True)
    drives.start()
    host = canopen.Network(can.Bus(interface="virtual", channel=channel))
    remote = canopen.RemoteNode(NODE, EDS_PATH)
    remote.sdo.RESPONSE_TIMEOUT = ANSWER_TIMEOUT
    host.add_node(remote)
    host.connect()
    try:
        yield Bench(drives.drives[NODE], drives, remote, host, clock, channel)
    finally:
        host.disconnect()
        assert drives.network is not None
        drives.network.disconnect()


# SDO: what canopen's SDO server already refuses, as a drive does -----------------------


def test_sdo_refuses_read_only_missing_and_mis_sized_objects(bench):
    assert bench.abort_of(0x6041, 0, 0x0027) == READ_ONLY  # statusword
    assert bench.abort_of(0x6064, 0, 0) == READ_ONLY  # position actual
    assert bench.abort_of(0x2345, 0, struct.pack("<I", 1)) == NO_OBJECT
    assert bench.abort_of(0x6092, 9, struct.pack("<I", 1)) == NO_SUBINDEX  # an array of 2
    assert bench.abort_of(0x1600, 9, struct.pack("<I", 0x607A0020)) == NO_SUBINDEX  # of 8
    assert bench.abort_of(0x607A, 0, struct.pack("<h", 5)) == LENGTH_MISMATCH  # INT32


def test_sdo_refuses_a_mode_the_drive_does_not_have(bench):
    supported = bench.read(0x6502)
    for mode in (1, 3, 9, -1):  # profile position, profile velocity, CSV, vendor
        assert not supported & (1 << (mode - 1) if mode > 0 else 0)
        assert bench.abort_of(0x6060, 0, mode) == INVALID_VALUE
    assert bench.read(0x6061) == 0  # the display did not move
    assert bench.abort_of(0x6060, 0, int(OpMode.CYCLIC_SYNCHRONOUS_POSITION)) == 0
    assert bench.read(0x6061) == int(OpMode.CYCLIC_SYNCHRONOUS_POSITION)


def test_the_host_names_the_abort(bench):
    node = DriveNode(NODE, bench.remote, "test", (), CanStats())
    with pytest.raises(CommandRejectedError) as exc:
        node.write(0x6041, 0, 0)
    assert exc.value.code == "0x06010002"
    assert "read only" in str(exc.value)
    with pytest.raises(CommandRejectedError) as exc:
        node.write(0x1600, 0, 9)  # more mapped objects than 0x1600 has entries
    assert exc.value.code == "0x06040042"
    assert "PDO length exceeded" in str(exc.value)


# SDO: the PDO procedure of CiA 301 ------------------------------------------------------


def map_rpdo1(bench: Bench, entries: list[int]) -> None:
    """Map RPDO1 the standard's way: not valid, sub 0 = 0, entries, sub 0 = n, valid."""
    bench.write(0x1400, 1, 0x80000200 + NODE)
    bench.write(0x1600, 0, 0)
    for i, word in enumerate(entries, start=1):
        bench.write(0x1600, i, word)
    bench.write(0x1600, 0, len(entries))
    bench.write(0x1400, 1, 0x200 + NODE)


def test_the_standard_procedure_maps_a_pdo(bench):
    map_rpdo1(bench, [0x607A0020, 0x687A0020])
    assert [bench.drive.value(0x1600, i) for i in range(3)] == [2, 0x607A0020, 0x687A0020]
    assert bench.drive.value(0x1400, 1) == 0x200 + NODE
    # And python-canopen's own PdoMap.save (the host's way) follows it too.
    pdo = bench.remote.rpdo[1]
    pdo.read()
    pdo.clear()
    pdo.add_variable(0x6040, 0, 16)
    pdo.add_variable(0x6840, 0, 16)
    pdo.enabled = True
    pdo.save()
    assert [bench.drive.value(0x1600, i) for i in range(3)] == [2, 0x60400010, 0x68400010]


def test_the_mapping_of_a_valid_pdo_is_refused(bench):
    map_rpdo1(bench, [0x607A0020])
    assert bench.abort_of(0x1600, 0, 0) == UNSUPPORTED_ACCESS
    assert bench.abort_of(0x1600, 1, 0x60400010) == UNSUPPORTED_ACCESS
    assert bench.abort_of(0x1600, 2, 0x60400010) == UNSUPPORTED_ACCESS
    assert [bench.drive.value(0x1600, i) for i in range(2)] == [1, 0x607A0020]


def test_an_entry_is_written_only_while_sub_0_is_0(bench):
    map_rpdo1(bench, [0x607A0020])
    bench.write(0x1400, 1, 0x80000200 + NODE)  # not valid, but sub 0 still 1
    assert bench.abort_of(0x1600, 1, 0x60400010) == UNSUPPORTED_ACCESS
    assert bench.drive.value(0x1600, 1) == 0x607A0020


def test_a_mapping_entry_names_a_mappable_object(bench):
    bench.write(0x1600, 0, 0)
    assert bench.abort_of(0x1600, 1, 0x23450020) == NO_OBJECT
    assert bench.abort_of(0x1600, 1, 0x60920920) == NO_SUBINDEX  # 0x6092 has subs 0-2
    assert bench.abort_of(0x1600, 1, 0x60410010) == NOT_MAPPABLE  # statusword: read only
    assert bench.abort_of(0x1600, 1, 0x605A0010) == NOT_MAPPABLE  # EDS: PDOMapping=0
    assert bench.abort_of(0x1600, 1, 0x607A0010) == NOT_MAPPABLE  # INT32 as 16 bits
    assert bench.abort_of(0x1A00, 1, 0x60640020) == 0  # position actual in a TPDO: fine
    assert bench.abort_of(0x1600, 1, 0x607A0020) == 0


def test_the_mapped_objects_fit_8_bytes(bench):
    bench.write(0x1600, 0, 0)
    for i in (1, 2, 3):
        bench.write(0x1600, i, 0x607A0020)
    assert bench.abort_of(0x1600, 0, 3) == PDO_LENGTH
    assert bench.abort_of(0x1600, 0, 9) == PDO_LENGTH  # more entries than the array has
    assert bench.abort_of(0x1600, 0, 2) == 0


def test_a_pdo_is_made_valid_only_with_a_mapping_and_keeps_its_id(bench):
    bench.write(0x1600, 0, 0)
    assert bench.abort_of(0x1400, 1, 0x200 + NODE) == INVALID_VALUE  # nothing mapped
    map_rpdo1(bench, [0x607A0020])
    assert bench.abort_of(0x1400, 1, 0x300 + NODE) == INVALID_VALUE  # a new id while valid
    assert bench.abort_of(0x1800, 3, 10) == 0  # the TPDO is not valid: its inhibit time may
    bench.write(0x1A00, 0, 0)
    bench.write(0x1A00, 1, 0x60640020)
    bench.write(0x1A00, 0, 1)
    bench.write(0x1800, 1, 0x180 + NODE)
    assert bench.abort_of(0x1800, 3, 20) == INVALID_VALUE  # not while it is valid
    assert bench.abort_of(0x1800, 5, 100) == 0  # the event timer may change
    assert bench.abort_of(0x1400, 2, 245) == INVALID_VALUE  # reserved transmission type
    bench.write(0x1400, 1, 0x80000300 + NODE)  # not valid: a new id is fine
    bench.write(0x1400, 1, 0x300 + NODE)


# NMT -------------------------------------------------------------------------------------


def test_a_stopped_node_answers_no_sdo(bench):
    frames = FrameLog(bench.channel)
    try:
        bench.remote.nmt.send_command(0x02)  # stop remote node
        wait_for(lambda: bench.drive.node.nmt.state == "STOPPED", ANSWER_TIMEOUT, "STOPPED")
        bench.remote.sdo.RESPONSE_TIMEOUT = 0.5
        with pytest.raises(SdoCommunicationError):
            bench.read(0x1000)
        bench.remote.nmt.send_command(0x80)  # enter pre-operational: SDO again
        bench.remote.sdo.RESPONSE_TIMEOUT = ANSWER_TIMEOUT
        assert bench.read(0x1000) & 0xFFFF == 402
        # One answer on the bus, to the second request: the first had none, late or not.
        wait_for(lambda: frames.of(0x580 + NODE), ANSWER_TIMEOUT, "the SDO answer logged")
        requests = [f for f in frames.of(0x600 + NODE) if f[0] != 0x80]  # less the host's abort
        assert len(requests) == 2
        assert len(frames.of(0x580 + NODE)) == 1
    finally:
        frames.close()


# The CiA 402 state machine --------------------------------------------------------------


def enable(bench: Bench) -> None:
    for word in (SHUTDOWN, SWITCH_ON, ENABLE_OPERATION):
        bench.write(0x6040, 0, word)
    assert bench.state() is State402.OPERATION_ENABLED


def test_quick_stop_option_2_does_not_return_to_operation(bench):
    """0x605A = 2: ramp, then SWITCH ON DISABLED; transition 16 needs options 5-8."""
    assert bench.read(0x605A) == 2
    enable(bench)
    bench.write(0x6040, 0, QUICK_STOP)
    assert bench.state() is State402.QUICK_STOP_ACTIVE
    bench.write(0x6040, 0, ENABLE_OPERATION)  # while the ramp runs
    assert bench.state() is State402.QUICK_STOP_ACTIVE
    bench.later()
    assert bench.state() is State402.SWITCH_ON_DISABLED


def test_quick_stop_option_6_stays_and_may_return(bench):
    bench.write(0x605A, 0, 6)
    enable(bench)
    bench.write(0x6040, 0, QUICK_STOP)
    bench.later()
    word = bench.read(0x6041)
    assert State402.decode(word) is State402.QUICK_STOP_ACTIVE
    assert word & Statusword.TARGET_REACHED  # the quick stop is done, the axis held
    bench.write(0x6040, 0, SHUTDOWN)  # no transition from QUICK STOP ACTIVE
    assert bench.state() is State402.QUICK_STOP_ACTIVE
    bench.write(0x6040, 0, ENABLE_OPERATION)  # transition 16
    assert bench.state() is State402.OPERATION_ENABLED


def test_a_quick_stop_option_the_drive_lacks_is_refused(bench):
    for option in (-1, 0, 1, 3, 4, 5, 7, 8, 9):
        assert bench.abort_of(0x605A, 0, option) == INVALID_VALUE, option
    assert bench.read(0x605A) == 2


def test_fault_reset_needs_the_rising_edge_of_bit_7(bench):
    enable(bench)
    bench.drive.inject_fault(0x2310, slot=0)
    bench.later()
    assert bench.state() is State402.FAULT
    bench.write(0x6040, 0, 0x80)  # the edge: FAULT -> SWITCH ON DISABLED
    assert bench.state() is State402.SWITCH_ON_DISABLED
    bench.drive.inject_fault(0x2310, slot=0)
    assert bench.state() is State402.FAULT
    bench.write(0x6040, 0, 0x80)  # bit 7 still set: no edge, no reset
    assert bench.state() is State402.FAULT
    bench.write(0x6040, 0, 0x00)
    bench.write(0x6040, 0, 0x80)
    assert bench.state() is State402.SWITCH_ON_DISABLED


def test_an_undefined_command_leaves_the_state(bench):
    bench.write(0x6040, 0, SWITCH_ON)  # from SWITCH ON DISABLED: not defined
    assert bench.state() is State402.SWITCH_ON_DISABLED
    bench.write(0x6040, 0, ENABLE_OPERATION)
    assert bench.state() is State402.SWITCH_ON_DISABLED
    bench.write(0x6040, 0, 0x0002)  # quick stop in SWITCH ON DISABLED: nothing
    assert bench.state() is State402.SWITCH_ON_DISABLED
    bench.write(0x6040, 0, SHUTDOWN)
    bench.write(0x6040, 0, SHUTDOWN | 0x80)  # a fault reset edge outside FAULT: nothing
    assert bench.state() is State402.READY_TO_SWITCH_ON


def test_enable_operation_from_ready_to_switch_on_is_switch_on_and_enable(bench):
    """CiA 402's command table: "switch on + enable operation" (0x0F) gives transitions 3 + 4."""
    bench.write(0x6040, 0, SHUTDOWN)
    assert bench.state() is State402.READY_TO_SWITCH_ON
    bench.write(0x6040, 0, ENABLE_OPERATION)
    assert bench.state() is State402.OPERATION_ENABLED
    bench.write(0x6040, 0, SHUTDOWN)  # transition 8
    bench.drive.refuse_enable = True  # no DC-link voltage: neither 3 nor 3 + 4
    bench.write(0x6040, 0, ENABLE_OPERATION)
    assert bench.state() is State402.READY_TO_SWITCH_ON


def test_an_interpolation_sub_mode_the_drive_lacks_is_refused(bench):
    for submode in (-1, -2, 1):  # variable-time linear, PVT (Copley, Kollmorgen), reserved
        assert bench.abort_of(0x60C0, 0, submode) == INVALID_VALUE
    assert bench.abort_of(0x60C0, 0, 0) == 0  # linear interpolation, constant period


def test_bit_13_in_homing_is_the_homing_error_not_the_following_error(bench):
    """A lagging axis sets bit 13 (following error) in CSP, not in homing (homing error)."""
    axes = bench.drive.motors[0]
    true_measured = axes.measured

    def lagging(axis: int, at: float | None = None) -> tuple[float, float]:
        p, v = true_measured(axis, at)
        return p - 0.001, v  # 1 mm behind: beyond the window

    bench.write(0x6065, 0, 1000)  # 0.1 mm at 1e7 units/m
    bench.write(0x6066, 0, 60000)  # and a long timeout: no fault in this test
    for mode, bit13 in ((OpMode.HOMING, False), (OpMode.CYCLIC_SYNCHRONOUS_POSITION, True)):
        bench.write(0x6060, 0, int(mode))
        enable(bench)
        axes.measured = lagging
        bench.later()
        axes.measured = true_measured
        word = bench.read(0x6041)
        assert State402.decode(word) is State402.OPERATION_ENABLED
        assert bool(word & Statusword.MODE_13) is bit13, mode.name
        bench.write(0x6040, 0, 0x00)  # disable voltage
