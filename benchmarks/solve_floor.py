"""What an IPOPT solve of the fine problem costs when it starts at its own solution.

``bench_optimal.py --floor``: each benchmark move is planned once (the default
size, limited-memory), the last fine solve's problem, bounds and result are
kept, and IPOPT solves the same problem again from that solution: its primal
point, its multipliers, IPOPT's warm start pushed 1e-9 off the bounds and
``mu_init`` 1e-9. That is the floor of any warm start, a guess that could not
be better: what is left is IPOPT's per-solve work (the structures, MUMPS's
symbolic analysis, the first evaluations) and the iterations that confirm the
point. The same re-solve with the planner's own warm-start options
(:data:`planner.planning.optimal.planner._WARM_START`, pushed 1e-3 off the
bounds) is printed beside it. Figures, no assertions.
"""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable
from typing import Any
from unittest import mock

import numpy as np

from planner import Pose, Robot
from planner.planning.optimal import planner as optimal_planner
from planner.planning.optimal.planner import plan_time_optimal
from planner.planning.optimal.problem import Problem

TIGHT_WARM_START = (
    ("warm_start_init_point", "yes"),
    ("warm_start_bound_push", 1e-9),
    ("warm_start_mult_bound_push", 1e-9),
    ("mu_init", 1e-9),
)
"""IPOPT's warm start at the solution itself: no push off the bounds, the barrier at its end."""


class _LastSolve:
    """Records the problem, options, arguments and result of every IPOPT call of a plan."""

    def __init__(self) -> None:
        self.calls: list[tuple[Problem, tuple[tuple[str, object], ...], dict[str, Any], dict]] = []
        self._solver = Problem.solver

    def solver(self, problem: Problem, options: tuple[tuple[str, object], ...] = ()) -> Callable:
        inner = self._solver(problem, options)

        def recorded(**args: Any) -> dict[str, Any]:
            result = inner(**args)
            arrays = {k: np.asarray(v) for k, v in result.items()}
            self.calls.append((problem, options, args, arrays))
            return result

        recorded.stats = inner.stats  # type: ignore[attr-defined]
        return recorded

    def patched(self) -> Any:
        """A context in which every ``Problem.solver`` records its calls here."""

        def solver(problem: Problem, options: tuple[tuple[str, object], ...] = ()) -> Callable:
            return self.solver(problem, options)

        return mock.patch.object(Problem, "solver", solver)


def _resolve_cpu(
    problem: Problem, options: dict[str, object], args: dict[str, Any], repeats: int
) -> tuple[float, int, str]:
    """Median CPU time (s), iterations and status of IPOPT solving ``args`` with ``options``."""
    solver = Problem.solver(problem, tuple(options.items()))
    cpus = []
    for _ in range(repeats):
        c0 = time.process_time()
        solver(**args)
        cpus.append(time.process_time() - c0)
    stats = solver.stats()
    return statistics.median(cpus), int(stats["iter_count"]), str(stats["return_status"])


def floor(
    robot: Robot, moves: dict[str, tuple[Pose, Pose]], base_cpu: float, repeats: int = 5
) -> None:
    """Print each move's fine re-solve from its own solution, in CPU ms and baselines."""
    for name, (a, b) in moves.items():
        record = _LastSolve()
        with record.patched():
            plan_time_optimal(robot, a, b)
            c0 = time.process_time()
            plan = plan_time_optimal(robot, a, b)
            plan_cpu = time.process_time() - c0
        problem, options, args, result = record.calls[-1]
        at_solution = dict(args, x0=result["x"], lam_g0=result["lam_g"], lam_x0=result["lam_x"])
        line = f"  {name:20s}: the plan {plan_cpu * 1e3:5.0f} ms CPU = {plan_cpu / base_cpu:5.1f}x"
        line += f" ({plan.stats.get('coarse_iterations')} + {plan.stats.get('fine_iterations')})"
        for label, warm in (
            ("tight", TIGHT_WARM_START),
            ("planner's push", optimal_planner._WARM_START),
        ):
            cpu, iterations, status = _resolve_cpu(
                problem, {**dict(options), **dict(warm)}, at_solution, repeats
            )
            line += (
                f"; from its solution, {label}: {iterations} iterations {cpu * 1e3:4.0f} ms CPU"
                f" = {cpu / base_cpu:4.1f}x ({status})"
            )
        print(line, flush=True)
