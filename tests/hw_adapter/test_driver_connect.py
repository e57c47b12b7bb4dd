"""Connecting the three controllers: every one is tried, and one error names each that failed.

The controllers here only record what is asked of them; those that may connect
at the same time (:attr:`Controller.concurrent_connect`) do so on threads of
their own, and every outcome is waited for on events, never on the clock (the
waits' timeouts only keep a broken test from hanging).
"""

from __future__ import annotations

import contextlib
import pickle
import threading

import pytest

from hw_adapter.controller import ProtocolController
from hw_adapter.driver import RobotDriver
from hw_adapter.drivers import connect
from hw_adapter.errors import (
    CONNECT_CAUSE_CHARS,
    CommandRejectedError,
    ConnectFailures,
    HardwareError,
    TransportError,
)
from hw_adapter.execution.start_failure import (
    MAX_CAUSE_BYTES,
    StartFailurePipe,
    StartFailureReport,
)
from hw_adapter.mock import mock_driver, mock_process_driver
from hw_adapter.transport import RecordingTransport, SerialTransport, TcpTransport

HANG_S = 10.0  # only a bound on a wait that a broken connect would never end

REFUSED = TransportError("tcp://10.0.0.7:5000", "cannot connect: [Errno 111] Connection refused")
WRONG_VERSION = CommandRejectedError(
    "motor2", "HELLO", "VERSION", "controller answered ('HELLO', '9')"
)


class _Fake:
    """Connects, or raises ``fails``; may wait for ``release`` first; counts closes."""

    def __init__(
        self,
        index: int,
        fails: BaseException | None = None,
        concurrent: bool = False,
        release: threading.Event | None = None,
    ) -> None:
        self.name = f"motor{index}"
        self.fails, self.concurrent_connect, self.release = fails, concurrent, release
        self.tried = threading.Event()
        self.returned = threading.Event()  # its connect returned (connected)
        self.closed = threading.Event()
        self.closes = 0
        self.is_connected = False
        self.thread = ""

    def connect(self) -> None:
        self.thread = threading.current_thread().name
        self.tried.set()
        if self.release is not None:
            assert self.release.wait(HANG_S)
        if self.fails is not None:
            raise self.fails
        self.is_connected = True
        self.returned.set()

    def connecting(self) -> contextlib.AbstractContextManager[object]:
        return contextlib.nullcontext()

    def close(self) -> None:
        self.closes += 1
        self.is_connected = False
        self.closed.set()


def _driver(*fakes: _Fake) -> RobotDriver:
    return RobotDriver(list(fakes))  # type: ignore[arg-type]


@pytest.mark.parametrize("concurrent", [False, True], ids=["one-by-one", "concurrent"])
def test_every_failing_motor_is_named_with_its_own_cause_and_the_connected_one_is_closed(
    concurrent: bool,
) -> None:
    fakes = [
        _Fake(0, REFUSED, concurrent),
        _Fake(1, None, concurrent),
        _Fake(2, WRONG_VERSION, concurrent),
    ]
    driver = _driver(*fakes)
    with pytest.raises(TransportError) as info:  # the first failure's class
        driver.connect()
    err = info.value
    assert str(err) == (
        "2 of 3 controllers failed to connect: "
        "motor 0 (tcp://10.0.0.7:5000): cannot connect: [Errno 111] Connection refused; "
        "motor 2: HELLO rejected (VERSION): controller answered ('HELLO', '9'); "
        "motor 1 connected (closed again)"
    )
    assert isinstance(err, ConnectionError)  # as the first failure's is
    assert err.controller == "tcp://10.0.0.7:5000" and err.__cause__ is REFUSED
    assert err.connect_failures == ConnectFailures(((0, REFUSED), (2, WRONG_VERSION)), (1,))
    assert fakes[1].closes == 1 and not any(f.is_connected for f in fakes)
    assert fakes[0].closes == fakes[2].closes == 0  # a failed connect leaves nothing open
    assert not driver.connected


@pytest.mark.parametrize("concurrent", [False, True], ids=["one-by-one", "concurrent"])
def test_all_three_failing_are_all_named(concurrent: bool) -> None:
    causes = [
        TransportError(f"tcp://10.0.0.7:500{i}", f"cannot connect: cause {i}") for i in range(3)
    ]
    driver = _driver(*(_Fake(i, causes[i], concurrent) for i in range(3)))
    with pytest.raises(TransportError) as info:
        driver.connect()
    assert str(info.value) == "3 of 3 controllers failed to connect: " + "; ".join(
        f"motor {i} (tcp://10.0.0.7:500{i}): cannot connect: cause {i}" for i in range(3)
    )
    # The adapter hands errors to the service pickled: the failures go along.
    back = pickle.loads(pickle.dumps(info.value))
    assert type(back) is TransportError and str(back) == str(info.value)
    assert back.connect_failures is not None
    assert [(m, str(e)) for m, e in back.connect_failures.failed] == [
        (i, str(causes[i])) for i in range(3)
    ]
    assert back.connect_failures.connected == ()


def test_the_error_is_of_the_first_failing_motors_class() -> None:
    refused = CommandRejectedError(
        "motor1", "HELLO", "VERSION", "controller answered ('HELLO', '9')"
    )
    driver = _driver(_Fake(0), _Fake(1, refused), _Fake(2, REFUSED))
    with pytest.raises(CommandRejectedError) as info:
        driver.connect()
    assert info.value.code == "VERSION"  # its fields too
    assert str(info.value).startswith("2 of 3 controllers failed to connect: motor 1: HELLO")
    assert "; motor 2 (tcp://10.0.0.7:5000): cannot connect: " in str(info.value)
    assert str(info.value).endswith("; motor 0 connected (closed again)")


def test_a_keyboard_interrupt_closes_those_connected_and_stops_trying() -> None:
    fakes = [_Fake(0), _Fake(1, KeyboardInterrupt()), _Fake(2)]
    driver = _driver(*fakes)
    with pytest.raises(KeyboardInterrupt):
        driver.connect()
    assert fakes[0].closes == 1 and not fakes[0].is_connected
    assert not fakes[2].tried.is_set()
    assert not driver.connected


def test_a_bug_in_a_concurrent_connect_is_raised_at_once_and_nothing_stays_connected() -> None:
    release = threading.Event()
    fakes = [
        _Fake(0, concurrent=True),
        _Fake(1, KeyboardInterrupt(), concurrent=True),
        _Fake(2, concurrent=True, release=release),  # still connecting when connect raises
    ]
    driver = _driver(*fakes)
    try:
        with pytest.raises(KeyboardInterrupt):
            driver.connect()
        assert not fakes[2].returned.is_set()  # raised without waiting for motor 2
    finally:
        release.set()
    # Motor 0 closed by connect, or by its own thread had it not connected yet;
    # motor 2 by its thread once it connected.
    assert fakes[0].closed.wait(HANG_S) and fakes[2].closed.wait(HANG_S)
    assert fakes[0].closes == fakes[2].closes == 1
    assert not driver.connected


def test_a_connect_that_fails_while_others_are_under_way_waits_for_them() -> None:
    release = threading.Event()
    fakes = [
        _Fake(0, REFUSED, concurrent=True),
        _Fake(1, concurrent=True, release=release),
        _Fake(2, concurrent=True),
    ]
    driver = _driver(*fakes)
    done = threading.Event()
    outcome: list[BaseException] = []

    def run() -> None:
        try:
            driver.connect()
        except BaseException as exc:
            outcome.append(exc)
        done.set()

    threading.Thread(target=run, daemon=True).start()
    assert fakes[1].tried.wait(HANG_S) and fakes[0].tried.wait(HANG_S)
    assert not done.is_set()  # motor 0 failed, motor 1 is still connecting: no answer yet
    release.set()
    assert done.wait(HANG_S)
    assert str(outcome[0]).endswith("; motors 1, 2 connected (closed again)")
    assert fakes[1].closes == fakes[2].closes == 1


def test_concurrent_controllers_connect_on_threads_the_others_on_the_callers() -> None:
    fakes = [_Fake(0, concurrent=True), _Fake(1), _Fake(2, concurrent=True)]
    driver = _driver(*fakes)
    driver.connect()
    assert driver.connected and all(f.is_connected for f in fakes)
    assert fakes[1].thread == threading.current_thread().name
    assert fakes[0].thread == "connect-motor0" and fakes[2].thread == "connect-motor2"


def test_which_controllers_connect_concurrently() -> None:
    # Own sockets or ports: concurrently. A shared simulator (or, CiA 402, one CAN bus): not.
    tcp = connect("tcp://127.0.0.1:1,tcp://127.0.0.1:2,tcp://127.0.0.1:3")
    assert all(c.concurrent_connect for c in tcp.controllers)
    assert ProtocolController(SerialTransport("/dev/null")).concurrent_connect
    assert ProtocolController(RecordingTransport(TcpTransport("h", 1))).concurrent_connect
    assert not any(c.concurrent_connect for c in mock_process_driver().controllers)
    assert not any(c.concurrent_connect for c in mock_driver().controllers)


def test_three_long_causes_all_reach_the_starter_through_the_start_failure_report() -> None:
    causes = [HardwareError(f"motor{i}: " + "x" * (3 * MAX_CAUSE_BYTES)) for i in range(3)]
    for c in causes:
        c.controller = c.args[0].split(":")[0]
    err = ConnectFailures(tuple(enumerate(causes))).error()
    pipe = StartFailurePipe()
    try:
        StartFailureReport(pipe.write_fd).report(err)
        pipe.write_fd = -1  # the report closed it
        line = pipe.cause()
    finally:
        pipe.close()
    assert line.startswith("HardwareError: 3 of 3 controllers failed to connect: motor 0: xxx")
    assert len(line.encode()) < MAX_CAUSE_BYTES  # not cut: every motor is in it
    for i in range(3):
        assert f"motor {i}: " + "x" * (CONNECT_CAUSE_CHARS - 12) + "..." in line  # 9 + 3
