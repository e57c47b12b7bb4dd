"""The host's handle on one CANopen node: SDO access, boot, heartbeat, set-up, PDO mapping.

:class:`DriveNode` wraps python-canopen's :class:`canopen.RemoteNode`. Its SDO
calls turn canopen's errors into the adapter's (a timeout is a
:class:`~hw_adapter.errors.ReplyTimeoutError`, an abort a
:class:`~hw_adapter.errors.CommandRejectedError` with the abort code), and
its set-up writes what :mod:`~hw_adapter.canopen.layout` says every node
gets. :class:`AxisView` is what the host knows of one axis, updated from the
node's TPDOs; :class:`CanStats` are the link counters.
"""

from __future__ import annotations

import logging
import threading
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import canopen
from canopen.sdo import SdoAbortedError, SdoCommunicationError

from hw_adapter.canopen.cia402 import State402
from hw_adapter.canopen.layout import CycleMode, PdoSpec
from hw_adapter.canopen.objects import (
    ABORT_NO_OBJECT,
    ABORT_NO_SUBINDEX,
    CIA402_PROFILE,
    AxisRef,
    Comm,
    Obj,
    OpMode,
)
from hw_adapter.errors import CommandRejectedError, ReplyTimeoutError
from hw_adapter.link import LinkStats

__all__ = ["AxisView", "CanStats", "DriveNode"]

log = logging.getLogger(__name__)

_ABSENT = (f"0x{ABORT_NO_OBJECT:08X}", f"0x{ABORT_NO_SUBINDEX:08X}", "NO_OBJECT")
NMT_RESET_COMMUNICATION = 0x82
NMT_START = 0x01


@dataclass
class CanStats(LinkStats):
    """The link counters (:class:`~hw_adapter.link.LinkStats`) of a CANopen controller.

    ``sent``: RPDOs; ``received``: TPDOs; ``gaps``: SYNC cycles whose position
    TPDO never came; ``duplicates``: a second position TPDO in one cycle;
    ``unanswered``: SDO requests without an answer; ``setpoint_errors``:
    set-points that could not be encoded; ``bad_frames``: statuswords that
    encode no state.

    Attributes
    ----------
    replaced : int
        Set-points written over before a cycle sent them (the caller faster than SYNC).
    emcy : int
        EMCY messages received.
    sdo : int
        SDO transfers.
    """

    replaced: int = 0
    emcy: int = 0
    sdo: int = 0


@dataclass
class AxisView:
    """What the host knows of one drive axis.

    Attributes
    ----------
    ref : AxisRef
    component : int
        0: the motor's x, 1: its y.
    statusword : int or None
        Last received (None until one came).
    statusword_at : float
        When it came (the bus clock), s.
    state : State402
    counts : int or None
        Last position actual, position units.
    counts_at : float
        When it came (the bus clock), s.
    counts_cycle : int
        The cycle whose SYNC it answered (:meth:`CanopenBus.cycle_of
        <hw_adapter.canopen.bus.CanopenBus.cycle_of>`).
    velocity : float
        From consecutive positions, m/s.
    following : int
        Last following error 0x60F4, position units.
    ip_waiting, ip_waiting_cycle : int or None, int
        Records waiting in the drive's interpolation buffer, and the cycle whose
        SYNC that report answered.
    controlword, target, velocity_offset, force_offset : int
        The process image: what the next RPDOs carry (drive units).
    force_per_n : float
        0x60B2 units per newton of this axis (0: no force offset mapped).
    """

    ref: AxisRef
    component: int
    statusword: int | None = None
    statusword_at: float = 0.0
    state: State402 = State402.NOT_READY_TO_SWITCH_ON
    counts: int | None = None
    counts_at: float = 0.0
    counts_cycle: int = 0
    velocity: float = 0.0
    following: int = 0
    ip_waiting: int | None = None
    ip_waiting_cycle: int = 0
    controlword: int = 0
    target: int = 0
    velocity_offset: int = 0
    force_offset: int = 0
    force_per_n: float = 0.0

    def image(self, obj: int) -> int:
        """The process-image value of profile object ``obj`` (axis A's index) for this axis."""
        if obj == Obj.TARGET_POSITION:
            return self.target
        if obj == Obj.VELOCITY_OFFSET:
            return self.velocity_offset
        if obj == Obj.TORQUE_OFFSET:
            return self.force_offset
        raise KeyError(f"0x{obj:04X} is not in the set-point process image")

    def forget(self) -> None:
        """Nothing received yet (a new connection)."""
        self.statusword = self.counts = self.ip_waiting = None
        self.state = State402.NOT_READY_TO_SWITCH_ON


@dataclass
class DriveNode:
    """The host's handle on one node.

    Attributes
    ----------
    id : int
    remote : canopen.RemoteNode
    owner : str
        The controller's name, for messages.
    pdos : tuple of PdoSpec
        The node's PDO set.
    stats : CanStats
        Counters shared with the controller.
    axes : list of AxisView
        The controller's axes on this node.
    heartbeat_at : float or None
        When the last heartbeat came (bus clock), s.
    booted : threading.Event
        Set by a boot-up message.
    lost : str
        Why the link to the node is gone (empty while it is there).
    """

    id: int
    remote: canopen.RemoteNode
    owner: str
    pdos: tuple[PdoSpec, ...]
    stats: CanStats
    axes: list[AxisView] = field(default_factory=list)
    heartbeat_at: float | None = None
    nmt_state: int | None = None
    booted: threading.Event = field(default_factory=threading.Event)
    lost: str = ""
    sdo_lock: threading.Lock = field(default_factory=threading.Lock)
    _subscribed: list[tuple[int, Callable[..., None]]] = field(default_factory=list)

    def axes_by_slot(self) -> list[AxisView]:
        """The node's axes in slot order (the order of their objects in the PDOs)."""
        return sorted(self.axes, key=lambda a: a.ref.slot)

    # Network ------------------------------------------------------------------

    def attach(
        self,
        network: canopen.Network,
        on_heartbeat: Callable[[int, bytearray, float], None],
        on_emcy: Callable[[canopen.emcy.EmcyError], None],
    ) -> None:
        """Put the remote node on ``network`` with the owner's heartbeat and EMCY callbacks."""
        network.add_node(self.remote)
        network.subscribe(0x700 + self.id, on_heartbeat)
        self._subscribed.append((0x700 + self.id, on_heartbeat))
        self.remote.emcy.add_callback(on_emcy)

    def detach(self, network: canopen.Network) -> None:
        """Take the node and every callback off ``network``."""
        maps = self.remote.tpdo.map
        assert maps is not None
        for pdo in maps.values():
            self._unsubscribe(network, pdo.cob_id, pdo.on_message)
        for cob, cb in self._subscribed:
            self._unsubscribe(network, cob, cb)
        self._subscribed.clear()
        if self.id in network:
            del network[self.id]

    @staticmethod
    def _unsubscribe(network: canopen.Network, cob: int | None, cb: Callable[..., None]) -> None:
        if cob is not None and cb in network.subscribers.get(cob, []):
            network.unsubscribe(cob, cb)

    def reset_communication(self) -> None:
        """NMT reset communication; :attr:`booted` is set by the boot-up message."""
        self.booted.clear()
        self.remote.nmt.send_command(NMT_RESET_COMMUNICATION)

    def start(self) -> None:
        """NMT start: OPERATIONAL, PDOs flow."""
        self.remote.nmt.send_command(NMT_START)

    # SDO -----------------------------------------------------------------------

    def _var(self, index: int, subindex: int) -> Any:
        obj = self.remote.sdo[index]
        return obj if subindex == 0 and not hasattr(obj, "__getitem__") else obj[subindex]

    def _failed(self, what: str, exc: Exception, timeout: float) -> Exception:
        if isinstance(exc, SdoCommunicationError):
            self.stats.unanswered += 1
            return ReplyTimeoutError(self.owner, what, self.id, timeout)
        if isinstance(exc, SdoAbortedError):
            return CommandRejectedError(
                self.owner, what, f"0x{exc.code:08X}", f"node {self.id}: {exc}"
            )
        return CommandRejectedError(
            self.owner, what, "NO_OBJECT", f"node {self.id}: not in the object dictionary"
        )

    def read(self, index: int, subindex: int = 0) -> Any:
        """An object's value by SDO upload.

        Raises
        ------
        ReplyTimeoutError, CommandRejectedError
        """
        with self.sdo_lock:
            self.stats.sdo += 1
            try:
                return self._var(index, subindex).raw
            except (SdoCommunicationError, SdoAbortedError, KeyError) as exc:
                what = f"SDO read 0x{index:04X}:{subindex:02X}"
                raise self._failed(what, exc, self.remote.sdo.RESPONSE_TIMEOUT) from exc

    def write(self, index: int, subindex: int, value: Any) -> None:
        """An object's value by SDO download.

        Raises
        ------
        ReplyTimeoutError, CommandRejectedError
        """
        with self.sdo_lock:
            self.stats.sdo += 1
            try:
                self._var(index, subindex).raw = value
            except (SdoCommunicationError, SdoAbortedError, KeyError) as exc:
                what = f"SDO write 0x{index:04X}:{subindex:02X} = {value}"
                raise self._failed(what, exc, self.remote.sdo.RESPONSE_TIMEOUT) from exc

    def write_if_present(self, index: int, subindex: int, value: Any) -> bool:
        """Write an object the drive may lack; False when it does."""
        try:
            self.write(index, subindex, value)
        except CommandRejectedError as exc:
            if exc.code in _ABSENT:
                log.info("%s: node %d has no 0x%04X: left to the drive", self.owner, self.id, index)
                return False
            raise
        return True

    # Set-up ----------------------------------------------------------------------

    def check_device(self, slots: tuple[int, ...], mode: OpMode) -> None:
        """A CiA 402 drive with every axis slot, supporting ``mode`` and homing.

        Raises
        ------
        CommandRejectedError
            ``PROFILE``, ``AXIS`` or ``MODE``, naming what is missing.
        """
        device = int(self.read(Comm.DEVICE_TYPE))
        if device & 0xFFFF != CIA402_PROFILE:
            raise CommandRejectedError(
                self.owner,
                "HELLO",
                "PROFILE",
                f"node {self.id} is device type 0x{device:08X}, not a CiA 402 drive",
            )
        for slot in slots:
            ref = AxisRef(self.id, slot)
            try:
                self.read(ref.index(Obj.STATUSWORD))
            except CommandRejectedError:
                raise CommandRejectedError(
                    self.owner,
                    "HELLO",
                    "AXIS",
                    f"{ref.label} does not answer (no 0x{ref.index(Obj.STATUSWORD):04X}); "
                    "for single-axis drives give nodes=N:M",
                ) from None
            supported = int(self.read(ref.index(Obj.SUPPORTED_DRIVE_MODES)))
            for need in (mode, OpMode.HOMING):
                if not supported & need.supported_bit:
                    raise CommandRejectedError(
                        self.owner,
                        "HELLO",
                        "MODE",
                        f"{ref.label} does not support {need.name} (0x6502 = 0x{supported:08X})",
                    )

    def configure_comm(self, period: float, heartbeat_ms: int, host_id: int, misses: float) -> None:
        """SYNC period 0x1006, own heartbeat 0x1017, the host's heartbeat watched (0x1016)."""
        self.write(Comm.COMM_CYCLE_PERIOD, 0, round(period * 1e6))
        self.write(Comm.PRODUCER_HEARTBEAT, 0, heartbeat_ms)
        consumer = round(misses * heartbeat_ms)
        self.write(Comm.CONSUMER_HEARTBEAT, 1, (host_id << 16) | consumer)

    def configure_pdos(
        self, mode: CycleMode, on_tpdo: Callable[[int], Callable[[Any], None]]
    ) -> None:
        """Map the PDOs used in ``mode`` (SDO), invalidate the others, register TPDO callbacks.

        Parameters
        ----------
        mode : CycleMode
        on_tpdo : callable
            ``on_tpdo(number)`` returns the callback of TPDO ``number``.
        """
        used = {(p.direction, p.number) for p in self.pdos if mode in p.modes}
        for direction, maps in (("rx", self.remote.rpdo), ("tx", self.remote.tpdo)):
            for number in range(1, 5):
                if (direction, number) in used:
                    continue
                comm = (Comm.RPDO_COMM if direction == "rx" else Comm.TPDO_COMM) + number - 1
                cob = (0x200 if direction == "rx" else 0x180) + 0x100 * (number - 1) + self.id
                self.write(comm, 1, cob | 0x80000000)  # bit 31: not valid
                maps[number].enabled = False
        for spec in self.pdos:
            if mode not in spec.modes:
                continue
            pdo = (self.remote.rpdo if spec.direction == "rx" else self.remote.tpdo)[spec.number]
            pdo.clear()
            for index, subindex, bits in spec.entries:
                pdo.add_variable(index, subindex, bits)
            pdo.cob_id = spec.cob_id(self.id)
            pdo.trans_type = spec.trans_type
            pdo.enabled = True
            if spec.direction == "tx" and spec.trans_type >= 254:
                pdo.event_timer = spec.event_timer_ms
                pdo.inhibit_time = spec.inhibit_100us
            with self.sdo_lock:
                try:
                    pdo.save()
                except (SdoCommunicationError, SdoAbortedError, KeyError) as exc:
                    timeout = self.remote.sdo.RESPONSE_TIMEOUT
                    raise self._failed(f"PDO mapping {pdo.name}", exc, timeout) from exc
            if spec.direction == "tx":
                pdo.add_callback(on_tpdo(spec.number))
