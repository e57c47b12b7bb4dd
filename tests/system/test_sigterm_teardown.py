"""A test run ended by SIGTERM still stops the servers its tests started.

The servers the tests start run in sessions of their own, so SIGTERM's default
action (the test process ends on the spot, no teardown) left them running: an
orphaned ``planar-robot serve`` stays connected to its adapter, which then never
lingers out. ``tests/conftest.py`` turns SIGTERM into Ctrl-C
(:func:`tests.support.processes.sigterm_as_ctrl_c`). Here a child test run, with
this suite's conftest as its plugin, starts a stand-in server in a session of its
own from a fixture, and is sent SIGTERM mid-test: the fixture's teardown must stop
the server. The waits are liveness bounds.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from hw_adapter.execution.process import wait_gone
from tests.support.api import ROOT
from tests.support.processes import EXIT_SLACK_S, START_S, process_alive

pytestmark = pytest.mark.realtime

CHILD_TEST = """
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

FOLDER = Path(os.environ["SIGTERM_TEST_FOLDER"])


@pytest.fixture
def server():
    # a stand-in for 'planar-robot serve', started as the suite's harnesses start it
    proc = subprocess.Popen(
        [sys.executable, "-c", "import time; time.sleep(600)"], start_new_session=True
    )
    (FOLDER / "server.pid").write_text(str(proc.pid))
    try:
        yield proc
    finally:
        proc.terminate()
        proc.wait(30)
        (FOLDER / "torn-down").write_text("yes")


def test_mid_run(server):
    (FOLDER / "running").write_text("yes")
    time.sleep(600)
"""


def _wait_for(path: Path, bound: float) -> None:
    deadline = time.monotonic() + bound
    while not path.exists():
        assert time.monotonic() < deadline, f"{path.name} not written within {bound:.0f} s"
        time.sleep(0.05)


def test_sigterm_to_the_test_run_tears_down_the_servers_it_started(tmp_path: Path) -> None:
    (tmp_path / "test_child.py").write_text(CHILD_TEST)
    (tmp_path / "pytest.ini").write_text("[pytest]\n")  # not this checkout's settings
    env = {**os.environ, "SIGTERM_TEST_FOLDER": str(tmp_path), "PYTHONPATH": str(ROOT)}
    run = subprocess.Popen(
        [sys.executable, "-m", "pytest", "-q", "-p", "tests.conftest", "-p", "no:cacheprovider",
         "-c", str(tmp_path / "pytest.ini"), str(tmp_path / "test_child.py")],
        cwd=tmp_path, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
    )  # fmt: skip
    server_pid = None
    try:
        _wait_for(tmp_path / "running", START_S)
        server_pid = int((tmp_path / "server.pid").read_text())
        assert process_alive(server_pid)
        run.send_signal(signal.SIGTERM)
        out, _ = run.communicate(timeout=EXIT_SLACK_S * 4)
        assert (tmp_path / "torn-down").exists(), f"no teardown after SIGTERM:\n{out}"
        assert wait_gone(server_pid, EXIT_SLACK_S), f"server {server_pid} still runs:\n{out}"
        assert run.returncode != 0, out  # an interrupted run, not a pass
    finally:
        if run.poll() is None:
            run.kill()
            run.wait(10)
        if server_pid is not None and process_alive(server_pid):
            os.kill(server_pid, signal.SIGKILL)
