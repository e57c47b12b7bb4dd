"""Run the service with uvicorn (what ``planar-robot serve`` does).

Once this run's service answers ``/readyz`` (its workers' answers carry the
run's id: not another server on the port), a framed block is printed last on
stdout with the page's link (``http://127.0.0.1:8000/ui/#token=...`` when the
token was generated for this run), so that it is the first thing one sees
after ``make run``'s install output and uvicorn's start-up lines.
"""

from __future__ import annotations

import contextlib
import copy
import errno
import logging
import os
import secrets
import signal
import socket
import subprocess
import sys
import threading
import time
import urllib.error
import urllib.request
from collections.abc import Iterator
from pathlib import Path
from types import FrameType
from typing import TextIO

from pydantic import ValidationError
from uvicorn.config import LOGGING_CONFIG

from api.adapter import AdapterConfig, adapter_command
from api.routes.health import SERVE_RUN_ENV, SERVE_RUN_HEADER
from api.settings import Settings, load_settings
from api.stop_first import MotionStopFirst, run_uvicorn
from api.store import make_engine, run_migrations
from hw_adapter.errors import AdapterUnavailableError
from hw_adapter.execution.client import AdapterClient
from hw_adapter.execution.process import connect_or_spawn, stop_adapter

__all__ = ["ServeConfigError", "ready_banner", "serve", "settings_error"]

READY_WAIT_S = 600.0
"""Longest the announcer waits for ``/readyz`` before giving up (silently), s."""
GRACEFUL_SHUTDOWN_S = 5.0
"""Default time the requests in flight get to finish once the server is stopped, s."""
ADAPTER_STOP_S = 30.0
"""Longest wait for the adapter this server started to exit once it was stopped, s."""
SECRET_SETTINGS = frozenset({"api_token", "tokens"})
"""Settings whose refused values :func:`settings_error` does not echo (they hold tokens)."""
READY_PROBE = "/readyz?probe=ready-banner"
"""The announcer's readiness probe: left out of uvicorn's access log (it is not traffic)."""


class QuietReadyProbe(logging.Filter):
    """Drops uvicorn's access-log lines of the announcer's own probes."""

    def filter(self, record: logging.LogRecord) -> bool:
        """False for a line about :data:`READY_PROBE`."""
        args = record.args if isinstance(record.args, tuple) else ()
        return not (len(args) >= 3 and args[2] == READY_PROBE)


def _log_config() -> dict[str, object]:
    """Uvicorn's logging configuration, with :class:`QuietReadyProbe` on the access log."""
    config = copy.deepcopy(LOGGING_CONFIG)
    config.setdefault("filters", {})["ready_probe"] = {"()": QuietReadyProbe}
    config["handlers"]["access"]["filters"] = ["ready_probe"]
    return config


logger = logging.getLogger(__name__)


class ServeConfigError(ValueError):
    """What keeps ``serve`` from starting (the CLI: one line, exit status 2).

    Options that cannot work together, a refused setting, a port that cannot
    be listened on, or an adapter that cannot be started.
    """


class Terminated(BaseException):
    """SIGTERM reached this process: an orderly exit, through ``serve``'s clean-up.

    A ``BaseException`` (as ``KeyboardInterrupt``), so that no ``except
    Exception`` on its way swallows it.
    """


def _raise_terminated(signum: int, frame: FrameType | None) -> None:
    raise Terminated(signum)


@contextlib.contextmanager
def _stop_signals_handled() -> Iterator[None]:
    """SIGTERM raises :class:`Terminated` here (in the main thread) instead of killing us.

    uvicorn handles SIGTERM while it serves, shuts down gracefully, restores
    the handler it found (this one) and raises the signal again; with the
    default action that re-raise killed the process before the adapter was
    stopped. SIGINT keeps Python's handler (``KeyboardInterrupt``), which the
    clean-up may set to ignored: both are restored on the way out. Outside the
    main thread (signals cannot be set there) nothing changes.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous_int = signal.getsignal(signal.SIGINT)
    previous_term = signal.signal(signal.SIGTERM, _raise_terminated)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous_term)
        if previous_int is not None:  # None: not set from Python, nothing to restore
            signal.signal(signal.SIGINT, previous_int)


def serve(
    *,
    host: str = "127.0.0.1",
    port: int = 8000,
    workers: int = 1,
    database_url: str | None = None,
    settings_file: Path | None = None,
    log_level: str = "info",
    graceful_shutdown_s: float = GRACEFUL_SHUTDOWN_S,
) -> None:
    """Migrate the store once, then serve ``api.main:create_app`` with uvicorn.

    Options reach the app (one per uvicorn worker process) through
    ``PLANAR_*`` environment variables. When no token is configured, one is
    generated here, shown once, and shared by every worker.

    The adapter process (the controllers and the real-time loop) is started
    here, before the workers, and every worker connects to it: a worker that
    uvicorn restarts finds the executions, the e-stop latch and homing as they
    were. When the server stops (Ctrl-C, SIGTERM), the adapter serving its
    socket is stopped, any motion first, under control (also one a worker
    started after the first one died); if this process is killed instead, the
    adapter goes on and the next server connects to it again, or it exits
    ``adapter_linger_s`` after the last worker went away with nothing moving.

    Parameters
    ----------
    host, port : str, int
        Where to listen; loopback unless told otherwise.
    workers : int
        uvicorn worker processes (each with its own planning pool; all share
        the one adapter process).
    database_url : str, optional
        Overrides ``PLANAR_DATABASE_URL``.
    settings_file : Path, optional
        TOML or JSON settings (``PLANAR_SETTINGS_FILE``).
    log_level : str
        uvicorn's log level.
    graceful_shutdown_s : float
        Once stopped, how long the requests in flight may take to finish, s
        (the motion stops first, at the signal: :mod:`api.stop_first`).

    Raises
    ------
    ServeConfigError
        Before anything is started: a setting refused, the port in use (or
        not one to listen on); or the adapter could not be started.
    """
    logging.basicConfig(level=log_level.upper(), format="%(levelname)s %(name)s: %(message)s")
    if database_url is not None:
        os.environ["PLANAR_DATABASE_URL"] = database_url
    if settings_file is not None:
        os.environ["PLANAR_SETTINGS_FILE"] = str(settings_file)
    settings = _load_settings()
    _check_port_free(host, port)
    generated: str | None = None
    if settings.api_token is None and not settings.tokens:
        generated = secrets.token_urlsafe(32)
        os.environ["PLANAR_API_TOKEN"] = generated
        logger.warning("no API token configured; this run's token (every scope): %s", generated)
    if settings.run_migrations:
        engine = make_engine(settings.database_url)
        run_migrations(engine)
        engine.dispose()
        os.environ["PLANAR_RUN_MIGRATIONS"] = "false"  # done once, not per worker
    config = AdapterConfig.from_settings(settings)
    os.environ["PLANAR_ADAPTER_SOCKET"] = config.address  # every worker connects to this one
    with _stop_signals_handled():
        try:
            _serve_with_adapter(
                config,
                settings,
                host=host,
                port=port,
                workers=workers,
                log_level=log_level,
                generated=generated,
                graceful_shutdown_s=graceful_shutdown_s,
            )
        except Terminated:
            logger.info("stopped on SIGTERM")
        except KeyboardInterrupt:  # Ctrl-C before uvicorn ran (which handles its own)
            logger.info("stopped on Ctrl-C (SIGINT)")


def _serve_with_adapter(
    config: AdapterConfig,
    settings: Settings,
    *,
    host: str,
    port: int,
    workers: int,
    log_level: str,
    generated: str | None,
    graceful_shutdown_s: float,
) -> None:
    """Start (or find) the adapter, serve until a stop signal, then stop the adapter.

    A SIGTERM or Ctrl-C while the adapter starts (:class:`Terminated` or
    ``KeyboardInterrupt``, raised here) stops whatever adapter serves the
    address by then: it runs in its own session, so Ctrl-C does not reach it,
    and one still connecting its controllers would otherwise go on alone.
    """
    import uvicorn

    try:
        adapter, started = connect_or_spawn(
            config.address, adapter_command(), config.model_dump_json().encode()
        )
    except AdapterUnavailableError as exc:
        raise ServeConfigError(
            f"cannot start the adapter for PLANAR_CONTROLLER={settings.controller!r}: {exc}"
        ) from exc
    except (Terminated, KeyboardInterrupt) as exc:
        _ignore_further_stop_signals()
        what = "SIGTERM" if isinstance(exc, Terminated) else "Ctrl-C (SIGINT)"
        logger.info("%s while the adapter started: stopping it (if not listening: idle exit)", what)
        stop_adapter(config.address)
        raise
    base = f"http://{_browsable(host)}:{port}"
    run_id = secrets.token_hex(8)
    os.environ[SERVE_RUN_ENV] = run_id  # /readyz of this run's workers says it
    threading.Thread(
        target=_announce_when_ready,
        args=(base, generated, sys.stdout, run_id),
        name="ready-banner",
        daemon=True,
    ).start()
    stop_first = MotionStopFirst(adapter)
    try:
        run_uvicorn(
            uvicorn.Config(
                "api.main:create_app",
                factory=True,
                host=host,
                port=port,
                workers=workers,
                log_level=log_level,
                timeout_graceful_shutdown=graceful_shutdown_s,
                log_config=_log_config(),
            ),
            on_signal=stop_first.signalled,
        )
    finally:
        _stop_adapter(adapter, config.address, started)


def _ignore_further_stop_signals() -> None:
    """Already stopping: a second SIGTERM or Ctrl-C must not leave us half-way out.

    Main thread only; :func:`_stop_signals_handled` restores both handlers.
    """
    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGTERM, signal.SIG_IGN)
        signal.signal(signal.SIGINT, signal.SIG_IGN)


def _stop_adapter(
    adapter: AdapterClient,
    address: str,
    started: subprocess.Popen[bytes] | None,
) -> None:
    """Stop the adapter serving ``address`` (any motion first); further signals wait for it."""
    _ignore_further_stop_signals()
    adapter.close()
    logger.info("stopping the adapter (any motion first, under control)")
    pid = stop_adapter(address)
    logger.info("adapter %s stopped", pid if pid is not None else "(none running)")
    if started is not None:  # reap it (it exited, or another one served the socket)
        with contextlib.suppress(subprocess.TimeoutExpired):
            started.wait(ADAPTER_STOP_S)


def _load_settings() -> Settings:
    """:func:`load_settings`, a value it refuses as a :class:`ServeConfigError` (one line)."""
    try:
        return load_settings()
    except ValidationError as exc:
        raise ServeConfigError(settings_error(exc)) from None
    except (FileNotFoundError, ValueError) as exc:  # the settings file: missing, not TOML/JSON
        raise ServeConfigError(f"settings: {exc}") from None


def settings_error(exc: ValidationError) -> str:
    """One line naming each refused setting, its environment variable, value and what is expected.

    Parameters
    ----------
    exc : pydantic.ValidationError
        What :class:`~api.settings.Settings` raised.
    """
    parts = []
    for error in exc.errors():
        name = ".".join(str(part) for part in error["loc"]) or "settings"
        field = str(error["loc"][0]) if error["loc"] else ""
        variable = f"PLANAR_{field.upper()}" if field in Settings.model_fields else None
        expected = error["msg"].removeprefix("Value error, ")
        where = f"{variable} (setting {name})" if variable else f"setting {name}"
        if error["type"] == "missing":
            parts.append(f"{where}: {expected}")
        elif field in SECRET_SETTINGS:  # a token, or a list of them: never echoed
            parts.append(f"{where}=<not shown: it holds a token>: {expected}")
        else:
            parts.append(f"{where}={error['input']!r}: {expected}")
    return "invalid settings: " + "; ".join(" ".join(p.split()) for p in parts)


def _check_port_free(host: str, port: int) -> None:
    """Raise :class:`ServeConfigError` when ``host:port`` cannot be listened on (say, in use).

    Bound as uvicorn binds (``SO_REUSEADDR``, so a port in TIME_WAIT is free)
    and released at once: checked before the store is migrated and the adapter
    started, so that a second server on a port in use starts nothing (and
    never stops the adapter of the server answering there).
    """
    try:
        infos = socket.getaddrinfo(host, port, type=socket.SOCK_STREAM, flags=socket.AI_PASSIVE)
    except socket.gaierror as exc:
        raise ServeConfigError(f"cannot listen on {host}:{port}: {exc.strerror}") from None
    family, kind, proto, _, address = infos[0]
    with socket.socket(family, kind, proto) as probe:
        probe.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            probe.bind(address)
            probe.listen(1)
        except OSError as exc:
            if exc.errno == errno.EADDRINUSE:
                raise ServeConfigError(
                    f"port {port} on {host} is already in use (another server listens there;"
                    " stop it or choose another --port)"
                ) from None
            raise ServeConfigError(
                f"cannot listen on {host}:{port}: {exc.strerror or exc}"
            ) from None


def _browsable(host: str) -> str:
    """A host a browser on this machine can open for a listening address."""
    if host in ("0.0.0.0", "", "::"):
        return "127.0.0.1"
    return f"[{host}]" if ":" in host else host


def ready_banner(base: str, token: str | None) -> str:
    """The framed block printed once the service is ready.

    Parameters
    ----------
    base : str
        ``http://host:port`` of the service.
    token : str or None
        The token generated for this run (it goes into the page's link), or
        None when tokens are configured (the link then asks for one).
    """
    page = f"{base}/ui/" + (f"#token={token}" if token else "")
    lines = [
        "planar-robot is ready",
        "",
        f"  web page   {page}",
        f"  API        {base}/v1   (Authorization: Bearer <token>; see {base}/docs)",
    ]
    if token:
        lines.append(f"  token      {token}   (generated for this run, every scope)")
    else:
        lines.append("  token      the one configured (PLANAR_API_TOKEN or tokens)")
    lines.append("  stop       Ctrl-C")
    width = max(len(line) for line in lines) + 4
    rule = "=" * width
    return "\n".join(["", rule, *(f"  {line}" for line in lines), rule, ""]) + "\n"


def _announce_when_ready(base: str, token: str | None, out: TextIO, run_id: str) -> None:
    """Print :func:`ready_banner` once ``/readyz`` is 200 *from this run's server*.

    The answer must carry ``run_id`` in :data:`~api.routes.health.SERVE_RUN_HEADER`:
    another server answering on the port (this one failed to bind it) is not
    announced. Gives up silently after :data:`READY_WAIT_S`.
    """
    end = time.monotonic() + READY_WAIT_S
    while time.monotonic() < end:
        try:
            with urllib.request.urlopen(base + READY_PROBE, timeout=2.0) as answer:
                if answer.status == 200 and answer.headers.get(SERVE_RUN_HEADER) == run_id:
                    break
        except (urllib.error.URLError, OSError):
            pass
        time.sleep(0.2)
    else:
        return
    time.sleep(0.3)  # let uvicorn's start-up lines come first: the banner comes last
    out.write(ready_banner(base, token))
    out.flush()
