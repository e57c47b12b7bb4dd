"""A simulated CiA 402 drive: one :class:`canopen.LocalNode` with one or two axes.

Its object dictionary is the shipped EDS (``data/cia402_two_axis.eds``); the
host reaches it by SDO (canopen's SDO server), by its RPDOs, SYNC and NMT,
and hears it by its TPDOs, heartbeat and EMCY messages. python-canopen's
local node stores objects and answers SDO; the drive logic is here:

* NMT: boot-up on power-on and on reset; PDOs only in OPERATIONAL; no SDO
  answer in STOPPED; the heartbeat period 0x1017; the host's heartbeat
  watched per 0x1016.
* SDO as CiA 301 has it (:meth:`SimulatedDrive._check_pdo_parameter`): besides
  canopen's server's aborts (read-only 0x06010002, no object 0x06020000, no
  sub-index 0x06090011 - arrays too -, wrong length 0x06070010), a PDO's
  mapping only while the PDO is not valid and its sub 0 is 0 (0x06010000),
  entries that name a mappable object of their length (0x06040041), at most
  64 bits (0x06040042), a PDO made valid only with a mapping and without a new
  id (0x06090030); a mode (0x6060), interpolation sub-mode (0x60C0, linear 0
  only) or quick-stop option (0x605A) the drive lacks, 0x06090030.
* The CiA 402 state machine of :mod:`hw_adapter.canopen.cia402` per axis, on
  the controlword (0x6040, axis B 0x6840); quick stop per 0x605A (2: ramp at
  0x6085, then SWITCH ON DISABLED; 6: the ramp, then QUICK STOP ACTIVE,
  holding, until enable operation - transition 16, only with these options)
  and the fault reaction (the same ramp, then FAULT). Enable operation in
  READY TO SWITCH ON is "switch on + enable operation" (transitions 3 and 4,
  as the standard's command table has it). Statusword bit 13 is the
  following error in CSP and IP, in homing the homing error only.
* Cyclic synchronous position (mode 8): the target received before a SYNC
  is latched at that SYNC (with the velocity offset 0x60B1 as slope, or the
  backward difference of the targets) and the force offset 0x60B2 with it,
  held over the period; interpolated position (mode 7): each SYNC takes the
  next record of a FIFO filled by 0x60C1:01 and interpolates linearly to it,
  and the force offset latched at that SYNC (the record's) linearly from the
  previous one (as the line-protocol simulator does: held in LIVE, linear
  between set-points in BUFFERED). The offset is per mille of the rated force
  0x6076 and is added to the position loop's output; homing (mode 6): a
  move to the home switch at 0x6099:01, after which the position reads the home offset 0x607C there.
* Per SYNC, at the SYNC's own time (:meth:`SimulatedDrive.sync_time`: when it
  was sent, however late the drive's thread handles it, as a real drive's
  cycle starts when the SYNC arrives): the plant is brought up to that time,
  its position (0x6064), the following error (0x60F4) and the IP buffer fill
  (0x60C4:02) are sampled as at that time and the synchronous TPDOs sent,
  stamped with it (a real drive answers within its cycle; see
  :mod:`~hw_adapter.canopen.sim.drives`); the cycle's target or record is
  taken, its interpolation starting then. The statusword TPDO goes out on
  change.
* Monitoring: SYNC loss (none for 3 x 0x1006, or for the set-point
  deadline when longer: the host's jitter budget), the set-point RPDO's deadline (its
  event timer 0x1400:05, armed by the first RPDO after enabling), the host's
  heartbeat, the following-error window (0x6065 for 0x6066 ms), the software
  position limits 0x607D. Each is a fault with its EMCY code.
* Units: position units per metre are the feed constant 0x6092 (feed per
  revolution, one revolution being one metre of travel).

Fault injection (what a test does to a bus or a drive): :meth:`drop_sync`,
:meth:`mute_heartbeat`, :meth:`drop_host_heartbeat`, :meth:`drop_rpdo`,
:meth:`drop_tpdo`, :meth:`inject_fault` (any EMCY code), :attr:`refuse_enable`
(and, for all the drives of a bus, :meth:`SimulatedDrives.answer_late
<hw_adapter.canopen.sim.drives.SimulatedDrives.answer_late>`).

The simulator shares a process with the host: when that process stalls (a
garbage collection, a loaded machine) neither side runs. A real drive would
not stall with it, so the simulated one does not hold the silence against
the host: the time its clock thread could not run does not count in its
watchdogs (:meth:`resume`); a host that really stops is still caught.

Threads: SYNC, PDOs, SDO and NMT arrive on the network's notifier thread;
:meth:`watch` runs on the owner's clock thread (or is called by a test). One
lock guards the state.
"""

from __future__ import annotations

import logging
import math
import struct
import threading
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import can
import canopen
from canopen.nmt import NmtSlave
from canopen.objectdictionary import ODVariable
from canopen.pdo import PdoMap
from canopen.sdo import SdoAbortedError, SdoServer

from hw_adapter.canopen.cia402 import (
    AUTOMATIC,
    Command,
    State402,
    Statusword,
    decode_command,
    next_state,
)
from hw_adapter.canopen.emcy import (
    EMCY_FOLLOWING,
    EMCY_HEARTBEAT,
    EMCY_RPDO_TIMEOUT,
    EMCY_SYNC,
)
from hw_adapter.canopen.objects import (
    ABORT_NO_SUBINDEX,
    AXIS_OFFSET,
    EDS_PATH,
    Comm,
    Obj,
    OpMode,
)
from hw_adapter.canopen.sim.axes import MotorAxes

__all__ = ["SimulatedDrive"]

log = logging.getLogger(__name__)

ABORT_VALUE_RANGE = 0x06090030
"""SDO abort: invalid value for the parameter (CiA 301)."""
ABORT_UNSUPPORTED_ACCESS = 0x06010000
"""SDO abort: unsupported access to an object (a PDO's mapping while the PDO is valid)."""
ABORT_NOT_MAPPABLE = 0x06040041
ABORT_PDO_LENGTH = 0x06040042
NMT_OPERATIONAL = 5
PDO_NOT_VALID = 0x80000000
"""Bit 31 of a PDO's COB-ID 0x1400:01 / 0x1800:01: the PDO does not exist."""
PDO_MAX_BITS = 64
QUICK_STOP_OPTIONS = frozenset({2, 6})
"""Quick-stop option codes 0x605A the simulated drive has: the quick-stop ramp 0x6085,
then SWITCH ON DISABLED (2) or staying in QUICK STOP ACTIVE (6)."""
EMCY_LIMIT = 0x8612
EMCY_UNDERFLOW = 0xFF01
_LIVE = frozenset(
    {
        Obj.POSITION_ACTUAL,
        Obj.VELOCITY_ACTUAL,
        Obj.FOLLOWING_ERROR_ACTUAL,
        Obj.IP_DATA_CONFIGURATION,
    }
)
"""Objects the drive computes when they are read."""
_ERROR_REGISTER_BITS = {0x2: 0x02, 0x3: 0x04, 0x4: 0x08, 0x8: 0x10}
"""EMCY code class (top nibble) to its error register 0x1001 bit."""


def _int(value: object) -> int:
    """An integer object's decoded value."""
    if isinstance(value, bool | int | float):
        return int(value)
    raise TypeError(f"not an integer object: {value!r}")


def _maps(pdo: Any) -> Any:
    """The maps of a PDO set (python-canopen types them optional)."""
    assert pdo.map is not None
    return pdo.map


class _ClockedHeartbeat(NmtSlave):
    """NMT slave whose heartbeat the drive sends from :meth:`SimulatedDrive.watch`, on its clock.

    python-canopen's own producer is a wall-clock periodic task: on a clock a
    test moves, its beats would come at the wrong virtual times.
    """

    def __init__(self, node_id: int, local_node: canopen.LocalNode) -> None:
        super().__init__(node_id, local_node)
        self.period = 0.0
        self.last_beat = -math.inf

    def start_heartbeat(self, heartbeat_time_ms: int) -> None:
        self._heartbeat_time_ms = heartbeat_time_ms
        self.period = heartbeat_time_ms * 1e-3
        self.last_beat = -math.inf  # the first beat at the next watch

    def stop_heartbeat(self) -> None:
        self.period = 0.0

    def update_heartbeat(self) -> None:
        """Nothing to update: each beat reads the state when it is sent."""

    def beat(self, now: float) -> None:
        """Send the heartbeat if one is due at ``now`` (s, the drive's clock)."""
        if self.period > 0 and now - self.last_beat >= self.period:
            self.last_beat = now
            self.network.send_message(0x700 + self.id, bytes([self._state]))


class _DriveSdoServer(SdoServer):
    """canopen's SDO server, silent in NMT STOPPED (CiA 301: only NMT and the heartbeat there).

    It replaces the node's own server on the network; the node's PDO maps keep
    reading their parameters through the first one (the same object store).
    """

    def on_request(self, can_id: int, data: bytearray, timestamp: float) -> None:
        if self._node.nmt.state == "STOPPED":
            return
        super().on_request(can_id, data, timestamp)


class _DriveNode(canopen.LocalNode):
    """A local node that tells its drive after each object is stored."""

    def __init__(
        self,
        node_id: int,
        od: Any,
        after_write: Callable[[int, int], None],
        clocked_heartbeat: bool = False,
    ) -> None:
        super().__init__(node_id, od)
        self.sdo = _DriveSdoServer(0x600 + node_id, 0x580 + node_id, self)
        self._after_write = after_write
        if clocked_heartbeat:
            self._write_callbacks.remove(self.nmt.on_write)
            self.nmt = _ClockedHeartbeat(node_id, self)
            self.add_write_callback(self.nmt.on_write)

    def _find_object(self, index: int, subindex: int) -> ODVariable:
        # canopen makes up any sub-index 1-255 of an array; a drive has those it declares.
        obj = self.object_dictionary[index] if index in self.object_dictionary else None
        if obj is not None and not isinstance(obj, ODVariable) and subindex not in obj.subindices:
            raise SdoAbortedError(ABORT_NO_SUBINDEX)
        return super()._find_object(index, subindex)

    def set_data(
        self, index: int, subindex: int, data: bytes, check_writable: bool = False
    ) -> None:
        super().set_data(index, subindex, data, check_writable)
        self._after_write(index, subindex)


@dataclass
class _Ramp:
    """A constant-deceleration stop of one axis from ``p0``, ``v0`` at ``t0``."""

    p0: float
    v0: float
    decel: float
    t0: float

    def at(self, t: float) -> tuple[float, float, bool]:
        """Position, velocity, and whether the axis stands still."""
        tau = max(0.0, t - self.t0)
        stop = abs(self.v0) / self.decel if self.decel > 0 else 0.0
        s = math.copysign(1.0, self.v0)
        if tau < stop:
            return (
                self.p0 + self.v0 * tau - s * self.decel * tau * tau / 2,
                self.v0 - s * self.decel * tau,
                False,
            )
        return self.p0 + self.v0 * stop / 2, 0.0, True


@dataclass
class _Axis:
    """State of one axis of the drive."""

    slot: int
    motor_axis: int
    state: State402 = State402.NOT_READY_TO_SWITCH_ON
    controlword: int = 0
    mode: int = 0
    zero: float = 0.0
    """Plant position that reads 0 position units, m (moves when homed)."""
    latched: float | None = None
    """CSP target latched at the last SYNC, m."""
    received: int | None = None
    """CSP target received since the last SYNC, position units."""
    ramp: _Ramp | None = None
    homing: _Ramp | None = None
    homing_target: float = 0.0
    homing_attained: bool = False
    ip_active: bool = False
    ip_access: bool = False
    fifo: deque[int] = field(default_factory=deque)
    ip_last: float | None = None
    ip_force: float = 0.0
    """Force offset latched with the last record taken, N."""
    over_since: float | None = None
    fault_code: int = 0
    statusword: int = 0
    rpdo_armed: bool = False

    def index(self, obj: Obj) -> int:
        return int(obj) + self.slot * AXIS_OFFSET


class SimulatedDrive:
    """A simulated CiA 402 drive on one node.

    Parameters
    ----------
    node_id : int
    motors : sequence of (MotorAxes, int)
        For each axis slot used (A, then B), the motor's axes and the
        component (0 x, 1 y) it drives.
    home : sequence of float
        Position of each axis's home switch along its component, m (the
        vendor tool stores it as the home offset 0x607C).
    clock : callable
        s (the plant's clock).
    advance : callable, optional
        ``advance(behind)`` brings the plant up to its clock less ``behind`` s
        (:meth:`Plant.advance`); called before every command and reading (with
        0, or at a SYNC handled late with how late).
    eds : str, optional
        The object dictionary (the shipped generic EDS by default).
    name : str, optional
    clocked_heartbeat : bool
        Send the heartbeat from :meth:`watch` on ``clock`` instead of python-canopen's
        wall-clock timer (for a clock a test moves).
    frame_clock : callable or None
        The clock of the frames' timestamps (python-can's, ``time.time``): a
        SYNC is taken at its own time, as sent, however late it is handled
        (:meth:`sync_time`). None: at the time it is handled (a test's clock,
        which frames are not stamped on).

    Attributes
    ----------
    sync_timeout_periods : float
        SYNC loss is declared after this many communication cycle periods.
    homing_time : float
        Shortest homing, s.
    refuse_enable : bool
        Fault injection: "switch on" is not obeyed (no DC-link voltage).
    history : list of (float, str)
        State changes and faults, for tests.
    """

    sync_timeout_periods = 3.0
    homing_time = 0.02

    def __init__(
        self,
        node_id: int,
        motors: list[tuple[MotorAxes, int]],
        home: list[float],
        clock: Callable[[], float],
        advance: Callable[[float], None] = lambda behind: None,
        eds: str | None = None,
        name: str = "",
        clocked_heartbeat: bool = False,
        frame_clock: Callable[[], float] | None = None,
    ) -> None:
        self.id = node_id
        self._advance_by = advance
        self._frame_clock = frame_clock
        self.name = name or f"drive{node_id}"
        self._clock = clock
        self.lock = threading.RLock()
        self.node = _DriveNode(node_id, eds or EDS_PATH, self._after_write, clocked_heartbeat)
        self.node.add_write_callback(self._on_write)
        self.node.add_read_callback(self._live)
        self.motors = [m for m, _ in motors]
        self.axes = [_Axis(slot, comp) for slot, (_, comp) in enumerate(motors)]
        self._home = [float(h) for h in home]
        self.refuse_enable = False
        self.history: list[tuple[float, str]] = []
        self.network: canopen.Network | None = None
        self._rpdo_callbacks = False
        self._sync_count = 0
        self._last_sync: float | None = None
        """When the last SYNC was handled, s."""
        self._last_sync_at: float | None = None
        """The last SYNC's own time (:meth:`sync_time`), s."""
        self._sampled_at: float | None = None
        """While the TPDOs of a SYNC are sent: its time; the live objects are sampled then."""
        self._last_rpdo: dict[int, float] = {}
        self._host_hb: float | None = None
        self._host_hb_id = 0
        self._tpdo_count: dict[int, int] = {}
        self._last_status_sent = -math.inf
        self._status_pending = False
        self._drop_sync_until = -math.inf
        self._drop_rpdo_until = -math.inf
        self._drop_tpdo_until = -math.inf
        self._persistent: set[int] = set()
        self._emcy_active: set[int] = set()
        self._muted = False
        self._host_hb_lost = False
        self._values: dict[tuple[int, int], Any] = {}
        self._batch = False
        self._drop_host_hb_until = -math.inf
        self.sync_received = 0
        self.rpdo_received = 0

    def _advance(self, behind: float = 0.0) -> None:
        self._advance_by(behind)

    # Wiring -------------------------------------------------------------------

    def attach(self, network: canopen.Network) -> None:
        """Put the node on ``network`` (not yet powered); again after :meth:`detach`."""
        self.network = network
        network[self.id] = self.node
        network.subscribe(0x80, self._on_sync)
        network.subscribe(0, self._on_nmt)
        if not self._rpdo_callbacks:  # the maps outlive a network: one callback each
            for m in _maps(self.node.rpdo).values():
                m.add_callback(self._on_rpdo)
            self._rpdo_callbacks = True

    def detach(self) -> None:
        """Take the node off its network (the bus closes), so that it can boot on another."""
        network, self.network = self.network, None
        if network is None:
            return
        network.unsubscribe(0x80, self._on_sync)
        network.unsubscribe(0, self._on_nmt)
        if self._host_hb_id:
            network.unsubscribe(0x700 + self._host_hb_id, self._on_host_heartbeat)
            self._host_hb_id = 0
        del network[self.id]

    def power_on(self) -> None:
        """Boot: defaults from the EDS, axes to SWITCH ON DISABLED, boot-up message."""
        with self.lock:
            now = self._clock()
            for ax in self.axes:
                motor = self.motors[ax.slot]
                ax.zero = motor.measured(ax.motor_axis)[0]
                self._store(
                    ax.index(Obj.HOME_OFFSET), 0, self._to_counts_abs(ax, self._home[ax.slot])
                )
                self._set_state(ax, State402.SWITCH_ON_DISABLED, "power on", now)
            self._boot()

    def _boot(self) -> None:
        nmt = self.node.nmt
        nmt.send_command(0x81)  # INITIALISING: the boot-up message
        nmt.send_command(0x80)  # PRE-OPERATIONAL: heartbeat per 0x1017

    def _on_nmt(self, can_id: int, data: bytearray, timestamp: float) -> None:
        cmd, target = struct.unpack_from("BB", data)
        if target not in (0, self.id):
            return
        with self.lock:
            if cmd in (0x81, 0x82):  # reset node / reset communication
                comm = [i for i in self.node.data_store if i < 0x2000]
                for i in comm:
                    del self.node.data_store[i]
                self._values.clear()
                self._host_hb = None
                self.node.nmt.stop_heartbeat()
                self._boot()
                self._refresh_pdos()
            elif cmd == 0x01:
                self._refresh_pdos()
                self._send_status(self._clock(), force=True)

    @property
    def operational(self) -> bool:
        """NMT state OPERATIONAL (PDOs flow)."""
        return self.node.nmt.state == "OPERATIONAL"

    # Object access ------------------------------------------------------------

    def _od(self, index: int, subindex: int = 0) -> ODVariable:
        obj = self.node.object_dictionary[index]
        return obj if isinstance(obj, ODVariable) else obj[subindex]

    def value(self, index: int, subindex: int = 0) -> Any:
        """The decoded value of an object (cached until it is written)."""
        key = (index, subindex)
        try:
            return self._values[key]
        except KeyError:
            v = self._od(index, subindex).decode_raw(self.node.get_data(index, subindex))
            self._values[key] = v
            return v

    def _store(self, index: int, subindex: int, value: Any) -> None:
        """Write an object without the write callbacks (the drive's own values)."""
        data = self._od(index, subindex).encode_raw(value)
        self.node.data_store.setdefault(index, {})[subindex] = data
        self._values.pop((index, subindex), None)

    def _scale(self, ax: _Axis) -> float:
        feed = self.value(ax.index(Obj.FEED_CONSTANT), 1)
        revs = self.value(ax.index(Obj.FEED_CONSTANT), 2)
        return feed / revs if revs else float(feed)

    def _to_counts(self, ax: _Axis, metres: float) -> int:
        return round((metres - ax.zero) * self._scale(ax))

    def _to_counts_abs(self, ax: _Axis, metres: float) -> int:
        return round(metres * self._scale(ax))

    def _to_metres(self, ax: _Axis, counts: int) -> float:
        return counts / self._scale(ax) + ax.zero

    # Writes (SDO and RPDO) -----------------------------------------------------

    def _on_write(self, index: int, subindex: int, od: ODVariable, data: bytes) -> None:
        if 0x1400 <= index < 0x1C00:
            with self.lock:
                self._check_pdo_parameter(index, subindex, _int(od.decode_raw(data)))
            return
        with self.lock:
            self._advance()
            now = self._clock()
            for ax in self.axes:
                if index == ax.index(Obj.CONTROLWORD):
                    self._controlword(ax, _int(od.decode_raw(data)), now)
                elif index == ax.index(Obj.MODES_OF_OPERATION):
                    mode = _int(od.decode_raw(data))
                    if mode not in (0, int(OpMode.HOMING), 7, 8):
                        raise SdoAbortedError(ABORT_VALUE_RANGE)
                    ax.mode = mode
                    ax.homing, ax.ip_active = None, False
                    self._store(ax.index(Obj.MODES_DISPLAY), 0, mode)
                elif index == ax.index(Obj.IP_SUBMODE):
                    if _int(od.decode_raw(data)) != 0:  # linear interpolation only
                        raise SdoAbortedError(ABORT_VALUE_RANGE)
                elif index == ax.index(Obj.QUICK_STOP_OPTION):
                    if _int(od.decode_raw(data)) not in QUICK_STOP_OPTIONS:
                        raise SdoAbortedError(ABORT_VALUE_RANGE)
                elif index == ax.index(Obj.TARGET_POSITION):
                    ax.received = _int(od.decode_raw(data))
                elif index == ax.index(Obj.IP_DATA_RECORD) and subindex == 1:
                    if ax.ip_access and ax.mode == OpMode.INTERPOLATED_POSITION:
                        cap = self.value(ax.index(Obj.IP_DATA_CONFIGURATION), 1)
                        if len(ax.fifo) < cap:
                            ax.fifo.append(_int(od.decode_raw(data)))
                elif index == ax.index(Obj.IP_DATA_CONFIGURATION) and subindex == 6:
                    ax.ip_access = od.decode_raw(data) == 1
                    if not ax.ip_access:
                        ax.fifo.clear()
                        ax.ip_last = None

    def _check_pdo_parameter(self, index: int, subindex: int, value: int) -> None:
        """Refuse (SDO abort) a PDO parameter write CiA 301 forbids.

        The procedure (CiA 301 7.5.2.35-38): make the PDO not valid (bit 31 of
        its COB-ID), set its mapping's sub 0 to 0, write the entries, set sub 0
        to their number, make it valid. While the PDO is valid its mapping, its
        CAN id, inhibit time and SYNC start value stay (0x06010000 for the mapping,
        0x06090030 for the others); a mapping entry is written only while sub 0
        is 0; an entry names an object that exists (0x06020000, 0x06090011) and
        may be mapped in that direction with its own length (0x06040041); the
        entries counted by sub 0 fit 64 bits (0x06040042); a PDO is made valid
        only with a mapping (0x06090030); transmission types 241-251 are reserved.
        """
        pdo_map = 0x1600 <= index < 0x1800 or 0x1A00 <= index < 0x1C00
        comm = index - 0x200 if pdo_map else index
        od = self.node.object_dictionary
        if comm not in od or comm + 0x200 not in od:
            return
        valid = not self.value(comm, 1) & PDO_NOT_VALID
        if pdo_map:
            if valid or (subindex > 0 and self.value(index, 0) != 0):
                raise SdoAbortedError(ABORT_UNSUPPORTED_ACCESS)
            if subindex > 0 and value:
                self._check_mapping_entry(value, receive=index < 0x1800)
            elif subindex == 0:
                entries = self.node.object_dictionary[index]
                if value >= len(entries):
                    raise SdoAbortedError(ABORT_PDO_LENGTH)
                words = [self.value(index, i) for i in range(1, value + 1)]
                if not all(words):
                    raise SdoAbortedError(ABORT_NOT_MAPPABLE)
                if sum(w & 0xFF for w in words) > PDO_MAX_BITS:
                    raise SdoAbortedError(ABORT_PDO_LENGTH)
        elif subindex == 1:
            if not value & PDO_NOT_VALID:
                mapped = self.value(comm + 0x200, 0)
                moved = (value ^ self.value(comm, 1)) & 0x1FFFFFFF
                if mapped == 0 or (valid and moved):
                    raise SdoAbortedError(ABORT_VALUE_RANGE)
        elif subindex == 2 and 241 <= value <= 251:
            raise SdoAbortedError(ABORT_VALUE_RANGE)
        elif subindex in (3, 6) and valid:
            raise SdoAbortedError(ABORT_VALUE_RANGE)

    def _check_mapping_entry(self, word: int, receive: bool) -> None:
        """``(index << 16) | (sub << 8) | bits`` names an object an RPDO (TPDO) may carry."""
        index, sub, bits = word >> 16, (word >> 8) & 0xFF, word & 0xFF
        obj = self.node._find_object(index, sub)  # aborts as an SDO access of it would
        allowed = obj.writable if receive else obj.readable
        if not obj.pdo_mappable or not allowed or bits != len(obj):
            raise SdoAbortedError(ABORT_NOT_MAPPABLE)

    def _after_write(self, index: int, subindex: int) -> None:
        with self.lock:
            self._values.pop((index, subindex), None)
            if 0x1400 <= index < 0x1C00 and self.operational:
                self._refresh_pdos()
            elif index == Comm.CONSUMER_HEARTBEAT:
                self._watch_host_heartbeat()
            elif index in (ax.index(Obj.FEED_CONSTANT) for ax in self.axes):
                for ax in self.axes:  # the vendor-stored home offset, in the new units
                    self._store(
                        ax.index(Obj.HOME_OFFSET), 0, self._to_counts_abs(ax, self._home[ax.slot])
                    )

    def _watch_host_heartbeat(self) -> None:
        word = self.value(Comm.CONSUMER_HEARTBEAT, 1)
        host = (word >> 16) & 0x7F
        if self.network is not None and host and host != self._host_hb_id:
            self._host_hb_id = host
            self.network.subscribe(0x700 + host, self._on_host_heartbeat)

    def _on_host_heartbeat(self, can_id: int, data: bytearray, timestamp: float) -> None:
        with self.lock:
            now = self._clock()
            if now < self._drop_host_hb_until:
                return
            if self._host_hb_lost:
                self._host_hb_lost = False
                if not any(ax.state.powered or ax.state is State402.FAULT for ax in self.axes):
                    self._emcy_active.discard(EMCY_HEARTBEAT)
                    self._send_emcy(0)  # the error is gone
            self._host_hb = now

    def _refresh_pdos(self) -> None:
        self.node.rpdo.read()
        self.node.tpdo.read()

    def _on_rpdo(self, pdo: PdoMap) -> None:
        now = self._clock()
        if not self.operational or now < self._drop_rpdo_until:
            return
        number = pdo.com_record.od.index - int(Comm.RPDO_COMM) + 1
        with self.lock:
            self.rpdo_received += 1
            self._last_rpdo[number] = now
            self._batch = True  # one statusword TPDO for what the whole RPDO changed
            try:
                for var in pdo.map:
                    self.node.set_data(var.index, var.subindex, var.get_data())
            finally:
                self._batch = False
            if self._status_pending:
                self._status_pending = False
                self._send_status(now)
            if number == 1:
                for ax in self.axes:
                    if ax.state is State402.OPERATION_ENABLED:
                        ax.rpdo_armed = True

    # The state machine -------------------------------------------------------

    def _set_state(self, ax: _Axis, state: State402, why: str, now: float) -> None:
        if state is not ax.state:
            self.history.append((now, f"axis {'AB'[ax.slot]} {state.label} {why}".strip()))
            ax.state = state
        self._update_statusword(ax, now)

    def _update_statusword(self, ax: _Axis, now: float) -> None:
        sw = ax.state.bits | Statusword.REMOTE
        if ax.state not in (State402.NOT_READY_TO_SWITCH_ON, State402.SWITCH_ON_DISABLED):
            if not self.refuse_enable:
                sw |= Statusword.VOLTAGE_ENABLED
        if ax.state is State402.OPERATION_ENABLED:
            if ax.mode == OpMode.HOMING and ax.homing_attained:
                sw |= Statusword.MODE_12 | Statusword.TARGET_REACHED
            elif ax.mode == OpMode.INTERPOLATED_POSITION and ax.ip_active:
                sw |= Statusword.MODE_12
            elif ax.mode == OpMode.CYCLIC_SYNCHRONOUS_POSITION:
                sw |= Statusword.MODE_12
        if ax.state is State402.QUICK_STOP_ACTIVE and ax.ramp is None:
            sw |= Statusword.TARGET_REACHED  # options 5-8: the quick stop is done
        if ax.over_since is not None and ax.mode != OpMode.HOMING:
            sw |= Statusword.MODE_13  # in homing, bit 13 is the homing error
        word = int(sw)
        if word != ax.statusword:
            ax.statusword = word
            self._store(ax.index(Obj.STATUSWORD), 0, word)
            self._send_status(now)

    def _controlword(self, ax: _Axis, word: int, now: float) -> None:
        previous, ax.controlword = ax.controlword, word
        cmd = decode_command(word, previous)
        st = ax.state
        if st is State402.FAULT_REACTION_ACTIVE:
            return
        if cmd is Command.FAULT_RESET and st is State402.FAULT:
            if self._persistent:
                self.history.append((now, f"axis {'AB'[ax.slot]} fault persists"))
                return
            ax.fault_code = 0
            self._store(ax.index(Obj.ERROR_CODE), 0, 0)
            if all(a.state is not State402.FAULT or a is ax for a in self.axes):
                self._emcy_active.clear()
                self._store(Comm.ERROR_REGISTER, 0, 0)
                self._send_emcy(0)
        new = next_state(st, cmd)
        if st is State402.QUICK_STOP_ACTIVE and new is State402.OPERATION_ENABLED:
            if not self._quick_stop_stays(ax):
                new = st  # transition 16 only with quick-stop options 5-8
        if st is State402.READY_TO_SWITCH_ON and cmd is Command.ENABLE_OPERATION:
            new = State402.OPERATION_ENABLED  # "switch on + enable operation": 3 then 4
        if st is State402.READY_TO_SWITCH_ON and new is not st and self.refuse_enable:
            if cmd in (Command.SWITCH_ON, Command.ENABLE_OPERATION):
                new = st  # no DC-link voltage: switching on is not possible
        if new is State402.OPERATION_ENABLED and st is not State402.OPERATION_ENABLED:
            self._enable(ax, now)
        elif st.powered and not new.powered:
            self.motors[ax.slot].hold(ax.motor_axis)
            ax.ramp = ax.homing = None
            ax.ip_active = False
        elif new is State402.QUICK_STOP_ACTIVE and st is not State402.QUICK_STOP_ACTIVE:
            self._begin_ramp(ax, now)
        self._mode_bits(ax, previous, word, new, now)
        self._set_state(ax, new, cmd.name if cmd else "", now)

    def _quick_stop_stays(self, ax: _Axis) -> bool:
        """The quick-stop option 0x605A keeps the axis in QUICK STOP ACTIVE (5-8)."""
        return 5 <= self.value(ax.index(Obj.QUICK_STOP_OPTION)) <= 8

    def _enable(self, ax: _Axis, now: float) -> None:
        """OPERATION ENABLED: hold where the axis is; the CSP target becomes the actual."""
        motors = self.motors[ax.slot]
        p, _ = motors.measured(ax.motor_axis)
        motors.command(ax.motor_axis, p, 0.0)
        ax.latched = p
        ax.received = None
        ax.ramp = ax.homing = None
        ax.rpdo_armed = False
        ax.over_since = None
        ax.ip_active = False
        ax.ip_last = None
        ax.ip_force = 0.0
        if self._last_sync is None or now - self._last_sync > self._sync_timeout():
            self._last_sync = now  # the SYNC watchdog starts now

    def _mode_bits(self, ax: _Axis, previous: int, word: int, state: State402, now: float) -> None:
        rising = bool(word & 0x10) and not previous & 0x10
        if state is not State402.OPERATION_ENABLED:
            return
        if ax.mode == OpMode.HOMING and rising:
            self._begin_homing(ax, now)
        elif ax.mode == OpMode.INTERPOLATED_POSITION:
            active = bool(word & 0x10)
            if active and not ax.ip_active:
                ax.ip_last = self.motors[ax.slot].reference(ax.motor_axis)[0]
                ax.ip_force = 0.0
            ax.ip_active = active

    def _begin_ramp(self, ax: _Axis, now: float) -> None:
        p, v = self.motors[ax.slot].reference(ax.motor_axis)
        decel = self.value(ax.index(Obj.QUICK_STOP_DECELERATION)) / self._scale(ax)
        ax.ramp = _Ramp(p, v, max(decel, 1e-6), now)
        ax.homing = None
        ax.ip_active = False

    def _begin_homing(self, ax: _Axis, now: float) -> None:
        method = self.value(ax.index(Obj.HOMING_METHOD))
        p, _ = self.motors[ax.slot].measured(ax.motor_axis)
        ax.homing_attained = False
        if method in (35, 37):  # the current position is the home position
            ax.homing_target = p
            ax.homing = _Ramp(p, 0.0, 1.0, now)
        else:  # a move to the home switch
            ax.homing_target = self._home[ax.slot]
            speed = max(1, self.value(ax.index(Obj.HOMING_SPEEDS), 1)) / self._scale(ax)
            ax.homing = _Ramp(p, math.copysign(speed, ax.homing_target - p), 0.0, now)

    # Faults --------------------------------------------------------------------

    def _fault(self, code: int, now: float, axes: list[_Axis] | None = None) -> None:
        """Fault ``code`` on ``axes`` (all by default): EMCY, then the fault reaction."""
        targets = self.axes if axes is None else axes
        if code not in self._emcy_active:  # the EMCY first: the host learns why before it sees
            self._emcy_active.add(code)  # the statusword change
            register = 0x01 | _ERROR_REGISTER_BITS.get(code >> 12, 0x20 if code < 0xFF00 else 0x80)
            self._store(Comm.ERROR_REGISTER, 0, register)
            self._send_emcy(code, register)
        for ax in targets:
            if ax.state in (State402.FAULT, State402.FAULT_REACTION_ACTIVE):
                continue
            ax.fault_code = code
            self._store(ax.index(Obj.ERROR_CODE), 0, code)
            if ax.state.powered:
                self._begin_ramp(ax, now)
                self._set_state(ax, State402.FAULT_REACTION_ACTIVE, f"EMCY 0x{code:04X}", now)
            else:
                self._set_state(ax, State402.FAULT, f"EMCY 0x{code:04X}", now)

    def _send_emcy(self, code: int, register: int = 0) -> None:
        if self.network is None:
            return
        self.history.append((self._clock(), f"EMCY 0x{code:04X}"))
        try:
            self.node.emcy.send(code, register)
        except Exception as exc:  # the bus is gone: nobody hears it
            log.debug("%s: EMCY not sent: %s", self.name, exc)

    # Cycle ---------------------------------------------------------------------

    def _sync_period(self) -> float:
        return self.value(Comm.COMM_CYCLE_PERIOD) * 1e-6

    def _sync_timeout(self) -> float:
        """SYNC loss: none for 3 periods, or for the set-point deadline if that is longer."""
        period = self._sync_period()
        if period <= 0:
            return math.inf
        return max(self.sync_timeout_periods * period, self._rpdo_deadline())

    def sync_time(self, now: float, timestamp: float) -> float:
        """When a SYNC handled at ``now`` was sent, on the drive's clock, s.

        A real drive's cycle starts when the SYNC arrives, within microseconds
        of its sending. A simulated drive is a thread of a process that may be
        loaded, and handles a SYNC up to tens of milliseconds late (SYNCs queued
        on the bus, then taken one after the other). Taken at its handling, the
        drive's reference would stand still while the SYNC waited and then jump
        through the records that came in the meantime. So the cycle is run at the
        SYNC's own time: ``now`` less how long ago the frame was sent
        (``frame_clock() - timestamp``, the bus's timestamp), never before the
        previous SYNC's. Without a frame clock, a timestamp of another time
        base, or one more than a second old: ``now``.
        """
        at = now
        if self._frame_clock is not None and timestamp and math.isfinite(timestamp):
            late = self._frame_clock() - timestamp
            if 0.0 < late < 1.0:
                at = now - late
        if self._last_sync_at is not None:
            at = max(at, self._last_sync_at)
        return at

    def _on_sync(self, can_id: int, data: bytearray, timestamp: float) -> None:
        with self.lock:
            now = self._clock()
            if now < self._drop_sync_until:
                return
            at = self.sync_time(now, timestamp)
            self.sync_received += 1
            self._last_sync = now
            self._last_sync_at = at
            self._sync_count += 1
            # The plant up to the SYNC's time: the commands in force until then
            # are those of the previous cycle, and the TPDOs sample it then.
            # Ramps, homing and the following-error watch go by the handling, as
            # the drive's monitoring does (homing done as at the SYNC's time was
            # reported before the twin had settled: 1 of 8 homings 0.1 mm off).
            self._advance(now - at)
            self._step(now)
            if self.operational and now >= self._drop_tpdo_until:
                self._sampled_at = at  # the TPDOs sample the plant as at the SYNC
                try:
                    self._send_sync_tpdos(timestamp)
                finally:
                    self._sampled_at = None
            for ax in self.axes:
                self._latch(ax, at)

    def _latch(self, ax: _Axis, now: float) -> None:
        if ax.state is not State402.OPERATION_ENABLED:
            return
        motors = self.motors[ax.slot]
        if ax.mode == OpMode.CYCLIC_SYNCHRONOUS_POSITION and ax.received is not None:
            if not self._within_limits(ax, ax.received, now):
                return
            p = self._to_metres(ax, ax.received)
            period = self._sync_period() or 1e-3
            offset = self.value(ax.index(Obj.VELOCITY_OFFSET))
            if offset:
                v = offset / self._scale(ax)
            else:
                v = (p - ax.latched) / period if ax.latched is not None else 0.0
            ax.latched = p
            motors.command(ax.motor_axis, p, v, self._force_offset(ax), at=now)
        elif ax.mode == OpMode.INTERPOLATED_POSITION and ax.ip_active:
            if not ax.fifo:
                return  # nothing queued: hold (the host counts the underrun)
            counts = ax.fifo.popleft()
            if not self._within_limits(ax, counts, now):
                return
            p = self._to_metres(ax, counts)
            if ax.ip_last is not None:
                start = ax.ip_last
            else:
                start = motors.reference(ax.motor_axis, now)[0]
            period = self._sync_period() or 1e-3
            force = self._force_offset(ax)
            slope = (force - ax.ip_force) / period
            motors.command(ax.motor_axis, start, (p - start) / period, ax.ip_force, slope, now)
            ax.ip_last, ax.ip_force = p, force

    def _force_offset(self, ax: _Axis) -> float:
        """The force offset 0x60B2 now, N (per mille of the rated force 0x6076)."""
        offset = self.value(ax.index(Obj.TORQUE_OFFSET))
        return offset * self.value(ax.index(Obj.RATED_TORQUE)) * 1e-6 if offset else 0.0

    def _within_limits(self, ax: _Axis, counts: int, now: float) -> bool:
        lo = self.value(ax.index(Obj.SOFTWARE_POSITION_LIMIT), 1)
        hi = self.value(ax.index(Obj.SOFTWARE_POSITION_LIMIT), 2)
        if lo <= counts <= hi:
            return True
        self._fault(EMCY_LIMIT, now, [ax])
        return False

    def _step(self, now: float) -> None:
        """Advance ramps, homing and the following-error watch to ``now``."""
        for ax in self.axes:
            motors = self.motors[ax.slot]
            if ax.ramp is not None:
                p, v, done = ax.ramp.at(now)
                motors.command(ax.motor_axis, p, v)
                if done:
                    ax.ramp = None
                    nxt = AUTOMATIC.get(ax.state)
                    stays = ax.state is State402.QUICK_STOP_ACTIVE and self._quick_stop_stays(ax)
                    if stays:  # options 5-8: powered, holding, until the host commands
                        self._update_statusword(ax, now)
                    elif nxt is not None and ax.state in (
                        State402.QUICK_STOP_ACTIVE,
                        State402.FAULT_REACTION_ACTIVE,
                    ):
                        motors.hold(ax.motor_axis)
                        self._set_state(ax, nxt, "stopped", now)
            elif ax.homing is not None:
                h = ax.homing
                dist = ax.homing_target - h.p0
                reached = abs(h.v0) * (now - h.t0) >= abs(dist)
                p = ax.homing_target if reached else h.p0 + h.v0 * (now - h.t0)
                motors.command(ax.motor_axis, p, 0.0 if reached else h.v0)
                if reached and now - h.t0 >= self.homing_time:
                    ax.homing = None
                    offset = self.value(ax.index(Obj.HOME_OFFSET))
                    ax.zero = ax.homing_target - offset / self._scale(ax)
                    ax.homing_attained = True
                    ax.latched = ax.homing_target
                    self.history.append((now, f"axis {'AB'[ax.slot]} homed"))
                    self._update_statusword(ax, now)
            if ax.state is State402.OPERATION_ENABLED and ax.ramp is None:
                self._check_following(ax, now)

    def _check_following(self, ax: _Axis, now: float) -> None:
        motors = self.motors[ax.slot]
        ref, _ = motors.reference(ax.motor_axis, now)
        meas, _ = motors.measured(ax.motor_axis, now)
        window = self.value(ax.index(Obj.FOLLOWING_ERROR_WINDOW)) / self._scale(ax)
        if abs(ref - meas) <= window:
            if ax.over_since is not None:
                ax.over_since = None
                self._update_statusword(ax, now)
            return
        if ax.over_since is None:
            ax.over_since = now
            self._update_statusword(ax, now)
        elif now - ax.over_since >= self.value(ax.index(Obj.FOLLOWING_ERROR_TIMEOUT)) * 1e-3:
            self._fault(EMCY_FOLLOWING, now, [ax])

    def _live(self, index: int, subindex: int, od: ODVariable) -> int | None:
        """Read callback: the measured objects, sampled when read (SDO or TPDO)."""
        for ax in self.axes:
            off = index - ax.slot * AXIS_OFFSET
            if off not in _LIVE:
                continue
            motors, at = self.motors[ax.slot], self._sampled_at
            if off == Obj.POSITION_ACTUAL:
                return self._to_counts(ax, motors.measured(ax.motor_axis, at)[0])
            if off == Obj.VELOCITY_ACTUAL:
                return round(motors.measured(ax.motor_axis, at)[1] * self._scale(ax))
            if off == Obj.FOLLOWING_ERROR_ACTUAL:
                ref = motors.reference(ax.motor_axis, at)[0]
                return round((ref - motors.measured(ax.motor_axis, at)[0]) * self._scale(ax))
            if off == Obj.IP_DATA_CONFIGURATION and subindex == 2:
                return len(ax.fifo)
        return None

    def _send_sync_tpdos(self, stamp: float) -> None:
        """The synchronous TPDOs, stamped ``stamp``: the time of the SYNC they answer."""
        for number, tp in _maps(self.node.tpdo).items():
            if not tp.enabled or tp.trans_type is None or not 1 <= tp.trans_type <= 240:
                continue
            n = self._tpdo_count.get(number, 0) + 1
            self._tpdo_count[number] = n
            if n % tp.trans_type == 0:
                self._transmit(tp, stamp)

    def _transmit(self, tp: PdoMap, stamp: float = 0.0) -> None:
        """Send ``tp`` with its objects now; timestamp ``stamp`` (0: when sent)."""
        for var in tp.map:
            var.set_data(self.node.get_data(var.index, var.subindex))
        network = self.network
        try:
            if network is None or network.bus is None or tp.cob_id is None:
                raise RuntimeError("not on a bus, or no COB-ID")
            msg = can.Message(
                arbitration_id=tp.cob_id, data=bytes(tp.data), is_extended_id=False, timestamp=stamp
            )
            with network.send_lock:
                network.bus.send(msg)
        except Exception as exc:  # the bus is gone
            log.debug("%s: TPDO not sent: %s", self.name, exc)

    def _send_status(self, now: float, force: bool = False) -> None:
        """The statusword TPDO (TPDO2) on a change, within its inhibit time."""
        tp = _maps(self.node.tpdo).get(2)
        if tp is None or not tp.enabled or not self.operational or now < self._drop_tpdo_until:
            self._status_pending = self.operational
            return
        if self._batch:
            self._status_pending = True
            return
        inhibit = (tp.inhibit_time or 0) * 1e-4
        wait = self._last_status_sent + inhibit - now
        if not force and wait > 0:
            if not self._status_pending:  # sent when the inhibit time is over
                timer = threading.Timer(wait, self._send_pending)
                timer.daemon = True
                timer.start()
            self._status_pending = True
            return
        self._status_pending = False
        self._last_status_sent = now
        self._transmit(tp)

    def _send_pending(self) -> None:
        with self.lock:
            if self._status_pending:
                self._status_pending = False
                self._send_status(self._clock(), force=True)

    # The drive's own clock ----------------------------------------------------

    def watch(self) -> None:
        """Monitoring between SYNCs (SYNC loss, deadlines, heartbeat) and free-running steps."""
        with self.lock:
            self._advance()
            now = self._clock()
            cyclic = [
                ax
                for ax in self.axes
                if ax.state is State402.OPERATION_ENABLED
                and ax.mode in (OpMode.INTERPOLATED_POSITION, OpMode.CYCLIC_SYNCHRONOUS_POSITION)
            ]
            if (
                cyclic
                and self._last_sync is not None
                and now - self._last_sync > self._sync_timeout()
            ):
                self._fault(EMCY_SYNC, now)
            deadline = self._rpdo_deadline()
            late = [
                ax
                for ax in cyclic
                if ax.mode == OpMode.CYCLIC_SYNCHRONOUS_POSITION and ax.rpdo_armed
            ]
            if deadline > 0 and late and now - self._last_rpdo.get(1, now) > deadline:
                self._fault(EMCY_RPDO_TIMEOUT, now, late)
            if isinstance(self.node.nmt, _ClockedHeartbeat) and not self._muted:
                self.node.nmt.beat(now)
            hb_ms = self.value(Comm.CONSUMER_HEARTBEAT, 1) & 0xFFFF
            if (
                hb_ms
                and self.operational
                and self._host_hb is not None
                and not self._host_hb_lost
                and now - self._host_hb > hb_ms * 1e-3
            ):
                # The host is gone: a powered axis stops (fault reaction); an idle
                # drive reports it and clears it when the heartbeat returns.
                self._host_hb_lost = True
                powered = [ax for ax in self.axes if ax.state.powered]
                if powered:
                    self._fault(EMCY_HEARTBEAT, now, powered)
                elif EMCY_HEARTBEAT not in self._emcy_active:
                    self._emcy_active.add(EMCY_HEARTBEAT)
                    self._send_emcy(EMCY_HEARTBEAT, 0x11)
            period = self._sync_period() or 1e-3
            if self._last_sync is None or now - self._last_sync > 1.5 * period:
                self._advance()
                self._step(now)
            tp = _maps(self.node.tpdo).get(2)
            if tp is not None and tp.enabled and self.operational:
                timer = (tp.event_timer or 0) * 1e-3
                if self._status_pending or (timer and now - self._last_status_sent >= timer):
                    self._send_status(now, force=not self._status_pending)

    def _rpdo_deadline(self) -> float:
        return self.value(Comm.RPDO_COMM, 5) * 1e-3

    # Fault injection -----------------------------------------------------------

    def resume(self, lost: float) -> None:
        """The process stalled for ``lost`` s (the clock thread could not run).

        That time does not count in the watchdogs' ages: what arrived last (SYNC,
        the set-point RPDO, the host's heartbeat) is taken as ``lost`` s younger.
        """
        with self.lock:
            now = self._clock()
            if self._last_sync is not None:
                self._last_sync = min(now, self._last_sync + lost)
            if self._host_hb is not None:
                self._host_hb = min(now, self._host_hb + lost)
            for k, at in self._last_rpdo.items():
                self._last_rpdo[k] = min(now, at + lost)

    def drop_host_heartbeat(self, seconds: float) -> None:
        """Ignore the host's heartbeat for ``seconds`` (as if the host had gone)."""
        with self.lock:
            self._drop_host_hb_until = self._clock() + seconds

    def drop_sync(self, seconds: float) -> None:
        """Ignore SYNC frames for ``seconds`` (as if they were lost on the bus)."""
        with self.lock:
            self._drop_sync_until = self._clock() + seconds

    def drop_rpdo(self, seconds: float) -> None:
        """Ignore received RPDOs for ``seconds``."""
        with self.lock:
            self._drop_rpdo_until = self._clock() + seconds

    def drop_tpdo(self, seconds: float) -> None:
        """Send no TPDO for ``seconds``."""
        with self.lock:
            self._drop_tpdo_until = self._clock() + seconds

    def mute_heartbeat(self, muted: bool = True) -> None:
        """Stop (or restart) sending the heartbeat."""
        with self.lock:
            self._muted = muted
            if muted:
                self.node.nmt.stop_heartbeat()
            else:
                self.node.nmt.start_heartbeat(self.value(Comm.PRODUCER_HEARTBEAT))

    def inject_fault(self, code: int, slot: int | None = None, persistent: bool = False) -> None:
        """A fault the drive detects itself (EMCY ``code``; ``persistent``: a reset is refused)."""
        with self.lock:
            self._advance()
            if persistent:
                self._persistent.add(code)
            axes = None if slot is None else [self.axes[slot]]
            self._fault(code, self._clock(), axes)

    def clear_cause(self, code: int) -> None:
        """The cause of a persistent fault is gone (a reset may now clear it)."""
        with self.lock:
            self._persistent.discard(code)

    # Inspection -----------------------------------------------------------------

    def state(self, slot: int = 0) -> State402:
        """The state of axis ``slot``."""
        return self.axes[slot].state

    def fifo_length(self, slot: int = 0) -> int:
        """Interpolation records queued on axis ``slot``."""
        return len(self.axes[slot].fifo)
