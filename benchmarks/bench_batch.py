"""Batch throughput of issue 11: ``plan_many`` on a warm pool against the same plans made
one after another in this process.

* 40 two-pose path plans: several rounds, serial and ``plan_many`` timed back to
  back in each round; the ratio serial / plan_many per round, its median and
  spread (target >= 1.6 on 2 cores). The pool is started (and timed) once
  before, as ``plan_many`` keeps it between calls.
* The crossover: serial and ``plan_many`` wall time for batches of 1 to 40
  plans, and the smallest batch from which ``plan_many`` is faster at every
  larger size.

The load average is printed before and after, the share of a core the serial
runs got (their CPU time over their wall time) and the cores the workers got
(their CPU time from ``/proc`` over the batch's wall time): the machine is
shared, and a parallel ratio needs both cores. Linux schedules by session
(autogroup): while other sessions keep the cores busy, the two workers share
the one session's slice and the wall ratio tends to 1 whatever the pool does.
From the CPU times the script also estimates the ratio with a core per worker.
Run when quiet:
``.venv/bin/python benchmarks/bench_batch.py``.
"""

from __future__ import annotations

import math
import os
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from planner import PlanPool, PlanRequest, Pose, Robot, plan_many, plan_path
from planner.model.pose import rotation_about

WORKERS = 2
BATCH = 40
ROUNDS = 7
SIZES = (1, 2, 4, 8, 16, 40)


def two_pose_requests(robot: Robot, n: int, seed: int = 1) -> list[PlanRequest]:
    """``n`` moves between reachable poses around home (position and yaw)."""
    rng = np.random.default_rng(seed)
    requests: list[PlanRequest] = []
    while len(requests) < n:
        p = np.column_stack([rng.uniform(-0.1, 0.1, (2, 2)), rng.uniform(0.11, 0.16, 2)])
        poses = [Pose(p[i], rotation_about([0, 0, 1.0], rng.uniform(-0.4, 0.4))) for i in range(2)]
        if all(robot.solve_inverse(q).reachable for q in poses):
            requests.append(PlanRequest(poses))
    return requests


def _serial(robot: Robot, requests: list[PlanRequest], cpu: list[float] | None = None) -> float:
    """Wall time (s) of planning ``requests`` here in turn; their CPU time goes to ``cpu``."""
    c0, t0 = time.process_time(), time.perf_counter()
    for r in requests:
        plan_path(robot, list(r.waypoints), r.limits)
    elapsed = time.perf_counter() - t0
    if cpu is not None:
        cpu.append(time.process_time() - c0)
    return elapsed


def _cpu_seconds(pid: int) -> float:
    """CPU time (user + system) process ``pid`` has used, s; NaN without ``/proc``."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except OSError:
        return math.nan
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def _pooled(
    robot: Robot,
    requests: list[PlanRequest],
    pool: PlanPool,
    worker_cpu: list[list[float]] | None = None,
    caller_cpu: list[float] | None = None,
) -> float:
    """Wall time (s) of ``plan_many``; each worker's CPU time for it goes to ``worker_cpu``,
    this process's (sending the requests, rebuilding and re-checking the plans) to
    ``caller_cpu``."""
    pids = [w.pid for w in pool.worker_info]
    before = [_cpu_seconds(pid) for pid in pids]
    c0, t0 = time.process_time(), time.perf_counter()
    out = plan_many(requests, robot, pool=pool, progress=False)
    elapsed = time.perf_counter() - t0
    if caller_cpu is not None:
        caller_cpu.append(time.process_time() - c0)
    if worker_cpu is not None:
        worker_cpu.append([_cpu_seconds(pid) - b for pid, b in zip(pids, before, strict=True)])
    assert all(o.ok for o in out), [o.error for o in out if not o.ok]
    return elapsed


def main() -> int:
    robot = Robot.paper()
    requests = two_pose_requests(robot, BATCH)
    print(f"# plan_many vs serial, {os.cpu_count()} CPUs, {WORKERS} workers")
    print("load average before: {:.2f} {:.2f} {:.2f}".format(*os.getloadavg()))
    _serial(robot, requests[:2])  # this process warm too
    t0 = time.perf_counter()
    with PlanPool(WORKERS) as pool:
        started = time.perf_counter() - t0
        warm = ", ".join(f"{w.warm_up_seconds:.1f} s" for w in pool.worker_info)
        print(f"pool start: {started:.1f} s once (warm-up per worker {warm})")
        ratios, walls, cpus, pooled_walls, worker_cpu, caller_cpu = [], [], [], [], [], []
        for _ in range(ROUNDS):
            serial = _serial(robot, requests, cpus)
            pooled = _pooled(robot, requests, pool, worker_cpu, caller_cpu)
            walls.append(serial)
            pooled_walls.append(pooled)
            ratios.append(serial / pooled)
        print(
            f"{BATCH} two-pose path plans, {ROUNDS} rounds: serial / plan_many median "
            f"{statistics.median(ratios):.2f} (spread {min(ratios):.2f}-{max(ratios):.2f}; "
            "target >= 1.6)"
        )
        print(f"  last round: serial {serial * 1e3:.0f} ms, plan_many {pooled * 1e3:.0f} ms")
        share = statistics.median(c / w for c, w in zip(cpus, walls, strict=True))
        print(
            f"  serial: {statistics.median(cpus) / BATCH * 1e3:.1f} ms CPU per plan; "
            f"it got {share:.0%} of a core (below 100 %: other load)"
        )
        total = [sum(w) for w in worker_cpu]
        got = statistics.median(t / w for t, w in zip(total, pooled_walls, strict=True))
        # With each worker on its own core, a batch would take its busiest worker's CPU time.
        estimate = statistics.median(c / max(w) for c, w in zip(cpus, worker_cpu, strict=True))
        print(
            f"  plan_many: the workers used {statistics.median(total) / BATCH * 1e3:.1f} ms CPU "
            f"per plan and got {got:.2f} cores of {WORKERS}; with a core each (a quiet "
            f"machine) the ratio would be about {estimate:.2f} (serial CPU / busiest worker's CPU)"
        )
        print(
            f"  the caller: {statistics.median(caller_cpu) / BATCH * 1e3:.2f} ms CPU per plan "
            "(sending the requests, rebuilding and re-checking the plans)"
        )
        faster = []
        print("batch size | serial ms | plan_many ms | ratio")
        for size in SIZES:
            batch = requests[:size]
            s = min(_serial(robot, batch) for _ in range(3))
            p = min(_pooled(robot, batch, pool) for _ in range(3))
            print(f"{size:10d} | {s * 1e3:9.1f} | {p * 1e3:12.1f} | {s / p:5.2f}")
            faster.append(p < s)
        pays = [size for k, size in enumerate(SIZES) if all(faster[k:])]
        where = f"from a batch of {pays[0]} plans" if pays else "at none of these sizes"
        print(f"plan_many (warm pool) is faster {where}")
    print("load average after: {:.2f} {:.2f} {:.2f}".format(*os.getloadavg()))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
