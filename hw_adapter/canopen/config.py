"""A parsed ``canopen://`` controller URL: the bus, the nodes, the cycle (see hw_adapter.addresses).

The grammar is :mod:`hw_adapter.addresses`' (the one for every controller);
this dataclass is what it yields for CiA 402 drives and what the CANopen
modules take.
"""

from __future__ import annotations

from dataclasses import dataclass

from hw_adapter.canopen.busload import BusLoad
from hw_adapter.canopen.layout import ControllerLayout, CycleMode
from hw_adapter.controller import StreamMode

__all__ = ["CanopenAddress"]


@dataclass(frozen=True)
class CanopenAddress:
    """Three motors' CiA 402 drives on one CAN bus.

    Attributes
    ----------
    interface, channel : str
        python-can's interface name and channel.
    controllers : tuple of ControllerLayout
        Where each motor's x and y axes are (node, axis slot).
    bitrate : int
        bit/s.
    cycle_hz : float
        SYNC rate, Hz (the executions' set-point rate).
    mode : CycleMode
        ``ip`` (BUFFERED executions, the default) or ``csp`` (LIVE).
    counts_per_m : float
        Position units per metre on every axis.
    velocity_offset : bool
        Map the velocity feed-forward 0x60B1 (CSP).
    force_offset_per_n : float or None
        Units of the force feed-forward 0x60B2 per newton. None (the default):
        CiA 402's own unit, per mille of each axis's rated force 0x6076 as the
        drive reports it (``1000 / rated`` per N); 0: no force feed-forward is
        mapped (drives without 0x60B2, or a bus without room for it).
    heartbeat_ms : int
        Heartbeat period of the host and of every drive, ms.
    host_id : int
        The host's node id for its heartbeat (COB-ID 0x700 + id).
    homing_method : int or None
        Written to 0x6098 before homing (None: the drive's stored method).
    ip_buffer : str
        The interpolation-buffer plug-in (:data:`hw_adapter.canopen.ip.IP_BUFFERS`).
    eds : str or None
        EDS file of the drives (None: the generic CiA 402 one shipped here).
    simulate : bool
        Start simulated drives in-process on the (virtual) channel.
    load : BusLoad
        The bus load of this configuration (checked within 70 %).
    """

    interface: str = "virtual"
    channel: str = ""
    controllers: tuple[ControllerLayout, ...] = ()
    bitrate: int = 1_000_000
    cycle_hz: float = 250.0
    mode: CycleMode = CycleMode.IP
    counts_per_m: float = 1e7
    velocity_offset: bool = False
    force_offset_per_n: float | None = None
    heartbeat_ms: int = 50
    host_id: int = 127
    homing_method: int | None = None
    ip_buffer: str = "generic"
    eds: str | None = None
    simulate: bool = False
    load: BusLoad | None = None

    @property
    def force_offset(self) -> bool:
        """The force feed-forward 0x60B2 is mapped."""
        return self.force_offset_per_n != 0

    @property
    def simulated(self) -> bool:
        """The simulated drives start at a known position."""
        return self.simulate

    @property
    def stream_mode(self) -> StreamMode | None:
        """LIVE for ``mode=csp``, BUFFERED for ``mode=ip``."""
        return StreamMode.BUFFERED if self.mode is CycleMode.IP else StreamMode.LIVE

    @property
    def rate_hz(self) -> float | None:
        """The SYNC rate: set-points must come at it."""
        return self.cycle_hz
