"""The collector around executions: what stays frozen, what leaks, what each start costs.

Runs ``--executions`` executions of the demo loop (``demo_plan(1)``: out and
back, 1.06 s) in a row on the in-process simulator (the service's default
controller ``mock``, started at the plan's first set-point) with ``ExecutionConfig()``'s defaults
(``pause_gc``), through an ``ExecutionManager`` whose recorder keeps nothing
(as the plan store keeps nothing in the adapter's heap; ``--store URL``: the
plan store itself, as in the adapter process), and prints:

* the permanent generation (``gc.get_freeze_count()``) after the manager opened
  and after each start: how it grows per execution;
* the leak at the end: the objects of the permanent generation that are
  garbage, i.e. what ``gc.unfreeze(); gc.collect()`` then finds unreachable
  (objects frozen alive that died later in a reference cycle; the collector
  never looks at them again);
* every collection while an execution ran (its motion, its stop, its
  supervision: from ``start`` until it ended), which must be none, and the
  collections outside, with their durations (the one
  inside each start, the collector's own while idle, and the one before the
  manager connected).

    python benchmarks/bench_gc_freeze.py [--executions 50]

Prints figures; asserts nothing (tests/hw_adapter/test_heap.py tests the
mechanism).
"""

from __future__ import annotations

import argparse
import gc
import statistics
import time
from typing import Any

from hw_adapter.controller import ProtocolController
from hw_adapter.demo import DEMO_LIMITS, demo_plan
from hw_adapter.driver import RobotDriver
from hw_adapter.execution import ExecutionConfig, ExecutionManager
from hw_adapter.recorder import ExecutionRecorder
from hw_adapter.sim.rack import SimRack
from hw_adapter.states import TERMINAL, EndReason, ExecutionState
from planner.robot import Robot


class DiscardingRecorder(ExecutionRecorder):
    """Keeps nothing: the plan store writes to its database, not to the adapter's heap."""

    def begin(self, execution_id: str, plan_id: str | None, info: dict[str, Any]) -> None:
        pass

    def record_setpoints(self, execution_id: str, batch: Any) -> None:
        pass

    def record_feedback(self, execution_id: str, batch: Any) -> None:
        pass

    def record_event(self, execution_id: str, event: Any) -> None:
        pass

    def finish(self, execution_id: str, *args: Any) -> None:
        pass

    def unfinished(self) -> list[str]:
        return []


class Collections:
    """Every collection (``gc.callbacks``) and its duration, by what the manager was doing.

    ``motion``: an execution approaching, running or stopping (its wait for rest
    included); ``start``: an execution admitted, not yet moving (the collection
    inside ``start``); ``idle``: none.
    """

    def __init__(self, manager: ExecutionManager) -> None:
        self.manager = manager
        self.seen: dict[str, list[float]] = {"motion": [], "start": [], "idle": []}
        self._began = 0.0
        self._phase = "idle"

    def __call__(self, phase: str, info: dict[str, int]) -> None:
        if phase == "start":
            run = self.manager._current  # (no lock in a collection's callback)
            self._phase = (
                "idle"
                if run is None or run.state in TERMINAL
                else "start"
                if run.state is ExecutionState.PENDING
                else "motion"
            )
            self._began = time.perf_counter()
        else:
            self.seen[self._phase].append(time.perf_counter() - self._began)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--executions", type=int, default=50)
    ap.add_argument(
        "--store",
        metavar="URL",
        help="record into the plan store at URL (sqlite:///FILE), as the adapter process does",
    )
    args = ap.parse_args()
    robot = Robot.paper()
    plan = demo_plan(1)
    rack = SimRack.for_robot(plan.motors[0])  # the simulator of ``mock``, at the plan's start
    driver = RobotDriver(
        [ProtocolController(rack.loopback(i), rack.controllers[i].name) for i in range(3)]
    )
    rack.start()
    recorder: ExecutionRecorder = DiscardingRecorder()
    if args.store:
        from api.store import ExecutionStore
        from api.store.engine import make_engine, run_migrations

        engine = make_engine(args.store)
        run_migrations(engine)
        recorder = ExecutionStore(engine, 100.0)
    manager = ExecutionManager(driver, robot, DEMO_LIMITS, recorder, ExecutionConfig())
    seen = Collections(manager)
    gc.callbacks.append(seen)
    manager.open()
    manager.home()
    opened = gc.get_freeze_count()
    at_open = {k: list(v) for k, v in seen.seen.items()}
    frozen: list[int] = []
    reasons: dict[str, int] = {}
    for _ in range(args.executions):
        eid = manager.start(plan, approach=True)  # from wherever an abort left it
        frozen.append(gc.get_freeze_count())
        st = manager.wait(eid, 30.0)
        reason = st.reason.value if st.reason else "none"
        reasons[reason] = reasons.get(reason, 0) + 1
        while not manager.status(eid).recorded:
            time.sleep(0.01)
        if st.reason is not EndReason.COMPLETED:
            manager.reset()
    manager.close()
    rack.close()
    gc.callbacks.remove(seen)
    end_frozen = gc.get_freeze_count()
    gc.unfreeze()
    leaked = gc.collect()
    growth = [b - a for a, b in zip([opened, *frozen[:-1]], frozen, strict=True)]
    print(f"executions: {args.executions}, ends: {reasons}")
    print(f"permanent generation after open: {opened} objects")
    print(
        f"after each start: first {frozen[0]}, last {frozen[-1]}; growth per execution "
        f"median {statistics.median(growth[1:] or growth):.0f}, over the run "
        f"{(frozen[-1] - frozen[0]) / max(1, len(frozen) - 1):.0f} per execution"
    )
    print(f"permanent generation at the end: {end_frozen} objects")
    print(f"leaked (frozen, then garbage): {leaked} objects after {args.executions} executions")
    for phase, times in seen.seen.items():
        times = times[len(at_open[phase]) :]
        ms = sorted(t * 1e3 for t in times)
        figures = f", median {statistics.median(ms):.2f} ms, max {ms[-1]:.1f} ms" if ms else ""
        print(f"collections, {phase}: {len(ms)}{figures}")
    if any(at_open.values()):
        longest = max(t for v in at_open.values() for t in v)
        print(
            f"collections until the manager was open: {sum(map(len, at_open.values()))}, "
            f"longest {longest * 1e3:.1f} ms"
        )


if __name__ == "__main__":
    main()
