"""CiA 301 / CiA 402 object indices, where each axis of a node keeps them, and the EDS.

A two-axis CiA 402 node keeps axis A's profile objects at their standard
indices (0x6000-0x67FF) and axis B's at the same indices plus
:data:`AXIS_OFFSET` (0x800): controlword 0x6040 for A, 0x6840 for B
(IEC 61800-7-201, "multiple logical devices"). A single-axis node has axis A
only. :class:`AxisRef` names one axis and gives its object indices.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass
from importlib import resources

__all__ = [
    "ABORT_NO_OBJECT",
    "ABORT_NO_SUBINDEX",
    "AXIS_OFFSET",
    "CIA402_PROFILE",
    "EDS_PATH",
    "AxisRef",
    "Comm",
    "Obj",
    "OpMode",
]

ABORT_NO_OBJECT = 0x06020000
"""SDO abort (CiA 301): the object does not exist in the object dictionary."""
ABORT_NO_SUBINDEX = 0x06090011
"""SDO abort (CiA 301): the sub-index does not exist."""

AXIS_OFFSET = 0x800
"""Distance between the profile objects of consecutive axes of one node."""

CIA402_PROFILE = 402
"""Device profile number in the low 16 bits of the device type 0x1000."""

EDS_PATH = str(resources.files("hw_adapter.canopen").joinpath("data/cia402_two_axis.eds"))
"""The shipped EDS of a generic two-axis CiA 402 drive (``scripts/make_cia402_eds.py``):
the simulated drives' object dictionary, and the host's view of real drives unless a
URL gives theirs (``&eds=``)."""


class Comm(enum.IntEnum):
    """Communication objects (CiA 301), one set per node."""

    DEVICE_TYPE = 0x1000
    ERROR_REGISTER = 0x1001
    SYNC_COB_ID = 0x1005
    COMM_CYCLE_PERIOD = 0x1006
    """SYNC period the node expects, us (its SYNC-loss monitoring uses it)."""
    CONSUMER_HEARTBEAT = 0x1016
    """Sub 1: ``(host node id << 16) | time in ms`` the node watches the host's heartbeat with."""
    PRODUCER_HEARTBEAT = 0x1017
    """The node's own heartbeat period, ms."""
    IDENTITY = 0x1018
    RPDO_COMM = 0x1400
    RPDO_MAP = 0x1600
    TPDO_COMM = 0x1800
    TPDO_MAP = 0x1A00


class Obj(enum.IntEnum):
    """Profile objects of axis A (CiA 402); axis B's are these plus :data:`AXIS_OFFSET`."""

    ERROR_CODE = 0x603F
    CONTROLWORD = 0x6040
    STATUSWORD = 0x6041
    QUICK_STOP_OPTION = 0x605A
    FAULT_REACTION_OPTION = 0x605E
    MODES_OF_OPERATION = 0x6060
    MODES_DISPLAY = 0x6061
    POSITION_ACTUAL = 0x6064
    FOLLOWING_ERROR_WINDOW = 0x6065
    FOLLOWING_ERROR_TIMEOUT = 0x6066
    VELOCITY_ACTUAL = 0x606C
    MAX_TORQUE = 0x6072
    """Largest torque (force, for a linear motor), per mille of the rated value 0x6076."""
    RATED_TORQUE = 0x6076
    """Rated torque, mN m (rated force, mN, for a linear motor)."""
    TARGET_POSITION = 0x607A
    HOME_OFFSET = 0x607C
    SOFTWARE_POSITION_LIMIT = 0x607D
    """Sub 1 minimum, sub 2 maximum position, position units."""
    MAX_PROFILE_VELOCITY = 0x607F
    QUICK_STOP_DECELERATION = 0x6085
    FEED_CONSTANT = 0x6092
    """Sub 1 feed (position units), sub 2 driving-shaft revolutions."""
    HOMING_METHOD = 0x6098
    HOMING_SPEEDS = 0x6099
    VELOCITY_OFFSET = 0x60B1
    TORQUE_OFFSET = 0x60B2
    """Torque (force) feed-forward of cyclic synchronous position, INT16 per mille of 0x6076."""
    IP_SUBMODE = 0x60C0
    IP_DATA_RECORD = 0x60C1
    IP_TIME_PERIOD = 0x60C2
    """Sub 1 units, sub 2 index: the period is ``units * 10**index`` s."""
    IP_DATA_CONFIGURATION = 0x60C4
    """Sub 1 maximum buffer size, 2 actual buffer size, 3 organisation, 6 buffer clear."""
    FOLLOWING_ERROR_ACTUAL = 0x60F4
    SUPPORTED_DRIVE_MODES = 0x6502


class OpMode(enum.IntEnum):
    """Modes of operation 0x6060 / display 0x6061 used here."""

    NO_MODE = 0
    HOMING = 6
    INTERPOLATED_POSITION = 7
    CYCLIC_SYNCHRONOUS_POSITION = 8

    @property
    def supported_bit(self) -> int:
        """Bit of this mode in the supported drive modes 0x6502."""
        return {6: 1 << 5, 7: 1 << 6, 8: 1 << 7}.get(int(self), 0)


@dataclass(frozen=True, order=True)
class AxisRef:
    """One CiA 402 axis: a node and the axis's slot on it.

    Attributes
    ----------
    node : int
        CANopen node id, 1-127.
    slot : int
        0 for axis A (standard indices), 1 for axis B (+0x800).
    """

    node: int
    slot: int = 0

    def __post_init__(self) -> None:
        if not 1 <= self.node <= 127:
            raise ValueError(f"a CANopen node id is 1-127, got {self.node}")
        if self.slot not in (0, 1):
            raise ValueError(f"an axis slot is 0 (A) or 1 (B), got {self.slot}")

    def index(self, obj: Obj) -> int:
        """Object index of ``obj`` for this axis."""
        return int(obj) + self.slot * AXIS_OFFSET

    @property
    def label(self) -> str:
        """``"node 2 axis A"``."""
        return f"node {self.node} axis {'AB'[self.slot]}"
