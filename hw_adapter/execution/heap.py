"""Python's cyclic garbage collector kept out of motions, without freezing garbage for good.

The adapter's heap is large and lives as long as the process (numba, the
planner, the robot model, the simulator's compiled kernel: some 180 000
objects); a full collection of it takes 100-300 ms on this machine, in which no
other thread runs. So:

* :func:`freeze_baseline` collects and freezes the heap **once** per process,
  when an :class:`~hw_adapter.execution.manager.ExecutionManager` opens,
  before it connects the controllers (no bus, no heartbeat is running yet).
  The collector never looks at those objects again.
* :class:`CollectorPause` runs a collection of everything else (what the
  process allocated since: the working set of executions, commands and
  telemetry) just before each motion, and pauses the collector until the
  execution has ended (its motion, its stop, its wait for rest, its end
  recorded as finished); between motions it runs as usual, on that working
  set only.

Objects allocated after the baseline are never frozen, so any of them that
dies in a reference cycle is collected at the latest before the next motion.
Freezing at every start instead (as before) froze every object alive then:
one that died later in a cycle (an execution dropped from the manager's
history, a telemetry connection, a store session) stayed in the permanent
generation for the process's life. Only what was alive at the baseline and
dies later in a cycle is never collected: bounded, not growing with the
executions (docs/hw_adapter.md, "The collector").
"""

from __future__ import annotations

import gc

__all__ = ["CollectorPause", "freeze_baseline"]


def freeze_baseline() -> bool:
    """Collect and freeze the heap unless this process froze one already; True if it did now.

    Call it before the controllers are connected: the collection is a full one
    (100-300 ms), and no other thread runs meanwhile.
    """
    if gc.get_freeze_count() > 0:
        return False
    gc.collect()
    gc.freeze()
    return True


class CollectorPause:
    """The collector around one motion: a collection before it, none during it.

    Parameters
    ----------
    enabled : bool
        False leaves the collector alone (``ExecutionConfig.pause_gc``).
    """

    def __init__(self, enabled: bool) -> None:
        self.enabled = enabled
        self._resume = False

    def begin(self) -> None:
        """Collect what is not frozen, then pause the collector (process-wide)."""
        if not self.enabled:
            return
        self._resume = gc.isenabled()
        gc.collect()
        gc.disable()

    def end(self) -> None:
        """Let the collector run again, if it ran before :meth:`begin`."""
        if self._resume:
            self._resume = False
            gc.enable()
