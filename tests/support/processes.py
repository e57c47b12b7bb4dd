"""Child processes of the tests: how long to wait for them, and the adapters left behind.

The waits are liveness bounds (:data:`START_S`, :data:`RUN_S`,
:data:`EXIT_SLACK_S`): generous, they only catch a hang, and nothing timed is
asserted with them.

Adapter processes (``python -m api.adapter``) a test run leaves behind: an
adapter outlives the server that started it by design (a restart of the
web workers keeps it), so a test harness that starts a server must also end
its adapter (:func:`hw_adapter.execution.process.stop_adapter`). The session
of ``tests/conftest.py`` notes every adapter that appears during a test and
fails, naming the pids and the tests, when one is still running at the end.
Only its own: the adapters whose environment carries the session's tag
(:data:`SESSION_ENV`, inherited through every server a test starts), not those
of another test run on the same machine.
"""

from __future__ import annotations

import os
import signal
from pathlib import Path
from types import FrameType

from hw_adapter.execution.process import ADAPTER_START_S, process_alive

SESSION_ENV = "PYTEST_PLANAR_SESSION"
"""Environment variable tagging the processes a test session starts (not ``PLANAR_*``:
the start-up tests hand their servers an environment without those)."""

ADAPTER_MODULE = b"api.adapter"
"""What an adapter's command line holds (``python -m api.adapter``)."""

START_S = ADAPTER_START_S
"""Longest wait for a child process (a simulator, an adapter) to say it is ready, or for
the next line it prints, s: its first start in a checkout compiles numba kernels, several
minutes of a loaded machine (a liveness bound)."""

RUN_S = 120.0
"""Longest wait for a child to run its plan to the end and exit, or for a drive to come
to rest, s (a liveness bound: the plans of these tests last a few seconds)."""

EXIT_SLACK_S = 15.0
"""Longest wait at the end of the session for adapters still stopping, s (a liveness
bound: an adapter asked to stop ends its motion, closes its controllers and exits)."""


HOST_TIMING_REASONS = ("host_stall",)
"""End reasons a motion streamed on the wall clock by a real adapter process may get on a
loaded machine whatever the code does: the host fell behind its controllers and the
adapter stopped the motion, as it must (a process test whose subject is not timing may
accept them, by name, for a motion it only needs run)."""


WALL_CLOCK_FEEDBACK_TIMEOUT_S = 0.5
"""The host's feedback timeout (``PLANAR_FEEDBACK_TIMEOUT_S``, ``SafetyConfig.feedback_timeout``;
the service's default is 50 ms) for motions that run on this machine's wall clock with the
mock's simulator (its process, or its clock thread in the test's), in a test whose subject is
not that bound, s.

The hypervisor of this shared two-core machine takes a vCPU away for 50-100 ms at a time (10 %
of the CPU time in a loaded run of ``tests/system/test_executions_under_load.py``, ``steal`` in
``/proc/stat``), and whatever thread was on it waits with it: no priority inside the machine
moves a thread that the machine believes is running. A probe at each ``feedback_lost`` of that
test and of the web-server restart test (2026-12-18, eight aborts at 50 ms) found, never a
controller that had stopped answering, but:

* the simulator's process, which stands for the three drives' own clocks, silent on all three
  motors, nothing waiting in the host's sockets (four aborts);
* or silent on some, while the host's own receive thread of another motor sat runnable on the
  held vCPU with 5.9 kB of replies (some 50 ms of them) waiting unread in its socket (four).

A drive's clock is not stopped by a hypervisor; on this machine the simulator's is. So these
tests give the host 0.5 s (the 50 ms bound was missed by 0.3-0.6 ms in three CI runs); what
the bound does is tested on virtual time, exact to one cycle (``tests/hw_adapter``:
``test_execution.py``, ``test_supervision.py``)."""


def sigterm_as_ctrl_c() -> object:
    """From now on SIGTERM raises ``KeyboardInterrupt`` in the main thread, as Ctrl-C does.

    A test or a benchmark starts its servers in sessions of their own (a signal to the
    harness's group must not reach them mid-test), so SIGTERM's default action, which ends
    the harness on the spot, left them running: ``timeout -s TERM 45 pytest
    tests/system/test_executions_under_load.py`` left its ``planar-robot serve``, and with it
    the adapter it is connected to (a connected service keeps an adapter from lingering out),
    running until killed (measured 2026-12-18; one such adapter ran idle for two hours). As an
    interrupt, the harness's ``finally`` blocks and fixture teardowns run and stop them.
    Call it from the main thread.

    Returns
    -------
    The handler it replaced, for :func:`signal.signal`.
    """

    def interrupt(signum: int, frame: FrameType | None) -> None:
        raise KeyboardInterrupt(f"signal {signum} (SIGTERM)")

    return signal.signal(signal.SIGTERM, interrupt)


def adapter_pids(tag: str) -> set[int]:
    """Pids of the running adapter processes (as ``pgrep -f api.adapter``) tagged ``tag``."""
    mark = f"{SESSION_ENV}={tag}".encode()
    out = set()
    uid = os.getuid()
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            if entry.stat().st_uid != uid:
                continue
            argv = (entry / "cmdline").read_bytes().split(b"\0")
            if ADAPTER_MODULE not in argv:
                continue
            environ = (entry / "environ").read_bytes().split(b"\0")
        except OSError:  # it exited meanwhile
            continue
        if mark in environ and process_alive(int(entry.name)):
            out.add(int(entry.name))
    return out


def address_files(address: str) -> list[str]:
    """The names of the socket ``address`` and of the files beside it (``ADDRESS.*``).

    An adapter that exits cleanly, and the services that started it, leave none
    (hw_adapter/execution/process.py, "Files beside the socket").
    """
    socket = Path(address)
    return sorted(p.name for p in socket.parent.glob(socket.name + "*"))
