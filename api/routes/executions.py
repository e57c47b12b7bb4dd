"""Executions: run a stored plan on the controller, follow it, stop it."""

from __future__ import annotations

from dataclasses import asdict
from datetime import UTC, datetime
from typing import Annotated

import numpy as np
from fastapi import APIRouter, Depends, Path, Query, Response

from api.deps import (
    ExecuteAccess,
    ExecutionServiceDep,
    ExecutionStoreDep,
    ReadAccess,
    StopAccess,
    single_valued_query,
)
from api.errors import ProblemError, not_found, plan_not_done, with_next_steps
from api.executions import PayloadMismatchError, PlanNotExecutableError
from api.routes import AUTH, problems
from api.schemas import (
    ExecutionCreate,
    ExecutionLinks,
    ExecutionList,
    ExecutionResource,
    IntervalModel,
    SetpointsModel,
    TimingModel,
    TrackingResponse,
)
from api.store import ExecutionRow, SetpointSeries
from hw_adapter import (
    ExecutionRefusedError,
    ExecutionState,
    ExecutionStatus,
    UnknownExecutionError,
)
from planner.model.jsonable import finite_or_none, jsonable

__all__ = ["router"]

router = APIRouter(
    prefix="/v1/executions", tags=["executions"], dependencies=[Depends(single_valued_query)]
)

ExecutionId = Annotated[str, Path(description="Execution id.", max_length=64)]


def _aware(t: datetime | None) -> datetime | None:
    return None if t is None else t.replace(tzinfo=UTC)


def resource(row: ExecutionRow, live: ExecutionStatus | None = None) -> ExecutionResource:
    """The API form of an execution: the stored row, refreshed by the live status."""
    eid = row.id
    links = ExecutionLinks(
        self=f"/v1/executions/{eid}",
        tracking=f"/v1/executions/{eid}/tracking",
        stop=f"/v1/executions/{eid}/stop",
        plan=None if row.plan_id is None else f"/v1/plans/{row.plan_id}",
    )
    summary = row.summary or {}
    timing = summary.get("timing")
    if live is not None:
        state = live.state.value
        reason = live.reason.value if live.reason else row.reason
        detail = live.detail or row.detail
        progress: float | None = live.progress
        plan_time: float | None = live.plan_time
        tracking: float | None = live.tracking_error
        worst: float | None = live.max_tracking_error
        if live.state is ExecutionState.PENDING:  # nothing measured yet: not a 0.0 error
            tracking = worst = None
        underruns: int | None = live.underruns
        min_lookahead: float | None = live.min_lookahead
        timing = live.timing.to_dict()
    else:
        state, reason, detail = row.state, row.reason, row.detail
        plan_time = row.plan_time
        progress = None
        if state == "completed":
            progress = 1.0
        elif plan_time is not None and row.duration:
            progress = min(1.0, plan_time / row.duration)
        tracking = None
        worst = row.max_tracking_error
        underruns = summary.get("underruns")
        min_lookahead = summary.get("min_lookahead")
    return ExecutionResource(
        id=eid,
        plan_id=row.plan_id,
        state=state,  # type: ignore[arg-type]
        reason=reason,
        detail=detail,
        created_at=_aware(row.created_at),  # type: ignore[arg-type]
        finished_at=_aware(row.finished_at),
        approach=bool(row.info.get("approach", False)),
        payload=row.info.get("payload"),
        payload_from=row.info.get("payload_from"),
        progress=finite_or_none(progress),
        plan_time=finite_or_none(plan_time),
        duration=finite_or_none(row.duration),
        tracking_error=finite_or_none(tracking),
        max_tracking_error=finite_or_none(worst),
        underruns=underruns,
        min_lookahead=finite_or_none(min_lookahead),
        timing=None if not timing else TimingModel(**jsonable(timing)),
        links=links,
    )


def _not_found(execution_id: str) -> ProblemError:
    return not_found("execution", execution_id)


def _get(store: ExecutionStoreDep, service: ExecutionServiceDep, eid: str) -> ExecutionResource:
    live = service.live(eid)  # first: an execution that just ended is recorded by then
    row = store.get(eid)
    if row is None:
        raise _not_found(eid)
    out = resource(row, live)
    silence = service.silence() if live is None and row.finished_at is None else None
    if silence is not None:  # the adapter stopped answering: the row says what it last recorded
        out.detail = (
            f"unknown since the adapter stopped answering {silence:.1f} s ago: {out.state} is "
            "its last record; an execution the adapter did not finish is recorded aborted "
            "(adapter_crash) when the next adapter starts (GET /v1/controller)"
        )
    return out


@router.post(
    "",
    status_code=202,
    operation_id="create_execution",
    summary="Run a stored plan on the controller.",
    responses={
        **problems(*AUTH, 404, 409, 413, 503),
        202: {"description": "Started; Location names the execution.", "model": ExecutionResource},
    },
)
def create_execution(
    body: ExecutionCreate,
    response: Response,
    _: ExecuteAccess,
    service: ExecutionServiceDep,
    store: ExecutionStoreDep,
) -> ExecutionResource:
    """Check the plan and start streaming it to the controllers; 202 with the execution.

    Before any motion the plan is validated against the robot's default
    limits, every set-point checked (finite, on the table, within the limits)
    and the measured motor positions compared with the first set-point (with
    ``approach``, a certified plan gets there first). A refusal is a 422 whose
    ``refusals`` say why (``check``, ``detail``, ``time``, ``motor_axis``,
    ``value``, ``limit``); another execution running is a 409. An unknown plan
    is a 404; a plan that is not done a 409 ``plan-not-done`` with
    ``status_of_plan``. The plan must
    have been made for the payload the execution states (``payload``; the
    cell's configured one, ``GET /v1/robot``'s ``params.payload``, when
    omitted): another one is a 409 ``payload-mismatch`` naming both
    (``planned_payload``, ``expected_payload``, ``expected_from``) and every
    differing field (``differences``), before the controllers are asked
    anything. Poll
    ``GET /v1/executions/{execution_id}`` until ``state`` is ``completed``,
    ``stopped`` or ``aborted``.
    """
    if body.payload is not None:
        expected, source = body.payload.to_payload(), "request"  # PayloadError: a 422
    else:
        expected, source = service.robot.payload, "cell"
    try:
        eid = service.start(body.plan_id, body.approach, expected, source)
    except PayloadMismatchError as exc:
        raise ProblemError(
            409,
            "payload-mismatch",
            str(exc),
            planned_payload=None if exc.planned is None else exc.planned.to_dict(),
            expected_payload=None if exc.expected is None else exc.expected.to_dict(),
            expected_from=exc.expected_from,
            differences=list(exc.differences),
        ) from None
    except PlanNotExecutableError as exc:
        if exc.status is None:
            raise not_found("plan", body.plan_id) from None
        raise plan_not_done(
            body.plan_id, exc.status, exc.error, "a trajectory to execute"
        ) from None
    except ExecutionRefusedError as exc:
        if any(r.check == "busy" for r in exc.refusals):
            running = service.running
            refusals, _ = with_next_steps([jsonable(asdict(r)) for r in exc.refusals], running)
            raise ProblemError(
                409, "execution-running", str(exc), refusals=refusals, running=running
            ) from None
        raise  # 422 execution-refused (api.errors)
    response.headers["Location"] = f"/v1/executions/{eid}"
    return _get(store, service, eid)


@router.get(
    "",
    operation_id="list_executions",
    summary="Executions, newest first.",
    responses=problems(*AUTH),
)
def list_executions(
    _: ReadAccess,
    store: ExecutionStoreDep,
    service: ExecutionServiceDep,
    plan_id: Annotated[
        str | None, Query(max_length=64, description="Only executions of this plan.")
    ] = None,
    limit: Annotated[int, Query(ge=1, le=200, description="Page size.")] = 50,
    offset: Annotated[int, Query(ge=0, le=1_000_000_000, description="To skip.")] = 0,
) -> ExecutionList:
    """A page of executions (of one plan), newest first."""
    rows, total = store.list(plan_id=plan_id, limit=limit, offset=offset)
    items = []
    for r in rows:
        live = service.live(r.id)
        if live is not None and live.finished and r.finished_at is None:
            r = store.get(r.id) or r  # its end was being recorded
        items.append(resource(r, live))
    return ExecutionList(items=items, total=total, limit=limit, offset=offset)


@router.get(
    "/{execution_id}",
    operation_id="get_execution",
    summary="An execution's state, progress and tracking error.",
    responses=problems(*AUTH, 404),
)
def get_execution(
    execution_id: ExecutionId,
    _: ReadAccess,
    store: ExecutionStoreDep,
    service: ExecutionServiceDep,
) -> ExecutionResource:
    """State, progress and tracking error of an execution.

    ``state``: ``pending``, ``approaching``, ``running``, ``stopping``, then
    ``completed``, ``stopped`` or ``aborted`` with the ``reason``.

    Executions are kept in the store: one the server was running when it
    stopped is ``aborted`` with reason ``adapter_crash`` after the restart.
    """
    return _get(store, service, execution_id)


def _phases(sp: SetpointSeries) -> tuple[float | None, IntervalModel | None]:
    """When plan time 0 was due, and the approach move before it (from the set-points sent)."""
    plan = np.flatnonzero(np.isfinite(sp.plan_t))
    if not len(plan):
        start = None
        head = len(sp.t)
    else:
        start = float(sp.t[plan[0]] - sp.plan_t[plan[0]])
        head = int(plan[0])
    approach = None
    if head > 0:  # set-points without a plan time before the plan's: the approach
        # It ends when plan time 0 is due (the first plan sample kept may come later:
        # the series are decimated), or with its last set-point when no plan one came.
        end = start if start is not None else float(sp.t[-1])
        approach = IntervalModel(start=float(sp.t[0]), end=max(float(sp.t[0]), end))
    return start, approach


@router.get(
    "/{execution_id}/tracking",
    operation_id="get_execution_tracking",
    summary="Set-points, measured positions and tracking error against time.",
    responses=problems(*AUTH, 404),
)
def get_execution_tracking(
    execution_id: ExecutionId,
    _: ReadAccess,
    store: ExecutionStoreDep,
) -> TrackingResponse:
    """What was sent and what was measured, decimated (``execution_sample_rate_hz``).

    Set-points (``setpoints``: due time, plan time, motor centres) and feedback
    (``t``, ``measured`` motor centres, ``tracking_error``), all on one clock:
    s since the execution started. ``plan_start`` maps it to plan time
    (``t - plan_start``); ``approach`` is the interval of the approach move, if
    one ran. While the execution runs, the series grow as the adapter records them.
    """
    row = store.get(execution_id)
    if row is None:
        raise _not_found(execution_id)
    fb = store.tracking(execution_id)
    sp = store.setpoints(execution_id)
    plan_start, approach = _phases(sp)
    return TrackingResponse(
        execution_id=execution_id,
        state=row.state,  # type: ignore[arg-type]
        t=[round(float(x), 6) for x in fb.t],
        tracking_error=[float(x) for x in fb.tracking_error],
        measured=np.round(fb.positions, 7).tolist(),
        setpoints=SetpointsModel(
            t=[round(float(x), 6) for x in sp.t],
            plan_time=[finite_or_none(round(float(x), 6)) for x in sp.plan_t],
            positions=np.round(sp.positions, 7).tolist(),
        ),
        plan_start=None if plan_start is None else round(plan_start, 6),
        approach=approach,
        max_tracking_error=finite_or_none(row.max_tracking_error),
    )


@router.post(
    "/{execution_id}/stop",
    status_code=202,
    operation_id="stop_execution",
    summary="Stop an execution under control.",
    responses={
        **problems(400, 401, 422, 404, 409),
        202: {"description": "Stopping (or already stopped).", "model": ExecutionResource},
    },
)
def stop_execution(
    execution_id: ExecutionId,
    _: StopAccess,
    store: ExecutionStoreDep,
    service: ExecutionServiceDep,
) -> ExecutionResource:
    """Ask for a controlled stop (a ruckig stopping profile, then disable); 202.

    The execution goes ``stopping`` then ``stopped``; the answer shows it once
    its loop has taken the stop (``stopping``, or already ended; at most
    1 s, then as it is). One that has already ended (completed, stopped,
    aborted) is a 409 ``execution-not-running``. Any valid token may stop,
    whatever its scopes: whoever can see the robot can stop it.
    """
    row = store.get(execution_id)
    if row is None:
        raise _not_found(execution_id)
    if row.finished_at is not None:
        ended = f"{row.state}" + (f" ({row.reason.replace('_', ' ')})" if row.reason else "")
        raise ProblemError(
            409,
            "execution-not-running",
            f"execution {execution_id} is not running: it has ended, {ended}",
            state=row.state,
            reason=row.reason,
        )
    try:
        service.stop(execution_id)
    except UnknownExecutionError:
        # Not this adapter's: it ended under an earlier adapter (nothing moves),
        # or an adapter of another configuration on this store runs it.
        if row.finished_at is None:
            raise ProblemError(
                409,
                "execution-elsewhere",
                f"execution {execution_id} is not run by this service's adapter; "
                "POST /v1/controller/estop on the service that runs it",
            ) from None
    # The answer shows the stop taken (stopping), not the state before it: the loop
    # takes it in its next cycle; the wait is for the adapter's telemetry. One not
    # taken within the bound is answered as it is (the stop stays asked).
    service.wait_stop_taken(execution_id, STOP_TAKEN_S)
    return _get(store, service, execution_id)


STOP_TAKEN_S = 1.0
"""Longest the stop's answer waits for the execution's loop to take the stop, s."""
