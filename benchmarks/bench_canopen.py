"""CANopen benchmark: the bus-load table, the host's CPU cost, and executions on simulated drives.

    python benchmarks/bench_canopen.py [--runs 5] [--seconds 3]

1. The bus load of the usual configurations (:mod:`hw_adapter.canopen.busload`):
   nominal / worst-case stuffing, and which are refused.
2. CPU time per second of wall time of this process with the robot connected and
   idle: three simulated CiA 402 drives on the virtual bus at several SYNC rates,
   against the line-protocol mock (the simulator in-process, 1 ms clock) in the
   same process as the baseline.
3. Executions of the demo plan (looped) on simulated drives, LIVE (CSP) and
   BUFFERED (IP, the URL's default; with and without the force offsets): how
   many completed, the host cycle thread's wake-up lateness (the SYNC jitter
   as produced), set-points the cycle replaced, the largest tracking error.
4. With ``--fresh N``: the first executions of fresh processes, the service
   adapter's setup (``api.adapter.build_driver`` and its ``execution_config``
   for ``canopen://virtual/...?nodes=1,2,3&simulate=1``, the drives' twin at
   the default 13 N, homed, then an approach to the plan's start): ``N`` child
   processes, each running ``--per-process`` executions of a loop through
   three poses planned at ``--force`` N; each execution's outcome and largest
   tracking error, the first of each process apart from the later ones.
   Only this part runs when it is given.

The simulated drives share this process (python-can's virtual bus works within
one process only), so the figures include their cost. Prints figures; asserts
nothing.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import time
import uuid
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # run as a script

from hw_adapter import ExecutionConfig, ExecutionManager, InMemoryRecorder, SafetyConfig
from hw_adapter.addresses import CanopenAddress, parse_controller_url
from hw_adapter.canopen.busload import bus_load, node_specs
from hw_adapter.canopen.connect import canopen_driver
from hw_adapter.canopen.layout import IP_STATUS, ControllerLayout, CycleMode
from hw_adapter.controller import StreamMode
from hw_adapter.demo import DEMO_LIMITS, demo_plan, demo_waypoints
from hw_adapter.driver import RobotDriver
from hw_adapter.errors import HardwareError
from hw_adapter.mock import mock_driver
from hw_adapter.states import ExecutionState
from planner import plan_path
from planner.model.limits import Limits
from planner.plan.plan import Plan
from planner.robot import Robot


def load_table() -> None:
    two = [ControllerLayout.two_axis(n) for n in (1, 2, 3)]
    one = [ControllerLayout.single_axis(2 * n + 1, 2 * n + 2) for n in range(3)]
    rows = [
        (
            "3 two-axis nodes, IP + force offsets (the URL's default)",
            two,
            CycleMode.IP,
            False,
            True,
        ),
        ("3 two-axis nodes, IP", two, CycleMode.IP, False, False),
        ("6 single-axis nodes, IP + force offsets", one, CycleMode.IP, False, True),
        ("3 two-axis nodes, CSP + force offsets", two, CycleMode.CSP, False, True),
        ("3 two-axis nodes, CSP", two, CycleMode.CSP, False, False),
        ("3 two-axis nodes, CSP + velocity + force offsets", two, CycleMode.CSP, True, True),
        ("3 two-axis nodes, CSP + velocity offset", two, CycleMode.CSP, True, False),
        ("6 single-axis nodes, CSP + force offsets", one, CycleMode.CSP, False, True),
        ("1 two-axis node (one bus per controller), CSP", two[:1], CycleMode.CSP, False, False),
    ]
    rates = (100, 250, 500, 1000)
    print("bus load, nominal / worst-case stuffing, % (x: refused above 70 % worst case)")
    print("| kbit/s | configuration | " + " | ".join(f"{r} Hz" for r in rates) + " |")
    for bitrate in (1_000_000, 500_000):
        for name, layouts, mode, velocity, force in rows:
            cells = []
            for r in rates:
                specs = node_specs(layouts, r, velocity, IP_STATUS, force)
                load = bus_load(specs, mode, r, bitrate, 0.05)
                mark = "" if load.worst_case <= 0.7 else " x"
                cells.append(f"{load.nominal * 100:.0f} / {load.worst_case * 100:.0f}{mark}")
            print(f"| {bitrate // 1000} | {name} | " + " | ".join(cells) + " |")


def cpu_fraction(driver: RobotDriver, seconds: float) -> float:
    with driver:
        time.sleep(0.3)
        r0, t0 = resource.getrusage(resource.RUSAGE_SELF), time.monotonic()
        time.sleep(seconds)
        r1, t1 = resource.getrusage(resource.RUSAGE_SELF), time.monotonic()
    used = r1.ru_utime + r1.ru_stime - r0.ru_utime - r0.ru_stime
    return used / (t1 - t0)


def address(query: str) -> CanopenAddress:
    a = parse_controller_url(f"canopen://virtual/bench-{uuid.uuid4().hex[:8]}?{query}&simulate=1")
    assert isinstance(a, CanopenAddress)
    return a


def cpu_cost(seconds: float) -> None:
    robot = Robot.paper()
    base = cpu_fraction(mock_driver(robot), seconds)
    print(f"\nCPU of this process, connected and idle ({seconds:g} s each)")
    print(f"  line-protocol mock (baseline): {base * 100:.1f} % of a core")
    for mode, rate in (("csp", 100), ("csp", 250), ("csp", 500), ("ip", 250)):
        a = address(f"nodes=1,2,3&mode={mode}&rate_hz={rate}")
        frac = cpu_fraction(canopen_driver(a, robot, DEMO_LIMITS), seconds)
        print(
            f"  CiA 402, 3 simulated drives, {mode} at {rate} Hz: {frac * 100:.1f} % "
            f"({frac / base:.1f}x)"
        )


def executions(runs: int) -> None:
    robot = Robot.paper()
    plan = demo_plan(2)
    safety = SafetyConfig(watchdog=0.2, feedback_timeout=0.5, following_error_window=0.1)
    print(f"\nexecutions of the demo plan ({plan.duration:.2f} s), {runs} each")
    for query, mode in (
        ("nodes=1,2,3&mode=csp&rate_hz=250&heartbeat_ms=100", StreamMode.LIVE),
        ("nodes=1,2,3&mode=csp&rate_hz=500&heartbeat_ms=100", StreamMode.LIVE),
        ("nodes=1,2,3&heartbeat_ms=100", StreamMode.BUFFERED),
        ("nodes=1,2,3&heartbeat_ms=100&force_offset_per_n=0", StreamMode.BUFFERED),
    ):
        a = address(query)
        driver = canopen_driver(a, robot, DEMO_LIMITS, motors=plan.motors[0])
        config = ExecutionConfig(rate_hz=a.cycle_hz, mode=mode, safety=safety)
        done, worst, replaced, reasons = 0, 0.0, 0, []
        with ExecutionManager(driver, robot, DEMO_LIMITS, InMemoryRecorder(), config) as m:
            m.home()
            bus = driver.controllers[0].bus  # type: ignore[attr-defined]
            bus._ticker.start()  # the cycle thread's statistics from here
            for _ in range(runs):
                eid = m.start(plan)
                st = m.wait(eid, plan.duration + 20)
                if st.state is ExecutionState.COMPLETED:
                    done += 1
                else:
                    reasons.append(f"{st.reason}: {st.detail}")
                    try:
                        m.reset()
                        m.home()  # the simulated switches are at the plan's start
                    except HardwareError as exc:  # a drive still faulted: this row ends
                        reasons.append(f"not homed again ({exc}): the other runs skipped")
                        break
                worst = max(worst, st.max_tracking_error)
                replaced = max(replaced, st.link[0].get("replaced", 0))
            timing = bus.timing()
        ff = "with" if a.force_offset else "without"
        print(
            f"  {mode.value} at {a.cycle_hz:g} Hz, {ff} force offsets: {done}/{runs} completed; "
            "host cycle "
            f"{timing.describe()}; max tracking error {worst * 1e3:.2f} mm; "
            f"set-points replaced before a cycle (motor 0, largest run) {replaced}"
        )
        for r in reasons:
            print(f"    not completed: {r}")


def loop_plan(force: float) -> Plan:
    """The demo's loop through three poses, planned at the default limits but for the force."""
    return plan_path(Robot.paper(), demo_waypoints(1), Limits(force=force))


def fresh_process_executions(force: float, per_process: int) -> None:
    """One fresh process's executions, as the service's adapter makes them (``--child``).

    Prints one JSON line per execution: its index, state, reason and largest tracking error.
    """
    from api.adapter import AdapterConfig, build_driver

    robot = Robot.paper()
    plan = loop_plan(force)
    url = f"canopen://virtual/bench-{uuid.uuid4().hex[:8]}?nodes=1,2,3&simulate=1"
    config = AdapterConfig(
        address="unused", controller=url, database_url="sqlite://",
        robot_variant="revolute_at_motor", sample_rate_hz=100.0,
    ).execution_config()  # fmt: skip
    with ExecutionManager(
        build_driver(url, robot), robot, Limits(), InMemoryRecorder(), config
    ) as m:
        m.home()
        for k in range(per_process):
            st = m.wait(m.start(plan, approach=True), plan.duration + 60)
            row = {"k": k, "state": st.state.value, "reason": st.reason, "detail": st.detail,
                   "track_mm": st.max_tracking_error * 1e3}  # fmt: skip
            print(json.dumps(row), flush=True)
            if st.state is not ExecutionState.COMPLETED:
                m.reset()
                m.home()


def fresh_processes(processes: int, force: float, per_process: int) -> None:
    """The first executions of ``processes`` fresh processes against their later ones."""
    plan = loop_plan(force)
    print(
        f"executions in fresh processes (service adapter's setup), a {plan.duration:.2f} s loop "
        f"planned at {force:g} N, {per_process} per process; load average "
        f"{os.getloadavg()[0]:.2f}"
    )
    rows: list[dict] = []
    for _ in range(processes):
        out = subprocess.run(
            [sys.executable, __file__, "--child", "--force", str(force),
             "--per-process", str(per_process)],
            capture_output=True, text=True, check=True,
        ).stdout  # fmt: skip
        rows += [json.loads(line) for line in out.splitlines() if line.startswith("{")]
    for label, group in (
        ("first of a process", [r for r in rows if r["k"] == 0]),
        ("later", [r for r in rows if r["k"] > 0]),
    ):
        done = [r for r in group if r["state"] == ExecutionState.COMPLETED.value]
        track = [r["track_mm"] for r in done]
        span = f", {min(track):.2f}-{max(track):.2f} mm" if track else ""
        print(f"  {label}: {len(done)} of {len(group)} completed{span}")
        for r in group:
            if r["state"] != ExecutionState.COMPLETED.value:
                print(f"    {r['state']} {r['reason']}: {r['detail']}")
    print(f"  load average at the end {os.getloadavg()[0]:.2f}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--seconds", type=float, default=3.0)
    ap.add_argument("--fresh", type=int, default=0, help="fresh processes (part 4 only)")
    ap.add_argument("--force", type=float, default=11.7, help="part 4's planning force, N")
    ap.add_argument("--per-process", type=int, default=3, help="part 4's executions each")
    ap.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.child:
        fresh_process_executions(args.force, args.per_process)
        return
    if args.fresh:
        fresh_processes(args.fresh, args.force, args.per_process)
        return
    load_table()
    cpu_cost(args.seconds)
    executions(args.runs)


if __name__ == "__main__":
    main()
