"""plan_many: warm pooled plans equal serial ones, the pool is reused and survives a dead
worker, failures are kept per request, and the Dask path runs on a LocalCluster."""

from __future__ import annotations

import os
import pickle
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

import planner
from planner import Pose, Robot, plan_path
from planner.model.limits import Limits
from planner.planning.batch import PlanRequest, plan_many
from planner.planning.workers import (
    MAX_CHUNK,
    JobResult,
    PlanJob,
    PlanPool,
    RobotSpec,
    chunk_sizes,
    run_chunk,
    run_job,
)


def _requests() -> list[PlanRequest]:
    a = Pose(np.array([-0.05, 0.0, 0.14]), np.eye(3))
    b = Pose(np.array([0.05, 0.02, 0.14]), np.eye(3))
    off_table = Pose(np.array([0.4, 0.0, 0.14]), np.eye(3))
    return [
        PlanRequest([a, b], name="ok"),
        PlanRequest([a, off_table], name="off the table"),
        PlanRequest([a, b], limits=Limits(force=0.5), name="too weak"),
        PlanRequest([b, a], name="back"),
    ]


@pytest.fixture(scope="module")
def pool() -> Iterator[PlanPool]:
    with PlanPool(workers=2) as p:
        yield p


def _check_outcomes(outcomes: list) -> None:
    assert [o.name for o in outcomes] == ["ok", "off the table", "too weak", "back"]
    assert [o.ok for o in outcomes] == [True, False, False, True]
    assert outcomes[1].error_type == "UnreachablePoseError"  # the waypoint itself
    assert "table" in outcomes[1].error
    assert outcomes[2].error_type == "InfeasiblePlanError"
    # The same plans as serial calls, bit for bit.
    robot = Robot.paper()
    for k in (0, 3):
        serial = plan_path(robot, list(_requests()[k].waypoints))
        for name in ("times", "positions", "rotations", "motors", "motor_force"):
            np.testing.assert_array_equal(getattr(outcomes[k].plan, name), getattr(serial, name))


def test_pool_batch_keeps_order_failures_and_serial_results(pool: PlanPool) -> None:
    seen = []
    outcomes = plan_many(_requests(), pool=pool, progress=False, on_result=seen.append)
    _check_outcomes(outcomes)
    assert sorted(o.index for o in seen) == [0, 1, 2, 3]


def test_workers_are_warm_and_reused_across_calls(pool: PlanPool) -> None:
    before = pool.worker_info
    assert len(before) == 2 and len({w.pid for w in before}) == 2
    for w in before:
        assert w.frozen_objects > 10_000  # the warm-up's heap is frozen
        assert w.warm_up_seconds > 0
    for _ in range(2):
        _check_outcomes(plan_many(_requests(), pool=pool, progress=False))
        probes: list[JobResult] = []
        pool.run([_job(i, r) for i, r in enumerate(_requests())], probes.append, job=_pid_job)
        assert {int(p.error_type or 0) for p in probes} <= {w.pid for w in before}
    assert pool.worker_info == before  # the same processes, never restarted


def _job(index: int, request: PlanRequest) -> PlanJob:
    from planner.planning.batch import _job as make

    return make(index, request, RobotSpec.of(Robot.paper()))


def _pid_job(job: PlanJob) -> JobResult:
    """A worker-side probe: its pid in ``error_type``."""
    return JobResult(job.index, None, None, str(os.getpid()), 0.0)


def _dies_on_index_1(job: PlanJob) -> JobResult:
    """A job function whose worker dies (as a native solver's crash would) on request 1."""
    if job.index == 1:
        os._exit(3)
    return run_job(job)


def test_a_dead_worker_is_replaced_and_only_its_request_fails() -> None:
    with PlanPool(workers=2) as own:
        first = own.worker_info
        results: dict[int, JobResult] = {}
        jobs = [_job(i, r) for i, r in enumerate(_requests())]
        own.run(jobs, lambda r: results.__setitem__(r.index, r), job=_dies_on_index_1)
        assert sorted(results) == [0, 1, 2, 3]
        assert results[1].record is None and results[1].error_type == "BrokenProcessPool"
        assert results[0].record is not None and results[3].record is not None
        assert results[2].error_type == "InfeasiblePlanError"
        assert {w.pid for w in own.worker_info}.isdisjoint({w.pid for w in first})
        # and the restarted pool serves the next batch
        _check_outcomes(plan_many(_requests(), pool=own, progress=False))


def _raises_on_index_1(job: PlanJob) -> JobResult:
    """A job function with a bug that shows on request 1 only."""
    if job.index == 1:
        raise RuntimeError("a bug in the planner")
    return run_job(job)


def test_chunk_sizes_cover_the_batch_and_shrink_to_single_jobs() -> None:
    for count in range(0, 130):
        for workers in (1, 2, 3, 8):
            sizes = chunk_sizes(count, workers)
            assert sum(sizes) == count
            assert all(1 <= s <= MAX_CHUNK for s in sizes)
            assert sizes == sorted(sizes, reverse=True)
            # the last chunks are single jobs: no worker is left alone with a long one
            assert sizes[-min(workers, len(sizes)) :] == [1] * min(workers, len(sizes))
    assert len(chunk_sizes(40, 2)) < 40 / 3  # fewer hand-offs than one task per plan
    with pytest.raises(ValueError):
        chunk_sizes(4, 0)


def test_a_failing_job_keeps_its_place_in_its_chunk() -> None:
    jobs = [_job(i, r) for i, r in enumerate(_requests())]
    results = run_chunk(_raises_on_index_1, jobs)
    assert [r.index for r in results] == [0, 1, 2, 3]
    assert results[1].error_type == "RuntimeError" and "bug" in (results[1].error or "")
    assert results[0].record is not None and results[3].record is not None
    assert results[2].error_type == "InfeasiblePlanError"


def test_a_long_batch_in_chunks_keeps_order_and_failures_in_place(pool: PlanPool) -> None:
    requests = _requests() * 4  # 16 requests: chunks of several, failures inside them
    assert max(chunk_sizes(len(requests), pool.workers)) > 1
    seen: list[int] = []
    outcomes = plan_many(
        requests, pool=pool, progress=False, on_result=lambda o: seen.append(o.index)
    )
    assert sorted(seen) == list(range(16)) and [o.index for o in outcomes] == list(range(16))
    for k in range(4):
        _check_outcomes(outcomes[4 * k : 4 * k + 4])


def test_a_worker_dying_inside_a_chunk_fails_only_its_request() -> None:
    requests = _requests() * 3
    jobs = [_job(i, r) for i, r in enumerate(requests)]
    assert chunk_sizes(len(jobs), 2)[0] > 2  # request 1 shares its chunk with others
    with PlanPool(workers=2) as own:
        results: dict[int, JobResult] = {}
        own.run(jobs, lambda r: results.__setitem__(r.index, r), job=_dies_on_index_1)
    assert sorted(results) == list(range(12))
    assert results[1].error_type == "BrokenProcessPool"
    assert sorted(k for k, r in results.items() if r.record is not None) == [0, 3, 4, 7, 8, 11]


def test_wire_types_pickle_and_rebuild_the_plan() -> None:
    job = _job(0, _requests()[0])
    assert pickle.loads(pickle.dumps(job)).robot == job.robot
    result = run_job(job)
    back = pickle.loads(pickle.dumps(result))
    plan = planner.Plan.from_record(back.record)
    serial = plan_path(Robot.paper(), list(_requests()[0].waypoints))
    np.testing.assert_array_equal(plan.motor_force, serial.motor_force)
    assert plan.params.to_dict() == serial.params.to_dict()


def test_default_pool_is_started_once_and_reused() -> None:
    from planner.planning.batch import default_pool

    try:
        plan_many(_requests()[:1], workers=1, progress=False)
        started = default_pool.get(1)
        info = started.worker_info
        _check_outcomes(plan_many(_requests(), workers=1, progress=False))
        assert default_pool.get(1) is started and started.worker_info == info
    finally:
        default_pool.close()


def test_batch_types_are_public() -> None:
    assert planner.PlanRequest is PlanRequest
    assert planner.PlanPool is PlanPool
    assert plan_many([], progress=False) == []


def test_dask_scheduler_runs_the_same_batch() -> None:
    distributed = pytest.importorskip("dask.distributed")
    with distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
    ) as cluster:
        seen = []
        outcomes = plan_many(
            _requests(), scheduler=cluster.scheduler_address, progress=False, on_result=seen.append
        )
    _check_outcomes(outcomes)
    assert len(seen) == 4


def test_a_script_without_the_main_guard_is_told_why_its_workers_died(tmp_path) -> None:
    # Spawned workers import the main module: a script that starts a pool at its
    # top level starts it again in each worker, which dies while bootstrapping.
    script = tmp_path / "no_guard.py"
    script.write_text("from planner import PlanPool\nwith PlanPool(workers=1):\n    pass\n")
    root = Path(__file__).resolve().parents[3]
    done = subprocess.run(
        [sys.executable, str(script)],
        capture_output=True,
        text=True,
        timeout=300,
        env={**os.environ, "PYTHONPATH": str(root)},
    )
    assert done.returncode != 0
    assert "planning workers did not start" in done.stderr
    assert 'if __name__ == "__main__":' in done.stderr


# Requests checked when made; a bad one never costs the others -------------------

_A = Pose(np.array([-0.05, 0.0, 0.14]), np.eye(3))


@pytest.mark.parametrize(
    ("args", "kwargs", "error", "match"),
    [
        (([_A, "x"],), {}, TypeError, r"waypoints\[1\] must be a Pose, got str 'x'"),
        ((["x", "y"],), {}, TypeError, r"waypoints\[0\] must be a Pose, got str"),
        (("xy",), {}, TypeError, r"waypoints must be a sequence of poses, got str"),
        ((_A,), {}, TypeError, r"waypoints must be a sequence of poses, got a single Pose"),
        (([_A],), {}, ValueError, r"at least two poses, got 1"),
        (([_A, _A],), {"method": "fastest"}, ValueError,
         r"method must be one of \['path', 'optimal'\], got 'fastest'"),
        (([_A, _A],), {"limits": {"force": 4.0}}, TypeError, r"limits must be a Limits, got dict"),
        (([_A, _A],), {"name": 3}, TypeError, r"name must be a str, got int"),
    ],
)  # fmt: skip
def test_a_plan_request_is_checked_when_made(args, kwargs, error, match) -> None:
    with pytest.raises(error, match=match):
        PlanRequest(*args, **kwargs)


def test_a_plan_request_takes_any_iterable_of_poses_and_a_batch() -> None:
    b = Pose(np.array([0.05, 0.02, 0.14]), np.eye(3))
    assert PlanRequest(iter([_A, b])).waypoints == (_A, b)
    batch = PlanRequest(Pose.stack([_A, b])).waypoints
    assert len(batch) == 2 and np.array_equal(batch[1].position, b.position)


def test_a_request_that_cannot_be_sent_fails_alone(pool: PlanPool) -> None:
    """It raised AttributeError ('str' object has no attribute 'position'): the batch was lost."""
    requests: list = _requests()
    tampered = PlanRequest([_A, _A], name="tampered")
    object.__setattr__(tampered, "waypoints", (_A, "x"))  # past the constructor's checks
    requests.insert(1, tampered)
    requests.insert(3, [_A, _A])  # not a PlanRequest at all
    seen: list[int] = []
    outcomes = plan_many(
        requests, pool=pool, progress=False, on_result=lambda o: seen.append(o.index)
    )
    assert [o.index for o in outcomes] == list(range(6)) and sorted(seen) == list(range(6))
    assert outcomes[1].name == "tampered" and not outcomes[1].ok
    assert outcomes[1].error_type == "AttributeError" and "position" in outcomes[1].error
    assert not outcomes[3].ok and outcomes[3].error_type == "TypeError"
    assert "request 3 must be a PlanRequest, got list" in outcomes[3].error
    _check_outcomes([o for k, o in enumerate(outcomes) if k not in (1, 3)])
