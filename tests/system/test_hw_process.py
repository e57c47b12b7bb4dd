"""The simulator and the adapter as separate processes: TCP, pseudo-terminals, SIGTERM, kill -9.

Real processes on the wall clock, so nothing timed is asserted: every wait is a
liveness bound (:data:`~tests.support.processes.START_S`,
:data:`~tests.support.processes.RUN_S`) that only catches a hang, and each test
moves on when an event shows (a line printed, a state recorded), never after a
sleep. The executions are buffered (the default): the controllers run from
their queues through host stalls up to the buffered watchdog, the way the
adapter runs beside a loaded service. The watchdogs' timing itself is tested on
virtual time (tests/hw_adapter/test_execution.py).
"""

from __future__ import annotations

import json
import os
import queue
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from hw_adapter.addresses import parse_line_endpoint
from hw_adapter.controller import ProtocolController
from hw_adapter.drivers import transport_for
from hw_adapter.protocol import DriveState, Fault
from hw_adapter.recorder import JsonlRecorder
from tests.support.processes import RUN_S, START_S, WALL_CLOCK_FEEDBACK_TIMEOUT_S

pytestmark = pytest.mark.realtime

PY = sys.executable
ROOT = Path(__file__).resolve().parents[2]


_QUEUES: dict[int, queue.Queue] = {}


def _read_line(proc: subprocess.Popen, timeout: float) -> str:
    """One line of a child's stdout, bounded in time (a reader thread per child)."""
    q = _QUEUES.get(proc.pid)
    if q is None:
        q = _QUEUES[proc.pid] = queue.Queue()

        def pump() -> None:
            for line in proc.stdout:
                q.put(line)
            q.put("")

        threading.Thread(target=pump, daemon=True).start()
    try:
        line = q.get(timeout=timeout)
    except queue.Empty:
        raise TimeoutError("no output from the child process") from None
    if line == "":
        raise EOFError("the child process closed its output")
    return line.strip()


def _rest(proc: subprocess.Popen, timeout: float = RUN_S) -> str:
    """Wait for a child to exit; everything it printed that was not read yet (to its end)."""
    proc.wait(timeout)
    out = []
    while True:
        try:
            out.append(_read_line(proc, START_S))
        except EOFError:
            return "\n".join(out)


SIM_PRIORITY = 40
"""SCHED_FIFO priority of the simulator process, where permitted: it stands for the
controllers' own hardware clocks, which no load on the host delays. Below the
host's loop (``hw_adapter.run``'s and the adapters' 50, their threads 49): a
simulator that fell behind works off its backlog back to back, and at a higher
priority it would starve the host it is there to test. With neither process
under SCHED_FIFO, beside a loaded machine (load 7-8 on two cores), 2 of 20
looped runs of the kill -9 test failed: one with gaps of 219 ms between the
host's cycles (47 replies unanswered, the controllers' watchdog fault), one with
a following error."""


def start_sim(*args: str) -> tuple[subprocess.Popen, list[str]]:
    proc = subprocess.Popen(
        [PY, "-m", "hw_adapter.sim", *args, "--rt", str(SIM_PRIORITY)],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        text=True,
    )
    addrs = []
    while True:
        line = _read_line(proc, START_S)
        if line == "ready":
            return proc, addrs
        addrs.append(line.split()[1])


def stop(proc: subprocess.Popen) -> None:
    if proc.poll() is None:
        proc.terminate()
        try:
            proc.wait(5)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(5)


@pytest.fixture
def tcp_sim():
    proc, addrs = start_sim("--tcp", "127.0.0.1:0")
    yield addrs
    stop(proc)


PROBE_REPLY_TIMEOUT = 5.0
"""A test's status probe waits this long for a reply, s: the simulator process
has no real-time priority and, beside the rest of the suite, may answer late
(a liveness bound; the production link keeps its 250 ms)."""


def controller_status(addr: str):
    c = ProtocolController(transport_for(parse_line_endpoint(addr)), "probe")
    c.link.reply_timeout = PROBE_REPLY_TIMEOUT
    with c:
        return c.status()


def start_adapter(addrs: list[str], record: Path, loops: int) -> subprocess.Popen:
    # Watchdogs wider than the defaults: these tests run beside the rest of the
    # suite on two shared cores, and the simulator's clock is not a drive's
    # (WALL_CLOCK_FEEDBACK_TIMEOUT_S); the watchdogs themselves are tested in
    # tests/hw_adapter/test_execution.py.
    return subprocess.Popen(
        [PY, "-m", "hw_adapter.run", "--controllers", ",".join(addrs),
         "--record", str(record), "--loops", str(loops),
         "--watchdog", "0.05", "--feedback-timeout", str(WALL_CLOCK_FEEDBACK_TIMEOUT_S)],
        cwd=ROOT, stdout=subprocess.PIPE, text=True,
    )  # fmt: skip


def wait_started(proc: subprocess.Popen) -> str:
    while True:
        line = _read_line(proc, START_S)
        if line.startswith("started"):
            return line.split()[1]


@pytest.mark.parametrize("transport", ["tcp", "pty"])
def test_full_plan_against_the_simulator_process(transport: str, tmp_path: Path) -> None:
    proc, addrs = start_sim("--tcp", "127.0.0.1:0") if transport == "tcp" else start_sim("--pty")
    try:
        adapter = start_adapter(addrs, tmp_path / "rec.jsonl", 0)
        out = _rest(adapter)
        assert adapter.returncode == 0
        assert "ended completed" in out, out
    finally:
        stop(proc)


def _recorded_state(record: Path, eid: str, state: str) -> bool:
    """The execution's record holds its change to ``state``."""
    if not record.exists():
        return False
    for line in record.read_text().splitlines():
        try:
            r = json.loads(line)
        except ValueError:  # a line being written
            continue
        if r.get("id") == eid and r.get("kind") == "state" and r.get("detail") == state:
            return True
    return False


def wait_running(adapter: subprocess.Popen, record: Path, eid: str) -> None:
    """Until the execution's record shows it running: the controllers past the approach.

    Not a fixed sleep: on a busy machine the host may still be queueing when a
    sleep ends, and an enabled drive that was never started has no motion to
    stop. The controllers serve one connection at a time: the record tells, not
    a probe. A liveness bound.
    """
    deadline = time.monotonic() + START_S
    while not _recorded_state(record, eid, "running"):
        if adapter.poll() is not None:
            pytest.fail(f"the execution ended before it was seen running: {_rest(adapter)}")
        assert time.monotonic() < deadline, "the plan never started running"
        time.sleep(0.01)


@pytest.mark.slow
def test_sigterm_stops_the_motion_before_the_process_exits(tcp_sim, tmp_path: Path) -> None:
    record = tmp_path / "rec.jsonl"
    adapter = start_adapter(tcp_sim, record, 6)
    eid = wait_started(adapter)
    wait_running(adapter, record, eid)
    adapter.send_signal(signal.SIGTERM)
    adapter.wait(RUN_S)
    assert JsonlRecorder(record).final_state(eid) == ("stopped", "shutdown")
    for addr in tcp_sim:
        st = controller_status(addr)
        # Stopped by the host (no watchdog fault), at rest, disabled.
        assert st.feedback.state is DriveState.DISABLED and not st.feedback.faults
        assert np.abs(st.feedback.velocity).max() < AT_REST


AT_REST = 1e-3
"""Speed of a drive at rest, m/s (the simulator's own test before it leaves ``STOPPING``)."""


def wait_stopped(addr: str, timeout: float):
    """The controller's status once it has left ``MOVING`` and ``STOPPING`` and is at rest
    (or at the deadline).

    At rest as well: a drive that has ended its stop holds its position, and the
    others, still stopping (their watchdogs fire when each last heard from the
    host), push it through the links for a moment (9 mm/s seen under load). A
    liveness bound, not a timing assertion: what is asserted is the state it ends in.
    """
    deadline = time.monotonic() + timeout
    while True:
        st = controller_status(addr)
        moving = st.feedback.state in (DriveState.MOVING, DriveState.STOPPING)
        if not moving and np.abs(st.feedback.velocity).max() < AT_REST:
            return st
        if time.monotonic() > deadline:
            return st
        time.sleep(0.02)


@pytest.mark.slow
def test_kill_9_leaves_the_sim_stopped_by_its_watchdog_and_the_execution_aborted(
    tcp_sim, tmp_path: Path
) -> None:
    """A host killed mid-move: each drive's watchdog stops it, then it shows FAULT.

    As a CiA 402 drive on a communication fault: its fault reaction (a
    controlled stop from the measured state; here ``STOPPING`` with
    ``WATCHDOG`` latched) runs to rest, then the drive is in ``FAULT`` until a
    reset. In buffered mode the watchdog is the buffered one (0.3 s: the
    queues ride through host stalls up to it), so the stop begins 0.3 s after
    the last set-point and ends some 50 ms later, not at once.
    """
    record = tmp_path / "rec.jsonl"
    adapter = start_adapter(tcp_sim, record, 6)
    eid = wait_started(adapter)
    wait_running(adapter, record, eid)  # mid-move
    os.kill(adapter.pid, signal.SIGKILL)
    adapter.wait(RUN_S)
    for addr in tcp_sim:
        st = wait_stopped(addr, RUN_S)
        assert st.feedback.faults & Fault.WATCHDOG, st.feedback.faults
        assert not st.feedback.faults & Fault.UNDERRUN  # stopped before its queue ran dry
        assert st.feedback.state is DriveState.FAULT
        assert np.abs(st.feedback.velocity).max() < AT_REST
    assert eid in JsonlRecorder(record).unfinished()
    restart = start_adapter(tcp_sim, record, 0)
    out = _rest(restart)
    assert f"recovered {eid}" in out
    assert JsonlRecorder(record).final_state(eid) == ("aborted", "adapter_crash")
    # After reset and homing a new execution runs (and ends, recorded). Its completion
    # is not this test's: over real processes under load a buffered execution may
    # still end on the host's feedback timeout (test_full_plan_... is about completing).
    started = [line.split()[1] for line in out.splitlines() if line.startswith("started")]
    assert len(started) == 1 and "\nended " in out, out
    assert JsonlRecorder(record).final_state(started[0]) is not None


FULL_FORCE_WAYPOINTS = [([0.0, 0.0, 0.13], 0.0), ([0.05, 0.03, 0.13], 8.0), ([0.0, 0.0, 0.13], 0.0),
                        ([-0.05, -0.03, 0.13], -8.0), ([0.0, 0.0, 0.13], 0.0)]  # fmt: skip
"""Position (m) and yaw (degrees) of the moves the under-load benchmark plans."""


@pytest.mark.slow
def test_a_plan_at_the_force_limits_tracks_on_the_simulator_process(tcp_sim) -> None:
    """Three executions of a plan that uses the motors' 13 N, over TCP, each within 2 mm.

    A regression test: the queues used to start as far apart as the three
    RUN acknowledgements came, one after the other, from controllers still
    taking in 350 ms of set-points (25-55 ms apart), and the plan faulted on
    following error (11-20 mm) in one to three of three executions, where the
    in-process simulator tracked it to 0.5 mm. The host runs in this process,
    at the adapter's real-time priority where permitted.
    """
    from scipy.spatial.transform import Rotation

    from hw_adapter.drivers import connect
    from hw_adapter.execution import ExecutionConfig, ExecutionManager
    from hw_adapter.recorder import InMemoryRecorder
    from hw_adapter.safety import SafetyConfig
    from planner import Limits, Pose, plan_path
    from planner.robot import Robot

    robot = Robot.paper()
    poses = [
        Pose(np.array(p), Rotation.from_euler("z", yaw, degrees=True).as_matrix())
        for p, yaw in FULL_FORCE_WAYPOINTS
    ]
    limits = Limits()
    plan = plan_path(robot, poses, limits)
    # The feedback watchdog as in start_adapter (the suite's load); the following-error
    # supervision is the default's.
    safety = SafetyConfig(feedback_timeout=WALL_CLOCK_FEEDBACK_TIMEOUT_S)
    config = ExecutionConfig(safety=safety, realtime_priority=50)
    driver = connect(",".join(tcp_sim))
    manager = ExecutionManager(driver, robot, limits, InMemoryRecorder(), config)
    with manager:
        manager.home()
        for approach in (True, False, False):
            st = manager.wait(manager.start(plan, approach=approach), plan.duration + RUN_S)
            assert (st.state.value, st.reason.value) == ("completed", "completed"), st.detail
            assert st.max_tracking_error < 2e-3, st.max_tracking_error
