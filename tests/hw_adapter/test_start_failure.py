"""The pipe a starting adapter tells its starter why it failed through (a real child process)."""

from __future__ import annotations

import os
import subprocess
import sys

from hw_adapter.execution.start_failure import (
    FAILURE_FD_ENV,
    MAX_CAUSE_BYTES,
    StartFailurePipe,
    StartFailureReport,
)

CHILD = """
import os, sys
from hw_adapter.execution.start_failure import StartFailureReport
report = StartFailureReport.from_env(os.environ)
assert report is not None
if sys.argv[1] == "fail":
    report.report(ConnectionError(sys.argv[2]))
    report.report(ValueError("a second report is ignored"))
else:
    report.close()
"""


def _child(*args: str) -> str:
    pipe = StartFailurePipe()
    try:
        proc = subprocess.Popen(
            [sys.executable, "-c", CHILD, *args],
            env=pipe.child_env(os.environ),
            pass_fds=(pipe.write_fd,),
        )
        pipe.spawned()
        assert proc.wait(60) == 0
        return pipe.cause()
    finally:
        pipe.close()


def test_a_failed_start_is_read_as_one_line_naming_the_error() -> None:
    cause = _child("fail", "tcp://10.0.0.7:5000: cannot connect:\n  [Errno 111] refused")
    assert cause == "ConnectionError: tcp://10.0.0.7:5000: cannot connect: [Errno 111] refused"


def test_a_started_adapter_reports_nothing() -> None:
    assert _child("started") == ""


def test_a_long_cause_is_cut() -> None:
    cause = _child("fail", "x" * (3 * MAX_CAUSE_BYTES))
    assert cause.startswith("ConnectionError: xxx") and len(cause) == MAX_CAUSE_BYTES


def test_no_report_without_the_variable() -> None:
    assert StartFailureReport.from_env({}) is None
    assert StartFailureReport.from_env({FAILURE_FD_ENV: "not-a-number"}) is None


def test_a_pipe_closes_once() -> None:
    pipe = StartFailurePipe()
    pipe.close()
    pipe.close()  # idempotent
