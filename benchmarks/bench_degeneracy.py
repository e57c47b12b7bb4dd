"""The optimal-control problem's structure at its solution (issue 11, part 1): figures, no
assertions.

For each benchmark move, plan with :func:`plan_time_optimal` and take IPOPT's fine
solution (its primal point, multipliers and bounds), then, from the problem's own
expressions (:func:`planner.planning.optimal.problem._nlp`, CasADi's Jacobian of the
constraints and gradient of the cost, evaluated in double precision):

* the equality Jacobian on the free variables (IPOPT removes the fixed ones: the
  end states): its singular values (rank deficiency would show as values near 0);
* the active set (inequality rows and variable bounds with a multiplier above
  ``1e-6`` of the largest), the rank of the equality rows and the active ones
  together (LICQ), and which rows take part in each dependency;
* the bounds within ``1e-5`` of their value whose multiplier is below that
  (weakly active: strict complementarity fails there);
* the reduced Hessian of the Lagrangian on the null space of the active
  constraints, by central differences of the Lagrangian's gradient along each
  null-space direction (an independent formulation: no Hessian of CasADi's),
  its eigenvalues against those of the cost's smoothing term alone.

Run: ``.venv/bin/python benchmarks/bench_degeneracy.py [--move NAME] [--intervals N]
[--step H]``.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from planner import Robot
from planner.planning.optimal import problem as optimal_problem
from planner.planning.optimal.planner import DEFAULT_INTERVALS, plan_time_optimal
from planner.planning.optimal.problem import Problem
from tests.support.poses import OPTIMAL_BENCHMARK_MOVES

ACTIVE = 1e-6
"""A multiplier above this fraction of the largest makes its row or bound active."""
WEAK = 1e-5
"""A bound this close (relative, at least absolute) without an active multiplier: weakly active."""


def _captured_solve(robot: Robot, a: Any, b: Any, n: int) -> tuple[Problem, dict, dict]:
    """The last solve on ``n`` intervals of a plan: its problem, inputs and result."""
    captured: dict[int, tuple[Problem, dict, dict]] = {}
    original = Problem.solver

    def solver(self: Problem, options: tuple[tuple[str, object], ...] = ()) -> Any:
        function = original(self, options)

        problem = self

        class Recorded:
            def __call__(self, **args: Any) -> Any:
                result = function(**args)
                out = {k: np.asarray(v).ravel() for k, v in result.items()}
                captured[problem.n] = (problem, args, out)
                return result

            def stats(self) -> dict:
                return function.stats()

        return Recorded()

    Problem.solver = solver  # type: ignore[method-assign]
    try:
        plan = plan_time_optimal(robot, a, b, intervals=n)
    finally:
        Problem.solver = original  # type: ignore[method-assign]
    fine = plan.stats.get("fine_iterations")
    print(f"  {plan.method} {plan.duration:.7f} s, fine iterations {fine}")
    return captured[n]


def _row_labels(problem: Problem) -> list[tuple[str, int, int]]:
    """(block, row, node or interval) of every constraint row, in the order of ``g``."""
    s = problem.structure
    names = ["integration", "kane", "motor velocity"]
    if s.acceleration:
        names.append("acceleration")
    if s.platform_speed or s.platform_angular_speed:
        names.append("speeds")
    names.append("smooth")
    names += [f"interior {k}" for k in range(len(problem.block_shapes) - len(names))]
    labels = []
    for (rows, cols), name in zip(problem.block_shapes, names, strict=True):
        labels += [(name, r, c) for c in range(cols) for r in range(rows)]
    return labels


def _variable_label(i: int, n: int) -> tuple[Any, ...]:
    i = int(i)
    if i == 0:
        return ("T",)
    i -= 1
    for name, rows, cols in (("X", 12, n + 1), ("U", 6, n), ("F", 12, n + 1)):
        if i < rows * cols:
            return (name, i % rows, i // rows)
        i -= rows * cols
    raise IndexError(i)


def structure_at_solution(robot: Robot, name: str, n: int, step: float) -> None:
    """Print the rank, active-set and reduced-Hessian figures of one move's solution."""
    print(f"{name}:")
    a, b = OPTIMAL_BENCHMARK_MOVES[name]
    problem, args, result = _captured_solve(robot, a, b, n)
    nlp, _ = optimal_problem._nlp(problem.params, problem.mode, problem.structure, n, False)
    w, p = nlp["x"], nlp["p"]
    functions = ca.Function("d", [w, p], [ca.jacobian(nlp["g"], w), ca.gradient(nlp["f"], w)])

    def derivatives(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        jac, grad = functions(x, args["p"])
        return np.asarray(ca.DM(jac).full()), np.asarray(grad).ravel()

    x, lam_g, lam_x = result["x"], result["lam_g"], result["lam_x"]
    lbx, ubx, lbg, ubg = (
        np.asarray(args[k], dtype=float).ravel() for k in ("lbx", "ubx", "lbg", "ubg")
    )
    jac, grad = derivatives(x)
    free, eq = lbx < ubx, lbg == ubg
    print(f"  stationarity residual {np.abs(grad + jac.T @ lam_g + lam_x)[free].max():.1e}")
    sv = np.linalg.svd(jac[eq][:, free], compute_uv=False)
    print(f"  equality Jacobian {eq.sum()} x {free.sum()}: singular values {sv[0]:.3g} .. "
          f"{sv[-1]:.3g} (condition {sv[0] / sv[-1]:.2g}), {np.sum(sv < 1e-9 * sv[0])} below "
          f"1e-9 of the largest")  # fmt: skip
    act_g = ~eq & (np.abs(lam_g) > ACTIVE * np.abs(lam_g).max())
    act_x = free & (np.abs(lam_x) > ACTIVE * np.abs(lam_x).max())
    near = np.minimum(np.abs(x - lbx), np.abs(ubx - x)) < WEAK * np.maximum(1.0, np.abs(x))
    weak = free & ~act_x & near
    labels = _row_labels(problem)
    weakly = [_variable_label(i, n) for i in np.flatnonzero(weak)]
    print(f"  active: {act_g.sum()} inequality rows, {act_x.sum()} bounds; weakly active "
          f"bounds {weak.sum()}: {weakly}")  # fmt: skip
    rows = np.vstack([jac[eq][:, free], jac[act_g][:, free], np.eye(len(x))[act_x][:, free]])
    names = [labels[i] for i in np.flatnonzero(eq)] + [labels[i] for i in np.flatnonzero(act_g)]
    names += [("bound", *_variable_label(i, n)) for i in np.flatnonzero(act_x)]
    _, s_rows, vt_rows = np.linalg.svd(rows.T)
    rank = int(np.sum(s_rows > 1e-9 * s_rows[0]))
    dependencies = vt_rows[rank:].T
    print(f"  equality + active rows {rows.shape[0]}: rank {rank}, {rows.shape[0] - rank} "
          f"dependencies (LICQ fails where > 0)")  # fmt: skip
    if dependencies.size:
        weight = np.sum(dependencies**2, axis=1)
        print("    rows in them:", [names[i] for i in np.argsort(-weight) if weight[i] > 1e-3])
    _, s_active, vt_active = np.linalg.svd(rows)
    null = vt_active[int(np.sum(s_active > 1e-9 * s_active[0])) :].T
    index = np.flatnonzero(free)
    columns = []
    for k in range(null.shape[1]):
        d = np.zeros_like(x)
        d[index] = null[:, k]
        plus_j, plus_g = derivatives(x + step * d)
        minus_j, minus_g = derivatives(x - step * d)
        columns.append(
            ((plus_g + plus_j.T @ lam_g) - (minus_g + minus_j.T @ lam_g))[index] / (2 * step)
        )
    reduced = null.T @ np.array(columns).T
    eigen = np.linalg.eigvalsh(0.5 * (reduced + reduced.T))
    # The smoothing term SMOOTHING / n * sum |u_k+1 - u_k|^2 alone: 2 w / n D^T D on U.
    diff = np.kron(np.eye(n - 1, n, 1) - np.eye(n - 1, n), np.eye(6))
    smoothing = np.zeros((len(x), len(x)))
    u0 = 1 + 12 * (n + 1)
    smoothing[u0 : u0 + 6 * n, u0 : u0 + 6 * n] = 2 * optimal_problem.SMOOTHING / n * diff.T @ diff
    smooth_eigen = np.linalg.eigvalsh(null.T @ smoothing[np.ix_(index, index)] @ null)
    print(f"  null space of the active constraints: {null.shape[1]} directions; reduced Hessian "
          f"eigenvalues {eigen[0]:.2g} .. {eigen[-1]:.2g} (median {np.median(eigen):.2g}); the "
          f"smoothing term's alone {smooth_eigen[0]:.2g} .. {smooth_eigen[-1]:.2g} (median "
          f"{np.median(smooth_eigen):.2g}); the cost's gradient in T {grad[0]:.3g}, the "
          f"Jacobian's largest singular value {s_active[0]:.3g}")  # fmt: skip


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--move", choices=list(OPTIMAL_BENCHMARK_MOVES), action="append")
    parser.add_argument("--intervals", type=int, default=DEFAULT_INTERVALS)
    parser.add_argument("--step", type=float, default=1e-5, help="central-difference step")
    args = parser.parse_args()
    robot = Robot.paper()
    for name in args.move or list(OPTIMAL_BENCHMARK_MOVES):
        structure_at_solution(robot, name, args.intervals, args.step)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
