"""The service's adapter process: the real-time loop in an interpreter of its own.

No web worker runs the loop. The service starts one adapter process per
controller configuration (``planar-robot serve`` before its workers, or the
first worker when the app is started another way) and every worker talks to
it through the bounded channel of :mod:`hw_adapter.execution.channel`. The
adapter owns the controllers, the executions, the e-stop latch and homing,
and records into the plan store itself: a worker that restarts finds it all
as it was, and a motion goes on while no worker runs at all.

The adapter is started in a session of its own (a signal to the web server's
process group does not reach it); ``planar-robot serve`` stops it when it
stops; otherwise it exits ``adapter_linger_s`` after the last worker went
away with nothing moving (long enough for uvicorn to restart a worker).
SIGTERM or SIGINT stops any motion under control, then it exits; once it
has stopped serving, nothing (a thread stuck on a dead link) keeps the
process alive more than :data:`EXIT_GRACE_S`. ``python -m api.adapter`` reads
its :class:`AdapterConfig` as JSON on stdin.

:func:`build_driver` is the one place a controller setting becomes a driver.
"""

from __future__ import annotations

import logging
import os
import sys
import threading
import time
from typing import Literal

from pydantic import BaseModel, Field

from api.settings import Settings
from api.store import ExecutionStore, make_engine
from hw_adapter import (
    ExecutionConfig,
    ExecutionManager,
    RobotDriver,
    SafetyConfig,
    StreamMode,
    driver_for,
    parse_controller_url,
)
from hw_adapter.errors import HardwareError
from hw_adapter.execution.channel import AdapterInfo
from hw_adapter.execution.process import default_address, run_adapter
from hw_adapter.execution.start_failure import StartFailureReport
from hw_adapter.realtime import set_fifo
from planner.model.limits import Limits
from planner.robot import Robot

__all__ = [
    "EXIT_GRACE_S",
    "AdapterConfig",
    "adapter_command",
    "build_driver",
    "build_manager",
    "main",
]

logger = logging.getLogger(__name__)

EXIT_GRACE_S = 10.0
"""Longest an adapter that has stopped serving (its motion stopped, its controllers
closed) may take to exit before it ends itself at once, s."""


class AdapterConfig(BaseModel):
    """What an adapter process is told (JSON on its stdin)."""

    address: str = Field(description="Unix socket to listen on.")
    controller: str = Field(description="The controller URL (the 'controller' setting).")
    database_url: str = Field(description="The store executions are recorded in.")
    robot_variant: str
    sample_rate_hz: float = Field(gt=0, description="Set-points and feedback stored per s.")
    mode: Literal["BUFFERED", "LIVE"] = "BUFFERED"
    lookahead_s: float = Field(0.35, gt=0)
    watchdog_s: float = Field(0.02, gt=0, description="Controller watchdog in live mode, s.")
    buffered_watchdog_s: float = Field(0.3, gt=0)
    feedback_timeout_s: float = Field(0.05, gt=0)
    realtime_priority: int | None = Field(None, ge=1, le=99)
    linger_s: float | None = Field(None, ge=0)

    @classmethod
    def from_settings(cls, settings: Settings) -> AdapterConfig:
        """The adapter of a service with these settings."""
        return cls(
            address=adapter_address(settings),
            controller=settings.controller,
            database_url=settings.database_url,
            robot_variant=settings.robot_variant,
            sample_rate_hz=settings.execution_sample_rate_hz,
            mode=settings.execution_mode.upper(),  # type: ignore[arg-type]
            lookahead_s=settings.lookahead_s,
            watchdog_s=settings.controller_watchdog_s,
            buffered_watchdog_s=settings.buffered_watchdog_s,
            feedback_timeout_s=settings.feedback_timeout_s,
            realtime_priority=settings.realtime_priority or None,
            linger_s=settings.adapter_linger_s,
        )

    def execution_config(self) -> ExecutionConfig:
        """How its executions run.

        A controller URL that fixes the set-point rate or the mode (a CANopen
        bus: its SYNC rate, ``mode=csp|ip``) overrides the settings'.
        """
        address = parse_controller_url(self.controller)
        return ExecutionConfig(
            rate_hz=address.rate_hz or ExecutionConfig.rate_hz,
            mode=address.stream_mode or StreamMode(self.mode),
            lookahead=self.lookahead_s,
            safety=SafetyConfig(
                watchdog=self.watchdog_s,
                buffered_watchdog=self.buffered_watchdog_s,
                feedback_timeout=self.feedback_timeout_s,
            ),
            realtime_priority=self.realtime_priority,
        )


def adapter_address(settings: Settings) -> str:
    """Where the adapter of these settings listens: ``adapter_socket``, or one per configuration."""
    if settings.adapter_socket:
        return settings.adapter_socket
    key = "\n".join((settings.controller, settings.database_url, settings.robot_variant))
    return default_address(key)


def adapter_command() -> list[str]:
    """The command that starts an adapter process (its configuration on stdin)."""
    return [sys.executable, "-m", "api.adapter"]


def build_driver(controller: str, robot: Robot) -> RobotDriver:
    """The driver a controller URL names (not connected; :mod:`hw_adapter.addresses`)."""
    return driver_for(parse_controller_url(controller), robot, Limits())


def build_manager(config: AdapterConfig) -> ExecutionManager:
    """The manager of an adapter process: its driver, and the store as its recorder."""
    robot = Robot.paper(config.robot_variant)
    store = ExecutionStore(make_engine(config.database_url), config.sample_rate_hz)
    return ExecutionManager(
        build_driver(config.controller, robot), robot, Limits(), store, config.execution_config()
    )


def main() -> int:
    """``python -m api.adapter``: serve the adapter an :class:`AdapterConfig` on stdin describes."""
    config = AdapterConfig.model_validate_json(sys.stdin.read())
    logging.basicConfig(
        level=logging.INFO, format="%(levelname)s adapter[%(process)d] %(name)s: %(message)s"
    )
    prio = config.realtime_priority
    # Every thread of the adapter shares the interpreter lock with the loop:
    # none may be preempted by another process while it holds it. They inherit
    # this thread's policy, one step below the loop's.
    refused = set_fifo(None if prio is None else max(1, prio - 1))
    if refused is not None:  # said once, here; the loop does not try again
        logger.warning("no real-time priority (%s): default scheduling", refused)
        config = config.model_copy(update={"realtime_priority": None})
        prio = None
    info = AdapterInfo(
        pid=os.getpid(),
        controller=config.controller,
        mode=config.execution_config().mode.value,
        rate_hz=config.execution_config().rate_hz,
        lookahead=config.lookahead_s,
        realtime_priority=prio,
        started_at=time.time(),
    )
    failure = StartFailureReport.from_env(os.environ)
    try:
        code = run_adapter(
            lambda: build_manager(config),
            config.address,
            info,
            # simulated controllers start afresh with the adapter: their position is known
            home=parse_controller_url(config.controller).simulated,
            linger=config.linger_s,
            ready=None if failure is None else failure.close,  # listening: nothing to report
        )
    except Exception as exc:
        if failure is not None:
            failure.report(exc)  # the starter's one line names it
        if not isinstance(exc, HardwareError):
            raise  # a bug: its traceback
        logger.error("adapter: cannot start: %s", exc)  # the controllers: one line, no traceback
        code = 1
    if failure is not None:
        failure.close()
    _exit_within(EXIT_GRACE_S, code)
    return code


def _exit_within(grace: float, code: int) -> None:
    """End the process ``grace`` s from now if the interpreter has not exited by then.

    The interpreter's exit waits for every non-daemon thread (an execution
    thread, an e-stop sender on a link that never answers): a stopped adapter
    must not live on (its simulator clock ticking at real-time priority) for it.
    """

    def force() -> None:
        names = [t.name for t in threading.enumerate() if t is not threading.current_thread()]
        logger.error("adapter: still running %.0f s after it stopped (%s): exiting", grace, names)
        logging.shutdown()
        os._exit(code)

    timer = threading.Timer(grace, force)
    timer.daemon = True
    timer.start()


if __name__ == "__main__":
    sys.exit(main())
