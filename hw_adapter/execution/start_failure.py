"""Why an adapter could not start, told to the process that started it.

:func:`~hw_adapter.execution.process.connect_or_spawn` starts the adapter
with the write end of a pipe (its number in :data:`FAILURE_FD_ENV`). An
adapter whose start fails (its controllers cannot be reached, its store
cannot be opened) writes one line there, the error that stopped it, before
it exits; once it listens it closes its end. The starter adds that line to
"the adapter exited with status N", so that the one line a user reads names
the cause (``3 of 3 controllers failed to connect: motor 0
(tcp://10.0.0.7:5000): cannot connect: [Errno 111] Connection refused; motor
1 ...``: :meth:`~hw_adapter.driver.RobotDriver.connect` names every controller
that failed, each cut so that three fit :data:`MAX_CAUSE_BYTES`), not only
the status.
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Mapping

__all__ = ["FAILURE_FD_ENV", "MAX_CAUSE_BYTES", "StartFailurePipe", "StartFailureReport"]

FAILURE_FD_ENV = "PLANAR_ADAPTER_FAILURE_FD"
"""The environment variable holding the pipe's write end, in the adapter."""
MAX_CAUSE_BYTES = 2000
"""At most this much of the cause is written (and read), bytes."""


def _one_line(text: str) -> str:
    return " ".join(text.split())


class StartFailurePipe:
    """The starter's end: a pipe the adapter may write its cause of failure to.

    Use :meth:`child_env` for the adapter's environment and pass
    :attr:`write_fd` in ``pass_fds``; call :meth:`spawned` once it runs,
    :meth:`cause` after it exited, :meth:`close` in the end.
    """

    def __init__(self) -> None:
        self.read_fd, self.write_fd = os.pipe()
        os.set_blocking(self.read_fd, False)

    def child_env(self, env: Mapping[str, str]) -> dict[str, str]:
        """``env`` with :data:`FAILURE_FD_ENV` set to the write end."""
        return {**env, FAILURE_FD_ENV: str(self.write_fd)}

    def spawned(self) -> None:
        """The adapter holds its own copy of the write end: close ours."""
        if self.write_fd >= 0:
            os.close(self.write_fd)
            self.write_fd = -1

    def cause(self) -> str:
        """What the adapter wrote (one line, possibly empty); read after it exited."""
        chunks: list[bytes] = []
        with contextlib.suppress(BlockingIOError):
            while sum(len(c) for c in chunks) < MAX_CAUSE_BYTES:
                chunk = os.read(self.read_fd, MAX_CAUSE_BYTES)
                if not chunk:
                    break
                chunks.append(chunk)
        return _one_line(b"".join(chunks)[:MAX_CAUSE_BYTES].decode("utf-8", "replace"))

    def close(self) -> None:
        """Close both ends (idempotent)."""
        self.spawned()
        if self.read_fd >= 0:
            os.close(self.read_fd)
            self.read_fd = -1


class StartFailureReport:
    """The adapter's end: report the error that stopped its start, or close once it listens.

    Parameters
    ----------
    fd : int
        The pipe's write end (from :data:`FAILURE_FD_ENV`).
    """

    def __init__(self, fd: int) -> None:
        self._fd = fd

    @classmethod
    def from_env(cls, environ: Mapping[str, str]) -> StartFailureReport | None:
        """The report :data:`FAILURE_FD_ENV` names, or None (started by hand, or not a number)."""
        value = environ.get(FAILURE_FD_ENV, "")
        return cls(int(value)) if value.isdigit() else None

    def report(self, exc: BaseException) -> None:
        """Write ``Type: message`` (one line) and close; an end already closed is ignored."""
        if self._fd < 0:
            return
        line = _one_line(f"{type(exc).__name__}: {exc}").encode()[:MAX_CAUSE_BYTES]
        with contextlib.suppress(OSError):  # the starter gave up and closed its end
            os.write(self._fd, line)
        self.close()

    def close(self) -> None:
        """Started: nothing to report (idempotent)."""
        if self._fd >= 0:
            with contextlib.suppress(OSError):
                os.close(self._fd)
            self._fd = -1
