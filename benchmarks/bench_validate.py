"""The validator with each instant's kinematics solved once, against the old route: figures only.

In one process, on the plans of ``plan_time_optimal`` for the three benchmark
moves (:data:`tests.support.poses.OPTIMAL_BENCHMARK_MOVES`) and of
``plan_path`` for the moves of ``benchmarks/path_timing.py``:

* the kernel work per checked instant (a distinct time) of one ``validate`` (rows through the
  inverse-kinematics kernel and the Jacobian kernel, and ``Pose`` checks),
  on the new route and on the old one (:mod:`tests.support.validator_old_route`,
  the robot's public per-pose calls);
* ``validate`` (with the plan's requested ends) and ``certified_plan`` of the
  plan's motion: CPU time on the new route as a ratio to the old one, the
  two measured in turn (the order alternating), medians of ``--rounds``.

``plan_path`` against ``main``: ``bench_planning.py --baseline DIR --only-baseline``.

Run: ``.venv/bin/python benchmarks/bench_validate.py [--rounds N]``.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from collections import Counter
from collections.abc import Callable, Iterator
from contextlib import contextmanager, nullcontext
from pathlib import Path
from typing import Any
from unittest import mock

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(1, str(Path(__file__).resolve().parent))

from path_timing import MOVES as PATH_MOVES

from planner import Limits, Plan, Pose, Robot, plan_path
from planner.kinematics import _kernels
from planner.model.pose import rotation_about
from planner.plan import validate as validate_module
from planner.plan.peaks import PeakSearch, search_peaks
from planner.plan.validate import certified_plan, validate
from planner.planning.optimal.planner import plan_time_optimal
from tests.support.poses import OPTIMAL_BENCHMARK_MOVES
from tests.support.validator_old_route import old_route

Case = tuple[str, Plan, Pose, Pose]


def _cases(robot: Robot, limits: Limits) -> list[Case]:
    out = []
    for name, (a, b) in OPTIMAL_BENCHMARK_MOVES.items():
        out.append((f"optimal {name}", plan_time_optimal(robot, a, b, limits), a, b))
    for name, (a_pos, b_pos, yaw) in PATH_MOVES.items():
        a = Pose(np.array(a_pos), np.eye(3))
        b = Pose(np.array(b_pos), rotation_about(np.array([0.0, 0.0, 1.0]), yaw))
        out.append((f"path {name}", plan_path(robot, [a, b], limits), a, b))
    return out


@contextmanager
def _counted(rows: Counter[str]) -> Iterator[None]:
    """Count the rows through the IK and Jacobian kernels and the ``Pose`` checks."""

    def counting(name: str, fn: Callable[..., Any], size: Callable[..., int]) -> Callable[..., Any]:
        def counted(*args: Any) -> Any:
            rows[name] += size(*args)
            return fn(*args)

        return counted

    post_init = Pose.__post_init__

    def checked(pose: Pose) -> None:
        rows["Pose checks"] += 1
        post_init(pose)

    with (
        mock.patch.object(_kernels, "solve", counting("IK", _kernels.solve, lambda p, *_: len(p))),
        mock.patch.object(
            _kernels, "jacobian", counting("Jacobian", _kernels.jacobian, lambda r, *_: len(r))
        ),
        mock.patch.object(Pose, "__post_init__", checked),
    ):
        yield


def _validate(robot: Robot, limits: Limits, case: Case) -> int:
    _, plan, a, b = case
    return validate(plan, robot, limits, start=a, goal=b).points


def _instants(robot: Robot, limits: Limits, case: Case) -> int:
    """The distinct times the validation of ``case`` checks (both sides of a knot: one)."""
    found: list[PeakSearch] = []

    def kept(*args: Any) -> PeakSearch:
        found.append(search_peaks(*args))
        return found[-1]

    with mock.patch.object(validate_module, "search_peaks", kept):
        _validate(robot, limits, case)
    return len(np.unique(found[0].t))


def kernel_work(robot: Robot, limits: Limits, cases: list[Case]) -> None:
    print("# kernel work per checked instant of one validate (rows; Pose checks per call)")
    for name, route in (("new", nullcontext), ("old", old_route)):
        per_point: Counter[str] = Counter()
        for case in cases:
            rows: Counter[str] = Counter()
            with route(), _counted(rows):
                _validate(robot, limits, case)
            checked = _instants(robot, limits, case)
            for key in ("IK", "Jacobian"):
                per_point[key] += rows[key] / checked / len(cases)
            per_point["Pose checks"] += rows["Pose checks"] / len(cases)
        print(f"{name} route: IK {per_point['IK']:.2f}, Jacobian {per_point['Jacobian']:.2f} "
              f"per instant; {per_point['Pose checks']:.1f} Pose checks per validate "
              "(mean over the plans)")  # fmt: skip


def _cpu(fn: Callable[[], object]) -> float:
    c0 = time.process_time()
    fn()
    return time.process_time() - c0


def in_turn(robot: Robot, limits: Limits, cases: list[Case], rounds: int) -> None:
    print(f"# new route / old route, CPU time, medians of {rounds} rounds in turn (order "
          "alternating); absolute figures are the new route's, ms")  # fmt: skip
    ratios: dict[str, list[float]] = {"validate": [], "certified_plan": []}
    for case in cases:
        name, plan, a, b = case
        assert plan.motion is not None

        def certify(plan: Plan = plan, a: Pose = a, b: Pose = b) -> None:
            assert plan.motion is not None
            certified_plan(robot, limits, plan.method, plan.motion, start=a, goal=b)

        jobs: dict[str, Callable[[], object]] = {
            "validate": lambda case=case: _validate(robot, limits, case),
            "certified_plan": certify,
        }
        line = []
        for job, fn in jobs.items():
            new, old = [], []
            fn()
            for k in range(rounds):
                for first in (True, False) if k % 2 == 0 else (False, True):
                    if first:
                        new.append(_cpu(fn))
                    else:
                        with old_route():
                            old.append(_cpu(fn))
            ratio = statistics.median(new) / statistics.median(old)
            ratios[job].append(ratio)
            line.append(f"{job} {statistics.median(new) * 1e3:5.2f} ms, ratio {ratio:.3f}")
        print(f"{name} ({len(plan.times)} samples): " + "; ".join(line))
    for job, values in ratios.items():
        print(f"{job}, all plans: new/old {statistics.median(values):.3f} (median of the "
              f"plans' ratios; range {min(values):.3f}-{max(values):.3f})")  # fmt: skip


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=20, help="timed rounds per route")
    args = parser.parse_args()
    robot, limits = Robot.paper(), Limits()
    cases = _cases(robot, limits)
    kernel_work(robot, limits, cases)
    in_turn(robot, limits, cases, args.rounds)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
