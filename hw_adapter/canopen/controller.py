"""One motor's CiA 402 drive(s) as a :class:`~hw_adapter.controller.Controller`.

:class:`Cia402Controller` drives one planar motor: its x and y axes are the
two axes of one node (A, and B at +0x800) or axis A of two nodes. It talks
CANopen through the robot's shared :class:`~hw_adapter.canopen.bus.CanopenBus`:

* :meth:`~Cia402Controller.connect`: NMT reset communication and the boot-up
  message; checks (device profile 402, axis B present, the modes supported);
  SDO configuration (SYNC period 0x1006, heartbeats 0x1016/0x1017, the PDO
  mapping of :mod:`~hw_adapter.canopen.layout`, software position limits
  0x607D from the table and footprint, max profile velocity 0x607F and max
  force 0x6072 from the limits, quick-stop option 0x605A = 2 and deceleration
  0x6085, the feed constant 0x6092 for the scale); NMT start.
* The CiA 402 state machine is driven explicitly through the controlword
  (RPDO2), each step confirmed by the statusword (TPDO2): shutdown, switch on,
  enable operation; fault reset; disable voltage. A drive that does not follow
  within :attr:`~Cia402Controller.state_timeout` is refused, naming the state
  it stayed in.
* LIVE (cyclic synchronous position): ``send_live`` writes the process image;
  the bus's cycle sends it (RPDO1, RPDO3 with the velocity offset when
  mapped, the force offset beside the target or in RPDO4) before the SYNC
  that latches it. BUFFERED (interpolated position): set-points wait on the
  host (:class:`~hw_adapter.canopen.ipqueue.IpQueue`) and go to the drive's
  buffer through the IP plug-in a few cycles ahead; ``run`` starts every
  drive on the bus at the same SYNC; each SYNC carries the force offset of
  the record the drives take at it (RPDO1).
* Force feed-forward: the set-point's force (N, the plan's inverse dynamics
  less its static part) as the torque/force offset 0x60B2, CiA 402's
  feed-forward input, scaled by the URL's ``force_offset_per_n`` or by
  default in per mille of each axis's rated force 0x6076; the offset is
  zeroed by SDO before every enable, so a stale one never acts.
* Faults: EMCY messages become named faults (:mod:`~hw_adapter.canopen.emcy`);
  a node whose heartbeat stops, or that boots again, breaks the link
  (:class:`~hw_adapter.errors.TransportError` from ``check`` and every
  command) after a quick stop is sent to it. ``stop`` is the quick stop
  (category 1: ramp at 0x6085, then power off); ``estop`` is the quick stop and
  a latched ESTOP fault.
* Homing: mode 6 with the drive's method (or the URL's, written to 0x6098).

Timeouts are class attributes in seconds (tests change them).
"""

from __future__ import annotations

import collections
import contextlib
import functools
import logging
import math
import threading
import time
from collections.abc import Callable
from typing import Any

import canopen
import numpy as np

from hw_adapter.canopen.bus import CanopenBus
from hw_adapter.canopen.cia402 import (
    Command,
    State402,
    Statusword,
    commands_to,
    controlword,
    next_state,
)
from hw_adapter.canopen.config import CanopenAddress
from hw_adapter.canopen.emcy import describe, fault_of
from hw_adapter.canopen.ip import IpBuffer, ip_buffer
from hw_adapter.canopen.ipqueue import IpQueue, Record
from hw_adapter.canopen.layout import ControllerLayout, CycleMode, node_pdos
from hw_adapter.canopen.node import AxisView, CanStats, DriveNode
from hw_adapter.canopen.objects import AXIS_OFFSET, EDS_PATH, Comm, Obj, OpMode
from hw_adapter.canopen.scaling import Scale, ScaleError, force_offset, per_mille_per_n
from hw_adapter.controller import Controller, StreamMode
from hw_adapter.errors import (
    CommandRejectedError,
    ControllerFaultError,
    ReplyTimeoutError,
    TransportError,
)
from hw_adapter.link import SetpointRefusal
from hw_adapter.protocol import DriveState, Event, Fault, Feedback, StatusReport
from planner.model.limits import Limits
from planner.model.params import RobotParams
from planner.planning.motor_profiles import motor_acceleration_limit

__all__ = ["Cia402Controller"]

log = logging.getLogger(__name__)

CW_MODE_BIT = 0x10
"""Controlword bit 4: homing operation start (mode 6), enable IP mode (mode 7)."""
EMCY_GRACE = 0.1
"""A fault the statusword shows is named by an EMCY that follows within this long, s."""
UNNAMED = "FAULT without an EMCY"


class Cia402Controller(Controller):
    """One motor's CiA 402 axes on a CAN bus.

    Parameters
    ----------
    bus : CanopenBus
        Shared by the robot's three controllers.
    layout : ControllerLayout
        Where this motor's x and y axes are.
    name : str
    params : RobotParams
        Table and footprint (software position limits).
    limits : Limits
        Velocity, force and acceleration (drive limits and the quick-stop ramp).

    Attributes
    ----------
    sdo_timeout : float
        Wait for one SDO answer, s.
    boot_timeout : float
        Wait for the boot-up message after NMT reset communication, s.
    state_timeout : float
        Wait for each state-machine step to show in the statusword, s.
    home_timeout : float
        Longest homing, s.
    status_max_age : float
        ``status`` asks the drive by SDO when its PDOs are older than this, s.
    heartbeat_misses : float
        A node is lost after this many heartbeat periods without one (and the
        drives watch the host's heartbeat with the same margin).
    ip_depth_s : float
        How far ahead set-points are handed to a drive's interpolation buffer, s:
        the host stall the drives ride through. Records already in a drive can
        be cut only by a plug-in that can (the generic buffer cannot: a stop
        then is the drives' quick stop); the rest waits on the host.
    ip_burst : int
        Most interpolation records one cycle sends to a node (the catching up after
        a stall, and the first fill).
    """

    sdo_timeout = 0.5
    boot_timeout = 2.0
    state_timeout = 0.5
    home_timeout = 10.0
    status_max_age = 0.05
    heartbeat_misses = 3.0
    ip_depth_s = 0.05
    ip_burst = 4
    poll_interval = 0.002

    def __init__(
        self,
        bus: CanopenBus,
        layout: ControllerLayout,
        name: str,
        params: RobotParams,
        limits: Limits,
    ) -> None:
        self.name = name
        self.bus = bus
        self.address: CanopenAddress = bus.address
        self.layout = layout
        self.params = params
        self.limits = limits
        self.scale = Scale(self.address.counts_per_m)
        self.period = bus.period
        self.cycle_mode = self.address.mode
        self.ip: IpBuffer = ip_buffer(self.address.ip_buffer)
        self._lock = threading.RLock()
        self._changed = threading.Condition(self._lock)
        self._stats = CanStats()
        self._nodes: dict[int, DriveNode] = {}
        self._axes = (AxisView(layout.x, 0), AxisView(layout.y, 1))
        self._events: collections.deque[tuple[float, Event]] = collections.deque(maxlen=256)
        self._connected = False
        self._error: TransportError | None = None
        self._latched: dict[str, Fault] = {}  # name -> bit, in the order they came
        self._unnamed_since: float | None = None
        self._homed = False
        self._homing = False
        self._mode = StreamMode.LIVE
        self._watchdog = 0.0
        self._streaming = False
        self._dirty = False
        self._seq = 0
        self._cw_scheduled: tuple[int, int] | None = None  # (cycle, mode bits)
        self._ipq = IpQueue()
        self._ip_capacity = 0

    # Lifecycle -----------------------------------------------------------------

    def connect(self) -> None:
        """Boot, check and configure the nodes, then NMT start; see the module docstring.

        Raises
        ------
        TransportError
            The bus cannot be opened, or a node does not boot.
        CommandRejectedError
            A node is not a CiA 402 drive, lacks an axis or a mode, or refuses a setting.
        ReplyTimeoutError
            A node stopped answering SDO.
        """
        if self._connected:
            self.close()  # a new connection starts from a reset, as the first did
        self.bus.acquire(self)
        try:
            self._connect()
        except BaseException:
            self._teardown()
            raise
        with self._lock:
            self._connected = True
        log.info("%s: connected (%s)", self.name, self.layout.label)

    def _connect(self) -> None:
        network = self.bus.network
        assert network is not None
        with self._lock:
            self._error = None
            self._latched.clear()
            self._stats = CanStats()
            self._homed = False
        od = self.address.eds or EDS_PATH
        for node_id in self.layout.nodes:
            remote = canopen.RemoteNode(node_id, od)
            remote.sdo.RESPONSE_TIMEOUT = self.sdo_timeout
            pdos = node_pdos(
                tuple(sorted(self.layout.slots(node_id))),
                self.address.cycle_hz,
                self.address.velocity_offset,
                self.ip.status,
                self.address.force_offset,
            )
            node = DriveNode(node_id, remote, self.name, pdos, self._stats)
            node.axes = [a for a in self._axes if a.ref.node == node_id]
            for ax in node.axes:
                ax.forget()
            node.attach(network, self._on_heartbeat(node), self._on_emcy(node))
            self._nodes[node_id] = node
        for node in self._nodes.values():
            node.reset_communication()
        for node in self._nodes.values():
            if not node.booted.wait(self.boot_timeout):
                raise TransportError(
                    self.name,
                    f"node {node.id} sent no boot-up message within {self.boot_timeout:g} s of "
                    f"NMT reset communication (on the bus? at {self.address.bitrate} bit/s?)",
                )
        for node in self._nodes.values():
            node.check_device(self.layout.slots(node.id), self._op_mode())
            if self.address.force_offset:
                self._check_force_offset(node)
            a = self.address
            node.configure_comm(self.period, a.heartbeat_ms, a.host_id, self.heartbeat_misses)
            node.configure_pdos(self.cycle_mode, functools.partial(self._on_tpdo, node))
            for ax in node.axes:
                self._configure_axis(node, ax)
        for node in self._nodes.values():
            node.start()
        for node in self._nodes.values():
            for ax in node.axes:
                self._read_state(node, ax)
                if ax.state is State402.FAULT:
                    code = int(node.read(ax.ref.index(Obj.ERROR_CODE)))
                    self._latch(fault_of(code) or Fault.DRIVE, f"{ax.ref.label}: {describe(code)}")

    def connecting(self) -> contextlib.AbstractContextManager[object]:
        """The shared bus, :meth:`~hw_adapter.canopen.bus.CanopenBus.held`.

        See :meth:`Controller.connecting`. The three connect one after another
        (:attr:`Controller.concurrent_connect` is False): they share one
        ``canopen.Network`` and its bus.
        """
        return self.bus.held()

    def close(self) -> None:
        """Disable powered axes and leave the bus (see :meth:`Controller.close`).

        Should that fail, the drives' own watchdogs (the host's heartbeat, the
        set-point deadline) stop any motion once the host is gone.
        """
        if self._connected and self._error is None:
            try:
                if any(ax.state.powered for ax in self._axes):
                    self._command_all(Command.DISABLE_VOLTAGE)
            except Exception as exc:  # best effort: the bus may be gone
                log.warning("%s: disable on close failed: %s", self.name, exc)
        with self._lock:
            self._connected = False
        self._teardown()

    def _teardown(self) -> None:
        network = self.bus.network
        for node in self._nodes.values():
            if network is not None:
                node.detach(network)
        self._nodes.clear()
        self.bus.release(self)

    def _configure_axis(self, node: DriveNode, ax: AxisView) -> None:
        ref, p, lim = ax.ref, self.params, self.limits
        c = ax.component
        half = p.table_size[c] / 2 - p.motor_footprint[c] / 2 - lim.table_margin
        limit = ref.index(Obj.SOFTWARE_POSITION_LIMIT)
        node.write(limit, 1, self.scale.counts(-half, "software position limit"))
        node.write(limit, 2, self.scale.counts(half, "software position limit"))
        node.write_if_present(ref.index(Obj.FEED_CONSTANT), 1, round(self.scale.counts_per_m))
        node.write_if_present(ref.index(Obj.FEED_CONSTANT), 2, 1)
        velocity = self.scale.unsigned(lim.velocity, "max profile velocity")
        node.write(ref.index(Obj.MAX_PROFILE_VELOCITY), 0, velocity)
        rated = int(node.read(ref.index(Obj.RATED_TORQUE)))
        if rated > 0:
            force = Scale.per_mille(lim.force, rated / 1000.0)
            node.write(ref.index(Obj.MAX_TORQUE), 0, force)
        ax.force_per_n = 0.0
        if self.address.force_offset:
            ax.force_per_n = self._force_per_n(ax, rated)
            node.write(ref.index(Obj.TORQUE_OFFSET), 0, 0)
        node.write(ref.index(Obj.QUICK_STOP_OPTION), 0, 2)  # ramp, then SWITCH ON DISABLED
        # The host's own stops' bound (the acceleration limit, or what the force
        # limit gives the motor with the whole moving mass): a stop handed to the
        # drives is no harder than one the host would queue (an EDS default, 150
        # m/s^2 in ours, is over ten times what the force limit allows).
        decel = self.scale.unsigned(motor_acceleration_limit(p, lim), "quick stop deceleration")
        node.write(ref.index(Obj.QUICK_STOP_DECELERATION), 0, decel)
        if self.address.homing_method is not None:
            node.write(ref.index(Obj.HOMING_METHOD), 0, self.address.homing_method)
        node.write(ref.index(Obj.MODES_OF_OPERATION), 0, int(self._op_mode()))

    def _check_force_offset(self, node: DriveNode) -> None:
        """Every axis of ``node`` has the force offset 0x60B2 (it is mapped)."""
        for ax in node.axes:
            index = ax.ref.index(Obj.TORQUE_OFFSET)
            try:
                node.read(index)
            except CommandRejectedError:
                raise CommandRejectedError(
                    self.name,
                    "HELLO",
                    "FORCE_OFFSET",
                    f"{ax.ref.label} has no torque/force offset 0x{index:04X} for the force "
                    "feed-forward; give force_offset_per_n=0 in the controller URL to go "
                    "without it",
                ) from None

    def _force_per_n(self, ax: AxisView, rated_mn: int) -> float:
        """0x60B2 units per newton of ``ax``: the URL's factor, or per mille of 0x6076."""
        if self.address.force_offset_per_n is not None:
            return self.address.force_offset_per_n
        try:
            return per_mille_per_n(rated_mn)
        except ScaleError:
            raise CommandRejectedError(
                self.name,
                "HELLO",
                "FORCE_OFFSET",
                f"{ax.ref.label} reports no rated force (0x{ax.ref.index(Obj.RATED_TORQUE):04X} "
                f"= {rated_mn}) to scale the force offset by: give force_offset_per_n=<units "
                "per N> (or 0 for none) in the controller URL",
            ) from None

    def _op_mode(self) -> OpMode:
        if self.cycle_mode is CycleMode.IP:
            return OpMode.INTERPOLATED_POSITION
        return OpMode.CYCLIC_SYNCHRONOUS_POSITION

    # Receive side (the network's notifier thread) ---------------------------------

    def _on_heartbeat(self, node: DriveNode) -> Callable[[int, bytearray, float], None]:
        def on_heartbeat(can_id: int, data: bytearray, timestamp: float) -> None:
            if not data:
                return
            state = data[0] & 0x7F
            with self._lock:
                node.heartbeat_at = self.bus.now()
                node.nmt_state = state
                if state == 0:
                    node.booted.set()
                    if self._connected and not node.lost:
                        self._lose(node, "booted again (boot-up message): it was reset")

        return on_heartbeat

    def _on_emcy(self, node: DriveNode) -> Callable[[canopen.emcy.EmcyError], None]:
        def on_emcy(entry: canopen.emcy.EmcyError) -> None:
            with self._lock:
                self._stats.emcy += 1
                now = self.bus.now()
                fault = fault_of(entry.code)
                if not fault:
                    self._events.append((now, Event("FAULT_CLEARED", (f"node {node.id}",))))
                    if not any(ax.state is State402.FAULT for ax in node.axes):
                        self._clear_node_faults(node)
                    return
                what = f"node {node.id}: {describe(entry.code)}"
                if self._unnamed_since is not None and now - self._unnamed_since < EMCY_GRACE:
                    for name in [n for n in self._latched if n.endswith(UNNAMED)]:
                        del self._latched[name]  # the statusword's fault, named now
                self._unnamed_since = None
                self._latch(fault, what)
                self._events.append((now, Event("FAULT", (f"{int(self._faults):X}", what))))
                log.warning("%s: %s", self.name, what)

        return on_emcy

    def _clear_node_faults(self, node: DriveNode) -> None:
        """The node's error is gone (its EMCY error reset) while none of its axes is in FAULT."""
        for name in [n for n in self._latched if n.startswith(f"node {node.id}: ")]:
            del self._latched[name]

    def _latch(self, fault: Fault, what: str) -> None:
        with self._lock:
            self._latched[what] = self._latched.get(what, Fault.NONE) | fault

    @property
    def _faults(self) -> Fault:
        out = Fault.NONE
        for bit in self._latched.values():
            out |= bit
        return out

    def _on_tpdo(self, node: DriveNode, number: int) -> Callable[[Any], None]:
        def on_tpdo(pdo: canopen.pdo.PdoMap) -> None:
            now = self.bus.now()
            cycle = self.bus.cycle_of(pdo.timestamp)  # the SYNC it answers, not its arrival
            values = [int(var.od.decode_raw(var.get_data())) for var in pdo.map]
            with self._lock:
                self._stats.received += 1
                for ax, value in zip(node.axes_by_slot(), values, strict=False):
                    self._on_value(number, ax, value, now, cycle)
                if number == 4:
                    self._check_underrun(now)
                self._changed.notify_all()

        return on_tpdo

    def _on_value(self, number: int, ax: AxisView, value: int, now: float, cycle: int) -> None:
        if number == 1:
            # Cycles since the last position: the SYNCs they answer (a TPDO carries
            # no SYNC counter; CanopenBus.cycle_of).
            n = cycle - ax.counts_cycle if ax.counts is not None else 1
            if ax is self._axes[0]:
                if n == 0:
                    self._stats.duplicates += 1
                elif n > 1 and now - ax.counts_at < 1.0:
                    self._stats.gaps += n - 1
            if ax.counts is not None and n > 0:
                ax.velocity = (value - ax.counts) / self.scale.counts_per_m / (n * self.period)
            ax.counts, ax.counts_at, ax.counts_cycle = value, now, cycle
        elif number == 2:
            self._on_statusword(ax, value, now)
        elif number == 3:
            ax.following = value
        elif number == 4:
            ax.ip_waiting = self.ip.waiting(value)
            ax.ip_waiting_cycle = cycle

    def _on_statusword(self, ax: AxisView, word: int, now: float) -> None:
        ax.statusword, ax.statusword_at = word, now
        try:
            state = State402.decode(word)
        except ValueError:
            self._stats.bad_frames += 1
            return
        if state is ax.state:
            return
        old, ax.state = ax.state, state
        if state in (State402.FAULT_REACTION_ACTIVE, State402.FAULT) and old not in (
            State402.FAULT_REACTION_ACTIVE,
            State402.FAULT,
        ):
            if not self._faults & ~Fault.ESTOP:
                self._latch(Fault.DRIVE, f"{ax.ref.label}: {UNNAMED}")
                self._unnamed_since = now
            self._events.append((now, Event("FAULT", (f"{int(self._faults):X}", ax.ref.label))))
        if old.powered and not state.powered:
            self._events.append((now, Event("STOPPED", (ax.ref.label, state.label))))

    def _check_underrun(self, now: float) -> None:
        x = self._axes[0]
        dry = all(ax.ip_waiting == 0 for ax in self._axes)
        if self._ipq.report(dry, x.ip_waiting_cycle):
            self._events.append((now, Event("UNDERRUN", (str(self._ipq.underruns),))))

    # The cycle (the bus's thread) -------------------------------------------------

    def before_sync(self, cycle: int) -> None:
        """The RPDOs of cycle ``cycle``: targets (CSP), records (IP), scheduled controlwords."""
        sends: list[tuple[int, bytes]] = []
        with self._lock:
            if not self._connected or self._error is not None:
                return
            if self.cycle_mode is CycleMode.CSP and self._dirty:
                sends += self._images()
                self._dirty = False
            elif self.cycle_mode is CycleMode.IP:
                sends += self._ip_records()
                if self.address.force_offset:
                    sends += self._ip_offsets(cycle)
            if self._cw_scheduled is not None and self._cw_scheduled[0] <= cycle:
                bits = self._cw_scheduled[1]
                self._cw_scheduled = None
                for ax in self._axes:
                    ax.controlword = (ax.controlword & ~CW_MODE_BIT) | bits
                sends += [self._controlwords(n) for n in self._nodes.values()]
            self._ipq.note_cycle(cycle)
        self._send(sends)

    def after_sync(self, cycle: int, now: float) -> None:
        """Nodes whose heartbeat stopped are lost (silence during a host stall excepted)."""
        with self._lock:
            if not self._connected or self._error is not None:
                return
            limit = self.heartbeat_misses * self.address.heartbeat_ms * 1e-3 + self.period
            for node in self._nodes.values():
                if node.heartbeat_at is None:
                    continue
                age = now - node.heartbeat_at
                if age > limit:
                    self._lose(
                        node,
                        f"no heartbeat for {age * 1e3:.0f} ms (expected every "
                        f"{self.address.heartbeat_ms} ms)",
                    )
                    return

    def resume(self, lost: float) -> None:
        """The host's cycle could not run for ``lost`` s: the heartbeats are that much younger."""
        with self._lock:
            now = self.bus.now()
            for node in self._nodes.values():
                if node.heartbeat_at is not None:
                    node.heartbeat_at = min(now, node.heartbeat_at + lost)

    def _images(self) -> list[tuple[int, bytes]]:
        """Every synchronous RPDO of the mode, from the process image (the axes' values)."""
        sends = []
        for node in self._nodes.values():
            by_slot = {ax.ref.slot: ax for ax in node.axes}
            for spec in node.pdos:
                if spec.direction != "rx" or spec.trans_type != 1:
                    continue
                if self.cycle_mode not in spec.modes:
                    continue
                values = []
                for index, _, _ in spec.entries:
                    ax = by_slot[1 if index & AXIS_OFFSET else 0]
                    values.append(ax.image(index - ax.ref.slot * AXIS_OFFSET))
                sends.append(self._fill(node, spec.number, values))
        return sends

    def _ip_offsets(self, cycle: int) -> list[tuple[int, bytes]]:
        """The force offsets of the record the drives take at SYNC ``cycle`` (IP, RPDO1).

        Sent every cycle while a trajectory runs, and once more when they change
        (the zero after its end).
        """
        fx, fy = self._ipq.offsets_for(cycle)
        changed = False
        for ax in self._axes:
            value = (fx, fy)[ax.component]
            changed |= value != ax.force_offset
            ax.force_offset = value
        if not (changed or self._ipq.start_cycle is not None):
            return []
        return self._images()

    def _fill(self, node: DriveNode, number: int, values: list[int]) -> tuple[int, bytes]:
        """RPDO ``number`` of ``node`` carrying ``values``: its (COB-ID, data)."""
        pdo = node.remote.rpdo[number]
        for var, value in zip(pdo.map, values, strict=False):
            var.set_data(var.od.encode_raw(value))
        assert pdo.cob_id is not None
        return pdo.cob_id, bytes(pdo.data)

    def _controlwords(self, node: DriveNode) -> tuple[int, bytes]:
        return self._fill(node, 2, [a.controlword for a in node.axes_by_slot()])

    def _send(self, frames: list[tuple[int, bytes]]) -> None:
        network = self.bus.network
        if network is None:
            raise TransportError(self.name, "the CAN bus is closed")
        for cob_id, data in frames:
            network.send_message(cob_id, data)
            self._stats.sent += 1

    def _lose(self, node: DriveNode, why: str) -> None:
        """The link to ``node`` is gone: quick-stop it (best effort) and keep the error."""
        node.lost = why
        self._error = TransportError(self.name, f"node {node.id}: {why}")
        self._events.append((self.bus.now(), Event("LINK", (f"node {node.id}", why))))
        log.warning("%s: node %d: %s", self.name, node.id, why)
        for ax in node.axes:
            ax.controlword = controlword(Command.QUICK_STOP)
        try:
            self._send([self._controlwords(node)])
        except Exception as exc:  # the bus itself may be gone
            log.warning("%s: quick stop to node %d not sent: %s", self.name, node.id, exc)
        self._changed.notify_all()

    # Commands ---------------------------------------------------------------------

    def check(self) -> None:
        """See :meth:`Controller.check`.

        Raises
        ------
        TransportError
            A node was lost (heartbeat, reboot), the bus broke, or not connected.
        """
        if self._error is not None:
            raise self._error
        if not self._connected:
            raise TransportError(self.name, "not connected")
        self.bus.check()

    def _send_controlwords(self) -> None:
        self._send([self._controlwords(n) for n in self._nodes.values()])

    def _command_all(self, cmd: Command, mode_bits: int = 0) -> None:
        with self._lock:
            for ax in self._axes:
                ax.controlword = controlword(cmd, mode_bits)
            self._send_controlwords()

    def _wait(self, done: Callable[[], bool], timeout: float) -> bool:
        """Wait until ``done()`` holds (checked under the lock); False on timeout.

        Raises
        ------
        TransportError
            The link broke meanwhile.
        """
        deadline = time.monotonic() + timeout
        with self._lock:
            while not done():
                if self._error is not None:
                    raise self._error
                left = deadline - time.monotonic()
                if left <= 0:
                    return False
                self._changed.wait(min(left, 0.01))
            return True

    def _read_state(self, node: DriveNode, ax: AxisView) -> None:
        word = int(node.read(ax.ref.index(Obj.STATUSWORD)))
        with self._lock:
            self._on_statusword(ax, word, self.bus.now())

    def _drive_to(self, goal: State402, op: str) -> None:
        """Command every axis along :func:`commands_to` to ``goal``, confirming each step."""
        for _ in range(len(State402)):
            with self._lock:
                pending = [ax for ax in self._axes if ax.state is not goal]
                if not pending:
                    return
                try:
                    step = {ax.ref: commands_to(ax.state, goal)[0] for ax in pending}
                except ValueError as exc:
                    raise CommandRejectedError(self.name, op, "STATE", str(exc)) from None
                wanted = {ax.ref: next_state(ax.state, step[ax.ref]) for ax in pending}
                for ax in pending:
                    ax.controlword = controlword(step[ax.ref])
                self._send_controlwords()

            def arrived(pending: list[AxisView] = pending, wanted: dict = wanted) -> bool:
                return all(ax.state is wanted[ax.ref] for ax in pending)

            if not self._wait(arrived, self.state_timeout):
                ax = next(a for a in pending if a.state is not wanted[a.ref])
                cmd = step[ax.ref].name.lower().replace("_", " ")
                raise CommandRejectedError(
                    self.name,
                    op,
                    "REFUSED",
                    f"{ax.ref.label} stayed {ax.state.label} after {cmd} "
                    f"(statusword 0x{(ax.statusword or 0):04X})",
                )
        raise CommandRejectedError(self.name, op, "REFUSED", f"did not reach {goal.label}")

    def enable(self) -> None:
        """Shutdown, switch on, enable operation on every axis; each holds its position.

        The target 0x607A is set to the actual position first, so that the first
        SYNC of operation does not move.

        Raises
        ------
        CommandRejectedError
            A fault is latched (``FAULT``), or a drive does not follow (``REFUSED``).
        """
        self.check()
        with self._lock:
            if self._faults or any(ax.state is State402.FAULT for ax in self._axes):
                raise CommandRejectedError(
                    self.name, "ENABLE", "FAULT", "; ".join(self._latched) or "FAULT"
                )
        for node in self._nodes.values():
            for ax in node.axes:
                actual = int(node.read(ax.ref.index(Obj.POSITION_ACTUAL)))
                node.write(ax.ref.index(Obj.TARGET_POSITION), 0, actual)
                if ax.force_per_n:
                    node.write(ax.ref.index(Obj.TORQUE_OFFSET), 0, 0)
                with self._lock:
                    ax.target, ax.velocity_offset, ax.force_offset = actual, 0, 0
        with self._lock:
            self._streaming = self._dirty = False
        self._drive_to(State402.OPERATION_ENABLED, "ENABLE")

    def disable(self) -> None:
        """Disable voltage on every axis (a faulted axis stays in FAULT)."""
        self.check()
        with self._lock:
            self._streaming = self._dirty = False
            self._cw_scheduled = None
            self._ipq.start_cycle = None
            for ax in self._axes:
                if ax.state is not State402.FAULT:
                    ax.controlword = controlword(Command.DISABLE_VOLTAGE)
            self._send_controlwords()
        self._wait(
            lambda: all(
                ax.state in (State402.SWITCH_ON_DISABLED, State402.FAULT) for ax in self._axes
            ),
            self.state_timeout,
        )

    def home(self, timeout: float | None = None) -> None:
        """Homing in mode 6 on every axis at once; the axes hold at home after it.

        Raises
        ------
        ReplyTimeoutError
            Homing did not finish in time.
        ControllerFaultError
            A drive faulted or reported a homing error.
        """
        limit = self.home_timeout if timeout is None else timeout
        self.check()
        self._set_mode(OpMode.HOMING)
        self._homed = False
        self._homing = True
        try:
            self.enable()
            started = self.bus.now()
            self._command_all(Command.ENABLE_OPERATION, CW_MODE_BIT)
            attained = int(Statusword.MODE_12 | Statusword.TARGET_REACHED)

            def done() -> bool:
                if self._faults or any(ax.state is State402.FAULT for ax in self._axes):
                    return True
                # "Homing attained" may still stand from an earlier homing: only a
                # statusword sent after this start counts.
                return all(
                    ax.statusword_at > started and (ax.statusword or 0) & attained == attained
                    for ax in self._axes
                )

            if not self._wait(done, limit):
                raise ReplyTimeoutError(self.name, "HOME", -1, limit)
            errors = [ax for ax in self._axes if (ax.statusword or 0) & Statusword.MODE_13]
            if self._faults or errors or any(ax.state is State402.FAULT for ax in self._axes):
                names = list(self._latched) or [f"{ax.ref.label}: homing error" for ax in errors]
                raise ControllerFaultError(self.name, frozenset(names))
            self._command_all(Command.ENABLE_OPERATION)
            self._homed = True
            self._events.append((self.bus.now(), Event("HOMED")))
        finally:
            # The drive stays in mode 6 (holding, not watching SYNC) until configure().
            self._homing = False

    def _set_mode(self, mode: OpMode) -> None:
        for node in self._nodes.values():
            for ax in node.axes:
                node.write(ax.ref.index(Obj.MODES_OF_OPERATION), 0, int(mode))
        deadline = time.monotonic() + self.state_timeout
        for node in self._nodes.values():
            for ax in node.axes:
                while int(node.read(ax.ref.index(Obj.MODES_DISPLAY))) != int(mode):
                    if time.monotonic() > deadline:
                        raise CommandRejectedError(
                            self.name,
                            "MODE",
                            "REFUSED",
                            f"{ax.ref.label} does not show mode {mode.name} in 0x6061",
                        )
                    time.sleep(self.poll_interval)

    def status(self) -> StatusReport:
        """See :meth:`Controller.status`: from the PDOs, or by SDO when they are stale."""
        self.check()
        now = self.bus.now()
        for node in self._nodes.values():
            for ax in node.axes:
                if ax.counts is None or now - ax.counts_at > self.status_max_age:
                    counts = int(node.read(ax.ref.index(Obj.POSITION_ACTUAL)))
                    with self._lock:
                        ax.counts, ax.counts_at, ax.velocity = counts, self.bus.now(), 0.0
                        ax.counts_cycle = self.bus.cycles
                    self._read_state(node, ax)
        return StatusReport(
            feedback=self._feedback()[0],
            homed=self._homed,
            active_faults=Fault.NONE,
            watchdog=self._watchdog,
            mode=self._mode.value,
        )

    def fault_details(self) -> list[str]:
        """Each latched fault, named (``"node 2: EMCY 0x8611 following error"``)."""
        with self._lock:
            return list(self._latched)

    def reset(self) -> None:
        """Fault reset on every faulted axis; the latched faults clear once none is in FAULT.

        Raises
        ------
        CommandRejectedError
            ``ACTIVE``: an axis stays in FAULT (its cause persists).
        """
        self.check()
        with self._lock:
            faulted = [ax for ax in self._axes if ax.state is State402.FAULT]
            self._command_all(Command.DISABLE_VOLTAGE)  # bit 7 low: the reset is an edge
            for ax in faulted:
                ax.controlword = controlword(Command.FAULT_RESET)
            if faulted:
                self._send_controlwords()
        if faulted and not self._wait(
            lambda: all(ax.state is not State402.FAULT for ax in faulted), self.state_timeout
        ):
            still = [ax.ref.label for ax in faulted if ax.state is State402.FAULT]
            raise CommandRejectedError(
                self.name,
                "RESET",
                "ACTIVE",
                f"{', '.join(still)} still in FAULT after fault reset: "
                + ("; ".join(self._latched) or "the cause persists"),
            )
        with self._lock:
            self._command_all(Command.DISABLE_VOLTAGE)
            self._latched.clear()
            self._unnamed_since = None

    def stop(self) -> None:
        """Quick stop (ramp at 0x6085, then SWITCH ON DISABLED): the category-1 stop."""
        self.check()
        with self._lock:
            self._streaming = False
            self._cw_scheduled = None
            for ax in self._axes:
                if ax.state is State402.OPERATION_ENABLED:
                    ax.controlword = controlword(Command.QUICK_STOP)
            self._send_controlwords()

    def estop(self) -> None:
        """Quick stop on every axis and a latched ESTOP fault (cleared by :meth:`reset`)."""
        with self._lock:
            self._latch(Fault.ESTOP, "software e-stop")
            self._events.append((self.bus.now(), Event("FAULT", (f"{int(self._faults):X}",))))
        self.stop()

    def configure(self, mode: StreamMode, watchdog: float) -> None:
        """The streaming mode (it must be the bus's) and the set-point deadline, s.

        LIVE: mode 8 and the set-point RPDO's deadline (0x1400:05) ``watchdog``.
        BUFFERED: mode 7 and the IP plug-in's set-up; the host's queue empty; with
        the force offsets, RPDO1 (which then carries them every SYNC) gets the
        same deadline, so the drives' wait for a late SYNC is the execution's
        watchdog in both modes, not three periods.

        Raises
        ------
        CommandRejectedError
            ``MODE``: the URL set the bus up for the other mode (its PDOs and load).
        """
        self.check()
        wanted = CycleMode.IP if mode is StreamMode.BUFFERED else CycleMode.CSP
        if wanted is not self.cycle_mode:
            raise CommandRejectedError(
                self.name,
                "MODE",
                "MODE",
                f"the CAN bus is set up for mode={self.cycle_mode.value} "
                f"({'BUFFERED' if self.cycle_mode is CycleMode.IP else 'LIVE'} executions); "
                f"a {mode.value} execution needs mode={wanted.value} in the controller URL",
            )
        with self._lock:
            self._ipq.clear()
            self._cw_scheduled = None
        self._set_mode(self._op_mode())
        for node in self._nodes.values():
            if wanted is CycleMode.CSP or self.address.force_offset:
                node.write(Comm.RPDO_COMM, 5, max(1, math.ceil(watchdog * 1e3)))
            if wanted is CycleMode.CSP:
                continue
            for ax in node.axes:
                self._ip_capacity = self.ip.configure(ax.ref, self.period, node.read, node.write)
        self._mode = mode
        self._watchdog = watchdog

    # Set-points -------------------------------------------------------------------

    def take_refusal(self) -> SetpointRefusal | None:
        """See :meth:`Controller.take_refusal`: always None here.

        Set-points are checked as they are written into the process image or the
        record queue: :meth:`send_live` and :meth:`send_buffered` raise
        :class:`CommandRejectedError` then, before anything leaves the host.
        """
        return None

    def send_live(
        self, position: np.ndarray, velocity: np.ndarray, force: np.ndarray | None = None
    ) -> int:
        """Write the process image (the next cycle sends it); see :meth:`Controller.send_live`.

        ``force`` (N) becomes the force offset 0x60B2 when it is mapped (zero
        when None); without it, it is ignored.

        Raises
        ------
        TransportError
            The link is gone.
        CommandRejectedError
            A value does not fit the drive's units.
        """
        self.check()
        try:
            target = [self.scale.counts(position[i], "target position") for i in range(2)]
            offset = [self.scale.counts(velocity[i], "velocity offset") for i in range(2)]
            forces = self._force_offsets(force)
        except ScaleError as exc:
            self._stats.setpoint_errors += 1
            raise CommandRejectedError(self.name, "LSP", "ARG", str(exc)) from exc
        with self._lock:
            if self._dirty:
                self._stats.replaced += 1
            for ax in self._axes:
                ax.target = target[ax.component]
                ax.velocity_offset = offset[ax.component]
                ax.force_offset = forces[ax.component]
            self._dirty = self._streaming = True
            self._seq += 1
            return self._seq

    def send_buffered(
        self, t: float, position: np.ndarray, velocity: np.ndarray, force: np.ndarray | None = None
    ) -> int:
        """Queue the record of trajectory time ``t`` (the next cycle's time) with its force (N).

        Raises
        ------
        CommandRejectedError
            ``ORDER``: ``t`` is not the next record's time; ``ARG``: a value does not fit.
        """
        self.check()
        j = round(t / self.period)
        with self._lock:
            if abs(t - j * self.period) > 1e-6 or j != self._ipq.next_j:
                raise CommandRejectedError(
                    self.name,
                    "SP",
                    "ORDER",
                    f"interpolation records come every {self.period * 1e3:g} ms in order: "
                    f"expected t = {self._ipq.next_j * self.period:.6f} s, got {t:.6f} s",
                )
            try:
                x, y = (self.scale.counts(position[i], "interpolation record") for i in range(2))
                fx, fy = self._force_offsets(force)
            except ScaleError as exc:
                self._stats.setpoint_errors += 1
                raise CommandRejectedError(self.name, "SP", "ARG", str(exc)) from exc
            self._ipq.push(Record(j, x, y, fx, fy))
            return j

    def _force_offsets(self, force: np.ndarray | None) -> tuple[int, int]:
        """``force`` (2,) N in each axis's 0x60B2 units; zeros when None or not mapped.

        Raises
        ------
        ScaleError
            Not finite, or beyond INT16.
        """
        x, y = self._axes
        if force is None or not x.force_per_n:
            return (0, 0)
        return (force_offset(force[0], x.force_per_n), force_offset(force[1], y.force_per_n))

    def _ip_records(self) -> list[tuple[int, bytes]]:
        """Records for the drives' buffers this cycle (within the depth and the burst)."""
        depth = max(2, math.floor(self.ip_depth_s / self.period))
        if self._ip_capacity:
            depth = min(depth, self._ip_capacity)
        x = self._axes[0]
        held = self._ipq.ahead(x.ip_waiting, x.ip_waiting_cycle, self.bus.cycles)
        room = min(self.ip_burst, depth - held)
        sends = []
        for rec in self._ipq.take(max(0, room)):
            for node in self._nodes.values():
                values: list[int] = []
                for ax in node.axes_by_slot():
                    values += self.ip.encode((rec.x, rec.y)[ax.component], 0, self.period)
                sends.append(self._fill(node, 4, values))
        return sends

    def _in_drive(self) -> int:
        x = self._axes[0]
        return self._ipq.in_drive(x.ip_waiting, x.ip_waiting_cycle)

    def run(self, delay: float) -> None:
        """Enable IP mode at the SYNC ``delay`` s ahead (one SYNC for the whole bus)."""
        self.check()
        with self._lock:
            if self._mode is not StreamMode.BUFFERED or not (self._ipq.waiting or self._ipq.sent):
                raise CommandRejectedError(
                    self.name, "RUN", "STATE", f"nothing queued in {self._mode.value} mode"
                )
            start = self.bus.schedule_start(delay)
            self._ipq.start_cycle = start
            self._cw_scheduled = (start, CW_MODE_BIT)
            self._streaming = True

    def cut(self, t: float) -> None:
        """Drop queued records at trajectory times >= ``t``.

        Raises
        ------
        CommandRejectedError
            ``LATE``: some are in a drive's buffer and the plug-in cannot drop them.
        """
        self.check()
        j = math.ceil(t / self.period - 1e-9)
        with self._lock:
            if j < self._ipq.sent:
                keep = j - (self._ipq.sent - self._in_drive())
                dropped = all(
                    self.ip.cut(ax.ref, keep, node.read, node.write)
                    for node in self._nodes.values()
                    for ax in node.axes
                )
                if not dropped:
                    raise CommandRejectedError(
                        self.name,
                        "CUT",
                        "LATE",
                        f"records up to t = {(self._ipq.sent - 1) * self.period:.4f} s are in "
                        f"the drives' buffers and the {self.ip.name} IP buffer cannot drop them",
                    )
                self._ipq.sent = j
            self._ipq.cut(j)

    def end(self) -> None:
        """Mark the end of the queued trajectory."""
        self.check()
        with self._lock:
            self._ipq.ended = True

    # Feedback -------------------------------------------------------------------

    def poll(self) -> None:
        """Nothing to ask: the position TPDO comes every SYNC."""
        self.check()

    def feedback(self) -> tuple[Feedback, float] | None:
        """See :meth:`Controller.feedback`."""
        with self._lock:
            if any(ax.counts is None for ax in self._axes):
                return None
            return self._feedback()

    def _feedback(self) -> tuple[Feedback, float]:
        with self._lock:
            x, y = self._axes
            assert x.counts is not None and y.counts is not None
            buffered = self._mode is StreamMode.BUFFERED
            in_drive = max(0, self._in_drive()) if buffered else 0
            fb = Feedback(
                t=self.bus.cycles * self.period,
                traj_t=self._ipq.traj_t(x.ip_waiting, x.ip_waiting_cycle, self.period)
                if buffered
                else None,
                position=np.array([self.scale.metres(x.counts), self.scale.metres(y.counts)]),
                velocity=np.array([x.velocity, y.velocity]),
                state=self._drive_state(in_drive),
                faults=self._faults,
                queue=len(self._ipq.waiting) + in_drive,
                underruns=self._ipq.underruns,
            )
            return fb, min(x.counts_at, y.counts_at)

    def _drive_state(self, in_drive: int) -> DriveState:
        states = [ax.state for ax in self._axes]
        if any(s in (State402.QUICK_STOP_ACTIVE, State402.FAULT_REACTION_ACTIVE) for s in states):
            return DriveState.STOPPING
        if State402.FAULT in states:
            return DriveState.FAULT
        if any(s is not State402.OPERATION_ENABLED for s in states):
            return DriveState.DISABLED
        if self._homing:
            return DriveState.HOMING
        if self._streaming and self._mode is StreamMode.BUFFERED:
            return DriveState.ENABLED if self._ipq.finished(in_drive) else DriveState.MOVING
        return DriveState.MOVING if self._streaming else DriveState.ENABLED

    def events(self) -> list[tuple[float, Event]]:
        """See :meth:`Controller.events`."""
        with self._lock:
            out = list(self._events)
            self._events.clear()
        return out

    @property
    def stats(self) -> CanStats:
        """See :meth:`Controller.stats`."""
        return self._stats
