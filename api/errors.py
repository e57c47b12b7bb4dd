"""Errors as RFC 9457 problem details: every error the service answers is problem+json.

A problem has ``type`` (a URN naming the kind), ``title``, ``status``,
``detail`` and ``instance`` (the request path), plus extension members:
``errors`` (for validation errors: a JSON pointer into the body, or the name
of the offending parameter, with what is wrong there), ``infeasibility``,
``violation``, ``unreachable`` and ``rejections`` carrying the planner's own
explanation.

Planning errors (:class:`~planner.errors.PlanarRobotError`) are 422. Errors of
the hardware adapter (:class:`~hw_adapter.errors.HardwareError`, its own
root) are :func:`problem_from_hardware`'s: a refusal or a latch the client
can resolve is 404, 409 or 422; anything else means a controller, or the
adapter process, cannot do what was asked now: 503, naming it.

:func:`problem_from_error` turns a planner exception into a problem (a plain,
JSON-ready dict): the planning workers send it back through a pipe, and the
HTTP layer answers with it.
"""

from __future__ import annotations

import email.message
import logging
import re
import sys
import uuid
from dataclasses import asdict
from typing import Any

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from sqlalchemy.exc import OperationalError
from starlette.exceptions import HTTPException as StarletteHTTPException

from api.store_guard import StoreUnavailableError, is_disk_full
from hw_adapter.errors import (
    AdapterBusyError,
    AdapterUnavailableError,
    EStopLatchedError,
    ExecutionRefusedError,
    HardwareError,
    HomingRefusedError,
    ResetRefusedError,
    UnknownExecutionError,
)
from planner.errors import (
    BoundaryStateUnmetError,
    DegenerateMotorsError,
    InfeasiblePlanError,
    PathOutsideWorkVolumeError,
    PlanarRobotError,
    PlanRejectedError,
    PoseError,
    UnreachablePoseError,
    Violation,
)
from planner.model.jsonable import finite_or_none, jsonable
from planner.model.limits import LimitsError
from planner.model.payload import PayloadError

__all__ = [
    "NEXT_STEPS",
    "PROBLEM_BASE",
    "PROBLEM_MEDIA_TYPE",
    "ProblemError",
    "busy_step",
    "install_problem_handlers",
    "json_nesting_detail",
    "plan_not_done",
    "plan_problem",
    "problem_from_error",
    "problem_from_hardware",
    "problem_response",
    "problem_type",
    "violation_dict",
    "with_next_steps",
]

logger = logging.getLogger(__name__)

PROBLEM_MEDIA_TYPE = "application/problem+json"

PROBLEM_BASE = "urn:planar-robot:problem:"
"""Prefix of every problem ``type`` (a URN: no host is implied)."""


def problem_type(slug: str) -> str:
    """The ``type`` URI of a problem kind, e.g. ``urn:planar-robot:problem:infeasible``."""
    return PROBLEM_BASE + slug


def violation_dict(v: Violation) -> dict[str, Any]:
    """One violated constraint: name, links (0-based), signed margin and its unit."""
    return {
        "constraint": v.constraint.value,
        "links": list(v.links),
        "margin": finite_or_none(v.margin),
        "unit": v.constraint.unit,
        "description": v.describe(),
    }


def problem_from_error(exc: PlanarRobotError, *, pointer_base: str = "") -> dict[str, Any]:
    """A problem object (without ``status`` and ``instance``) for a planner exception.

    Parameters
    ----------
    exc : PlanarRobotError
        What the planner raised.
    pointer_base : str
        JSON pointer of the array of poses the error's indices refer to
        (``"/waypoints"``), for ``errors[].pointer``.

    Returns
    -------
    dict
        ``type``, ``title``, ``detail`` and extension members:
        ``unreachable`` (per pose), ``violation``, ``infeasibility`` or
        ``rejections`` depending on the error.
    """
    detail = " ".join(str(exc).split())
    if isinstance(exc, UnreachablePoseError):
        return {
            "type": problem_type("unreachable-pose"),
            "title": "Pose outside the work volume",
            "detail": detail,
            "errors": [
                {
                    "pointer": f"{pointer_base}/{f.index}" if pointer_base else "",
                    "detail": f.describe(),
                }
                for f in exc.failures
            ],
            "unreachable": [
                {"index": f.index, "violations": [violation_dict(v) for v in f.violations]}
                for f in exc.failures
            ],
        }
    if isinstance(exc, PathOutsideWorkVolumeError):
        return {
            "type": problem_type("path-outside-work-volume"),
            "title": "Path leaves the work volume",
            "detail": detail,
            "errors": [
                {
                    "pointer": f"{pointer_base}/{exc.waypoint}" if pointer_base else "",
                    "detail": f"nearest waypoint to s = {exc.s:.5g} m: "
                    f"{exc.violation.describe()}" + (f" ({exc.detail})" if exc.detail else ""),
                }
            ],
            "violation": {
                "s": finite_or_none(exc.s),
                "waypoint": exc.waypoint,
                **violation_dict(exc.violation),
            },
        }
    if isinstance(exc, InfeasiblePlanError):
        r = exc.reason
        return {
            "type": problem_type("infeasible"),
            "title": "No trajectory satisfies the limits",
            "detail": detail,
            "infeasibility": {
                "constraint": r.constraint,
                "s": finite_or_none(r.s),
                "time": finite_or_none(r.time),
                "motor_axis": r.motor_axis,
                "required": finite_or_none(r.required),
                "limit": finite_or_none(r.limit),
                "smallest_feasible": finite_or_none(r.smallest_feasible),
                "boundary": r.boundary,
                "unit": r.unit,
                "description": r.describe(),
            },
        }
    if isinstance(exc, BoundaryStateUnmetError):
        return {
            "type": problem_type("boundary-state-unmet"),
            "title": "No optimal motion between the moving boundary states",
            "detail": detail,
            "failure": exc.failure,
            "start_twist": [finite_or_none(v) for v in exc.start_twist],
            "end_twist": [finite_or_none(v) for v in exc.end_twist],
        }
    if isinstance(exc, PlanRejectedError):
        return {
            "type": problem_type("plan-rejected"),
            "title": "Plan failed validation",
            "detail": detail,
            "rejections": [
                {
                    "check": r.check,
                    "time": finite_or_none(r.time),
                    "sample": r.sample,
                    "detail": r.detail,
                }
                for r in exc.rejections
            ],
        }
    if isinstance(exc, LimitsError):
        return {
            "type": problem_type("validation"),
            "title": "Invalid limits",
            "detail": detail,
            "errors": [{"pointer": f"/limits/{exc.name}", "detail": detail}],
        }
    if isinstance(exc, PayloadError):  # named by its JSON member: payload.com_m
        detail = f"payload.{exc.key}: {' '.join(exc.reason.split())}"
        return {
            "type": problem_type("validation"),
            "title": "Invalid payload",
            "detail": detail,
            "errors": [{"pointer": f"/payload/{exc.key}", "detail": detail, "code": exc.rule}],
        }
    if isinstance(exc, PoseError | DegenerateMotorsError):
        kind = problem_type("invalid-geometry")
        return {"type": kind, "title": "Invalid input", "detail": detail}
    return {"type": problem_type("planning-failed"), "title": "Planning failed", "detail": detail}


_SERVER_FAULTS = frozenset({problem_type("worker-crashed"), problem_type("planner-error")})
"""Kinds of stored plan error that are the service's fault (500); the others are 422."""


def plan_problem(error: dict[str, Any], plan_id: str) -> dict[str, Any]:
    """A failed plan's stored error as a complete problem: with ``status`` and ``instance``.

    ``status`` is what the request would have been answered with had it been
    planned at once: 422 for what the planner explains (infeasible limits,
    an unreachable path, a rejected plan, an exceeded time budget), 500 for a
    worker that crashed or a planner that raised unexpectedly. ``instance`` is
    the plan's path. Errors stored without them (older rows) get them here.
    """
    status = 500 if error.get("type") in _SERVER_FAULTS else 422
    return {**error, "status": error.get("status", status), "instance": f"/v1/plans/{plan_id}"}


NEXT_STEPS = {
    "estop": "reset: POST /v1/controller/reset",
    "controller": "reset: POST /v1/controller/reset",
    "homing": "not homed: POST /v1/controller/home",
    "start_tolerance": 'too far from the start: send "approach": true',
    "shutdown": "the server is stopping: start it again once a server runs",
}
"""The call that clears a refusal of an execution, by the refusal's ``check`` (``busy``:
:func:`busy_step`)."""


def busy_step(running: str | None) -> str:
    """What clears a ``busy`` refusal: wait for the execution ``running``, or stop it.

    ``running`` None (it ended between the refusal and the answer, or the
    caller cannot tell): where to find the one running, if any.
    """
    if running is None:
        return (
            "wait for the running execution to end (GET /v1/controller names it, null once "
            "none runs), or stop it: POST /v1/executions/<its id>/stop"
        )
    return (
        f"wait for it: GET /v1/executions/{running} until it ends (or stop it: "
        f"POST /v1/executions/{running}/stop)"
    )


def with_next_steps(
    refusals: list[dict[str, Any]], running: str | None = None
) -> tuple[list[dict[str, Any]], list[str]]:
    """Refusals with a ``next`` member where a call clears them, and those calls in order.

    ``running``: the execution that runs, named in a ``busy`` refusal's step.
    """
    steps: list[str] = []
    out = []
    for r in refusals:
        check = str(r.get("check"))
        step = busy_step(running) if check == "busy" else NEXT_STEPS.get(check)
        out.append({**r, "next": step})
        if step is not None and step not in steps:
            steps.append(step)
    return out, steps


_TITLES = {
    400: "Bad request",
    401: "Authentication required",
    403: "Forbidden",
    404: "Not found",
    405: "Method not allowed",
    406: "Not acceptable",
    409: "Conflict",
    413: "Request body too large",
    415: "Unsupported media type",
    422: "Invalid request",
    429: "Too many requests",
    500: "Internal server error",
    503: "Service unavailable",
}


def not_found(kind: str, identifier: str) -> ProblemError:
    """404 ``not-found`` for a plan or an execution id (``kind``) that names nothing.

    Ids are lower-case UUIDs with dashes (``str(uuid.uuid4())``); an id that
    is a UUID written another way (upper case, braces, no dashes) is told
    which form to use.
    """
    detail = f"there is no {kind} {identifier!r}"
    try:
        canonical = str(uuid.UUID(identifier))
    except ValueError:
        canonical = identifier
    if canonical != identifier:
        detail += f" (ids are lower-case UUIDs with dashes: {canonical!r}?)"
    return ProblemError(404, "not-found", detail)


def plan_not_done(
    plan_id: str, status: str, error: dict[str, Any] | None, wanted: str
) -> ProblemError:
    """The 409 ``plan-not-done`` for a plan that has no trajectory (yet, or ever).

    Parameters
    ----------
    plan_id : str
    status : str
        ``queued``, ``running`` or ``failed``.
    error : dict or None
        A failed plan's problem (its ``type``, ``title``, ``detail``).
    wanted : str
        What was asked of the plan, for the detail: ``"a trajectory"``,
        ``"a trajectory to execute"``.

    Returns
    -------
    ProblemError
        With ``status_of_plan``, and for a failed plan ``plan_error`` (the
        failure's ``type``, ``title`` and ``detail``): a failed plan never gets
        a trajectory, so the detail says to make a new plan.
    """
    if status == "failed":
        error = error or {}
        kind = str(error.get("type", "")).removeprefix(PROBLEM_BASE) or "unknown"
        title = error.get("title") or "no reason recorded"
        summary = {k: error.get(k) for k in ("type", "title", "detail")}
        return ProblemError(
            409,
            "plan-not-done",
            f"the plan failed ({title}: {kind}) and has no {wanted.removeprefix('a ')}; "
            f"a failed plan never gets one: correct its request (GET /v1/plans/{plan_id}"
            f"/request; why it failed is its error, GET /v1/plans/{plan_id}) and make a "
            "new plan with POST /v1/plans",
            status_of_plan=status,
            plan_error=summary,
        )
    return ProblemError(
        409,
        "plan-not-done",
        f"the plan is {status}; it has {wanted} once done: poll GET /v1/plans/{plan_id} "
        "until its status is done (or failed)",
        status_of_plan=status,
    )


class ProblemError(Exception):
    """An error to answer as a problem.

    Parameters
    ----------
    status : int
        HTTP status.
    slug : str
        Kind of problem: the ``type`` becomes ``urn:planar-robot:problem:<slug>``
        (a full URI is kept as it is).
    detail : str
        What went wrong this time.
    title : str, optional
        Summary of the kind; a default per status.
    headers : dict, optional
        Extra response headers (``Retry-After``, ``WWW-Authenticate``).
    **extensions
        Extension members.
    """

    def __init__(
        self,
        status: int,
        slug: str,
        detail: str,
        *,
        title: str | None = None,
        headers: dict[str, str] | None = None,
        **extensions: Any,
    ) -> None:
        super().__init__(detail)
        self.status = status
        self.problem: dict[str, Any] = {
            "type": slug if ":" in slug else problem_type(slug),
            "title": title or _TITLES.get(status, "Error"),
            "detail": detail,
            **extensions,
        }
        self.headers = headers or {}

    @classmethod
    def from_planner(cls, exc: PlanarRobotError, pointer_base: str = "") -> ProblemError:
        """A 422 carrying the planner's explanation."""
        problem = problem_from_error(exc, pointer_base=pointer_base)
        kind, title, detail = problem.pop("type"), problem.pop("title"), problem.pop("detail")
        return cls(422, kind, detail, title=title, **problem)


def problem_response(
    request: Request,
    status: int,
    problem: dict[str, Any],
    headers: dict[str, str] | None = None,
) -> JSONResponse:
    """A problem response; ``status`` and ``instance`` are filled in."""
    body = jsonable({**problem, "status": status, "instance": request.url.path})
    return JSONResponse(body, status_code=status, headers=headers, media_type=PROBLEM_MEDIA_TYPE)


def _escape(part: object) -> str:
    return str(part).replace("~", "~0").replace("/", "~1")


def _is_json_media(content_type: str | None) -> bool:
    """Whether FastAPI parses a body of this ``Content-Type`` as JSON.

    ``application/json`` or ``application/*+json``, parameters aside; a body
    without a ``Content-Type`` is not (FastAPI's strict content type).
    """
    if not content_type:
        return False
    message = email.message.Message()
    message["content-type"] = content_type
    subtype = message.get_content_subtype()
    return message.get_content_maintype() == "application" and (
        subtype == "json" or subtype.endswith("+json")
    )


def json_nesting_detail() -> str:
    """Why a body nested deeper than the JSON parser reads is refused.

    ``json.loads`` raises ``RecursionError``, not ``JSONDecodeError``, for
    arrays and objects nested beyond Python's recursion limit (less the
    server's own call depth); no body of this service nests more than a few levels.
    """
    return (
        "its arrays and objects nest deeper than the JSON parser reads "
        f"(about {sys.getrecursionlimit()} levels, Python's recursion limit)"
    )


def not_unicode_error(exc: UnicodeDecodeError) -> dict[str, Any]:
    """The ``errors`` item for a JSON body whose bytes are not text in its encoding.

    ``json.loads`` decodes the body (UTF-8, or UTF-16/32 by its first bytes)
    before parsing. The item is a ``json_invalid`` like any unparsable body:
    ``position`` is the character offset of the bad byte (the characters
    decoded before it), ``byte_offset`` its offset in the body, in bytes.
    """
    raw = bytes(exc.object)
    character = len(raw[: exc.start].decode(exc.encoding, errors="replace"))
    bad = raw[exc.start : exc.end].hex(" ")
    return {
        "detail": (
            f"the body is not valid JSON: it is not {exc.encoding.upper()} text (byte "
            f"0x{bad} at byte {exc.start}: {exc.reason}) at character {character}"
        ),
        "code": "json_invalid",
        "pointer": "",
        "position": character,
        "byte_offset": exc.start,
    }


def _validation_errors(
    exc: RequestValidationError, content_type: str | None
) -> list[dict[str, Any]]:
    """The ``errors`` of a 422 from FastAPI's: a pointer or a parameter each, and a detail.

    A body that is not JSON says where the parser stopped (``position``, the
    character offset, and the parser's message); a body FastAPI did not parse
    because its ``Content-Type`` (``content_type``) is not JSON says so.
    """
    out = []
    for e in exc.errors():
        loc = list(e.get("loc", ()))
        where = loc[0] if loc else "body"
        item: dict[str, Any] = {"detail": str(e.get("msg", "invalid")), "code": e.get("type")}
        if where == "body":
            rest = loc[1:]
            if e.get("type") == "json_invalid":
                # loc is ("body", offset); ctx["error"] the parser's message.
                offset = rest[0] if rest and isinstance(rest[0], int) else None
                reason = (e.get("ctx") or {}).get("error")
                item["detail"] = "the body is not valid JSON" + (f": {reason}" if reason else "")
                if offset is not None:
                    item["detail"] += f" at character {offset}"
                    item["position"] = offset
                rest = []
            elif not rest and not _is_json_media(content_type):
                shown = f"Content-Type {content_type}" if content_type else "no Content-Type"
                item["detail"] = (
                    f"the body must be JSON sent with Content-Type: application/json "
                    f"(this request has {shown})"
                )
                item["code"] = "content_type"
            item["pointer"] = "".join(f"/{_escape(p)}" for p in rest)
        else:
            item["parameter"] = ".".join(str(p) for p in loc[1:]) or str(where)
            item["in"] = str(where)
        out.append(item)
    return out


def _allowed(app: FastAPI, path: str) -> list[str]:
    """The methods the OpenAPI document lists for ``path`` (for a 405's ``Allow``)."""
    table = getattr(app.state, "allowed_methods", None)
    if table is None:
        table = [
            (re.compile("^" + re.sub(r"\\{[^/]+?\\}", "[^/]+", re.escape(p)) + "$"), ops)
            for p, ops in app.openapi()["paths"].items()
        ]
        app.state.allowed_methods = table
    for pattern, ops in table:
        if pattern.match(path):
            return sorted(m.upper() for m in ops)
    return []


def problem_from_hardware(
    exc: HardwareError, running: str | None = None
) -> tuple[int, dict[str, Any], dict[str, str]]:
    """The status, problem and headers that answer an error of the hardware adapter.

    ``controller`` names who failed (``motor1``, ``adapter``, or ``""``) and
    ``error`` the error's type, for a 503. ``running`` is the execution that
    runs, for a ``busy`` refusal's next step.
    """
    headers: dict[str, str] = {}
    extra: dict[str, Any] = {}
    steps: list[str] = []
    match exc:
        case UnknownExecutionError():
            status, slug, title = 404, "not-found", "Not found"
        case ExecutionRefusedError():
            status, slug, title = 422, "execution-refused", "Execution refused"
            extra["refusals"], steps = with_next_steps(
                [jsonable(asdict(r)) for r in exc.refusals], running
            )
            if any(r.check == "busy" for r in exc.refusals):
                status, slug, title = 409, "execution-running", "An execution is running"
                steps = []
        case EStopLatchedError():
            status, slug, title = 409, "estop-latched", "E-stop latched"
            extra["reason"] = exc.reason
            steps = [NEXT_STEPS["estop"]]
        case ResetRefusedError():
            status, slug, title = 409, "reset-refused", "Reset refused"
            extra["persisting"] = list(exc.persisting)
        case HomingRefusedError():
            status, slug, title = 409, "homing-refused", "Homing refused"
            extra["problems"] = list(exc.problems)
        case AdapterBusyError():
            status, slug, title = 503, "adapter-busy", "Adapter busy"
            headers["Retry-After"] = "1"
        case AdapterUnavailableError():
            status, slug, title = 503, "adapter-unavailable", "Adapter unavailable"
        case _:
            status, slug, title = 503, "controller-unavailable", "Controller unavailable"
    if status == 503:
        extra["controller"] = exc.controller
        extra["error"] = type(exc).__name__
    detail = str(exc) + "".join(f"; next, {step}" for step in steps)
    if steps:
        extra["next_steps"] = steps
    problem = {"type": problem_type(slug), "title": title, "detail": detail, **extra}
    return status, problem, headers


def _invalid_response(request: Request, errors: list[dict[str, Any]]) -> JSONResponse:
    """A 422 ``validation`` problem: ``errors``, the first one in its ``detail``."""
    first = errors[0] if errors else {}
    where = first.get("pointer", first.get("parameter", ""))
    detail = f"{where or 'body'}: {first.get('detail', 'invalid')}"
    if len(errors) > 1:
        detail += f" (and {len(errors) - 1} more)"
    problem = {
        "type": problem_type("validation"),
        "title": "Invalid request",
        "detail": detail,
        "errors": errors,
    }
    return problem_response(request, 422, problem)


def install_problem_handlers(app: FastAPI) -> None:
    """Answer every error of ``app`` as a problem."""

    @app.exception_handler(ProblemError)
    async def _problem(request: Request, exc: ProblemError) -> JSONResponse:
        return problem_response(request, exc.status, exc.problem, exc.headers)

    @app.exception_handler(RequestValidationError)
    async def _invalid(request: Request, exc: RequestValidationError) -> JSONResponse:
        errors = _validation_errors(exc, request.headers.get("content-type"))
        return _invalid_response(request, errors)

    @app.exception_handler(StarletteHTTPException)
    async def _http(request: Request, exc: StarletteHTTPException) -> JSONResponse:
        status = exc.status_code
        if status == 400 and isinstance(exc.__cause__, RecursionError):
            # FastAPI answers any error of json.loads but JSONDecodeError with a bare 400;
            # nesting too deep is malformed JSON for this service, a 422 like the others.
            too_deep = {
                "detail": f"the body is not valid JSON: {json_nesting_detail()}",
                "code": "json_too_deep",
                "pointer": "",
                "nesting_limit": sys.getrecursionlimit(),
            }
            return _invalid_response(request, [too_deep])
        if status == 400 and isinstance(exc.__cause__, UnicodeDecodeError):
            # json.loads decodes the bytes first; FastAPI answers that error with a bare 400.
            return _invalid_response(request, [not_unicode_error(exc.__cause__)])
        headers = dict(exc.headers or {})
        if status == 405:  # every method of the path, not only those of one route
            headers = {k: v for k, v in headers.items() if k.lower() != "allow"}
            headers["Allow"] = ", ".join(_allowed(app, request.url.path))
        slug = {404: "not-found", 405: "method-not-allowed"}.get(status, f"http-{status}")
        problem = {
            "type": problem_type(slug),
            "title": _TITLES.get(status, "Error"),
            "detail": str(exc.detail),
        }
        return problem_response(request, status, problem, headers)

    @app.exception_handler(PlanarRobotError)
    async def _planner(request: Request, exc: PlanarRobotError) -> JSONResponse:
        return problem_response(request, 422, problem_from_error(exc))

    @app.exception_handler(HardwareError)
    async def _hardware(request: Request, exc: HardwareError) -> JSONResponse:
        executions = getattr(getattr(request.app.state, "services", None), "executions", None)
        running = None if executions is None else executions.running
        status, problem, headers = problem_from_hardware(exc, running)
        if status == 503:
            logger.warning("%s %s: %s", request.method, request.url.path, exc)
        return problem_response(request, status, problem, headers)

    @app.exception_handler(StoreUnavailableError)
    async def _store_gone(request: Request, exc: StoreUnavailableError) -> JSONResponse:
        problem = {
            "type": problem_type("store-unavailable"),
            "title": "The plan store is unavailable",
            "detail": exc.reason,
        }
        return problem_response(request, 503, problem, {"Retry-After": "10"})

    @app.exception_handler(OperationalError)
    async def _store_failed(request: Request, exc: OperationalError) -> JSONResponse:
        full = is_disk_full(exc)
        logger.error("store failure on %s %s: %s", request.method, request.url.path, exc.orig)
        problem = {
            "type": problem_type("store-full" if full else "store-unavailable"),
            "title": "The plan store's disk is full" if full else "The plan store is unavailable",
            "detail": (
                "the store could not write: its disk is full; nothing of this request was kept"
                if full
                else f"the store failed: {' '.join(str(exc.orig).split())}"
            ),
        }
        return problem_response(request, 503, problem, {"Retry-After": "10"})

    @app.exception_handler(Exception)
    async def _bug(request: Request, exc: Exception) -> JSONResponse:
        logger.exception("unhandled error on %s %s", request.method, request.url.path)
        problem = {
            "type": problem_type("internal"),
            "title": "Internal server error",
            "detail": "the server failed; the error is in its log",
        }
        return problem_response(request, 500, problem)
