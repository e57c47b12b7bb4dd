"""Run simulated controllers as their own process.

``python -m hw_adapter.sim --tcp 127.0.0.1:0`` listens on one loopback port per
controller; ``--pty`` opens one pseudo-terminal per controller. Either way one
line per controller is printed, ``<name> <address>``, then ``ready``; the
process runs until SIGTERM/SIGINT (or ``--duration`` s, or with ``--lifeline``
until its standard input closes: the process that started it ended, however).
"""

from __future__ import annotations

import argparse
import gc
import os
import signal
import sys
import threading

import numpy as np

from hw_adapter.realtime import SWITCH_INTERVAL
from hw_adapter.sim.drive import DriveParams
from hw_adapter.sim.rack import SimRack


def _watch_lifeline(done: threading.Event) -> None:
    """Set ``done`` when standard input reaches its end (its writer is gone)."""
    fd = sys.stdin.fileno()

    def watch() -> None:
        try:  # the raw descriptor: no buffer lock held at interpreter shutdown
            while os.read(fd, 4096):
                pass
        finally:
            done.set()

    threading.Thread(target=watch, name="sim-lifeline", daemon=True).start()


def _keep_time(priority: int | None) -> None:
    """Let the simulated controllers keep their own clock, as real ones do.

    The cyclic garbage collector is frozen and paused for the process's life
    (its full collections take tens of ms; a simulator's heap stays small), the
    interpreter's switch interval is the adapter's 0.5 ms (a receiving thread
    waits at most about that long for the lock while the clock thread runs
    cycles, so requests are stamped with their arrival), and with ``priority``
    the process asks for SCHED_FIFO before its threads start, so that they
    inherit it.
    """
    gc.collect()
    gc.freeze()
    gc.disable()
    sys.setswitchinterval(SWITCH_INTERVAL)
    if priority is not None:
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
        except (PermissionError, OSError) as exc:
            print(f"realtime priority not granted: {exc}", file=sys.stderr, flush=True)


def main(argv: list[str] | None = None) -> int:
    """Entry point; see the module docstring."""
    ap = argparse.ArgumentParser(prog="python -m hw_adapter.sim", description=__doc__)
    where = ap.add_mutually_exclusive_group(required=True)
    where.add_argument("--tcp", metavar="HOST:PORT", help="listen on loopback TCP ports")
    where.add_argument("--pty", action="store_true", help="open pseudo-terminals")
    ap.add_argument(
        "--motors",
        metavar="X,Y;X,Y;X,Y",
        help="power-up positions of the three motors, m (robot home pose by default)",
    )
    ap.add_argument(
        "--variant",
        default="revolute_at_motor",
        help="joint order of the paper's robot the twin is (revolute_at_motor, spherical_at_motor)",
    )
    ap.add_argument("--duration", type=float, default=None, help="exit after this many s")
    ap.add_argument(
        "--lifeline", action="store_true", help="exit when standard input closes (its parent ended)"
    )
    ap.add_argument(
        "--force-limit", type=float, default=DriveParams.force_limit, help="N per motor axis"
    )
    ap.add_argument(
        "--rt", type=int, default=None, help="SCHED_FIFO priority of the simulator, if permitted"
    )
    args = ap.parse_args(argv)
    _keep_time(args.rt)
    from planner import Robot

    robot = Robot.paper(args.variant)
    if args.motors:
        motors = np.array([[float(v) for v in m.split(",")] for m in args.motors.split(";")])
    else:
        motors = np.asarray(robot.inverse_kinematics(robot.home_pose())).reshape(3, 2)
    rack = SimRack.for_robot(motors, DriveParams(force_limit=args.force_limit), robot=robot)
    done = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: done.set())
    signal.signal(signal.SIGINT, lambda *_: done.set())
    if args.lifeline:
        _watch_lifeline(done)
    with rack:
        if args.tcp:
            host, _, port = args.tcp.rpartition(":")
            addrs = [f"tcp://{host}:{p}" for p in rack.serve_tcp(host, int(port))]
        else:
            addrs = [f"serial://{p}" for p in rack.serve_pty()]
        for sim, addr in zip(rack.controllers, addrs, strict=True):
            print(sim.name, addr, flush=True)
        print("ready", flush=True)
        done.wait(args.duration)
    return 0


if __name__ == "__main__":
    sys.exit(main())
