"""Many plans at once: warm local processes by default, a Dask cluster by one argument.

``plan_many(requests)`` plans each request in a worker process (the planners
are CPU-bound) and returns one :class:`PlanOutcome` per request, in order.
A request that fails returns its error; it never aborts the batch. The local
workers are a :class:`~planner.planning.workers.PlanPool`: started at the
first call, warmed up, and reused by the next calls (or pass your own with
``pool=``). With ``scheduler="tcp://host:8786"`` the same call submits the
requests to a Dask distributed cluster instead
(``pip install 'planar-robot[cluster]'``); its workers are warmed up first.

What crosses a process boundary is a :class:`~planner.planning.workers.PlanJob`
and a :class:`~planner.planning.workers.JobResult`, never an anonymous tuple.
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from planner.errors import PlanarRobotError
from planner.model.limits import Limits
from planner.model.pose import Pose
from planner.plan.plan import Plan
from planner.planning.dispatch import METHODS, Method
from planner.planning.workers import (
    DefaultPool,
    JobResult,
    PlanJob,
    PlanPool,
    RobotSpec,
    run_job,
    warm_up,
)
from planner.robot import Robot

__all__ = ["PlanOutcome", "PlanPool", "PlanRequest", "default_pool", "plan_many"]

logger = logging.getLogger(__name__)


@dataclass(frozen=True)
class PlanRequest:
    """One planning request.

    Attributes
    ----------
    waypoints : sequence of Pose
        Start, optional intermediate poses, goal: at least two single poses
        (a batch :class:`Pose` is taken as its poses). Stored as a tuple.
    method : {"path", "optimal"}
        The planner (see :func:`~planner.planning.dispatch.plan_waypoints`).
    limits : Limits
    name : str
        A label carried to the outcome.

    Raises
    ------
    TypeError
        A field of the wrong type, naming it (and the waypoint's index):
        ``waypoints[1] must be a Pose, got str 'x'``.
    ValueError
        Fewer than two waypoints, or an unknown method (naming the known ones).
    """

    waypoints: Sequence[Pose]
    method: Method = "path"
    limits: Limits = field(default_factory=Limits)
    name: str = ""

    def __post_init__(self) -> None:
        waypoints = self.waypoints
        if isinstance(waypoints, Pose):
            if not waypoints.is_batch:
                raise TypeError("waypoints must be a sequence of poses, got a single Pose")
            waypoints = [waypoints[i] for i in range(len(waypoints))]
        if isinstance(waypoints, str | bytes) or not isinstance(waypoints, Iterable):
            raise TypeError(
                f"waypoints must be a sequence of poses, got {type(waypoints).__name__}"
            )
        poses = tuple(waypoints)
        for i, pose in enumerate(poses):
            if not isinstance(pose, Pose):
                raise TypeError(
                    f"waypoints[{i}] must be a Pose, got {type(pose).__name__} {pose!r:.60}"
                )
            if pose.is_batch:
                raise TypeError(f"waypoints[{i}] must be a single Pose, got a batch of {len(pose)}")
        if len(poses) < 2:
            raise ValueError(f"waypoints must hold at least two poses, got {len(poses)}")
        if self.method not in METHODS:
            raise ValueError(f"method must be one of {list(METHODS)}, got {self.method!r}")
        if not isinstance(self.limits, Limits):
            raise TypeError(f"limits must be a Limits, got {type(self.limits).__name__}")
        if not isinstance(self.name, str):
            raise TypeError(f"name must be a str, got {type(self.name).__name__}")
        object.__setattr__(self, "waypoints", poses)


@dataclass(frozen=True, eq=False)
class PlanOutcome:
    """The result of one request: a plan, or why there is none.

    Attributes
    ----------
    index : int
        Position of the request in the batch.
    name : str
    plan : Plan or None
    error : str or None
        The planner's explanation (its message), when it failed.
    error_type : str or None
        The exception class name (``"InfeasiblePlanError"``, ...).
    seconds : float
        Wall time in the worker, s.
    """

    index: int
    name: str
    plan: Plan | None
    error: str | None
    error_type: str | None
    seconds: float

    @property
    def ok(self) -> bool:
        """A plan was made."""
        return self.plan is not None


default_pool = DefaultPool()
"""The pool :func:`plan_many` uses when given none (``default_pool.close()`` stops it)."""


def _job(index: int, request: PlanRequest, robot: RobotSpec) -> PlanJob:
    return PlanJob(
        index=index,
        robot=robot,
        positions=np.array([p.position for p in request.waypoints], dtype=float).reshape(-1, 3),
        rotations=np.array([p.rotation for p in request.waypoints], dtype=float).reshape(-1, 3, 3),
        method=request.method,
        limits=request.limits.to_dict(),
    )


def _progress(total: int, enabled: bool) -> Any:
    if not enabled:
        return None
    from tqdm import tqdm

    return tqdm(total=total, desc="planning", unit="plan")


def plan_many(
    requests: Iterable[PlanRequest],
    robot: Robot | None = None,
    *,
    workers: int | None = None,
    pool: PlanPool | None = None,
    scheduler: str | None = None,
    progress: bool = True,
    on_result: Callable[[PlanOutcome], None] | None = None,
) -> list[PlanOutcome]:
    """Plan every request in parallel; one outcome per request, in order.

    Parameters
    ----------
    requests : iterable of PlanRequest
    robot : Robot, optional
        The paper's robot by default.
    workers : int, optional
        Processes of the default pool (default: the CPU count). Ignored with
        ``pool`` or ``scheduler``.
    pool : PlanPool, optional
        Warm processes to plan in; by default :data:`default_pool`, started at
        the first call and reused by the next.
    scheduler : str, optional
        Address of a Dask distributed scheduler; the batch then runs there.
    progress : bool
        Show a progress bar (tqdm) on stderr.
    on_result : callable, optional
        Called with each outcome as it completes (in completion order; the
        local workers take requests in chunks, see
        :func:`~planner.planning.workers.chunk_sizes`, and a chunk's outcomes
        come together, in request order).

    Returns
    -------
    list of PlanOutcome
        Exactly one per request, in order. Failures carry their error; none is
        lost and none aborts the batch: a request that cannot even be sent (not
        a :class:`PlanRequest`, or one altered after its checks) fails alone,
        with its exception's type and message.

    Examples
    --------
    >>> from planner import PlanRequest, Pose, plan_many  # doctest: +SKIP
    >>> outcomes = plan_many([PlanRequest([a, b]), PlanRequest([b, c])])  # doctest: +SKIP
    >>> [o.plan.duration for o in outcomes if o.ok]  # doctest: +SKIP
    """
    robot = Robot.paper() if robot is None else robot
    items = list(requests)
    spec = RobotSpec.of(robot)
    outcomes: list[PlanOutcome | None] = [None] * len(items)
    bar = _progress(len(items), progress)

    def name_of(index: int) -> str:
        name = getattr(items[index], "name", "")
        return name if isinstance(name, str) else ""

    def collect(result: JobResult) -> None:
        plan = None
        if result.record is not None:
            try:
                plan = Plan.from_record(result.record)
            except (PlanarRobotError, ValueError) as exc:  # its outcome, not the batch's
                result = JobResult.failed(result.index, exc, result.seconds)
        outcome = PlanOutcome(
            result.index,
            name_of(result.index),
            plan,
            result.error,
            result.error_type,
            result.seconds,
        )
        outcomes[result.index] = outcome
        if bar is not None:
            bar.update(1)
        if on_result is not None:
            on_result(outcome)

    try:
        jobs = []
        for i, request in enumerate(items):
            try:
                if not isinstance(request, PlanRequest):
                    raise TypeError(
                        f"request {i} must be a PlanRequest, got {type(request).__name__}"
                    )
                jobs.append(_job(i, request, spec))
            except (TypeError, ValueError, AttributeError) as exc:  # never the others' loss
                collect(JobResult.failed(i, exc))
        if jobs and scheduler is not None:
            _run_dask(scheduler, jobs, collect)
        elif jobs:
            (pool or default_pool.get(workers)).run(jobs, collect)
    finally:
        if bar is not None:
            bar.close()
    for i, o in enumerate(outcomes):  # one outcome per request, whatever happened
        if o is None:
            outcomes[i] = PlanOutcome(
                i, name_of(i), None, "no result came back for this request", "LostResult", 0.0
            )
    return [o for o in outcomes if o is not None]


def _run_dask(
    scheduler: str, jobs: Sequence[PlanJob], collect: Callable[[JobResult], None]
) -> None:
    try:
        from dask.distributed import Client, as_completed
    except ImportError as exc:  # pragma: no cover - depends on the installation
        raise PlanarRobotError(
            "scheduler given but dask.distributed is not installed "
            "(pip install 'planar-robot[cluster]')"
        ) from exc
    with Client(scheduler) as client:
        client.run(warm_up)  # imports and kernels on every worker before the first job
        futures = [client.submit(run_job, job, pure=False) for job in jobs]
        job_of = {f.key: job for f, job in zip(futures, jobs, strict=True)}
        for future in as_completed(futures):
            job = job_of[future.key]
            try:
                result = future.result()
            except Exception as exc:  # a worker crash is that request's outcome
                logger.warning("request %d: dask worker failed: %s", job.index, exc)
                result = JobResult.failed(job.index, exc)
            collect(result)
