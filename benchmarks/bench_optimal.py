"""Optimal planning at the solver's limit (issue 11, part 1): figures, no assertions.

In one process:

* **baseline**: a minimum-time optimal-control problem for a 6-DOF double
  integrator on 40 intervals, written for speed the way CasADi's users write
  it: ``Opti`` built once, ``expand`` to ``SX``, IPOPT with the exact Hessian,
  box bounds on the six accelerations and velocities, rest to rest, the
  move's end points as parameters. Its time is the median of repeated solves
  of the built problem (the strictest baseline: no build in it).
* ``plan_time_optimal`` on the issue's three benchmark moves: **cold** (the
  first plan in a fresh process, each move in its own child process, imports
  excluded: toppra's too, which the first path timing imports, timed apart)
  and **warm** (median of repeats), as ratios to the baseline (warm
  also as a ratio of CPU times, which a loaded machine skews less), and
  how the model was evaluated (``compiled C`` once a library of the problem
  is on disk, else ``SX``: the default compiles it in the background for the
  next process; ``--compile`` compiles first and waits);
* with ``--random N``: ``N`` seeded random reachable moves (numpy seed 7, pairs
  of :func:`tests.support.poses.reachable_poses` whose straight path plans),
  each planned as before the work-volume room (the room re-solves tighten
  only forces) and with it, in one process: method (and why a plan fell
  back), duration, iterations and room re-solves;
* with ``--ipopt-variants JSON``: a list of IPOPT option sets (``{}`` is the
  default), each planning the three moves, the suite's translation at
  z = 0.1414 and the ``--random`` moves (20 by default), interleaved move by
  move: durations, iterations (coarse + fine + room) and CPU per variant;
* with ``--hessians JSON``: a list of Hessian variants
  (:mod:`hessian_variants`: ``"limited-memory"``, ``"exact"``, or
  ``{"coarse": .., "fine": .., "ipopt": {..}}``), each planning the three moves,
  the suite's translation and the ``--random`` moves, interleaved move by move,
  compiled C for all once their libraries are on disk (``--compile``): outcome,
  duration, iterations, CPU per plan and per iteration, the model's CPU and the
  regularized iterations; with ``--ipopt-log DIR`` instead, IPOPT's record of
  each variant's last solve on the three moves (factorizations per iteration);
* with ``--floor``: each move's fine problem solved again from its own solution
  (primal and dual), in CPU time against the baseline's: the floor of any
  warm start (:mod:`solve_floor`);
* with ``--sizes``: the solve on interval counts from 20 to 200 (a sample by
  default, every size with ``--all-sizes``): method, duration and its excess
  over the 200-interval solution; and the default refined to 160 intervals.

Ratios only: the machine's absolute times vary.

Run: ``.venv/bin/python benchmarks/bench_optimal.py [--sizes | --all-sizes] [--no-cold]
[--compile] [--random N] [--no-baseline] [--ipopt-variants JSON]
[--hessians JSON [--ipopt-log DIR] [--intervals N]] [--floor]``.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path
from unittest import mock

import casadi as ca
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from hessian_variants import HessianVariant, breakdown, compare
from solve_floor import floor

from planner import Plan, Pose, Robot
from planner.errors import PlanningError
from planner.model.limits import Limits
from planner.planning.optimal import planner as optimal_planner
from planner.planning.optimal import problem as optimal_problem
from planner.planning.optimal.compiled import CODEGEN_ENV
from planner.planning.optimal.planner import DEFAULT_INTERVALS, plan_time_optimal
from planner.planning.toppra.planner import plan_path
from tests.support.poses import OPTIMAL_BENCHMARK_MOVES, reachable_poses

MOVES = OPTIMAL_BENCHMARK_MOVES
SAMPLE_SIZES = (20, 30, 40, 60, 80, 120, 160, 200)
REFINED = 160


class DoubleIntegratorOcp:
    """The baseline: minimum time, 6-DOF double integrator, rest to rest (CasADi Opti)."""

    def __init__(self, n: int = 40, a_max: float = 10.0, v_max: float = 1.0) -> None:
        opti = ca.Opti()
        self.duration = opti.variable()
        x = opti.variable(12, n + 1)
        u = opti.variable(6, n)
        self.start = opti.parameter(6)
        self.goal = opti.parameter(6)
        h = self.duration / n
        # Exact integration of constant accelerations (the same law as ours).
        opti.subject_to(x[0:6, 1:] == x[0:6, :-1] + h * x[6:12, :-1] + 0.5 * h**2 * u)
        opti.subject_to(x[6:12, 1:] == x[6:12, :-1] + h * u)
        opti.subject_to(x[:, 0] == ca.vertcat(self.start, ca.DM.zeros(6)))
        opti.subject_to(x[:, n] == ca.vertcat(self.goal, ca.DM.zeros(6)))
        opti.subject_to(opti.bounded(-a_max, u, a_max))
        opti.subject_to(opti.bounded(-v_max, x[6:12, :], v_max))
        opti.subject_to(self.duration >= 1e-3)
        opti.minimize(self.duration)
        opti.solver(
            "ipopt",
            {"expand": True, "print_time": False, "detect_simple_bounds": True},
            {"print_level": 0, "sb": "yes", "hessian_approximation": "exact"},
        )
        a = np.array([-0.1, 0.0, 0.12, -0.2, 0.1, -0.4])
        b = np.array([0.1, 0.05, 0.13, 0.2, -0.1, 0.5])
        opti.set_value(self.start, a)
        opti.set_value(self.goal, b)
        opti.set_initial(self.duration, 0.5)
        opti.set_initial(x[0:6, :], np.linspace(a, b, n + 1).T)
        self.opti = opti

    def solve(self) -> float:
        """Solve from the same initial point; the duration, s."""
        return float(self.opti.solve().value(self.duration))


def baseline_time(repeats: int = 15, cpu: list[float] | None = None) -> float:
    """Median wall time of the baseline solve, s; its median CPU time goes to ``cpu``."""
    ocp = DoubleIntegratorOcp()
    ocp.solve()
    times, cpus = [], []
    for _ in range(repeats):
        c0, t0 = time.process_time(), time.perf_counter()
        ocp.solve()
        times.append(time.perf_counter() - t0)
        cpus.append(time.process_time() - c0)
    if cpu is not None:
        cpu.append(statistics.median(cpus))
    return statistics.median(times)


def _plan(
    robot: Robot, name: str, intervals: int = DEFAULT_INTERVALS, refine: int | None = None
) -> tuple[float, Plan]:
    a, b = MOVES[name]
    t0 = time.perf_counter()
    plan = plan_time_optimal(robot, a, b, intervals=intervals, refine_intervals=refine)
    return time.perf_counter() - t0, plan


def cold_time(name: str) -> tuple[float, str, float]:
    """The first plan of ``name`` in a fresh process (imports excluded), s, its model,
    and the time toppra's import took in that process, s.

    The model is how the child evaluated the problem: ``compiled C`` when a
    library of it was on disk (``planner.planning.optimal.compiled``), else ``SX``.
    ``planner`` no longer imports toppra (``planner.planning.toppra.forms``): the
    first path timing does. The child imports it before the plan, timed on its
    own, so that "imports excluded" means what it did when the target was set;
    a script's first plan pays both.
    """
    code = (
        "import sys, time; sys.path.insert(0, 'benchmarks'); sys.path.insert(0, '.');"
        "import bench_optimal as b; from planner import Robot;"
        "t0 = time.perf_counter(); import toppra.algorithm; imp = time.perf_counter() - t0;"
        f"t, p = b._plan(Robot.paper(), {name!r}); print(t, imp, repr(p.stats['model']), p.method)"
    )
    top = Path(__file__).resolve().parents[1]
    out = subprocess.run(
        [sys.executable, "-c", code], cwd=top, capture_output=True, text=True, check=True
    )
    wall, imported, rest = out.stdout.split(maxsplit=2)
    model, method = rest.rsplit("'", 1)
    if method.strip() != "optimal":
        print(f"  (cold {name}: {method.strip()})")
    return float(wall), model.strip("'"), float(imported)


def warm_time(
    robot: Robot, name: str, repeats: int = 3, cpu: list[float] | None = None
) -> tuple[float, Plan]:
    """Median wall time of repeated plans (after one), s, and the last plan; their median
    CPU time goes to ``cpu``."""
    _plan(robot, name)
    results, cpus = [], []
    for _ in range(repeats):
        c0 = time.process_time()
        results.append(_plan(robot, name))
        cpus.append(time.process_time() - c0)
    if cpu is not None:
        cpu.append(statistics.median(cpus))
    return statistics.median(r[0] for r in results), results[-1][1]


def sizes(robot: Robot, counts: list[int]) -> None:
    """Method and duration per interval count, and the excess over 200 intervals."""
    for name in MOVES:
        _, finest = _plan(robot, name, 200)
        for n in counts:
            wall, plan = _plan(robot, name, n) if n != 200 else (0.0, finest)
            excess = (plan.duration / finest.duration - 1) * 100
            print(f"  {name:20s} N={n:3d}: {plan.method:22s} duration {plan.duration:.6f} s, "
                  f"{excess:+.3f} % vs N=200, {plan.stats.get('iterations')} iterations, "
                  f"{wall:.2f} s", flush=True)  # fmt: skip
        wall, refined = _plan(robot, name, DEFAULT_INTERVALS, REFINED)
        excess = (refined.duration / finest.duration - 1) * 100
        print(f"  {name:20s} N={DEFAULT_INTERVALS} refined to {REFINED}: {refined.method}, "
              f"duration {refined.duration:.6f} s, {excess:+.3f} % vs N=200 (<= 0.1 %), "
              f"{wall:.2f} s", flush=True)  # fmt: skip


def against_baseline(robot: Robot, cold: bool = True) -> None:
    """The baseline OCP's time, and each move's warm (and cold) plan as a ratio to it."""
    base_cpu: list[float] = []
    base = baseline_time(cpu=base_cpu)
    print(f"baseline OCP (6-DOF double integrator, 40 intervals, exact Hessian): "
          f"{base * 1e3:.1f} ms ({base_cpu[0] * 1e3:.1f} ms CPU); load average "
          "{:.2f} {:.2f} {:.2f}".format(*os.getloadavg()))  # fmt: skip
    for name in MOVES:
        cpu: list[float] = []
        wall, plan = warm_time(robot, name, cpu=cpu)
        line = (f"plan_time_optimal {name:20s}: warm {wall * 1e3:7.1f} ms = {wall / base:5.1f}x "
                f"(<= 5x, goal 2x; CPU time {cpu[0] / base_cpu[0]:5.1f}x)")  # fmt: skip
        if cold:
            first, model, toppra_import = cold_time(name)
            line += (
                f"; cold {first * 1e3:7.1f} ms = {first / base:5.1f}x (<= 20x, {model};"
                f" toppra's import before it {toppra_import * 1e3:.0f} ms)"
            )
        s = plan.stats
        print(f"{line}; {plan.method}, duration {plan.duration:.5f} s "
              f"(path {s['path_duration']:.5f}), {s.get('iterations')} + "
              f"{s.get('coarse_iterations', 0)} coarse iterations, {s['model']}",
              flush=True)  # fmt: skip
    base2 = baseline_time()
    print(f"baseline again: {base2 * 1e3:.1f} ms (drift {base2 / base:.2f}); load average "
          "{:.2f} {:.2f} {:.2f}".format(*os.getloadavg()))  # fmt: skip


def default_against_finest(robot: Robot) -> None:
    """Each move's default-size duration against its 200-interval one."""
    for name in MOVES:
        _, default = _plan(robot, name)
        _, finest = _plan(robot, name, 200)
        excess = (default.duration / finest.duration - 1) * 100
        print(f"  {name:20s} N={DEFAULT_INTERVALS}: duration {default.duration:.6f} s, "
              f"N=200: {finest.duration:.6f} s ({finest.method}): {excess:+.3f} % "
              f"(<= 0.1 %, or a refinement step: --sizes shows {DEFAULT_INTERVALS} refined "
              f"to {REFINED})", flush=True)  # fmt: skip


RANDOM_POOL = 160
"""Poses drawn for the random moves (pairs of them)."""


def random_moves(robot: Robot, count: int, seed: int = 7) -> list[tuple[Pose, Pose]]:
    """``count`` seeded random moves between reachable poses whose straight path plans.

    The first ``count`` of one draw of :data:`RANDOM_POOL` poses (more if asked): the
    moves do not depend on ``count``.
    """
    if count <= 0:
        return []
    poses = reachable_poses(robot, np.random.default_rng(seed), max(RANDOM_POOL, 8 * count))
    moves = []
    for i in range(0, len(poses) - 1, 2):
        try:
            plan_path(robot, [poses[i], poses[i + 1]])
        except PlanningError:
            continue  # no path plan to start from (or fall back to)
        moves.append((poses[i], poses[i + 1]))
        if len(moves) == count:
            break
    return moves


ITERATION_KEYS = ("coarse_iterations", "fine_iterations", "room_iterations")
"""A plan's IPOPT iterations in all: the coarse solve, the fine one, the room re-solves
(``iterations`` is the last solve's)."""


def _no_work_volume_room(*_args: object) -> None:
    """The work-volume room switched off: the room re-solves tighten only forces."""
    return None


def _room_line(plan: Plan, cpu: float) -> str:
    s = plan.stats
    line = (f"{plan.method:22s} {plan.duration:.7f} s, {s.get('fine_iterations')} + "
            f"{s.get('coarse_iterations', 0)} coarse iterations, room "
            f"{s.get('room_rounds', 0)} ({', '.join(s.get('room_tightened', [])) or '-'}; "
            f"{s.get('room_iterations', 0)} iterations), CPU {cpu:.2f} s, "
            f"{s.get('model')}")  # fmt: skip
    if "optimal_failure" in s:
        line += f"\n        fell back: {s['optimal_failure'][:300]}"
    return line


def work_volume_room(robot: Robot, count: int) -> None:
    """Random moves without and with the work-volume room re-solves, in one process."""
    totals = {"before": [0, 0.0, 0], "after": [0, 0.0, 0]}  # optimal, CPU s, iterations
    for k, (a, b) in enumerate(random_moves(robot, count)):
        for label in ("before", "after"):
            c0 = time.process_time()
            if label == "before":
                with mock.patch.object(optimal_planner, "work_volume_room", _no_work_volume_room):
                    plan = plan_time_optimal(robot, a, b)
            else:
                plan = plan_time_optimal(robot, a, b)
            cpu = time.process_time() - c0
            s = plan.stats
            totals[label][0] += plan.method == "optimal"
            totals[label][1] += cpu
            totals[label][2] += sum(int(s.get(key, 0)) for key in ITERATION_KEYS)
            print(f"  move {k:2d} {label:6s}: {_room_line(plan, cpu)}", flush=True)
    for label, (optimal, cpu, iterations) in totals.items():
        print(f"  {label}: {optimal} of {count} optimal, CPU {cpu:.1f} s in all, "
              f"{iterations} IPOPT iterations in all (coarse + fine + room)")  # fmt: skip


def _use_ipopt_options(robot: Robot, base: dict[str, object], options: dict[str, object]) -> None:
    """IPOPT's options of the default-size problems set to ``base`` updated by ``options``."""
    optimal_problem.IPOPT_OPTIONS.clear()
    optimal_problem.IPOPT_OPTIONS.update({**base, **options})
    for n in (DEFAULT_INTERVALS // optimal_planner.COARSE_DIVISOR, DEFAULT_INTERVALS):
        # A problem keeps its solvers by the options passed per solve: drop them so
        # the next solve builds one with the new defaults.
        optimal_problem.cached_problem(robot.params, robot.mode, Limits(), n)._solvers.clear()


def variant_moves(robot: Robot, count: int) -> dict[str, tuple[Pose, Pose]]:
    """The moves option sets are compared on: the three, the suite's translation at
    z = 0.1414 and ``count`` seeded random ones."""
    moves = dict(MOVES)
    moves["suite x at z 0.1414"] = (
        Pose(np.array([-0.1, 0.0, 0.1414]), np.eye(3)),
        Pose(np.array([0.1, 0.0, 0.1414]), np.eye(3)),
    )
    moves.update({f"random {k}": m for k, m in enumerate(random_moves(robot, count))})
    return moves


def ipopt_variants(robot: Robot, variants: list[dict[str, object]], count: int) -> None:
    """Iterations, CPU and durations per IPOPT option set, interleaved move by move."""
    moves = variant_moves(robot, count)
    base = dict(optimal_problem.IPOPT_OPTIONS)
    totals = [[0, 0.0, 0] for _ in variants]  # iterations, CPU s, optimal
    try:
        for name, (a, b) in moves.items():
            cells = []
            for total, options in zip(totals, variants, strict=True):
                _use_ipopt_options(robot, base, options)
                c0 = time.process_time()
                plan = plan_time_optimal(robot, a, b)
                cpu = time.process_time() - c0
                s = plan.stats
                total[0] += sum(int(s.get(key, 0)) for key in ITERATION_KEYS)
                total[1] += cpu
                total[2] += plan.method == "optimal"
                cells.append(f"{plan.method[:7]} {plan.duration:.7f} s "
                             f"{s.get('coarse_iterations', 0)}+{s.get('fine_iterations')}+"
                             f"{s.get('room_iterations', 0)} {cpu:.2f} s")  # fmt: skip
            print(f"  {name:20s} | " + " | ".join(cells), flush=True)
    finally:
        _use_ipopt_options(robot, base, {})
    for (iterations, cpu, optimal), options in zip(totals, variants, strict=True):
        print(f"  {json.dumps(options)}: {iterations} iterations (coarse + fine + room), "
              f"CPU {cpu:.1f} s, {optimal} of {len(moves)} optimal")  # fmt: skip


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", action="store_true", help="sample of sizes 20..200")
    parser.add_argument("--all-sizes", action="store_true", help="every size 20..200")
    parser.add_argument("--no-cold", action="store_true", help="skip the fresh processes")
    parser.add_argument("--no-baseline", action="store_true", help="skip the baseline ratios")
    parser.add_argument(
        "--random", type=int, default=0, metavar="N", help="N random moves, without/with room"
    )
    parser.add_argument(
        "--compile",
        action="store_true",
        help="compile the problems' C first and wait (minutes per size, once per machine)",
    )
    parser.add_argument(
        "--ipopt-variants",
        metavar="JSON",
        help="IPOPT option sets to compare, e.g. '[{}, {\"obj_scaling_factor\": 10}]'",
    )
    parser.add_argument(
        "--hessians",
        metavar="JSON",
        help="Hessian variants to compare (hessian_variants.py), e.g. "
        '\'["limited-memory", "exact", {"coarse": "limited-memory", "fine": "exact"}]\'',
    )
    parser.add_argument(
        "--ipopt-log",
        metavar="DIR",
        help="with --hessians: IPOPT's record of each variant's last solve on the three moves "
        "(factorizations per iteration, regularizations), its logs in DIR; not timed",
    )
    parser.add_argument(
        "--intervals", type=int, default=DEFAULT_INTERVALS, help="fine size of --hessians"
    )
    parser.add_argument(
        "--floor",
        action="store_true",
        help="each move's fine problem solved again from its own solution (solve_floor.py)",
    )
    args = parser.parse_args()
    if args.compile:
        os.environ[CODEGEN_ENV] = "1"  # the children inherit it (and find the libraries)
    robot = Robot.paper()
    if not args.no_baseline:
        against_baseline(robot, cold=not args.no_cold)
    if args.floor:
        base_cpu: list[float] = []
        baseline_time(cpu=base_cpu)
        print(f"the fine problem from its own solution (baseline {base_cpu[0] * 1e3:.1f} ms CPU):")
        floor(robot, dict(MOVES), base_cpu[0])
    if args.hessians:
        variants = [HessianVariant.parse(v) for v in json.loads(args.hessians)]
        if args.ipopt_log:
            print("IPOPT's record of the last solve per move and variant:")
            breakdown(robot, variants, dict(MOVES), args.intervals, Path(args.ipopt_log))
        else:
            print(f"Hessian variants on {args.intervals} intervals, per move:")
            compare(robot, variants, variant_moves(robot, args.random), args.intervals)
        print("load average {:.2f} {:.2f} {:.2f}".format(*os.getloadavg()))
    elif args.ipopt_variants:
        print("IPOPT option sets, per move: coarse + fine + room iterations, CPU:")
        ipopt_variants(robot, json.loads(args.ipopt_variants), args.random or 20)
    elif args.random:
        print(f"{args.random} seeded random moves, without and with the work-volume room:")
        work_volume_room(robot, args.random)
    if args.sizes or args.all_sizes:
        counts = list(range(20, 201)) if args.all_sizes else list(SAMPLE_SIZES)
        sizes(robot, counts)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
