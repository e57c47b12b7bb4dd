"""Planning in a pool of worker processes, with a bounded queue, a time budget and cancellation.

Planning is CPU-bound (tens of milliseconds to seconds), so it runs in worker
processes, never in the server's event loop or thread pool. Each worker
process is driven by one thread of the server (a *slot*) over a pipe: the slot
takes a job from the queue, sends it, and waits for the answer, the time
budget, a cancellation, or the process dying. A worker that overruns its
budget or whose plan is cancelled is killed (``SIGKILL``) and replaced, which
is the only way to stop a native solver midway.

The job is a function ``planner(request: dict) -> Plan`` named by an import
path (``"api.planning.jobs:run_plan"``), so that it reaches a spawned process by name;
if its module has a ``warmup()`` function, each new worker calls it before
taking work (JIT compilation, imports), so the first plan is as fast as the
others.
"""

from __future__ import annotations

import contextlib
import gc
import importlib
import logging
import multiprocessing
import os
import signal
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from multiprocessing.connection import Connection, wait
from typing import Any, Protocol

from api.errors import problem_from_error, problem_type
from planner.errors import PlanarRobotError
from planner.model.jsonable import jsonable

__all__ = ["JobOutcome", "PlanningPool", "PoolHooks", "QueueFullError", "resolve"]

logger = logging.getLogger(__name__)

POLL_S = 0.05
"""How often a slot looks at cancellations and deadlines while a plan runs, s."""
WANTED_CHECK_S = 1.0
"""How often a slot asks whether its running plan still exists, s."""
START_TIMEOUT_S = 300.0
"""Longest a new worker may take to import and warm up, s."""
IDLE_CHECK_S = 0.5
"""How often an idle slot checks that its worker process still runs, s."""
WORKER_NICENESS = 10
"""Niceness added to planning processes (lower CPU priority than the service)."""


class QueueFullError(Exception):
    """Every worker is busy and the queue is full."""


@dataclass(frozen=True)
class JobOutcome:
    """What became of a job.

    Attributes
    ----------
    blob : bytes or None
        The plan (``Plan.to_bytes``) when planning succeeded.
    summary : dict
        ``duration`` (s), ``samples``, ``certificate`` (dict or None),
        ``plan_method`` (``Plan.method``) and ``optimal_failure`` (str or None:
        why method "optimal" fell back to the path plan) on success.
    error : dict or None
        A problem object (type, title, detail, extensions) on failure.
    planning_time : float or None
        Wall time in the worker, s.
    """

    blob: bytes | None
    summary: dict[str, Any]
    error: dict[str, Any] | None
    planning_time: float | None

    @property
    def ok(self) -> bool:
        """Whether a plan was made."""
        return self.blob is not None


class PoolHooks(Protocol):
    """What the pool tells its owner (called on the slot threads)."""

    def started(self, plan_id: str) -> bool:
        """A worker takes the plan; return False to skip it (deleted meanwhile)."""

    def finished(self, plan_id: str, outcome: JobOutcome) -> None:
        """The plan is done or failed."""

    def wanted(self, plan_id: str) -> bool:
        """Whether the running plan still exists (False: its work is stopped)."""


def resolve(path: str) -> Callable[[dict[str, Any]], Any]:
    """The function named ``"package.module:function"``."""
    module, _, name = path.partition(":")
    if not module or not name:
        raise ValueError(f"planner must be given as module:function, got {path!r}")
    return getattr(importlib.import_module(module), name)


def _worker_main(conn: Connection, planner_path: str) -> None:
    """Body of a worker process: plan each request received on ``conn``."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    # Planning is batch work: it yields the CPU to the HTTP event loop (health
    # checks, plan reads) and to motion streaming in the service process.
    with contextlib.suppress(OSError):
        os.nice(WORKER_NICENESS)
    planner = resolve(planner_path)
    warmup = getattr(importlib.import_module(planner.__module__), "warmup", None)
    if callable(warmup):
        warmup()
    # What the imports and the warm-up made lives as long as the worker; a full
    # collection of it (numba, casadi, the planner) takes about 80 ms, and came
    # in the middle of plans that take 20. Frozen, collections leave it out.
    gc.collect()
    gc.freeze()
    conn.send(("ready",))
    while True:
        try:
            request = conn.recv()
        except (EOFError, OSError):
            return
        if request is None:
            return
        started = time.perf_counter()
        try:
            plan = planner(request)
            answer: tuple[Any, ...] = (
                "ok",
                plan.to_bytes(),
                {
                    "duration": float(plan.duration),
                    "samples": len(plan.times),
                    "plan_method": plan.method,
                    "optimal_failure": None
                    if plan.stats.get("optimal_failure") is None
                    else str(plan.stats["optimal_failure"]),
                    "certificate": None
                    if plan.certificate is None
                    else jsonable(plan.certificate.to_dict()),
                },
                time.perf_counter() - started,
            )
        except PlanarRobotError as exc:
            error = jsonable(problem_from_error(exc, pointer_base="/waypoints"))
            answer = ("error", error, time.perf_counter() - started)
        except Exception as exc:  # a bug in the planner: report it, keep the worker
            logger.exception("planner raised")
            error = {
                "type": problem_type("planner-error"),
                "title": "The planner failed unexpectedly",
                "detail": f"{type(exc).__name__}: {' '.join(str(exc).split())}",
            }
            answer = ("error", error, time.perf_counter() - started)
        try:
            conn.send(answer)
        except (BrokenPipeError, OSError):
            return


@dataclass
class _Job:
    plan_id: str
    request: dict[str, Any]
    budget_s: float
    cancelled: threading.Event = field(default_factory=threading.Event)
    running: bool = False


class _Slot:
    """One worker process and the thread that drives it."""

    def __init__(self, pool: PlanningPool, index: int) -> None:
        self.pool = pool
        self.index = index
        self.process: multiprocessing.process.BaseProcess | None = None
        self.conn: Connection | None = None
        self.ready = threading.Event()
        self.thread = threading.Thread(
            target=self._loop, name=f"planning-slot-{index}", daemon=True
        )

    # process management ----------------------------------------------------

    def _spawn(self) -> None:
        ctx = self.pool.context
        parent, child = ctx.Pipe()
        proc = ctx.Process(
            target=_worker_main,
            args=(child, self.pool.planner_path),
            name=f"planar-robot-planner-{self.index}",
            daemon=True,
        )
        proc.start()
        child.close()
        if not parent.poll(START_TIMEOUT_S):
            proc.kill()
            raise RuntimeError("planning worker did not start")
        try:
            if parent.recv() != ("ready",):
                raise RuntimeError("planning worker sent an unexpected greeting")
        except EOFError:
            raise RuntimeError(f"planning worker died at start (exit {proc.exitcode})") from None
        self.process, self.conn = proc, parent
        self.ready.set()
        logger.debug("planning worker %d started (pid %s)", self.index, proc.pid)

    def alive(self) -> bool:
        """Whether the worker process has started and still runs."""
        proc = self.process
        return proc is not None and self.ready.is_set() and proc.is_alive()

    def _replace_if_dead(self, when: str) -> bool:
        """Clear a worker that died (it is started again); whether it had died."""
        proc = self.process
        if proc is None or proc.is_alive():
            return False
        logger.warning(
            "planning worker %d (pid %s) died %s (exit code %s); starting a new one",
            self.index,
            proc.pid,
            when,
            proc.exitcode,
        )
        self.kill()
        return True

    def kill(self) -> None:
        """Stop the worker process at once."""
        self.ready.clear()
        proc, conn = self.process, self.conn
        self.process = self.conn = None
        if proc is not None and proc.is_alive():
            proc.kill()
        if proc is not None:
            proc.join(5)
        if conn is not None:
            conn.close()

    # the loop ----------------------------------------------------------------

    def _loop(self) -> None:
        pool = self.pool
        while not pool.stopping.is_set():
            if self.process is None:
                try:
                    self._spawn()
                except Exception:
                    logger.exception("planning worker %d could not start; retrying", self.index)
                    if pool.stopping.wait(2.0):
                        return
                    continue
            job = pool.take(pool.idle_check_s)
            if job is None:
                if pool.stopping.is_set():
                    return
                self._replace_if_dead("while idle")
                continue
            if self._replace_if_dead("before a plan"):
                pool.requeue(job)  # the plan waits for the new worker; it does not fail
                continue
            try:
                if job.cancelled.is_set() or not pool.hooks.started(job.plan_id):
                    continue
                job.running = True
                outcome = self._run(job)
                if outcome is not None:
                    pool.hooks.finished(job.plan_id, outcome)
            except Exception:
                logger.exception("planning slot %d failed on plan %s", self.index, job.plan_id)
            finally:
                pool.done(job)

    def _run(self, job: _Job) -> JobOutcome | None:
        assert self.conn is not None and self.process is not None
        conn, proc = self.conn, self.process
        started = time.monotonic()
        deadline = started + job.budget_s
        next_check = started + WANTED_CHECK_S
        try:
            conn.send(job.request)
        except (BrokenPipeError, OSError):
            self.kill()
            return _failure("worker-crashed", "The planning worker died", "before planning")
        while True:
            ready = wait([conn, proc.sentinel], timeout=POLL_S)
            if conn in ready:
                try:
                    answer = conn.recv()
                except (EOFError, OSError):
                    answer = None
                if answer is not None:
                    return _outcome(answer)
            if ready:  # the process ended, with or without a partial answer
                code = proc.exitcode
                self.kill()
                return _failure(
                    "worker-crashed",
                    "The planning worker died",
                    f"the worker process ended (exit code {code}) while planning",
                    time.monotonic() - started,
                )
            now = time.monotonic()
            if job.cancelled.is_set() or self.pool.stopping.is_set():
                self.kill()
                return None
            if now > deadline:
                self.kill()
                return _failure(
                    "time-budget-exceeded",
                    "Planning took longer than its time budget",
                    _budget_detail(job),
                    now - started,
                )
            if now > next_check:
                next_check = now + WANTED_CHECK_S
                if not self.pool.hooks.wanted(job.plan_id):
                    self.kill()
                    return None


def _budget_detail(job: _Job) -> str:
    """Why planning stopped: the budget and where it came from (asked, or the server's cap)."""
    detail = f"planning was stopped after its time budget of {job.budget_s:g} s"
    asked = job.request.get("time_budget_s")
    if asked is None:
        return (
            detail + " (the server's cap, PLANAR_PLAN_TIME_BUDGET_S; time_budget_s asks for less)"
        )
    if float(asked) > job.budget_s:  # a plan taken over by an instance with a lower cap
        return detail + (
            f" (time_budget_s asked {float(asked):g} s; this server's cap, "
            "PLANAR_PLAN_TIME_BUDGET_S, is lower)"
        )
    return detail + " (its time_budget_s)"


def _outcome(answer: tuple[Any, ...]) -> JobOutcome:
    if answer[0] == "ok":
        _, blob, summary, elapsed = answer
        return JobOutcome(blob=blob, summary=summary, error=None, planning_time=elapsed)
    _, error, elapsed = answer
    return JobOutcome(blob=None, summary={}, error=error, planning_time=elapsed)


def _failure(slug: str, title: str, detail: str, elapsed: float | None = None) -> JobOutcome:
    error = {"type": problem_type(slug), "title": title, "detail": detail}
    return JobOutcome(blob=None, summary={}, error=error, planning_time=elapsed)


class PlanningPool:
    """Worker processes that plan, fed by a bounded queue.

    Parameters
    ----------
    planner_path : str
        ``"module:function"`` of the job, ``function(request: dict) -> Plan``.
    processes : int
        Worker processes (and slot threads).
    queue_size : int
        Plans that may wait while every worker is busy; a submission beyond
        ``processes + queue_size`` outstanding plans raises :class:`QueueFullError`.
    hooks : PoolHooks
        Told when a plan starts and finishes.
    start_method : str
        ``"spawn"`` (default), ``"forkserver"`` or ``"fork"``.
    """

    def __init__(
        self,
        planner_path: str,
        processes: int,
        queue_size: int,
        hooks: PoolHooks,
        start_method: str = "spawn",
    ) -> None:
        self.planner_path = planner_path
        self.processes = processes
        self.queue_size = queue_size
        self.hooks = hooks
        self.context = multiprocessing.get_context(start_method)
        self.stopping = threading.Event()
        self.idle_check_s = IDLE_CHECK_S
        self._cond = threading.Condition()
        self._waiting: list[_Job] = []
        self._jobs: dict[str, _Job] = {}
        self._reserved = 0
        self._slots = [_Slot(self, i) for i in range(processes)]

    # lifecycle ---------------------------------------------------------------

    def start(self) -> None:
        """Start the slot threads (each starts its worker process in the background)."""
        for slot in self._slots:
            slot.thread.start()

    def wait_ready(self, timeout: float) -> bool:
        """Wait until every worker has started; whether they all did in time."""
        end = time.monotonic() + timeout
        return all(s.ready.wait(max(0.0, end - time.monotonic())) for s in self._slots)

    def stop(self) -> None:
        """Stop taking work, kill the workers, and wait for the slot threads."""
        self.stopping.set()
        with self._cond:
            self._cond.notify_all()
        for slot in self._slots:
            slot.thread.join(5)
            slot.kill()

    # state -------------------------------------------------------------------

    @property
    def ready_workers(self) -> int:
        """Workers started and alive, idle or planning (one that died is not counted)."""
        return sum(s.alive() for s in self._slots)

    @property
    def capacity(self) -> int:
        """Most plans outstanding (running or waiting) at once."""
        return self.processes + self.queue_size

    def counts(self) -> tuple[int, int]:
        """Plans waiting and plans running."""
        with self._cond:
            running = sum(j.running for j in self._jobs.values())
            return len(self._jobs) - running, running

    def outstanding(self) -> list[str]:
        """Ids of the plans waiting or running here."""
        with self._cond:
            return list(self._jobs)

    def free(self) -> int:
        """How many more plans would be accepted now."""
        with self._cond:
            return self.capacity - len(self._jobs) - self._reserved

    # submission --------------------------------------------------------------

    def reserve(self) -> _Reservation:
        """A place in the queue, to fill with :meth:`_Reservation.submit` (or release).

        Raises
        ------
        QueueFullError
            When ``processes + queue_size`` plans are outstanding already.
        """
        with self._cond:
            if self.stopping.is_set() or len(self._jobs) + self._reserved >= self.capacity:
                raise QueueFullError(f"{self.capacity} plans are queued or running")
            self._reserved += 1
        return _Reservation(self)

    def _submit(self, plan_id: str, request: dict[str, Any], budget_s: float) -> None:
        with self._cond:
            self._reserved -= 1
            job = _Job(plan_id, request, budget_s)
            self._jobs[plan_id] = job
            self._waiting.append(job)
            self._cond.notify()

    def _release(self) -> None:
        with self._cond:
            self._reserved -= 1

    def cancel(self, plan_id: str) -> bool:
        """Stop a waiting or running plan; whether it was here."""
        with self._cond:
            job = self._jobs.get(plan_id)
            if job is None:
                return False
            job.cancelled.set()
            if job in self._waiting:
                self._waiting.remove(job)
                del self._jobs[plan_id]
            return True

    # used by the slots -------------------------------------------------------

    def take(self, timeout: float) -> _Job | None:
        """The next waiting job; None when stopping or after ``timeout`` s without one."""
        end = time.monotonic() + timeout
        with self._cond:
            while not self._waiting:
                left = end - time.monotonic()
                if self.stopping.is_set() or left <= 0:
                    return None
                self._cond.wait(min(0.5, left))
            if self.stopping.is_set():
                return None
            return self._waiting.pop(0)

    def requeue(self, job: _Job) -> None:
        """Put a job taken but not started back at the head of the queue."""
        with self._cond:
            if self._jobs.get(job.plan_id) is not job:
                return
            if job.cancelled.is_set():
                del self._jobs[job.plan_id]
            else:
                self._waiting.insert(0, job)
                self._cond.notify()

    def done(self, job: _Job) -> None:
        """A slot is through with ``job``."""
        with self._cond:
            if self._jobs.get(job.plan_id) is job:
                del self._jobs[job.plan_id]


class _Reservation:
    """A place in the queue, held between the capacity check and the database insert."""

    def __init__(self, pool: PlanningPool) -> None:
        self._pool = pool
        self._open = True

    def submit(self, plan_id: str, request: dict[str, Any], budget_s: float) -> None:
        """Queue the plan in the reserved place."""
        if self._open:
            self._open = False
            self._pool._submit(plan_id, request, budget_s)

    def release(self) -> None:
        """Give the place back unused."""
        if self._open:
            self._open = False
            self._pool._release()

    def __enter__(self) -> _Reservation:
        return self

    def __exit__(self, *exc: object) -> None:
        self.release()
