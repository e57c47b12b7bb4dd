"""The one controller-URL grammar, as hw_adapter.connect, the CLI and the settings see it."""

import re

import pytest
from pydantic import ValidationError

from api.settings import Settings
from hw_adapter import RobotDriver, connect
from hw_adapter.addresses import (
    CanopenAddress,
    ControllerUrlError,
    LineAddress,
    LineEndpoint,
    MockAddress,
    parse_controller_url,
)
from hw_adapter.canopen.busload import BusLoadError
from hw_adapter.canopen.controller import Cia402Controller
from hw_adapter.canopen.layout import CycleMode
from hw_adapter.canopen.objects import AxisRef
from hw_adapter.controller import ProtocolController, StreamMode
from hw_adapter.mock import SimProcessController


@pytest.mark.parametrize("url", ["mock", "sim", " mock "])
def test_mock(url):
    address = parse_controller_url(url)
    assert isinstance(address, MockAddress)
    assert address.simulated and address.rate_hz is None


def test_line_lists_inherit_the_scheme():
    address = parse_controller_url("tcp://127.0.0.1:4001, 127.0.0.1:4002,tcp://h:4003")
    assert isinstance(address, LineAddress)
    assert address.endpoints == (
        LineEndpoint("tcp", "127.0.0.1", 4001),
        LineEndpoint("tcp", "127.0.0.1", 4002),
        LineEndpoint("tcp", "h", 4003),
    )
    assert not address.simulated
    serial = parse_controller_url("serial:///dev/ttyUSB0,/dev/ttyUSB1,tcp://h:1")
    assert [str(e) for e in serial.endpoints] == [
        "serial:///dev/ttyUSB0",
        "serial:///dev/ttyUSB1",
        "tcp://h:1",
    ]


@pytest.mark.parametrize(
    ("url", "message"),
    [
        ("tcp://127.0.0.1:4001", "three comma-separated addresses, not 1"),
        ("tcp://host,b:1,c:2", "the port is missing; a TCP controller is tcp://host:port"),
        ("tcp://host:,b:1,c:2", "the port is missing; a TCP controller is tcp://host:port"),
        ("tcp://:4001,b:1,c:2", "the host is missing; a TCP controller is tcp://host:port"),
        ("tcp://host:http,b:1,c:2", "port 'http' is not a number; a TCP controller is"),
        ("tcp://host:-1,b:1,c:2", "port '-1' is not a number"),
        ("tcp://host:\u0664\u0660\u0660\u0661,b:1,c:2", "is not a number"),  # Arabic-Indic
        ("tcp://host:70000,b:1,c:2", "port 70000 is out of range 1-65535; a TCP controller"),
        ("tcp://host:0,b:1,c:2", "port 0 is out of range 1-65535"),
        ("tcp://a:1,b:65536,c:2", "port 65536 is out of range 1-65535"),
        ("serial://ttyUSB0,b,c", "serial:///dev/ttyX"),
        ("127.0.0.1:4001,b:1,c:2", "'mock', 'sim'"),
        ("can://x", "'mock', 'sim'"),
        ("canopen:virtual", "canopen://<python-can interface>/<channel>"),
        ("canopen://virtual?nodes=1,2,3", "the channel is missing"),
        ("canopen://nosuch/x?nodes=1,2,3", "not a python-can interface"),
        ("canopen://virtual/x", "nodes=... is required"),
        ("canopen://virtual/x?nodes=1,2", "three entries, not 2"),
        ("canopen://virtual/x?nodes=1,2,128", "not a node id 1-127"),
        ("canopen://virtual/x?nodes=1,2,2", "named twice"),
        ("canopen://virtual/x?nodes=1:2,2:3,4:5", "named twice"),
        ("canopen://virtual/x?nodes=1:1,2,3", "named twice"),
        ("canopen://virtual/x?nodes=1,2,3&bitrate=300000", "not a CiA 301 bit rate"),
        ("canopen://virtual/x?nodes=1,2,3&mode=pvt", "must be csp or ip"),
        ("canopen://virtual/x?nodes=1,2,3&rate_hz=0", "within"),
        ("canopen://virtual/x?nodes=1,2,3&rate_hz=300", "whole number of us"),
        ("canopen://virtual/x?nodes=1,2,3&simulate=yes", "must be 0 or 1"),
        ("canopen://socketcan/can0?nodes=1,2,3&simulate=1", "virtual bus only"),
        ("canopen://virtual/x?nodes=1,2,3&host_id=2", "also a drive's node id"),
        ("canopen://virtual/x?nodes=1,2,3&speed=1", "unknown parameter"),
        ("canopen://virtual/x?nodes=1,2,3&mode=ip&mode=csp", "given twice"),
        ("canopen://virtual/x?nodes=1,2,3&ip_buffer=maxon", "no such plug-in"),
        ("canopen://virtual/x?nodes=1,2,3&eds=/nonexistent.eds", "no such file"),
        ("canopen://virtual/x?nodes=1,2,3&counts_per_m=abc", "not a number"),
    ],
)
def test_bad_urls_are_refused_naming_the_part(url, message):
    with pytest.raises(ControllerUrlError, match=re.escape(message)):
        parse_controller_url(url)


def test_a_tcp_port_refusal_names_the_item_and_the_ports_bounds_are_taken():
    with pytest.raises(ControllerUrlError) as err:
        parse_controller_url("tcp://a:1,b:65536,c:2")
    assert err.value.part == "b:65536"
    assert str(err.value) == (
        "controller 'tcp://a:1,b:65536,c:2' ('b:65536'): port 65536 is out of range 1-65535; "
        "a TCP controller is tcp://host:port"
    )
    ends = parse_controller_url("tcp://a:1,b:65535,c:4001").endpoints
    assert [(e.host, e.port) for e in ends] == [("a", 1), ("b", 65535), ("c", 4001)]


def test_canopen_defaults_and_parameters():
    a = parse_controller_url("canopen://virtual/bench?nodes=1,2,3&simulate=1")
    assert isinstance(a, CanopenAddress)
    # Buffered (interpolated position) by default, at 250 Hz; the force feed-forward mapped.
    assert (a.interface, a.channel, a.bitrate, a.cycle_hz) == ("virtual", "bench", 1_000_000, 250)
    assert a.mode is CycleMode.IP and a.stream_mode is StreamMode.BUFFERED and a.rate_hz == 250
    assert a.force_offset and a.force_offset_per_n is None
    assert a.counts_per_m == 1e7 and a.simulate and a.simulated
    assert [c.axes for c in a.controllers] == [(AxisRef(n, 0), AxisRef(n, 1)) for n in (1, 2, 3)]
    assert a.load is not None and a.load.worst_case < 0.7
    b = parse_controller_url(
        "canopen://slcan//dev/ttyACM0?nodes=1:2,3:4,5:6&bitrate=500000&rate_hz=100&mode=ip"
        "&counts_per_m=1e6&velocity_offset=1&heartbeat_ms=20&host_id=100&homing_method=35"
        "&force_offset_per_n=0"
    )
    assert not b.force_offset
    csp = parse_controller_url("canopen://virtual/x?nodes=1,2,3&mode=csp&force_offset_per_n=50")
    assert csp.stream_mode is StreamMode.LIVE and csp.cycle_hz == 500
    assert csp.force_offset_per_n == 50
    assert b.channel == "/dev/ttyACM0" and not b.simulated
    assert b.stream_mode is StreamMode.BUFFERED and b.cycle_hz == 100 and b.bitrate == 500_000
    assert b.controllers[1].axes == (AxisRef(3, 0), AxisRef(4, 0))
    assert (b.counts_per_m, b.velocity_offset, b.heartbeat_ms, b.host_id, b.homing_method) == (
        1e6,
        True,
        20,
        100,
        35,
    )


def test_a_bus_beyond_70_percent_is_refused_with_the_figure():
    with pytest.raises(
        BusLoadError, match=r"loaded \d\d\.\d % worst case \(7\d\.\d % nominal\).* beyond the 70 %"
    ):
        parse_controller_url(
            "canopen://virtual/x?nodes=1,2,3&mode=csp&rate_hz=1000&force_offset_per_n=0"
        )


@pytest.mark.parametrize(
    ("url", "kind"),
    [
        ("mock", SimProcessController),
        ("tcp://127.0.0.1:1,127.0.0.1:2,127.0.0.1:3", ProtocolController),
        ("canopen://virtual/connect-kind?nodes=1,2,3&simulate=1", Cia402Controller),
    ],
)
def test_connect_builds_the_driver_unconnected(url, kind):
    driver = connect(url)
    assert isinstance(driver, RobotDriver) and not driver.connected
    assert all(isinstance(c, kind) for c in driver.controllers)


def test_settings_take_the_same_urls_and_refuse_with_the_same_rules():
    Settings(controller="canopen://virtual/s?nodes=1,2,3&simulate=1")
    with pytest.raises(ValidationError, match="beyond the 70 %"):
        Settings(controller="canopen://virtual/s?nodes=1,2,3&rate_hz=1000")
    with pytest.raises(ValidationError, match="three entries"):
        Settings(controller="canopen://virtual/s?nodes=1")
