"""Shared fixtures: the paper's robot in both joint orders; each test's environment its own.

The session fails when a test leaves an adapter process running (the pids and
the tests that started them are named): see :mod:`tests.support.processes`. A
SIGTERM to the run ends it as Ctrl-C does, so the teardowns still stop what the
tests started (:func:`tests.support.processes.sigterm_as_ctrl_c`).
"""

from __future__ import annotations

import os
import signal
import time
import uuid
from collections.abc import Iterator

import pytest

from hw_adapter.execution.process import wait_gone
from planner import Robot
from planner.planning.optimal.compiled import CODEGEN_ENV
from tests.support.poses import VARIANTS
from tests.support.processes import (
    EXIT_SLACK_S,
    SESSION_ENV,
    adapter_pids,
    process_alive,
    sigterm_as_ctrl_c,
)

SESSION_TAG = pytest.StashKey[str]()
ADAPTERS_SEEN = pytest.StashKey[dict[int, str]]()
SIGTERM_BEFORE = pytest.StashKey[object]()

# No background C compiles of optimal-control problems during the suite (minutes of CPU
# each, and every size it plans would start one); test_compiled.py sets its own.
os.environ.setdefault(CODEGEN_ENV, "0")


@pytest.fixture(params=VARIANTS)
def robot(request: pytest.FixtureRequest) -> Robot:
    return Robot.paper(request.param)


@pytest.fixture(autouse=True)
def _environment_restored() -> Iterator[None]:
    """Give every test the environment the session started with.

    ``planar-robot serve`` sets ``PLANAR_*`` variables for its uvicorn workers
    (``PLANAR_RUN_MIGRATIONS=false`` once it migrated, ``PLANAR_ADAPTER_SOCKET``);
    a test that runs it in-process would otherwise hand them to every server
    started later in the session.
    """
    saved = dict(os.environ)
    yield
    if os.environ != saved:
        os.environ.clear()
        os.environ.update(saved)


def pytest_configure(config: pytest.Config) -> None:
    # A run ended by SIGTERM (``timeout``, a cancelled CI job, ``kill``) unwinds as Ctrl-C
    # does: the teardowns stop the servers the tests started in sessions of their own.
    config.stash[SIGTERM_BEFORE] = sigterm_as_ctrl_c()


def pytest_unconfigure(config: pytest.Config) -> None:
    if SIGTERM_BEFORE in config.stash:
        signal.signal(signal.SIGTERM, config.stash[SIGTERM_BEFORE])  # type: ignore[arg-type]


def pytest_sessionstart(session: pytest.Session) -> None:
    # Every process the tests start inherits the tag: the adapters of this run are
    # told from those of any other run on the machine.
    session.stash[SESSION_TAG] = os.environ.setdefault(SESSION_ENV, uuid.uuid4().hex)
    session.stash[ADAPTERS_SEEN] = {}


@pytest.fixture(autouse=True)
def _adapters_noted(request: pytest.FixtureRequest) -> Iterator[None]:
    """Note the adapter processes that appeared during this test (torn down last)."""
    yield
    session = request.session
    seen = session.stash[ADAPTERS_SEEN]
    for pid in adapter_pids(session.stash[SESSION_TAG]):
        seen.setdefault(pid, request.node.nodeid)


def pytest_sessionfinish(session: pytest.Session, exitstatus: int) -> None:
    """Fail the run, naming them, when adapter processes the tests started still run."""
    if ADAPTERS_SEEN not in session.stash:
        return
    seen = session.stash[ADAPTERS_SEEN]
    for pid in adapter_pids(session.stash[SESSION_TAG]):
        seen.setdefault(pid, "the last test (seen at the end of the session)")
    deadline = time.monotonic() + EXIT_SLACK_S
    for pid in seen:  # one slack for all of them
        wait_gone(pid, max(0.0, deadline - time.monotonic()))
    leaked = {pid: test for pid, test in seen.items() if process_alive(pid)}
    if not leaked:
        return
    lines = [f"  pid {pid}: first seen after {test}" for pid, test in sorted(leaked.items())]
    reporter = session.config.pluginmanager.get_plugin("terminalreporter")
    message = (
        f"{len(leaked)} adapter process(es) (python -m api.adapter) left running by the tests "
        f"{EXIT_SLACK_S:.0f} s after the session ended (now sent SIGTERM):\n" + "\n".join(lines)
    )
    if reporter is not None:
        reporter.write_line("")
        reporter.write_sep("=", "leaked adapter processes", red=True, bold=True)
        reporter.write_line(message)
    else:
        print(message)
    for pid in leaked:
        try:
            os.kill(pid, signal.SIGTERM)
        except ProcessLookupError:
            pass
    session.exitstatus = pytest.ExitCode.TESTS_FAILED
