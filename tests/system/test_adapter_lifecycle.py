"""The adapter process's lifecycle, as a motion daemon's: it outlives its server, then ends.

A server killed outright leaves its adapter running (a restart of the web
workers finds it: ``tests/api/test_executions.py``); the adapter ends by
itself ``adapter_linger_s`` after the last server went away, once nothing
moves. SIGTERM stops any motion under control, then the process exits; SIGTERM to
``planar-robot serve`` stops the adapter it serves the same way. The only
wall-clock bounds are the liveness slacks
:data:`tests.support.processes.EXIT_SLACK_S` and ``RUN_S``; what is asserted is the state
things end in.
"""

from __future__ import annotations

import os
import signal
import socket as socket_module
import subprocess
import sys
import uuid
from pathlib import Path
from types import SimpleNamespace

import httpx
import numpy as np
import pytest

from api.store import ExecutionStore, PlanStore, make_engine, run_migrations
from hw_adapter.errors import ExecutionRefusedError
from hw_adapter.execution.process import (
    connect,
    default_address,
    process_alive,
    stop_adapter,
    wait_gone,
)
from hw_adapter.protocol import DriveState
from planner.model.limits import Limits
from planner.planning.toppra.planner import plan_path
from planner.robot import Robot
from tests.api.test_executions import SLOW, _pose, execute, long_plan, store_plan, wait_progress
from tests.support.api import (
    ADMIN,
    FAKE_PLANNER,
    ROOT,
    LiveServer,
    auth,
    free_port,
    sqlite_url,
    wait_ready,
)
from tests.support.processes import (
    EXIT_SLACK_S,
    RUN_S,
    START_S,
    WALL_CLOCK_FEEDBACK_TIMEOUT_S,
    address_files,
)
from tests.system.test_hw_process import controller_status, start_sim, stop

pytestmark = [pytest.mark.slow, pytest.mark.realtime]

GRACE_S = 1.0
"""The adapters' idle grace here (``PLANAR_ADAPTER_LINGER_S``; the default is 30 s)."""
FEEDBACK_TIMEOUT_S = str(WALL_CLOCK_FEEDBACK_TIMEOUT_S)
"""The host watchdog here: the simulator's clock on this machine is not a drive's (see
:data:`~tests.support.processes.WALL_CLOCK_FEEDBACK_TIMEOUT_S`); a stop also wakes every
process of the server at once."""


def _stored(url: str, plan=None) -> str:
    engine = make_engine(url)
    run_migrations(engine)
    plan_id = store_plan(PlanStore(engine), long_plan() if plan is None else plan)
    engine.dispose()
    return plan_id


def _longer_plan():
    """Eight loops of :func:`long_plan`'s (about 15 s): still moving when the server stops."""
    robot = Robot.paper()
    a, b = _pose(0.03, 0.01), _pose(-0.02, -0.02)
    return plan_path(robot, [robot.home_pose(), *[a, b] * 8, robot.home_pose()], SLOW)


def _recorded(url: str, eid: str):
    engine = make_engine(url)
    try:
        return ExecutionStore(engine).get(eid)
    finally:
        engine.dispose()


def _moving(server: LiveServer, plan_id: str) -> tuple[str, int]:
    """Start the plan, wait until a tenth of it is done; its id and the adapter's pid."""
    with httpx.Client(base_url=server.url, timeout=10.0) as http:
        controller = http.get("/v1/controller", headers=auth()).json()
        if controller["homing_required"] or not controller["homed"]:
            assert http.post("/v1/controller/home", headers=auth(ADMIN)).status_code == 200
        r = execute(http, plan_id)
        assert r.status_code == 202, r.text
        eid = r.json()["id"]
        wait_progress(http, eid, 0.1)
        return eid, http.get("/v1/controller", headers=auth()).json()["adapter"]["pid"]


def test_an_adapter_whose_server_was_killed_finishes_the_motion_then_ends(tmp_path: Path) -> None:
    """SIGKILL of the server mid-move: the motion goes on to its end; then, idle past its
    grace, the adapter exits (logged) and leaves no file behind."""
    url = sqlite_url(tmp_path / "store.sqlite3")
    plan_id = _stored(url)
    log = tmp_path / "server.log"
    server = LiveServer(
        url, log, PLANAR_ADAPTER_LINGER_S=str(GRACE_S), PLANAR_FEEDBACK_TIMEOUT_S=FEEDBACK_TIMEOUT_S
    )
    try:
        server.start()
        eid, pid = _moving(server, plan_id)
        server.kill()  # the web server and its workers: nothing is attached any more
        duration = long_plan().duration
        assert wait_gone(pid, duration + GRACE_S + EXIT_SLACK_S), f"adapter {pid} still runs"
        row = _recorded(url, eid)
        assert row is not None and (row.state, row.reason) == ("completed", "completed"), row
        # Stored with its end: the least look-ahead the 4.5 s motion kept (350 ms configured).
        assert 0 < row.summary["min_lookahead"] <= 0.37, row.summary
        assert address_files(server.adapter_socket) == []  # socket, key, lock, spawn
        text = log.read_text()
        assert f"adapter[{pid}]" in text and "no service connected for" in text, text[-3000:]
    finally:
        server.stop()


@pytest.fixture
def tcp_sim():
    proc, addrs = start_sim("--tcp", "127.0.0.1:0")
    yield addrs
    stop(proc)


def test_sigterm_mid_execution_stops_the_drives_and_ends_the_adapter(
    tcp_sim: list[str], tmp_path: Path
) -> None:
    """SIGTERM to the adapter mid-move (its server gone): a controlled stop of the drives,
    the execution recorded ``stopped`` (reason ``shutdown``), the process gone."""
    url = sqlite_url(tmp_path / "store.sqlite3")
    plan_id = _stored(url)
    log = tmp_path / "server.log"
    server = LiveServer(
        url,
        log,
        PLANAR_CONTROLLER=",".join(tcp_sim),
        PLANAR_ADAPTER_LINGER_S="60",  # it must not end by itself first
        # The simulator process has no real-time priority beside the suite
        # (as in test_hw_process.py); the watchdogs are tested elsewhere.
        PLANAR_FEEDBACK_TIMEOUT_S=FEEDBACK_TIMEOUT_S,
        PLANAR_CONTROLLER_WATCHDOG_S="0.05",
    )
    try:
        server.start()
        eid, pid = _moving(server, plan_id)
        server.kill()  # no worker left to start a new adapter when this one exits
        os.kill(pid, signal.SIGTERM)
        assert wait_gone(pid, EXIT_SLACK_S), f"adapter {pid} still runs after SIGTERM"
        row = _recorded(url, eid)
        assert row is not None and (row.state, row.reason) == ("stopped", "shutdown"), row
        assert "shutting down" in row.detail
        for addr in tcp_sim:
            st = controller_status(addr)
            # Stopped by the host (no watchdog fault), at rest, disabled.
            assert st.feedback.state is DriveState.DISABLED and not st.feedback.faults, st
            assert np.abs(st.feedback.velocity).max() < 1e-3
        text = log.read_text()
        assert f"adapter[{pid}]" in text and "signal 15: stopping any motion" in text
        assert f"adapter[{pid}] hw_adapter.execution.process: adapter at" in text  # stopped
        assert address_files(server.adapter_socket) == []
    finally:
        server.stop()


def _serve(tmp_path: Path, url: str, socket: str, *args: str) -> tuple[subprocess.Popen, Path, str]:
    """``planar-robot serve`` on a free port (its own session), mock controller, FAKE planner.

    Returns the process, its log and its base URL, once it answers ``/readyz``.
    """
    log = tmp_path / "serve.log"
    env = {
        **os.environ,
        "PYTHONPATH": str(ROOT),
        "PLANAR_API_TOKEN": ADMIN,
        "PLANAR_PLANNER": FAKE_PLANNER,
        "PLANAR_PLANNING_PROCESSES": "1",
        "PLANAR_ADAPTER_SOCKET": socket,
        "PLANAR_ADAPTER_LINGER_S": "600",  # it must not end by itself
        "PLANAR_FEEDBACK_TIMEOUT_S": FEEDBACK_TIMEOUT_S,
    }
    port = free_port()
    argv = [
        str(Path(sys.executable).parent / "planar-robot"), "serve", "--port", str(port),
        "--database-url", url, *args,
    ]  # fmt: skip
    with log.open("ab") as out:
        process = subprocess.Popen(
            argv, cwd=tmp_path, env=env, stdout=out, stderr=out, start_new_session=True
        )
    base = f"http://127.0.0.1:{port}"
    try:
        wait_ready(base, process, log, START_S)  # a first start compiles kernels
    except BaseException:
        _end(process, socket, None)
        raise
    return process, log, base


def _end(process: subprocess.Popen, socket: str, adapter_pid: int | None) -> None:
    """Whatever a test left running: the server's group, the adapter."""
    if process.poll() is None:
        os.killpg(process.pid, signal.SIGKILL)
        process.wait(10)
    stop_adapter(socket)
    if adapter_pid is not None and process_alive(adapter_pid):
        os.kill(adapter_pid, signal.SIGKILL)


def test_sigterm_to_serve_stops_the_motion_then_the_adapter(tmp_path: Path) -> None:
    """``kill -TERM`` of ``planar-robot serve`` mid-move (the process only, not its group):
    the server stops the motion under control, then the adapter, and exits with status 0;
    the execution is recorded ``stopped``. (uvicorn re-raises the SIGTERM it handled; with
    the default action that killed serve before it stopped the adapter, which went on.)"""
    url = sqlite_url(tmp_path / "store.sqlite3")
    plan = _longer_plan()
    plan_id = _stored(url, plan)
    socket = default_address(f"serve-sigterm {uuid.uuid4()}")
    process, log, base = _serve(tmp_path, url, socket)
    pid = None
    try:
        eid, pid = _moving(SimpleNamespace(url=base), plan_id)  # type: ignore[arg-type]
        os.kill(process.pid, signal.SIGTERM)
        assert process.wait(RUN_S) == 0, log.read_text()[-3000:]
        assert wait_gone(pid, EXIT_SLACK_S), f"adapter {pid} still runs:\n{log.read_text()}"
        row = _recorded(url, eid)
        assert row is not None and row.state == "stopped", (row, log.read_text()[-3000:])
        assert row.plan_time is not None and row.plan_time < plan.duration, (row, plan.duration)
        text = log.read_text()
        assert "stopping the adapter (any motion first, under control)" in text, text[-3000:]
        assert f"adapter {pid} stopped" in text, text[-3000:]
        assert address_files(socket) == []  # neither serve's nor its adapter's
    finally:
        _end(process, socket, pid)


def _response_in_flight(base: str, plan_id: str) -> socket_module.socket:
    """A trajectory download whose body this test does not read: a request in flight.

    Its status line has arrived (the route runs); the body, 25 MB of CSV at
    2 kHz, fills the socket buffers and holds the response, and so uvicorn's
    graceful shutdown, until the socket is closed.
    """
    host, port = base.removeprefix("http://").split(":")
    sock = socket_module.socket()
    sock.setsockopt(socket_module.SOL_SOCKET, socket_module.SO_RCVBUF, 4096)
    sock.settimeout(RUN_S)
    sock.connect((host, int(port)))
    sock.sendall(
        f"GET /v1/plans/{plan_id}/trajectory?rate_hz=2000 HTTP/1.1\r\nHost: {host}\r\n"
        f"Authorization: Bearer {ADMIN}\r\nAccept: text/csv\r\n\r\n".encode()
    )
    head = sock.recv(64)
    assert head.startswith(b"HTTP/1.1 200"), head
    return sock


@pytest.mark.parametrize("workers", [1, 2])
def test_sigterm_to_serve_stops_the_motion_before_the_requests_in_flight_end(
    tmp_path: Path, workers: int
) -> None:
    """The motion stops at the signal, not once uvicorn's graceful shutdown is over.

    A download is held in flight and the graceful shutdown may wait 600 s for it:
    the execution must still end ``stopped`` (reason shutdown, "the service is
    shutting down (SIGTERM)") while ``serve`` waits, and nothing may start then.
    Once the download is dropped, serve exits 0 and stops the adapter.
    """
    url = sqlite_url(tmp_path / "store.sqlite3")
    plan = _longer_plan()
    plan_id = _stored(url, plan)
    socket = default_address(f"serve-stop-first {uuid.uuid4()}")
    process, log, base = _serve(
        tmp_path, url, socket, "--graceful-shutdown-s", "600", "--workers", str(workers)
    )
    pid = None
    try:
        # Held first: the download's encoding fills the buffers before the motion runs.
        held = _response_in_flight(base, plan_id)
        eid, pid = _moving(SimpleNamespace(url=base), plan_id)  # type: ignore[arg-type]
        os.kill(process.pid, signal.SIGTERM)
        with connect(socket) as adapter:
            status = adapter.wait_recorded(eid, RUN_S)  # a liveness bound, not a timing
            assert status is not None and status.finished, (status, log.read_text()[-3000:])
            assert process.poll() is None, "serve ended: the test held nothing in flight"
            assert (status.state.value, status.reason.value) == ("stopped", "shutdown"), (
                status.detail,
                status.events if hasattr(status, "events") else None,
                log.read_text()[-4000:],
            )
            assert "the service is shutting down (SIGTERM)" in status.detail, status.detail
            with pytest.raises(ExecutionRefusedError) as refused:
                adapter.start(plan, Robot.paper(), Limits(), approach=True)
            assert [r.check for r in refused.value.refusals] == ["shutdown"]
        held.close()
        assert process.wait(RUN_S) == 0, log.read_text()[-3000:]
        assert wait_gone(pid, EXIT_SLACK_S), f"adapter {pid} still runs:\n{log.read_text()}"
        text = log.read_text()
        assert "SIGTERM: stopping any motion under control" in text, text[-3000:]
        assert f"SIGTERM: execution {eid} stopping" in text, text[-3000:]
    finally:
        _end(process, socket, pid)
