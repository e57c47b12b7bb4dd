"""The adapter as its own process: one per address, started on demand, outliving the web workers.

The real-time loop never shares an interpreter with the web server: the
adapter process owns the controllers, the executions and the e-stop latch,
and the service processes talk to it through
:mod:`~hw_adapter.execution.channel`. Files beside the socket ``ADDRESS``:

``ADDRESS.key``
    The HMAC key every connection must prove it knows (mode 0600), written by
    the adapter when it starts. The folder of the default address is private
    to the user (mode 0700).
``ADDRESS.lock``
    An exclusive ``flock`` the adapter holds for its whole life: two adapters
    never own the same controllers.
``ADDRESS.spawn``
    An exclusive ``flock`` held while a service process starts an adapter:
    two workers starting at once start one adapter.

An adapter removes the socket, the key and its lock file as it exits; a
service removes the spawn file once it has started (or found) its adapter: a
clean exit leaves nothing behind. Only a killed process leaves its files,
which the next one at the same address takes over. A lock file exists only
while someone holds it or is about to (:func:`_flock`): its holder removes it
*before* it lets go, and whoever locks it checks afterwards that the path
still names the file it locked, else it opens the path again (the file it
locked was removed meanwhile; another process may hold a new one there).

:func:`connect_or_spawn` is what a service process calls at start: connect
to the adapter if one runs, otherwise start one (in its own session, so that
it outlives the process that started it) and connect. An adapter whose
services all went away exits after ``linger`` seconds with nothing moving.

Its lifecycle is a motion daemon's: SIGTERM or SIGINT (also while it is still
connecting or homing) stops any motion under control, then it exits, logging
both. :func:`stop_adapter` is how whatever started a service ends the adapter
serving it (whichever process that is by then: a service restarts an adapter
that died), also when the service itself was killed.
"""

from __future__ import annotations

import contextlib
import fcntl
import hashlib
import logging
import os
import secrets
import signal
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from types import FrameType

from hw_adapter.errors import AdapterUnavailableError
from hw_adapter.execution.channel import AdapterInfo
from hw_adapter.execution.client import AdapterClient
from hw_adapter.execution.manager import ExecutionManager
from hw_adapter.execution.server import AdapterServer
from hw_adapter.execution.start_failure import StartFailurePipe
from hw_adapter.realtime import SWITCH_INTERVAL

__all__ = [
    "ADAPTER_START_S",
    "ALREADY_RUNNING",
    "SWITCH_INTERVAL",
    "connect",
    "connect_or_spawn",
    "default_address",
    "process_alive",
    "run_adapter",
    "stop_adapter",
    "wait_gone",
]

log = logging.getLogger(__name__)

ALREADY_RUNNING = 3
"""Exit status of an adapter that found another one holding its address."""

ADAPTER_START_S = 300.0
"""Longest wait for a started adapter to listen, s.

It imports the planner, builds the simulator and homes it first; on the first
start in a fresh checkout the simulator's numba kernels compile, about a
minute of one core on a quiet machine and several on a loaded one.
"""

START_NOTICE_S = 10.0
"""After this long a starting adapter's wait is logged once (why it takes long), s."""


def default_address(key: str) -> str:
    """The adapter socket of a service (``key``: what identifies its controllers and store).

    In ``$XDG_RUNTIME_DIR`` (else the temporary folder), in a folder only this
    user may enter.
    """
    base = Path(os.environ.get("XDG_RUNTIME_DIR") or tempfile.gettempdir())
    folder = base / f"planar-robot-{os.getuid()}"
    folder.mkdir(mode=0o700, exist_ok=True)
    folder.chmod(0o700)
    digest = hashlib.sha256(key.encode()).hexdigest()[:16]
    return str(folder / f"adapter-{digest}.sock")


def _key_path(address: str) -> Path:
    return Path(address + ".key")


def _write_key(address: str) -> bytes:
    key = secrets.token_bytes(32)
    path = _key_path(address)
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    try:
        os.fchmod(fd, 0o600)
        os.write(fd, key)
    finally:
        os.close(fd)
    return key


def _read_key(address: str) -> bytes:
    try:
        return _key_path(address).read_bytes()
    except OSError as exc:
        raise AdapterUnavailableError(address, f"no key (no adapter started): {exc}") from None


def _names(path: str, fd: int) -> bool:
    """Whether ``path`` names the file open as ``fd`` (no file there: it does not)."""
    try:
        there = os.stat(path)
    except FileNotFoundError:
        return False
    mine = os.fstat(fd)
    return (there.st_dev, there.st_ino) == (mine.st_dev, mine.st_ino)


def _lock_file(path: str, blocking: bool) -> tuple[int, bool]:
    """Open the file ``path`` names (made if missing) and take its exclusive ``flock``.

    Returns the descriptor and whether the lock is held. Its holder removes
    the file before it lets go, so a lock obtained on a file that ``path`` no
    longer names is worthless: a third process may have made a new file there
    and hold its lock. Then the path is opened again, and so is it when the
    lock was refused on a file already removed (its holder is leaving).
    """
    while True:
        fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o600)
        try:
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | (0 if blocking else fcntl.LOCK_NB))
                held = True
            except BlockingIOError:
                held = False
            if _names(path, fd):
                return fd, held
        except BaseException:
            os.close(fd)
            raise
        os.close(fd)  # removed meanwhile (closing lets go of its lock): the new file


@contextlib.contextmanager
def _flock(path: str, blocking: bool) -> Iterator[bool]:
    """Hold the exclusive ``flock`` of the file ``path`` for the block; whether it is held.

    ``blocking`` False: do not wait for another holder (then False). The file
    is removed before the lock is released, and only by its holder (only if
    ``path`` still names it): no file is left behind, and the removal never
    races another process's lock (see :func:`_lock_file`).
    """
    fd, held = _lock_file(path, blocking)
    try:
        if not held:
            yield False
            return
        try:
            yield True
        finally:
            if _names(path, fd):  # not if someone else removed it: the new file is not ours
                os.unlink(path)
            fcntl.flock(fd, fcntl.LOCK_UN)
    finally:
        os.close(fd)


def run_adapter(
    build: Callable[[], ExecutionManager],
    address: str,
    info: AdapterInfo,
    *,
    home: bool = False,
    linger: float | None = None,
    ready: Callable[[], None] | None = None,
) -> int:
    """The adapter process's main: own the address, open the manager, serve until told to stop.

    Parameters
    ----------
    build : callable
        Makes the (not yet opened) manager: driver, robot, limits, recorder, config.
    address : str
        Unix socket to listen on.
    info : AdapterInfo
    home : bool
        Home the controllers once opened (the mock's simulator: its
        position is known).
    linger : float or None
        See :class:`AdapterServer`.
    ready : callable, optional
        Called once listening.

    Returns
    -------
    int
        The exit status: 0, or :data:`ALREADY_RUNNING`.
    """
    stopping = threading.Event()
    server: AdapterServer | None = None

    def stop(signum: int, frame: FrameType | None) -> None:
        # Never more than setting a flag and waking accept(): the motion is
        # stopped by the main thread once serve_forever returns.
        log.warning("adapter: signal %d: stopping any motion, then exiting", signum)
        stopping.set()
        if server is not None:
            server.shutdown()

    if threading.current_thread() is threading.main_thread():
        # First of all: a signal while the controllers connect or home is not
        # lost (nor, by the default action, a kill with the drives enabled).
        signal.signal(signal.SIGTERM, stop)
        signal.signal(signal.SIGINT, stop)
    with _flock(address + ".lock", blocking=False) as owned:
        if not owned:
            log.info("an adapter already serves %s", address)
            return ALREADY_RUNNING
        sys.setswitchinterval(SWITCH_INTERVAL)
        with contextlib.suppress(FileNotFoundError):
            os.unlink(address)  # left by an adapter that was killed
        manager = build()
        manager.open()
        try:
            if home and not stopping.is_set():
                manager.home()
            server = AdapterServer(manager, address, _write_key(address), info, linger=linger)
            if not stopping.is_set():
                server.serve_forever(ready)
        finally:
            manager.close()  # any motion stops under control first
            for path in (address, address + ".key"):
                with contextlib.suppress(FileNotFoundError):
                    os.unlink(path)
        log.info("adapter at %s stopped", address)
        return 0


def connect(address: str, timeout: float = 5.0) -> AdapterClient:
    """A client connected to the adapter at ``address``.

    Raises
    ------
    AdapterUnavailableError
    """
    client = AdapterClient(address, lambda: _read_key(address))
    client.connect(timeout)
    return client


def connect_or_spawn(
    address: str,
    command: Sequence[str],
    payload: bytes = b"",
    timeout: float = ADAPTER_START_S,
    env: dict[str, str] | None = None,
) -> tuple[AdapterClient, subprocess.Popen[bytes] | None]:
    """Connect to the adapter at ``address``, starting it first when none runs.

    Parameters
    ----------
    address : str
    command : sequence of str
        Starts an adapter for ``address`` (it reads ``payload`` on stdin).
    payload : bytes
        Its configuration.
    timeout : float
        Longest wait for a started adapter to listen, s (see
        :data:`ADAPTER_START_S`); it ends sooner, with the exit status, if the
        adapter exits.
    env : dict, optional
        Its environment (this process's by default).

    Returns
    -------
    client : AdapterClient
    process : subprocess.Popen or None
        The adapter started here (None when one ran already).

    Raises
    ------
    AdapterUnavailableError
        It could not be started or reached; the message says why.

    Notes
    -----
    Whatever interrupts the wait for the adapter started here (an
    ``AdapterUnavailableError`` or a ``KeyboardInterrupt`` alike) sends it
    SIGTERM first, so that no adapter goes on starting without its caller.
    """
    with contextlib.suppress(AdapterUnavailableError):
        return connect(address), None
    deadline = time.monotonic() + timeout
    with _flock(address + ".spawn", blocking=True):
        last: Exception | None = None
        while time.monotonic() < deadline:
            try:
                return connect(address), None  # another worker started it meanwhile
            except AdapterUnavailableError as exc:
                last = exc
            # An adapter that is shutting down still holds it: wait for it to go.
            # A free lock is ours for this instant (we hold the spawn lock: the
            # adapter we start has not begun), so we remove its file as any
            # holder does; one that is held is never touched.
            with _flock(address + ".lock", blocking=False) as free:
                pass
            if free:
                break
            time.sleep(0.1)
        else:
            raise AdapterUnavailableError(
                address, f"an adapter holds the address but does not answer ({last})"
            )
        failure = StartFailurePipe()  # why it could not start, if it cannot
        try:
            proc = subprocess.Popen(
                list(command),
                stdin=subprocess.PIPE,
                env=failure.child_env(os.environ if env is None else env),
                pass_fds=(failure.write_fd,),
                start_new_session=True,
            )
            try:
                failure.spawned()
                assert proc.stdin is not None
                proc.stdin.write(payload)
                proc.stdin.close()
                return _wait_listening(address, proc, deadline, timeout, failure, last)
            except BaseException:
                # Interrupted while it starts (Ctrl-C, a SIGTERM raised as an exception):
                # it runs in its own session, where Ctrl-C does not reach it, and would go
                # on connecting (and homing) alone. SIGTERM stops it under control, also
                # while it connects; one that already exited is not signalled.
                proc.terminate()
                raise
        finally:
            failure.close()


def _wait_listening(
    address: str,
    proc: subprocess.Popen[bytes],
    deadline: float,
    timeout: float,
    failure: StartFailurePipe,
    last: Exception | None,
) -> tuple[AdapterClient, subprocess.Popen[bytes] | None]:
    """Connect to the adapter ``proc`` once it listens; why not, if it exits or never listens.

    ``deadline`` is ``timeout`` s after the start (monotonic clock).
    """
    notice: float | None = time.monotonic() + START_NOTICE_S
    while time.monotonic() < deadline:
        if notice is not None and time.monotonic() > notice:
            notice = None
            log.info(
                "waiting for the adapter (pid %d) to listen: its first start in a checkout "
                "compiles the simulator's kernels (about a minute)",
                proc.pid,
            )
        code = proc.poll()
        if code is not None and code != ALREADY_RUNNING:
            cause = failure.cause()
            raise AdapterUnavailableError(
                address, f"the adapter exited with status {code}" + (f": {cause}" if cause else "")
            )
        try:
            return connect(address), (proc if code is None else None)
        except AdapterUnavailableError as exc:
            last = exc
        time.sleep(0.1)
    proc.terminate()
    raise AdapterUnavailableError(
        address, f"the adapter did not listen within {timeout:.0f} s ({last})"
    )


def process_alive(pid: int) -> bool:
    """The process ``pid`` exists and has not exited (a zombie waiting to be reaped has)."""
    try:
        with open(f"/proc/{pid}/stat", "rb") as f:
            # "pid (comm) state ...": comm may hold spaces and parentheses
            return f.read().rsplit(b")", 1)[1].split()[0] != b"Z"
    except FileNotFoundError:
        return False
    except (OSError, IndexError):  # no /proc: ask the kernel
        try:
            os.kill(pid, 0)
        except ProcessLookupError:
            return False
        except PermissionError:
            return True
        return True


def wait_gone(pid: int, timeout: float) -> bool:
    """Wait until the process ``pid`` has exited, at most ``timeout`` s; whether it has.

    Polls :func:`process_alive` every 50 ms (a liveness bound, not a timing).
    """
    deadline = time.monotonic() + timeout
    while process_alive(pid):
        if time.monotonic() > deadline:
            return False
        time.sleep(0.05)
    return True


def stop_adapter(address: str, timeout: float = 30.0) -> int | None:
    """End the adapter serving ``address``, any motion first, under control; its pid.

    It is asked to shut down over the channel (a controlled stop of any
    motion, then its exit) and waited for. One that does not answer, or is
    still there after ``timeout`` s, gets SIGTERM (the same controlled stop),
    then, ``timeout`` s later, SIGKILL (its controllers' watchdogs stop them).

    Returns
    -------
    int or None
        The pid of the adapter that was ended; None when none served ``address``.
    """
    try:
        client = connect(address, timeout=min(timeout, 5.0))
    except AdapterUnavailableError:
        return None
    with client:
        pid = client.telemetry().info.pid
        try:
            client.shutdown(timeout)
        except AdapterUnavailableError as exc:  # it may have exited before answering
            log.info("adapter %d: shutdown not answered (%s)", pid, exc)
    for sig in (None, signal.SIGTERM, signal.SIGKILL):
        if sig is not None:
            log.warning("adapter %d still runs: %s", pid, signal.Signals(sig).name)
            with contextlib.suppress(ProcessLookupError):
                os.kill(pid, sig)
        if wait_gone(pid, timeout):
            return pid
    return pid
