"""Which node carries which motor axis, and the PDO mapping every node gets.

A motor's two axes (x, y) are either the two axes of one node (A and B, the
default) or axis A of two single-axis nodes. Every node gets the same PDO
set, packed with the objects of each of its axes (two INT32 fill one 8-byte
PDO):

========  ==================================  =====================  ===================
PDO       objects (per axis)                  transmission           sent
========  ==================================  =====================  ===================
RPDO1     target position 0x607A              synchronous (1)        every cycle, CSP
          (+ force offset 0x60B2 if it fits)
RPDO1     force offset 0x60B2                 synchronous (1)        every cycle, IP
RPDO2     controlword 0x6040                  asynchronous (255)     on change
RPDO3     velocity offset 0x60B1              synchronous (1)        every cycle, CSP, if mapped
RPDO4     force offset 0x60B2                 synchronous (1)        every cycle, CSP, if it
                                                                     does not fit in RPDO1
RPDO4     interpolation record 0x60C1:01      asynchronous (255)     one per cycle, IP
TPDO1     position actual 0x6064              synchronous (1)        every SYNC
TPDO2     statusword 0x6041                   on change (255)        on change, 100 ms refresh
TPDO3     following error 0x60F4              every n-th SYNC        about 50 Hz
TPDO4     IP plug-in status (0x60C4:02)       synchronous (1)        every SYNC, IP only
========  ==================================  =====================  ===================

The force (torque) offset 0x60B2 is an INT16 per axis, mapped unless the URL
says ``force_offset_per_n=0``. A single-axis node carries it beside its target
in RPDO1 (4 + 2 bytes); a two-axis node's targets fill RPDO1, so its two
offsets (4 bytes) take RPDO4, free in CSP. In IP the records go ahead of time
(RPDO4) while the offset is the one of the record the drive takes at the
next SYNC, so it travels synchronously in RPDO1, free in IP. No PDO exceeds
8 bytes.

The same table feeds the SDO configuration (:mod:`~hw_adapter.canopen.setup`)
and the bus-load check (:mod:`~hw_adapter.canopen.busload`), so the load
judged is the load mapped.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass

from hw_adapter.canopen.objects import AXIS_OFFSET, AxisRef, Obj

__all__ = [
    "FOLLOWING_ERROR_RATE_HZ",
    "IP_STATUS",
    "PDO_BITS",
    "STATUS_EVENT_TIMER_MS",
    "STATUS_INHIBIT_100US",
    "ControllerLayout",
    "CycleMode",
    "PdoSpec",
    "node_pdos",
]

PDO_BITS = 64
"""A classical CAN frame, hence a PDO, carries at most 8 bytes."""
STATUS_EVENT_TIMER_MS = 100
"""TPDO2 (statuswords) is sent on every change and at least this often, ms."""
STATUS_INHIBIT_100US = 10
"""Shortest time between two TPDO2, in 100 us (1 ms)."""
FOLLOWING_ERROR_RATE_HZ = 50.0
"""About how often TPDO3 (following errors) is sent, Hz."""
IP_STATUS = (int(Obj.IP_DATA_CONFIGURATION), 2)
"""The generic IP plug-in's status object: actual buffer size (0x60C4:02)."""


class CycleMode(enum.StrEnum):
    """How set-points travel (the URL's ``mode``)."""

    CSP = "csp"
    """Cyclic synchronous position (mode 8): one target per SYNC, the stream's LIVE mode."""
    IP = "ip"
    """Interpolated position (mode 7): records queued ahead, the stream's BUFFERED mode."""


@dataclass(frozen=True)
class ControllerLayout:
    """Where one motor's axes are on the bus.

    Attributes
    ----------
    x, y : AxisRef
        The axis driving the motor along N's x and y.
    """

    x: AxisRef
    y: AxisRef

    @classmethod
    def two_axis(cls, node: int) -> ControllerLayout:
        """One node: x on axis A, y on axis B."""
        return cls(AxisRef(node, 0), AxisRef(node, 1))

    @classmethod
    def single_axis(cls, node_x: int, node_y: int) -> ControllerLayout:
        """Two single-axis nodes."""
        return cls(AxisRef(node_x, 0), AxisRef(node_y, 0))

    @property
    def axes(self) -> tuple[AxisRef, AxisRef]:
        """``(x, y)``."""
        return (self.x, self.y)

    @property
    def nodes(self) -> tuple[int, ...]:
        """Node ids, in order, without repeats."""
        return tuple(dict.fromkeys(a.node for a in self.axes))

    def slots(self, node: int) -> tuple[int, ...]:
        """The axis slots this controller uses on ``node``."""
        return tuple(a.slot for a in self.axes if a.node == node)

    @property
    def label(self) -> str:
        """``"node 1"`` or ``"nodes 1, 2"``."""
        ns = self.nodes
        return f"node {ns[0]}" if len(ns) == 1 else "nodes " + ", ".join(map(str, ns))


@dataclass(frozen=True)
class PdoSpec:
    """One PDO of one node.

    Attributes
    ----------
    direction : str
        ``"rx"`` (host to node, RPDO) or ``"tx"`` (node to host, TPDO).
    number : int
        1-4 (RPDO1 is 0x1400/0x1600, COB-ID 0x200 + node).
    entries : tuple of (index, subindex, bits)
        Mapped objects in order.
    trans_type : int
        Transmission type (1: every SYNC, n: every n-th SYNC, 254/255: event).
    per_cycle : float
        Frames per SYNC cycle while the PDO is in use (for the bus load).
    per_second : float
        Frames per second besides ``per_cycle`` (event refreshes).
    modes : frozenset of CycleMode
        The modes in which the PDO carries traffic.
    event_timer_ms, inhibit_100us : int
        TPDO event timer and inhibit time (0: none).
    """

    direction: str
    number: int
    entries: tuple[tuple[int, int, int], ...]
    trans_type: int
    per_cycle: float
    per_second: float
    modes: frozenset[CycleMode]
    event_timer_ms: int = 0
    inhibit_100us: int = 0

    @property
    def data_bytes(self) -> int:
        """Payload length, bytes."""
        return math.ceil(sum(bits for _, _, bits in self.entries) / 8)

    def cob_id(self, node: int) -> int:
        """The pre-defined connection set's COB-ID of this PDO on ``node``."""
        base = 0x200 if self.direction == "rx" else 0x180
        return base + (self.number - 1) * 0x100 + node


_BOTH = frozenset(CycleMode)


def node_pdos(
    slots: tuple[int, ...],
    rate_hz: float,
    velocity_offset: bool = False,
    ip_status: tuple[int, int] | None = IP_STATUS,
    force_offset: bool = False,
) -> tuple[PdoSpec, ...]:
    """The PDO set of a node whose axis slots ``slots`` (e.g. ``(0, 1)``) are in use.

    Parameters
    ----------
    slots : tuple of int
        Axis slots carried by this node, in the order their objects are packed.
    rate_hz : float
        SYNC rate, Hz.
    velocity_offset : bool
        Map RPDO3 (velocity feed-forward 0x60B1).
    ip_status : (index, subindex) or None
        The interpolation buffer status object of axis A (the IP plug-in's), or
        None when the plug-in reports none.
    force_offset : bool
        Map the force feed-forward 0x60B2 (CSP and IP; see the module docstring).
    """

    def per_axis(obj: int, sub: int = 0, bits: int = 32) -> tuple[tuple[int, int, int], ...]:
        return tuple((int(obj) + s * AXIS_OFFSET, sub, bits) for s in slots)

    every_n = max(1, min(240, round(rate_hz / FOLLOWING_ERROR_RATE_HZ)))
    status_rate = 1000.0 / STATUS_EVENT_TIMER_MS
    csp = frozenset({CycleMode.CSP})
    ip = frozenset({CycleMode.IP})
    targets = per_axis(Obj.TARGET_POSITION)
    offsets = per_axis(Obj.TORQUE_OFFSET, bits=16) if force_offset else ()
    beside = sum(bits for *_, bits in targets + offsets) <= PDO_BITS
    pdos = [
        PdoSpec("rx", 1, targets + offsets if beside else targets, 1, 1.0, 0.0, csp),
        PdoSpec("rx", 2, per_axis(Obj.CONTROLWORD, bits=16), 255, 0.0, status_rate, _BOTH),
        PdoSpec("rx", 4, per_axis(Obj.IP_DATA_RECORD, 1), 255, 1.0, 0.0, ip),
        PdoSpec("tx", 1, per_axis(Obj.POSITION_ACTUAL), 1, 1.0, 0.0, _BOTH),
        PdoSpec(
            "tx",
            2,
            per_axis(Obj.STATUSWORD, bits=16),
            255,
            0.0,
            status_rate,
            _BOTH,
            event_timer_ms=STATUS_EVENT_TIMER_MS,
            inhibit_100us=STATUS_INHIBIT_100US,
        ),
        PdoSpec("tx", 3, per_axis(Obj.FOLLOWING_ERROR_ACTUAL), every_n, 1.0 / every_n, 0.0, _BOTH),
    ]
    if velocity_offset:
        pdos.append(PdoSpec("rx", 3, per_axis(Obj.VELOCITY_OFFSET), 1, 1.0, 0.0, csp))
    if offsets:
        if not beside:
            pdos.append(PdoSpec("rx", 4, offsets, 1, 1.0, 0.0, csp))
        pdos.append(PdoSpec("rx", 1, offsets, 1, 1.0, 0.0, ip))
    if ip_status is not None:
        pdos.append(PdoSpec("tx", 4, per_axis(ip_status[0], ip_status[1]), 1, 1.0, 0.0, ip))
    return tuple(sorted(pdos, key=lambda p: (p.direction, p.number, sorted(p.modes))))
