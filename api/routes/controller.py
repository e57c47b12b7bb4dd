"""The controller: status, e-stop, reset, homing."""

from __future__ import annotations

import contextlib
import json
from datetime import UTC, datetime
from urllib.parse import parse_qs

from fastapi import APIRouter, Request
from pydantic import ValidationError
from starlette.requests import ClientDisconnect

from api.deps import ExecuteAccess, ExecutionServiceDep, ReadAccess, StopAccess
from api.errors import ProblemError, json_nesting_detail
from api.executions import ExecutionService
from api.routes import AUTH, problems
from api.schemas import AdapterModel, ControllerResource, EStopRequest, EStopResult
from hw_adapter import AdapterUnavailableError
from planner.model.jsonable import jsonable

__all__ = ["ESTOP_BODY_BYTES", "router"]

router = APIRouter(prefix="/v1/controller", tags=["controller"])

ESTOP_BODY_BYTES = 4096
"""Most of an e-stop's body read for its reason (after the latch); the rest is never read."""


def _resource(service: ExecutionService) -> ControllerResource:
    s, info = service.controller()
    return ControllerResource(
        controller=service.settings.controller,
        connected=s.connected,
        homed=s.homed,
        homing_required=s.homing_required,
        estop_latched=s.estop_latched,
        estop_reason=s.estop_reason,
        states=list(s.states),
        faults={str(k): v for k, v in s.faults.items()},
        active_faults={str(k): v for k, v in s.active_faults.items()},
        positions=jsonable(s.positions),
        running=s.running,
        homing=s.homing,
        error=s.error,
        adapter=AdapterModel(
            pid=info.pid,
            mode=info.mode,  # type: ignore[arg-type]
            rate_hz=info.rate_hz,
            lookahead=info.lookahead,
            realtime_priority=info.realtime_priority,
            started_at=datetime.fromtimestamp(info.started_at, UTC),
        ),
    )


@router.get(
    "",
    operation_id="get_controller",
    summary="The controllers: connection, homing, e-stop, faults, positions.",
    responses=problems(*AUTH, 503),
)
def get_controller(_: ReadAccess, service: ExecutionServiceDep) -> ControllerResource:
    """What the three controllers report, the e-stop latch, and the adapter process.

    503 ``adapter-unavailable`` when the adapter process has not answered for a second.
    """
    return _resource(service)


async def _reason_of(request: Request) -> tuple[str | None, str]:
    """The reason an e-stop's body gives, if it gives a valid one; what became of the body."""
    chunks: list[bytes] = []
    size = 0
    try:
        async for chunk in request.stream():
            size += len(chunk)
            if size > ESTOP_BODY_BYTES:
                return None, f"ignored: longer than {ESTOP_BODY_BYTES} bytes (not read further)"
            chunks.append(chunk)
    except ClientDisconnect:
        return None, "ignored: the client went away while sending it"
    raw = b"".join(chunks)
    if not raw.strip():
        return None, "none"
    kind = request.headers.get("content-type", "").split(";")[0].strip().lower()
    try:
        if kind == "application/x-www-form-urlencoded":
            form = parse_qs(raw.decode("utf-8"), keep_blank_values=True)
            value: object = {k: v[-1] for k, v in form.items()}
        else:
            value = json.loads(raw)
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        return None, f"ignored: not JSON ({exc})"
    except RecursionError:  # 4 KiB of "[" is deeper than json.loads reads
        return None, f"ignored: not JSON ({json_nesting_detail()})"
    if not isinstance(value, dict):
        return None, "ignored: not a JSON object"
    extra = sorted(set(value) - {"reason"})
    try:
        reason = EStopRequest.model_validate({"reason": value.get("reason", "operator")}).reason
    except ValidationError as exc:
        return None, f"ignored: reason {exc.errors()[0]['msg']}"
    note = "reason read" + (f"; ignored members {', '.join(extra)}" if extra else "")
    return reason, note


@router.post(
    "/estop",
    operation_id="estop_controller",
    summary="E-stop: latch, and stop any motion; never refused for its body.",
    responses={**problems(401, 503), 200: {"model": EStopResult}},
    openapi_extra={
        "requestBody": {
            "required": False,
            "description": 'Optional: {"reason": "..."} (JSON or a form). It is read after '
            "the e-stop has latched; a body that is missing, malformed, too long, or of any "
            "type changes nothing but the reason recorded.",
            "content": {
                # Inline: no route takes the model as a typed body, so FastAPI does not
                # add it to components and a $ref to it would dangle (ReDoc fails on it).
                "application/json": {"schema": EStopRequest.model_json_schema()}
            },
        }
    },
)
async def estop_controller(
    request: Request, _: StopAccess, service: ExecutionServiceDep
) -> EStopResult:
    """Latch the e-stop, then read the body for its reason; what it did.

    The latch is set, and ESTOP sent to every controller, before the body is
    read: no body, any content type, malformed JSON, a body of any size, an
    empty or over-long reason or an extra member all latch (the answer's
    ``body`` says what became of it). A running execution ends ``aborted``
    (reason ``estop``, its ``detail`` naming the body's reason: its end is
    recorded once the body was read, at most 2 s after the motion is
    over); a stop already under way becomes an e-stop
    (``escalated`` names what it was). New executions are refused until
    ``POST /v1/controller/reset``. Any valid token may e-stop, whatever its
    scopes (a ``read`` token watching the page too); only a missing or wrong
    token is refused (401). 503 when the adapter process could not be
    reached: the e-stop was not delivered (the controllers' watchdogs stop a
    motion whose adapter is gone).
    """
    try:
        outcome = await service.estop("operator", name_follows=True)
    except AdapterUnavailableError as exc:
        raise ProblemError(
            503,
            "adapter-unavailable",
            f"the e-stop could not be delivered: {exc}; the controllers' watchdogs stop any "
            "motion whose adapter is gone",
            controller="adapter",
        ) from None
    reason: str | None = None
    try:
        reason, body = await _reason_of(request)
    finally:
        # The execution it ended is recorded with the body's reason (or, once it is
        # known that none came, without one): the adapter waits at most 2 s for this.
        latched = outcome.reason
        if not outcome.already_latched:
            with contextlib.suppress(AdapterUnavailableError):  # latched already: say so
                latched = await service.name_estop(reason)
    return EStopResult(
        reason=latched,
        already_latched=outcome.already_latched,
        execution=outcome.execution_id,
        escalated=outcome.escalated,
        controllers=list(outcome.controllers),
        body=body,
        controller=_resource(service),
    )


@router.post(
    "/reset",
    operation_id="reset_controller",
    summary="Reconnect lost links, release the e-stop latch and clear faults.",
    responses=problems(*AUTH, 409, 503),
)
def reset_controller(_: ExecuteAccess, service: ExecutionServiceDep) -> ControllerResource:
    """Release the e-stop and clear the controllers' faults, reconnecting lost links first.

    A controller whose link was lost (``connected`` false in ``GET
    /v1/controller``) is reconnected, with the other two; the position is
    unknown then: ``homing_required``, and executions are refused until
    ``POST /v1/controller/home``. Refused (409 ``reset-refused``,
    ``persisting`` naming each cause) while a motion is still stopping, a
    fault's cause persists, or an e-stop latched during the reset; the latch
    stays then. 503 ``controller-unavailable`` (naming the ``controller``)
    when one does not answer or cannot be reconnected.
    """
    service.reset()
    return _resource(service)


@router.post(
    "/home",
    operation_id="home_controller",
    summary="Home the three controllers.",
    responses=problems(*AUTH, 409, 503),
)
def home_controller(_: ExecuteAccess, service: ExecutionServiceDep) -> ControllerResource:
    """Home the controllers (required after a crash left the position unknown).

    409 while the e-stop is latched (``estop-latched``), an execution runs
    (``execution-running``), or a controller has faults or is not idle
    (``homing-refused``, naming each; no motor moved). 503 when a controller
    does not answer.
    """
    service.home()
    return _resource(service)
