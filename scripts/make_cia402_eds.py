"""Write the EDS of the generic two-axis CiA 402 drive: ``python scripts/make_cia402_eds.py``.

The file (``hw_adapter/canopen/data/cia402_two_axis.eds``) is the object
dictionary of the simulated drives and, unless a URL names the drives' own EDS
(``&eds=``), the host's view of real ones. It holds the CiA 301 communication
objects and, for axis A at the standard indices and axis B at +0x800, the CiA
402 objects the adapter uses. ``tests/hw_adapter/test_canopen_eds.py`` checks that the
shipped file is what this script writes.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

OUT = (
    Path(__file__).resolve().parents[1] / "hw_adapter" / "canopen" / "data" / "cia402_two_axis.eds"
)

BOOLEAN, INT8, INT16, INT32, UINT8, UINT16, UINT32, VSTRING = 1, 2, 3, 4, 5, 6, 7, 9
AXIS_OFFSET = 0x800

# Objects are (index, name, type, access, default, pdo) for variables and
# (index, name, "ARRAY" or "RECORD", [(sub, name, type, access, default, pdo), ...]).


def communication() -> list:
    """The CiA 301 objects: identity, SYNC, heartbeats, EMCY, four RPDOs and four TPDOs."""
    objs: list = [
        (0x1000, "Device type", UINT32, "ro", "0x00020192", False),
        (0x1001, "Error register", UINT8, "ro", "0", True),
        (0x1005, "COB-ID SYNC message", UINT32, "rw", "0x00000080", False),
        (0x1006, "Communication cycle period", UINT32, "rw", "0", False),
        (0x1008, "Manufacturer device name", VSTRING, "const", "planar-robot CiA 402 drive", False),
        (0x1014, "COB-ID EMCY", UINT32, "ro", "$NODEID+0x80", False),
        (
            0x1016,
            "Consumer heartbeat time",
            "ARRAY",
            [(1, "Consumer heartbeat time 1", UINT32, "rw", "0", False)],
        ),
        (0x1017, "Producer heartbeat time", UINT16, "rw", "0", False),
        (
            0x1018,
            "Identity object",
            "RECORD",
            [
                (1, "Vendor-ID", UINT32, "ro", "0", False),
                (2, "Product code", UINT32, "ro", "0x00000402", False),
                (3, "Revision number", UINT32, "ro", "0x00010000", False),
                (4, "Serial number", UINT32, "ro", "0", False),
            ],
        ),
    ]
    for n in range(4):
        objs.append(
            (
                0x1400 + n,
                f"RPDO{n + 1} communication parameter",
                "RECORD",
                [
                    (1, "COB-ID used by RPDO", UINT32, "rw", _cob(0x200, n), False),
                    (2, "Transmission type", UINT8, "rw", "255", False),
                    (3, "Inhibit time", UINT16, "rw", "0", False),
                    (5, "Event timer", UINT16, "rw", "0", False),
                ],
            )
        )
    for n in range(4):
        objs.append((0x1600 + n, f"RPDO{n + 1} mapping parameter", "RECORD", _mapping()))
    for n in range(4):
        objs.append(
            (
                0x1800 + n,
                f"TPDO{n + 1} communication parameter",
                "RECORD",
                [
                    (1, "COB-ID used by TPDO", UINT32, "rw", _cob(0x180, n), False),
                    (2, "Transmission type", UINT8, "rw", "255", False),
                    (3, "Inhibit time", UINT16, "rw", "0", False),
                    (5, "Event timer", UINT16, "rw", "0", False),
                    (6, "SYNC start value", UINT8, "rw", "0", False),
                ],
            )
        )
    for n in range(4):
        objs.append((0x1A00 + n, f"TPDO{n + 1} mapping parameter", "RECORD", _mapping()))
    return objs


def _cob(base: int, n: int) -> str:
    """Pre-defined COB-ID of PDO ``n + 1``, not valid (bit 31) until the host configures it."""
    return f"$NODEID+0x{0x80000000 + base + 0x100 * n:X}"


def _mapping() -> list:
    return [(i, f"Mapped object {i}", UINT32, "rw", "0", False) for i in range(1, 9)]


def axis() -> list:
    """Axis A's CiA 402 objects (axis B: the same at +0x800)."""
    return [
        (0x603F, "Error code", UINT16, "ro", "0", True),
        (0x6040, "Controlword", UINT16, "rw", "0", True),
        (0x6041, "Statusword", UINT16, "ro", "0", True),
        (0x605A, "Quick stop option code", INT16, "rw", "2", False),
        (0x605E, "Fault reaction option code", INT16, "rw", "2", False),
        (0x6060, "Modes of operation", INT8, "rw", "0", True),
        (0x6061, "Modes of operation display", INT8, "ro", "0", True),
        (0x6064, "Position actual value", INT32, "ro", "0", True),
        (0x6065, "Following error window", UINT32, "rw", "200000", False),
        (0x6066, "Following error time out", UINT16, "rw", "10", False),
        (0x606C, "Velocity actual value", INT32, "ro", "0", True),
        (0x6072, "Max torque", UINT16, "rw", "3000", True),
        (0x6076, "Motor rated torque", UINT32, "rw", "5000", False),
        (0x607A, "Target position", INT32, "rw", "0", True),
        (0x607C, "Home offset", INT32, "rw", "0", False),
        (
            0x607D,
            "Software position limit",
            "ARRAY",
            [
                (1, "Min position limit", INT32, "rw", "-2147483648", False),
                (2, "Max position limit", INT32, "rw", "2147483647", False),
            ],
        ),
        (0x607F, "Max profile velocity", UINT32, "rw", "10000000", True),
        (0x6085, "Quick stop deceleration", UINT32, "rw", "150000000", False),
        (
            0x6092,
            "Feed constant",
            "ARRAY",
            [
                (1, "Feed", UINT32, "rw", "10000000", False),
                (2, "Shaft revolutions", UINT32, "rw", "1", False),
            ],
        ),
        (0x6098, "Homing method", INT8, "rw", "19", False),
        (
            0x6099,
            "Homing speeds",
            "ARRAY",
            [
                (1, "Speed during search for switch", UINT32, "rw", "1000000", False),
                (2, "Speed during search for zero", UINT32, "rw", "100000", False),
            ],
        ),
        (0x60B1, "Velocity offset", INT32, "rw", "0", True),
        (0x60B2, "Torque offset", INT16, "rw", "0", True),
        (0x60C0, "Interpolation sub mode select", INT16, "rw", "0", False),
        (
            0x60C1,
            "Interpolation data record",
            "ARRAY",
            [(1, "Interpolation data record 1", INT32, "rw", "0", True)],
        ),
        (
            0x60C2,
            "Interpolation time period",
            "RECORD",
            [
                (1, "Interpolation time period value", UINT8, "rw", "2", False),
                (2, "Interpolation time index", INT8, "rw", "-3", False),
            ],
        ),
        (
            0x60C4,
            "Interpolation data configuration",
            "RECORD",
            [
                (1, "Maximum buffer size", UINT32, "ro", "64", False),
                (2, "Actual buffer size", UINT32, "ro", "0", True),
                (3, "Buffer organisation", UINT8, "rw", "0", False),
                (4, "Buffer position", UINT16, "rw", "0", False),
                (5, "Size of data record", UINT8, "rw", "4", False),
                (6, "Buffer clear", UINT8, "rw", "0", False),
            ],
        ),
        (0x60F4, "Following error actual value", INT32, "ro", "0", True),
        (0x6502, "Supported drive modes", UINT32, "ro", "0x000000E0", False),
    ]


def _shift(obj: tuple, offset: int, suffix: str) -> tuple:
    if obj[2] in ("ARRAY", "RECORD"):
        subs = [(sub[0], sub[1] + suffix, *sub[2:]) for sub in obj[3]]
        return (obj[0] + offset, obj[1] + suffix, obj[2], subs)
    return (obj[0] + offset, obj[1] + suffix, *obj[2:])


def _var_lines(name: str, dtype: int, access: str, default: str, pdo: bool) -> list[str]:
    return [
        f"ParameterName={name}",
        "ObjectType=0x7",
        f"DataType=0x{dtype:04X}",
        f"AccessType={access}",
        f"DefaultValue={default}",
        f"PDOMapping={int(pdo)}",
    ]


def render() -> str:
    """The EDS text."""
    objects = communication()
    objects += axis()
    objects += [_shift(o, AXIS_OFFSET, " (axis B)") for o in axis()]
    objects.sort(key=lambda o: o[0])
    lines = [
        "; Generated by scripts/make_cia402_eds.py; edit the script, not this file.",
        "[FileInfo]",
        "FileName=cia402_two_axis.eds",
        "FileVersion=1",
        "FileRevision=0",
        "EDSVersion=4.0",
        "Description=Generic two-axis CiA 402 drive (axis B at +0x800), planar-robot",
        "CreatedBy=planar-robot",
        "",
        "[DeviceInfo]",
        "VendorName=planar-robot",
        "VendorNumber=0",
        "ProductName=Generic two-axis CiA 402 drive",
        "ProductNumber=0x402",
        "RevisionNumber=0x10000",
        "BaudRate_125=1",
        "BaudRate_250=1",
        "BaudRate_500=1",
        "BaudRate_1000=1",
        "SimpleBootUpMaster=0",
        "SimpleBootUpSlave=1",
        "Granularity=8",
        "DynamicChannelsSupported=0",
        "GroupMessaging=0",
        "NrOfRXPDO=4",
        "NrOfTXPDO=4",
        "LSS_Supported=0",
        "",
        "[DummyUsage]",
        *[f"Dummy{i:04d}=0" for i in range(1, 8)],
        "",
    ]
    for obj in objects:
        index, name = obj[0], obj[1]
        if obj[2] in ("ARRAY", "RECORD"):
            subs = obj[3]
            top = max(s[0] for s in subs)
            # A PDO mapping's sub-index 0 is the number of mapped objects, written by the host.
            mapping = 0x1600 <= index < 0x1800 or 0x1A00 <= index < 0x1C00
            sub0 = (
                ("Number of mapped objects", UINT8, "rw", "0", False)
                if mapping
                else ("Highest sub-index supported", UINT8, "ro", f"{top}", False)
            )
            lines += [
                f"[{index:04X}]",
                f"ParameterName={name}",
                f"ObjectType={'0x8' if obj[2] == 'ARRAY' else '0x9'}",
                f"SubNumber={len(subs) + 1}",
                "",
                f"[{index:04X}sub0]",
                *_var_lines(*sub0),
                "",
            ]
            for sub, sname, dtype, access, default, pdo in subs:
                lines += [f"[{index:04X}sub{sub:X}]"]
                lines += _var_lines(sname, dtype, access, default, pdo)
                lines += [""]
        else:
            _, _, dtype, access, default, pdo = obj
            lines += [f"[{index:04X}]", *_var_lines(name, dtype, access, default, pdo), ""]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    """Write (or with ``--check`` compare) the EDS."""
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--check", action="store_true", help="fail if the file differs")
    args = ap.parse_args(argv)
    text = render()
    if args.check:
        if OUT.read_text() != text:
            print(f"{OUT} differs from what the script writes", file=sys.stderr)
            return 1
        return 0
    OUT.write_text(text)
    print(OUT)
    return 0


if __name__ == "__main__":
    sys.exit(main())
