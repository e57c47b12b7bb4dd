"""Ten executions on ``make run``'s defaults while the machine is loaded: none aborts.

One default differs: the host's feedback timeout is 0.5 s, not 50 ms
(:data:`tests.support.processes.WALL_CLOCK_FEEDBACK_TIMEOUT_S`: on this machine
the hypervisor stops the simulator's clock, which no drive's is, and the bound
itself is tested on virtual time).

The ten-execution version of ``benchmarks/bench_executions.py`` (which runs
fifty and prints the figures): a real server (``planar-robot serve``: the
adapter process, the in-process simulator, buffered mode), one CPU-bound
process and two threads reading ``GET /v1/plans?limit=200`` with a
read-scope token while the executions run one after the other.

It was ``xfail`` until the simulator's persisting failure was found (all ten
aborted: a backlog of drive cycles covered by one, the platform thrown into
another assembly; tests/hw_adapter/test_sim_clock_stall.py): 20 of 20 looped
runs passed after the fix (docs/hw_adapter.md, "Measured under load"). When it
fails, its message carries the evidence (see ``failure_report`` in the
benchmark).
"""

from __future__ import annotations

import importlib.util
import sys
from collections import Counter

import numpy as np
import pytest

from tests.support.api import ROOT
from tests.support.processes import WALL_CLOCK_FEEDBACK_TIMEOUT_S


def _bench():
    spec = importlib.util.spec_from_file_location(
        "bench_executions", ROOT / "benchmarks" / "bench_executions.py"
    )
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # its dataclasses look their module up there
    spec.loader.exec_module(module)
    return module


@pytest.mark.slow
@pytest.mark.realtime
def test_ten_executions_under_cpu_and_read_load_all_complete(tmp_path) -> None:
    bench = _bench()
    # The host's feedback timeout is the one for the simulator's clock on this machine, not
    # the service's 50 ms: a hypervisor holding a vCPU 50-100 ms stops the simulator's
    # clock, or the host's receive thread of a motor, as no drive's is stopped (every
    # feedback_lost this test had; tests/support/processes.py).
    results, load, failure = bench.run_case(
        10, priority=50, folder=tmp_path, feedback_timeout_s=WALL_CLOCK_FEEDBACK_TIMEOUT_S
    )
    outcome = Counter((r["state"], r["reason"]) for r in results)
    # The message carries every execution that did not complete (reason, detail, how the
    # measured motors relate to the set-points, the controllers after it) and the
    # server's and adapter's log tail: the evidence, kept when pytest's tmp folder is not.
    assert outcome == {("completed", "completed"): 10}, failure
    assert load.requests > 20 and load.errors == 0  # the read traffic ran beside
    assert sum(r["underruns"] or 0 for r in results) == 0


def _tracking(t: np.ndarray, measured: np.ndarray) -> dict:
    """A tracking resource of set-points along a parabola, 1 ms apart, and ``measured``."""
    sp_t = np.arange(0.0, 0.6, 0.001)
    sp = np.zeros((len(sp_t), 3, 2))
    sp[:, :, 0] = (0.2 * sp_t**2)[:, None] + np.array([0.1, -0.1, 0.0])
    ref = sp[np.searchsorted(sp_t, t)]
    return {
        "t": t.tolist(),
        "tracking_error": np.linalg.norm(measured - ref, axis=2).max(axis=1).tolist(),
        "measured": measured.tolist(),
        "setpoints": {"t": sp_t.tolist(), "positions": sp.tolist()},
    }


def test_the_evidence_of_an_abort_tells_a_clock_offset_from_a_motor_standing_still() -> None:
    """The failure message's lag estimate, on synthetic tracking with a known answer."""
    bench = _bench()
    t = np.arange(0.1, 0.5, 0.002)
    sp_at = lambda tt: (0.2 * tt**2)[:, None] + np.array([0.1, -0.1, 0.0])  # noqa: E731
    late = np.zeros((len(t), 3, 2))
    late[:, :, 0] = sp_at(t - 0.037)  # measured = the set-points of 37 ms before
    est = bench.lag_estimate(_tracking(t, late))
    assert est["best_lag_ms"] == pytest.approx(37.0, abs=1.0)
    assert est["error_at_best_lag_mm"] < 0.05 < est["max_error_mm"]
    still = np.zeros((len(t), 3, 2))
    still[:, :, 0] = sp_at(np.full_like(t, 0.1))  # the motors never moved
    est = bench.lag_estimate(_tracking(t, still))
    assert est["moved_mm"] == 0.0
    assert est["error_at_best_lag_mm"] > 5.0  # no time shift up to 300 ms explains it
    assert bench.lag_estimate({"t": [], "tracking_error": []}) == {"samples": 0}
