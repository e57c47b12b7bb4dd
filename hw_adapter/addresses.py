"""Controller URLs: the one grammar of ``PLANAR_CONTROLLER``, ``hw_adapter.connect`` and the CLI.

::

    mock                                     the simulator, in a child process ("sim" is the same)
    tcp://HOST:PORT,tcp://HOST:PORT,...      three line-protocol controllers, motor 0, 1, 2
    serial:///dev/ttyX,serial:///dev/ttyY,...
    canopen://INTERFACE/CHANNEL?nodes=1,2,3[&bitrate=1000000][&mode=ip|csp][&rate_hz=250]
              [&counts_per_m=1e7][&force_offset_per_n=N][&velocity_offset=0|1]
              [&heartbeat_ms=50][&host_id=127][&homing_method=N][&ip_buffer=generic]
              [&eds=/path/drive.eds][&simulate=1]

Line-protocol lists have three comma-separated items; an item without a
scheme takes the previous item's (``tcp://h:4001,h:4002,h:4003``).

CANopen: ``INTERFACE`` is a python-can interface name (``socketcan``,
``pcan``, ``kvaser``, ``virtual``, ...), ``CHANNEL`` its channel
(``can0``; percent-encoded if it holds ``?`` or ``&``; ``slcan//dev/ttyACM0``
for a device path). ``nodes`` names the three motors' drives in motor
order: ``N`` is one two-axis node (x on axis A, y on axis B at +0x800),
``N:M`` two single-axis nodes (x on ``N``, y on ``M``). ``mode=ip``, the
default, streams BUFFERED executions in interpolated position (records are
queued ahead of the drives, so a stalled execution loop does not starve them);
``mode=csp`` streams LIVE ones in cyclic synchronous position (one target
per SYNC), for drives or cells that need it. ``rate_hz`` is the SYNC rate,
which is also the executions' set-point rate: 250 Hz by default in ``ip``,
500 Hz in ``csp`` (three two-axis nodes with the force feed-forward then load
a 1 Mbit/s bus 42 % and 61 % worst case). ``counts_per_m`` is the position
unit (1e7 per metre, 0.1 um). ``force_offset_per_n`` is the unit of the force
feed-forward 0x60B2 per newton: by default CiA 402's per mille of each
axis's rated force 0x6076 as the drive reports it; ``0`` maps no force
feed-forward. ``ip_buffer`` names the drive family's
interpolation-buffer plug-in (:mod:`hw_adapter.canopen.ip`). ``simulate=1``
(``virtual`` only) starts the project's simulated CiA 402 drives in-process on that channel. A
configuration that would load the bus beyond 70 % is refused
(:mod:`hw_adapter.canopen.busload`).
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from pathlib import Path
from urllib.parse import parse_qsl, unquote, urlsplit

from hw_adapter.canopen.config import CanopenAddress
from hw_adapter.controller import StreamMode

__all__ = [
    "CanopenAddress",
    "ControllerAddress",
    "ControllerUrlError",
    "LineAddress",
    "LineEndpoint",
    "MockAddress",
    "parse_controller_url",
    "parse_line_endpoint",
]

MOCK_NAMES = ("mock", "sim")
LINE_SCHEMES = ("tcp", "serial")
CAN_BITRATES = (10_000, 20_000, 50_000, 125_000, 250_000, 500_000, 800_000, 1_000_000)
"""The CiA 301 bit rates, bit/s."""
_GRAMMAR = (
    "'mock', 'sim', three tcp://host:port or serial:///dev/ttyX addresses, or "
    "canopen://<interface>/<channel>?nodes=1,2,3"
)


class ControllerUrlError(ValueError):
    """A controller URL does not follow the grammar of :mod:`hw_adapter.addresses`.

    Attributes
    ----------
    url : str
    part : str
        The offending part (an item, a parameter), or ``""`` for the whole URL.
    """

    def __init__(self, url: str, part: str, message: str) -> None:
        where = f" ({part!r})" if part and part != url else ""
        super().__init__(f"controller {url!r}{where}: {message}")
        self.url = url
        self.part = part


@dataclass(frozen=True)
class _Address:
    """What every controller address tells its users."""

    @property
    def simulated(self) -> bool:
        """Simulated controllers, whose position is known at start (homed by the service)."""
        return True

    @property
    def stream_mode(self) -> StreamMode | None:
        """The streaming mode the controllers are set up for (None: either)."""
        return None

    @property
    def rate_hz(self) -> float | None:
        """The set-point rate the controllers need (None: any)."""
        return None


@dataclass(frozen=True)
class MockAddress(_Address):
    """The simulator behind the line protocol (in a child process: ``mock_process_driver``)."""


@dataclass(frozen=True)
class LineEndpoint:
    """One line-protocol controller.

    Attributes
    ----------
    scheme : str
        ``"tcp"`` or ``"serial"``.
    host : str
        TCP host (``""`` for serial).
    port : int
        TCP port (0 for serial).
    device : str
        Serial device path (``""`` for TCP).
    """

    scheme: str
    host: str = ""
    port: int = 0
    device: str = ""

    def __str__(self) -> str:
        if self.scheme == "serial":
            return f"serial://{self.device}"
        return f"tcp://{self.host}:{self.port}"


@dataclass(frozen=True)
class LineAddress(_Address):
    """Three line-protocol controllers (docs/protocol.md), motor 0, 1, 2.

    Attributes
    ----------
    endpoints : tuple of LineEndpoint
    """

    endpoints: tuple[LineEndpoint, ...] = ()

    @property
    def simulated(self) -> bool:
        """Real (or separately simulated) controllers: homing is the operator's."""
        return False


ControllerAddress = MockAddress | LineAddress | CanopenAddress


def parse_controller_url(url: str) -> ControllerAddress:
    """Parse a controller URL (see the module docstring).

    Raises
    ------
    ControllerUrlError
        Not in the grammar; the message names the part and the rule.
    hw_adapter.canopen.busload.BusLoadError
        A CANopen configuration beyond 70 % bus load (with the alternatives).
    """
    text = url.strip()
    if text in MOCK_NAMES:
        return MockAddress()
    if text.startswith("canopen:"):
        return _parse_canopen(url, text)
    return _parse_line(url, text)


def parse_line_endpoint(item: str, url: str = "", scheme: str = "") -> LineEndpoint:
    """One line-protocol controller, ``tcp://host:port`` or ``serial:///dev/ttyX``.

    Parameters
    ----------
    item : str
    url : str
        The whole URL, for messages (``item`` by default).
    scheme : str
        The scheme of an ``item`` without one (the previous item's in a list).

    Raises
    ------
    ControllerUrlError
    """
    url = url or item
    if "://" in item:
        scheme, _, rest = item.partition("://")
    elif scheme:
        rest = item
    else:
        raise ControllerUrlError(url, item, f"the controller is {_GRAMMAR}")
    if scheme == "serial":
        if not rest.startswith("/"):
            raise ControllerUrlError(url, item, "a serial controller is serial:///dev/ttyX")
        return LineEndpoint("serial", device=rest)
    if scheme == "tcp":
        host, port = _tcp_host_port(url, item, rest)
        return LineEndpoint("tcp", host=host, port=port)
    raise ControllerUrlError(url, item, f"the controller is {_GRAMMAR}")


def _tcp_host_port(url: str, item: str, rest: str) -> tuple[str, int]:
    """The host and port of a TCP controller (``rest``: ``host:port``); what is wrong, if not.

    Raises
    ------
    ControllerUrlError
        No host, no port, a port that is not a number, or one outside 1-65535.
    """
    host, colon, port = rest.rpartition(":")

    def refused(what: str) -> ControllerUrlError:
        return ControllerUrlError(url, item, f"{what}; a TCP controller is tcp://host:port")

    if not colon or not port:
        raise refused("the port is missing")
    if not host:
        raise refused("the host is missing")
    if not (port.isascii() and port.isdigit()):
        raise refused(f"port {port!r} is not a number")
    if not 0 < int(port) < 65536:
        raise refused(f"port {port} is out of range 1-65535")
    return host, int(port)


def _parse_line(url: str, text: str) -> LineAddress:
    endpoints: list[LineEndpoint] = []
    scheme = ""
    for item in (p.strip() for p in text.split(",")):
        endpoints.append(parse_line_endpoint(item, url, scheme))
        scheme = endpoints[-1].scheme
    if len(endpoints) != 3:
        raise ControllerUrlError(
            url,
            "",
            "the robot has three controllers (one per motor): give three comma-separated "
            f"addresses, not {len(endpoints)}",
        )
    return LineAddress(endpoints=tuple(endpoints))


DEFAULT_RATE_HZ = {"ip": 250.0, "csp": 500.0}
"""The SYNC rate by mode when the URL gives none, Hz (what fits the bus with room: the
module docstring)."""
_NODE = re.compile(r"^(\d{1,3})(?::(\d{1,3}))?$")
_PARAMS = (
    "nodes",
    "bitrate",
    "rate_hz",
    "mode",
    "counts_per_m",
    "force_offset_per_n",
    "velocity_offset",
    "heartbeat_ms",
    "host_id",
    "homing_method",
    "ip_buffer",
    "eds",
    "simulate",
)


def _parse_canopen(url: str, text: str) -> CanopenAddress:
    import can

    from hw_adapter.canopen.busload import check_bus
    from hw_adapter.canopen.ip import IP_BUFFERS
    from hw_adapter.canopen.layout import ControllerLayout, CycleMode

    parts = urlsplit(text)
    if parts.scheme != "canopen" or not parts.netloc:
        raise ControllerUrlError(
            url, "", "a CANopen bus is canopen://<python-can interface>/<channel>?nodes=1,2,3"
        )
    interface = parts.netloc
    if interface not in can.interfaces.VALID_INTERFACES:
        raise ControllerUrlError(
            url,
            interface,
            "not a python-can interface; one of " + ", ".join(sorted(can.VALID_INTERFACES)),
        )
    channel = unquote(parts.path[1:])
    if not channel:
        raise ControllerUrlError(url, "", "the channel is missing: canopen://<interface>/<channel>")
    pairs = parse_qsl(parts.query, keep_blank_values=True, strict_parsing=False)
    params: dict[str, str] = {}
    for key, value in pairs:
        if key not in _PARAMS:
            raise ControllerUrlError(url, key, "unknown parameter; known: " + ", ".join(_PARAMS))
        if key in params:
            raise ControllerUrlError(url, key, "given twice")
        params[key] = value

    def number(key: str, default: float, lo: float, hi: float) -> float:
        raw = params.get(key)
        if raw is None:
            return default
        try:
            x = float(raw)
        except ValueError:
            raise ControllerUrlError(url, f"{key}={raw}", "not a number") from None
        if not (math.isfinite(x) and lo <= x <= hi):
            raise ControllerUrlError(url, f"{key}={raw}", f"must be within [{lo:g}, {hi:g}]")
        return x

    def integer(key: str, default: int, lo: int, hi: int) -> int:
        x = number(key, default, lo, hi)
        if x != int(x):
            raise ControllerUrlError(url, f"{key}={params[key]}", "must be an integer")
        return int(x)

    def flag(key: str) -> bool:
        raw = params.get(key, "0")
        if raw not in ("0", "1"):
            raise ControllerUrlError(url, f"{key}={raw}", "must be 0 or 1")
        return raw == "1"

    if "nodes" not in params:
        raise ControllerUrlError(url, "", "nodes=... is required (one entry per motor: 1,2,3)")
    layouts: list[ControllerLayout] = []
    for item in params["nodes"].split(","):
        m = _NODE.match(item.strip())
        ids = [int(g) for g in m.groups() if g is not None] if m else []
        if not ids or not all(1 <= i <= 127 for i in ids):
            raise ControllerUrlError(
                url, f"nodes={params['nodes']}", f"{item!r} is not a node id 1-127 or a pair N:M"
            )
        layouts.append(
            ControllerLayout.two_axis(ids[0])
            if len(ids) == 1
            else ControllerLayout.single_axis(ids[0], ids[1])
        )
    if len(layouts) != 3:
        raise ControllerUrlError(
            url,
            f"nodes={params['nodes']}",
            f"the robot has three motors: give three entries, not {len(layouts)}",
        )
    nodes = [n for c in layouts for n in c.nodes]
    if len(nodes) != len(set(nodes)) or any(c.x == c.y for c in layouts):
        raise ControllerUrlError(url, f"nodes={params['nodes']}", "a node is named twice")
    bitrate = integer("bitrate", 1_000_000, 10_000, 1_000_000)
    if bitrate not in CAN_BITRATES:
        rates = ", ".join(map(str, CAN_BITRATES))
        raise ControllerUrlError(url, f"bitrate={bitrate}", f"not a CiA 301 bit rate: {rates}")
    mode_raw = params.get("mode", CycleMode.IP.value)
    try:
        mode = CycleMode(mode_raw)
    except ValueError:
        raise ControllerUrlError(url, f"mode={mode_raw}", "must be csp or ip") from None
    rate = number("rate_hz", DEFAULT_RATE_HZ[mode], 1.0, 8000.0)
    if abs(1e6 / rate - round(1e6 / rate)) > 1e-6:
        raise ControllerUrlError(
            url, f"rate_hz={params['rate_hz']}", "the period must be a whole number of us"
        )
    heartbeat_ms = integer("heartbeat_ms", 50, 1, 10_000)
    host_id = integer("host_id", 127, 1, 127)
    if host_id in nodes:
        raise ControllerUrlError(url, f"host_id={host_id}", "is also a drive's node id")
    homing = params.get("homing_method")
    homing_method = integer("homing_method", 0, -128, 127) if homing is not None else None
    eds = params.get("eds") or None
    if eds is not None and not Path(eds).is_file():
        raise ControllerUrlError(url, f"eds={eds}", "no such file")
    simulate = flag("simulate")
    if simulate and interface != "virtual":
        raise ControllerUrlError(
            url, "simulate=1", "simulated drives run on python-can's in-process virtual bus only"
        )
    velocity_offset = flag("velocity_offset")
    force_raw = params.get("force_offset_per_n")
    force_offset_per_n = None if force_raw is None else number("force_offset_per_n", 0.0, 0.0, 1e6)
    plugin = params.get("ip_buffer", "generic")
    if plugin not in IP_BUFFERS:
        raise ControllerUrlError(
            url, f"ip_buffer={plugin}", "no such plug-in; registered: " + ", ".join(IP_BUFFERS)
        )
    load = check_bus(
        layouts,
        mode,
        rate,
        bitrate,
        heartbeat_ms / 1000.0,
        velocity_offset,
        IP_BUFFERS[plugin].status,
        force_offset=force_offset_per_n != 0,
    )
    return CanopenAddress(
        interface=interface,
        channel=channel,
        controllers=tuple(layouts),
        bitrate=bitrate,
        cycle_hz=rate,
        mode=mode,
        counts_per_m=number("counts_per_m", 1e7, 1.0, 1e12),
        velocity_offset=velocity_offset,
        force_offset_per_n=force_offset_per_n,
        heartbeat_ms=heartbeat_ms,
        host_id=host_id,
        homing_method=homing_method,
        ip_buffer=plugin,
        eds=eds,
        simulate=simulate,
        load=load,
    )
