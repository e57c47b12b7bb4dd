"""The adapter behind its channel: commands, the e-stop line, the bound on commands, telemetry.

The server runs in a thread of the test process on a simulator rack on virtual
time (``sim_manager(time=RackTime())`` and ``virtual_execution``,
tests/support/hw.py): homing and executions move the world cycle by cycle and
are never late, whatever the load of the machine. Where a test needs a state to
last (an execution running, commands holding the adapter), the adapter's thread
waits at a :class:`Hold` until the test releases it: virtual time stands still
meanwhile, so nothing times out. Clients connect over the server's Unix socket
exactly as service processes do. No test waits for a length of wall time; every
wall-clock wait is a liveness bound (:data:`~tests.support.realtime.TIMEOUT`)
that only catches a hang.
"""

from __future__ import annotations

import io
import subprocess
import threading
import time
from collections.abc import Iterator
from contextlib import ExitStack
from pathlib import Path

import pytest

import hw_adapter.execution.server
from hw_adapter.demo import DEMO_LIMITS, demo_plan
from hw_adapter.errors import (
    AdapterBusyError,
    AdapterUnavailableError,
    EStopLatchedError,
    ExecutionRefusedError,
    HardwareError,
    UnknownExecutionError,
)
from hw_adapter.execution import ExecutionConfig, ExecutionManager
from hw_adapter.execution.channel import AdapterInfo
from hw_adapter.execution.client import AdapterClient
from hw_adapter.execution.process import ALREADY_RUNNING, connect, connect_or_spawn, run_adapter
from hw_adapter.execution.run import ExecutionRun
from hw_adapter.execution.server import FIRST_CLIENT_S, IdleTimer
from hw_adapter.recorder import InMemoryRecorder
from hw_adapter.safety import SafetyConfig
from hw_adapter.states import EndReason, ExecutionState
from planner.robot import Robot
from tests.support.hw import RackTime, sim_manager, virtual_execution
from tests.support.processes import address_files
from tests.support.realtime import TIMEOUT

CONFIG = ExecutionConfig(safety=SafetyConfig(watchdog=0.035, feedback_timeout=0.1))
HOLD_AT = 100
"""The execution cycle at which a held execution waits (running, past its start)."""


class Hold:
    """A point where threads of the adapter wait until the test releases them."""

    def __init__(self) -> None:
        self._cond = threading.Condition()
        self.arrived = 0
        self._open = False

    def __call__(self) -> None:
        """Wait here (the caller's thread) until :meth:`release`."""
        with self._cond:
            self.arrived += 1
            self._cond.notify_all()
            assert self._cond.wait_for(lambda: self._open, TIMEOUT), "never released"

    def wait_arrived(self, n: int = 1) -> None:
        """Until ``n`` threads wait here (a liveness bound)."""
        with self._cond:
            assert self._cond.wait_for(lambda: self.arrived >= n, TIMEOUT), (self.arrived, n)

    def release(self) -> None:
        with self._cond:
            self._open = True
            self._cond.notify_all()


class Adapter:
    """An adapter serving a simulator rack on virtual time from a thread of the test.

    ``manager`` None: an adapter that must never build one (another owns the address).
    """

    def __init__(
        self, folder: Path, manager: ExecutionManager | None, linger: float | None = None
    ) -> None:
        self.address = str(folder / "adapter.sock")
        self.manager = manager
        self.ready = threading.Event()
        self.exit_code: int | None = None
        info = AdapterInfo(0, "mock", CONFIG.mode.value, CONFIG.rate_hz, CONFIG.lookahead, None, 0)
        self.thread = threading.Thread(
            target=self._main, args=(info, linger), name="test-adapter", daemon=True
        )
        self.thread.start()
        end = time.monotonic() + TIMEOUT  # a liveness bound
        while not self.ready.wait(0.05) and self.thread.is_alive():
            assert time.monotonic() < end, "the adapter did not start"

    def _build(self) -> ExecutionManager:
        assert self.manager is not None, "a second adapter built a manager"
        return self.manager

    def _main(self, info: AdapterInfo, linger: float | None) -> None:
        self.exit_code = run_adapter(
            self._build, self.address, info, home=False, linger=linger, ready=self.ready.set
        )

    def client(self) -> AdapterClient:
        return connect(self.address)

    def close(self) -> None:
        if self.thread.is_alive():
            with self.client() as c:
                c.shutdown()
        self.thread.join(TIMEOUT)
        assert not self.thread.is_alive(), "the adapter did not exit"


class Rig:
    """What a test's adapter runs on: one manager on a rack on virtual time, and its holds.

    Attributes
    ----------
    homing : Hold
        Every ``Home`` command waits here before it homes.
    running : Hold
        An execution waits here in cycle :data:`HOLD_AT`.
    """

    def __init__(self, stack: ExitStack, folder: Path) -> None:
        self.folder = folder
        self.time = RackTime()
        self.recorder = InMemoryRecorder()
        self.manager, rack, _ = sim_manager(config=CONFIG, recorder=self.recorder, time=self.time)
        stack.callback(rack.close)
        stack.enter_context(virtual_execution(self.time))
        self.homing = Hold()
        self.running = Hold()
        self.hold_homing = False
        self.hold_running = False
        home = self.manager.home

        def held_home() -> None:
            if self.hold_homing:
                self.homing()
            home()

        def hook(k: int) -> None:
            if self.hold_running and k == HOLD_AT:
                self.running()

        self.manager.home = held_home  # type: ignore[method-assign]
        self.manager.cycle_hook = hook
        stack.callback(self.homing.release)  # never leave the adapter waiting
        stack.callback(self.running.release)

    def adapter(self, linger: float | None = None) -> Adapter:
        return Adapter(self.folder, self.manager, linger)


@pytest.fixture
def rig(tmp_path) -> Iterator[Rig]:
    with ExitStack() as stack:
        yield Rig(stack, tmp_path)


@pytest.fixture
def adapter(rig) -> Iterator[Adapter]:
    a = rig.adapter()
    try:
        yield a
    finally:
        rig.homing.release()
        rig.running.release()
        a.close()


def collect(fn, errors: list[BaseException]):
    def body() -> None:
        try:
            fn()
        except HardwareError as exc:
            errors.append(exc)

    return body


def wait_for(client: AdapterClient, eid: str, done) -> object:
    """The execution's status in the client's telemetry once ``done(status)`` (a liveness bound)."""
    end = time.monotonic() + TIMEOUT
    while time.monotonic() < end:
        st = client.execution(eid)
        if st is not None and done(st):
            return st
        time.sleep(0.01)
    raise AssertionError(f"execution {eid}: {client.execution(eid)}")


def wait_ended(client: AdapterClient, eid: str):
    return wait_for(client, eid, lambda st: st.finished and st.recorded)


def test_a_plan_runs_through_the_channel_and_telemetry_follows_it(rig, adapter) -> None:
    rig.hold_running = True
    with adapter.client() as c:
        c.home()
        st = c.start(demo_plan(), Robot.paper(), DEMO_LIMITS)
        # the adapter may have begun streaming by the time the answer is read
        assert st.state in (ExecutionState.PENDING, ExecutionState.RUNNING)
        assert rig.recorder.executions[st.execution_id].info["duration"] == demo_plan().duration
        rig.running.wait_arrived()  # held mid-plan: the telemetry must show it running
        wait_for(c, st.execution_id, lambda s: s.state is ExecutionState.RUNNING)
        assert c.telemetry().controller.running == st.execution_id
        rig.running.release()
        now = wait_ended(c, st.execution_id)
        assert now.state is ExecutionState.COMPLETED, now.detail
        assert c.telemetry().controller.running is None
        assert c.status(st.execution_id).state is ExecutionState.COMPLETED
        with pytest.raises(UnknownExecutionError) as info:
            c.status("nope")
        assert info.value.execution_id == "nope"  # the error crossed with its fields


def test_a_refusal_crosses_the_channel_with_its_reasons(adapter) -> None:
    with adapter.client() as c:
        c.home()
        first = c.estop("operator")
        assert c.name_estop("test") == "test"  # the reason, read after the latch
        assert not first.already_latched and first.reason == "operator"
        with pytest.raises(ExecutionRefusedError) as info:
            c.start(demo_plan(), Robot.paper(), DEMO_LIMITS)
        assert [r.check for r in info.value.refusals] == ["estop"]
        assert "(test)" in info.value.refusals[0].detail
        assert c.telemetry().controller.estop_latched
        assert c.telemetry().controller.estop_reason == "test"


def test_the_state_survives_a_client_going_away(rig, adapter) -> None:
    rig.hold_running = True
    c = adapter.client()
    c.home()
    st = c.start(demo_plan(), Robot.paper(), DEMO_LIMITS)
    rig.running.wait_arrived()
    c.close()  # the web worker restarts mid-motion
    with adapter.client() as again:
        now = again.execution(st.execution_id)
        assert now is not None and now.state is ExecutionState.RUNNING
        assert again.telemetry().controller.running == st.execution_id
        rig.running.release()
        assert wait_ended(again, st.execution_id).state is ExecutionState.COMPLETED


def test_an_estop_is_answered_while_a_long_command_holds_the_adapter(rig, adapter) -> None:
    rig.hold_homing = True
    with adapter.client() as homing, adapter.client() as other:
        other.estop_timeout = TIMEOUT  # queued behind the homing it would never come
        failed: list[BaseException] = []
        t = threading.Thread(target=collect(homing.home, failed))
        t.start()
        rig.homing.wait_arrived()  # the homing holds the adapter until released
        outcome = other.estop("while homing")
        assert outcome.controllers == ("latched",) * 3
        rig.homing.release()
        t.join(TIMEOUT)
        assert [type(e) for e in failed] == [EStopLatchedError]  # homing did not go on


def test_a_drain_stops_the_motion_and_lasts_as_long_as_its_connection(rig, adapter) -> None:
    """What ``serve`` sends at SIGTERM: the running execution stops under control, and
    nothing starts while the server's connection is open; once it closes (the server
    ended, or was killed), the adapter accepts executions again."""
    rig.hold_running = True
    with adapter.client() as c:
        c.home()
        st = c.start(demo_plan(), Robot.paper(), DEMO_LIMITS)
        rig.running.wait_arrived()  # held mid-plan
        server = adapter.client()
        assert server.drain("SIGTERM") == st.execution_id
        rig.running.release()
        end = wait_ended(c, st.execution_id)
        assert end.state is ExecutionState.STOPPED and end.reason is EndReason.SHUTDOWN, end
        assert "the service is shutting down (SIGTERM)" in end.detail
        for attempt in (lambda: c.start(demo_plan(), Robot.paper(), DEMO_LIMITS), c.home):
            with pytest.raises(ExecutionRefusedError) as info:
                attempt()
            assert [r.check for r in info.value.refusals] == ["shutdown"]
        server.close()
        end_by = time.monotonic() + TIMEOUT  # a liveness bound: the adapter sees the close
        while rig.manager.draining is not None:
            assert time.monotonic() < end_by, "the drain outlived its connection"
            time.sleep(0.01)
        again = c.start(demo_plan(), Robot.paper(), DEMO_LIMITS, approach=True)
        assert wait_ended(c, again.execution_id).state is ExecutionState.COMPLETED


def test_a_drain_is_answered_while_a_long_command_holds_the_adapter(rig, adapter) -> None:
    """Like an e-stop: never queued behind a command, never refused for load."""
    rig.hold_homing = True
    clients = [adapter.client() for _ in range(5)]
    try:
        failed: list[BaseException] = []
        threads = [threading.Thread(target=collect(c.home, failed)) for c in clients[:4]]
        for t in threads:
            t.start()
        rig.homing.wait_arrived(4)  # every command slot is held
        clients[4].estop_timeout = TIMEOUT
        assert clients[4].drain("SIGTERM") is None  # nothing was moving
        assert rig.manager.draining == "SIGTERM"
        rig.homing.release()
        for t in threads:
            t.join(TIMEOUT)
    finally:
        for c in clients:
            c.close()


def test_commands_beyond_the_bound_are_refused_at_once_but_never_an_estop(rig, adapter) -> None:
    rig.hold_homing = True
    clients = [adapter.client() for _ in range(6)]
    try:
        failed: list[BaseException] = []
        threads = [threading.Thread(target=collect(c.home, failed)) for c in clients[:4]]
        for t in threads:
            t.start()
        rig.homing.wait_arrived(4)  # four commands hold the adapter
        with pytest.raises(AdapterBusyError) as busy:  # the fifth: at once, not queued
            clients[4].home()
        assert busy.value.pending == 4
        assert clients[5].estop("load").controllers == ("latched",) * 3
        rig.homing.release()
        for t in threads:
            t.join(TIMEOUT)
        assert [type(e) for e in failed] == [EStopLatchedError] * 4  # the e-stop came first
        assert rig.homing.arrived == 4
    finally:
        for c in clients:
            c.close()


def test_an_idle_adapter_lingers_then_exits() -> None:
    """The linger on given times: from the start (first service), and after the last one."""
    idle = IdleTimer(0.3, now=100.0)
    assert not idle.expired(100.0 + FIRST_CLIENT_S - 1e-6, busy=False)  # its first service
    assert idle.expired(100.0 + FIRST_CLIENT_S, busy=False)
    idle = IdleTimer(0.3, now=0.0)
    assert not idle.expired(1.0, busy=True)  # a service connected
    assert not idle.expired(500.0, busy=True)  # connected (or moving): never
    assert not idle.expired(501.0, busy=False)  # gone: the linger counts from here
    assert not idle.expired(501.29, busy=False)
    assert not idle.expired(501.295, busy=True)  # back: counting starts again
    assert not idle.expired(502.0, busy=False)
    assert not idle.expired(502.299, busy=False)
    assert idle.expired(502.3, busy=False)


def test_an_adapter_that_nobody_uses_exits_after_its_linger(rig, monkeypatch) -> None:
    seen = threading.Event()

    class Noted(IdleTimer):
        def expired(self, now: float, busy: bool) -> bool:
            if busy:
                seen.set()
            return super().expired(now, busy)

    monkeypatch.setattr(hw_adapter.execution.server, "IdleTimer", Noted)
    a = rig.adapter(linger=0.3)
    assert a.thread.is_alive()  # its first service has not connected yet
    with a.client():
        assert seen.wait(TIMEOUT)  # the adapter saw its first service (not a length of time)
        assert a.thread.is_alive()
    a.thread.join(TIMEOUT)  # a liveness bound (the linger is tested above)
    assert not a.thread.is_alive() and a.exit_code == 0
    assert not Path(a.address).exists()


def test_one_adapter_per_address(rig, adapter) -> None:
    lock = Path(adapter.address + ".lock")
    inode = lock.stat().st_ino
    second = Adapter(Path(adapter.address).parent, None)
    second.thread.join(TIMEOUT)
    assert second.exit_code == ALREADY_RUNNING
    assert lock.stat().st_ino == inode  # the second left the first one's lock file alone
    with adapter.client() as c:
        assert c.telemetry().controller.connected  # the first one is untouched


def test_a_clean_exit_leaves_no_file_behind(rig: Rig) -> None:
    a = rig.adapter()
    name = Path(a.address).name
    assert address_files(a.address) == [name, name + ".key", name + ".lock"]
    a.close()
    assert a.exit_code == 0
    assert address_files(a.address) == []


def test_a_service_that_started_its_adapter_leaves_no_spawn_file(
    rig: Rig, monkeypatch: pytest.MonkeyPatch
) -> None:
    """connect_or_spawn's start (its command stands for the adapter in a thread here): the
    spawn lock's file is gone once it returns, the adapter's lock file goes with the adapter."""
    started: list[Adapter] = []

    class Spawned:
        """What ``subprocess.Popen`` returns, for an adapter started in a thread."""

        def __init__(self, argv: list[str], **kwargs: object) -> None:
            assert not Path(address + ".lock").exists()  # the probe's free lock: removed
            assert Path(address + ".spawn").exists()  # held meanwhile
            started.append(rig.adapter())  # listening once it returns
            self.stdin = io.BytesIO()
            self.pid = 0

        def poll(self) -> int | None:
            return None

    address = str(rig.folder / "adapter.sock")
    monkeypatch.setattr(subprocess, "Popen", Spawned)
    client, proc = connect_or_spawn(address, ["adapter"], timeout=TIMEOUT)
    try:
        assert isinstance(proc, Spawned) and len(started) == 1
        name = Path(address).name
        assert address_files(address) == [name, name + ".key", name + ".lock"]
    finally:
        client.close()
        for a in started:
            a.close()
    assert address_files(address) == []


@pytest.mark.parametrize("interrupt", [KeyboardInterrupt, SystemExit])
def test_an_interrupted_start_terminates_the_adapter_it_started(
    rig: Rig, monkeypatch: pytest.MonkeyPatch, interrupt: type[BaseException]
) -> None:
    """Ctrl-C (or any exit) while connect_or_spawn waits for its adapter to listen: the
    adapter, in its own session where Ctrl-C does not reach it, gets SIGTERM (its
    controlled stop, also while it connects) instead of going on alone; the interrupt
    goes on up and the spawn lock is released."""
    terminated: list[int] = []

    class Spawned:
        """What ``subprocess.Popen`` returns, for an adapter that has not listened yet."""

        def __init__(self, argv: list[str], **kwargs: object) -> None:
            self.stdin = io.BytesIO()
            self.pid = 0

        def poll(self) -> int | None:
            raise interrupt()  # the signal, arriving while it is waited for

        def terminate(self) -> None:
            terminated.append(self.pid)

    address = str(rig.folder / "adapter.sock")
    monkeypatch.setattr(subprocess, "Popen", Spawned)
    with pytest.raises(interrupt):
        connect_or_spawn(address, ["adapter"], timeout=TIMEOUT)
    assert terminated == [0]
    assert address_files(address) == []  # the spawn lock's file too


def test_a_client_follows_an_adapter_started_again_with_a_new_key(rig: Rig) -> None:
    """The adapter dies and another starts at the address (a worker's crash recovery), with
    a new key: a client made before reads the key again when it reconnects, so its
    commands, its telemetry and its drain (serve's SIGTERM) reach the new adapter. With
    the key it was made with it was refused for good ("digest sent was rejected")."""
    first = rig.adapter()
    client = first.client()
    try:
        key = Path(first.address + ".key").read_bytes()
        first.close()
        second = rig.adapter()
        try:
            assert second.ready.wait(TIMEOUT)
            assert Path(second.address + ".key").read_bytes() != key  # a new key
            assert client.drain("SIGTERM") is None  # reached the new adapter: nothing moving
            client.reset()  # the command line too
            deadline = time.monotonic() + TIMEOUT  # a liveness bound: telemetry reconnects
            while True:
                try:
                    client.telemetry()
                    break
                except AdapterUnavailableError:
                    assert time.monotonic() < deadline, "the telemetry never reconnected"
                    time.sleep(0.05)
        finally:
            second.close()
    finally:
        client.close()


def test_a_shutdown_stops_a_motion_under_control(rig, adapter, monkeypatch) -> None:
    asked = threading.Event()
    request_stop = ExecutionRun.request_stop

    def noted(run: ExecutionRun, request) -> None:
        request_stop(run, request)
        asked.set()

    monkeypatch.setattr(ExecutionRun, "request_stop", noted)

    def until_stop_asked(k: int) -> None:
        if k == HOLD_AT:  # mid-motion until the shutdown has asked for the stop
            assert asked.wait(TIMEOUT), "no stop asked"

    rig.manager.cycle_hook = until_stop_asked
    c = adapter.client()
    c.home()
    st = c.start(demo_plan(), Robot.paper(), DEMO_LIMITS)
    wait_for(c, st.execution_id, lambda s: s.state is ExecutionState.RUNNING)
    c.shutdown()
    c.close()
    adapter.thread.join(TIMEOUT)
    assert not adapter.thread.is_alive()
    rec = rig.recorder.executions[st.execution_id]
    assert rec.state is ExecutionState.STOPPED and rec.reason is EndReason.SHUTDOWN
