"""Ten executions on ``make run``'s defaults while the machine is loaded: none aborts.

The ten-execution version of ``benchmarks/bench_executions.py`` (which runs
fifty and prints the figures): a real server (``planar-robot serve``: the
adapter process, the in-process simulator, buffered mode), one CPU-bound
process and two threads reading ``GET /v1/plans?limit=200`` with a
read-scope token while the executions run one after the other.
"""

from __future__ import annotations

import importlib.util
import sys
from collections import Counter

import pytest

from tests.support.api import ROOT

pytestmark = [pytest.mark.slow, pytest.mark.realtime]


def _bench():
    spec = importlib.util.spec_from_file_location(
        "bench_executions", ROOT / "benchmarks" / "bench_executions.py"
    )
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # its dataclasses look their module up there
    spec.loader.exec_module(module)
    return module


@pytest.mark.xfail(
    strict=False,
    reason="issue 12, open: with SimRack.keep_up 39 of 40 looped runs passed on 2026-12-16 "
    "(20 of 20, then 19 of 20 with keep_up_wait beside a loop of the hw_adapter tests, "
    "load 4-8, 6-7 % of CPU time stolen by the hypervisor); the one failure aborted all 10: "
    "first the drives' own following-error fault (motor 2), then host following errors of "
    "~15 mm for 20 ms in every later execution, the signature of one of the 3 failures "
    "before the fix; cause not found (docs/hw_adapter.md, Measured under load)",
)
def test_ten_executions_under_cpu_and_read_load_all_complete(tmp_path) -> None:
    bench = _bench()
    results, load = bench.run_case(10, priority=50, folder=tmp_path)
    assert load.requests > 20 and load.errors == 0  # the read traffic ran beside
    outcome = Counter((r["state"], r["reason"]) for r in results)
    assert outcome == {("completed", "completed"): 10}, [
        (r["state"], r["reason"], r["detail"]) for r in results if r["state"] != "completed"
    ]
    assert sum(r["underruns"] or 0 for r in results) == 0
