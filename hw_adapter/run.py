r"""Run one plan on the controllers a URL names: ``python -m hw_adapter.run``.

::

    python -m hw_adapter.run --controllers tcp://127.0.0.1:4001,127.0.0.1:4002,127.0.0.1:4003 \\
        --record executions.jsonl [--loops 3] [--mode BUFFERED|LIVE]
    python -m hw_adapter.run --controllers 'canopen://socketcan/can0?nodes=1,2,3' --record ...

``--controllers`` takes every controller URL of :mod:`hw_adapter.addresses`
(the same as ``PLANAR_CONTROLLER``). A CANopen URL fixes the set-point rate
(``rate_hz``) and the mode (``mode=csp`` LIVE, ``mode=ip`` BUFFERED).

Homes, runs the demo plan (an approach move first if needed), prints the
status, exits. SIGTERM stops the motion under control before exiting. On start,
executions a previous crash left unfinished are marked aborted and homing is
done again before any motion.

The loop runs under SCHED_FIFO ``--realtime-priority`` (50, as the service's
``PLANAR_REALTIME_PRIORITY``; its other threads one below) where the process
may have it, and says so once when it may not: a host at ordinary priority on
a loaded machine stalls for hundreds of ms, and its controllers' watchdogs
then stop the motion.
"""

from __future__ import annotations

import argparse
import logging
import sys

from hw_adapter.addresses import ControllerUrlError, parse_controller_url
from hw_adapter.controller import StreamMode
from hw_adapter.demo import DEMO_LIMITS, demo_plan
from hw_adapter.drivers import driver_for
from hw_adapter.execution import ExecutionConfig, ExecutionManager
from hw_adapter.realtime import set_fifo
from hw_adapter.recorder import JsonlRecorder
from hw_adapter.safety import SafetyConfig
from planner.robot import Robot


def main(argv: list[str] | None = None) -> int:
    """Entry point; see the module docstring."""
    ap = argparse.ArgumentParser(prog="python -m hw_adapter.run", description=__doc__)
    ap.add_argument(
        "--controllers", required=True, help="a controller URL (docs/hw_adapter.md, addresses)"
    )
    ap.add_argument("--record", required=True, help="JSON-lines execution log")
    ap.add_argument("--loops", type=int, default=0, help="demo plan loops (0: one straight move)")
    ap.add_argument(
        "--mode", choices=["LIVE", "BUFFERED"], help="default: BUFFERED, or the URL's mode"
    )
    defaults = SafetyConfig()
    ap.add_argument(
        "--watchdog",
        type=float,
        default=defaults.watchdog,
        help=f"controllers' watchdog in live mode, s (default {defaults.watchdog})",
    )
    ap.add_argument(
        "--feedback-timeout",
        type=float,
        default=defaults.feedback_timeout,
        help=f"host's watchdog on feedback, s (default {defaults.feedback_timeout})",
    )
    ap.add_argument(
        "--realtime-priority",
        type=int,
        default=50,
        choices=range(0, 100),
        metavar="0-99",
        help="SCHED_FIFO priority of the loop, where permitted (default 50; 0: none)",
    )
    args = ap.parse_args(argv)
    try:
        address = parse_controller_url(args.controllers)
    except ValueError as exc:  # ControllerUrlError, or a CANopen bus beyond its load
        ap.error(str(exc))
    mode = StreamMode(args.mode) if args.mode else (address.stream_mode or StreamMode.BUFFERED)
    if address.stream_mode is not None and mode is not address.stream_mode:
        ap.error(
            str(ControllerUrlError(args.controllers, "", f"runs {address.stream_mode.value} only"))
        )
    safety = SafetyConfig(watchdog=args.watchdog, feedback_timeout=args.feedback_timeout)
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s %(message)s")
    prio = args.realtime_priority or None
    # The threads the driver starts (the links' receive threads) inherit this
    # thread's policy, one step below the loop's (as in the service's adapter).
    refused = set_fifo(None if prio is None else max(1, prio - 1))
    if refused is not None:
        logging.getLogger(__name__).warning("no real-time priority (%s)", refused)
        prio = None
    robot = Robot.paper()
    manager = ExecutionManager(
        driver_for(address, robot, DEMO_LIMITS),
        robot,
        DEMO_LIMITS,
        JsonlRecorder(args.record),
        ExecutionConfig(
            rate_hz=address.rate_hz or 1000.0, mode=mode, safety=safety, realtime_priority=prio
        ),
    )
    plan = demo_plan(args.loops)
    manager.install_signal_handlers()
    with manager:
        if manager.recovered:
            print("recovered", " ".join(manager.recovered), flush=True)
        if manager.controller_status().faults:
            manager.reset()
        manager.home()
        eid = manager.start(plan, approach=True)
        print("started", eid, flush=True)
        st = manager.wait(eid, plan.duration + 30)
        print("ended", st.state.value, st.reason.value if st.reason else "", st.detail, flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
