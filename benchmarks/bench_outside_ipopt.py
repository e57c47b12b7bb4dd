"""Where a warm ``plan_time_optimal`` spends its time outside IPOPT (issue 11, part 1).

For each of the issue's three benchmark moves, warm (after one plan of the
move), the wall time of the plan split into phases, each timed by wrapping
the function the optimal planner calls (accumulated over one plan):

* ``path plan``: the initializing path plan (``plan_path``; or the path's
  first time law, ``time_waypoints``, and the validated path plan,
  ``validated_path_plan``, where the planner builds it only when needed),
  and inside it ``check`` (the path against the work volume), ``toppra``
  (``time_path``: grid terms and the reachability solve), ``build`` and
  ``validate`` of the path plan;
* ``guesses``: the initial and the resampled guesses;
* ``IPOPT``: the solver calls (``stats["ipopt_s"]``);
* ``build``, ``validate``: the optimal plan's samples and its certificate
  (``build + validate``: both in one pass, ``certified_plan``, where the
  planner uses it; likewise inside the path plan);
* ``other``: the rest (bounds, the law's integration, bookkeeping).

Printed as median ms over the repeats and as a share of the time outside
IPOPT. With ``--baseline DIR`` (a checkout of an earlier version, e.g. an
export of ``main``), a worker on DIR and one on this checkout are asked in
turn for one plan at a time (so both see the same load) and each phase is
printed for both, with the ratio of the outside-IPOPT totals. Only names
that exist in a checkout are wrapped, so older checkouts run unchanged.

Run: ``.venv/bin/python benchmarks/bench_outside_ipopt.py [--repeats N] [--baseline DIR]``
(``PLANAR_OPTIMAL_CODEGEN=0`` keeps IPOPT on ``SX``: no background compile).
"""

from __future__ import annotations

import argparse
import importlib
import json
import statistics
import subprocess
import sys
import time
from collections import defaultdict
from collections.abc import Callable
from pathlib import Path
from typing import Any

# (phase, module, attribute): the functions timed, where they exist.
PHASES = (
    ("path plan", "planner.planning.optimal.planner", "plan_path"),
    ("path plan", "planner.planning.optimal.planner", "time_waypoints"),
    ("path plan", "planner.planning.optimal.planner", "validated_path_plan"),
    ("  check", "planner.planning.toppra.planner", "check_path"),
    ("  toppra", "planner.planning.toppra.planner", "time_path"),
    ("  build", "planner.planning.toppra.planner", "plan_from_motion"),
    ("  validate", "planner.planning.toppra.planner", "validate"),
    ("  build + validate", "planner.planning.toppra.planner", "certified_plan"),
    ("guesses", "planner.planning.optimal.planner", "_initial_guess"),
    ("guesses", "planner.planning.optimal.planner", "_resampled_guess"),
    ("build", "planner.planning.optimal.planner", "plan_from_motion"),
    ("validate", "planner.planning.optimal.planner", "validate"),
    ("build + validate", "planner.planning.optimal.planner", "certified_plan"),
)
TOP = ("path plan", "guesses", "IPOPT", "build", "validate", "build + validate")
ORDER = ("total", "outside IPOPT", "path plan", "  check", "  toppra", "  build", "  validate",
         "  build + validate", "guesses", "IPOPT", "build", "validate", "build + validate",
         "other")  # fmt: skip


def _wrap(fn: Callable[..., Any], phase: str, spent: dict[str, float]) -> Callable[..., Any]:
    def timed(*args: Any, **kwargs: Any) -> Any:
        t0 = time.perf_counter()
        try:
            return fn(*args, **kwargs)
        finally:
            spent[phase] += time.perf_counter() - t0

    return timed


def worker(root: str) -> int:
    """Answer ``NAME`` lines with one warm plan's phases (JSON), from checkout ``root``."""
    sys.path.insert(0, root)
    from planner import Robot
    from planner.planning.optimal.planner import plan_time_optimal
    from tests.support.poses import OPTIMAL_BENCHMARK_MOVES as MOVES

    spent: dict[str, float] = defaultdict(float)
    for phase, module, name in PHASES:
        mod = importlib.import_module(module)
        if hasattr(mod, name):
            setattr(mod, name, _wrap(getattr(mod, name), phase, spent))
    robot = Robot.paper()
    for a, b in MOVES.values():
        plan_time_optimal(robot, a, b)  # build the problems, warm the caches
    print(json.dumps(sorted(MOVES)), flush=True)
    for line in sys.stdin:
        a, b = MOVES[line.strip()]
        spent.clear()
        t0 = time.perf_counter()
        plan = plan_time_optimal(robot, a, b)
        total = time.perf_counter() - t0
        out = dict(spent)
        out["total"] = total
        out["IPOPT"] = float(plan.stats["ipopt_s"])
        out["outside IPOPT"] = total - out["IPOPT"]
        out["other"] = total - sum(out.get(p, 0.0) for p in TOP)
        out["method"] = (  # type: ignore[assignment]
            f"{plan.method}, duration {plan.duration:.9f} s, "
            f"{plan.stats.get('iterations')} + {plan.stats.get('coarse_iterations', 0)} iterations"
        )
        print(json.dumps(out), flush=True)
    return 0


def _start(root: Path) -> subprocess.Popen[str]:
    here = Path(__file__).resolve()
    proc = subprocess.Popen(
        [sys.executable, str(here), "--worker", str(root)],
        cwd=root,
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        text=True,
    )
    assert proc.stdout is not None
    proc.stdout.readline()
    return proc


def _ask(proc: subprocess.Popen[str], move: str) -> dict[str, Any]:
    assert proc.stdin is not None and proc.stdout is not None
    proc.stdin.write(move + "\n")
    proc.stdin.flush()
    return json.loads(proc.stdout.readline())


def main() -> int:
    parser = argparse.ArgumentParser()
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--baseline", type=Path, help="checkout of the version to compare with")
    parser.add_argument("--worker", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.worker:
        return worker(args.worker)
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
    from tests.support.poses import OPTIMAL_BENCHMARK_MOVES as MOVES

    roots = {"this": Path(__file__).resolve().parents[1]}
    if args.baseline is not None:
        roots = {"before": args.baseline.resolve(), **roots}
    workers = {label: _start(root) for label, root in roots.items()}
    results: dict[tuple[str, str], list[dict[str, Any]]] = defaultdict(list)
    for _ in range(args.repeats):
        for move in MOVES:
            for label, proc in workers.items():
                results[label, move].append(_ask(proc, move))
    for proc in workers.values():
        assert proc.stdin is not None
        proc.stdin.close()
        proc.wait()
    print(f"warm plan_time_optimal, median of {args.repeats} plans per move and checkout, ms "
          "(share of the time outside IPOPT)")  # fmt: skip
    for move in MOVES:
        print(f"{move}:")
        medians = {}
        for label in workers:
            runs = results[label, move]
            medians[label] = {k: statistics.median(r.get(k, 0.0) for r in runs) for k in ORDER}
            methods = sorted({r["method"] for r in runs})
            print(f"  {label:>6s}: {', '.join(methods)}")
        for k in ORDER:
            cells = []
            for label in workers:
                v, out = medians[label][k], medians[label]["outside IPOPT"]
                share = f"({v / out * 100:3.0f} %)" if k not in ("total", "IPOPT") else " " * 7
                cells.append(f"{v * 1e3:8.1f} {share}")
            print(f"  {k:18s} " + "  ".join(cells))
        if "before" in medians:
            ratio = medians["this"]["outside IPOPT"] / medians["before"]["outside IPOPT"]
            print(f"  outside IPOPT, this / before: {ratio:.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
