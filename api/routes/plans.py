"""Plans: create (queued for the workers), list, get, trajectory, delete, validate."""

from __future__ import annotations

import json
import math
from datetime import UTC, datetime
from typing import Annotated, Any

import numpy as np
from fastapi import APIRouter, Body, Depends, Header, Path, Query, Request, Response
from fastapi.responses import StreamingResponse
from starlette.concurrency import run_in_threadpool

from api.deps import (
    PlanAccess,
    PlanCacheDep,
    ReachDep,
    ReadAccess,
    RobotDep,
    ServiceDep,
    ServicesDep,
    SettingsDep,
    StoreDep,
    single_valued_query,
)
from api.encoding import trajectory
from api.encoding.negotiation import choose
from api.errors import ProblemError, not_found, plan_not_done, plan_problem
from api.planning.service import IdempotencyConflictError, QueueFullError
from api.planning.states import TRANSITIONS, PlanStatus
from api.poses import check_path, to_poses
from api.routes import AUTH, problems
from api.schemas import (
    PLAN_ID_MAX_LENGTH,
    CertificateModel,
    LimitsModel,
    Links,
    PlanCreate,
    PlanList,
    PlanRequest,
    PlanResource,
    Problem,
    RejectionModel,
    Trajectory,
    ValidateRequest,
    ValidateResponse,
    ValidateStoredRequest,
)
from api.store import PlanRow
from planner.errors import PlanarRobotError, PlanRejectedError, UnreachablePoseError
from planner.model.jsonable import jsonable
from planner.model.limits import Limits
from planner.plan.plan import Plan
from planner.plan.validate import validate
from planner.planning.dispatch import Method
from planner.robot import Robot

__all__ = ["router"]

router = APIRouter(prefix="/v1/plans", tags=["plans"], dependencies=[Depends(single_valued_query)])

PlanId = Annotated[str, Path(description="Plan id.", max_length=PLAN_ID_MAX_LENGTH)]
TRAJECTORY_TYPES = ["application/json", "text/csv", "application/x-npy", "application/octet-stream"]


def _aware(t: datetime | None) -> datetime | None:
    return None if t is None else t.replace(tzinfo=UTC)


def resource(row: PlanRow) -> PlanResource:
    """The API form of a stored plan."""
    return PlanResource(
        id=row.id,
        name=row.name,
        method=row.method,
        plan_method=row.plan_method,
        optimal_failure=row.optimal_failure,
        status=row.status,
        created_at=_aware(row.created_at),  # type: ignore[arg-type]
        updated_at=_aware(row.updated_at),  # type: ignore[arg-type]
        started_at=_aware(row.started_at),
        finished_at=_aware(row.finished_at),
        waypoints=row.waypoint_count,
        limits=LimitsModel(**row.limits),
        payload=row.payload,
        duration=row.duration,
        samples=row.samples,
        planning_time=row.planning_time,
        certificate=None if row.certificate is None else CertificateModel(**row.certificate),
        error=None if row.error is None else Problem(**plan_problem(row.error, row.id)),
        links=Links(
            self=f"/v1/plans/{row.id}",
            trajectory=f"/v1/plans/{row.id}/trajectory",
            request=f"/v1/plans/{row.id}/request",
        ),
    )


def _not_found(plan_id: str) -> ProblemError:
    return not_found("plan", plan_id)


@router.post(
    "",
    status_code=202,
    operation_id="create_plan",
    summary="Queue a plan through poses.",
    responses={
        **problems(*AUTH, 409, 413, 429),
        202: {"description": "Queued; Location names the plan.", "model": PlanResource},
    },
)
def create_plan(
    body: PlanCreate,
    response: Response,
    _: PlanAccess,
    service: ServiceDep,
    settings: SettingsDep,
    robot: RobotDep,
    reach: ReachDep,
    idempotency_key: Annotated[
        str | None,
        Header(
            min_length=1,
            max_length=200,
            description="Send the same key with a retry to get the same plan back.",
        ),
    ] = None,
) -> PlanResource:
    """Queue a plan from the first waypoint (start) to the last (goal); 202 with the plan.

    The waypoints are checked against the work volume at once (422 naming the
    pose, link and constraint); the planning itself runs in a worker process:
    poll ``GET /v1/plans/{plan_id}`` until ``status`` is ``done`` or ``failed``
    (then ``error`` holds the planner's explanation). A full queue is a 429
    with ``Retry-After``.
    """
    if len(body.waypoints) > settings.max_waypoints:
        raise ProblemError(
            422,
            "validation",
            f"at most {settings.max_waypoints} waypoints",
            errors=[{"pointer": "/waypoints", "detail": "too many waypoints"}],
        )
    cap = settings.plan_time_budget_s
    if body.time_budget_s is not None and body.time_budget_s > cap:
        # Refused, not cut to the cap: a plan that ran for less than it was
        # given would fail with a budget nobody asked for.
        raise ProblemError(
            422,
            "validation",
            f"time_budget_s {body.time_budget_s:g} s is above this server's cap of {cap:g} s "
            f"(setting plan_time_budget_s, PLANAR_PLAN_TIME_BUDGET_S): ask for at most "
            f"{cap:g} s, or omit it for the cap, or raise the cap",
            errors=[
                {
                    "pointer": "/time_budget_s",
                    "detail": f"at most {cap:g} s (PLANAR_PLAN_TIME_BUDGET_S)",
                    "code": "less_than_equal",
                    "value": body.time_budget_s,
                    "limit": cap,
                    "setting": "PLANAR_PLAN_TIME_BUDGET_S",
                }
            ],
        )
    if body.limits is not None:
        body.limits.to_limits()  # LimitsError: 422 pointing at the limit
    if body.payload is not None:
        body.payload.to_payload()  # PayloadError: 422 pointing at the member and its rule
    for member in ("start_speed", "end_speed"):
        if body.method != "path" and getattr(body, member):
            raise ProblemError(
                422,
                "validation",
                f'{member} is for method "path" (method "optimal" takes start_twist and end_twist)',
                errors=[{"pointer": f"/{member}", "detail": 'only with method "path"'}],
            )
    for member in ("start_twist", "end_twist"):
        if body.method != "optimal" and getattr(body, member) is not None:
            raise ProblemError(
                422,
                "validation",
                f'{member} is for method "optimal" (method "path" takes start_speed and '
                "end_speed along its path)",
                errors=[{"pointer": f"/{member}", "detail": 'only with method "optimal"'}],
            )
    batch = to_poses(body.waypoints, "/waypoints", reach)
    check_path(batch, "/waypoints")
    try:
        robot.inverse_kinematics(batch)
    except UnreachablePoseError as exc:
        raise ProblemError.from_planner(exc, "/waypoints") from None
    try:
        row, created = service.create(body, idempotency_key)
    except QueueFullError:
        retry = str(service.settings.retry_after_s)
        raise ProblemError(
            429,
            "queue-full",
            "every planning worker is busy and the queue is full",
            headers={"Retry-After": retry},
        ) from None
    except IdempotencyConflictError as exc:
        raise ProblemError(
            409,
            "idempotency-conflict",
            "this Idempotency-Key was used for a different request",
            plan_id=exc.existing.id,
        ) from None
    response.headers["Location"] = f"/v1/plans/{row.id}"
    if not created:
        response.headers["Idempotency-Replayed"] = "true"
    return resource(row)


@router.get(
    "",
    operation_id="list_plans",
    summary="Plans, newest first, with filters and paging.",
    responses=problems(*AUTH),
)
def list_plans(
    _: ReadAccess,
    store: StoreDep,
    status: Annotated[PlanStatus | None, Query(description="Only plans in this state.")] = None,
    method: Annotated[Method | None, Query(description="Only this method.")] = None,
    name: Annotated[
        str | None,
        Query(
            max_length=200,
            description="Only plans whose name is exactly this: case-sensitive, whole name, "
            "no wildcards or prefixes.",
        ),
    ] = None,
    limit: Annotated[int, Query(ge=1, le=200, description="Page size.")] = 50,
    offset: Annotated[int, Query(ge=0, le=1_000_000_000, description="Plans to skip.")] = 0,
) -> PlanList:
    """A page of plans, newest first."""
    rows, total = store.list(status=status, method=method, name=name, limit=limit, offset=offset)
    return PlanList(items=[resource(r) for r in rows], total=total, limit=limit, offset=offset)


def _requested_ends(options: ValidateStoredRequest) -> dict[str, Any]:
    """The validator's ``start``, ``goal``, ``start_twist``, ``end_twist`` from a request body."""
    return {
        "start": None if options.start is None else options.start.to_pose(),
        "goal": None if options.goal is None else options.goal.to_pose(),
        "start_twist": None if options.start_twist is None else np.array(options.start_twist),
        "end_twist": None if options.end_twist is None else np.array(options.end_twist),
    }


def _carrying(plan: Plan, robot: Robot, options: ValidateStoredRequest) -> Robot:
    """The service's robot carrying the stated payload, else the one the plan was made for.

    As an execution does (:meth:`Robot.with_payload`): a plan is judged for the
    payload on the platform, not for the cell's default. A stated payload other
    than the plan's leaves the plan's robot parameters different from this
    robot's: the validator's ``robot`` rejection names both payloads.
    """
    if options.payload is not None:
        payload = options.payload.to_payload()  # PayloadError: a 422 naming the member
    else:
        payload = plan.params.payload
    return robot.with_payload(payload)


def _validation(
    plan: Plan, robot: Robot, limits: Limits, options: ValidateStoredRequest
) -> ValidateResponse:
    """The validator's answer as the API gives it (valid, certificate, rejections).

    ``robot`` is the service's; it carries the payload of :func:`_carrying`.
    """
    robot = _carrying(plan, robot, options)  # before the try: a bad payload is its own 422
    try:
        ends = _requested_ends(options)
        certificate = validate(plan, robot, limits, rate_hz=options.rate_hz, **ends)
    except PlanRejectedError as exc:
        rejections = [
            RejectionModel(check=r.check, time=r.time, sample=r.sample, detail=r.detail)
            for r in exc.rejections
        ]
        return ValidateResponse(valid=False, certificate=None, rejections=rejections)
    except PlanarRobotError as exc:
        raise ProblemError(
            422,
            "validation",
            f"the plan cannot be checked: {exc}",
            errors=[{"pointer": "/plan", "detail": str(exc)}],
        ) from None
    return ValidateResponse(
        valid=True,
        certificate=CertificateModel(**jsonable(certificate.to_dict())),
        rejections=[],
    )


def _check_size(plan: Plan, rate_hz: float, max_samples: int, pointer: str) -> None:
    samples = plan.duration * rate_hz
    if not math.isfinite(samples) or samples > max_samples:
        raise ProblemError(
            422,
            "validation",
            "duration times rate_hz exceeds the sample limit",
            errors=[{"pointer": pointer, "detail": f"more than {max_samples} samples"}],
        )


@router.post(
    "/validate",
    operation_id="validate_plan",
    summary="Check an uploaded plan independently, against this service's robot.",
    responses=problems(*AUTH, 413),
)
def validate_plan(
    body: ValidateRequest, _: ReadAccess, settings: SettingsDep, robot: RobotDep
) -> ValidateResponse:
    """Re-check a plan (the JSON form of ``Plan.to_dict``) against the service's robot.

    The plan is judged in continuous time against the robot this service
    runs, carrying ``payload`` (the one the plan was made for when omitted; a
    plan made for other parameters is invalid, its rejection naming each
    parameter and both values) and the limits (the plan's own when omitted).
    Every stored column is compared with the motion and the robot model.
    With ``start`` and ``goal`` (and ``start_twist``, ``end_twist``: rest by
    default), the motion's ends are compared with them too: a gap
    over 1e-5 (m, rad, m/s, rad/s) is a rejection with check ``start`` or
    ``goal``. ``valid`` is false with ``rejections`` (check, time, sample,
    detail) when it fails; a document that is not a plan is a 422. The body
    may be up to ``max_plan_upload_bytes`` (128 MiB by default); a stored plan
    is validated by id (``POST /v1/plans/{plan_id}/validate``).
    """

    def invalid(detail: str, pointer: str = "/plan") -> ProblemError:
        return ProblemError(
            422, "validation", detail, errors=[{"pointer": pointer, "detail": detail}]
        )

    try:
        json.dumps(body.plan, allow_nan=False)
    except ValueError:
        raise invalid("the plan holds NaN or infinity") from None
    try:
        plan = Plan.from_dict(body.plan)
        limits = body.limits.to_limits() if body.limits else plan.limits
    except (PlanarRobotError, TypeError, ValueError, KeyError, AttributeError) as exc:
        raise invalid(f"not a valid plan: {' '.join(str(exc).split())}") from None
    _check_size(plan, body.rate_hz, settings.max_trajectory_samples, "/rate_hz")
    return _validation(plan, robot, limits, body)


@router.get(
    "/{plan_id}",
    operation_id="get_plan",
    summary="A plan's status and summary.",
    response_model=PlanResource,
    responses=problems(*AUTH, 404),
)
async def get_plan(plan_id: PlanId, _: ReadAccess, services: ServicesDep) -> Response:
    """Status; once done the duration and the validation certificate; once failed the reason."""
    # The app's services directly, not a dependency for each: this is the hottest route.
    cache, store = services.plan_cache, services.store

    async def read() -> tuple[bytes, bool] | None:
        if store is None:
            raise ProblemError(503, "not-ready", "the plan store is not open yet")
        row = await run_in_threadpool(store.get, plan_id)
        if row is None:
            return None
        final = not TRANSITIONS[row.status]  # done or failed: it can only be deleted now
        return resource(row).model_dump_json().encode(), final

    body = await cache.fetch(plan_id, read)
    if body is None:
        raise _not_found(plan_id)
    return Response(body, media_type="application/json")


def _done_plan(store: StoreDep, plan_id: str) -> Plan:
    """A done plan from the store: 404 when there is none, 409 when it is not done."""
    row = store.get(plan_id)
    if row is None:
        raise _not_found(plan_id)
    if row.status is not PlanStatus.DONE:
        raise plan_not_done(plan_id, row.status.value, row.error, "a trajectory")
    blob = store.get_blob(plan_id)
    if blob is None:
        raise _not_found(plan_id)
    return Plan.from_bytes(blob)


@router.get(
    "/{plan_id}/request",
    operation_id="get_plan_request",
    summary="The request a plan was made from.",
    responses=problems(*AUTH, 404),
)
def get_plan_request(plan_id: PlanId, _: ReadAccess, store: StoreDep) -> PlanRequest:
    """The waypoints, method, limits, payload, name and time budget the plan was asked with.

    Useful above all for a failed plan: the body can be corrected and sent
    again to ``POST /v1/plans``.
    """
    request = store.get_request(plan_id)
    if request is None:
        raise _not_found(plan_id)
    return PlanRequest(
        method=request["method"],
        waypoints=request["waypoints"],
        limits=request["limits"],
        payload=request.get("payload"),
        start_speed=request.get("start_speed"),
        end_speed=request.get("end_speed"),
        start_twist=request.get("start_twist"),
        end_twist=request.get("end_twist"),
        name=request.get("name"),
        time_budget_s=request.get("time_budget_s"),
    )


@router.get(
    "/{plan_id}/trajectory",
    operation_id="get_trajectory",
    summary="A done plan's samples as JSON, CSV or NumPy, streamed.",
    response_model=Trajectory,
    responses={
        200: {
            "description": "The samples, by the Accept header.",
            "content": {
                "text/csv": {"schema": {"type": "string"}},
                "application/x-npy": {"schema": {"type": "string", "format": "binary"}},
                "application/octet-stream": {"schema": {"type": "string", "format": "binary"}},
            },
        },
        **problems(*AUTH, 404, 406, 409),
    },
)
def get_trajectory(
    plan_id: PlanId,
    request: Request,
    _: ReadAccess,
    store: StoreDep,
    settings: SettingsDep,
    rate_hz: Annotated[
        float | None,
        Query(
            gt=0.0,
            le=20_000.0,
            allow_inf_nan=False,
            description="Samples of the plan's motion at this rate, Hz (k / rate_hz from 0, "
            "the last exactly at the duration); the stored samples when omitted.",
        ),
    ] = None,
    knots: Annotated[
        bool,
        Query(
            description="With rate_hz: add both sides of every knot of the motion (two rows "
            "at one time, the left side first), where its acceleration steps."
        ),
    ] = False,
) -> Response:
    """The samples, encoded by the ``Accept`` header and streamed.

    ``application/json`` (default), ``text/csv`` (floats in their shortest
    exact form), or ``application/x-npy`` and ``application/octet-stream``
    (both NumPy ``.npy`` of a structured array).

    **Rows.** Without ``rate_hz``: the stored samples, the planner's own grid
    (1 kHz from 0, the last at the duration) with both sides of every knot of
    the motion (the times where its acceleration law changes: two rows at one
    time, the left side first). With ``rate_hz``: the one uniform grid
    ``k / rate_hz`` for ``k = 0, 1, ...`` while before the duration, then the
    duration itself (a grid time within 1e-6 of a step of the duration is
    the duration); the plan's motion is evaluated there (a time on a knot
    takes the knot's right side) and the motor quantities come from the
    robot model. ``knots=true`` adds both sides of every knot.

    **Size.** A response holds at most ``max_trajectory_samples`` rows and
    ``max_trajectory_bytes`` bytes, by each encoding's bound per row (JSON
    1140, CSV 1100, NumPy 352 bytes). A request over either is a 422 naming
    ``max_rate_hz``, the highest rate this plan allows in that encoding.
    """
    media = choose(request.headers.get("accept"), TRAJECTORY_TYPES)
    if media is None:
        raise ProblemError(
            406, "not-acceptable", f"the trajectory is available as {', '.join(TRAJECTORY_TYPES)}"
        )
    plan = _done_plan(store, plan_id)
    if knots and rate_hz is None:
        raise ProblemError(
            422,
            "validation",
            "knots=true needs rate_hz: the stored samples hold every knot already",
            errors=[{"parameter": "knots", "in": "query", "detail": "needs rate_hz"}],
        )
    rows = trajectory.rows_of(plan, rate_hz, knots)
    per_row = trajectory.BYTES_PER_ROW[media]
    max_rows = min(
        settings.max_trajectory_samples,
        (settings.max_trajectory_bytes - trajectory.bytes_bound(0, media)) // per_row,
    )
    if rows > max_rows:
        highest = trajectory.highest_rate(plan, max_rows, knots)
        detail = (
            f"{rows} rows of {media} would take up to {trajectory.bytes_bound(rows, media)} "
            f"bytes; this plan allows at most {max_rows} rows "
            f"({settings.max_trajectory_bytes} bytes, {settings.max_trajectory_samples} samples): "
            f"rate_hz up to {highest:g}"
        )
        if media == "application/json":
            detail += " (the NumPy encoding takes less per row)"
        raise ProblemError(
            422,
            "trajectory-too-large",
            detail,
            title="Trajectory too large",
            max_rate_hz=highest,
            max_rows=max_rows,
            errors=[{"parameter": "rate_hz", "in": "query", "detail": f"at most {highest:g}"}],
        )
    grid = trajectory.grid(plan, rate_hz, knots)
    return StreamingResponse(trajectory.encode(plan, grid, media), media_type=media)


@router.post(
    "/{plan_id}/validate",
    operation_id="validate_stored_plan",
    summary="Check a stored plan independently, against this service's robot.",
    responses=problems(*AUTH, 404, 409),
)
def validate_stored_plan(
    plan_id: PlanId,
    _: ReadAccess,
    store: StoreDep,
    settings: SettingsDep,
    robot: RobotDep,
    body: Annotated[ValidateStoredRequest | None, Body()] = None,
) -> ValidateResponse:
    """Re-check a done plan, as ``POST /v1/plans/validate`` does an uploaded one.

    The body is optional: ``{"limits": {...}, "rate_hz": ...}`` (the plan's
    own limits and 1 kHz by default), and the requested ends to compare the
    motion's with (``start``, ``goal``, ``start_twist``, ``end_twist``), and
    the ``payload`` on the platform (the plan's own when omitted). The plan
    is judged in continuous time against this service's robot carrying it;
    the answer is the same as for an upload.
    """
    options = body or ValidateStoredRequest()
    plan = _done_plan(store, plan_id)
    limits = options.limits.to_limits() if options.limits else plan.limits
    _check_size(plan, options.rate_hz, settings.max_trajectory_samples, "/rate_hz")
    return _validation(plan, robot, limits, options)


@router.delete(
    "/{plan_id}",
    status_code=204,
    operation_id="delete_plan",
    summary="Remove a plan; a queued or running one is cancelled.",
    responses=problems(*AUTH, 404),
)
def delete_plan(
    plan_id: PlanId, _: PlanAccess, service: ServiceDep, cache: PlanCacheDep
) -> Response:
    """Remove the plan in any state; if it is queued or running, its work stops."""
    deleted = service.delete(plan_id)
    cache.discard(plan_id)  # after the delete: a read that began before cannot be kept
    if deleted is None:
        raise _not_found(plan_id)
    return Response(status_code=204)
