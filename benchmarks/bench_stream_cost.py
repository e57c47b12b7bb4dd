"""What streaming to the default controller costs: CPU per s of motion, and the look-ahead kept.

The default controller (``make run``'s ``mock``) is the three simulated
line-protocol controllers in a child process of the adapter, on loopback TCP.
In the adapter's own interpreter (``mock_driver``, as before), a buffered
execution keeps real time only while the execution loop and the simulator
together need less than one core: what they need beyond it is taken from the
look-ahead, until the queues run dry (``host_stall``).

1. On virtual time (one thread, deterministic: the execution thread runs the
   simulator's cycles itself), the CPU the execution thread spends per second of
   motion, split into the simulator's cycles (``SimRack._tick``: the drives, the
   twin, handling the requests) and the rest (the loop, supervision, the links).
   The baseline is real time itself: 1000 ms of CPU per second of motion is one
   core, the most an interpreter can give.
2. On the wall clock, buffered executions of the same plan on the mock (the
   simulator in its child process) and on the in-process simulator: how each
   ended, the smallest look-ahead left (queued set-points ahead of trajectory
   time) and the CPU of this process (the host's side, and with the in-process
   simulator its cycles too) per second.

    python benchmarks/bench_stream_cost.py [--repeats 3] [--loops 3]

Prints figures; asserts nothing.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from contextlib import ExitStack
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from hw_adapter.demo import DEMO_LIMITS, demo_plan
from hw_adapter.driver import RobotDriver
from hw_adapter.drivers import connect
from hw_adapter.execution import ExecutionConfig, ExecutionManager, buffered
from hw_adapter.mock import mock_driver
from hw_adapter.recorder import InMemoryRecorder
from hw_adapter.sim.rack import SimRack
from planner.robot import Robot
from tests.support.hw import RackTime, sim_manager, virtual_execution


class _Meter:
    """Thread CPU of the buffered loop and of the rack's cycles run inside it, s."""

    def __init__(self) -> None:
        self.loop = 0.0
        self.rack = 0.0
        self.margins: list[float] = []  # s of set-points queued ahead, after each send

    def install(self, stack: ExitStack, clock=time.monotonic) -> None:
        tick, execute, send = (
            SimRack._tick,
            buffered._BufferedLoop.execute,
            buffered._BufferedLoop.send_up_to,
        )
        meter = self

        def timed_tick(rack: SimRack) -> bool:
            t0 = time.thread_time()
            try:
                return tick(rack)
            finally:
                meter.rack += time.thread_time() - t0

        def timed_execute(loop) -> None:
            t0 = time.thread_time()
            try:
                execute(loop)
            finally:
                meter.loop += time.thread_time() - t0

        def measured_send(loop, target: int, record: bool = True) -> None:
            send(loop, target, record)
            if loop.t_run and loop.sent < loop.n:  # (the plan's end drains the queue)
                meter.margins.append(loop.sent * loop.dt - (clock() - loop.t_run))

        SimRack._tick = timed_tick
        buffered._BufferedLoop.execute = timed_execute
        buffered._BufferedLoop.send_up_to = measured_send

        def restore() -> None:
            SimRack._tick = tick
            buffered._BufferedLoop.execute = execute
            buffered._BufferedLoop.send_up_to = send

        stack.callback(restore)


def virtual_cost(plan) -> tuple[float, float, str]:
    """CPU per s of motion of the loop and of the rack, ms/s, on virtual time; the end."""
    clock = RackTime()
    m, rack, _ = sim_manager(config=ExecutionConfig(), time=clock)
    meter = _Meter()
    with ExitStack() as stack:
        stack.callback(rack.close)
        stack.enter_context(virtual_execution(clock))
        stack.callback(m.close)
        m.open()
        m.home()
        meter.install(stack, clock)
        t0 = clock()
        st = m.wait(m.start(plan), 600)
        motion = clock() - t0
    return 1e3 * meter.loop / motion, 1e3 * meter.rack / motion, st.reason.value


def wall_run(plan, driver: RobotDriver) -> list[tuple[str, str, float, float, float]]:
    """Buffered executions on ``driver``, wall clock: the approach to the plan's start from
    home, then the plan; per run its name, end, smallest look-ahead left, wall time from
    the request to the end (approval included), s, and this process's CPU over it, ms per
    s; the look-ahead NaN when the run never started."""
    robot = Robot.paper()
    m = ExecutionManager(driver, robot, DEMO_LIMITS, InMemoryRecorder(), ExecutionConfig())
    out = []
    with ExitStack() as stack, m:
        m.home()
        meter = _Meter()
        meter.install(stack)
        for name, approach in (("approach and plan", True), ("plan", False)):
            meter.margins.clear()
            t0, c0 = time.monotonic(), time.process_time()
            try:
                st = m.wait(m.start(plan, approach=approach), plan.duration + 60)
            except Exception as exc:  # refused: the first run did not end where the plan starts
                out.append((name, f"refused: {exc}"[:90], *[float("nan")] * 3))
                break
            margin = min(meter.margins) if meter.margins else float("nan")
            wall = time.monotonic() - t0
            cpu = 1e3 * (time.process_time() - c0) / wall
            out.append((name, st.reason.value, margin, wall, cpu))
    return out


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=3, help="virtual-time runs")
    ap.add_argument("--loops", type=int, default=3, help="demo plan loops (~1 s each)")
    args = ap.parse_args()
    plan = demo_plan(args.loops)
    cfg = ExecutionConfig()
    print(f"plan: demo_plan({args.loops}), {plan.duration:.2f} s, buffered, {cfg.rate_hz:.0f} Hz "
          f"set-points, look-ahead {cfg.lookahead * 1e3:.0f} ms")  # fmt: skip
    runs = [virtual_cost(plan) for _ in range(args.repeats)]
    loop = statistics.median(r[0] for r in runs)
    rack = statistics.median(r[1] for r in runs)
    print(f"virtual time, median of {args.repeats} ({', '.join(r[2] for r in runs)}):")
    print(f"  execution thread {loop:.0f} ms CPU per s of motion = {loop / 1e3:.2f} of a core")
    print(
        f"    simulator cycles {rack:.0f} ms/s ({rack / 1e3:.2f}), "
        f"loop, supervision and links {loop - rack:.0f} ms/s ({(loop - rack) / 1e3:.2f})"
    )
    robot = Robot.paper()
    for title, driver in (
        ("the mock (the service's default): the simulator in a child process", connect("mock")),
        ("the simulator in this process (mock_driver)", mock_driver(robot)),
    ):
        print(f"wall clock, {title}:")
        for name, end, margin, seconds, cpu in wall_run(plan, driver):
            left = f"{margin * 1e3:.0f} ms of {cfg.lookahead * 1e3:.0f}"
            print(
                f"  {name}: {end}; smallest look-ahead left {left}, {seconds:.2f} s from the "
                f"request; this process {cpu:.0f} ms CPU per s"
            )


if __name__ == "__main__":
    main()
