"""Smaller optimal-control formulations against the one before (issue 11, part 1): figures.

Variants (:data:`VARIANTS`), interleaved move by move in one process:

* ``before``: the problem as it was: the 12 motor forces per node as variables
  tied to the state by Kane's equations, motor velocities bounded at the nodes
  and at 1/4, 1/2 and 3/4 of every interval, no velocity room;
* ``condensed``: the same without the force variables: the inverse dynamics
  ``f = J^-T (M a + c + g) + friction`` bounded directly as rows
  (``cached_problem(..., condensed=True)``); ``... exact``: either with
  CasADi's exact Hessian instead of IPOPT's limited-memory one (``SX`` only;
  the exact Hessian compiled: ``bench_optimal.py --hessians``);
* ``no inner``, ``inner 1/2``: velocity rows at the nodes only, or also at the
  middle of every interval, without the velocity room;
* ``now``: the planner's default (rows at the middle, and the velocity room:
  ``planner.planning.optimal.room.velocity_room``); ``condensed now`` the same
  condensed.

Each plans the issue's three benchmark moves warm (median of ``--repeats``,
after one plan that builds the problems; ``--intervals`` for other sizes) and,
with ``--random N``, ``N`` seeded random moves once each (those of
``bench_optimal.py --random``): method, duration, IPOPT iterations (coarse +
fine + room), IPOPT's wall time per iteration, wall and CPU time per plan, and
what the room re-solves tightened. Compare like with like: run with
``PLANAR_OPTIMAL_CODEGEN=0`` (all ``SX``) or ``--compile`` (all compiled C,
once per variant and size, minutes under load).

Run: ``PLANAR_OPTIMAL_CODEGEN=0 .venv/bin/python benchmarks/bench_condensed.py
[--variants before,now] [--random N] [--repeats R] [--intervals 20,40] [--compile]``.
"""

from __future__ import annotations

import argparse
import contextlib
import functools
import os
import statistics
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any
from unittest import mock

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from bench_optimal import ITERATION_KEYS, MOVES, random_moves

from planner import Plan, Pose, Robot
from planner.model.limits import Limits
from planner.planning.optimal import planner as optimal_planner
from planner.planning.optimal import problem as optimal_problem
from planner.planning.optimal.compiled import CODEGEN_ENV
from planner.planning.optimal.planner import plan_time_optimal

_BUILDS: dict[tuple[str, tuple[float, ...]], Any] = {}
"""A problem cache per Hessian option and interior fractions (the module's is keyed by
neither)."""
BEFORE = (0.25, 0.5, 0.75)
"""The interior velocity fractions before this change (without the velocity room)."""


def _no_velocity_room(*_args: object) -> None:
    return None


@contextlib.contextmanager
def variant(
    condensed: bool, hessian: str, inner: tuple[float, ...], velocity_room: bool
) -> Iterator[None]:
    """Problems built condensed or not, with velocity rows at ``inner`` fractions of each
    interval, solved with that Hessian, with or without the velocity room, while active."""
    key = (hessian, inner)
    if key not in _BUILDS:
        _BUILDS[key] = functools.lru_cache(maxsize=16)(optimal_problem._build.__wrapped__)
    cached = functools.partial(optimal_problem.cached_problem, condensed=condensed)
    with contextlib.ExitStack() as stack:
        stack.enter_context(mock.patch.object(optimal_planner, "cached_problem", cached))
        stack.enter_context(mock.patch.object(optimal_problem, "INTERIOR", inner))
        stack.enter_context(
            mock.patch.dict(optimal_problem.IPOPT_OPTIONS, {"hessian_approximation": hessian})
        )
        stack.enter_context(mock.patch.object(optimal_problem, "_build", _BUILDS[key]))
        if not velocity_room:
            stack.enter_context(
                mock.patch.object(optimal_planner, "velocity_room", _no_velocity_room)
            )
        yield


NOW = optimal_problem.INTERIOR
VARIANTS = {
    "before": (False, "limited-memory", BEFORE, False),
    "condensed": (True, "limited-memory", BEFORE, False),
    "before exact": (False, "exact", BEFORE, False),
    "condensed exact": (True, "exact", BEFORE, False),
    "no inner": (False, "limited-memory", (), False),
    "inner 1/2": (False, "limited-memory", (0.5,), False),
    "now": (False, "limited-memory", NOW, True),
    "condensed now": (True, "limited-memory", NOW, True),
}
"""Formulations by name: condensed, IPOPT's Hessian, the interior velocity fractions,
the velocity room. ``now`` is the planner's default."""


def plan_with(robot: Robot, a: Pose, b: Pose, name: str, intervals: int = 40) -> Plan:
    """One plan with a formulation of :data:`VARIANTS`."""
    with variant(*VARIANTS[name]):
        return plan_time_optimal(robot, a, b, intervals=intervals)


def _line(plan: Plan, wall: float, cpu: float) -> str:
    s = plan.stats
    iterations = [int(s.get(key, 0)) for key in ITERATION_KEYS]
    ipopt_wall = float(s.get("ipopt_s", 0.0))
    per = ipopt_wall / max(1, sum(iterations)) * 1e3
    line = (f"{plan.method[:7]:7s} {plan.duration:.7f} s  {iterations[0]:3d}+{iterations[1]:3d}+"
            f"{iterations[2]:3d} it  {per:5.2f} ms/it  wall {wall * 1e3:7.1f} ms  "
            f"CPU {cpu * 1e3:7.1f} ms  ({s.get('model')})")  # fmt: skip
    if s.get("room_rounds"):
        line += f"  room: {', '.join(s['room_tightened'])}"
    if "optimal_failure" in s:
        line += f"\n      fell back: {s['optimal_failure'][:200]}"
    return line


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--variants", default="before,now", help=f"comma-separated, of {list(VARIANTS)}"
    )
    parser.add_argument("--random", type=int, default=0, metavar="N")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument(
        "--intervals", default="40", help="comma-separated sizes for the benchmark moves"
    )
    parser.add_argument("--compile", action="store_true", help="compile the C first, wait")
    args = parser.parse_args()
    if args.compile:
        os.environ[CODEGEN_ENV] = "1"
    variants = args.variants.split(",")
    robot = Robot.paper()
    # Build (and time) every variant's problems once.
    a, b = MOVES["x 0.2 m at z 0.12"]
    for label in variants:
        t0 = time.perf_counter()
        plan_with(robot, a, b, label)
        print(f"{label:16s}: first plan (builds its problems) {time.perf_counter() - t0:.1f} s",
              flush=True)  # fmt: skip
    for label in variants:
        with variant(*VARIANTS[label]):
            p = optimal_planner.cached_problem(robot.params, robot.mode, Limits(), 40)
            rows = sum(r * c for r, c in p.block_shapes)
            print(f"{label:16s}: {p.n_variables} variables, {rows} rows")
    moves = {}
    for n in (int(v) for v in args.intervals.split(",")):
        moves.update({(f"{k} N={n}" if n != 40 else k, n): m for k, m in MOVES.items()})
    if args.random:
        moves.update(
            {(f"random {k}", 40): m for k, m in enumerate(random_moves(robot, args.random))}
        )
    totals = {label: [0, 0.0, 0.0, 0] for label in variants}  # it, wall, CPU, optimal
    for (name, n), (a, b) in moves.items():
        repeats = args.repeats if name in MOVES else 1
        print(f"{name}:", flush=True)
        for label in variants:
            walls, cpus = [], []
            for _ in range(repeats):
                c0, t0 = time.process_time(), time.perf_counter()
                plan = plan_with(robot, a, b, label, n)
                walls.append(time.perf_counter() - t0)
                cpus.append(time.process_time() - c0)
            wall, cpu = statistics.median(walls), statistics.median(cpus)
            total = totals[label]
            total[0] += sum(int(plan.stats.get(key, 0)) for key in ITERATION_KEYS)
            total[1] += wall
            total[2] += cpu
            total[3] += plan.method == "optimal"
            print(f"  {label:16s} {_line(plan, wall, cpu)}", flush=True)
    for label, (iterations, wall, cpu, optimal) in totals.items():
        print(f"{label:16s}: {iterations} iterations, wall {wall:.2f} s, CPU {cpu:.2f} s, "
              f"{optimal} of {len(moves)} optimal")  # fmt: skip
    print("load average {:.2f} {:.2f} {:.2f}".format(*os.getloadavg()))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
