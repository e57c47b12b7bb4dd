"""The CAN bus load of a configuration, and the check that refuses one above 70 %.

A classical CAN data frame with an 11-bit identifier and ``n`` data bytes is
``44 + 8 n`` bits from start of frame to end of frame, plus 3 bits of
inter-frame space: ``47 + 8 n`` bits nominal. Bit stuffing (a complement bit
after five equal ones, over the ``34 + 8 n`` bits from start of frame to the
CRC) adds at worst ``floor((34 + 8 n - 1) / 4)`` bits (Davis, Burns, Bril and
Lukkien, "Controller Area Network (CAN) schedulability analysis", Real-Time
Systems 35, 2007, eq. 2). An 8-byte frame is 111 bits nominal, 135 at worst.

The load is the bits per second of every frame the configuration sends
(SYNC, the mapped PDOs at their rates, the heartbeats in both directions)
over the bit rate. It is judged on the worst-case stuffing figure, the one
that holds whatever the data: CiA recommends at most 70 % on industrial
networks. The virtual bus of the tests models neither arbitration nor load,
so this arithmetic is the only check the tests can make of it.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from hw_adapter.canopen.layout import IP_STATUS, ControllerLayout, CycleMode, PdoSpec, node_pdos

__all__ = [
    "MAX_LOAD",
    "BusLoad",
    "BusLoadError",
    "Traffic",
    "bus_load",
    "check_bus",
    "frame_bits",
    "max_rate",
    "node_specs",
]

MAX_LOAD = 0.70
"""Largest accepted worst-case load, fraction of the bit rate (CiA's guideline)."""


def frame_bits(data_bytes: int, worst_case: bool = False) -> int:
    """Bits one standard-identifier data frame takes on the bus, inter-frame space included.

    Parameters
    ----------
    data_bytes : int
        0-8.
    worst_case : bool
        Include the most stuff bits the frame can carry.
    """
    if not 0 <= data_bytes <= 8:
        raise ValueError(f"a classical CAN frame carries 0-8 bytes, not {data_bytes}")
    bits = 47 + 8 * data_bytes
    if worst_case:
        bits += (34 + 8 * data_bytes - 1) // 4
    return bits


@dataclass(frozen=True)
class Traffic:
    """One kind of frame on the bus.

    Attributes
    ----------
    name : str
        E.g. ``"SYNC"``, ``"RPDO1 node 2"``.
    data_bytes : int
    per_second : float
        Frames per second.
    """

    name: str
    data_bytes: int
    per_second: float

    def bits_per_second(self, worst_case: bool) -> float:
        """Bus time this traffic takes, bit/s."""
        return self.per_second * frame_bits(self.data_bytes, worst_case)


@dataclass(frozen=True)
class BusLoad:
    """The load of one configuration.

    Attributes
    ----------
    bitrate : int
        bit/s.
    traffic : tuple of Traffic
    """

    bitrate: int
    traffic: tuple[Traffic, ...]

    @property
    def nominal(self) -> float:
        """Fraction of the bit rate without stuff bits."""
        return sum(t.bits_per_second(False) for t in self.traffic) / self.bitrate

    @property
    def worst_case(self) -> float:
        """Fraction of the bit rate with the most stuff bits (the judged figure)."""
        return sum(t.bits_per_second(True) for t in self.traffic) / self.bitrate

    def describe(self) -> str:
        """``"47.9 % worst case (39.8 % nominal) of 1000 kbit/s"``."""
        return (
            f"{self.worst_case * 100:.1f} % worst case ({self.nominal * 100:.1f} % nominal) "
            f"of {self.bitrate / 1000:g} kbit/s"
        )


class BusLoadError(ValueError):
    """A configuration would load the bus beyond :data:`MAX_LOAD`.

    Attributes
    ----------
    load : BusLoad
    limit : float
        The largest accepted worst-case load, fraction.
    alternatives : tuple of str
        Configurations that fit, in words.
    """

    def __init__(self, load: BusLoad, limit: float, alternatives: tuple[str, ...]) -> None:
        self.load = load
        self.limit = limit
        self.alternatives = alternatives
        super().__init__(
            f"the CAN bus would be loaded {load.describe()}, beyond the {limit * 100:.0f} % "
            f"CiA recommends; instead: " + "; or ".join(alternatives)
        )


def bus_load(
    nodes: Sequence[tuple[int, Sequence[PdoSpec]]],
    mode: CycleMode,
    rate_hz: float,
    bitrate: int,
    heartbeat_s: float,
) -> BusLoad:
    """The traffic of SYNC, the PDOs in use in ``mode`` and the heartbeats.

    Parameters
    ----------
    nodes : sequence of (node id, PDO specs)
    mode : CycleMode
    rate_hz : float
        SYNC rate, Hz.
    bitrate : int
        bit/s.
    heartbeat_s : float
        Heartbeat period of every node and of the host, s.
    """
    if not (math.isfinite(rate_hz) and rate_hz > 0):
        raise ValueError(f"the cycle rate must be positive, got {rate_hz}")
    traffic = [Traffic("SYNC", 0, rate_hz), Traffic("host heartbeat", 1, 1.0 / heartbeat_s)]
    for node, pdos in nodes:
        traffic.append(Traffic(f"heartbeat node {node}", 1, 1.0 / heartbeat_s))
        for p in pdos:
            if mode not in p.modes:
                continue
            rate = p.per_cycle * rate_hz + p.per_second
            name = f"{'R' if p.direction == 'rx' else 'T'}PDO{p.number} node {node}"
            traffic.append(Traffic(name, p.data_bytes, rate))
    return BusLoad(bitrate, tuple(traffic))


def max_rate(
    nodes: Sequence[tuple[int, Sequence[PdoSpec]]],
    mode: CycleMode,
    bitrate: int,
    heartbeat_s: float,
    limit: float = MAX_LOAD,
) -> float:
    """The highest SYNC rate whose worst-case load stays within ``limit``, Hz (0 if none).

    With the PDO specs fixed the load is affine in the rate: ``a * rate + b``.
    """
    one = bus_load(nodes, mode, 1.0, bitrate, heartbeat_s).worst_case
    two = bus_load(nodes, mode, 2.0, bitrate, heartbeat_s).worst_case
    a, b = two - one, 2 * one - two
    return max(0.0, (limit - b) / a)


def node_specs(
    controllers: Sequence[ControllerLayout],
    rate_hz: float,
    velocity_offset: bool,
    ip_status: tuple[int, int] | None,
    force_offset: bool = False,
) -> list[tuple[int, tuple[PdoSpec, ...]]]:
    """``(node, PDO specs)`` of every node the controllers use, in node order."""
    slots: dict[int, list[int]] = {}
    for c in controllers:
        for a in c.axes:
            slots.setdefault(a.node, []).append(a.slot)
    return [
        (n, node_pdos(tuple(sorted(s)), rate_hz, velocity_offset, ip_status, force_offset))
        for n, s in sorted(slots.items())
    ]


def check_bus(
    controllers: Sequence[ControllerLayout],
    mode: CycleMode,
    rate_hz: float,
    bitrate: int,
    heartbeat_s: float,
    velocity_offset: bool = False,
    ip_status: tuple[int, int] | None = IP_STATUS,
    limit: float = MAX_LOAD,
    force_offset: bool = False,
) -> BusLoad:
    """The load of a configuration; refused above ``limit`` with the alternatives that fit.

    Raises
    ------
    BusLoadError
        The worst-case load exceeds ``limit``; ``alternatives`` name a lower
        rate, the interpolated-position mode, no force offset and one bus per
        controller, each with its load.
    """

    def specs_at(
        rate: float, some: Sequence[ControllerLayout] = controllers, offsets: bool = force_offset
    ) -> list[tuple[int, tuple[PdoSpec, ...]]]:
        return node_specs(some, rate, velocity_offset, ip_status, offsets)

    specs = specs_at(rate_hz)
    load = bus_load(specs, mode, rate_hz, bitrate, heartbeat_s)
    if load.worst_case <= limit:
        return load
    alternatives = []
    top = math.floor(max_rate(specs, mode, bitrate, heartbeat_s, limit))
    while top >= 1:
        # The PDOs sent every n-th SYNC take another n at another rate: step down to fit.
        lower = bus_load(specs_at(top), mode, top, bitrate, heartbeat_s)
        if lower.worst_case <= limit:
            alternatives.append(f"rate_hz={top} or lower ({lower.describe()})")
            break
        top -= 1
    if mode is CycleMode.CSP and ip_status is not None:
        ip_rate = min(rate_hz, 100.0)
        ip = bus_load(specs_at(ip_rate), CycleMode.IP, ip_rate, bitrate, heartbeat_s)
        alternatives.append(f"buffered mode, mode=ip&rate_hz={ip_rate:g} ({ip.describe()})")
    if force_offset:
        bare = bus_load(specs_at(rate_hz, offsets=False), mode, rate_hz, bitrate, heartbeat_s)
        if bare.worst_case <= limit:
            alternatives.append(f"no force feed-forward, force_offset_per_n=0 ({bare.describe()})")
    if len(controllers) > 1:
        one = bus_load(specs_at(rate_hz, controllers[:1]), mode, rate_hz, bitrate, heartbeat_s)
        alternatives.append(f"one bus per controller ({one.describe()} each)")
    raise BusLoadError(load, limit, tuple(alternatives))
