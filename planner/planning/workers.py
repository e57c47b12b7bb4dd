"""Warm planning processes for :func:`~planner.planning.batch.plan_many`.

A :class:`PlanPool` starts its worker processes once, lets each import the
planners, run a small plan (numba kernels loaded from their cache, toppra and
CasADi imported) and freeze its heap (``gc.freeze``, as the service's workers
do: a full collection of what the imports made takes tens of milliseconds and
would land in the middle of plans), and then reuses them call after call.

What crosses the process boundary is a pair of dataclasses: a :class:`PlanJob`
(the robot as its parameter JSON, the waypoints as arrays, the method, the
limits) and a :class:`JobResult` (the plan as a
:class:`~planner.plan.io.PlanRecord`, whose arrays pickle raw: a tenth of a
millisecond, where the compressed ``Plan.to_bytes`` costs milliseconds each
way). The parent rebuilds, and so re-checks, every plan with
:meth:`~planner.plan.plan.Plan.from_record`.

A worker takes its jobs a chunk at a time (:func:`run_chunk`, sizes from
:func:`chunk_sizes`): one task per plan left each worker waiting about a
millisecond between plans for the parent, whose three threads (the caller,
the executor's queue manager and its feeder) share one interpreter lock while
it rebuilds the plans that came back. The chunks shrink towards the end of a
batch, so that no worker is left with a long chunk while the other one idles.
"""

from __future__ import annotations

import contextlib
import functools
import gc
import json
import logging
import multiprocessing
import os
import signal
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass
from typing import Any

import numpy as np

from planner.errors import PlanarRobotError
from planner.model.limits import Limits
from planner.model.params import RobotParams
from planner.model.pose import Pose
from planner.plan.io import PlanRecord
from planner.planning.dispatch import plan_waypoints
from planner.robot import Robot

__all__ = [
    "MAX_CHUNK",
    "DefaultPool",
    "JobResult",
    "PlanJob",
    "PlanPool",
    "RobotSpec",
    "WorkerInfo",
    "chunk_sizes",
    "run_chunk",
    "run_job",
    "warm_up",
]

logger = logging.getLogger(__name__)

START_TIMEOUT_S = 300.0
"""Longest the workers of a pool may take to start and warm up, s."""

MAX_CHUNK = 8
"""Most jobs a worker takes in one task: a chunk of 8 two-pose path plans is
about 0.13 s of work, so the hand-off between chunks costs under 1 % and a
batch's first results still come back early."""

SINGLE_THREADED = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")
"""Thread-count variables set to 1 in the workers' environment (unless already set):
one planning process per core, each with its own BLAS thread pool, would
oversubscribe the cores (Dask's nanny does the same for its workers)."""


@dataclass(frozen=True)
class RobotSpec:
    """The robot a job plans for, in a form that pickles small and compares by value.

    Attributes
    ----------
    params_json : str
        ``RobotParams.to_dict()`` as JSON with sorted keys (SI units).
    mode : tuple of 3 int
        IK branch per link.
    """

    params_json: str
    mode: tuple[int, ...]

    @classmethod
    def of(cls, robot: Robot) -> RobotSpec:
        """The spec of ``robot``."""
        return cls(json.dumps(robot.params.to_dict(), sort_keys=True), tuple(robot.mode))


@dataclass(frozen=True, eq=False)
class PlanJob:
    """One request as it travels to a worker.

    Attributes
    ----------
    index : int
        Position of the request in its batch.
    robot : RobotSpec
    positions : ndarray, shape (K, 3)
        Waypoint positions of K* in N, m.
    rotations : ndarray, shape (K, 3, 3)
        Waypoint rotations of K in N.
    method : str
        ``"path"`` or ``"optimal"`` (see :func:`~planner.planning.dispatch.plan_waypoints`).
    limits : dict
        ``Limits.to_dict()``.
    """

    index: int
    robot: RobotSpec
    positions: np.ndarray
    rotations: np.ndarray
    method: str
    limits: dict[str, Any]


@dataclass(frozen=True, eq=False)
class JobResult:
    """What a worker sends back for one job.

    Attributes
    ----------
    index : int
        Position of the request in its batch.
    record : PlanRecord or None
        The plan, when one was made.
    error : str or None
        Why not: the planner's message.
    error_type : str or None
        The exception class name (``"InfeasiblePlanError"``, ...).
    seconds : float
        Wall time in the worker, s.
    """

    index: int
    record: PlanRecord | None
    error: str | None
    error_type: str | None
    seconds: float

    @classmethod
    def failed(cls, index: int, exc: BaseException, seconds: float = 0.0) -> JobResult:
        """The result of a job that raised ``exc`` (or whose worker died of it)."""
        return cls(index, None, str(exc), type(exc).__name__, seconds)


@functools.lru_cache(maxsize=8)
def _robot(params_json: str, mode: tuple[int, ...]) -> Robot:
    return Robot(RobotParams(**json.loads(params_json)), mode=mode)  # type: ignore[arg-type]


def run_job(job: PlanJob) -> JobResult:
    """Plan one job (in a worker); a planning failure is a result, never an exception.

    Parameters
    ----------
    job : PlanJob

    Returns
    -------
    JobResult
    """
    started = time.perf_counter()
    try:
        robot = _robot(job.robot.params_json, job.robot.mode)
        waypoints = [Pose(p, r) for p, r in zip(job.positions, job.rotations, strict=True)]
        limits = Limits.from_dict(job.limits)
        plan = plan_waypoints(robot, waypoints, limits, job.method)  # type: ignore[arg-type]
        return JobResult(job.index, plan.to_record(), None, None, time.perf_counter() - started)
    except (PlanarRobotError, ValueError) as exc:
        return JobResult.failed(job.index, exc, time.perf_counter() - started)


def run_chunk(fn: Callable[[PlanJob], JobResult], jobs: Sequence[PlanJob]) -> list[JobResult]:
    """Run ``fn`` on each job of a chunk (in a worker); one result per job, in order.

    Parameters
    ----------
    fn : callable
        The job function, :func:`run_job` (importable by name in a fresh process).
    jobs : sequence of PlanJob

    Returns
    -------
    list of JobResult
        A job whose function raises (a bug in the planner) is that job's failed
        result; the chunk goes on with the next one.
    """
    results: list[JobResult] = []
    for job in jobs:
        try:
            results.append(fn(job))
        except Exception as exc:  # a bug in the planner: that request's outcome
            logger.warning("request %d: the planner raised %r", job.index, exc)
            results.append(JobResult.failed(job.index, exc))
    return results


def chunk_sizes(count: int, workers: int, max_chunk: int = MAX_CHUNK) -> list[int]:
    """How many jobs each task of a batch carries (guided self-scheduling).

    Each chunk takes a ``1 / (2 workers)`` share of the jobs not yet handed
    out, at most ``max_chunk`` and at least one: long chunks while there is
    much left, single jobs at the end, so that the workers finish together.

    Parameters
    ----------
    count : int
        Jobs in the batch.
    workers : int
        Worker processes.
    max_chunk : int

    Returns
    -------
    list of int
        Chunk lengths in submission order; they sum to ``count``.

    Examples
    --------
    >>> chunk_sizes(40, 2)
    [8, 8, 6, 5, 4, 3, 2, 1, 1, 1, 1]
    """
    if count < 0 or workers < 1 or max_chunk < 1:
        raise ValueError(f"need count >= 0, workers >= 1, max_chunk >= 1: {count}, {workers}")
    sizes: list[int] = []
    left = count
    while left > 0:
        size = min(max_chunk, max(1, -(-left // (2 * workers))))
        sizes.append(size)
        left -= size
    return sizes


def warm_up() -> None:
    """Import both planners and make one small plan.

    A worker's first job is then as fast as its next (numba kernels loaded from
    their cache, toppra and CasADi imported).
    """
    import planner.planning.dispatch  # noqa: F401  (both planners)
    from planner.planning.toppra.planner import plan_path

    robot = Robot.paper()
    home = robot.home_pose()
    goal = Pose(home.position + np.array([0.01, 0.0, 0.0]), home.rotation)
    try:
        plan_path(robot, [home, goal], Limits())
    except PlanarRobotError as exc:  # the worker still serves; its first plan is slower
        logger.warning("planner warm-up failed: %s", exc)


@dataclass(frozen=True)
class WorkerInfo:
    """A warm worker process, as it reported itself at the start of its pool.

    Attributes
    ----------
    pid : int
    warm_up_seconds : float
        Time its imports and warm-up plan took, s.
    frozen_objects : int
        Objects moved out of the garbage collector's reach (``gc.get_freeze_count``).
    """

    pid: int
    warm_up_seconds: float
    frozen_objects: int


class _Worker:
    """State of one worker process (lives in the worker, never in the parent)."""

    barrier: Any = None
    warm_up_seconds = 0.0

    @staticmethod
    def start(barrier: Any) -> None:
        """Process initializer: warm up, freeze the heap, keep the start barrier."""
        signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the parent's to handle
        started = time.perf_counter()
        warm_up()
        _Worker.warm_up_seconds = time.perf_counter() - started
        gc.collect()
        gc.freeze()
        _Worker.barrier = barrier

    @staticmethod
    def ready() -> WorkerInfo:
        """Wait until every worker of the pool has warmed up; then describe this one."""
        _Worker.barrier.wait(START_TIMEOUT_S)
        return WorkerInfo(os.getpid(), _Worker.warm_up_seconds, gc.get_freeze_count())


class PlanPool:
    """Warm planning processes, started once and reused by every batch given them.

    Parameters
    ----------
    workers : int, optional
        Processes (default: the CPU count).
    start_method : {"spawn", "forkserver", "fork"}
        How processes start; ``"spawn"`` (default) shares nothing with the caller.

    The constructor returns once every worker has warmed up. A pool whose worker
    dies is restarted, and the jobs lost with it run again (see :meth:`run`).
    Close it with :meth:`close` or a ``with`` block; an unclosed pool ends with
    the interpreter.

    Examples
    --------
    >>> with PlanPool(workers=2) as pool:  # doctest: +SKIP
    ...     first = plan_many(requests, pool=pool)
    ...     second = plan_many(more_requests, pool=pool)  # no start-up cost
    """

    def __init__(self, workers: int | None = None, *, start_method: str = "spawn") -> None:
        self.workers = int(workers or os.cpu_count() or 1)
        if self.workers < 1:
            raise ValueError(f"workers must be at least 1, got {workers}")
        self._context = multiprocessing.get_context(start_method)
        self._lock = threading.Lock()
        self._executor: ProcessPoolExecutor | None = None
        self._closed = False
        self._info: tuple[WorkerInfo, ...] = ()
        self._start()

    def _start(self) -> None:
        with _environment({k: "1" for k in SINGLE_THREADED if k not in os.environ}):
            self._spawn()

    def _spawn(self) -> None:
        barrier = self._context.Barrier(self.workers)
        executor = ProcessPoolExecutor(
            max_workers=self.workers,
            mp_context=self._context,
            initializer=_Worker.start,
            initargs=(barrier,),
        )
        try:
            info = [
                f.result(START_TIMEOUT_S)
                for f in [executor.submit(_Worker.ready) for _ in range(self.workers)]
            ]
        except Exception as exc:
            executor.shutdown(wait=False, cancel_futures=True)
            hint = (
                " (a worker died while starting: workers are spawned and import the main "
                "module, so a script must make its plan_many and PlanPool calls under "
                '`if __name__ == "__main__":`)'
                if isinstance(exc, BrokenProcessPool)
                else ""
            )
            raise RuntimeError(f"planning workers did not start: {exc}{hint}") from exc
        logger.debug("plan pool started: %s", info)
        self._executor = executor
        self._info = tuple(sorted(info, key=lambda w: w.pid))

    @property
    def worker_info(self) -> tuple[WorkerInfo, ...]:
        """The workers running now, as each reported itself when it had warmed up."""
        return self._info

    @property
    def closed(self) -> bool:
        """Whether :meth:`close` was called."""
        return self._closed

    def run(
        self,
        jobs: Sequence[PlanJob],
        on_result: Callable[[JobResult], None],
        job: Callable[[PlanJob], JobResult] = run_job,
    ) -> None:
        """Plan every job; ``on_result`` gets each result as it completes (in this thread).

        The workers take the jobs in chunks (:func:`chunk_sizes`), so results
        come back a chunk at a time, each chunk's in job order. When a worker
        dies (a native solver's crash), every job of the chunks then running is
        lost with it: the pool is restarted and the lost jobs run again one at
        a time, so that a job which kills its worker fails alone, with the error.
        ``job`` is the function the workers run (importable by name in a fresh
        process): :func:`run_job`.
        """
        executor = self._executor_or_raise()
        lost = self._run_all(executor, job, jobs, on_result)
        for item in lost:
            executor = self._restart(executor)
            try:
                result = executor.submit(job, item).result()
            except BrokenProcessPool as exc:
                logger.warning("request %d: its planning worker died", item.index)
                result = JobResult.failed(item.index, exc)
            except Exception as exc:  # a bug in the planner: that request's outcome
                result = JobResult.failed(item.index, exc)
            on_result(result)
        if lost:
            self._restart(executor)  # ready for the next batch

    def _run_all(
        self,
        executor: ProcessPoolExecutor,
        fn: Callable[[PlanJob], JobResult],
        jobs: Sequence[PlanJob],
        on_result: Callable[[JobResult], None],
    ) -> list[PlanJob]:
        """Run ``jobs`` side by side in chunks; those lost with a dead worker are returned."""
        chunks: list[Sequence[PlanJob]] = []
        start = 0
        for size in chunk_sizes(len(jobs), self.workers):
            chunks.append(jobs[start : start + size])
            start += size
        try:
            pending: dict[Future[list[JobResult]], Sequence[PlanJob]] = {
                executor.submit(run_chunk, fn, chunk): chunk for chunk in chunks
            }
        except BrokenProcessPool:
            return list(jobs)
        lost: list[PlanJob] = []
        while pending:
            done, _ = wait(pending, return_when=FIRST_COMPLETED)
            for future in done:
                chunk = pending.pop(future)
                try:
                    results = future.result()
                except BrokenProcessPool:
                    lost.extend(chunk)
                    continue
                except Exception as exc:  # the chunk's results did not come back whole
                    logger.warning(
                        "requests %s: the chunk failed: %r", [j.index for j in chunk], exc
                    )
                    results = [JobResult.failed(job.index, exc) for job in chunk]
                for result in results:
                    on_result(result)
        return sorted(lost, key=lambda j: j.index)

    def _restart(self, executor: ProcessPoolExecutor) -> ProcessPoolExecutor:
        """The running executor: ``executor`` itself, or a new one if it is broken."""
        with self._lock:
            if self._closed:
                raise RuntimeError("the plan pool is closed")
            if self._executor is executor and not _is_broken(executor):
                return executor
            if self._executor is executor:
                logger.warning("a planning worker died; restarting the pool")
                executor.shutdown(wait=False, cancel_futures=True)
                self._executor = None
                self._start()
            assert self._executor is not None
            return self._executor

    def _executor_or_raise(self) -> ProcessPoolExecutor:
        with self._lock:
            if self._closed or self._executor is None:
                raise RuntimeError("the plan pool is closed")
            return self._executor

    def close(self) -> None:
        """Stop the worker processes (waits for running jobs)."""
        with self._lock:
            self._closed = True
            executor, self._executor = self._executor, None
        if executor is not None:
            executor.shutdown(wait=True, cancel_futures=True)

    def __enter__(self) -> PlanPool:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __repr__(self) -> str:
        state = "closed" if self._closed else "running"
        return f"PlanPool(workers={self.workers}, {state})"


def _is_broken(executor: ProcessPoolExecutor) -> bool:
    """Whether a worker of ``executor`` died (it then refuses new work)."""
    try:
        executor.submit(int).result()
    except BrokenProcessPool:
        return True
    return False


@contextlib.contextmanager
def _environment(values: dict[str, str]) -> Iterator[None]:
    """``os.environ`` with ``values`` added while processes are spawned, then as before."""
    os.environ.update(values)
    try:
        yield
    finally:
        for key in values:
            os.environ.pop(key, None)


class DefaultPool:
    """The warm pool that :func:`~planner.planning.batch.plan_many` uses when given none.

    Started at the first call and kept for the next ones; a call asking for a
    different number of workers replaces it.
    """

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._pool: PlanPool | None = None

    def get(self, workers: int | None) -> PlanPool:
        """A running pool of ``workers`` processes (default: the CPU count)."""
        wanted = int(workers or os.cpu_count() or 1)
        with self._lock:
            pool = self._pool
            if pool is not None and (pool.closed or pool.workers != wanted):
                pool.close()
                pool = None
            if pool is None:
                pool = self._pool = PlanPool(wanted)
            return pool

    def close(self) -> None:
        """Stop the default pool's processes (a later call starts a new one)."""
        with self._lock:
            pool, self._pool = self._pool, None
        if pool is not None:
            pool.close()
