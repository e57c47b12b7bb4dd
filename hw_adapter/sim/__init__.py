"""A simulated two-axis controller speaking the line protocol (docs/protocol.md).

:class:`SimController` is one controller (drive dynamics, watchdog, buffered
queue, controlled stops, faults on demand); :class:`SimRack` runs several on one
real-time clock thread and serves them in-process, over loopback TCP or on
pseudo-terminals. ``python -m hw_adapter.sim --tcp 127.0.0.1:0`` runs a rack as
its own process and prints where each controller listens.
"""

from hw_adapter.sim.dynamics import AxisPair, DriveParams
from hw_adapter.sim.engine import SimController, SimSnapshot
from hw_adapter.sim.rack import SimRack

__all__ = ["AxisPair", "DriveParams", "SimController", "SimRack", "SimSnapshot"]
