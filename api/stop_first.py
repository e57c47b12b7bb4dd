"""SIGTERM and Ctrl-C stop the motion first, then the web server shuts down.

uvicorn answers SIGTERM or SIGINT with a graceful shutdown: it stops
listening, then waits up to ``timeout_graceful_shutdown`` for the requests in
flight. A motion the adapter streams meanwhile would go on for all that
time. :func:`run_uvicorn` runs uvicorn as ``uvicorn.run`` does, with one
difference: the signal, before uvicorn's own handling of it, wakes a
:class:`MotionStopFirst` that asks the adapter to *drain* (a controlled stop
of any motion, and no new execution or homing while this server's
connection stays open). Only then does uvicorn's shutdown go on; the server's
clean-up stops the adapter last.
"""

from __future__ import annotations

import logging
import signal
import sys
import threading
from collections.abc import Callable
from types import FrameType

import uvicorn
from uvicorn.supervisors import Multiprocess

from hw_adapter.errors import AdapterUnavailableError
from hw_adapter.execution.client import AdapterClient

__all__ = ["STARTUP_FAILURE", "MotionStopFirst", "run_uvicorn"]

STARTUP_FAILURE = 3
"""uvicorn's exit status when its one server did not start."""
STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)
"""The signals that end the server (and so, first, any motion)."""

logger = logging.getLogger(__name__)


class MotionStopFirst:
    """Drains the adapter as soon as a stop signal arrives, on a thread of its own.

    :meth:`signalled` is all a signal handler calls: it sets an event and
    returns (no I/O in the handler); the thread, waiting on that event, sends
    the drain over the adapter's e-stop connection (never refused, never
    queued behind a command) and logs what it stopped.

    Parameters
    ----------
    adapter : AdapterClient
        Connected; kept open until the server's clean-up (the adapter holds
        the drain while its e-stop connection is open).
    """

    def __init__(self, adapter: AdapterClient) -> None:
        self.adapter = adapter
        self._signal = threading.Event()
        self._signum = 0
        self._thread = threading.Thread(target=self._drain, name="stop-first", daemon=True)
        self._thread.start()

    def signalled(self, signum: int) -> None:
        """A stop signal arrived: wake the thread (signal-handler safe; only the first counts)."""
        if not self._signal.is_set():
            self._signum = signum
            self._signal.set()

    def _drain(self) -> None:
        self._signal.wait()
        name = signal.Signals(self._signum).name
        logger.warning(
            "%s: stopping any motion under control and refusing new ones, "
            "before the web server shuts down",
            name,
        )
        try:
            stopped = self.adapter.drain(name)
        except AdapterUnavailableError as exc:
            logger.error("%s: the adapter did not take the stop (%s): stopped last", name, exc)
        else:
            logger.info(
                "%s: %s", name, f"execution {stopped} stopping" if stopped else "nothing was moving"
            )


class _StopFirstServer(uvicorn.Server):
    """uvicorn's server whose exit signal calls ``on_signal`` first."""

    def __init__(self, config: uvicorn.Config, on_signal: Callable[[int], None]) -> None:
        super().__init__(config)
        self._on_signal = on_signal

    def handle_exit(self, sig: int, frame: FrameType | None) -> None:
        if sig in STOP_SIGNALS:
            self._on_signal(sig)
        super().handle_exit(sig, frame)


def _stop_first_handlers(on_signal: Callable[[int], None]) -> None:
    """Wrap the handlers installed for :data:`STOP_SIGNALS`: ``on_signal`` first, then theirs."""
    for sig in STOP_SIGNALS:
        theirs = signal.getsignal(sig)
        if not callable(theirs):  # SIG_DFL or SIG_IGN: nothing of uvicorn's to keep
            continue

        def handler(
            signum: int,
            frame: FrameType | None,
            theirs: Callable[[int, FrameType | None], object] = theirs,
        ) -> None:
            on_signal(signum)
            theirs(signum, frame)

        signal.signal(sig, handler)


def run_uvicorn(config: uvicorn.Config, on_signal: Callable[[int], None]) -> None:
    """Serve ``config`` as ``uvicorn.run`` does; SIGTERM and SIGINT call ``on_signal`` first.

    One worker: a ``uvicorn.Server`` whose ``handle_exit`` calls it. Several:
    uvicorn's ``Multiprocess`` supervisor, whose handlers (installed when it
    is made) are wrapped. No reload.

    Parameters
    ----------
    config : uvicorn.Config
        With the app as an import string (``factory=True``).
    on_signal : callable
        Called with the signal number, in the signal handler: it must return
        at once (:meth:`MotionStopFirst.signalled`).

    Raises
    ------
    SystemExit
        :data:`STARTUP_FAILURE` when the one server did not start (as
        ``uvicorn.run``).
    """
    if config.workers > 1:
        supervisor = Multiprocess(config, sockets=[config.bind_socket()])
        _stop_first_handlers(on_signal)
        supervisor.run()
        return
    config.load_app()
    server = _StopFirstServer(config, on_signal)
    try:
        server.run()
    except KeyboardInterrupt:  # as uvicorn.run: a second Ctrl-C during the shutdown
        pass
    if not server.started:
        sys.exit(STARTUP_FAILURE)
